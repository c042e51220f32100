"""Q-learning: the numba sweep against a plain-Python run of update rule (2), learning on one day,
the unvisited-state rule, save/load, and ε-greedy through the torchrl env against the numba run."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.dp import dp_optimum
from dtlab.algos.evaluate import play_action_table
from dtlab.algos.qlearning import N_BITS, QTablePlanner, egreedy_episode, greedy_policy, sweep_day
from dtlab.algos.registry import get_planner
from dtlab.algos.trainer import evaluate_days, fit, mean_percent
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables


@pytest.fixture(scope="module")
def days():
    """Three small synthetic cloud days (tables only)."""
    return [compute_tables(generate_scene("cloud", T=2500, seed=s)) for s in (1, 2, 3)]


def reference_sweep(Q, N, qbits, cls, rewards, T, b: Battery, alpha, gamma, harmonic):
    """Algorithm 3 and rule (2) written out literally, one state-action at a time."""
    for t in reversed(range(T)):
        for soc in range(b.capacity + 1):
            for a in (0, 1):
                if a == 1 and not soc >= b.min_soc:
                    continue  # sampling not allowed: that action is never executed
                sampled = a == 1 and cls[t] >= 0
                r = int(rewards[cls[t]]) if sampled else 0
                soc2 = min(b.capacity, soc - b.sample_cost * sampled + b.recharge)
                s = soc * 64 + int(qbits[t])
                if t == T - 1:
                    future = 0.0
                else:
                    s2 = soc2 * 64 + int(qbits[t + 1])
                    options = [Q[s2][0]] + ([Q[s2][1]] if soc2 >= b.min_soc else [])
                    future = max(options)
                N[s][a] += 1
                step = 1.0 / N[s][a] if harmonic else alpha
                Q[s][a] = Q[s][a] + step * (r + gamma * future - Q[s][a])


def _day(qbits, cls, b):
    """The kernels' day tuple of the base problem: the battery's recharge at every step, context 0."""
    T = len(qbits)
    return (np.asarray(qbits, np.int64), np.ascontiguousarray(cls), np.full(T, b.recharge, np.int64), np.zeros(T, np.int64))


@pytest.mark.parametrize("harmonic", [False, True])
def test_sweep_equals_plain_python_rule(harmonic):
    rng = np.random.default_rng(7)
    b = Battery(capacity=20, sample_cost=5, recharge=1, min_soc=5, start_soc=20)
    T = 40
    # few bit patterns so states repeat (the interesting case for a constant step size)
    qbits = rng.choice([0, 1, 3, 7, 39, 63], size=T).astype(np.int64)
    cls = np.where(qbits == 0, -1, rng.integers(0, 3, size=T)).astype(np.int8)
    rewards = np.array([1, 10, 100], dtype=np.int64)
    Q = np.zeros((b.n_soc * N_BITS, 2))
    N = np.zeros(Q.shape, dtype=np.int64)
    for _ in range(2):  # two sweeps: the second starts from a non-zero table
        sweep_day(Q, N, _day(qbits, cls, b), rewards, T, b.rule, 1, 0.4, 0.99, harmonic)
    Qr = [[0.0, 0.0] for _ in range(b.n_soc * 64)]
    Nr = [[0, 0] for _ in range(b.n_soc * 64)]
    for _ in range(2):
        reference_sweep(Qr, Nr, qbits, cls, rewards, T, b, 0.4, 0.99, harmonic)
    np.testing.assert_allclose(Q, np.array(Qr), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(N, np.array(Nr))


def test_sweep_on_a_scene_equals_plain_python():
    b = Battery()
    tb = compute_tables(generate_scene("storm", T=150, seed=4))
    args = (tb.qbits(), tb.best_class["disk"], tb.rewards, tb.T, b)
    Q = np.zeros((b.n_soc * N_BITS, 2))
    N = np.zeros(Q.shape, dtype=np.int64)
    sweep_day(Q, N, _day(*args[:2], b), args[2], args[3], b.rule, 1, 0.4, 0.99, False)
    Qr = [[0.0, 0.0] for _ in range(b.n_soc * 64)]
    Nr = [[0, 0] for _ in range(b.n_soc * 64)]
    reference_sweep(Qr, Nr, *args, 0.4, 0.99, False)
    np.testing.assert_allclose(Q, np.array(Qr), rtol=1e-12, atol=1e-12)


def test_trained_on_one_day_approaches_optimum_on_that_day(days, tmp_path):
    day = days[0]
    b = Battery()
    planner, _ = fit("qlearning", {"params": {"alpha": 0.02, "sweeps": 3}}, [day], [], tmp_path, b)
    total, _, _ = play_action_table(planner.action_table(DayInput(day, b)), DayInput(day, b))
    opt = int(dp_optimum(day.best_reward("disk"), b)[b.start_soc])
    assert total / opt > 0.95, total / opt


def test_sweep_generalises_and_beats_egreedy(days, tmp_path):
    b = Battery()
    sweep, _ = fit("qlearning", {"params": {"alpha": 0.02}}, days[:2], [], tmp_path / "s", b)
    eg, _ = fit("qlearning_egreedy", {"params": {"driver": "tables", "episodes": 2}}, days[:2], [], tmp_path / "e", b)
    s = mean_percent(evaluate_days(sweep, days[2:], b))
    e = mean_percent(evaluate_days(eg, days[2:], b))
    assert s > 85 and s > e, (s, e)
    # the sweep visits every SOC of every pattern it meets; ε-greedy leaves most states unvisited
    assert sweep.coverage(days[2])["grid_unvisited_share"] < eg.coverage(days[2])["grid_unvisited_share"]


def test_first_n_trains_on_a_prefix_only(days, tmp_path):
    b = Battery()
    full, _ = fit("qlearning", {"params": {"first_n": 2500}}, days[:1], [], tmp_path / "a", b)
    head, _ = fit("qlearning", {"params": {"first_n": 300}}, days[:1], [], tmp_path / "b", b)
    assert head.N.sum() == 300 * (b.n_soc + b.n_soc - b.min_soc)
    assert full.N.sum() == 2500 * (b.n_soc + b.n_soc - b.min_soc)
    ref = np.zeros_like(head.Q)
    sweep_day(ref, np.zeros(ref.shape, np.int64), _day(days[0].qbits(), days[0].best_class["disk"], b), days[0].rewards,
              300, b.rule, 1, 0.4, 0.99, False)
    np.testing.assert_array_equal(head.Q, ref)


def test_unvisited_rule():
    b = Battery()
    Q = np.zeros((b.n_soc * N_BITS, 2))
    N = np.zeros(Q.shape, dtype=np.int64)
    # pattern 5 (classes 0 and 2 in the disk) visited only at SOC 40, where sampling wins
    i = 40 * N_BITS + 5
    N[i] = 1
    Q[i] = (1.0, 2.0)
    pol, vis = greedy_policy(Q, N, b.n_soc, b.min_soc, True)
    assert vis.sum() == 1 and pol[i] == 1
    assert pol[90 * N_BITS + 5] == 1 and pol[10 * N_BITS + 5] == 1  # nearest visited SOC (40)
    assert pol[50 * N_BITS + 4] == 1  # unseen pattern with the high class: sample
    assert pol[50 * N_BITS + 3] == 0  # unseen pattern without it: off
    pol_off, _ = greedy_policy(Q, N, b.n_soc, b.min_soc, False)
    assert pol_off.sum() == 1


def test_save_load_round_trip(days, tmp_path):
    b = Battery()
    planner, path = fit("qlearning", {"params": {"alpha_grid": [0.4, 0.05]}}, days[:2], days[2:], tmp_path, b)
    assert path.suffix == ".npz" and path.exists()
    loaded = get_planner("qlearning", path)
    for d in days:
        np.testing.assert_array_equal(loaded.action_table(DayInput(d, b)), planner.action_table(DayInput(d, b)))
    assert [r.total_reward for r in evaluate_days(loaded, days, b)] == [r.total_reward for r in evaluate_days(planner, days, b)]
    with pytest.raises(ValueError, match="Q-learning model file"):
        (tmp_path / "junk.npz").write_bytes(b"junk")
        QTablePlanner.load(tmp_path / "junk.npz")


def test_egreedy_kernel_matches_plain_python():
    rng = np.random.default_rng(3)
    b = Battery()
    T = 300
    qbits = rng.choice([1, 7, 63], size=T).astype(np.int64)
    cls = rng.integers(0, 3, size=T).astype(np.int8)
    rewards = np.array([1, 10, 100], dtype=np.int64)
    u1, u2 = rng.random(T), rng.random(T)
    Q = np.zeros((b.n_soc * N_BITS, 2))
    N = np.zeros(Q.shape, dtype=np.int64)
    total, _ = egreedy_episode(Q, N, _day(qbits, cls, b), rewards, T, b.start_soc, b.rule, 1, (0.4, 0.99, False, 0.3),
                               (u1, u2))
    Qr = np.zeros_like(Q)
    soc, tot = b.start_soc, 0
    for t in range(T):
        s = soc * 64 + qbits[t]
        if u1[t] < 0.3:
            a = int(soc >= 5 and u2[t] < 0.5)
        else:
            a = int(soc >= 5 and Qr[s, 1] > Qr[s, 0])
        r = rewards[cls[t]] if a else 0
        soc2 = min(100, soc - 5 * a + 1)
        s2 = soc2 * 64 + (qbits[t + 1] if t + 1 < T else 0)
        fut = 0.0 if t == T - 1 else max(Qr[s2, 0], Qr[s2, 1] if soc2 >= 5 else -np.inf)
        Qr[s, a] += 0.4 * (r + 0.99 * fut - Qr[s, a])
        tot += r
        soc = soc2
    assert total == tot
    np.testing.assert_allclose(Q, Qr, rtol=1e-12)


def test_egreedy_through_env_applies_rule_2_to_what_the_env_did():
    """ε = 0.5 through the torchrl env (one row, one step per batch): every transition the env
    produced obeys the base rule on the day's tables, and the learner's table is rule (2) applied
    to those transitions in order, written out in plain Python (non-zero: samples were taken)."""
    from dtlab.algos.base import TrainContext
    from dtlab.algos.registry import make_learner

    b = Battery()
    day = compute_tables(generate_scene("cloud", T=400, seed=9))
    L = make_learner("qlearning_egreedy", {"epsilon": 0.5, "episodes": 1, "alpha": 0.4, "driver": "env", "num_envs": 1,
                                           "steps_per_batch": 1, "horizon": None},
                     TrainContext([day], [], b, seed=0, scenario="cloud"))
    Qr = np.zeros((b.n_soc * N_BITS, 2))
    samples = 0
    for batch in L.batches():
        td = batch["td"].reshape(-1)
        s, a = int(td["qstate"][0]), int(td["action"][0])
        nxt = td["next"]
        r, s2, done = float(nxt["reward"][0, 0]), int(nxt["qstate"][0]), bool(nxt["terminated"][0, 0])
        soc = s // N_BITS
        sampled = a == 1 and soc >= b.min_soc and r > 0
        samples += sampled
        assert s2 // N_BITS == min(100, soc - 5 * sampled + 1)
        assert r in ((1.0, 10.0, 100.0) if sampled else (0.0,))
        fut = 0.0 if done else max(Qr[s2, 0], Qr[s2, 1] if s2 // N_BITS >= b.min_soc else -np.inf)
        Qr[s, a] += 0.4 * (r + 0.99 * fut - Qr[s, a])
        L.update(batch)
    L.close()
    assert samples > 10 and np.abs(Qr).sum() > 0
    np.testing.assert_allclose(L.Q, Qr, rtol=1e-9, atol=1e-12)
