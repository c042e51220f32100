"""The planner interface every method implements, and what a planner sees of a day.

A :class:`Planner` turns a day into an action table ``(T, capacity + 1) int8``: its decision at
every step and every SOC. Evaluation (:mod:`algos.evaluate`) replays that table through the
battery rule; the CLI's ``solve`` and ``reproduce`` go through :func:`algos.registry.get_planner`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from envs.battery import Battery
from envs.scene import Scene
from envs.tables import SceneTables


@dataclass
class DayInput:
    """What a planner may look at for one day.

    Attributes:
        tables: the per-step tables (ground track at ``tables.track_col``).
        battery: the battery rule.
        day_seed: seed of stochastic planners for this day (e.g. random, stochastic BC).
        scene: the scene pixels (needed only by image-input planners); may be ``None``.
        name: day label for reports.
    """

    tables: SceneTables
    battery: Battery
    day_seed: int = 0
    scene: Scene | None = None
    name: str = "day"


class Planner(ABC):
    """A method that decides, for every ``(t, SOC)`` of a day, whether to sample."""

    #: stable method name (CLI ``--method``)
    name: str = "planner"
    #: which reach the planner samples with: ``nadir`` | ``lateral`` | ``disk``
    capability: str = "disk"
    #: whether :meth:`action_table` needs ``DayInput.scene`` (image inputs)
    needs_scene: bool = False

    @abstractmethod
    def action_table(self, day: DayInput) -> np.ndarray:
        """``(T, battery.n_soc) int8``: 1 where the planner samples at ``(t, soc)``."""

    def save(self, path: str | Path) -> None:  # pragma: no cover - overridden by learned planners
        """Write the planner's parameters (learned planners override this)."""
        raise TypeError(f"planner {self.name!r} has no parameters to save")
