"""Slew MPC (dtlab.algos.variants.slew.mpc) against independent truth: the window kernel against a
plain numpy DP, a window as long as the day is the slew oracle, the block pass against the
decision-by-decision rollout through the slew world, and fitting, model files and refusals."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.dp import slew_dp_optimum
from dtlab.algos.evaluate import evaluate_days
from dtlab.algos.registry import get_planner
from dtlab.algos.trainer import fit
from dtlab.algos.variants.slew import mpc as M
from dtlab.algos.variants.slew.days import cell_rewards, slew_geometry
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import FieldSpec, generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.slew import SlewOptions

SLEW = SlewOptions(9, 1, 1)
SPEC = FieldSpec(scale_along=40.0, scale_cross=40.0)


@pytest.fixture(scope="module")
def days():
    scenes = [generate_scene("cloud", 900, 201, s, SPEC, f"cloud-s{s}") for s in (3, 4, 5)]
    return [(s, compute_tables(s)) for s in scenes]


def _di(day, slew=SLEW, battery=None):
    scene, tables = day
    return DayInput(tables, battery or Battery(), 0, scene, scene.name, slew)


@pytest.mark.parametrize("slew,battery", [(SLEW, Battery()), pytest.param(SlewOptions(9, 2, 3), Battery(40, 3, 1, 6, 40),
                                                                       marks=pytest.mark.slow)],
                         ids=["default", "rate2-min_soc-above-cost"])
def test_window_decisions_equal_numpy(days, slew, battery):
    """Kernel decisions at random states, horizons and blocks against the plain numpy window DP
    (the second battery exercises the min-SOC rule and moves of two cells)."""
    rng = np.random.default_rng(0)
    sg = slew_geometry(slew)
    d = _di(days[0], slew, battery)
    g = np.cumsum(rng.uniform(0, 3, (sg.n_cells, battery.n_soc)), axis=1)
    pl = M.SlewMPCPlanner(g, 200, battery, slew)
    R, gq = pl.fixed_point(cell_rewards(d))
    L, T = pl.layout, len(R)
    Vn, Vc, U, Uo = (np.full(L.size, M.NEG, dtype=R.dtype) for _ in range(4))
    b = battery
    for _ in range(120):
        t, soc, cell = int(rng.integers(0, T)), int(rng.integers(0, b.n_soc)), int(rng.integers(0, sg.n_cells))
        H, block = int(rng.integers(1, 80)), 1
        if rng.random() < 0.5:
            block = int(rng.integers(1, H + 1))
        end = M.window_end(t, T, H, block)
        V = M._window_values(R, t, end, T, gq, L.base, L.deltas, b.capacity, b.sample_cost, b.recharge, b.min_soc,
                             Vn, Vc, U, Uo, 0, np.empty((0, L.size), dtype=R.dtype))
        got = M._first_action(R, t, soc, cell, V, L.base, L.order, sg.move_target, sg.move_dist, b.capacity,
                              b.sample_cost, b.recharge, b.min_soc, int(slew.slew_cost))
        assert got == M.window_action_numpy(R, t, H, soc, cell, gq, sg, b, block), (t, soc, cell, H, block)


@pytest.mark.parametrize("block", [1, 7])
def test_a_window_as_long_as_the_day_is_the_slew_oracle(days, block):
    sg = slew_geometry(SLEW)
    for scene, _tables in days[:2]:
        part = scene.window(0, 300)  # each decision plans to the day's end: quadratic in its length
        d = _di((part, compute_tables(part)))
        total, mix, moved = M.SlewMPCPlanner(np.zeros((sg.n_cells, 101)), 10**6, Battery(), SLEW, block=block).play(d)
        assert total == slew_dp_optimum(cell_rewards(d), sg, Battery()).optimum()
        assert mix.sum() == d.T


@pytest.mark.heavy
@pytest.mark.slow
def test_block_pass_equals_rollout_and_never_beats_the_oracle(days):
    """``play`` keeps the values of a block's decisions from one backward pass; the rollout through
    the slew world asks ``act`` for each decision from scratch. Same actions, same totals."""
    from dtlab.algos.variants.slew.mpc import slew_value_of_charge

    dis = [_di(d) for d in days[:2]]
    g = slew_value_of_charge(dis[:1], Battery(), SLEW, every=7)
    for block in (1, 5):
        p = M.SlewMPCPlanner(0.1 * g, 40, Battery(), SLEW, block=block)
        exact = evaluate_days(p, dis, Battery(), variant=SLEW, path="play")
        roll = evaluate_days(p, dis, Battery(), variant=SLEW, path="rollout")
        assert [(r.total_reward, r.moved) for r in exact] == [(r.total_reward, r.moved) for r in roll]
        assert all(r.total_reward <= r.dp_optimum for r in exact)


def test_value_of_cell_and_charge_is_the_mean_of_the_value_tables(days):
    from dtlab.algos.dp import solve_slew_dp

    dis = [_di(d) for d in days[:2]]
    sg = slew_geometry(SLEW)
    got = M.slew_value_of_charge(dis, Battery(), SLEW, every=50)
    rows = []
    for d in dis:
        R = cell_rewards(d)
        keep = np.zeros(len(R), dtype=bool)
        keep[::50] = True
        _, Vk = solve_slew_dp(R, sg, Battery(), keep_t=keep)  # with the action table: the same values
        rows += [V - V[sg.center, 0] for V in Vk.astype(np.float64)]
    np.testing.assert_allclose(got, np.mean(rows, axis=0), rtol=1e-12)
    assert (np.diff(got, axis=1) >= 0).all()  # more charge is never worth less


@pytest.mark.slow
def test_fit_selects_on_validation_beats_the_window_rule_and_round_trips(days, tmp_path):
    train, val = [_di(d) for d in days[:2]], [_di(days[2])]
    cfg = {"params": {"scale_grid": [0.0, 0.1, 0.5], "block": 8}, "trainer": {"tensorboard": False}}
    planner, model = fit("mpc", cfg, train, val, tmp_path / "run", seed=0, variant=SLEW)
    vals = [float(r["val_percent"]) for r in csv.DictReader(open(tmp_path / "run" / "metrics.csv")) if r["kind"] == "val"]
    assert len(vals) == 3 and planner.meta["terminal_scale"] == [0.0, 0.1, 0.5][int(np.argmax(vals))]
    assert planner.block == 8 and planner.horizon == 73
    dis = [_di(d) for d in days]
    mpc = evaluate_days(planner, dis, Battery(), variant=SLEW)
    window = evaluate_days(get_planner("greedy_window", variant=SLEW), dis, Battery(), variant=SLEW)
    assert sum(r.total_reward for r in mpc) > sum(r.total_reward for r in window)
    loaded = get_planner("mpc", model, variant=SLEW)
    assert [r.total_reward for r in evaluate_days(loaded, dis, Battery(), variant=SLEW)] == [r.total_reward for r in mpc]
    with pytest.raises(ValueError, match="variant"):
        get_planner("mpc", model)  # a slew model in the base problem
    z = dict(np.load(model))
    np.savez(tmp_path / "bad.npz", **{**z, "g": np.full_like(z["g"], np.nan)})
    with pytest.raises(ValueError, match="finite"):
        get_planner("mpc", tmp_path / "bad.npz", variant=SLEW)
    np.savez(tmp_path / "bad_block.npz", **{**z, "block": np.asarray(500)})
    with pytest.raises(ValueError, match="block"):
        get_planner("mpc", tmp_path / "bad_block.npz", variant=SLEW)
    with pytest.raises(ValueError, match="block"):
        fit("mpc", {"params": {"block": 100}, "trainer": {"tensorboard": False}}, train, val, tmp_path / "r2", seed=0,
            variant=SLEW)
