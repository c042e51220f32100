"""MPC (dtlab.algos.mpc): the window DP against a plain numpy one, a window as long as the day is the
exact DP optimum, the exact and the rollout paths agree, the trainer picks a scale on validation,
model files round-trip and bad ones are refused."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.dp import dp_optimum
from dtlab.algos.evaluate import day_optimum, evaluate_days
from dtlab.algos.mpc import MPCPlanner, _window_action, value_of_charge, window_action_numpy
from dtlab.algos.registry import get_planner
from dtlab.algos.trainer import fit
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables

B = Battery()


@pytest.fixture(scope="module")
def days():
    return [DayInput(compute_tables(generate_scene(sc, T=2500, seed=s)), B, s, None, f"{sc}{s}")
            for sc, s in (("cloud", 1), ("storm", 2), ("cloud", 3))]


@pytest.mark.parametrize("profile", [False, True])
def test_window_decisions_equal_numpy(days, profile):
    """The kernel's window DP against the plain numpy one, with the battery's recharge and one
    terminal value, and with a per-step recharge profile (a timeline that sometimes does not
    charge) and a terminal value per context of the step where the window ends."""
    rng = np.random.default_rng(0)
    best = days[1].tables.best_reward("disk")
    reward = np.where(best > 0, best, -1).astype(np.float64)
    T = len(reward)
    recharge = (rng.random(T) < 0.6).astype(np.int64) if profile else np.full(T, B.recharge)
    n_context = 3 if profile else 1
    context = rng.integers(0, n_context, T)
    g = np.cumsum(rng.uniform(0, 30, (n_context, B.n_soc)), axis=1)
    V, W = np.empty(B.n_soc), np.empty(B.n_soc)
    for _ in range(300):
        t, soc, H = int(rng.integers(0, T)), int(rng.integers(0, 101)), int(rng.integers(1, 120))
        block = int(rng.integers(1, H + 1)) if rng.random() < 0.5 else 1  # the window's end in blocks
        if profile:
            want = window_action_numpy(reward, t, H, soc, g, B, recharge, context, block)
        else:
            want = window_action_numpy(reward, t, H, soc, g[0], B, block=block)
        got = _window_action((reward, recharge, context), t, T, H, block, soc, g, V, W, B.rule)
        assert got == want, (t, soc, H)


def test_terminal_value_per_context_is_the_mean_over_that_contexts_steps(days):
    """value_of_charge(by_context=True), row c, against the DP value tables averaged by hand over the
    sampled steps whose context is c; the base problem's one row is the plain mean."""
    from dtlab.algos.dp import solve_dp
    from dtlab.envs import variants

    base = value_of_charge(days, B, every=7)
    np.testing.assert_array_equal(value_of_charge(days, B, every=7, by_context=True), base[None, :])
    opts = variants.options("eclipse", eclipse_fraction=0.4, orbit_steps=900)
    got = value_of_charge(days, B, every=7, variant=opts, by_context=True)
    rows = {}
    for i, d in enumerate(days):
        tl = variants.get("eclipse").timeline(d.tables, B, opts)
        V = solve_dp(d.tables.best_reward("disk"), B, values=True, recharge=tl.recharge).value
        for t in range(0, d.tables.T, 7):
            rows.setdefault(int(tl.context[t]), []).append(V[t] - V[t, 0])
    assert got.shape == (tl.n_context, B.n_soc) and len(rows) > 1
    for c, r in rows.items():
        np.testing.assert_allclose(got[c], np.mean(r, axis=0), rtol=1e-12)


def test_a_window_as_long_as_the_day_is_the_oracle(days):
    for d in days:
        total, mix, _ = MPCPlanner(np.zeros(B.n_soc), 10**6, B).play(d)
        assert total == day_optimum(d) == int(dp_optimum(d.tables.best_reward("disk"), B)[B.start_soc])
        assert mix.sum() == d.tables.T


def test_exact_and_rollout_paths_agree_and_never_beat_the_oracle(days):
    p = MPCPlanner(0.3 * value_of_charge(days, B), 73, B)
    exact = evaluate_days(p, days, B, path="play")
    roll = evaluate_days(p, days, B, path="rollout")
    assert [r.total_reward for r in exact] == [r.total_reward for r in roll]
    assert all(r.total_reward <= r.dp_optimum for r in exact)


def test_fit_selects_a_scale_and_the_model_file_round_trips(days, tmp_path):
    cfg = {"params": {"scale_grid": [0.1, 0.3, 1.0]}, "trainer": {"tensorboard": False}}
    planner, model = fit("mpc", cfg, days[:2], days[2:], tmp_path / "run", B)
    import csv

    vals = [float(r["val_percent"]) for r in csv.DictReader(open(tmp_path / "run" / "metrics.csv")) if r["kind"] == "val"]
    assert len(vals) == 3 and planner.meta["terminal_scale"] == [0.1, 0.3, 1.0][int(np.argmax(vals))]
    loaded = get_planner("mpc", model)
    assert [r.total_reward for r in evaluate_days(loaded, days, B)] == [r.total_reward for r in evaluate_days(planner, days, B)]
    z = dict(np.load(model))
    np.savez(tmp_path / "bad.npz", **{**z, "g": np.full_like(z["g"], np.nan)})
    with pytest.raises(ValueError, match="finite"):
        MPCPlanner.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "extra.npz", **z, code=np.arange(2))
    with pytest.raises(ValueError, match="unknown key 'code'"):
        MPCPlanner.load(tmp_path / "extra.npz")
    with pytest.raises(ValueError, match="fitted for"):
        loaded.play(DayInput(days[0].tables, Battery(capacity=50, start_soc=50), 0, None, "small"))
