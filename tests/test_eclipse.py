"""The eclipse variant (docs/eclipse.md): its DP against brute force, f = 0 against the base
problem, every method at or below its oracle, the world against the rule written out, the CLI."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.dp import dp_optimum
from dtlab.algos.evaluate import day_optimum, evaluate_days
from dtlab.algos.registry import builtin_planner
from dtlab.algos.trainer import fit
from dtlab.cli import main
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.make import make_world
from dtlab.envs.scene import Scene, save_scene
from dtlab.envs.synthetic import FieldSpec, generate_scene
from dtlab.envs.tables import compute_tables

ECL = variants.options("eclipse", eclipse_fraction=0.36, orbit_steps=600, eclipse_phase=100)
SPEC = FieldSpec(scale_along=30.0, scale_cross=30.0)


@pytest.fixture(scope="module")
def days():
    return [(s, compute_tables(s)) for s in (generate_scene(sc, 2400, 201, k, SPEC, f"{sc}-e{k}")
                                             for sc, k in (("cloud", 1), ("storm", 2), ("cloud", 3)))]


def _day(scene_tables, opts=ECL, battery=None, seed: int = 0) -> DayInput:
    scene, tables = scene_tables
    return DayInput(tables, battery or Battery(), seed, scene, getattr(scene, "name", "day"), opts)


def literal_recharge(opts, battery, T: int) -> list[int]:
    """docs/eclipse.md written out: step t is dark iff ((t + phi) mod P) < round(f P)."""
    E = round(opts.eclipse_fraction * opts.orbit_steps)
    return [opts.eclipse_recharge if (t + opts.eclipse_phase) % opts.orbit_steps < E else battery.recharge for t in range(T)]


def test_timeline_and_options():
    tl = _day((None, compute_tables(generate_scene("cloud", 1500, 201, 4))), ECL).timeline()
    b = Battery()
    assert tl.recharge.tolist() == literal_recharge(ECL, b, 1500)
    assert tl.extra_names == ("illumination", "to_transition") and tl.extras.shape == (1500, 2)
    assert set(np.unique(tl.context)) <= set(range(tl.n_context)) and tl.n_context == 8
    dark = tl.recharge == 0
    np.testing.assert_array_equal(tl.extras[:, 0], (~dark).astype(np.float32))
    # the steps to the next transition count down to it
    change = np.flatnonzero(np.diff(dark.astype(int)) != 0) + 1
    t0 = 10
    nxt = change[change > t0][0]
    assert round(float(tl.extras[t0, 1]) * ECL.orbit_steps) == nxt - t0
    # f = 0: the base problem's timeline
    assert _day((None, compute_tables(generate_scene("cloud", 800, 201, 4))), variants.options("eclipse",
                eclipse_fraction=0.0)).timeline().uniform
    for bad, msg in ((dict(eclipse_fraction=1.0), "eclipse_fraction"), (dict(eclipse_fraction=-0.1), "eclipse_fraction"),
                     (dict(orbit_steps=1), "orbit_steps"), (dict(eclipse_recharge=-1), "eclipse_recharge"),
                     (dict(orbit_steps=10.5), "orbit_steps")):
        with pytest.raises(ValueError, match=msg):
            variants.options("eclipse", **bad)
    with pytest.raises(ValueError, match="min_soc"):  # SOC could go negative in eclipse
        ECL.check_battery(Battery(capacity=100, sample_cost=5, recharge=2, min_soc=3))
    with pytest.raises(TypeError, match="eclipse_fraction, orbit_steps, eclipse_phase, eclipse_recharge"):
        variants.options("eclipse", rate=1)


@pytest.mark.parametrize("seed", range(6))
def test_eclipse_dp_equals_brute_force(seed):
    """Every action sequence of a tiny scene, played by the rule written out: the best is the DP's."""
    rng = np.random.default_rng(seed)
    T = 11
    classes = rng.choice([0, 1, 2, 255], size=(T, 201), p=[0.5, 0.3, 0.1, 0.1]).astype(np.uint8)
    tb = compute_tables(Scene(classes, "cloud", name="tiny"))
    b = Battery(capacity=12, sample_cost=5, recharge=2, min_soc=5, start_soc=int(rng.integers(5, 13)))
    opts = variants.options("eclipse", eclipse_fraction=float(rng.uniform(0.2, 0.7)), orbit_steps=int(rng.integers(3, 8)),
                            eclipse_phase=int(rng.integers(0, 5)), eclipse_recharge=int(rng.integers(0, 2)))
    reward = tb.best_reward("disk")
    r = literal_recharge(opts, b, T)
    best = 0
    for acts in itertools.product((0, 1), repeat=T):
        soc, total = b.start_soc, 0
        for t, a in enumerate(acts):
            on = a and soc >= b.min_soc and reward[t] > 0
            total += reward[t] if on else 0
            soc = min(b.capacity, soc - (b.sample_cost if on else 0) + r[t])
        best = max(best, total)
    assert day_optimum(DayInput(tb, b, 0, None, "tiny", opts)) == best


def test_no_shadow_is_the_base_problem(days):
    """f = 0: every method gives the base problem's numbers exactly."""
    none = variants.options("eclipse", eclipse_fraction=0.0)
    b = Battery()
    for name in ("dp", "greedy_radar", "greedy_window", "random"):
        base = evaluate_days(builtin_planner(name), [d for _, d in days], b)
        ecl = evaluate_days(builtin_planner(name, none), [_day(d, none, seed=i) for i, d in enumerate(days)], b, variant=none)
        assert [r.total_reward for r in ecl] == [r.total_reward for r in base]
        assert [r.dp_optimum for r in ecl] == [int(dp_optimum(t.best_reward("disk"), b)[100]) for _, t in days]


def test_the_world_steps_the_rule(days):
    """Random actions through the eclipse world: rewards and SOC as the rule written out gives them."""
    scene, tables = days[1]
    b = Battery()
    w = make_world("storm", 1, variant="eclipse", days=[scene], horizon=None, observations=("soc_level", "features", "qstate"),
                   **ECL.as_dict())
    w.start_row(0, 0, 0, tables.T, b.start_soc)
    r = literal_recharge(ECL, b, tables.T)
    reward = tables.best_reward("disk")
    reach = tables.best_class["disk"] >= 0
    rng = np.random.default_rng(0)
    soc = b.start_soc
    tl = _day(days[1]).timeline()
    for t in range(tables.T):
        a = int(rng.random() < 0.4)
        out = w.step(np.array([a]))
        on = a and soc >= b.min_soc and reach[t]
        soc = min(b.capacity, soc - (b.sample_cost if on else 0) + r[t])
        assert out["reward"][0, 0] == (reward[t] if on else 0) and out["soc_level"][0] == soc
        if t + 1 < tables.T:  # the observation of step t + 1: the timeline's extras and context
            np.testing.assert_array_equal(out["features"][0, 13:], tl.extras[t + 1])
            assert out["qstate"][0] == (soc * tl.n_context + tl.context[t + 1]) * 64 + tables.qbits()[t + 1]


def test_every_method_at_or_below_the_oracle_and_paths_agree(days, tmp_path):
    b = Battery()
    train, val, test = [_day(days[0])], [_day(days[2])], [_day(days[1]), _day(days[2])]
    opt = [day_optimum(d) for d in test]
    planners = [builtin_planner(n, ECL) for n in ("dp", "random", "greedy_radar", "greedy_window")]
    for k, (name, cfg) in enumerate((("qlearning", {"params": {"alpha": 0.02}}), ("mpc", {"params": {"scale_grid": [0.3]}}),
                      ("bc", {"params": {"fraction": 0.02, "epochs": 2}}),
                      ("dqn_features", {"trainer": {"max_frames": 4096}, "params": {"num_envs": 8, "horizon": 400}}),
                      ("ppo_features", {"trainer": {"max_frames": 4096}, "params": {"num_envs": 8, "horizon": 400,
                                                                                    "features": "rich",
                                                                                    "shaping": "value_of_charge"}}),
                      ("bc", {"params": {"fraction": 0.02, "epochs": 2, "features": "rich"}}))):  # its table and act agree
        planner, _ = fit(name, cfg, train, val, tmp_path / f"{k}-{name}", b, variant=ECL)
        assert planner.variant == "eclipse"
        planners.append(planner)
    for p in planners:
        exact = evaluate_days(p, test, b, variant=ECL)
        assert all(r.total_reward <= o for r, o in zip(exact, opt)), p.name
        roll = evaluate_days(p, test, b, variant=ECL, path="rollout")
        assert [r.total_reward for r in roll] == [r.total_reward for r in exact], p.name
    assert [r.total_reward for r in evaluate_days(planners[0], test, b, variant=ECL)] == opt
    # the Q-table's state has the timeline's contexts
    q = planners[4]
    assert q.n_context == 8 and q.Q.shape == (b.n_soc * 8 * 64, 2)
    # MPC's terminal value has a row per context (the rollout above read it through the env's day and t)
    assert planners[5].name == "mpc" and planners[5].g.shape == (8, b.n_soc)


def test_cli_solve_eclipse(tmp_path, capsys, days):
    path = tmp_path / "s.npz"
    save_scene(days[1][0], path)
    args = ["solve", "--scene", str(path), "--variant", "eclipse", "--eclipse-fraction", "0.36", "--orbit-steps", "600",
            "--eclipse-phase", "100", "--json"]
    assert main([*args, "--method", "dp"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["variant"] == "eclipse" and out["total_reward"] == out["dp_optimum"] == day_optimum(_day(days[1]))
    assert out["dp_optimum"] < int(dp_optimum(days[1][1].best_reward("disk"))[100])  # the shadow costs reward
    assert main([*args, "--method", "greedy_window"]) == 0
    win = json.loads(capsys.readouterr().out)
    assert 0 < win["total_reward"] <= out["dp_optimum"]
    for bad in (["--eclipse-fraction", "1"], ["--orbit-steps", "1"], ["--eclipse-recharge", "-1"]):
        with pytest.raises(SystemExit) as exc:
            main(["solve", "--scene", str(path), "--variant", "eclipse", "--method", "dp", *bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("dtlab: error:") and err.count("\n") == 1, err
    assert main(["solve", "--scene", str(path), "--method", "dp", "--eclipse-fraction", "0.2"]) == 2
    err = capsys.readouterr().err
    assert "option of another variant (eclipse)" in err and err.count("\n") == 1
    assert main(["solve", "--scene", str(path), "--method", "dp", "--variant", "eclipse", "--set", "battery.min_soc=4"]) == 2
    assert "min_soc" in capsys.readouterr().err


# ---------------------------------------------------------------- composed with a constellation
def test_constellation_over_an_eclipse(days, capsys, tmp_path):
    """``constellation+eclipse``: satellite i crosses the shadow L_i steps later. Its bounds are
    those of the satellites' own eclipse problems, the world charges each by its own phase, and
    the single-satellite methods fly each satellite in its own eclipse."""
    b = Battery()
    scene, tables = days[1]
    lags = (0, 150)
    opts = variants.options("constellation+eclipse", lags=list(lags), revisit_value=1.0, **ECL.as_dict())
    day = DayInput(tables, b, 0, scene, scene.name, opts)
    # rho = 1: nothing is shared, the bounds meet at the sum of each satellite's eclipse optimum
    singles = [day_optimum(_day(days[1], ECL.replace(eclipse_phase=ECL.eclipse_phase + lag))) for lag in lags]
    assert day_optimum(day) == pytest.approx(sum(singles))
    res = evaluate_days(builtin_planner("dp", opts), [day], b, variant=opts)[0]
    assert res.lower_bound == pytest.approx(sum(singles)) and res.total_reward == pytest.approx(sum(singles))
    # each satellite charges by its own phase in the world
    w = make_world("storm", 1, variant="constellation+eclipse", days=[scene], horizon=None, observations=("soc_level",),
                   lags=list(lags), **ECL.as_dict())
    w.start_row(0, 0, 0, tables.T + max(lags), b.start_soc)
    soc = [b.start_soc] * 2
    rch = [literal_recharge(ECL.replace(eclipse_phase=ECL.eclipse_phase + lag), b, tables.T) for lag in lags]
    for g in range(tables.T + max(lags)):
        out = w.step(np.zeros((1, 2), np.int64))
        for i, lag in enumerate(lags):
            if 0 <= g - lag < tables.T:
                soc[i] = min(b.capacity, soc[i] + rch[i][g - lag])
        assert out["soc_level"][0].tolist() == soc, g
    # a heuristic flown by each satellite reads its own eclipse: the same as each eclipse day alone
    heur = evaluate_days(builtin_planner("greedy_window", opts), [day], b, variant=opts)[0]
    shifted = [ECL.replace(eclipse_phase=ECL.eclipse_phase + lag) for lag in lags]
    alone = [evaluate_days(builtin_planner("greedy_window", o), [_day(days[1], o)], b, variant=o)[0].total_reward
             for o in shifted]
    assert heur.total_reward == pytest.approx(sum(alone))
    path = tmp_path / "s.npz"
    save_scene(scene, path)
    assert main(["solve", "--scene", str(path), "--variant", "constellation+eclipse", "--lags", "0,150",
                 "--eclipse-fraction", "0.36", "--orbit-steps", "600", "--eclipse-phase", "100", "--method", "dp",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["variant"] == "constellation+eclipse" and out["lower_bound"] <= out["upper_bound"]
