"""What the slew variant's algorithms read of a day: its cell geometry, cell classes and cell rewards."""

from __future__ import annotations

import numpy as np

_SG_CACHE: dict = {}


def slew_geometry(options):
    """The :class:`dtlab.envs.variants.slew.SlewGeometry` of slew options (one per options)."""
    from dtlab.envs.variants.slew import SlewGeometry

    if options not in _SG_CACHE:
        _SG_CACHE[options] = SlewGeometry(options)
    return _SG_CACHE[options]


def cell_classes(day) -> np.ndarray:
    """``(T, P) int8``: best class per pointing cell and step of a slew day (cached on its tables)."""
    from dtlab.envs.variants.slew import day_cell_classes

    return day_cell_classes(day.scene, day.tables, slew_geometry(day.variant))


def cell_rewards(day) -> np.ndarray:
    """``(T, P) int64``: the reward a sample earns per cell and step of a slew day (``-1``: only no data)."""
    cc = cell_classes(day)
    return np.where(cc >= 0, day.tables.rewards[np.maximum(cc, 0)], -1)
