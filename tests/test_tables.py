"""Per-step tables against a plain Python reference (ties and no-data included)."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.envs.geometry import Geometry
from dtlab.envs.scene import Scene
from dtlab.envs.tables import compute_tables
from tests.conftest import random_scene


def reference(classes: np.ndarray, geom: Geometry, c: int):
    """Literal per-step scan of every pixel: best class + tie rule, and region class counts."""
    T, W = classes.shape
    R, L = geom.primary_radius, geom.lookahead_radius
    regions = {
        "nadir": [(0, 0)],
        "lateral": [(0, dj) for dj in range(-R, R + 1)],
        "disk": [(dt, dj) for dt in range(-R, R + 1) for dj in range(-R, R + 1) if dt * dt + dj * dj <= R * R],
    }
    look = [(dt, dj) for dt in range(0, L + 1) for dj in range(-L, L + 1) if dt * dt + dj * dj <= L * L]
    out = {cap: [] for cap in regions}
    pc, lc = np.zeros((T, 3), int), np.zeros((T, 3), int)

    def val(r, j):
        return int(classes[r, j]) if (0 <= r < T and 0 <= j < W and classes[r, j] < 3) else None

    for t in range(T):
        for cap, offs in regions.items():
            cands = [(-val(t + dt, c + dj), dt * dt + dj * dj, dt, dj) for dt, dj in offs if val(t + dt, c + dj) is not None]
            if cands:
                k, _, dt, dj = min(cands)
                out[cap].append((-k, dt, dj))
            else:
                out[cap].append((-1, None, None))
        for dt, dj in regions["disk"]:
            v = val(t + dt, c + dj)
            if v is not None:
                pc[t, v] += 1
        for dt, dj in look:
            v = val(t + dt, c + dj)
            if v is not None:
                lc[t, v] += 1
    return out, pc, lc


@pytest.mark.parametrize("track_offset", [0, -4, 5])
def test_tables_match_reference(rng, track_offset):
    geom = Geometry(primary_radius=3, lookahead_radius=6)
    scene = random_scene(rng, T=40, W=15, p=(0.5, 0.3, 0.2))
    c = 15 // 2 + track_offset
    tb = compute_tables(scene, geom, track_col=c)
    ref, pc, lc = reference(scene.classes, geom, c)
    np.testing.assert_array_equal(tb.primary_counts, pc)
    np.testing.assert_array_equal(tb.lookahead_counts, lc)
    for cap in ("nadir", "lateral", "disk"):
        offs = geom.offsets(cap)
        for t, (k, dt, dj) in enumerate(ref[cap]):
            assert tb.best_class[cap][t] == k, (cap, t)
            if k >= 0:
                assert tuple(offs[tb.best_pixel[cap][t]]) == (dt, dj), (cap, t)
            else:
                assert tb.best_pixel[cap][t] == -1
    rewards = np.array([1, 10, 100])
    np.testing.assert_array_equal(tb.best_reward("disk"), np.where(tb.best_class["disk"] >= 0, rewards[np.maximum(tb.best_class["disk"], 0)], 0))


def test_tie_rule_prefers_nadir_then_dt_then_dj():
    classes = np.zeros((9, 9), dtype=np.uint8)
    # two class-2 pixels at the same distance from nadir (4, 4): (3, 4) [dt=-1] and (5, 4) [dt=+1]
    classes[3, 4] = 2
    classes[5, 4] = 2
    tb = compute_tables(Scene(classes, "cloud"), Geometry(2, 3), track_col=4)
    dt, dj = Geometry(2, 3).offsets("disk")[tb.best_pixel["disk"][4]]
    assert (dt, dj) == (-1, 0)
    # same dt, two sides: smaller dj wins
    classes[:] = 0
    classes[4, 3] = 2
    classes[4, 5] = 2
    tb = compute_tables(Scene(classes, "cloud"), Geometry(2, 3), track_col=4)
    assert tuple(Geometry(2, 3).offsets("disk")[tb.best_pixel["disk"][4]]) == (0, -1)


def test_features_and_qbits(rng):
    geom = Geometry(primary_radius=2, lookahead_radius=4)
    scene = random_scene(rng, T=30, W=11)
    tb = compute_tables(scene, geom)
    _, pc, lc = reference(scene.classes, geom, 5)
    bits = sum((pc[:, k] > 0).astype(int) << k for k in range(3)) + sum((lc[:, k] > 0).astype(int) << (3 + k) for k in range(3))
    np.testing.assert_array_equal(tb.qbits(), bits)
    f = tb.scene_features()
    assert f.shape == (30, 12)
    np.testing.assert_allclose(f[:, 6:9], pc / geom.primary_size, rtol=1e-6)
    np.testing.assert_allclose(f[:, 9:12], lc / geom.lookahead_size, rtol=1e-6)


def test_default_geometry_sizes():
    g = Geometry()
    assert g.visible_steps == 73
    assert g.primary_size == sum(1 for dt in range(-27, 28) for dj in range(-27, 28) if dt * dt + dj * dj <= 27 * 27)
    assert g.lookahead_size == sum(1 for dt in range(0, 101) for dj in range(-100, 101) if dt * dt + dj * dj <= 10000)
