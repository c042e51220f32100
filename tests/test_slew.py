"""The slew-cost variant against independent truth: cell geometry from pixels, the DP against an
exhaustive search of all action sequences, free slewing against the base DP, the world and env
against a literal reference of the rule, the exact fast path against the rollout, and every
method against the slew optimum."""

from __future__ import annotations

import json
import os

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from dtlab.algos.base import DayInput  # noqa: E402
from dtlab.algos.dp import dp_optimum, slew_dp_numpy, slew_dp_optimum, solve_slew_dp  # noqa: E402
from dtlab.algos.evaluate import evaluate_days  # noqa: E402
from dtlab.algos.registry import get_planner  # noqa: E402
from dtlab.algos.trainer import fit  # noqa: E402
from dtlab.envs import make_env  # noqa: E402
from dtlab.envs.battery import Battery  # noqa: E402
from dtlab.envs.geometry import Geometry  # noqa: E402
from dtlab.envs.make import make_world  # noqa: E402
from dtlab.envs.scene import Scene  # noqa: E402
from dtlab.algos.variants.slew.days import cell_rewards, slew_geometry  # noqa: E402
from dtlab.envs.variants.slew import SlewOptions, SlewGeometry, cell_classes  # noqa: E402
from dtlab.envs.synthetic import FieldSpec, generate_scene  # noqa: E402
from dtlab.envs.tables import compute_tables  # noqa: E402

SLEW = SlewOptions(9, 1, 1)
SPEC = FieldSpec(scale_along=40.0, scale_cross=40.0)  # structure a pointing policy can use


@pytest.fixture(scope="module")
def days():
    scenes = [generate_scene("cloud", 1500, 201, s, SPEC, f"cloud-s{s}") for s in (3, 4, 5)]
    return [(s, compute_tables(s)) for s in scenes]


def _di(day, slew=SLEW, battery=None):
    scene, tables = day
    return DayInput(tables, battery or Battery(), 0, scene, scene.name, slew)


# ---------------------------------------------------------------- geometry
def test_cells_footprints_tile_the_disk():
    sg = SlewGeometry(SLEW)
    assert sg.n_cells == 45 and sg.n_moves == 9 and sg.n_actions == 18
    assert tuple(sg.cells[sg.center]) == (0, 0) and tuple(sg.moves[sg.hold]) == (0, 0)
    off, start = sg.footprints
    R = Geometry().primary_radius
    disk = {(dt, dj) for dt in range(-R, R + 1) for dj in range(-R, R + 1) if dt * dt + dj * dj <= R * R}
    pix = [tuple(x) for x in off.tolist()]
    assert len(pix) == len(set(pix)) == len(disk) and set(pix) == disk  # disjoint, covering
    for p, (u, v) in enumerate(sg.cells):  # each footprint is its square of the grid inside the disk
        for dt, dj in off[start[p] : start[p + 1]]:
            assert abs(dt - 9 * u) <= 4 and abs(dj - 9 * v) <= 4
    # moves: Chebyshev length <= rate, targets where the footprint exists
    for p in range(sg.n_cells):
        for m, (du, dv) in enumerate(sg.moves):
            q = sg.move_target[p, m]
            tgt = (sg.cells[p, 0] + du, sg.cells[p, 1] + dv)
            assert (q >= 0) == any(tuple(c) == tgt for c in sg.cells)


def test_cell_classes_from_pixels(days):
    scene, tables = days[0]
    sg = SlewGeometry(SLEW)
    cc = cell_classes(scene.classes, tables.track_col, sg)
    off, start = sg.footprints
    T, W = scene.classes.shape
    c = W // 2
    for t in (0, 13, 700, T - 1):
        for p in range(sg.n_cells):
            vals = [scene.classes[t + dt, c + dj] for dt, dj in off[start[p] : start[p + 1]]
                    if 0 <= t + dt < T and 0 <= c + dj < W and scene.classes[t + dt, c + dj] < 3]
            assert cc[t, p] == (max(vals) if vals else -1)
    # the best over all cells is the base best class of the primary disk
    assert np.array_equal(cc.max(axis=1), tables.best_class["disk"])


def test_bad_slew_options():
    for bad in (dict(cell=8), dict(cell=0), dict(cell=-3), dict(rate=-1), dict(slew_cost=-1), dict(cell=9.0)):
        with pytest.raises(ValueError):
            SlewOptions(**bad)
    s = generate_scene("cloud", 300, 201, 1)
    with pytest.raises(ValueError, match="belongs to the 'slew' variant"):
        make_env("cloud", days=[s], cell=9)
    with pytest.raises(TypeError, match="unexpected keyword argument 'celll'.*cell, rate, slew_cost"):
        make_env("cloud", days=[s], variant="slew", celll=9)
    with pytest.raises(ValueError, match="capability"):
        make_env("cloud", days=[s], variant="slew", capability="nadir")


# ---------------------------------------------------------------- the DP against exhaustive search
def _rule(soc, d, a, reward, b: Battery, slew_cost):
    """The step rule of docs/slew.md, written out literally (independent of dtlab.envs.rules)."""
    if a and not (soc >= b.min_soc and soc - slew_cost * d - b.sample_cost >= 0):
        a = 0
    if soc - slew_cost * d < 0:
        d = 0
    taken = a == 1 and reward >= 0
    soc2 = min(b.capacity, soc - slew_cost * d - (b.sample_cost if taken else 0) + b.recharge)
    return soc2, (reward if taken else 0), d


def brute_force(R, sg, b: Battery, start_soc, start_cell):
    """Best total over every sequence of (move, sample) actions, by plain recursion."""
    T = R.shape[0]
    slew_cost = sg.slew.slew_cost

    def go(t, soc, p):
        if t == T:
            return 0
        best = 0
        for m in range(sg.n_moves):
            q = sg.move_target[p, m]
            if q < 0:
                continue
            d = int(sg.move_dist[m])
            for a in (0, 1):
                soc2, r, dd = _rule(soc, d, a, int(R[t, q]), b, slew_cost)
                if dd != d or (a and r == 0 and R[t, q] >= 0 and soc - slew_cost * d - b.sample_cost < 0):
                    continue  # an infeasible request: the rule would reduce it to another action
                best = max(best, r + go(t + 1, soc2, q if dd == d else p))
        return best

    return go(0, start_soc, start_cell)


@pytest.mark.parametrize("slew_cost, rate", [(1, 1), (2, 1), (3, 2), (0, 1)])
def test_slew_dp_equals_exhaustive_search(slew_cost, rate):
    rng = np.random.default_rng(slew_cost * 10 + rate)
    sg = SlewGeometry(SlewOptions(3, rate, slew_cost), Geometry(primary_radius=4, lookahead_radius=6))
    assert sg.n_cells == 9
    b = Battery(capacity=12, sample_cost=5, recharge=1, min_soc=5, start_soc=12)
    for trial in range(3):
        T = 4 if rate == 1 else 3
        R = rng.choice([-1, 1, 10, 100], size=(T, sg.n_cells), p=[0.2, 0.5, 0.2, 0.1])
        sol = solve_slew_dp(R, sg, b)
        vals = slew_dp_optimum(R, sg, b).start_values
        assert np.array_equal(vals, sol.start_values) and np.array_equal(vals, slew_dp_numpy(R, sg, b))
        for start_soc in (0, 3, 6, 12):
            for start_cell in (sg.center, 0):
                assert sol.optimum(start_soc, start_cell) == brute_force(R, sg, b, start_soc, start_cell), (trial, start_soc)


def test_slew_dp_general_battery_matches_numpy():
    """min_soc above the sample cost (the DP's general branch) and a recharge above 1."""
    rng = np.random.default_rng(5)
    sg = SlewGeometry(SlewOptions(9, 2, 2))
    R = rng.choice([-1, 1, 10, 100], size=(400, sg.n_cells), p=[0.1, 0.6, 0.25, 0.05])
    for b in (Battery(capacity=40, sample_cost=3, recharge=2, min_soc=6, start_soc=40),
              Battery(capacity=100, sample_cost=8, recharge=1, min_soc=7, start_soc=100)):
        ref = slew_dp_numpy(R, sg, b)
        assert np.array_equal(solve_slew_dp(R, sg, b).start_values, ref)
        assert np.array_equal(slew_dp_optimum(R, sg, b).start_values, ref)


def test_free_slewing_equals_the_base_dp(days):
    """cost 0 and a rate of at least the grid's span: the footprints tile the disk, so the base optimum."""
    sg0 = SlewGeometry(SlewOptions(9, 1, 0))
    for scene, tables in days:
        base = dp_optimum(tables.best_reward("disk"))
        di = DayInput(tables, Battery(), 0, scene, scene.name, SlewOptions(9, sg0.span, 0))
        assert slew_dp_optimum(cell_rewards(di), slew_geometry(di.variant)).optimum() == base[100]
        # a rate beyond the span moves as the span does: the same moves, the same optimum
        fast = SlewOptions(9, 50, 0)
        assert slew_geometry(fast).n_moves == slew_geometry(di.variant).n_moves
        di50 = DayInput(tables, Battery(), 0, scene, scene.name, fast)
        assert slew_dp_optimum(cell_rewards(di50), slew_geometry(fast)).optimum() == base[100]
        # any rate with cost 0 is as good in one step (moves are free), and cost > 0 never helps
        di1 = DayInput(tables, Battery(), 0, scene, scene.name, SLEW)
        assert slew_dp_optimum(cell_rewards(di1), slew_geometry(di1.variant)).optimum() <= base[100]


# ---------------------------------------------------------------- the world and the env
def test_world_step_matches_literal_rule(days):
    scene, tables = days[0]
    sg = SlewGeometry(SLEW)
    cc = cell_classes(scene.classes, tables.track_col, sg)
    w = make_world("cloud", 8, variant="slew", days=[days[0]], horizon=200, start_soc=(0, 20), seed=1,
                   observations=("soc_level", "cell", "t", "action_mask", "features", "qstate", "cell_map", "cell_window"))
    obs = w.reset()
    H = w.pool.geometry.visible_steps
    assert obs["cell_window"].shape == (8, -(-(H + 1) // 4), sg.n_cells)
    rng = np.random.default_rng(0)
    b = Battery()
    qb = tables.qbits()
    cases = set()
    for _ in range(120):
        a = rng.integers(0, sg.n_actions, size=8)
        s0, p0, t0 = obs["soc_level"], obs["cell"], obs["t"]
        # observations from first principles
        for i in range(8):
            s, p, t = int(s0[i]), int(p0[i]), int(t0[i])
            assert obs["qstate"][i] == (int(qb[t]) * 101 + s) * sg.n_cells + p
            assert np.array_equal(obs["cell_map"][i, 0], cc[t])
            for blk in range(obs["cell_window"].shape[1]):  # the best class over steps t + 4 blk .. (within t + H)
                steps = [u for u in range(t + 4 * blk, t + 4 * blk + 4) if u <= t + H and u < cc.shape[0]]
                want = cc[steps].max(axis=0) if steps else np.full(sg.n_cells, -1)
                assert np.array_equal(obs["cell_window"][i, blk], want), (i, t, blk)
            f = obs["features"][i]
            assert f[0] == np.float32(s) / np.float32(100)
            assert np.allclose(f[3:15], tables.scene_features()[t])
            for m in range(sg.n_moves):
                q = sg.move_target[p, m]
                d = int(sg.move_dist[m])
                assert obs["action_mask"][i, 2 * m] == (q >= 0 and s - d >= 0)
                assert obs["action_mask"][i, 2 * m + 1] == (q >= 0 and s >= 5 and s - d - 5 >= 0)
                assert np.isclose(f[15 + m], (cc[t, q] + 1) / 3 if q >= 0 else 0.0)
        nxt = w.step(a)
        for i in range(8):
            s, p, t = int(s0[i]), int(p0[i]), int(t0[i])
            m, smp = divmod(int(a[i]), 2)
            q = sg.move_target[p, m]
            d = int(sg.move_dist[m]) if q >= 0 else 0
            q = q if q >= 0 else p
            k = cc[t, q]
            soc2, r, dd = _rule(s, d, smp, [1, 10, 100][k] if k >= 0 else -1, b, 1)
            cases.add("sample" if r else "moved" if dd else "held")
            assert nxt["reward"][i, 0] == r and nxt["soc_level"][i] == soc2
            assert nxt["cell"][i] == (q if dd == d else p) and nxt["t"][i] == t + 1
        obs = nxt
    assert cases == {"sample", "moved", "held"}


def test_cell_window_at_day_ends(days):
    """``cell_window_at`` near the end of every day (the last day's rows end the flat tables) equals the
    block maxima of the day's cell classes, and reads nothing of the next day."""
    sg = SlewGeometry(SLEW)
    w = make_world("cloud", 2, variant="slew", days=days, seed=0, observations=("cell", "cell_window"))
    H = w.pool.geometry.visible_steps
    for d, (scene, tables) in enumerate(days):
        cc = cell_classes(scene.classes, tables.track_col, sg)
        T = cc.shape[0]
        ts = np.array([0, T - H - 3, T - 9, T - 1, T])
        got = w.cell_window_at(np.full(ts.shape, d), ts)
        for i, t in enumerate(ts):
            for blk in range(got.shape[1]):
                steps = [u for u in range(t + 4 * blk, t + 4 * blk + 4) if u <= t + H and u < T]
                want = cc[steps].max(axis=0) if steps else np.full(sg.n_cells, -1)
                assert np.array_equal(got[i, blk], want), (d, t, blk)


def test_env_specs_gym_and_rollout(days):
    env = make_env("cloud", batch_size=4, variant="slew", days=days, horizon=50, seed=0,
                   observations=("soc", "soc_level", "cell", "features", "cell_map", "cell_window", "qstate", "action_mask",
                                 "day", "t"))
    check_env_specs(env)
    td = env.rollout(60, break_when_any_done=False)
    assert td["features"].shape == (4, 60, 33) and td["action_mask"].shape == (4, 60, 18)
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import dtlab.envs.gym_adapter  # noqa: F401

    g = gym.make("dtlab/DynamicTargeting-v0", days=[d[0] for d in days], variant="slew", horizon=100)
    check_env(g.unwrapped)
    assert g.action_space.n == 18 and g.observation_space.shape == (33,)


def test_dp_table_replay_env_rollout_and_optimum_agree(days):
    """The slew DP's action table played by the exact path and by a rollout of the env, and its optimum."""
    b = Battery()
    dis = [_di(d) for d in days]
    dp = get_planner("dp", variant=SLEW)
    fast = evaluate_days(dp, dis, b, variant=SLEW, path="play")
    slow = evaluate_days(dp, dis, b, variant=SLEW, path="rollout")
    assert [r.total_reward for r in fast] == [r.total_reward for r in slow] == [r.dp_optimum for r in fast]
    assert [r.moved for r in fast] == [r.moved for r in slow]
    # the torchrl env played with the same table gives the same totals
    env = make_env("cloud", mode="eval", variant="slew", days=days, observations=("day", "t", "soc_level", "cell"))
    tabs = [dp.action_table(d) for d in dis]
    A = env.pad_days(tabs, 0)
    td = env.rollout(env.max_steps, lambda td: td.set("action", A[td["day"], td["t"], td["soc_level"], td["cell"]].long()))
    assert td["next", "reward"].double().sum((1, 2)).tolist() == [r.total_reward for r in fast]


@pytest.fixture(scope="module")
def trained(tmp_path_factory, days):
    """Slew Q-learning, BC, DQN and PPO trained briefly on two days (validation: the third)."""
    tmp = tmp_path_factory.mktemp("slew")
    train, val = [_di(d) for d in days[:2]], [_di(days[2])]
    out = {}
    q, _ = fit("qlearning", {"params": {"alpha_grid": [0.1], "first_n": 1500}, "trainer": {"tensorboard": False}}, train, val,
               tmp / "q", seed=0, variant=SLEW)
    out["qlearning"] = q
    bc, _ = fit("bc", {"params": {"fraction": 0.05, "epochs": 3, "stochastic": False}, "trainer": {"eval_every": 1000,
                                                                                                  "tensorboard": False}},
                train, val, tmp / "bc", seed=0, variant=SLEW)
    out["bc"] = bc
    out["bc_window"], _ = fit("bc", {"params": {"fraction": 0.05, "epochs": 3, "stochastic": False, "slew_window": True},
                                     "trainer": {"eval_every": 1000, "tensorboard": False}},
                              train, val, tmp / "bcw", seed=0, variant=SLEW)
    for m in ("dqn_features", "ppo_features"):
        cfg = {"params": {"num_envs": 8, "steps_per_batch": 64, "horizon": 500, "learning_starts": 512} if m.startswith("dqn")
               else {"num_envs": 8, "steps_per_batch": 64, "horizon": 500},
               "trainer": {"max_frames": 2048, "eval_every": None, "eval_every_frames": 2048, "tensorboard": False}}
        out[m], _ = fit(m, cfg, train, val, tmp / m, seed=0, variant=SLEW)
    return out


def test_no_method_beats_the_slew_dp_and_paths_agree(days, trained):
    b = Battery()
    dis = [_di(d) for d in days]
    planners = {n: get_planner(n, variant=SLEW) for n in ("random", "greedy_nadir", "greedy_lateral", "greedy_radar",
                                                           "greedy_window")}
    planners.update(trained)
    opt = [r.dp_optimum for r in evaluate_days(get_planner("dp", variant=SLEW), dis, b, variant=SLEW)]
    for name, p in planners.items():
        res = evaluate_days(p, dis, b, variant=SLEW)
        assert all(r.total_reward <= o for r, o in zip(res, opt)), name
        assert all(r.total_reward >= 0 for r in res), name
        if name in ("random", "greedy_radar", "greedy_window", "qlearning"):  # exact path == rollout of act()
            roll = evaluate_days(p, dis, b, variant=SLEW, path="rollout")
            assert [r.total_reward for r in roll] == [r.total_reward for r in res], name
    # the window rule pre-positions: it slews more and earns more than radar on these days
    radar = evaluate_days(planners["greedy_radar"], dis, b, variant=SLEW)
    window = evaluate_days(planners["greedy_window"], dis, b, variant=SLEW)
    assert sum(r.total_reward for r in window) > sum(r.total_reward for r in radar)


def test_slew_models_round_trip_and_refuse_the_base_problem(tmp_path, days, trained):
    dis = [_di(d) for d in days[2:]]
    for name, p in trained.items():
        path = tmp_path / f"{name}{'.npz' if name == 'qlearning' else '.pt'}"
        p.save(path)
        again = get_planner(name.removesuffix("_window"), path, variant=SLEW)
        a = evaluate_days(p, dis, Battery(), variant=SLEW)
        b = evaluate_days(again, dis, Battery(), variant=SLEW)
        assert [r.total_reward for r in a] == [r.total_reward for r in b], name
        with pytest.raises(ValueError, match="variant"):
            get_planner(name.removesuffix("_window"), path)  # a slew model in the base problem
    assert trained["bc_window"].window and not trained["bc"].window


def test_slew_bc_window_inputs_are_the_worlds(days):
    """The window BC's training inputs (features, cell one-hot, window columns, assembled per
    minibatch from one window per kept step) equal its planner's inputs from the world's own
    observations of the same states, and its labels are optimal actions there."""
    import torch

    from dtlab.algos.base import TrainContext
    from dtlab.algos.registry import make_learner
    from dtlab.algos.schema import check_section
    from dtlab.algos.bc import BC_PARAMS

    train = [_di(d) for d in days[:2]]
    p = check_section({"fraction": 0.02, "states_per_step": 8, "slew_window": True, "slew_hidden": [8]}, BC_PARAMS, "bc.params")
    learner = make_learner("bc", p, TrainContext(train, [], Battery(), seed=3, variant=SLEW))
    st = learner.states
    assert learner.X.shape[0] == len(st) > 100 and len(np.unique(st[:, 0])) == 2
    world = make_world("cloud", None, variant="slew", days=days[:2], mode="eval",
                       observations=("features", "action_mask", "cell", "cell_window"))
    feats = world.observe_at(st[:, 0], st[:, 1], st[:, 2], st[:, 3])
    planner = learner.planner()
    want = planner.inputs(feats["features"], st[:, 3], world.cell_window_at(st[:, 0], st[:, 1]))
    got = learner._inputs(torch.arange(len(st))).numpy()
    assert got.shape == want.shape == (len(st), 33 + 45 + 2 * 19 * 45)
    assert np.array_equal(got, want)
    assert np.array_equal(learner.M.numpy(), feats["action_mask"])
    assert (learner.Y.numpy()[~feats["action_mask"]] == 0).all()  # labels only on feasible actions
    # slew_steps: a budget over all the days; 300 steps of 2 x 1,500 is 10 % of each day
    by_budget = make_learner("bc", {**p, "slew_steps": 300}, TrainContext(train, [], Battery(), seed=3, variant=SLEW))
    by_share = make_learner("bc", {**p, "fraction": 0.1}, TrainContext(train, [], Battery(), seed=3, variant=SLEW))
    assert np.array_equal(by_budget.states, by_share.states)
    assert 250 <= len(np.unique(by_budget.states[:, :2], axis=0)) <= 300


def test_cli_solve_and_train_slew(tmp_path, capsys, days):
    from dtlab.cli import main
    from dtlab.envs.scene import save_scene

    path = save_scene(days[0][0], tmp_path / "a.npz")
    assert main(["solve", "--scene", str(path), "--method", "dp", "--variant", "slew", "--slew-cell", "9",
                 "--slew-rate", "1", "--slew-cost", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["variant"] == "slew" and out["total_reward"] == out["dp_optimum"] > 0
    assert out["dp_optimum"] == slew_dp_optimum(cell_rewards(_di(days[0])), SlewGeometry(SLEW)).optimum()
    assert main(["solve", "--scene", str(path), "--method", "greedy_window", "--variant", "slew", "--json"]) == 0
    win = json.loads(capsys.readouterr().out)
    assert 0 < win["total_reward"] <= out["dp_optimum"] and win["cells_moved"] > 0
    for bad, msg in ((["--slew-cell", "8"], "odd"), (["--slew-rate", "-1"], "integer >= 0"),
                     (["--variant", "base", "--slew-cost", "2"], "option of another variant")):
        args = ["solve", "--scene", str(path), "--method", "dp", *bad]
        if "--variant" not in bad:
            args += ["--variant", "slew"]
        with pytest.raises(SystemExit) if msg in ("odd", "integer >= 0") else _no_raise():  # argparse: exit status 2
            code = main(args)
            assert code == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_torch_free_world_core():
    """The slew world and its kernels need no torch (the world core is numpy + numba)."""
    import subprocess
    import sys

    code = "import sys, dtlab.envs.variants.slew, dtlab.algos.dp; assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=os.path.dirname(os.path.dirname(__file__)))


def test_scene_without_data_cells():
    """A footprint of only no data: a sample there is not taken (no cost), the move still costs."""
    classes = np.full((20, 201), 255, dtype=np.uint8)
    classes[:, 100] = 2  # the track column only: only the centre column of cells has data
    sc = Scene(classes, "cloud", name="stripe")
    w = make_world("cloud", 1, variant="slew", days=[sc], horizon=None, observations=("soc_level", "cell", "t"))
    w.reset()
    sg = w.sg
    right = [m for m in range(sg.n_moves) if tuple(sg.moves[m]) == (0, 1)][0]
    out = w.step(np.array([2 * right + 1]))  # move right (no data there) and ask to sample
    assert out["reward"][0, 0] == 0 and out["soc_level"][0] == 100 - 1 + 1  # move cost 1, recharge 1, no sample cost
    hold = sg.hold
    out = w.step(np.array([2 * hold + 1]))
    assert out["reward"][0, 0] == 0 and out["soc_level"][0] == 100
    _ = torch


@pytest.mark.parametrize("method", ["ppo_features", "dqn_features"])
def test_value_of_charge_shaping_reads_cell_and_charge(days, method):
    """``shaping: value_of_charge`` adds gamma g(cell', SOC') - g(cell, SOC) of the slew DP's value of
    cell and charge (0 after a terminal step); in the base problem g(SOC) alone."""
    from dtlab.algos.base import TrainContext
    from dtlab.algos.mpc import value_of_charge
    from dtlab.algos.registry import make_learner
    from dtlab.algos.variants.slew.mpc import slew_value_of_charge

    b = Battery()
    dis = [_di(d) for d in days[:2]]
    p = {"num_envs": 4, "steps_per_batch": 32, "horizon": 300, "shaping": "value_of_charge", "gamma": 0.98}
    for variant, g in ((SLEW, slew_value_of_charge(dis, b, SLEW)), (None, value_of_charge(dis, b)[None, :])):
        days_v = dis if variant is not None else [d.tables for d in dis]
        learner = make_learner(method, p, TrainContext(days_v, [], b, seed=0, variant=variant))
        batch = next(iter(learner.batches())).exclude("collector")
        r0 = batch["next", "reward"][..., 0].numpy().copy()
        learner._shape_rewards(batch)
        soc = np.rint(batch["features"][..., 0].numpy() * b.capacity).astype(int)
        nsoc = np.rint(batch["next", "features"][..., 0].numpy() * b.capacity).astype(int)
        cell = batch["cell"].numpy() if variant is not None else np.zeros_like(soc)
        ncell = batch["next", "cell"].numpy() if variant is not None else np.zeros_like(soc)
        term = batch["next", "terminated"][..., 0].numpy()
        want = r0 + 0.98 * np.where(term, 0.0, g[ncell, nsoc]) - g[cell, soc]
        np.testing.assert_allclose(batch["next", "reward"][..., 0].numpy(), want, rtol=1e-5, atol=1e-3)
        assert (soc != nsoc).any() and (variant is None or (cell != ncell).any())
        learner.close()
