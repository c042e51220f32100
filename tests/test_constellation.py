"""The constellation variant against independent truth: a literal simulation of the shared-target
rule, an exhaustive joint search of two satellites on tiny scenes for the oracle bounds, PettingZoo's
own API tests, torchrl's spec checks and multi-agent modules, and bad input."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from dtlab.algos.base import DayInput  # noqa: E402
from dtlab.algos.variants.constellation.bounds import DayFormation, constellation_bounds, play_plans  # noqa: E402
from dtlab.algos.evaluate import evaluate_days  # noqa: E402
from dtlab.algos.registry import get_planner  # noqa: E402
from dtlab.algos.trainer import fit  # noqa: E402
from dtlab.envs import make_env  # noqa: E402
from dtlab.envs.battery import Battery  # noqa: E402
from dtlab.envs.variants.constellation import ConstellationOptions  # noqa: E402
from dtlab.envs.geometry import Geometry  # noqa: E402
from dtlab.envs.make import make_world  # noqa: E402
from dtlab.envs.scene import Scene  # noqa: E402
from dtlab.envs.synthetic import FieldSpec, generate_scene  # noqa: E402
from dtlab.envs.tables import compute_tables  # noqa: E402

SPEC = FieldSpec(scale_along=40.0, scale_cross=40.0)
PAIR = ConstellationOptions(2, (0, 40), (0, 0))


@pytest.fixture(scope="module")
def days():
    return [(s, compute_tables(s)) for s in (generate_scene("cloud", 1200, 201, k, SPEC, f"cloud-c{k}") for k in (1, 2, 3))]


# ---------------------------------------------------------------- the rule, written out literally
def literal_run(scene: Scene, c: ConstellationOptions, b: Battery, actions: np.ndarray, geometry: Geometry):
    """Plain-Python simulation of docs/constellation.md: ``(per-satellite totals, SOC trace (Tg, N),
    best remaining value in reach at the start of each step (Tg, N), -1 where nothing is in reach)``.
    A satellite flies exactly the scene's rows: over a row outside them it reaches nothing and does
    not charge."""
    T, W = scene.classes.shape
    R = geometry.primary_radius
    rewards = scene.spec.rewards
    disk = sorted(((dt, dj) for dt in range(-R, R + 1) for dj in range(-R, R + 1) if dt * dt + dj * dj <= R * R),
                  key=lambda o: (o[0] ** 2 + o[1] ** 2, o[0], o[1]))
    sampled: dict = {}  # pixel -> the satellites that sampled it
    soc = [b.start_soc] * c.n_satellites
    totals = [0.0] * c.n_satellites
    trace, seen = [], []

    def active(g, i):
        return 0 <= g - c.lags[i] < T

    def reach_of(g, i):
        t, col = g - c.lags[i], W // 2 + c.offsets[i]
        if not active(g, i):
            return []
        return [(t + dt, col + dj) for dt, dj in disk if 0 <= t + dt < T and 0 <= col + dj < W
                and scene.classes[t + dt, col + dj] < 3]

    def value_for(i):
        def value(px):  # another satellite's sample leaves rho of the reward
            return rewards[scene.classes[px]] * (c.revisit_value if sampled.get(px, set()) - {i} else 1.0)
        return value

    for g in range(actions.shape[0]):
        seen.append([max(map(value_for(i), reach_of(g, i)), default=-1.0) for i in range(c.n_satellites)])
        for i in range(c.n_satellites):
            reach = reach_of(g, i)
            if actions[g, i] and soc[i] >= b.min_soc and reach:
                value = value_for(i)
                if c.crosslink:
                    px = max(reach, key=value)  # max() keeps the first of equal values: the tie order
                else:
                    px = max(reach, key=lambda p: scene.classes[p])
                totals[i] += value(px)
                sampled.setdefault(px, set()).add(i)
                soc[i] = min(b.capacity, soc[i] - b.sample_cost + b.recharge)
            elif active(g, i):
                soc[i] = min(b.capacity, soc[i] + b.recharge)
        trace.append(list(soc))
    return np.array(totals), np.array(trace), np.array(seen)


@pytest.mark.parametrize("c,top_share", [
    (PAIR, 0.3), (ConstellationOptions(3, (0, 10, 20), (0, 0, 5), 0.0, True), 0.3),
    (ConstellationOptions(2, (0, 30), (0, 0), 0.0, False), 0.3), (ConstellationOptions(2, (0, 0), (-20, 20), 0.5, True), 0.3),
    (ConstellationOptions(2, (0, 15), (0, 0), 0.3, False), 0.3),
    # a rare top class: the satellites exhaust it, and the disk is searched for what remains
    (ConstellationOptions(3, (0, 2, 4), (0, 0, 0), 0.0, True), 0.0005), (ConstellationOptions(2, (0, 3), (0, 1), 0.6, True), 0.0005)])
def test_world_and_replay_match_the_literal_rule(c, top_share):
    rng = np.random.default_rng(sum(c.lags) + int(10 * c.revisit_value) + c.crosslink)
    scene = generate_scene("storm", 160, 201, 7, SPEC, "s")
    classes = np.where(scene.classes == 2, 1, scene.classes)  # the top class only where the draw puts it
    scene = Scene(np.where(rng.random(classes.shape) < top_share, 2, classes).astype(np.uint8), "storm", name="s")
    tb = compute_tables(scene)
    b = Battery(capacity=20, sample_cost=5, recharge=1, min_soc=5, start_soc=20)
    Tg = 160 + c.max_lag
    actions = (rng.random((Tg, c.n_satellites)) < 0.6).astype(np.int64)
    ref, trace, seen = literal_run(scene, c, b, actions, Geometry())
    # the world, stepped
    w = make_world("storm", 1, variant="constellation", days=[scene], battery=b, horizon=None,
                   observations=("observation", "soc_level", "t"),
                   **{k: getattr(c, k) for k in ("n_satellites", "lags", "offsets", "revisit_value", "crosslink")})
    w.start_row(0, 0, 0, Tg, b.start_soc)
    obs = w.observe()
    rmax = max(scene.spec.rewards)
    got = np.zeros(c.n_satellites)
    for g in range(Tg):
        if c.crosslink:  # the observed best remaining value in reach
            np.testing.assert_allclose(obs["observation"][0, :, 13] * rmax, np.maximum(seen[g], 0.0), atol=1e-5,
                                       err_msg=f"step {g}")
        out = obs = w.step(actions[g][None, :])
        got += out["reward"][0, :, 0]
        assert out["soc_level"][0].tolist() == trace[g].tolist(), g
    np.testing.assert_allclose(got, ref, rtol=1e-6)
    assert out["done"][0, 0] and out["terminated"][0, 0]
    # the oracle's replay of open-loop plans
    df = DayFormation.of(scene, tb, c)
    plans = np.repeat(actions.T[:, :, None], b.n_soc, axis=2).astype(np.int8)
    np.testing.assert_allclose(play_plans(df, plans, b)[0], ref, rtol=1e-9)


def test_memory_is_bounded_by_the_reach_window(days):
    w = make_world("cloud", 8, variant="constellation", days=days, n_satellites=3, lags=[0, 40, 80], offsets=[0, 0, 0])
    assert w.mem.shape == (8, 80 + 2 * 27 + 2, 3, 1)  # the rows any can still reach, per satellite, 55 columns
    long = make_world("cloud", 8, variant="constellation", days=[generate_scene("cloud", 5000, 201, 1)], n_satellites=3,
                      lags=[0, 40, 80], offsets=[0, 0, 0])
    assert long.mem.shape == w.mem.shape  # not the day's length


# ---------------------------------------------------------------- bounds against exhaustive search
def test_bounds_bracket_the_exact_joint_optimum():
    rng = np.random.default_rng(0)
    g = Geometry(primary_radius=1, lookahead_radius=2)
    b = Battery(capacity=10, sample_cost=5, recharge=1, min_soc=5, start_soc=10)
    strict = 0
    for trial in range(12):
        scene = Scene(rng.choice([0, 1, 2], size=(4, 5), p=[0.5, 0.3, 0.2]).astype(np.uint8), "cloud", name="tiny")
        tb = compute_tables(scene, g)
        for c in (ConstellationOptions(2, (0, 1), (0, 0), 0.0, True), ConstellationOptions(2, (0, 1), (0, 0), 0.0, False),
                  ConstellationOptions(2, (0, 2), (0, 1), 0.5, True)):
            df = DayFormation.of(scene, tb, c, g)
            bd = constellation_bounds(df, b)
            exact = max(play_plans(df, np.repeat(np.array(seq).reshape(2, df.Tg)[:, :, None], b.n_soc, 2).astype(np.int8),
                                   b)[0].sum() for seq in itertools.product((0, 1), repeat=2 * df.Tg))
            assert bd.lower - 1e-9 <= exact <= bd.upper + 1e-9, (trial, c, bd.lower, exact, bd.upper)
            assert bd.lower >= max(bd.singles) - 1e-9
            strict += bd.upper > exact + 1e-9
        # rho = 1: sampling takes nothing away, lower = upper
        bd = constellation_bounds(DayFormation.of(scene, tb, ConstellationOptions(2, (0, 1), (0, 0), 1.0, True), g), b)
        assert bd.lower == pytest.approx(bd.upper)
    assert strict > 0  # the upper bound is not always reached: the test can fail


def test_disjoint_reach_gives_lower_equal_upper(days):
    scene, tb = days[0]
    c = ConstellationOptions(2, (0, 0), (-60, 60), 0.0, True)  # tracks 120 px apart: the disks (R 27) never meet
    bd = constellation_bounds(DayFormation.of(scene, tb, c), Battery())
    assert bd.lower == pytest.approx(bd.upper) and bd.gap == pytest.approx(0.0)


# ---------------------------------------------------------------- planners
def _dis(days, c=PAIR):
    return [DayInput(t, Battery(), k, s, s.name, c) for k, (s, t) in enumerate(days)]


def test_planners_exact_path_equals_rollout_and_respect_the_upper_bound(days, tmp_path):
    dis = _dis(days)
    b = Battery()
    names = ["dp", "random", "greedy_radar", "greedy_window"]
    q, path = fit("qlearning", {"params": {"alpha": 0.05}, "trainer": {"tensorboard": False}},
                  [d for _, d in days[:2]], [], tmp_path / "q", b)
    planners = [get_planner(n, variant=PAIR) for n in names] + [get_planner("qlearning", path, variant=PAIR)]
    for p in planners:
        fast = evaluate_days(p, dis, b, variant=PAIR, path="play")
        slow = evaluate_days(p, dis, b, variant=PAIR, path="rollout")
        assert [r.total_reward for r in fast] == pytest.approx([r.total_reward for r in slow]), p.name
        assert all(r.total_reward <= r.dp_optimum + 1e-9 for r in fast), p.name
    dp = evaluate_days(get_planner("dp", variant=PAIR), dis, b, variant=PAIR)
    assert all(r.total_reward == pytest.approx(r.lower_bound) for r in dp)
    # with crosslink, skipping what was taken beats flying the same rule blind to it
    ind = evaluate_days(get_planner("greedy_window", variant=PAIR), dis, b, variant=PAIR)
    coord = evaluate_days(get_planner("greedy_window_coord", variant=PAIR), dis, b, variant=PAIR)
    assert sum(r.total_reward for r in coord) > sum(r.total_reward for r in ind)


def test_ippo_and_mappo_train_through_the_loop(days, tmp_path):
    dis = _dis(days)
    for m in ("ippo", "mappo"):
        cfg = {"params": {"num_envs": 8, "steps_per_batch": 32, "horizon": 400, "minibatch_size": 256},
               "trainer": {"max_frames": 2048, "eval_every": None, "eval_every_frames": 2048, "tensorboard": False}}
        p, path = fit(m, cfg, dis[:2], dis[2:], tmp_path / m, seed=0, variant=PAIR)
        again = get_planner(m, path, variant=PAIR)
        a = evaluate_days(p, dis[2:], Battery(), variant=PAIR)
        assert [r.total_reward for r in a] == [r.total_reward for r in evaluate_days(again, dis[2:], Battery(), variant=PAIR)]
        assert 0 <= a[0].total_reward <= a[0].dp_optimum
        summ = json.loads((tmp_path / m / "summary.json").read_text())
        assert summ["learner_centralised_critic"] == (m == "mappo")
        # the planner's numpy forward pass is the trained torch actor
        x = np.random.default_rng(0).uniform(-1, 1, (64, 2, 16)).astype(np.float32)
        with torch.no_grad():
            want = p.net(torch.from_numpy(x)).numpy()
        np.testing.assert_allclose(p.logits(x), want, rtol=1e-5, atol=1e-5)


def test_bc_of_the_joint_plan_records_the_oracle_and_imitates_it(days, tmp_path):
    from dtlab.algos.base import TrainContext
    from dtlab.algos.variants.constellation.bc_joint import _Recorder, joint_demonstrations
    from dtlab.algos.variants.constellation.planners import day_bounds, day_plans
    from dtlab.algos.evaluate import rollout

    dis = _dis(days)
    b = Battery()
    # the recorder plays the oracle's plan: the same totals as the plan's exact replay
    rec = _Recorder(1.0, 0, b.min_soc, b.capacity, np.random.default_rng(0))
    played = rollout(rec, dis[:2])
    assert [t for t, _m, _c in played] == pytest.approx([day_bounds(d).lower for d in dis[:2]])
    # without crosslink it skips the per-pixel dual (the upper bound's): the same plan
    nox = _dis(days, PAIR.replace(crosslink=False))
    plans = day_plans(nox[0])
    assert ("bounds", nox[0].variant, b) not in nox[0].tables._cache
    np.testing.assert_array_equal(plans, day_bounds(nox[0]).plans)
    # every kept state is one where a sample is allowed (SOC column >= min_soc), labelled by the plan
    X, y, stats = joint_demonstrations(TrainContext(train_days=dis[:2], val_days=[], battery=b, seed=0, variant=PAIR),
                                       0.5, 2, seed=0)
    assert len(y) == stats["demonstrations"] > 0 and stats["share_sample"] == pytest.approx(0.5)  # balanced
    assert (np.round(X[:, 0] * b.capacity) >= b.min_soc).all()
    cfg = {"params": {"fraction": 0.5, "batch_size": 512}, "trainer": {"max_iterations": 300, "eval_every": 150,
                                                                        "tensorboard": False}}
    p, path = fit("bc_joint", cfg, dis[:2], dis[2:], tmp_path / "bcj", seed=0, variant=PAIR)
    again = get_planner("bc_joint", path, variant=PAIR)
    a = evaluate_days(p, dis, b, variant=PAIR, path="rollout")
    assert [r.total_reward for r in a] == [r.total_reward for r in evaluate_days(again, dis, b, variant=PAIR)]
    assert all(r.total_reward <= r.dp_optimum + 1e-9 for r in a)
    # it imitates: on its demonstrations it agrees with the oracle far above the share of either label
    z = p.logits(X[:, None, :].repeat(2, axis=1))[:, 0]
    assert ((z[:, 1] > z[:, 0]) == (y == 1)).mean() > 0.75
    # and it flies its training days at more than 80 % of the oracle's plan
    oracle = sum(day_bounds(d).lower for d in dis[:2])
    assert sum(r.total_reward for r in a[:2]) > 0.8 * oracle


def test_rich_columns_follow_each_satellites_own_track(days, tmp_path):
    """``features: rich``: each satellite's observation gains the rich look-ahead columns of its own
    track at its own row (none within H off its pass), in the recorder and in the planner alike."""
    from dtlab.algos.variants.constellation.mappo import RichColumns
    from dtlab.algos.variants.constellation.planners import satellite_day
    from dtlab.envs.features import rich_features

    c = ConstellationOptions(2, (0, 20), (0, 30))
    dis = _dis(days, c)
    rc = RichColumns(dis)
    obs = np.zeros((len(dis), 2, 16), np.float32)
    T = dis[0].T
    for t in (-5, 0, 7, T - 1, T, T + 15):
        out = rc.append(obs, np.arange(len(dis)), np.full((len(dis), 2), t))
        assert out.shape == (len(dis), 2, 21)
        for k, d in enumerate(dis):
            for i in range(2):
                want = rich_features(satellite_day(d, i).tables)[t] if 0 <= t < d.T else [1, 1, 1, 0, 0]
                np.testing.assert_array_equal(out[k, i, 16:], want)
    assert not np.array_equal(rc.table[0, 0], rc.table[0, 1])  # two tracks (offset 30 px): two sets of columns
    cfg = {"params": {"fraction": 0.5, "batch_size": 512, "features": "rich"},
           "trainer": {"max_iterations": 100, "eval_every": 100, "tensorboard": False}}
    p, path = fit("bc_joint", cfg, dis[:2], dis[2:], tmp_path / "rich", seed=0, variant=c)
    assert p.arch["n_obs"] == 21 and "local_t" in p.required_observations()
    again = get_planner("bc_joint", path, variant=c)
    a = evaluate_days(p, dis, Battery(), variant=c, path="rollout")
    assert [r.total_reward for r in a] == [r.total_reward for r in evaluate_days(again, dis, Battery(), variant=c)]


def test_ippo_and_mappo_read_the_rich_columns_of_the_day_the_env_plays(days, tmp_path):
    """``features: rich`` in IPPO / MAPPO: in the training batches both networks read each
    satellite's observation with the rich columns of its own track at its own row of the day the
    env plays (checked against ``rich_features`` of that day's track, none within H off the pass);
    the trained model's planner appends the same columns, and a saved model plays as the trained one."""
    from dtlab.algos.base import TrainContext
    from dtlab.algos.schema import check_section
    from dtlab.algos.variants.constellation.mappo import GROUP, PARAMS, MAPPOLearner
    from dtlab.algos.variants.constellation.planners import satellite_day
    from dtlab.envs.features import rich_features

    c = ConstellationOptions(2, (0, 20), (0, 30))
    dis = _dis(days, c)
    params = check_section({"num_envs": 4, "horizon": 300, "features": "rich"}, PARAMS, "params")
    lr = MAPPOLearner("mappo", params, TrainContext(train_days=dis, val_days=[], battery=Battery(), seed=0, variant=c))
    env = lr._train_env(0)
    td = env.rollout(60, lr.actor)
    x = td[GROUP, "observation_rich"].numpy()
    assert x.shape[-1] == 21 and np.array_equal(x[..., :16], td[GROUP, "observation"].numpy())
    day, local_t = td["day"].numpy().reshape(x.shape[:2]), td[GROUP, "local_t"].numpy()
    tables = {(k, i): rich_features(satellite_day(d, i).tables) for k, d in enumerate(dis) for i in range(2)}
    seen_off = 0
    for b, s, i in itertools.product(range(x.shape[0]), range(x.shape[1]), range(2)):
        k, t = int(day[b, s]), int(local_t[b, s, i])
        on = 0 <= t < dis[k].T
        seen_off += not on
        np.testing.assert_array_equal(x[b, s, i, 16:], tables[k, i][t] if on else [1, 1, 1, 0, 0])
    assert len(set(day.ravel())) > 1  # rows of several days
    assert seen_off > 0  # the lagging satellite's rows before its pass
    assert lr.critic(td.clone())[GROUP, "state_value"].shape == (*x.shape[:3], 1)  # the critic reads them too
    for m in ("ippo", "mappo"):
        cfg = {"params": {"num_envs": 8, "steps_per_batch": 32, "horizon": 400, "minibatch_size": 256, "features": "rich"},
               "trainer": {"max_frames": 2048, "eval_every": None, "eval_every_frames": 2048, "tensorboard": False}}
        p, path = fit(m, cfg, dis[:2], dis[2:], tmp_path / m, seed=0, variant=c)
        assert p.arch["n_obs"] == 21 and "local_t" in p.required_observations()
        again = get_planner(m, path, variant=c)
        a = evaluate_days(p, dis, Battery(), variant=c, path="rollout")
        assert [r.total_reward for r in a] == [r.total_reward for r in evaluate_days(again, dis, Battery(), variant=c)]


def test_ippo_starts_from_the_cloned_joint_plan(days, tmp_path):
    """``bc_pretrain`` clones the oracle's plan into the actor before PPO; during ``critic_warmup``
    batches only the critic learns, so the actor is still the clone afterwards."""
    from dtlab.algos.base import TrainContext
    from dtlab.algos.variants.constellation.bc_joint import joint_demonstrations

    dis = _dis(days)
    b = Battery()
    X, y, _ = joint_demonstrations(TrainContext(train_days=dis[:2], val_days=[], battery=b, seed=0, variant=PAIR), 0.5, 2,
                                   seed=0)
    agree, logits = {}, {}
    for warm in (0, 2, 5):
        cfg = {"params": {"num_envs": 8, "steps_per_batch": 32, "horizon": 400, "minibatch_size": 256, "bc_pretrain": 300,
                          "bc_fraction": 0.5, "critic_warmup": warm},
               "trainer": {"max_frames": 1024, "eval_every": None, "eval_every_frames": 1024, "tensorboard": False,
                           "select": "last"}}
        p, _ = fit("ippo", cfg, dis[:2], dis[2:], tmp_path / f"w{warm}", seed=0, variant=PAIR)
        z = logits[warm] = p.logits(X[:, None, :].repeat(2, axis=1))[:, 0]
        agree[warm] = ((z[:, 1] > z[:, 0]) == (y == 1)).mean()
        summ = json.loads((tmp_path / f"w{warm}" / "summary.json").read_text())
        assert summ["learner_bc_demonstrations"] == len(y)
    assert agree[2] > 0.75  # the clone, untouched by PPO (its 2 batches were critic-only):
    np.testing.assert_array_equal(logits[2], logits[5])  # the same actor as with a longer warm-up
    assert np.abs(logits[0] - logits[2]).max() > 1e-4  # without the warm-up PPO's steps moved it


# ---------------------------------------------------------------- torchrl
def test_multiagent_env_specs_and_torchrl_modules(days):
    from tensordict.nn import TensorDictModule
    from torchrl.modules import MaskedCategorical, MultiAgentMLP, ProbabilisticActor
    from torchrl.objectives import ClipPPOLoss, ValueEstimators

    env = make_env("cloud", batch_size=4, variant="constellation", days=days, n_satellites=3, lags=[0, 40, 80],
                   offsets=[0, 0, 0], horizon=300, seed=0)
    check_env_specs(env)
    assert env.action_key == ("agents", "action") and env.reward_key == ("agents", "reward")
    n_obs = env.observation_spec["agents", "observation"].shape[-1]
    actor = ProbabilisticActor(
        TensorDictModule(MultiAgentMLP(n_obs, 2, 3, centralised=False, share_params=True, depth=1, num_cells=16),
                         in_keys=[("agents", "observation")], out_keys=[("agents", "logits")]),
        in_keys={"logits": ("agents", "logits"), "mask": ("agents", "action_mask")}, out_keys=[("agents", "action")],
        distribution_class=MaskedCategorical, return_log_prob=True, log_prob_key=("agents", "sample_log_prob"))
    critic = TensorDictModule(MultiAgentMLP(n_obs, 1, 3, centralised=True, share_params=True, depth=1, num_cells=16),
                              in_keys=[("agents", "observation")], out_keys=[("agents", "state_value")])
    loss = ClipPPOLoss(actor, critic)
    loss.set_keys(reward=("agents", "reward"), action=("agents", "action"), sample_log_prob=("agents", "sample_log_prob"),
                  value=("agents", "state_value"), done=("agents", "done"), terminated=("agents", "terminated"))
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    with torch.no_grad():
        td = env.rollout(40, actor, break_when_any_done=False)
    assert td["next", "agents", "reward"].shape == (4, 40, 3, 1)
    # the team reward is copied to every agent
    r = td["next", "agents", "reward"]
    assert torch.equal(r[..., 0, :], r[..., 1, :]) and torch.equal(r[..., 0, :], r[..., 2, :])
    with torch.no_grad():
        loss.value_estimator(td, params=loss.critic_network_params, target_params=loss.target_critic_network_params)
    out = loss(td.reshape(-1))
    (out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]).backward()
    # own rewards sum to the team reward
    own = make_env("cloud", batch_size=4, variant="constellation", days=days, n_satellites=3, lags=[0, 40, 80],
                   offsets=[0, 0, 0], horizon=300, seed=0, shared_reward=False)
    with torch.no_grad():
        td2 = own.rollout(40, actor, break_when_any_done=False)
    assert td2["next", "agents", "reward"].shape == (4, 40, 3, 1)
    team, own = (make_env("cloud", batch_size=4, variant="constellation", days=days, n_satellites=3, lags=[0, 40, 80],
                          offsets=[0, 0, 0], horizon=300, seed=1, shared_reward=shared) for shared in (True, False))
    a, b = team.reset(), own.reset()
    assert torch.equal(a["agents", "observation"], b["agents", "observation"])  # the same rows
    sampled = False
    for k in range(60):  # the same actions in both: the team reward is the sum of the own ones, in every agent
        act = torch.tensor([[(k + i + j) % 2 for i in range(3)] for j in range(4)])
        a["agents", "action"], b["agents", "action"] = act, act.clone()
        (sa, a), (sb, b) = team.step_and_maybe_reset(a), own.step_and_maybe_reset(b)
        ra, rb = sa["next", "agents", "reward"], sb["next", "agents", "reward"]
        assert torch.equal(ra, rb.sum(1, keepdim=True).expand_as(ra)), k
        sampled |= bool((rb > 0).any())
    assert sampled


# ---------------------------------------------------------------- PettingZoo
def test_pettingzoo_api_seed_and_torchrl_wrapper(days):
    from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from dtlab.envs import constellation_v0

    kw = dict(days=[s for s, _ in days], n_satellites=3, lags=[0, 10, 20], offsets=[0, 0, 30], horizon=200)
    parallel_api_test(constellation_v0.parallel_env(**kw), num_cycles=250)
    parallel_seed_test(lambda: constellation_v0.parallel_env(**kw), num_cycles=150)
    api_test(constellation_v0.env(**kw), num_cycles=250)
    assert constellation_v0.parallel_env(**kw).possible_agents == ["sat_0", "sat_1", "sat_2"]
    raw = constellation_v0.raw_env(**kw)
    raw.reset(seed=1)
    assert raw.agent_selection == "sat_0"
    check_env_specs(PettingZooWrapper(constellation_v0.parallel_env(**kw), use_mask=True))
    # the same world: parallel steps give what the world gives
    env = constellation_v0.parallel_env(**{**kw, "mode": "eval", "horizon": None})
    obs, _ = env.reset(seed=0)
    total, steps = 0.0, 0
    while env.agents:
        obs, rew, term, trunc, info = env.step({a: int(obs[a]["action_mask"][1]) for a in env.agents})
        total += rew["sat_0"]
        steps += 1
    assert steps == days[0][1].T + 20 and term["sat_0"] and not trunc["sat_0"]
    assert total > 0


# ---------------------------------------------------------------- wide scenes and bad input
def test_wide_scenes_and_cli(tmp_path, capsys):
    from dtlab.cli import main

    assert main(["scenes", "make", "--scenario", "storm", "--steps", "600", "--width", "1001", "--out", str(tmp_path)]) == 0
    path = capsys.readouterr().out.strip().splitlines()[-1]
    assert main(["scenes", "info", path]) == 0 and json.loads(capsys.readouterr().out)["width"] == 1001
    args = ["solve", "--scene", path, "--variant", "constellation", "--lags", "0,0", "--offsets", "-300,300", "--method", "dp",
            "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lower_bound"] == out["upper_bound"] == out["total_reward"]  # 600 px apart: disjoint reach
    for bad, msg in ((["--lags", "0,40", "--offsets", "0"], "one per satellite"), (["--lags", "0,-1"], "integers >= 0"),
                     (["--lags", "0,0", "--offsets", "0,600"], "outside the scene"),
                     (["--revisit-value", "2"], "[0, 1]"), (["--n-satellites", "0"], "integer >= 1")):
        code = None
        try:
            code = main(["solve", "--scene", path, "--variant", "constellation", "--method", "dp", *bad])
        except SystemExit as exc:
            code = exc.code
        err = capsys.readouterr().err
        assert code == 2 and msg in err and err.count("\n") == 1, (bad, err)


def test_bad_options_name_the_option(days):
    s = [days[0][0]]
    for kw, msg in ((dict(n_satellites=0), "n_satellites"), (dict(n_satellites=2, lags=[0], offsets=[0, 0]), "lags"),
                    (dict(n_satellites=2, lags=[0, -3]), "lags"), (dict(n_satellites=2, offsets=[0, 101]), "offsets"),
                    (dict(revisit_value=1.5), "revisit_value"), (dict(crosslink="yes"), "crosslink")):
        with pytest.raises(ValueError, match=msg):
            make_env("cloud", days=s, variant="constellation", **kw)
    with pytest.raises(ValueError, match="belongs to the 'constellation' variant"):
        make_env("cloud", days=s, lags=[0, 40])


@pytest.mark.slow
def test_ippo_initial_policy_and_charge_shaping(days):
    """``init_sample_prob`` sets the actor torchrl runs (MultiAgentMLP keeps its weights in
    ``params``), and ``shaping`` adds gamma g(SOC') - g(SOC) of each agent's own charge."""
    from dtlab.algos.base import TrainContext
    from dtlab.algos.mpc import value_of_charge
    from dtlab.algos.registry import make_learner
    from dtlab.envs import variants

    b = Battery()
    dis = _dis(days)
    p = {"num_envs": 4, "steps_per_batch": 16, "horizon": 200, "init_sample_prob": 0.1, "shaping": "value_of_charge",
         "gamma": 0.99}
    learner = make_learner("ippo", p, TrainContext(dis[:2], [], b, seed=0, variant=PAIR))
    x = torch.from_numpy(np.random.default_rng(1).uniform(-1, 1, (256, 2, 16)).astype(np.float32))
    with torch.no_grad():
        prob = torch.softmax(learner.actor_net(x), -1)[..., 1]
    assert prob.min() > 0.09 and prob.max() < 0.11
    g = value_of_charge(dis[:2], b, variant=variants.options("base"))
    assert g[-1] > g[0] == 0.0
    batch = next(iter(learner.batches())).exclude("collector")
    r0 = batch["next", "agents", "reward"].clone()
    learner._shape_rewards(batch)
    soc = np.rint(batch["agents", "observation"][..., 0].numpy() * b.capacity).astype(int)
    nsoc = np.rint(batch["next", "agents", "observation"][..., 0].numpy() * b.capacity).astype(int)
    term = batch["next", "agents", "terminated"][..., 0].numpy()
    want = r0[..., 0].numpy() + 0.99 * np.where(term, 0.0, g[nsoc]) - g[soc]
    np.testing.assert_allclose(batch["next", "agents", "reward"][..., 0].numpy(), want, rtol=1e-5, atol=1e-4)
    assert (soc != nsoc).any()  # the check saw the charge move


@pytest.mark.heavy
@pytest.mark.slow  # an example script in a subprocess, as the other example scripts' tests (make test-slow)
def test_mappo_example_script_runs(tmp_path):
    """examples/train_mappo.py, as a user runs it: trains, evaluates, last line the percent of the upper bound."""
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "RL_LOGGING_LEVEL": "WARNING"}
    r = subprocess.run([sys.executable, str(root / "examples" / "train_mappo.py"), "--frames", "2048", "--quick",
                        "--eval-split", "val", "--scenario", "storm"], capture_output=True, text=True, timeout=600,
                       env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    key, val = r.stdout.strip().splitlines()[-1].split(":")
    assert key == "percent_of_upper_bound" and 0.0 <= float(val) <= 100.0
