"""Pictures of the sensor's view: the scene around the satellite in the scenario's colours, the
lookahead view, the primary disk, where a sample would point now and the last samples taken.

numpy only (no plotting library): :func:`render_view` returns an ``(H, W, 3) uint8`` array, the
``rgb_array`` of the Gymnasium adapter (docs/env.md).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from dtlab.envs.scenarios import NO_DATA

#: RGB of classes 0, 1, 2 per scenario; no data is black
PALETTES = {
    "cloud": np.array([[235, 235, 235], [150, 170, 200], [40, 120, 70]], dtype=np.uint8),  # cloud, mid-cloud, clear
    "storm": np.array([[225, 225, 215], [110, 160, 230], [200, 40, 40]], dtype=np.uint8),  # no storm, anvil, core
}
DISK = np.array([255, 200, 0], dtype=np.uint8)  # primary disk outline
TRACK = np.array([255, 255, 255], dtype=np.uint8)  # nadir
POINTING = np.array([230, 0, 230], dtype=np.uint8)  # the pixel a sample would take now
SAMPLE = np.array([20, 20, 20], dtype=np.uint8)  # samples taken


def render_view(classes: np.ndarray | None, scenario: str, t: int, track_col: int, primary_radius: int,
                lookahead_radius: int, pointing: tuple[int, int] | None = None,
                samples: Iterable[tuple[int, int]] = (), scale: int = 2) -> np.ndarray:
    """The view of a satellite at step ``t``: rows ``t - R_P .. t + R_L`` of the scene (ahead at
    the top), columns ``track_col - R_L .. track_col + R_L``.

    Args:
        classes: the scene's ``(T, W) uint8`` classes (``None``: a blank view).
        scenario: ``cloud`` | ``storm`` (the palette).
        t, track_col: the nadir pixel.
        primary_radius, lookahead_radius: ``R_P``, ``R_L`` in pixels.
        pointing: ``(row, column)`` scene pixel a sample would take now (marked), or ``None``.
        samples: ``(row, column)`` scene pixels of samples taken (marked where in view).
        scale: pixels per scene pixel.

    Returns:
        ``((R_L + R_P + 1) * scale, (2 R_L + 1) * scale, 3) uint8``. Outside the lookahead view
        (the disk of radius ``R_L`` ahead of nadir) the scene is dimmed.
    """
    RP, RL = int(primary_radius), int(lookahead_radius)
    H, W = RL + RP + 1, 2 * RL + 1
    rows = t + RL - np.arange(H)  # image row 0 is the farthest row ahead
    cols = track_col - RL + np.arange(W)
    view = np.full((H, W), NO_DATA, dtype=np.uint8)
    if classes is not None:
        T, SW = classes.shape
        r_ok, c_ok = (rows >= 0) & (rows < T), (cols >= 0) & (cols < SW)
        view[np.ix_(r_ok, c_ok)] = classes[np.ix_(rows[r_ok], cols[c_ok])]
    pal = np.concatenate([PALETTES.get(scenario, PALETTES["cloud"]), np.zeros((253, 3), np.uint8)])
    img = pal[np.where(view == NO_DATA, 3, np.minimum(view, 3))].copy()
    dt = (rows - t)[:, None]
    dj = (cols - track_col)[None, :]
    d2 = dt * dt + dj * dj
    outside = (dt < 0) | (d2 > RL * RL)
    img[outside] = (img[outside] * 0.45).astype(np.uint8)
    ring = (d2 <= RP * RP) & (d2 > max(RP - 1, 0) ** 2)
    img[ring] = DISK

    def mark(r: int, c: int, colour: np.ndarray, half: int) -> None:
        i, j = t + RL - r, c - track_col + RL
        if 0 <= i < H and 0 <= j < W:
            img[max(i - half, 0): i + half + 1, max(j - half, 0): j + half + 1] = colour

    for r, c in samples:
        mark(int(r), int(c), SAMPLE, 1)
    if pointing is not None:
        mark(int(pointing[0]), int(pointing[1]), POINTING, 1)
    mark(t, track_col, TRACK, 0)
    if scale > 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    return img
