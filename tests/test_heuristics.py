"""Heuristics: the threshold form equals the rules written plainly; none beats the DP optimum."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.algos.dp import dp_optimum
from dtlab.algos.heuristics import HeuristicRule, _splitmix_uniform, default_rules, run_rule, tune_thresholds
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import FieldSpec, generate_scene
from dtlab.envs.tables import compute_tables

B = Battery()


def plain_rule(rule: HeuristicRule, tables, battery: Battery, day_seed: int = 0) -> int:
    """The heuristic exactly as docs/model.md words it, one step at a time, no precomputed need."""
    cap = "nadir" if rule.kind == "random" else rule.capability
    cls = tables.best_class[cap]
    u = _splitmix_uniform(rule.seed, day_seed, cls.shape[0])
    thr = [max(x, battery.min_soc) for x in rule.thresholds]
    soc, total = battery.start_soc, 0
    T = cls.shape[0]
    for t in range(T):
        k = int(cls[t])
        a = 0
        if k >= 0 and soc >= battery.min_soc:
            if rule.kind == "random":
                a = int(u[t] < rule.p)
            elif soc >= thr[k]:
                a = 1
                if rule.kind == "window":
                    horizon = tables.visible_steps if rule.visible_steps is None else rule.visible_steps
                    for d in range(1, horizon + 1):
                        if t + d < T and cls[t + d] > k:
                            # after sampling now and idling d-1 steps, could it still take the better one?
                            s = min(battery.capacity, soc - battery.sample_cost + battery.recharge)
                            for _ in range(d - 1):
                                s = min(battery.capacity, s + battery.recharge)
                            a = int(s >= thr[int(cls[t + d])])
                            break
        if a:
            total += int(tables.rewards[k])
        soc = min(battery.capacity, soc - battery.sample_cost * a + battery.recharge)
    return total


@pytest.fixture(scope="module")
def days():
    return [compute_tables(generate_scene(s, T=4000, seed=i, spec=FieldSpec(60, 60, "powerlaw"))) for s in ("cloud", "storm") for i in range(2)]


@pytest.mark.parametrize("name", ["random", "greedy_nadir", "greedy_lateral", "greedy_radar", "greedy_window"])
@pytest.mark.parametrize("thresholds", [(100, 5, 5), (70, 40, 5), (100, 100, 20)])
def test_threshold_form_equals_plain_rule(days, name, thresholds):
    rule = default_rules()[name].with_thresholds(thresholds)
    totals, mix = run_rule(rule, days, B, day_seeds=[0, 1, 2, 3])
    for i, tb in enumerate(days):
        assert totals[i] == plain_rule(rule, tb, B, day_seed=i), (name, i)
    assert np.all(mix.sum(axis=1) == 4000)


def test_no_heuristic_beats_dp(days):
    opt = np.array([dp_optimum(t.best_reward("disk"), B)[100] for t in days])
    for rule in default_rules().values():
        for thr in [(100, 5, 5), (100, 100, 5), (5, 5, 5)]:
            r = rule.with_thresholds(thr) if rule.kind != "random" else rule
            totals, _ = run_rule(r, days, B)
            assert np.all(totals <= opt), rule.name


def test_capabilities_order_radar_over_lateral_over_nadir(days):
    rules = default_rules()
    tot = {n: run_rule(rules[n].with_thresholds((100, 100, 5)), days, B)[0].sum() for n in ("greedy_nadir", "greedy_lateral", "greedy_radar")}
    assert tot["greedy_radar"] > tot["greedy_lateral"] > tot["greedy_nadir"]


def test_random_samples_about_p_of_allowed_steps(days):
    rule = default_rules()["random"]
    _, mix = run_rule(rule, days[:2], B)
    share_on = mix[:, 1:].sum() / mix.sum()
    assert 0.17 < share_on < 0.21


def test_tuning_never_worse_than_default(days):
    rule = default_rules()["greedy_radar"]
    tuned, score = tune_thresholds(rule, days[:2], B, grid=(5, 50, 100))
    base = run_rule(rule, days[:2], B)[0].mean()
    assert score >= base and tuned.thresholds[2] == B.min_soc


def test_bad_rules():
    with pytest.raises(ValueError, match="kind"):
        HeuristicRule("x", "magic")
    with pytest.raises(ValueError, match="p must"):
        HeuristicRule("x", "random", p=1.5)


def test_window_rule_and_mpc_plan_over_the_tables_geometry():
    """The window heuristic looks R_L - R_P steps ahead of the geometry its tables were computed with
    (a sweep over geometry.lookahead_radius changes what it knows), and MPC plans that far."""
    from dataclasses import replace as dc_replace

    from dtlab.algos.heuristics import default_rules
    from dtlab.envs.geometry import Geometry
    from dtlab.envs.synthetic import generate_scene
    from dtlab.envs.tables import compute_tables

    scene = generate_scene("storm", T=3000, seed=5)
    small = compute_tables(scene, Geometry(primary_radius=10, lookahead_radius=12))
    assert small.visible_steps == 2 and compute_tables(scene).visible_steps == 73
    # (a better class d steps ahead changes the rule only while d < sample cost + its threshold:
    # a few steps, so a view of 2 steps is where the difference shows)
    rule = default_rules()["greedy_window"].with_thresholds((100, 5, 5))
    b = Battery()
    assert np.array_equal(rule.need(small, b), dc_replace(rule, visible_steps=2).need(small, b))
    assert not np.array_equal(rule.need(small, b), dc_replace(rule, visible_steps=73).need(small, b))
    from dtlab.algos.base import TrainContext
    from dtlab.algos.evaluate import day_input
    from dtlab.algos.registry import make_learner

    mpc = make_learner("mpc", {"scale_grid": [0.2]}, TrainContext([day_input(small, b, 0)], [], b, seed=0))
    assert mpc.horizon == 2
