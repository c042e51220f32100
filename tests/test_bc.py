"""Behavioural cloning: demonstrations against the DP expert, imitation on held-out states, the
fast action table against the plain network, stochastic acting, save/load."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dtlab.algos.base import DayInput
from dtlab.algos.bc import BCPlanner, demonstrations, make_mlp
from dtlab.algos.dp import solve_dp
from dtlab.algos.registry import get_planner
from dtlab.algos.trainer import evaluate_days, fit, mean_percent
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables


@pytest.fixture(scope="module")
def days():
    return [compute_tables(generate_scene("cloud", T=3000, seed=s)) for s in (11, 12, 13)]


@pytest.fixture(scope="module")
def trained(days, tmp_path_factory):
    run = tmp_path_factory.mktemp("bc")
    cfg = {"params": {"fraction": 0.05, "epochs": 6, "batch_size": 512, "lr": 0.003, "stochastic": False},
           "trainer": {"eval_every": 200}}
    return fit("bc", cfg, days[:2], days[2:], run, Battery(), seed=0)


def test_demonstrations_are_the_dp_expert_and_balanced(days):
    b = Battery()
    tb = days[0]
    t, s, y = demonstrations(tb, b, 0.05, True, np.random.default_rng(0), ties="off")
    A = solve_dp(tb.best_reward("disk"), b, values=True).action
    np.testing.assert_array_equal(y, A[t, s])  # ties: off is the DP table exactly
    assert (s >= b.min_soc).all() and (tb.best_class["disk"][t] >= 0).all()
    assert len(set(zip(t.tolist(), s.tolist()))) == len(t)  # each state at most once
    counts = np.bincount(tb.best_class["disk"][t], minlength=3)
    want = 0.05 * tb.T * b.n_soc / 3
    avail = np.bincount(tb.best_class["disk"][tb.best_class["disk"] >= 0], minlength=3) * (b.n_soc - b.min_soc)
    for k in range(3):  # a third each, or every state of a class that has fewer
        expect = min(want, avail[k])
        assert abs(counts[k] - expect) < 5 * np.sqrt(expect) + 1, (k, counts, expect)
    # soft / sample labels differ from the DP table only where both actions are optimal
    _, _, ys = demonstrations(tb, b, 0.05, True, np.random.default_rng(0), ties="soft")
    sol = solve_dp(tb.best_reward("disk"), b, values=True)
    d_off = sol.value[t + 1, np.minimum(100, s + 1)]
    d_on = sol.best_reward[t] + sol.value[t + 1, np.minimum(100, s - 4)]
    np.testing.assert_array_equal(ys == 0.5, d_on == d_off)
    np.testing.assert_array_equal(ys[d_on != d_off], y[d_on != d_off])


def test_imitates_expert_on_held_out_states(days, trained):
    """On a day never trained on, the net agrees with the expert's strict choices far above chance."""
    planner, _ = trained
    b = Battery()
    tb = days[2]
    sol = solve_dp(tb.best_reward("disk"), b, values=True)
    s = np.arange(b.n_soc)
    d_off = sol.value[1:, np.minimum(100, s + 1)]
    d_on = sol.best_reward[:, None] + sol.value[1:, np.clip(s - 4, 0, 100)]
    strict = (d_on != d_off) & (s[None, :] >= b.min_soc) & (tb.best_class["disk"][:, None] >= 0)
    expert = d_on > d_off
    pred = planner.action_table(DayInput(tb, b)).astype(bool)
    tpr = (pred & expert)[strict].sum() / (expert & strict).sum()
    tnr = (~pred & ~expert)[strict].sum() / (~expert & strict).sum()
    balanced = (tpr + tnr) / 2
    assert balanced > 0.8, (tpr, tnr)  # chance is 0.5
    assert mean_percent(evaluate_days(planner, [tb], b)) > 90


def test_fast_action_table_equals_plain_network(days):
    torch.manual_seed(0)
    net = make_mlp(13)
    b = Battery()
    tb = days[0]
    fast = BCPlanner(net, stochastic=False).logits(tb, b.n_soc)
    T = tb.T
    soc = np.repeat(np.arange(b.n_soc)[None, :], T, 0) / 100.0
    X = np.concatenate([soc[..., None], np.repeat(tb.scene_features()[:, None, :], b.n_soc, 1)], axis=-1)
    with torch.no_grad():
        plain = net(torch.from_numpy(X.reshape(-1, 13).astype(np.float32))).numpy().reshape(T, b.n_soc)
    np.testing.assert_allclose(fast, plain, atol=1e-5)


def test_rich_features_table_and_act_agree_with_the_plain_network(days):
    """``features: rich``: the table is the plain net on [SOC, scene features, rich columns], and
    acting on the world's observations (which gathers the rich columns by day and t) plays it."""
    from dtlab.envs.features import rich_features

    torch.manual_seed(2)
    net = make_mlp(18, init="he")
    b = Battery()
    tb = days[1]
    pl = BCPlanner(net, features="rich", stochastic=False)
    fast = pl.logits(tb, b.n_soc)
    soc = np.repeat(np.arange(b.n_soc)[None, :], tb.T, 0) / 100.0
    steps = np.concatenate([tb.scene_features(), rich_features(tb)], axis=1)
    X = np.concatenate([soc[..., None], np.repeat(steps[:, None, :], b.n_soc, 1)], axis=-1)
    with torch.no_grad():
        plain = net(torch.from_numpy(X.reshape(-1, 18).astype(np.float32))).numpy().reshape(tb.T, b.n_soc)
    np.testing.assert_allclose(fast, plain, atol=1e-5)
    exact = evaluate_days(pl, days, b)
    roll = evaluate_days(pl, days, b, path="rollout")
    assert [r.total_reward for r in roll] == [r.total_reward for r in exact]
    assert 0 < pl.action_table(DayInput(tb, b))[:, b.min_soc:].mean() < 1  # not a constant policy


def test_stochastic_acting_is_bernoulli_per_step(days):
    torch.manual_seed(1)
    pl = BCPlanner(make_mlp(13), stochastic=True, eval_seed=3)
    b = Battery()
    tb = days[0]
    a1 = pl.action_table(DayInput(tb, b, day_seed=5))
    np.testing.assert_array_equal(a1, pl.action_table(DayInput(tb, b, day_seed=5)))  # reproducible per day
    assert (a1 != pl.action_table(DayInput(tb, b, day_seed=6))).any()
    p = pl.probabilities(tb, b.n_soc)
    u = np.random.default_rng([3, 5, 0xBC]).random(tb.T)
    np.testing.assert_array_equal(a1, (u[:, None] < p).astype(np.int8))
    assert abs(a1.mean() - p.mean()) < 0.02


def test_save_load_round_trip(days, trained):
    planner, path = trained
    b = Battery()
    loaded = get_planner("bc", path)
    assert isinstance(loaded, BCPlanner) and not loaded.stochastic
    for d in days:
        np.testing.assert_array_equal(loaded.action_table(DayInput(d, b, 4)), planner.action_table(DayInput(d, b, 4)))
    st = BCPlanner.load(path, stochastic=True)
    st2 = BCPlanner.load(path, stochastic=True)
    assert [r.total_reward for r in evaluate_days(st, days, b)] == [r.total_reward for r in evaluate_days(st2, days, b)]
    (path.parent / "junk.pt").write_bytes(b"junk")
    with pytest.raises(ValueError, match="not a BC model"):
        BCPlanner.load(path.parent / "junk.pt")


def test_same_seed_same_model(days, tmp_path):
    cfg = {"params": {"fraction": 0.01, "epochs": 1}, "trainer": {"eval_every": None}}
    _, p1 = fit("bc", cfg, days[:1], [], tmp_path / "a", Battery(), seed=4)
    _, p2 = fit("bc", cfg, days[:1], [], tmp_path / "b", Battery(), seed=4)
    s1, s2 = torch.load(p1, weights_only=True)["state_dict"], torch.load(p2, weights_only=True)["state_dict"]
    assert all(torch.equal(s1[k], s2[k]) for k in s1)


def test_a_net_born_dead_is_drawn_again_and_a_live_one_is_kept(days):
    """A first draw whose output is constant on the demonstrations (a hidden layer with no active unit)
    is replaced by a later draw of the same generator; a first draw that is alive is kept exactly."""
    from dtlab.algos.base import TrainContext
    from dtlab.algos.bc import BC_PARAMS, BCLearner, dead_layer

    p = {k: f.default for k, f in BC_PARAMS.items()} | {"fraction": 0.05, "hidden": [2, 2]}
    redrawn = 0
    for seed in range(8):
        learner = BCLearner(p, TrainContext(days[:1], days[1:], Battery(), seed))
        X = learner.X
        torch.manual_seed(seed)
        first = make_mlp(X.shape[1], [2, 2], "he")
        with torch.no_grad():
            first_constant = bool(first(X).std() == 0)
            assert float(learner.net(X).std()) > 0  # the trained-from net can tell states apart
        assert (dead_layer(first, X) is not None) == first_constant  # the check is the constant-output truth
        if first_constant:
            redrawn += 1
            assert learner.stats["init_draws"] > 1
        else:
            assert learner.stats["init_draws"] == 1
            for a, b in zip(first.state_dict().values(), learner.net.state_dict().values()):
                assert torch.equal(a, b)
    assert redrawn >= 1  # the narrow net is born dead for some of these seeds


@pytest.mark.parametrize("schedule", ["constant", "cosine"])
def test_every_update_runs_at_its_scheduled_learning_rate(days, schedule):
    """Under ``lr_schedule: cosine`` the k-th of K planned minibatches runs Adam at
    ``lr · (1 + cos(π k / K)) / 2`` (from ``lr`` down to near 0), a function of the position alone, so a
    resumed learner sets the rate an uninterrupted one would; ``constant`` keeps ``lr``."""
    import math

    from dtlab.algos.base import TrainContext
    from dtlab.algos.bc import BC_PARAMS, BCLearner

    p = {k: f.default for k, f in BC_PARAMS.items()} | {"fraction": 0.05, "epochs": 3, "batch_size": 256,
                                                         "lr": 0.004, "lr_schedule": schedule}
    learner = BCLearner(p, TrainContext(days[:1], days[1:], Battery(), 0))
    K = learner.total_batches
    assert K >= 6
    seen = []
    for batch in learner.batches():
        seen.append(learner.opt.param_groups[0]["lr"])
        learner.update(batch)
    want = [0.004 * (0.5 * (1 + math.cos(math.pi * k / K)) if schedule == "cosine" else 1.0) for k in range(K)]
    assert seen == pytest.approx(want, rel=1e-12)
    if schedule == "cosine":
        assert seen[0] == 0.004 and 0 < seen[-1] < seen[K // 2] < seen[0]
        resumed = BCLearner(p, TrainContext(days[:1], days[1:], Battery(), 0))
        resumed.load_state_dict({**learner.state_dict(), "pos": K // 2})
        next(iter(resumed.batches()))
        assert resumed.opt.param_groups[0]["lr"] == pytest.approx(want[K // 2], rel=1e-12)
