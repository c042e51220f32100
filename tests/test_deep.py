"""DQN / PPO (dtlab.algos.deep): learning on a tiny scene, the action mask, save/load, seeding, image
input consistency (the example scripts run in tests/test_clients.py)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

from dtlab.algos.base import DayInput  # noqa: E402
from dtlab.algos.deep_base import METHODS, DeepPlanner, day_pooled_images, make_train_env  # noqa: E402
from dtlab.algos.registry import get_planner, method_names  # noqa: E402
from dtlab.algos.base import TrainContext  # noqa: E402
from dtlab.algos.evaluate import evaluate_days, mean_percent  # noqa: E402
from dtlab.algos.registry import make_learner  # noqa: E402
from dtlab.algos.trainer import fit  # noqa: E402
from dtlab.envs.battery import Battery  # noqa: E402
from dtlab.envs.synthetic import generate_scene  # noqa: E402
from dtlab.envs.tables import compute_tables  # noqa: E402

B = Battery()


def _day(seed: int, T: int = 2000, scenario: str = "cloud") -> DayInput:
    sc = generate_scene(scenario, T=T, seed=seed, name=f"{scenario}-tiny{seed}")
    return DayInput(compute_tables(sc), B, seed, sc, sc.name)


def _patch_day(seed: int, T: int = 3000) -> DayInput:
    """Class 0 everywhere but small class-2 patches near the track every ~150 steps (period jittered).

    Sampling whenever allowed wastes the battery on class 0; the optimum keeps charge for the
    patches, which the features show (class 2 present in the primary disk / lookahead view).
    """
    from dtlab.envs.scene import Scene

    rng = np.random.default_rng(seed)
    classes = np.zeros((T, 201), dtype=np.uint8)
    t = 60
    while t < T:
        c = 100 + int(rng.integers(-15, 16))
        classes[t : t + 3, c - 2 : c + 3] = 2
        t += int(rng.integers(120, 180))
    sc = Scene(classes, "cloud", name=f"patches{seed}")
    return DayInput(compute_tables(sc), B, seed, sc, sc.name)


@pytest.fixture(scope="module")
def days():
    return [_day(1), _day(2)]


@pytest.fixture(scope="module")
def patch_days():
    return [_patch_day(1), _patch_day(2)]


def _cfg(frames: int, **params):
    return {"params": params, "trainer": {"max_frames": frames, "eval_every": None, "eval_every_frames": frames // 2,
                                          "tensorboard": False}}


def _metrics(run_dir: Path):
    import csv

    with (run_dir / "metrics.csv").open() as f:
        return list(csv.DictReader(f))


def test_methods_registered():
    names = method_names()
    for m in METHODS:
        assert m in names


@pytest.mark.parametrize("method,frames,params,loss_key", [
    ("dqn_features", 30_000, dict(num_envs=32, steps_per_batch=32, updates_per_batch=16, batch_size=512,
                                  eps_frames=10_000, learning_starts=2048, horizon=1000), "td_rel"),
    ("ppo_features", 60_000, dict(num_envs=32, steps_per_batch=64, horizon=1000, init_sample_prob=0.1,
                                  entropy_coeff=0.001, lr=3e-3), "loss_critic"),
])
def test_learns_on_tiny_scene(tmp_path, patch_days, method, frames, params, loss_key):
    """DQN's loss goes down (RMS TD error relative to |Q|) and the greedy policy's
    share of the DP optimum goes up on a 3000-step scene whose optimum is far from 'always sample'
    (PPO starts from a policy that rarely samples: 0 % of the optimum)."""
    train, val = [patch_days[0]], [patch_days[1]]
    init = make_learner(method, params, TrainContext(train, val, B, seed=0)).planner()
    before = mean_percent(evaluate_days(init, val, B))
    planner, model = fit(method, _cfg(frames, **params), train, val, tmp_path / "run", B, seed=0)
    after = mean_percent(evaluate_days(planner, val, B))
    rows = [r for r in _metrics(tmp_path / "run") if r["kind"] == "train" and r.get("loss")]
    losses = [float(r[loss_key]) for r in rows]
    k = max(1, len(losses) // 4)
    if method.startswith("dqn"):
        assert np.mean(losses[-k:]) < np.mean(losses[:k])
        assert after > before + 10.0, (before, after)
    else:  # (the critic's loss grows with the returns as the policy improves: no loss criterion)
        assert after > max(90.0, before + 50.0), (before, after)
    assert all(float(r["masked_taken"]) == 0 for r in rows)


@pytest.mark.parametrize("method", ["dqn_features", "ppo_features", "dqn_image"])
def test_masked_actions_never_taken(days, method):
    """Collected data: action == 1 never where action_mask[1] is False (random start SOCs hit SOC < 5)."""
    params = {"num_envs": 16, "steps_per_batch": 64, "horizon": 500}
    if method.startswith("dqn"):
        params.update(eps_init=1.0, eps_end=1.0, learning_starts=10**9)  # fully random exploration
    L = make_learner(method, params, TrainContext([days[0]], [], B, seed=3))
    it = iter(L.batches())
    low = 0
    for _ in range(3):
        b = next(it)
        mask = b["action_mask"][..., 1]
        a = b["action"]
        low += int((~mask).sum())
        assert int(((a == 1) & ~mask).sum()) == 0
        L.update(b)
    L.close()
    assert low > 0  # the mask was exercised


@pytest.mark.parametrize("method", ["dqn_features", "ppo_features"])
def test_value_of_charge_shaping_is_the_potential_difference(days, method):
    """shaping: value_of_charge adds gamma g(SOC') - g(SOC) to each collected reward (g from the DP
    value tables of the training days, 0 after the day's last step), computed here from the world's
    own SOC and the DP directly."""
    from dtlab.algos.dp import solve_dp

    gamma = 0.99
    L = make_learner(method, {"num_envs": 8, "steps_per_batch": 32, "horizon": 400, "gamma": gamma,
                              "shaping": "value_of_charge"}, TrainContext([days[0]], [], B, seed=2))
    V = solve_dp(days[0].tables.best_reward("disk"), B, values=True).value[:-1:16]
    g = (V - V[:, :1]).mean(axis=0)
    assert np.allclose(L.g.numpy(), g, rtol=1e-5) and g[-1] > g[10] > 0 == g[0]
    b = next(iter(L.batches()))
    L.close()
    shaped = b.clone()
    L._shape_rewards(shaped)
    soc = np.rint(b["features"][..., 0].numpy() * B.capacity).astype(int)
    nsoc = np.rint(b["next", "features"][..., 0].numpy() * B.capacity).astype(int)
    term = b["next", "terminated"][..., 0].numpy()
    want = b["next", "reward"][..., 0].numpy() + gamma * np.where(term, 0.0, g[nsoc]) - g[soc]
    assert np.allclose(shaped["next", "reward"][..., 0].numpy(), want, rtol=1e-4, atol=1e-3)
    assert not np.allclose(want, b["next", "reward"][..., 0].numpy())


def test_save_load_and_solve_reproduce_evaluation(tmp_path, days):
    planner, model = fit("ppo_features", _cfg(8192, num_envs=16, steps_per_batch=64), [days[0]], [days[1]],
                         tmp_path / "run", B, seed=0)
    again = get_planner("ppo_features", model)
    assert isinstance(again, DeepPlanner)
    np.testing.assert_array_equal(planner.action_table(days[1]), again.action_table(days[1]))
    r1, r2 = evaluate_days(planner, days, B), evaluate_days(again, days, B)
    assert [r.total_reward for r in r1] == [r.total_reward for r in r2]
    with pytest.raises(ValueError):
        get_planner("dqn_features", model)  # a PPO model file is not a DQN one
    # the short CLI names resolve to the variant the file holds
    np.testing.assert_array_equal(get_planner("ppo", model).action_table(days[1]), again.action_table(days[1]))
    with pytest.raises(ValueError, match="not a model of any"):
        get_planner("dqn", model)


def test_action_table_masked_and_shaped(days):
    L = make_learner("dqn_features", {}, TrainContext([days[0]], [], B, seed=0))
    tab = L.planner().action_table(days[0])
    assert tab.shape == (days[0].tables.T, B.n_soc) and tab.dtype == np.int8
    assert not tab[:, : B.min_soc].any()


def test_same_seed_same_model(tmp_path, days):
    cfg = _cfg(6144, num_envs=16, steps_per_batch=64, updates_per_batch=4, batch_size=128, learning_starts=1024)
    outs = []
    for k in range(2):
        torch.manual_seed(1000 + k)  # the global RNG state must not matter
        p, _ = fit("dqn_features", cfg, [days[0]], [], tmp_path / f"r{k}", B, seed=5)
        outs.append(p)
    sd0, sd1 = outs[0].net.state_dict(), outs[1].net.state_dict()
    assert all(torch.equal(sd0[k], sd1[k]) for k in sd0)
    p2, _ = fit("dqn_features", cfg, [days[0]], [], tmp_path / "other", B, seed=6)
    assert not all(torch.equal(sd0[k], p2.net.state_dict()[k]) for k in sd0)


def test_resume_continues(tmp_path, days):
    cfg = _cfg(4096, num_envs=16, steps_per_batch=64)
    fit("ppo_features", cfg, [days[0]], [days[1]], tmp_path / "run", B, seed=0)
    cfg2 = _cfg(8192, num_envs=16, steps_per_batch=64)
    cfg2["trainer"]["eval_every_frames"] = 2048  # a resumed run may change its budget only
    fit("ppo_features", cfg2, [days[0]], [days[1]], tmp_path / "run", B, seed=0, resume=True)
    import json

    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["frames"] == 8192 and s["learner_batches"] == 8


def test_image_planner_sees_the_env_image(days):
    """The planner's pooled image of step t is exactly the env observation at step t."""
    from dtlab.algos.nets import pool_lookahead
    from dtlab.envs import make_env

    d = days[0]
    env = make_env("cloud", days=[(d.scene, d.tables)], mode="eval", observations=("lookahead", "t"))
    td = env.reset()
    pooled = day_pooled_images(d, (8, 8))
    for _ in range(40):
        t = int(td["t"][0])
        assert torch.equal(pool_lookahead(td["lookahead"][0], (8, 8)), pooled[t])
        td = env.step(td.set("action", torch.zeros(1, dtype=torch.int64)))["next"]
        for _ in range(int(np.random.default_rng(t).integers(0, 60))):
            td = env.step(td.set("action", torch.zeros(1, dtype=torch.int64)))["next"]
    e = make_train_env([d], "image", 4, 200, "random", B, seed=0)
    obs = e.reset()
    assert "lookahead" not in obs.keys() and obs["lookahead_pooled"].shape == (4, 3, 13, 26)


def test_image_methods_train_and_plan(tmp_path, days):
    for m in ("dqn_image", "ppo_image"):
        p, model = fit(m, _cfg(2048, num_envs=8, steps_per_batch=128, learning_starts=512, batch_size=64,
                               updates_per_batch=2) if m.startswith("dqn") else _cfg(2048, num_envs=8, steps_per_batch=128,
                                                                                   minibatch_size=256, epochs=1),
                       [days[0]], [days[1]], tmp_path / m, B, seed=0)
        assert p.needs_scene
        tab = get_planner(m, model).action_table(days[1])
        assert tab.shape == (days[1].tables.T, B.n_soc)


def test_plot_curves(tmp_path, days):
    from dtlab.plots import plot_curves

    fit("ppo_features", _cfg(4096, num_envs=16, steps_per_batch=64), [days[0]], [days[1]], tmp_path / "run", B, seed=0)
    png = plot_curves(tmp_path / "run")
    assert png.exists() and png.stat().st_size > 1000


def test_pool_steps_matches_pool_lookahead(days):
    """The numba pooled image (direct and box paths) equals pool_lookahead of the env image, any block."""
    from dtlab.envs.features import pool_steps
    from dtlab.algos.nets import pool_lookahead
    from dtlab.envs.pool import build_pool

    d = days[0]
    pool = build_pool([(d.scene, d.tables)], "disk")
    rows, T = pool.image_rows(), d.tables.T
    ts = np.array([0, 1, 37, 500, T - 101, T - 1])
    for blk in [(8, 8), (4, 8), (5, 7)]:
        direct = pool_steps(rows, ts, pool.geometry.lookahead_radius, blk, box=False)
        for k, t in enumerate(ts):
            ref = pool_lookahead(torch.from_numpy(pool.lookahead_image(0, int(t))), blk).numpy()
            assert np.array_equal(ref, direct[k])
        full = pool_steps(rows, np.arange(T), pool.geometry.lookahead_radius, blk, box=True)
        assert np.array_equal(full[ts], direct)


def test_rich_features_definition_and_env_transform(days):
    """Rich columns follow their definition, and the training env's features carry them at (day, t)."""
    from dtlab.envs.features import rich_features

    d = days[0]
    rf = rich_features(d.tables)
    best = d.tables.best_class["disk"]
    H = 73
    for t in [0, 5, 900, d.tables.T - 30, d.tables.T - 1]:
        w = best[t + 1 : t + 1 + H]
        exp = [(np.argmax(w >= k) + 1) / H if (w >= k).any() else 1.0 for k in range(3)]
        exp += [(w == 2).sum() / H, (w >= 1).sum() / H]
        np.testing.assert_allclose(rf[t], exp, rtol=1e-6)
    env = make_train_env([d], "features", 4, 300, "random", B, seed=0, feature_set="rich")
    td = env.reset()
    for _ in range(3):
        f, t = td["features"], td["t"]
        assert f.shape == (4, 18)
        np.testing.assert_allclose(f[:, 1:13].numpy(), d.tables.scene_features()[t.numpy()], rtol=1e-6)
        np.testing.assert_allclose(f[:, 13:].numpy(), rf[t.numpy()], rtol=1e-6)
        td = env.rand_step(td)["next"]


def test_n_step_returns():
    from tensordict import TensorDict

    from dtlab.algos.dqn import n_step_returns

    Bn, T = 2, 6
    nxt = TensorDict({"obs": torch.arange(Bn * T).view(Bn, T, 1).float() + 1, "reward": torch.ones(Bn, T, 1),
                      "done": torch.zeros(Bn, T, 1, dtype=torch.bool), "terminated": torch.zeros(Bn, T, 1, dtype=torch.bool)},
                     [Bn, T])
    td = TensorDict({"obs": torch.arange(Bn * T).view(Bn, T, 1).float(), "next": nxt}, [Bn, T])
    td["next", "done"][0, 2] = True
    td["next", "terminated"][0, 2] = True
    out = n_step_returns(td, 0.5, 3)
    assert out["steps_to_next_obs"].squeeze(-1).tolist() == [[3, 2, 1, 3, 2, 1], [3, 3, 3, 3, 2, 1]]
    assert out["next", "obs"].squeeze(-1).tolist() == [[3, 3, 3, 6, 6, 6], [9, 10, 11, 12, 12, 12]]
    assert out["next", "terminated"].squeeze(-1).tolist()[0] == [True, True, True, False, False, False]
    np.testing.assert_allclose(out["next", "reward"].squeeze(-1)[1].numpy(), [1.75, 1.75, 1.75, 1.75, 1.5, 1.0])


@pytest.mark.heavy
@pytest.mark.slow
def test_bc_image_learns_the_patches_and_starts_ppo(patch_days, tmp_path):
    """bc_image on the patch days (DP labels, image input) beats sampling whenever allowed; its
    model file loads through the registry with the same totals; ppo_image's init_model starts the
    actor at exactly its weights, and a file of another architecture is refused naming the key."""
    from dtlab.algos.schema import ConfigError

    params = {"fraction": 0.05, "epochs": 4, "batch_size": 256}
    init = make_learner("bc_image", params, TrainContext(list(patch_days), [], B, seed=0)).planner()
    before = mean_percent(evaluate_days(init, patch_days, B))
    planner, model = fit("bc_image", {"params": params, "trainer": {"tensorboard": False, "select": "last"}}, patch_days, [],
                         tmp_path / "bc", B, seed=0)
    after = mean_percent(evaluate_days(planner, patch_days, B))
    assert after > max(80.0, before + 20.0), (before, after)
    loaded = get_planner("bc_image", model)
    assert [r.total_reward for r in evaluate_days(loaded, patch_days, B)] == \
        [r.total_reward for r in evaluate_days(planner, patch_days, B)]
    ctx = TrainContext(list(patch_days), [], B, 0, tmp_path / "ppo")
    base = {"channels": [16, 32], "embed": 64, "hidden": [32, 32], "pixels": "both", "num_envs": 4, "steps_per_batch": 16}
    learner = make_learner("ppo_image", {**base, "init_model": str(model)}, ctx)
    sd, pre = learner.actor_net.state_dict(), loaded.net.state_dict()
    assert all(torch.equal(sd[k], pre[k]) for k in pre)
    learner.close()
    with pytest.raises(ConfigError, match="pixels"):
        make_learner("ppo_image", {**base, "pixels": "fraction", "init_model": str(model)}, ctx)


def test_one_replay_draw_holds_the_draws_of_every_update():
    """DQN draws a batch's minibatches in one ``sample(k * n)``: torchrl's sampler must give the same
    transitions, in order, as ``k`` calls of ``sample(n)`` from the same generator state."""
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
    from torchrl.data.replay_buffers import RandomSampler

    def buffer():
        rb = TensorDictReplayBuffer(storage=LazyTensorStorage(5000), sampler=RandomSampler())
        rb.extend(TensorDict({"i": torch.arange(3000)}, [3000]))
        return rb

    torch.manual_seed(7)
    one = buffer().sample(8 * 256)["i"]
    torch.manual_seed(7)
    rb = buffer()
    each = torch.cat([rb.sample(256)["i"] for _ in range(8)])
    assert torch.equal(one, each)
    assert len(set(one.tolist())) > 1000  # a real draw, not a constant


def test_linear_chain_is_the_sequential():
    """The planners' module-free forward pass gives the numbers of the ``nn.Sequential`` it reads."""
    from dtlab.algos.nets import SplitHead, linear_chain

    torch.manual_seed(0)
    for widths in ([33, 64, 64, 18], [13, 32, 16, 8, 4, 1], [7, 2]):
        layers = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [torch.nn.Linear(a, b), torch.nn.ReLU()]
        net = torch.nn.Sequential(*layers[:-1])
        f = linear_chain([m for m in net if isinstance(m, torch.nn.Linear)])
        for n in (1, 5, 300):
            x = torch.randn(n, widths[0])
            with torch.no_grad():
                assert torch.equal(f(x.clone()), net(x))
    head = SplitHead(17, [32, 32], 2)
    emb, soc = torch.randn(40, 17), torch.rand(101)
    with torch.no_grad():
        table = head.table(emb, soc, chunk=7)
        literal = head(soc[None, :, None].expand(40, 101, 1).reshape(-1, 1), emb[:, None].expand(40, 101, 17).reshape(-1, 17))
    assert torch.allclose(table.reshape(-1, 2), literal, atol=1e-5)  # the split table is the plain forward
