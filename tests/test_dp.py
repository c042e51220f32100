"""The DP oracle against exhaustive search, its own replay and a plain numpy DP."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from dtlab.algos.dp import dp_numpy, dp_optimum, solve_dp
from dtlab.envs.battery import Battery


def brute_force(best: np.ndarray, battery: Battery, start: int) -> int:
    """Best total over all 2**T action sequences, simulated literally with the battery rule."""
    T = best.shape[0]
    top = 0
    for seq in itertools.product((0, 1), repeat=T):
        soc, total, ok = start, 0, True
        for t, a in enumerate(seq):
            if a and soc < battery.min_soc:
                ok = False
                break
            total += a * best[t]
            soc = min(battery.capacity, soc - battery.sample_cost * a + battery.recharge)
        if ok:
            top = max(top, total)
    return top


@pytest.mark.parametrize("T", [1, 5, 9, 13])
def test_dp_equals_exhaustive_search(T, rng):
    # a small battery makes the constraint bind within a few steps
    battery = Battery(capacity=12, sample_cost=5, recharge=1, min_soc=5, start_soc=12)
    for trial in range(3):
        best = rng.choice([0, 1, 10, 100], size=T)
        sol = solve_dp(best, battery)
        for start in (0, 4, 5, 8, 12):
            assert sol.optimum(start) == brute_force(best, battery, start), (T, trial, start)


def test_dp_paper_battery_exhaustive(rng):
    battery = Battery()
    best = rng.choice([1, 10, 100], size=14)
    sol = solve_dp(best, battery)
    for start in (0, 5, 9, 13, 50, 100):
        assert sol.optimum(start) == brute_force(best, battery, start)


def test_action_table_replay_gives_value(rng):
    battery = Battery()
    best = rng.choice([0, 1, 10, 100], size=5000, p=[0.05, 0.6, 0.3, 0.05])
    sol = solve_dp(best, battery)
    for start in (0, 5, 37, 100):
        total, acts, socs = sol.replay(start)
        assert total == sol.optimum(start)
        # the replayed trajectory obeys the battery rule
        assert np.all(socs[acts == 1] >= battery.min_soc)
        nxt = np.minimum(battery.capacity, socs[:-1].astype(int) - 5 * acts[:-1] + 1)
        assert np.array_equal(nxt, socs[1:])


BATTERIES = [
    Battery(),
    Battery(capacity=50, sample_cost=3, recharge=2, min_soc=5, start_soc=50),  # recharge > 1, cost < min_soc
    Battery(capacity=200, sample_cost=8, recharge=1, min_soc=7, start_soc=200),  # min_soc < cost
    Battery(capacity=7, sample_cost=5, recharge=1, min_soc=6, start_soc=7),  # tiny: almost every state is boundary
]


@pytest.mark.parametrize("battery", BATTERIES)
def test_value_only_tables_and_numpy_dp_agree(rng, battery):
    best = rng.choice([0, 1, 10, 100], size=3000)
    sol = solve_dp(best, battery, values=True)
    ref = dp_numpy(best, battery)
    assert np.array_equal(dp_optimum(best, battery), ref)
    assert np.array_equal(sol.start_values, ref) and np.array_equal(sol.value[0], ref)
    assert sol.action.dtype == np.int8 and solve_dp(best, battery).value is None
    # the action table is the argmax of the value table (ties to off), step by step
    V, A, b = sol.value.astype(np.int64), sol.action, battery
    s = np.arange(b.n_soc)
    off = V[1:, np.minimum(b.capacity, s + b.recharge)]
    on = np.where(s >= b.min_soc, best[:, None] + V[1:, np.clip(s - b.sample_cost + b.recharge, 0, b.capacity)], -1)
    assert np.array_equal(V[:-1], np.maximum(off, on))
    assert np.array_equal(A, (on > off).astype(np.int8))


def test_large_totals_use_int64(rng):
    best = np.full(30_000, 1_000_000)  # totals beyond int32
    assert dp_optimum(best)[100] == dp_numpy(best)[100] > 2**31


def test_bad_input():
    with pytest.raises(ValueError):
        solve_dp(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        Battery(min_soc=2)  # would let SOC go negative
