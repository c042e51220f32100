"""Constellation MPC (dtlab.algos.variants.constellation.mpc) against independent truth: the value
a satellite is left on a row against a literal scan of its disk, the team kernel against the
single-satellite MPC rolled out through the constellation world where knowing the others changes
nothing (one satellite, no crosslink, rho = 1), the bounds, and fitting and model files."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.evaluate import evaluate_days
from dtlab.algos.mpc import MPCPlanner, value_of_charge
from dtlab.algos.registry import get_planner
from dtlab.algos.trainer import fit
from dtlab.algos.variants.constellation import mpc as M
from dtlab.algos.variants.constellation.planners import IndependentPlanner, formation_of
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import FieldSpec, generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.constellation import disk_half_widths

B = Battery()
SPEC = FieldSpec(scale_along=40.0, scale_cross=40.0)


@pytest.fixture(scope="module")
def scenes():
    return [generate_scene("cloud", 900, 201, k, SPEC, f"cloud-m{k}") for k in (1, 2)]


def _days(scenes, opts):
    return [DayInput(compute_tables(s), B, 0, s, s.name, opts) for s in scenes]


@pytest.fixture(scope="module")
def mpc(scenes):
    return MPCPlanner(0.3 * value_of_charge(_days(scenes, None), B), 73, B, block=5)


def test_remaining_value_against_a_literal_scan(scenes):
    """Random marks of every satellite on the rows the ring holds, as the world leaves them at a
    step (the live rows and the one that just left reach), against the definition: the best class
    reward over the disk, a pixel another satellite sampled at rho of it. The windows reach rows
    beyond the frontier, whose ring slots hold the marks of live rows: those must be ignored."""
    rng = np.random.default_rng(0)
    opts = variants.options("constellation", lags=(0, 30, 55), revisit_value=0.25)
    df = formation_of(_days(scenes[:1], opts)[0])
    T, W = df.classes.shape
    R, WN, N = df.R_P, df.WN, 3
    col0 = int(df.cols.min()) - R
    words = (int(df.cols.max() - df.cols.min()) + 2 * R + 64) // 64
    rewards = df.rewards
    for trial in range(40):
        g = int(rng.integers(60, T))
        frontier = g + R  # min lag 0
        mem = np.zeros((WN, N, words), dtype=np.uint64)
        marks = set()
        density = rng.choice([0.0, 0.3, 0.9, 1.0])  # dense marks: every top-class pixel may be taken
        for r in range(max(0, frontier - WN + 1), min(T, frontier + 1)):
            for j in range(N):
                for c in np.flatnonzero(rng.random(64 * words) < density):
                    mem[(r + 2 * WN) % WN, j, c >> 6] |= np.uint64(1) << np.uint64(c & 63)
                    marks.add((r, int(c) + col0, j))
        i = int(rng.integers(0, N))
        trow = int(rng.integers(max(0, g - int(df.lags[i])), min(T, g - int(df.lags[i]) + 74)))
        gk = trow + int(df.lags[i])
        if gk >= df.Tg:
            continue
        ri = df.rec[gk, i]
        got = M.remaining_value(mem, i, WN, col0, df.classes, T, W, trow, int(df.cols[i]), df.offsets,
                                disk_half_widths(df.geometry), ri, rewards, 0.25, frontier)
        want = -1.0
        for dt, dj in df.offsets:
            r, c = trow + dt, int(df.cols[i]) + dj
            if 0 <= r < T and 0 <= c < W and df.classes[r, c] < 3:
                v = float(rewards[df.classes[r, c]])
                if r <= frontier and any((r, c, j) in marks for j in range(N) if j != i):
                    v *= 0.25
                want = max(want, v)
        assert got == want, (trial, trow, got, want)


def test_one_satellite_is_the_single_satellite_mpc(scenes, mpc):
    opts = variants.options("constellation", n_satellites=1, lags=(0,))
    team = evaluate_days(M.TeamMPCPlanner(mpc), _days(scenes, opts), B, variant=opts)
    alone = evaluate_days(mpc, _days(scenes, None), B)
    assert [r.total_reward for r in team] == [r.total_reward for r in alone]
    whole = MPCPlanner(np.zeros(B.n_soc), 10**6, B)  # a window as long as the day: the oracle
    assert [r.total_reward for r in evaluate_days(M.TeamMPCPlanner(whole), _days(scenes, opts), B, variant=opts)] == \
        [r.dp_optimum for r in alone]


@pytest.mark.parametrize("kw", [pytest.param(dict(lags=(0, 40), crosslink=False), marks=pytest.mark.slow),
                                dict(lags=(0, 40, 80), revisit_value=1.0),
                                dict(lags=(0, 7), offsets=(-60, 60))], ids=["no-crosslink", "rho1", "side-by-side"])
def test_where_the_others_change_nothing_it_is_the_independent_mpc_rollout(scenes, mpc, kw):
    """Without the crosslink a satellite knows nothing of the others; at rho = 1 or with disjoint
    reach they leave it everything: the team kernel must then play exactly as each satellite's own
    MPC does when rolled out through the constellation world (lags not a multiple of the block)."""
    opts = variants.options("constellation", **kw)
    days = _days(scenes, opts)
    team = evaluate_days(M.TeamMPCPlanner(mpc), days, B, variant=opts)
    ind = evaluate_days(IndependentPlanner(mpc), days, B, variant=opts, path="rollout")
    assert [r.total_reward for r in team] == [r.total_reward for r in ind]


@pytest.mark.parametrize("lags", [(0, 40), (0, 40, 80)])
def test_knowing_what_the_others_left_beats_flying_alone(scenes, mpc, lags):
    opts = variants.options("constellation", lags=lags)
    days = _days(scenes, opts)
    team = evaluate_days(M.TeamMPCPlanner(mpc), days, B, variant=opts)
    ind = evaluate_days(IndependentPlanner(mpc), days, B, variant=opts)
    assert all(r.total_reward <= r.dp_optimum for r in team)
    assert sum(r.total_reward for r in team) > sum(r.total_reward for r in ind)
    with pytest.raises(TypeError, match="exact path"):
        evaluate_days(M.TeamMPCPlanner(mpc), days, B, variant=opts, path="rollout")


def test_fit_and_model_file(scenes, tmp_path):
    opts = variants.options("constellation", lags=(0, 40))
    days = _days(scenes, opts)
    cfg = {"params": {"scale_grid": [0.1, 0.3]}, "trainer": {"tensorboard": False}}
    planner, model = fit("mpc", cfg, days[:1], days[1:], tmp_path / "run", seed=0, variant=opts)
    assert isinstance(planner, M.TeamMPCPlanner) and planner.meta["terminal_scale"] in (0.1, 0.3)
    again = get_planner("mpc", model, variant=opts)
    assert isinstance(again, M.TeamMPCPlanner)
    a = evaluate_days(planner, days, B, variant=opts)
    b = evaluate_days(again, days, B, variant=opts)
    assert [r.total_reward for r in a] == [r.total_reward for r in b]
