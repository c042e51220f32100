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


def scene_rgb(classes: np.ndarray | None, scenario: str, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``(len(rows), len(cols), 3) uint8``: scene pixels ``classes[rows][:, cols]`` in the scenario's
    colours; rows or columns outside the scene (and no data) are black."""
    view = np.full((rows.size, cols.size), NO_DATA, dtype=np.uint8)
    if classes is not None:
        T, SW = classes.shape
        r_ok, c_ok = (rows >= 0) & (rows < T), (cols >= 0) & (cols < SW)
        view[np.ix_(r_ok, c_ok)] = classes[np.ix_(rows[r_ok], cols[c_ok])]
    pal = np.concatenate([PALETTES.get(scenario, PALETTES["cloud"]), np.zeros((253, 3), np.uint8)])
    return pal[np.where(view == NO_DATA, 3, np.minimum(view, 3))]


def render_view(classes: np.ndarray | None, scenario: str, t: int, track_col: int, primary_radius: int,
                lookahead_radius: int, pointing: tuple[int, int] | None = None,
                samples: Iterable[tuple[int, int]] = (), scale: int = 2, footprint: np.ndarray | None = None) -> np.ndarray:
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
        footprint: ``(K, 2)`` scene pixels ``(row, column)`` the primary reaches now (a pointing
            cell's footprint; tinted), or ``None``.

    Returns:
        ``((R_L + R_P + 1) * scale, (2 R_L + 1) * scale, 3) uint8``. Outside the lookahead view
        (the disk of radius ``R_L`` ahead of nadir) the scene is dimmed.
    """
    RP, RL = int(primary_radius), int(lookahead_radius)
    H, W = RL + RP + 1, 2 * RL + 1
    rows = t + RL - np.arange(H)  # image row 0 is the farthest row ahead
    cols = track_col - RL + np.arange(W)
    img = scene_rgb(classes, scenario, rows, cols)
    dt = (rows - t)[:, None]
    dj = (cols - track_col)[None, :]
    d2 = dt * dt + dj * dj
    outside = (dt < 0) | (d2 > RL * RL)
    img[outside] = (img[outside] * 0.45).astype(np.uint8)
    ring = (d2 <= RP * RP) & (d2 > max(RP - 1, 0) ** 2)
    img[ring] = DISK
    if footprint is not None and len(footprint):
        i, j = t + RL - footprint[:, 0], footprint[:, 1] - track_col + RL
        ok = (i >= 0) & (i < H) & (j >= 0) & (j < W)
        img[i[ok], j[ok]] = (img[i[ok], j[ok]] // 2 + POINTING // 2).astype(np.uint8)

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


#: one colour per satellite (cycled): disk outline and its samples
SATELLITE_COLOURS = np.array([[255, 200, 0], [0, 200, 255], [255, 90, 160], [120, 230, 80], [255, 140, 0],
                              [170, 120, 255]], dtype=np.uint8)


def render_formation(classes: np.ndarray | None, scenario: str, rows: np.ndarray, track_cols: np.ndarray,
                     primary_radius: int, lookahead_radius: int,
                     samples: Iterable[Iterable[tuple[int, int]]] = (), scale: int = 2) -> np.ndarray:
    """The scene around a constellation at one step: every satellite's nadir, primary disk and samples.

    Args:
        classes: the scene's ``(T, W) uint8`` classes (``None``: a blank picture).
        scenario: ``cloud`` | ``storm`` (the palette).
        rows: ``(N,)`` each satellite's current scene row (its own ``t``; outside ``0..T-1`` when
            it is not over the scene yet or any more).
        track_cols: ``(N,)`` each satellite's ground-track column.
        primary_radius, lookahead_radius: ``R_P``, ``R_L`` in pixels.
        samples: per satellite, the ``(row, column)`` scene pixels of its samples (marked in its
            colour, darkened).
        scale: pixels per scene pixel.

    Returns:
        ``(H * scale, W * scale, 3) uint8``: scene rows from ``min(rows) - R_P`` (bottom) to
        ``max(rows) + R_L`` (top), columns ``min(track_cols) - R_L .. max(track_cols) + R_L``;
        satellite ``i``'s disk outline in ``SATELLITE_COLOURS[i % 6]``, its nadir white.
    """
    rows, track_cols = np.asarray(rows, np.int64), np.asarray(track_cols, np.int64)
    RP, RL = int(primary_radius), int(lookahead_radius)
    top, bottom = int(rows.max()) + RL, int(rows.min()) - RP
    left, right = int(track_cols.min()) - RL, int(track_cols.max()) + RL
    r_idx = top - np.arange(top - bottom + 1)  # image row 0 is the farthest row ahead
    c_idx = left + np.arange(right - left + 1)
    img = scene_rgb(classes, scenario, r_idx, c_idx)
    H, W = img.shape[:2]

    def mark(r: int, c: int, colour: np.ndarray, half: int) -> None:
        i, j = top - r, c - left
        if 0 <= i < H and 0 <= j < W:
            img[max(i - half, 0): i + half + 1, max(j - half, 0): j + half + 1] = colour

    dt, dj = r_idx[:, None], c_idx[None, :]
    for k, (t, col) in enumerate(zip(rows.tolist(), track_cols.tolist())):
        d2 = (dt - t) ** 2 + (dj - col) ** 2
        img[(d2 <= RP * RP) & (d2 > max(RP - 1, 0) ** 2)] = SATELLITE_COLOURS[k % len(SATELLITE_COLOURS)]
    for k, pts in enumerate(samples):
        dark = (SATELLITE_COLOURS[k % len(SATELLITE_COLOURS)] * 0.55).astype(np.uint8)
        for r, c in pts:
            mark(int(r), int(c), dark, 1)
    for t, col in zip(rows.tolist(), track_cols.tolist()):
        mark(t, col, TRACK, 1)
    if scale > 1:
        img = np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
    return img
