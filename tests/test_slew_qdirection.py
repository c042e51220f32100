"""Slew Q-learning with the direction state (algos/variants/slew/qdirection.py) against plain Python."""

from __future__ import annotations

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.dp import slew_move_order
from dtlab.algos.evaluate import evaluate_days
from dtlab.algos.registry import get_planner
from dtlab.algos.trainer import fit
from dtlab.algos.variants.slew.days import cell_classes
from dtlab.algos.variants.slew.qdirection import (
    N_CLS, direction_tables, greedy_policy_direction, sweep_day_direction)
from dtlab.envs.battery import Battery
from dtlab.envs.rules import slew_feasible, slew_step
from dtlab.envs.synthetic import FieldSpec, generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.slew import SlewGeometry, SlewOptions, cell_ahead

SLEW = SlewOptions(9, 1, 1)
SPEC = FieldSpec(scale_along=40.0, scale_cross=40.0)


@pytest.fixture(scope="module")
def days():
    scenes = [generate_scene("cloud", 900, 201, s, SPEC, f"cloud-q{s}") for s in (3, 4, 5)]
    return [(s, compute_tables(s)) for s in scenes]


def _di(day, battery=None):
    scene, tables = day
    return DayInput(tables, battery or Battery(), 0, scene, scene.name, SLEW)


def literal_state(now, ahead, p, sg):
    """The direction state of docs/slew.md, written out: (m_now, k_now, m_ahead, k_ahead)."""
    order = list(slew_move_order(sg))
    reach = [(m, int(now[sg.move_target[p, m]])) for m in order if sg.move_target[p, m] >= 0]
    k_now = max(k for _, k in reach)
    m_now = next(m for m, k in reach if k == k_now)
    k_ahead = int(ahead.max())
    far = [max(abs(int(a)) for a in sg.cells[q] - sg.cells[p]) for q in range(sg.n_cells)]
    q = min((q for q in range(sg.n_cells) if ahead[q] == k_ahead), key=lambda q: (far[q], q))
    du, dv = (int(np.clip(x, -sg.rate, sg.rate)) for x in sg.cells[q] - sg.cells[p])
    m_ahead = next(m for m in range(sg.n_moves) if tuple(sg.moves[m]) == (du, dv))
    if sg.move_target[p, m_ahead] < 0:
        m_ahead = sg.hold
    return m_now, k_now, m_ahead, k_ahead


def literal_sweep(cls, ahead, rewards, b: Battery, sg, gamma):
    """Algorithm 3 over every (SOC, cell, feasible action) of every step, backwards, in the
    aggregated state with 1/n step sizes per state-action: a dict of Q-values and counts."""
    Q, N = {}, {}
    T = len(cls)
    order = list(slew_move_order(sg))

    def state(t, p):
        return literal_state(cls[t], ahead[t], p, sg)

    def feasible(s, p):
        return [(m, a) for m in order if sg.move_target[p, m] >= 0 for a in (0, 1)
                if slew_feasible(s, int(sg.move_dist[m]), a, int(SLEW.slew_cost), b.sample_cost, b.min_soc)]

    for t in range(T - 1, -1, -1):
        nmax = {}
        if t < T - 1:
            for s in range(b.n_soc):
                for q in range(sg.n_cells):
                    z = (s, *state(t + 1, q))
                    nmax[s, q] = max(Q.get((z, 2 * m + a), 0.0) for m, a in feasible(s, q))
        for s in range(b.n_soc):
            for p in range(sg.n_cells):
                z = (s, *state(t, p))
                for m, a in feasible(s, p):
                    q = int(sg.move_target[p, m])
                    k = int(cls[t, q])
                    on = a == 1 and k >= 0
                    s2 = slew_step(s, int(sg.move_dist[m]), 1 if on else 0, 0, b.capacity, b.sample_cost, b.recharge,
                                   b.min_soc, int(SLEW.slew_cost))[0]
                    tv = (rewards[k] if on else 0) + (0.0 if t == T - 1 else gamma * nmax[s2, q])
                    key = (z, 2 * m + a)
                    N[key] = N.get(key, 0) + 1
                    Q[key] = Q.get(key, 0.0) + (tv - Q.get(key, 0.0)) / N[key]
    return Q, N


def test_sweep_equals_the_literal_algorithm(days):
    b = Battery(capacity=20, sample_cost=5, recharge=1, min_soc=5, start_soc=20)
    sg = SlewGeometry(SLEW)
    di = _di(days[0], b)
    cls = cell_classes(di)[300:311]
    ahead = cell_ahead(cell_classes(di), sg.geometry.visible_steps)[300:311]
    rewards = np.asarray(di.tables.rewards, np.int64)
    M = sg.n_moves
    Z = M * N_CLS * M * N_CLS
    Q = np.zeros((b.n_soc * Z, 2 * M))
    N = np.zeros(Q.shape, dtype=np.int64)
    toward, dist = direction_tables(sg)
    order = slew_move_order(sg)
    sweep_day_direction(Q, N, cls, ahead, rewards, len(cls), sg.move_target, sg.move_dist, order, toward, dist, b.capacity,
                        b.sample_cost, b.recharge, b.min_soc, 1, 0.0, 0.9, True)
    wantQ, wantN = literal_sweep(cls, ahead, rewards, b, sg, 0.9)
    got = {}
    for (z, c), v in wantQ.items():
        s, m_now, k_now, m_ahead, k_ahead = z
        i = s * Z + ((m_now * N_CLS + k_now + 1) * M + m_ahead) * N_CLS + k_ahead + 1
        got[z, c] = (Q[i, c], N[i, c])
        assert N[i, c] == wantN[z, c]
    np.testing.assert_allclose([g[0] for g in got.values()], list(wantQ.values()), rtol=1e-9, atol=1e-9)
    assert int(N.sum()) == sum(wantN.values())  # nothing else was updated
    assert len({z[1:] for z, _ in wantQ}) > 10  # the check saw many directions
    # the greedy policy: the best action feasible at the cell, ties in the oracle's order
    pol = greedy_policy_direction(Q, N, sg.move_target, sg.move_dist, order, b.capacity, 1, b.sample_cost, b.min_soc)
    rng = np.random.default_rng(0)
    for (z, _c) in rng.permutation(np.array(list(wantQ), dtype=object))[:200]:
        s = z[0]
        i = s * Z + ((z[1] * N_CLS + z[2] + 1) * M + z[3]) * N_CLS + z[4] + 1
        for p in range(sg.n_cells):
            opts = [(m, a) for m in order if sg.move_target[p, m] >= 0 for a in (0, 1)
                    if slew_feasible(s, int(sg.move_dist[m]), a, 1, b.sample_cost, b.min_soc)]
            best = max(Q[i, 2 * m + a] for m, a in opts)
            m, a = next((m, a) for m, a in opts if Q[i, 2 * m + a] == best)
            assert pol[i, p] == 2 * m + a


def test_direction_state_matches_the_literal_definition(days):
    from dtlab.algos.variants.slew.qdirection import direction_state

    sg = SlewGeometry(SLEW)
    toward, dist = direction_tables(sg)
    order = slew_move_order(sg)
    M = sg.n_moves
    rng = np.random.default_rng(1)
    for _ in range(300):
        now = rng.integers(-1, 3, sg.n_cells).astype(np.int8)
        ahead = np.maximum(now, rng.integers(-1, 3, sg.n_cells)).astype(np.int8)
        if rng.random() < 0.3:  # many ties
            now[:] = rng.integers(-1, 1)
        p = int(rng.integers(sg.n_cells))
        m_now, k_now, m_ahead, k_ahead = literal_state(now, ahead, p, sg)
        want = ((m_now * N_CLS + k_now + 1) * M + m_ahead) * N_CLS + k_ahead + 1
        assert direction_state(now, ahead, p, sg.move_target, order, toward, dist) == want


def test_direction_table_paths_agree_and_round_trip(days, tmp_path):
    """The day kernel equals the rollout of ``act`` through the slew world; the model file round-trips
    and is refused where it does not belong; its export replays it action for action."""
    b = Battery()
    dis = [_di(d) for d in days]
    cfg = {"params": {"state": "direction", "alpha_grid": None, "step_size": "1/n", "first_n": 300},
           "trainer": {"tensorboard": False}}
    q, path = fit("qlearning", cfg, dis[:1], [], tmp_path / "q", seed=0, variant=SLEW)
    res = evaluate_days(q, dis, b, variant=SLEW)
    roll = evaluate_days(q, dis, b, variant=SLEW, path="rollout")
    assert [(r.total_reward, r.moved) for r in roll] == [(r.total_reward, r.moved) for r in res]
    assert all(0 < r.total_reward <= r.dp_optimum for r in res) and sum(r.moved for r in res) > 0
    again = get_planner("qlearning", path, variant=SLEW)
    assert [r.total_reward for r in evaluate_days(again, dis, b, variant=SLEW)] == [r.total_reward for r in res]
    with pytest.raises(ValueError, match="variant"):
        get_planner("qlearning", path)
    from dtlab.algos.export import bench_export, check_export, export_model

    # the export (policy per state and cell, the state computed by the folder's features.py from the
    # lookahead images) replays every action code of the planner on every day
    spec_path = export_model(path, tmp_path / "exp", "npz", variant=SLEW)
    rows = check_export(spec_path.parent, None, dis, b)
    assert all(r.mismatches == 0 and r.reward == r.planner_reward for r in rows), rows
    assert [r.reward for r in rows] == [r.total_reward for r in res]
    lat = bench_export(spec_path.parent, dis[0], b, steps=200)
    assert lat["decision_median_us"] > 0 and lat["method"] == "qlearning"
    with pytest.raises(Exception, match="slew variant"):  # the base problem has no direction state
        fit("qlearning", cfg, [d.tables for d in dis[:1]], [], tmp_path / "base", seed=0)


@pytest.mark.slow
def test_direction_table_learns_where_to_point(days, tmp_path):
    """Above the cell-state table on every day, above the greedy radar rule over the three (two of
    them its training days)."""
    b = Battery()
    dis = [_di(d) for d in days]
    cfg = {"params": {"state": "direction", "alpha_grid": None, "step_size": "1/n", "first_n": 900},
           "trainer": {"tensorboard": False}}
    q, _ = fit("qlearning", cfg, dis[:2], dis[2:], tmp_path / "q", seed=0, variant=SLEW)
    res = evaluate_days(q, dis, b, variant=SLEW)
    old, _ = fit("qlearning", {"params": {"alpha_grid": None, "step_size": "1/n", "first_n": 900},
                               "trainer": {"tensorboard": False}}, dis[:2], dis[2:], tmp_path / "old", seed=0, variant=SLEW)
    radar = evaluate_days(get_planner("greedy_radar", variant=SLEW), dis, b, variant=SLEW)
    for r, o in zip(res, evaluate_days(old, dis, b, variant=SLEW)):
        assert r.total_reward > 1.3 * o.total_reward, r.day
    assert sum(r.total_reward for r in res) > sum(r.total_reward for r in radar)
