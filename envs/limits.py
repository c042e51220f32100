"""Caps on the sizes a user can ask for, checked before anything is allocated (docs/files.md).

Each cap has a default and an environment variable that raises it (``DTLAB_MAX_<NAME>``, a positive
integer). A value over its cap is a ``ValueError`` of one line that names the option, the cap and
the variable.
"""

from __future__ import annotations

import os

#: name -> (default, why the size costs memory: the error message says it)
LIMITS = {
    "capacity": (1_000, "the DP tables hold one row per SOC level and step"),
    "lag": (100_000, "every step of lag lengthens each day and the satellites' sample memory"),
    "satellites": (64, "every satellite has its own tables, battery and memory"),
    "steps": (1_000_000, "every step is a row of the scene and of its tables"),
    "width": (10_001, "every column is a pixel of every row"),
    "day_pixels": (200_000_000, "one byte per pixel, in the scene and in its tables"),
}


def limit(name: str) -> int:
    """The cap ``name`` (:data:`LIMITS`): ``$DTLAB_MAX_<NAME>`` if set, else its default."""
    default, _ = LIMITS[name]
    var = f"DTLAB_MAX_{name.upper()}"
    raw = os.environ.get(var)
    if raw is None:
        return default
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"${var}: expected a positive integer, got {raw!r}")
    return value


def check_limit(name: str, value: int, what: str) -> int:
    """``value`` if it is within the cap ``name``; else a one-line ``ValueError`` naming ``what``."""
    cap = limit(name)
    if value > cap:
        raise ValueError(f"{what} {value:,} is over the cap of {cap:,} ({LIMITS[name][1]}; "
                         f"raise $DTLAB_MAX_{name.upper()} to allow more)")
    return value


def check_scene_size(T: int, W: int, where: str = "scene") -> None:
    """Steps, width and pixels of one scene within their caps (``where`` names it in the error)."""
    check_limit("steps", int(T), f"{where} steps")
    check_limit("width", int(W), f"{where} width")
    check_limit("day_pixels", int(T) * int(W), f"{where} pixels (steps x width)")
