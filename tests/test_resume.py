"""Kill anywhere, resume to the same model: every learner of every variant, killed (SIGKILL) or
interrupted (SIGINT) at a random file event of its run, resumes with ``resume=True`` to the same
model file and the same metrics rows as a run never stopped."""

from __future__ import annotations

import csv
import multiprocessing
import os
import signal
import zlib
from pathlib import Path

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.trainer import fit
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.variants.constellation import ConstellationOptions
from dtlab.envs.variants.eclipse import EclipseOptions
from dtlab.envs.variants.slew import SlewOptions

FORK = multiprocessing.get_context("fork")
B = Battery()
TRAINER = {"tensorboard": False, "max_seconds": None, "log_every": 1}


@pytest.fixture(scope="module")
def days():
    """Four short cloud days with their scenes (image input, slew and constellation need the pixels)."""
    out = []
    for s in (41, 42, 43, 44):
        sc = generate_scene("cloud", T=700, seed=s, name=f"cloud-r{s}")
        out.append(DayInput(compute_tables(sc), B, s, sc, sc.name))
    return out


def _kill_points(run: Path, kill_at: int | None, seen: list, how: str = "kill") -> None:
    """Count the file events of run folder ``run`` (every atomic rename into it, every metrics
    row; not the shared cache's, which a second run finds written) in ``seen``; at the
    ``kill_at``-th, ``how = "kill"`` dies like SIGKILL (``os._exit``: no cleanup, no flush) half-way
    through it (the temporary file written but not renamed, or half a metrics row appended);
    ``how = "int"`` sends itself SIGINT (Ctrl-C) and goes on."""
    from dtlab.algos.metrics import MetricsLog

    real_replace, real_log = os.replace, MetricsLog.log

    def tick(what: str) -> bool:
        seen.append(what)
        if len(seen) == kill_at and how == "int":
            os.kill(os.getpid(), signal.SIGINT)
            return False
        return len(seen) == kill_at

    def replace(src, dst):
        if Path(dst).parent == run and tick(Path(dst).name):
            os._exit(137)
        real_replace(src, dst)

    def log(self, kind, iteration, *a, **k):
        if tick("metrics row"):
            if self.path.exists():
                with self.path.open("a") as f:
                    f.write(f"{kind},{iteration}")
            os._exit(137)
        return real_log(self, kind, iteration, *a, **k)

    os.replace, MetricsLog.log = replace, log


def _train_rows(run: Path) -> list[tuple]:
    with (run / "metrics.csv").open() as f:
        return [tuple(v for k, v in r.items() if k != "seconds" and not k.endswith("_s")) for r in csv.DictReader(f)]  # no timings


def _fit(case: str, days, run, resume: bool = False):
    method, cfg, variant = CASES[case]
    return fit(method, cfg, days[:2], days[2:3], run, B, seed=0, resume=resume, variant=variant)


def _killed_child(case: str, run: str, days, kill_at: int, how: str) -> None:
    import torch

    torch.set_num_threads(1)
    _kill_points(Path(run), kill_at, [], how)
    try:
        _fit(case, days, run)
    except KeyboardInterrupt:
        os._exit(130)
    os._exit(0)


def _deep(**p):
    return {"num_envs": 8, "steps_per_batch": 16, "horizon": 200, **p}


_DQN = _deep(learning_starts=128, updates_per_batch=2, batch_size=64, n_steps=4, buffer_size=512, eps_frames=512)
_PPO = _deep(epochs=2, minibatch_size=64)
_BY_ITERATION = {**TRAINER, "max_frames": None, "eval_every_frames": None, "eval_every": 3, "checkpoint_every": 2}
SLEW = SlewOptions(9, 1, 1)
PAIR = ConstellationOptions(2, (0, 30), (0, 0))
ECLIPSE = EclipseOptions(eclipse_fraction=0.4, orbit_steps=300)

#: case -> (method, config, variant); each trains a few seconds, evaluates and checkpoints often
CASES = {
    "qlearning_egreedy": ("qlearning_egreedy", {"params": {"episodes": 2, "num_envs": 8, "steps_per_batch": 64, "horizon": 200},
                                                "trainer": {**TRAINER, "eval_every": 4, "checkpoint_every": 3}}, None),
    "bc": ("bc", {"params": {"fraction": 0.05, "epochs": 2, "batch_size": 64, "stochastic": False},
                  "trainer": {**TRAINER, "eval_every": 5, "checkpoint_every": 3, "max_iterations": 14}}, None),
    "dqn_features": ("dqn_features", {"params": _DQN, "trainer": {**_BY_ITERATION, "max_iterations": 10}}, None),
    "dqn_image": ("dqn_image", {"params": _DQN, "trainer": {**_BY_ITERATION, "max_iterations": 7}}, None),
    "ppo_features": ("ppo_features", {"params": _PPO, "trainer": {**_BY_ITERATION, "max_iterations": 10}}, None),
    "mappo": ("mappo", {"params": {"num_envs": 4, "steps_per_batch": 16, "horizon": 200, "hidden": 16, "epochs": 2,
                                   "minibatch_size": 32}, "trainer": {**_BY_ITERATION, "max_iterations": 8}}, PAIR),
    "slew/dqn_features": ("dqn_features", {"params": _DQN, "trainer": {**_BY_ITERATION, "max_iterations": 8}}, SLEW),
    "slew/ppo_features": ("ppo_features", {"params": _PPO, "trainer": {**_BY_ITERATION, "max_iterations": 8}}, SLEW),
    "eclipse/ppo_features": ("ppo_features", {"params": _PPO, "trainer": {**_BY_ITERATION, "max_iterations": 8}}, ECLIPSE),
    "slew/qlearning": ("qlearning", {"params": {"alpha_grid": [0.2, 0.1], "first_n": 300},
                                     "trainer": {**TRAINER, "eval_every": 1, "checkpoint_every": 1}}, SLEW),
    "slew/bc": ("bc", {"params": {"fraction": 0.05, "epochs": 2, "stochastic": False},
                       "trainer": {**TRAINER, "eval_every": 4, "checkpoint_every": 3, "max_iterations": 10}}, SLEW),
    "slew/bc_window": ("bc", {"params": {"fraction": 0.05, "epochs": 2, "stochastic": False, "slew_window": True,
                                         "lr_schedule": "cosine"},
                              "trainer": {**TRAINER, "eval_every": 4, "checkpoint_every": 3, "max_iterations": 10}}, SLEW),
}


FAST_CASES = ("dqn_features", "ppo_features")  # the rest run with the slow tests (make test-slow)


@pytest.mark.parametrize("case", [c if c in FAST_CASES else pytest.param(c, marks=pytest.mark.slow) for c in CASES])
def test_killed_or_interrupted_training_resumes_bit_identically(case, days, tmp_path):
    """Two runs of ``case``, one SIGKILLed and one SIGINTed at random file events (checkpoint,
    metrics row, model, summary), each resume to the model file and metrics rows of a run never
    stopped: the checkpoint holds the networks, optimiser, replay buffer, generators and the
    collector's env rows and carrier."""
    from dtlab.algos.metrics import MetricsLog

    seen: list = []
    real = os.replace, MetricsLog.log
    try:
        _kill_points(tmp_path / "straight", None, seen)
        _, straight = _fit(case, days, tmp_path / "straight")
    finally:
        os.replace, MetricsLog.log = real
    n_events = len(seen)
    assert n_events > 8 and "checkpoint.pt" in seen, seen
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    for how in ("kill", "int"):
        kill_at = int(rng.integers(2, n_events - 1))
        run = tmp_path / f"{how}{kill_at}"
        p = FORK.Process(target=_killed_child, args=(case, str(run), days, kill_at, how))
        p.start()
        p.join(120)
        assert p.exitcode in (0, 137, 130), (how, kill_at, p.exitcode)
        stopped = p.exitcode != 0
        _, model = _fit(case, days, run, resume=(run / "checkpoint.pt").exists())
        where = f"{case}: {how} at event {kill_at} of {n_events} ({seen[kill_at - 1]}), exit {p.exitcode}"
        assert stopped or how == "int", where
        assert model.read_bytes() == straight.read_bytes(), where
        assert _train_rows(run) == _train_rows(tmp_path / "straight"), where


def test_resume_with_other_settings_is_refused_before_any_day_is_built(tmp_path, capsys, monkeypatch):
    """``dtlab train --resume`` compares the recorded settings (here: ``--quick``, the seed) before it
    reads a scene or builds the benchmark; the error is one line, exit status 2."""
    import dtlab.train as train_cli
    from dtlab.cli import main
    from dtlab.envs.scene import save_scene

    scenes = [str(save_scene(generate_scene("cloud", T=600, seed=s), tmp_path / f"s{s}.npz")) for s in (1, 2)]
    cfg = tmp_path / "q.yaml"
    cfg.write_text("method: qlearning\nparams: {alpha: 0.2}\ntrainer: {max_iterations: 1, tensorboard: false}\n"
                   "quick: {trainer: {max_iterations: 1}}\n")
    argv = ["train", "--config", str(cfg), "--train-scenes", *scenes, "--no-progress", "--out", str(tmp_path / "run")]
    assert main([*argv, "--quick"]) == 0
    (tmp_path / "run" / "status.json").unlink()  # as if it had been killed (a complete run is refused anyway)
    capsys.readouterr()

    def no_days(*a, **k):
        raise AssertionError("days were built before the settings were compared")

    monkeypatch.setattr(train_cli, "_scene_days", no_days)
    for extra, key in (([], "quick = True, not False"), (["--quick", "--seed", "5"], "seed = ")):
        assert main([*argv, "--resume", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("dtlab: error: --resume:") and key in err, err


@pytest.mark.parametrize("variant", ["base", SLEW, PAIR, ECLIPSE], ids=["base", "slew", "constellation", "eclipse"])
def test_world_state_snapshot_continues_exactly(variant, days):
    """``World.get_state`` / ``set_state``: a second world put into the first one's state gives the
    same observations, rewards and resets for the same actions; a world of another shape refuses it."""
    from dtlab.envs.make import make_world

    def world(b):
        return make_world("cloud", b, days=[(d.scene, d.tables) for d in days[:2]], mode="train", horizon=60,
                          start_soc="random", seed=3, variant=variant)

    a, rng = world(4), np.random.default_rng(0)
    n = int(a.action_spec().n)
    shape = (4, a.n_agents) if a.multi_agent else (4,)
    a.reset()
    for _ in range(50):
        a.step(rng.integers(0, n, shape))
        if a.done_rows().any():
            a.reset(a.done_rows())
    snap = a.get_state()
    b = world(4)
    b.reset()
    b.set_state(snap)
    for _ in range(150):  # through resets drawn by the restored generator
        act = rng.integers(0, n, shape)
        oa, ob = a.step(act), b.step(act)
        assert oa.keys() == ob.keys() and all(np.array_equal(oa[k], ob[k]) for k in oa)
        done = a.done_rows()
        if done.any():
            ra, rb = a.reset(done), b.reset(done)
            assert all(np.array_equal(ra[k], rb[k]) for k in ra)
    with pytest.raises(ValueError, match="world state"):
        world(2).set_state(snap)


@pytest.mark.parametrize("variant", [SlewOptions(9, 1, 1), ConstellationOptions(2, (0, 30), (0, 0))],
                         ids=["slew", "constellation"])
def test_parallel_rows_step_exactly_as_serial_rows(variant, days, monkeypatch):
    """Large batches step their rows in parallel (numba threads): forced on at a small batch, the
    parallel kernels give the serial kernels' observations, rewards and states bit for bit."""
    from dtlab.envs.make import make_world
    from dtlab.envs.variants import constellation, slew

    def run(parallel: bool):
        monkeypatch.setattr(slew, "PARALLEL_ROWS", 1 if parallel else 1 << 40)
        monkeypatch.setattr(constellation, "PARALLEL_AGENT_ROWS", 1 if parallel else 1 << 40)
        w = make_world("cloud", 37, days=[(d.scene, d.tables) for d in days[:2]], mode="train", horizon=80,
                       start_soc="random", seed=5, variant=variant)
        rng = np.random.default_rng(1)
        n = int(w.action_spec().n)
        shape = (37, w.n_agents) if w.multi_agent else (37,)
        out = [w.reset()]
        for _ in range(120):
            out.append(w.step(rng.integers(0, n, shape)))
            if w.done_rows().any():
                out.append(w.reset(w.done_rows()))
        return out

    serial, parallel = run(False), run(True)
    assert len(serial) == len(parallel)
    for a, b in zip(serial, parallel):
        assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)
