"""Sensor geometry: the primary reach, the lookahead view, the lateral row and nadir (docs/model.md).

Offsets are ``(dt, dj)`` pairs relative to the nadir pixel ``(t, c)`` of step ``t`` on the ground
track column ``c``: ``dt`` rows along track (positive = ahead), ``dj`` columns across track.

* primary reach (``"disk"``): ``dt**2 + dj**2 <= R_P**2`` (pixels behind nadir included);
* lateral row (``"lateral"``): ``dt == 0`` and ``|dj| <= R_P``;
* nadir (``"nadir"``): ``(0, 0)`` only;
* lookahead view: ``0 <= dt <= R_L`` and ``dt**2 + dj**2 <= R_L**2``.

Capability offsets are returned in *tie order*: when several reachable pixels share the best
class, a sample takes the one closest to nadir (smallest ``dt**2 + dj**2``), then the smallest
``dt``, then the smallest ``dj``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

CAPABILITIES = ("nadir", "lateral", "disk")


def _tie_order(dt: np.ndarray, dj: np.ndarray) -> np.ndarray:
    """Sort ``(dt, dj)`` offsets by distance to nadir, then ``dt``, then ``dj``; shape ``(n, 2)`` int64."""
    order = np.lexsort((dj, dt, dt * dt + dj * dj))
    return np.stack([dt[order], dj[order]], axis=1).astype(np.int64)


#: the largest lookahead radius the per-step tables support (a view row of 2 R + 1 <= 255 pixels is counted in a byte)
MAX_LOOKAHEAD = 127


@dataclass(frozen=True)
class Geometry:
    """Primary and lookahead radii in pixels (defaults: 15 deg and 45 deg off nadir at 705 km, 7 km/px)."""

    primary_radius: int = 27
    lookahead_radius: int = 100

    def __post_init__(self) -> None:
        if self.primary_radius < 0 or self.lookahead_radius < 0:
            raise ValueError("radii must be >= 0")
        if self.lookahead_radius > MAX_LOOKAHEAD:
            raise ValueError(f"lookahead_radius ({self.lookahead_radius}) must be <= {MAX_LOOKAHEAD} px: the per-step "
                             "tables count pixels of a view row in one byte (docs/model.md)")
        if self.lookahead_radius < self.primary_radius:
            raise ValueError(
                f"lookahead_radius ({self.lookahead_radius}) must be >= primary_radius ({self.primary_radius})"
            )

    @property
    def visible_steps(self) -> int:
        """Number of future steps whose whole primary disk lies inside the lookahead view (R_L - R_P)."""
        return self.lookahead_radius - self.primary_radius

    def offsets(self, capability: str) -> np.ndarray:
        """Offsets a sample may take for ``capability`` (``nadir``/``lateral``/``disk``), in tie order, ``(n, 2)``."""
        if capability not in CAPABILITIES:
            raise ValueError(f"unknown capability {capability!r}; expected one of {CAPABILITIES}")
        return self._offsets[capability]

    @cached_property
    def _offsets(self) -> dict[str, np.ndarray]:
        R = self.primary_radius
        dt, dj = np.meshgrid(np.arange(-R, R + 1), np.arange(-R, R + 1), indexing="ij")
        inside = dt * dt + dj * dj <= R * R
        lat = np.arange(-R, R + 1)
        return {
            "nadir": np.zeros((1, 2), dtype=np.int64),
            "lateral": _tie_order(np.zeros_like(lat), lat),
            "disk": _tie_order(dt[inside], dj[inside]),
        }

    @staticmethod
    def half_widths(radius: int, dt_min: int) -> np.ndarray:
        """Half width ``h[dt]`` of the disk row ``dt`` for ``dt`` in ``dt_min..radius``; shape ``(radius - dt_min + 1,)``.

        Row ``dt`` of a radius-``R`` disk spans ``dj`` in ``[-h, h]`` with ``h = floor(sqrt(R**2 - dt**2))``.
        """
        dts = np.arange(dt_min, radius + 1)
        h = np.floor(np.sqrt(np.maximum(radius * radius - dts * dts, 0))).astype(np.int64)
        # guard against floating error in sqrt: the largest h with h*h <= R^2 - dt^2
        h = np.where((h + 1) ** 2 <= radius * radius - dts * dts, h + 1, h)
        h = np.where(h * h > radius * radius - dts * dts, h - 1, h)
        return h

    @cached_property
    def primary_rows(self) -> tuple[int, np.ndarray]:
        """``(dt_min, half_widths)`` of the primary disk."""
        return -self.primary_radius, self.half_widths(self.primary_radius, -self.primary_radius)

    @cached_property
    def lookahead_rows(self) -> tuple[int, np.ndarray]:
        """``(dt_min, half_widths)`` of the lookahead view (the forward half disk)."""
        return 0, self.half_widths(self.lookahead_radius, 0)

    @property
    def primary_size(self) -> int:
        """Number of pixels in the primary disk."""
        return int((2 * self.primary_rows[1] + 1).sum())

    @property
    def lookahead_size(self) -> int:
        """Number of pixels in the lookahead view."""
        return int((2 * self.lookahead_rows[1] + 1).sum())
