"""The constellation's Lagrangian upper bound against independent truth: an exhaustive joint search of
two and three satellites on tiny scenes, random multipliers, and the cases where the bounds must meet."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from dtlab.algos.variants.constellation.bounds import DayFormation, constellation_bounds, play_plans, single_optima
from dtlab.algos.variants.constellation.lagrangian import RankedLists, evaluate_dual, lagrangian_bound
from dtlab.envs.battery import Battery
from dtlab.envs.geometry import Geometry
from dtlab.envs.scene import Scene
from dtlab.envs.synthetic import FieldSpec, generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.constellation import ConstellationOptions

TINY = Geometry(primary_radius=1, lookahead_radius=2)
BAT = Battery(capacity=10, sample_cost=5, recharge=1, min_soc=5, start_soc=10)


def exact_optimum(df: DayFormation, b: Battery) -> float:
    """Every open-loop joint action sequence replayed through the step rule (the policies of a
    deterministic day): the joint optimum."""
    N, Tg = df.constellation.n_satellites, df.Tg
    return max(play_plans(df, np.repeat(np.array(seq).reshape(N, Tg)[:, :, None], b.n_soc, 2).astype(np.int8), b)[0].sum()
               for seq in itertools.product((0, 1), repeat=N * Tg))


def tiny_cases():
    rng = np.random.default_rng(0)
    forms2 = (ConstellationOptions(2, (0, 1), (0, 0), 0.0, True), ConstellationOptions(2, (0, 1), (0, 0), 0.0, False),
              ConstellationOptions(2, (0, 2), (0, 1), 0.5, True))
    forms3 = (ConstellationOptions(3, (0, 1, 1), (0, 0, 1), 0.0, True), ConstellationOptions(3, (0, 0, 1), (0, 1, 0), 0.0, False))
    for trial in range(12):
        scene = Scene(rng.choice([0, 1, 2], size=(4, 5), p=[0.5, 0.3, 0.2]).astype(np.uint8), "cloud", name="tiny")
        for c in forms2:
            yield scene, c
        if trial < 3:
            small = Scene(scene.classes[:3], "cloud", name="tiny3")
            for c in forms3:
                yield small, c


@pytest.fixture(scope="module")
def tiny():
    out = []
    for scene, c in tiny_cases():
        df = DayFormation.of(scene, compute_tables(scene, TINY), c, TINY)
        bd = constellation_bounds(df, BAT)
        out.append((df, bd, exact_optimum(df, BAT)))
    return out


def test_lagrangian_bound_holds_the_exact_optimum_and_tightens(tiny):
    """The per-step prices (with or without crosslink: lagrangian.py)."""
    tighter = 0
    for df, bd, exact in tiny:
        res = lagrangian_bound(df, BAT, bd.lower, iterations=300)
        c = df.constellation
        assert res.history[0] == pytest.approx(sum(bd.singles))  # no multipliers: the sum of the single optima
        assert exact - 1e-6 <= res.bound <= sum(bd.singles) + 1e-9, (c, bd.lower, exact, res.bound, bd.singles)
        # the reported bound is the dual's value at the multipliers it reports
        L = evaluate_dual(df, BAT, res.prices, res.claims)
        assert L == pytest.approx(res.bound, abs=1e-9)
        tighter += res.bound < sum(bd.singles) - 1.0
    assert tighter >= 3  # it does tighten the sum of the single optima somewhere: the test can fail


def test_any_multipliers_give_a_valid_bound(tiny):
    """Random multipliers, and multipliers that push picks down the ranked lists (prices at
    fractions of their cap, claims at a few levels: the draws that catch a claim's missing income),
    on lists of 12, 2 and 1 priced pixels (the short ones send picks beyond the list)."""
    rng = np.random.default_rng(1)
    for (df, _bd, exact), M in itertools.product(tiny, (12, 2, 1)):  # short lists: picks beyond them
        ranked = RankedLists.of(df, M)
        shape = ranked.cid.shape
        cap = (1 - df.constellation.revisit_value) * ranked.rew[:, :, :shape[2]]
        draws = [(rng.exponential(s, shape) * (rng.random(shape) < 0.5), rng.exponential(s, shape) * (rng.random(shape) < 0.5))
                 for s in (1.0, 30.0, 300.0)]
        draws += [(cap * rng.choice([0.0, 0.5, 1.0], size=shape), rng.choice([0.0, 5.0, 30.0, 90.0], size=shape))
                  for _ in range(60)]
        for pi, mu in draws:
            L = evaluate_dual(df, BAT, pi, mu, ranked)
            assert L >= exact - 1e-6, (df.constellation, L, exact)


@pytest.mark.parametrize("c", [ConstellationOptions(2, (0, 40), (0, 0), 1.0, True),  # rho = 1: nothing is taken away
                               ConstellationOptions(2, (0, 0), (-60, 60), 0.0, True)])  # disjoint reach
def test_where_the_bounds_meet_the_dual_stays_at_the_sum_of_optima(c):
    scene = generate_scene("cloud", 600, 201, 3, FieldSpec(scale_along=40.0, scale_cross=40.0), "c")
    df = DayFormation.of(scene, compute_tables(scene), c)
    bd = constellation_bounds(df, Battery())
    res = lagrangian_bound(df, Battery(), bd.lower, iterations=20)
    assert bd.lower == pytest.approx(bd.upper)
    assert res.bound == pytest.approx(sum(single_optima(df, Battery())))


def test_solve_cli_reports_the_gap_and_the_lagrangian_bound(tmp_path, capsys):
    import json

    from dtlab.cli import main

    assert main(["scenes", "make", "--scenario", "storm", "--steps", "400", "--out", str(tmp_path)]) == 0
    path = capsys.readouterr().out.strip().splitlines()[-1]
    base = ["solve", "--scene", path, "--method", "dp", "--json"]
    assert main([*base, "--variant", "constellation", "--lags", "0,20"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert plain["gap_percent"] == pytest.approx(100 * (plain["upper_bound"] - plain["lower_bound"]) / plain["upper_bound"],
                                                 abs=1e-3)
    assert main([*base, "--variant", "constellation", "--lags", "0,20", "--lagrangian", "15"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["lower_bound"] - 1e-6 <= out["upper_bound"] <= plain["upper_bound"]
    assert out["upper_bound"] == pytest.approx(min(plain["upper_bound"], out["lagrangian_bound"]))
    assert 1 <= out["lagrangian_iterations"] <= 15
    assert main([*base, "--lagrangian", "5"]) == 2  # the base problem's oracle is exact
    err = capsys.readouterr().err
    assert "--lagrangian needs a variant whose oracle gives bounds" in err and err.count("\n") == 1


def test_formations_table_gives_the_gap_between_the_bounds():
    from types import SimpleNamespace

    from dtlab.formations import formations_table

    summary = {"cloud/pair/crosslink": {"dp": {"pct_mean": 98.2, "pct_std": 0.3, "lower_pct_mean": 98.2, "days": 3}},
               "cloud/pair/no-crosslink": {"dp": {"pct_mean": 95.0, "pct_std": 1.0, "lower_pct_mean": 94.5, "days": 3}}}
    table = formations_table(summary, SimpleNamespace(scenarios=["cloud"], methods=["dp"]))
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in table.splitlines()
            if line.startswith("| *")}
    assert rows["*lower bound (oracle)*"] == ["98.20", "94.50"]
    assert rows["*gap (upper − lower)*"] == ["1.80", "5.50"]


def test_formation_tables_from_results_rows(tmp_path):
    """The summary and both tables come from results.csv's rows alone (as read back: strings), so a
    finished run's tables can be written again: percent of the upper bound, of the lower bound
    (mean and sample sd over days, per setting and method) and the lower bound beside them."""
    import csv
    from types import SimpleNamespace

    from dtlab.formations import formation_summary, lower_bound_table
    from dtlab.report import write_csv

    def row(xl, m, day, total, up, low):
        return {"scenario": "cloud", "formation": "pair", "crosslink": xl, "method": m, "day": day, "total_reward": total,
                "dp_optimum": up, "percent_of_optimum": round(100.0 * total / up, 4), "lower_bound": low,
                "percent_of_lower": round(100.0 * total / low, 4)}

    rows = [row(True, "dp", "d0", 90, 100, 90), row(True, "dp", "d1", 180, 200, 180),
            row(True, "greedy_radar", "d0", 45, 100, 90), row(True, "greedy_radar", "d1", 144, 200, 180),
            row(False, "dp", "d0", 80, 100, 80)]
    write_csv(rows, tmp_path / "results.csv")
    back = list(csv.DictReader(open(tmp_path / "results.csv")))
    blank = [dict(r, percent_of_lower="") for r in back]  # a results file without the column: from the totals
    for got in (formation_summary(rows), formation_summary(back), formation_summary(blank)):
        assert list(got) == ["cloud/pair/crosslink", "cloud/pair/no-crosslink"]
        g = got["cloud/pair/crosslink"]["greedy_radar"]
        assert g["pct_mean"] == pytest.approx(58.5) and g["pct_std"] == pytest.approx(np.std([45.0, 72.0], ddof=1))
        assert g["low_mean"] == pytest.approx(65.0) and g["low_std"] == pytest.approx(np.std([50.0, 80.0], ddof=1))
        assert g["lower_pct_mean"] == pytest.approx(90.0) and g["days"] == 2
        assert got["cloud/pair/no-crosslink"]["dp"]["lower_pct_mean"] == pytest.approx(80.0)
    table = lower_bound_table(formation_summary(back), SimpleNamespace(scenarios=["cloud"], methods=["greedy_radar", "dp"]))
    cells = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]] for line in table.splitlines()
             if line.startswith("| ") and "---" not in line}
    assert cells["Greedy Radar"] == ["65.00 ± 21.21", "–"]
    assert cells["Oracle (DP)"] == ["100.00 ± 0.00", "100.00 ± 0.00"]


# ---------------------------------------------------------------- without crosslink: one price per pixel
def test_pixel_dual_without_crosslink_reaches_the_exact_optimum_on_tiny_scenes(tiny):
    from dtlab.algos.variants.constellation.pixel_dual import PixelDual, pixel_bound

    rng = np.random.default_rng(3)
    cases = [(df, bd, exact) for df, bd, exact in tiny if not df.constellation.crosslink]
    met = loose = 0
    for df, bd, exact in cases:
        d = PixelDual(df, BAT)
        assert d(np.zeros(d.n_pix)) == pytest.approx(sum(bd.singles))  # no prices: the sum of the single optima
        for _ in range(20):  # any prices give a valid bound; each subproblem's value is its plan's, less its prices
            mu = rng.exponential(rng.choice([1.0, 30.0, 300.0]), d.n_pix) * (rng.random(d.n_pix) < 0.7)
            L = d(mu)
            assert L >= exact - 1e-6, (df.constellation, L, exact)
            np.testing.assert_allclose(d.sub, d.value - d.claims @ mu, atol=1e-9)
        L, mu, _it, _h = pixel_bound(df, BAT, bd.lower, iterations=300)
        assert exact - 1e-6 <= L <= sum(bd.singles) + 1e-9
        assert d(mu) == pytest.approx(L)  # the bound is the dual's value at the prices it reports
        assert exact - 1e-6 <= bd.upper <= sum(bd.singles) + 1e-9  # what constellation_bounds reports
        met += L <= exact + 0.01 * exact
        loose += sum(bd.singles) > exact + 1e-6
    # the sum of the optima is above the exact optimum in 11 of the 15; the dual is within 1 % of it in every one
    assert (len(cases), loose, met) == (15, 11, 15)


def test_without_crosslink_spared_runs_and_pixel_prices_close_most_of_the_gap():
    """A same-track pair without crosslink on 1,200-row days: the sequential DP leaves the follower
    the leader's spoiled runs (the sum of the optima is 9-27 % above it); sparing runs lifts the
    lower bound and the per-pixel prices (and the pair bound, whichever is less) lower the upper one,
    to a gap under 5 %."""
    spec = FieldSpec(scale_along=40.0, scale_cross=40.0)
    for k in (1, 2):
        scene = generate_scene("cloud", 1200, 201, k, spec, f"c{k}")
        df = DayFormation.of(scene, compute_tables(scene), ConstellationOptions(2, (0, 40), (0, 0), 0.0, False))
        bd = constellation_bounds(df, Battery())
        total = sum(bd.singles)
        assert (total - bd.sequential) / total > 0.02 and bd.lower > bd.sequential * 1.03
        assert bd.pixel_dual is not None and bd.pixel_dual < total * 0.99
        assert bd.upper == pytest.approx(min(bd.pixel_dual, bd.paired))
        assert bd.lower == pytest.approx(float(play_plans(df, bd.plans, Battery())[0].sum()))  # the plan it reports
        assert 0.0 < bd.gap < 5.0


def test_formations_run_every_seed_of_a_seeded_learner():
    """``seeds: 3``: a learner whose training depends on its seed gets a cell per seed (the first seed's
    keys unchanged, so a run of one seed is a part of a run of three), in the base problem too; a
    heuristic, the oracle and a seed-free learner run once. The summary averages over the seeds."""
    from types import SimpleNamespace

    from dtlab.config import load_reproduce
    from dtlab.formations import formation_cells, formation_summary, seeds_table

    cfg = load_reproduce("configs/reproduce_constellation.yaml")
    assert cfg.seeds == 3 and cfg.seed == 0
    keys = [c.key for c in formation_cells(cfg)]
    assert len(keys) == len(set(keys))
    one = load_reproduce("configs/reproduce_constellation.yaml", ["seeds=1"])
    assert set(c.key for c in formation_cells(one)) <= set(keys)
    for m in ("ippo", "mappo", "bc_joint"):
        got = sorted(k for k in keys if k.startswith("cloud/pair_lag40/crosslink:" + m))
        assert got == [f"cloud/pair_lag40/crosslink:{m}", f"cloud/pair_lag40/crosslink:{m}-seed1",
                       f"cloud/pair_lag40/crosslink:{m}-seed2"], got
    for m in ("dp", "greedy_window", "random"):
        assert [k for k in keys if k.startswith("storm/trio_lag40/crosslink:" + m + "-seed")] == []
    by_key = {c.key: c for c in formation_cells(cfg)}
    assert by_key["cloud/pair_lag40/crosslink:ippo-seed2"].seed == 2

    def row(m, seed, day, total, up=100.0, low=90.0):
        return {"scenario": "cloud", "formation": "pair", "crosslink": True, "method": m, "seed": seed, "day": day,
                "total_reward": total, "dp_optimum": up, "percent_of_optimum": 100.0 * total / up, "lower_bound": low,
                "percent_of_lower": 100.0 * total / low}

    rows = [row("dp", 0, d, 90) for d in ("d0", "d1")]
    runs = {0: (81, 72), 1: (90, 90), 2: (63, 72)}  # two days of each seed
    rows += [row("ippo", s, d, t) for s, ts in runs.items() for d, t in zip(("d0", "d1"), ts)]
    g = formation_summary(rows)["cloud/pair/crosslink"]["ippo"]
    low = {s: [100.0 * t / 90 for t in ts] for s, ts in runs.items()}
    assert g["seeds"] == 3 and g["days"] == 2 and g["seed_list"] == [0, 1, 2]
    assert g["per_seed_low"] == pytest.approx([np.mean(low[s]) for s in (0, 1, 2)])
    assert g["low_mean"] == pytest.approx(np.mean([np.mean(v) for v in low.values()]))
    assert g["low_std"] == pytest.approx(np.mean([np.std(v, ddof=1) for v in low.values()]))
    assert g["pct_mean"] == pytest.approx(np.mean([np.mean(ts) for ts in runs.values()]))
    assert g["seed_std_low"] == pytest.approx(np.std([np.mean(v) for v in low.values()], ddof=1))
    dp = formation_summary(rows)["cloud/pair/crosslink"]["dp"]
    assert "seeds" not in dp and dp["low_mean"] == pytest.approx(100.0)
    table = seeds_table(formation_summary(rows), SimpleNamespace(scenarios=["cloud"], methods=["ippo", "dp"], seed=0))
    line = next(x for x in table.splitlines() if x.startswith("| IPPO"))
    assert line == "| IPPO † | 85.00 / 100.00 / 75.00 (sd 12.58) |"
    assert "Oracle" not in table
    assert seeds_table(formation_summary(rows[:2]), SimpleNamespace(scenarios=["cloud"], methods=["dp"], seed=0)) == ""
