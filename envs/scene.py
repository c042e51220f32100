"""Scenes: the classified pixels along one ground track, and their ``.npz`` file contract.

A scene file is an ``.npz`` archive with

* ``classes``: ``uint8`` array of shape ``(T, W)``; row ``t`` is the ground row under nadir at
  step ``t`` (1 s, about 7 km), column ``W // 2`` is the ground track; values in ``{0, 1, 2, 255}``.
* ``scenario``: ``"cloud"`` or ``"storm"`` (a 0-d string array).
* optional metadata: ``pixel_km``, ``source``, ``seed``, ``lat``, ``lon``.

:func:`load_scene` refuses anything else (other keys included) with a :class:`SceneError`
whose message is one line naming the file and the problem.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dtlab.envs.files import FileProblem, atomic_write, read_npz
from dtlab.envs.scenarios import NO_DATA, SCENARIOS, Scenario, get_scenario

OPTIONAL_KEYS = ("pixel_km", "source", "seed", "lat", "lon")


class SceneError(ValueError):
    """A scene (file or array) that breaks the scene contract."""


@dataclass
class Scene:
    """Classified pixels along a ground track.

    Attributes:
        classes: ``uint8`` array ``(T, W)`` with values in ``{0, 1, 2, 255}``.
        scenario: ``"cloud"`` or ``"storm"``.
        meta: optional metadata (``pixel_km``, ``source``, ``seed``, ``lat``, ``lon``).
        name: a short label (file stem or generator tag) used in reports.
    """

    classes: np.ndarray
    scenario: str
    meta: dict[str, Any] = field(default_factory=dict)
    name: str = "scene"

    def __post_init__(self) -> None:
        validate_classes(self.classes, where=self.name)
        if self.scenario not in SCENARIOS:
            raise SceneError(f"{self.name}: unknown scenario {self.scenario!r}; expected one of {sorted(SCENARIOS)}")

    @property
    def T(self) -> int:
        """Number of steps (rows)."""
        return int(self.classes.shape[0])

    @property
    def W(self) -> int:
        """Cross-track width in pixels."""
        return int(self.classes.shape[1])

    @property
    def spec(self) -> Scenario:
        """The :class:`~dtlab.envs.scenarios.Scenario` of this scene."""
        return get_scenario(self.scenario)

    def window(self, start: int, stop: int) -> "Scene":
        """The sub-scene of rows ``start:stop`` (a view, same scenario and metadata)."""
        return Scene(self.classes[start:stop], self.scenario, dict(self.meta), f"{self.name}[{start}:{stop}]")


def validate_classes(classes: Any, where: str = "scene") -> None:
    """Raise :class:`SceneError` unless ``classes`` is a ``uint8`` ``(T, W)`` array of valid values."""
    if not isinstance(classes, np.ndarray):
        raise SceneError(f"{where}: 'classes' must be a numpy array, got {type(classes).__name__}")
    if classes.dtype != np.uint8:
        raise SceneError(f"{where}: 'classes' must have dtype uint8, got {classes.dtype}")
    if classes.ndim != 2:
        raise SceneError(f"{where}: 'classes' must have rank 2 (T, W), got shape {classes.shape}")
    if classes.shape[0] < 1 or classes.shape[1] < 1:
        raise SceneError(f"{where}: 'classes' is empty, shape {classes.shape}")
    bad = (classes > 2) & (classes != NO_DATA)
    if bad.any():
        values = np.unique(classes[bad])[:5].tolist()
        raise SceneError(f"{where}: 'classes' holds values outside {{0,1,2,255}}: {values}")


def load_scene(path: str | os.PathLike) -> Scene:
    """Load and validate a scene file; raise :class:`SceneError` with a one-line reason.

    The file is read by :func:`dtlab.envs.files.read_npz`: a regular file only, under the size cap of
    docs/files.md, no pickled objects, no keys beyond ``classes``, ``scenario`` and the metadata.
    """
    path = Path(path)
    try:
        data = read_npz(path, "scene", required=("classes", "scenario"), allowed=("classes", "scenario", *OPTIONAL_KEYS))
    except FileProblem as exc:
        raise SceneError(str(exc)) from None
    classes, scenario_arr = data["classes"], data["scenario"]
    meta = {k: data[k].item() if data[k].ndim == 0 else data[k] for k in OPTIONAL_KEYS if k in data}
    if scenario_arr.ndim != 0 or scenario_arr.dtype.kind not in "US":
        raise SceneError(f"{path}: 'scenario' must be a string, got {scenario_arr.dtype} of shape {scenario_arr.shape}")
    scenario = scenario_arr.item()
    if isinstance(scenario, bytes):
        scenario = scenario.decode(errors="replace")
    if scenario not in SCENARIOS:
        raise SceneError(f"{path}: unknown scenario {scenario!r}; expected one of {sorted(SCENARIOS)}")
    validate_classes(classes, where=str(path))
    return Scene(np.ascontiguousarray(classes), scenario, meta, path.stem)


def save_scene(scene: Scene, path: str | os.PathLike) -> Path:
    """Write ``scene`` to ``path`` (``.npz``, uncompressed for speed); returns the path written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    extra = {k: np.asarray(v) for k, v in scene.meta.items() if k in OPTIONAL_KEYS}
    return atomic_write(path, lambda tmp: np.savez(tmp, classes=scene.classes, scenario=np.asarray(scene.scenario), **extra))
