"""The constellation's pair bound against independent truth: the exhaustive joint search of the
Lagrangian tests on tiny scenes, a plain enumeration of the relaxed problem it solves, and the
cases where it must equal the sum of the single optima."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from dtlab.algos.variants.constellation.bounds import DayFormation, constellation_bounds, single_optima
from dtlab.algos.variants.constellation.pair_bound import (
    evaluate_owner,
    owner_bound,
    owner_team_bound,
    pair_bound,
    pair_rows,
    paired_bound,
)
from dtlab.envs.rules import base_step
from dtlab.envs.scene import Scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.constellation import ConstellationOptions
from tests.test_constellation_lagrangian import BAT, TINY, exact_optimum

PAIRS = (ConstellationOptions(2, (0, 1), (0, 0), 0.0, True), ConstellationOptions(2, (0, 2), (0, 0), 0.0, True),
         ConstellationOptions(2, (0, 1), (0, 0), 0.0, False), ConstellationOptions(2, (0, 0), (0, 0), 0.5, True),
         ConstellationOptions(2, (0, 3), (0, 0), 0.5, False))


def scenes(n: int, rows: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):  # few pixels of the best class (reward 100): the ones the pair competes for
        yield Scene(rng.choice([0, 1, 2], size=(rows, 5), p=[0.6, 0.28, 0.12]).astype(np.uint8), "cloud", name="tiny")


def day(scene, c):
    return DayFormation.of(scene, compute_tables(scene, TINY), c, TINY)


@pytest.fixture(scope="module")
def pair_cases():
    out = []
    for scene, c in itertools.product(scenes(10), PAIRS):
        df = day(scene, c)
        out.append((df, exact_optimum(df, BAT), sum(single_optima(df, BAT)), pair_bound(df, BAT, 0, 1)))
    return out


def test_pair_bound_holds_the_exact_optimum_and_tightens(pair_cases):
    """``exact <= pair bound <= sum of the single optima`` on every tiny pair (lags below and above
    the reach, with and without crosslink, rho 0 and 0.5); below the sum where the optimum is."""
    tighter = below = 0
    for df, exact, total, bound in pair_cases:
        assert exact - 1e-9 <= bound <= total + 1e-9, (df.constellation, exact, bound, total)
        below += exact < total - 1e-9
        tighter += bound < total - 1e-9
    assert below >= 10 and tighter >= below // 2, (below, tighter)  # it tightens most of the open cases


def relaxed_by_enumeration(df, a: int, b: int) -> float:
    """The relaxed problem written plainly: every pair of row action sequences, every owner per
    run, the battery by :func:`dtlab.envs.rules.base_step`."""
    top, red, start = pair_rows(df, a, b)
    T = top.shape[0]
    runs = sorted(set(start.tolist()))
    cap, cost, min_soc = BAT.rule
    rec = [df.recharge(i)[np.arange(T) + int(df.lags[i])] for i in (a, b)]
    best = 0.0
    for acts in itertools.product((0, 1), repeat=2 * T):
        for owners in itertools.product((0, 1), repeat=len(runs)):
            own = dict(zip(runs, owners))
            soc, total = [BAT.start_soc, BAT.start_soc], 0.0
            for t in range(T):
                for k in (0, 1):
                    r = top[t] if own[int(start[t])] == k else red[t]
                    soc[k], earned, _ = base_step(soc[k], acts[k * T + t], r, cap, cost, int(rec[k][t]), min_soc)
                    total += earned
            best = max(best, total)
    return best


def test_the_kernel_solves_the_relaxed_problem(pair_cases):
    for df, _exact, _total, bound in pair_cases[:12]:
        assert bound == pytest.approx(relaxed_by_enumeration(df, 0, 1)), df.constellation


def test_pair_bound_is_the_sum_of_the_optima_where_nothing_is_shared():
    """``rho = 1`` (a sample takes nothing from the other satellite), and a reach whose top class
    is never a single pixel (the second pixel is worth the first)."""
    for scene in scenes(4):
        for c in (ConstellationOptions(2, (0, 1), (0, 0), 1.0, True), ConstellationOptions(2, (0, 2), (0, 0), 1.0, False)):
            df = day(scene, c)
            assert pair_bound(df, BAT, 0, 1) == pytest.approx(sum(single_optima(df, BAT)))
    clear = Scene(np.zeros((5, 5), np.uint8), "cloud", name="clear")
    df = day(clear, ConstellationOptions(2, (0, 1), (0, 0), 0.0, True))
    assert pair_bound(df, BAT, 0, 1) == pytest.approx(sum(single_optima(df, BAT)))


def test_team_bound_pairs_satellites_on_shared_tracks():
    """Three satellites, two on one track: the team bound is the pair's bound plus the third one's
    optimum, never below the exhaustive joint optimum; satellites on different tracks are not paired."""
    for scene in scenes(3, rows=3, seed=1):
        df = day(scene, ConstellationOptions(3, (0, 1, 0), (0, 0, 1), 0.0, True))
        singles = single_optima(df, BAT)
        bound, pairs = paired_bound(df, BAT, singles)
        assert all(df.cols[i] == df.cols[j] for i, j in pairs) and (0, 2) not in pairs and (1, 2) not in pairs
        assert exact_optimum(df, BAT) - 1e-9 <= bound <= sum(singles) + 1e-9
        assert bound == pytest.approx(min(sum(singles), pair_bound(df, BAT, 0, 1) + singles[2]))
    with pytest.raises(ValueError, match="different tracks"):
        pair_bound(df, BAT, 0, 2)


def test_owner_bound_on_one_track_trios_holds_the_exact_optimum_at_any_prices():
    """The priced run ownership (and, with the crosslink, the runner-up role per sub-run) of three
    satellites on one track: at the prices it reports (the bound is the dual's value there) and at
    random prices, never below the exhaustive joint optimum; the team bound is the least of it and
    the pair matching."""
    rng = np.random.default_rng(3)
    tighter = 0
    for scene in scenes(4, rows=3, seed=2):
        for c in (ConstellationOptions(3, (0, 1, 1), (0, 0, 0), 0.0, True), ConstellationOptions(3, (0, 1, 2), (0, 0, 0), 0.0, True),
                  ConstellationOptions(3, (0, 0, 1), (0, 0, 0), 0.5, False)):
            df = day(scene, c)
            exact, singles = exact_optimum(df, BAT), single_optima(df, BAT)
            lower = constellation_bounds(df, BAT).lower
            bound, lam = owner_bound(df, BAT, [0, 1, 2], lower, iterations=100)
            assert exact - 1e-6 <= bound <= sum(singles) + 1e-9, (c, exact, bound)
            assert evaluate_owner(df, BAT, [0, 1, 2], lam) == pytest.approx(bound, abs=1e-9)
            for _ in range(5):
                assert evaluate_owner(df, BAT, [0, 1, 2], rng.uniform(0, 120, lam.shape)) >= exact - 1e-6
            team, owners, paired, pairs = owner_team_bound(df, BAT, singles, lower, iterations=100)
            assert (paired, pairs) == paired_bound(df, BAT, singles)
            assert team == pytest.approx(min(bound, paired)) and list(owners) == [int(df.cols[0])]
            full = constellation_bounds(df, BAT, owner_iterations=100)
            assert full.owner == pytest.approx(team) and full.upper <= team + 1e-9 and full.paired == paired
            tighter += bound < paired_bound(df, BAT, singles)[0] - 1e-6
    assert tighter >= 1  # somewhere the priced ownership of all three beats one pair plus a single optimum
