"""Faults and hostile input: killed runs resume bit-identically, damaged caches are rebuilt,
concurrent writers share a cache, hostile files are refused with one line and exit status 2."""

from __future__ import annotations

import csv
import json
import logging
import multiprocessing
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from dtlab.algos.trainer import fit
from dtlab.cli import main
from dtlab.envs.battery import Battery
from dtlab.envs.benchmark import Benchmark, BenchmarkSpec
from dtlab.envs.files import FileProblem, read_npz
from dtlab.envs.scene import SceneError, load_scene, save_scene
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables

ROOT = Path(__file__).resolve().parent.parent
FORK = multiprocessing.get_context("fork")


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("dtlab: error:"), err
    return err


# ---------------------------------------------------------------- killed training runs
@pytest.fixture(scope="module")
def days():
    return [compute_tables(generate_scene("cloud", T=1500, seed=s)) for s in (31, 32, 33, 34)]


CFG = {"params": {"alpha_grid": [0.4, 0.1], "sweeps": 2}, "trainer": {"eval_every": 1, "checkpoint_every": 1,
                                                                       "tensorboard": False, "max_seconds": None}}


def _kill_points(kill_at: int | None, seen: list) -> None:
    """Count the run's file events (every atomic rename, every metrics row) in ``seen``; at the
    ``kill_at``-th, die like SIGKILL (``os._exit``: no cleanup, no flush), half-way through it:
    the temporary file written but not renamed, or half a metrics row appended."""
    from dtlab.algos.metrics import MetricsLog

    real_replace, real_log = os.replace, MetricsLog.log

    def tick(what: str) -> bool:
        seen.append(what)
        return len(seen) == kill_at

    def replace(src, dst):
        if tick(Path(dst).name):
            os._exit(137)
        real_replace(src, dst)

    def log(self, kind, iteration, *a, **k):
        if tick("metrics row") and self.path.exists():
            with self.path.open("a") as f:
                f.write(f"{kind},{iteration}")
            os._exit(137)
        return real_log(self, kind, iteration, *a, **k)

    os.replace, MetricsLog.log = replace, log


def _killed_child(run_dir: str, days, kill_at: int) -> None:
    _kill_points(kill_at, [])
    fit("qlearning", CFG, days[:3], days[3:], run_dir, Battery(), seed=0)
    os._exit(0)


def _train_rows(run: Path) -> list[tuple]:
    with (run / "metrics.csv").open() as f:
        return [tuple(v for k, v in r.items() if k != "seconds" and not k.endswith("_s")) for r in csv.DictReader(f)]  # no timings


def test_killed_training_resumes_bit_identically(days, tmp_path):
    """10 runs killed at a random write (checkpoint, metrics, model, summary) each resume to the
    same Q-table, visit counts, selected model and metrics rows as a run never killed."""
    from dtlab.algos.metrics import MetricsLog

    seen: list = []
    real = os.replace, MetricsLog.log
    try:
        _kill_points(None, seen)
        straight, _ = fit("qlearning", CFG, days[:3], days[3:], tmp_path / "straight", Battery(), seed=0)
    finally:
        os.replace, MetricsLog.log = real
    n_writes = len(seen)
    assert n_writes > 20 and {"checkpoint.pt", "metrics row", "metrics.csv", "summary.json", "model.npz"} <= set(seen), seen
    rng = np.random.default_rng(10)
    for trial, kill_at in enumerate(rng.integers(1, n_writes, size=10)):
        run = tmp_path / f"killed{trial}"
        p = FORK.Process(target=_killed_child, args=(str(run), days, int(kill_at)))
        p.start()
        p.join(60)
        assert p.exitcode in (0, 137), p.exitcode
        resume = (run / "checkpoint.pt").exists()
        planner, _ = fit("qlearning", CFG, days[:3], days[3:], run, Battery(), seed=0, resume=resume)
        np.testing.assert_array_equal(planner.Q, straight.Q, err_msg=f"trial {trial}, killed at write {kill_at}")
        np.testing.assert_array_equal(planner.N, straight.N)
        assert _train_rows(run) == _train_rows(tmp_path / "straight"), (trial, kill_at)


def test_resume_refuses_other_settings(days, tmp_path):
    from dtlab.algos.schema import ConfigError

    cfg = {"params": {"alpha": 0.2}, "trainer": {"max_iterations": 1, "tensorboard": False}}
    fit("qlearning", cfg, days[:2], [], tmp_path / "r", Battery(), seed=0)
    other = {"params": {"alpha": 0.3}, "trainer": {"max_iterations": 2, "tensorboard": False}}
    with pytest.raises(ConfigError, match=r"started with params\.alpha = 0\.2, not 0\.3"):
        fit("qlearning", other, days[:2], [], tmp_path / "r", Battery(), seed=0, resume=True)
    with pytest.raises(ConfigError, match=r"started with train_days"):
        fit("qlearning", cfg, days[1:3], [], tmp_path / "r", Battery(), seed=0, resume=True)
    with pytest.raises(ConfigError, match=r"started with seed = 0, not 1"):
        fit("qlearning", cfg, days[:2], [], tmp_path / "r", Battery(), seed=1, resume=True)
    longer = {"params": {"alpha": 0.2}, "trainer": {"max_iterations": 2, "tensorboard": False}}
    fit("qlearning", longer, days[:2], [], tmp_path / "r", Battery(), seed=0, resume=True)  # a longer budget is fine
    rec = json.loads((tmp_path / "r" / "config.json").read_text())
    assert rec["trainer"]["max_iterations"] == 2 and rec["budget_history"][0]["max_iterations"] == 1


def _train_argv(tmp_path, out, extra=()):
    scenes = [str(save_scene(generate_scene("cloud", T=800, seed=s), tmp_path / f"s{s}.npz")) for s in (1, 2)]
    cfg = tmp_path / "q.yaml"
    cfg.write_text("method: qlearning\nparams: {alpha: 0.2}\ntrainer: {max_iterations: 2, tensorboard: false}\n")
    return ["train", "--config", str(cfg), "--train-scenes", *scenes, "--no-progress", *(["--out", str(out)] if out else []),
            *extra]


def test_train_run_folders_status_and_unique_names(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = _train_argv(tmp_path, None)
    assert main(argv) == 0 and main(argv) == 0  # the same second: two folders, not one
    runs = sorted(Path("runs").iterdir())
    assert len(runs) == 2, runs
    for r in runs:
        st = json.loads((r / "status.json").read_text())
        assert st["state"] == "complete" and st["finished"]
    capsys.readouterr()
    assert main(_train_argv(tmp_path, runs[0], ["--resume"])) == 2
    assert "is complete" in _one_error_line(capsys)


def test_train_interrupted_status(tmp_path, capsys, monkeypatch):
    import dtlab.algos.trainer as trainer

    monkeypatch.setattr(trainer.Trainer, "_budget_hit", lambda self: (_ for _ in ()).throw(KeyboardInterrupt()))
    out = tmp_path / "run"
    assert main(_train_argv(tmp_path, out)) == 130
    assert json.loads((out / "status.json").read_text())["state"] == "interrupted"


def test_killed_run_reads_as_interrupted(tmp_path):
    from dtlab.runs import read_status

    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    (tmp_path / "status.json").write_text(json.dumps({"state": "running", "pid": child.pid, "host": os.uname().nodename}))
    assert read_status(tmp_path)["state"] == "running"
    child.kill()
    child.wait()
    st = read_status(tmp_path)
    assert st["state"] == "interrupted" and st["killed"]


# ---------------------------------------------------------------- interrupted reproductions
def _reproduce(out, *extra):
    return main(["reproduce", "--quick", "--methods", "dp,greedy_window,qlearning", "--no-tuned", "--no-ablations",
                 "--no-progress", "--out", str(out), *extra])


@pytest.mark.slow
def test_interrupted_reproduce_resumes_to_the_same_results(tmp_path, capsys, monkeypatch):
    import dtlab.runner as rep  # every cell evaluates through it (dtlab.cells.run_cell)

    assert _reproduce(tmp_path / "straight") == 0
    real, calls = rep.evaluate_planner, [0]

    def dying(*a, **k):
        calls[0] += 1
        if calls[0] == 4:  # storm:dp, after the three cloud rows
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(rep, "evaluate_planner", dying)
    out = tmp_path / "cut"
    assert _reproduce(out, "--workers", "1") == 130  # one worker: the cells run here, where the patch is
    assert json.loads((out / "status.json").read_text())["state"] == "interrupted"
    for name in ("report.md", "summary.json", "table3.md", "table2.md", "results.csv"):
        assert not (out / name).exists(), name  # nothing that looks finished
    capsys.readouterr()
    assert _reproduce(out, "--resume", "--methods", "dp") == 2  # other settings: refused, names the key
    assert "started with methods" in _one_error_line(capsys)
    monkeypatch.setattr(rep, "evaluate_planner", real)
    assert _reproduce(out, "--resume") == 0
    assert json.loads((out / "status.json").read_text())["state"] == "complete"
    assert (out / "results.csv").read_text() == (tmp_path / "straight" / "results.csv").read_text()
    assert "Status: complete" in (out / "report.md").read_text()
    a = json.loads((out / "summary.json").read_text())["summary"]
    assert a == json.loads((tmp_path / "straight" / "summary.json").read_text())["summary"]
    st, prov = json.loads((out / "status.json").read_text()), json.loads((out / "provenance.json").read_text())
    assert st["sessions"] == 2 and prov["sessions"] == 2 and not prov["wall_seconds_total_partial"]
    assert prov["wall_seconds_total"] > prov["wall_seconds"] > 0 and st["elapsed_s"] > prov["wall_seconds"] - 1
    assert "the last of 2 sessions of a resumed run" in (out / "report.md").read_text()


@pytest.mark.slow  # make test's budget (CI runs it in make test-slow)
def test_failed_cells_are_logged_and_the_log_goes_when_a_resume_finishes(tmp_path, capsys, monkeypatch):
    import dtlab.runner as rep

    real = rep.evaluate_planner

    def failing(planner, *a, **k):
        if planner.name == "greedy_window":
            raise ValueError("broken rule")
        return real(planner, *a, **k)

    monkeypatch.setattr(rep, "evaluate_planner", failing)
    out = tmp_path / "run"
    assert _reproduce(out, "--workers", "1") == 2
    err = _one_error_line(capsys)
    assert "greedy_window" in err and "broken rule" in err and "--resume" in err
    assert "ValueError: broken rule" in (out / "errors.log").read_text()
    assert json.loads((out / "status.json").read_text())["state"] == "failed"
    monkeypatch.setattr(rep, "evaluate_planner", real)
    assert _reproduce(out, "--resume") == 0
    assert not (out / "errors.log").exists()  # the failures it listed ran again and finished


# ---------------------------------------------------------------- damaged and shared caches
SPEC = BenchmarkSpec("storm", (1, 1, 1), T=1500, W=201, seed=77)


def _arrays(bench):
    return [(d.scene.classes.copy(), d.tables.rewards.copy(), d.tables.primary_counts.copy()) for d in bench.days]


@pytest.mark.parametrize("damage", ["truncate_scene", "empty_tables", "swap_day", "garbage_tables", "drop_manifest",
                                    "garbage_manifest", "other_seed_manifest"])
def test_damaged_cache_is_detected_and_rebuilt(tmp_path, caplog, damage):
    good = _arrays(Benchmark(SPEC, tmp_path))
    folder = Benchmark(SPEC, tmp_path).folder
    d0, d1 = (folder / "storm-d00.npz"), (folder / "storm-d01.npz")
    t0, t1 = (folder / "storm-d00.tables.npz"), (folder / "storm-d01.tables.npz")
    m0 = folder / "storm-d00.manifest.json"
    if damage == "truncate_scene":
        d0.write_bytes(d0.read_bytes()[:500])
    elif damage == "empty_tables":
        t0.write_bytes(b"")
    elif damage == "swap_day":  # another valid day in its place: same sizes, other content
        d0.write_bytes(d1.read_bytes())
        t0.write_bytes(t1.read_bytes())
    elif damage == "garbage_tables":
        b = bytearray(t0.read_bytes())
        b[len(b) // 2] ^= 0xFF
        t0.write_bytes(bytes(b))
    elif damage == "drop_manifest":
        m0.unlink()
    elif damage == "garbage_manifest":
        m0.write_text("{not json")
    elif damage == "other_seed_manifest":
        m = json.loads(m0.read_text())
        m["seed"] = 12345
        m0.write_text(json.dumps(m))
    with caplog.at_level(logging.WARNING, logger="dtlab"):
        again = _arrays(Benchmark(SPEC, tmp_path))
    for (a, b, c), (x, y, z) in zip(good, again):
        np.testing.assert_array_equal(a, x)
        np.testing.assert_array_equal(b, y)
        np.testing.assert_array_equal(c, z)
    notes = [r.getMessage() for r in caplog.records if "regenerating" in r.getMessage()]
    assert len(notes) == 1 and "storm-d00" in notes[0], notes
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="dtlab"):
        _arrays(Benchmark(SPEC, tmp_path))
    assert not caplog.records  # repaired for good


def _fill(cache: str, q) -> None:
    try:
        b = Benchmark(SPEC, cache)
        q.put([int(d.tables.primary_counts.sum()) for d in b.days])
    except BaseException as exc:  # noqa: BLE001 - report any failure to the parent
        q.put(repr(exc))


def test_numba_keeps_the_workqueue_layer_when_its_config_is_reloaded(monkeypatch):
    """numba re-reads its config from the environment whenever a NUMBA_* variable changes (a test
    module or a user script setting one); its OpenMP layer must not come back, or a fork after a
    parallel kernel kills the child (the concurrent-writers test below)."""
    import numba
    from numba.core import config

    import dtlab.envs  # noqa: F401  (sets the layer)

    monkeypatch.setenv("NUMBA_NUM_THREADS", str(config.NUMBA_NUM_THREADS))
    config.reload_config()
    assert numba.config.THREADING_LAYER == "workqueue"


def test_concurrent_writers_share_a_fresh_cache(tmp_path):
    q = FORK.Queue()
    procs = [FORK.Process(target=_fill, args=(str(tmp_path), q)) for _ in range(4)]
    for p in procs:
        p.start()
    out = [q.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(30)
    assert all(isinstance(o, list) for o in out), out
    assert all(o == out[0] for o in out)
    assert not [p for p in Benchmark(SPEC, tmp_path).folder.iterdir() if ".tmp" in p.name]


# ---------------------------------------------------------------- hostile files
def _npy_member(zf: zipfile.ZipFile, name: str, header_shape: tuple, data: bytes, descr: str = "|u1") -> None:
    header = ("{'descr': '%s', 'fortran_order': False, 'shape': %r, }" % (descr, header_shape)).encode()
    pad = 64 - (10 + len(header) + 1) % 64
    header += b" " * pad + b"\n"
    zf.writestr(name, b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header + data)


def test_huge_declared_shape_is_refused_before_allocation(tmp_path):
    p = tmp_path / "huge.npz"
    with zipfile.ZipFile(p, "w") as zf:
        _npy_member(zf, "classes.npy", (10**7, 10**6), b"\x00" * 100)
        _npy_member(zf, "scenario.npy", (), "cloud".encode("utf-32-le"), "<U5")
    with pytest.raises(SceneError, match="over the cap"):
        load_scene(p)


def test_zip_bomb_is_refused(tmp_path, monkeypatch):
    """A 40 MiB array of zeros compresses to a few KiB; over a 16 MiB cap it is refused unread."""
    p = tmp_path / "bomb.npz"
    np.savez_compressed(p, classes=np.zeros(((40 << 20) // 201, 201), dtype=np.uint8), scenario=np.asarray("cloud"))
    assert p.stat().st_size < 1 << 20
    monkeypatch.setenv("DTLAB_MAX_FILE_MB", "16")
    with pytest.raises(SceneError, match="decompresses to .* over the 16 MiB cap"):
        load_scene(p)
    monkeypatch.setenv("DTLAB_MAX_FILE_MB", "-3")
    with pytest.raises(ValueError, match="DTLAB_MAX_FILE_MB"):
        load_scene(p)


def test_lying_header_and_trailing_data_are_damage(tmp_path):
    p = tmp_path / "short.npz"
    with zipfile.ZipFile(p, "w") as zf:
        _npy_member(zf, "classes.npy", (100, 100), b"\x00" * 50)
    with pytest.raises(FileProblem, match="declares 10000 bytes"):
        read_npz(p)
    with zipfile.ZipFile(p, "w") as zf:
        _npy_member(zf, "classes.npy", (2, 2), b"\x00" * 9)
    with pytest.raises(FileProblem, match="trailing bytes"):
        read_npz(p)


def test_scene_file_rules(tmp_path):
    s = generate_scene("cloud", 50, 21, 0)
    np.savez(tmp_path / "extra.npz", classes=s.classes, scenario=np.asarray("cloud"), evil=np.arange(3))
    with pytest.raises(SceneError, match="unknown key 'evil'"):
        load_scene(tmp_path / "extra.npz")
    np.savez(tmp_path / "obj.npz", classes=np.array([s.classes], dtype=object), scenario=np.asarray("cloud"))
    with pytest.raises(SceneError, match="pickled"):
        load_scene(tmp_path / "obj.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(SceneError, match=r"not a \.npz \(zip\) archive"):
        load_scene(tmp_path / "text.npz")


def test_fifo_and_directories_are_refused_without_hanging(tmp_path, capsys):
    fifo = tmp_path / "scene.npz"
    os.mkfifo(fifo)
    assert main(["scenes", "info", str(fifo)]) == 2
    assert "not a regular file" in _one_error_line(capsys)
    assert main(["solve", "--scene", str(tmp_path), "--method", "dp"]) == 2
    assert "is a directory" in _one_error_line(capsys)
    assert main(["train", "--config", str(tmp_path), "--quick"]) == 2
    assert "is a directory, not a config file" in _one_error_line(capsys)
    cfgfifo = tmp_path / "c.yaml"
    os.mkfifo(cfgfifo)
    assert main(["reproduce", "--config", str(cfgfifo), "--quick"]) == 2
    assert "not a regular file" in _one_error_line(capsys)


def test_non_utf8_config_names_the_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"method: qlearning\n\xff\xfe\n")
    assert main(["train", "--config", str(bad), "--quick"]) == 2
    err = _one_error_line(capsys)
    assert str(bad) in err and "UTF-8" in err


@pytest.mark.parametrize("command", ["scenes", "train", "reproduce"])
def test_unusable_out_paths(tmp_path, capsys, command):
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, expect in ((afile, "not a folder|file exists"), (afile / "x", "not a directory"),
                        (Path("/proc/dtlab-out"), "no such file|not permitted|denied|read-only")):
        if command == "scenes":
            argv = ["scenes", "make", "--scenario", "cloud", "--steps", "50", "--out", str(out)]
        elif command == "train":
            argv = _train_argv(tmp_path, out)
        else:
            argv = ["reproduce", "--quick", "--methods", "dp", "--no-tuned", "--no-ablations", "--no-progress", "--out", str(out)]
        assert main(argv) == 2, out
        err = _one_error_line(capsys)
        import re

        assert re.search(expect, err, re.I) and str(out) in err, err


@pytest.mark.parametrize("methods,expect", [("", "no empty entry"), (",", "no empty entry"), ("dp,,greedy_window", "no empty entry"),
                                            ("dp,dp", "named twice"), ("dp,nope", "unknown method 'nope'")])
def test_method_lists_are_validated(tmp_path, capsys, methods, expect):
    assert main(["reproduce", "--quick", "--methods", methods, "--no-progress", "--out", str(tmp_path / "r")]) == 2
    assert expect in _one_error_line(capsys)
    assert not (tmp_path / "r").exists() or not any((tmp_path / "r").iterdir())


def test_non_finite_numbers_are_refused(tmp_path, capsys, monkeypatch):
    # the config is refused before any data is built: an empty cache makes a late check print the
    # days' progress bar before its error
    monkeypatch.setenv("DTLAB_CACHE", str(tmp_path / "cache"))
    cfg = tmp_path / "q.yaml"
    for method, body, key in (("qlearning", "params: {alpha: .nan, alpha_grid: null}", "alpha"),
                              ("qlearning", "params: {gamma: .inf}", "gamma"),
                              ("qlearning", "params: {alpha_grid: [0.4, .nan]}", "alpha_grid[1]"),
                              ("qlearning", "params: {alpha_grid: [0.0]}", "alpha_grid[0]: must be > 0"),
                              ("qlearning", "params: {alpha_grid: []}", "alpha_grid: expected a non-empty list"),
                              ("qlearning", "trainer: {max_seconds: .inf}", "max_seconds"),
                              ("bc", "params: {hidden: [32, 0]}", "hidden[1]: must be >= 1"),
                              ("mpc", "params: {scale_grid: [0.5, .inf]}", "scale_grid[1]")):
        cfg.write_text(f"method: {method}\n{body}\n")
        assert main(["train", "--config", str(cfg), "--quick", "--out", str(tmp_path / "t")]) == 2
        assert key in _one_error_line(capsys)
    assert not (tmp_path / "cache").exists()
    for arg in ("inf", "nan", "-1", "1e999"):
        with pytest.raises(SystemExit) as exc:
            main(["scenes", "make", "--scenario", "cloud", "--out", str(tmp_path / "s"), "--scale-along", arg])
        assert exc.value.code == 2
    capsys.readouterr()
    import shutil

    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    bad = tmp_path / "configs" / "reproduce.yaml"
    bad.write_text(bad.read_text().replace("capacity: 100", "capacity: .nan"))
    assert main(["reproduce", "--config", str(bad), "--quick", "--methods", "dp", "--out", str(tmp_path / "rr")]) == 2
    assert "capacity" in _one_error_line(capsys)


@pytest.mark.parametrize("args,expect", [
    (["--set", "battery.capacity=100000000"], "battery capacity 100,000,000 is over the cap of 1,000"),
    (["--set", "battery.capacity=2**31"], "battery.capacity: expected an integer"),  # YAML reads it as a string
    (["--set", "battery.capacity=1.5"], "battery.capacity: expected an integer, got 1.5"),
    (["--set", "geometry.primary_radius=2.5"], "geometry.primary_radius: expected an integer"),
    (["--set", "benchmark.cloud.field.beta=nan"], "field.beta: expected a finite number"),
    (["--set", "benchmark.cloud.field.beta=.inf"], "field.beta: expected a finite number"),
    (["--set", "benchmark.cloud.width=100000000"], "width 100,000,000 is over the cap"),
    (["--set", "quick.steps=1"], "quick.steps (1) must exceed the lookahead radius"),
    (["--set", "crosslink=false"], "crosslink is a setting of dtlab reproduce's experiment; dtlab evaluate does not use it"),
    (["--set", "formations.x.lags=[0,40]"], "formations is a setting of dtlab reproduce's experiment"),
    (["--set", "learned.bc.params.hidden=[8]"], "learned is a setting of dtlab reproduce's experiment"),
    (["--variant", "constellation", "--lags", "0,1000000000"], "lags (the largest) 1,000,000,000 is over the cap"),
    (["--variant", "constellation", "--n-satellites", "1000"], "n_satellites 1,000 is over the cap of 64"),
])
def test_sizes_and_types_are_checked_before_any_work(tmp_path, capsys, args, expect):
    """Overrides and formation options a kernel would choke on, or allocate terabytes for: one line,
    exit status 2, within seconds (docs/files.md lists the caps)."""
    assert main(["evaluate", "--method", "greedy_window", "--scenario", "cloud", "--quick", *args]) == 2
    assert expect in _one_error_line(capsys)


def test_reproduce_refuses_a_crosslink_without_formations(tmp_path, capsys):
    assert main(["reproduce", "--quick", "--methods", "dp", "--no-progress", "--out", str(tmp_path / "r"),
                 "--set", "crosslink=false"]) == 2
    assert "crosslink is a setting of the constellation's formations" in _one_error_line(capsys)
    assert not (tmp_path / "r").exists()


def test_a_cap_is_raised_by_its_environment_variable(monkeypatch):
    from dtlab.envs.battery import Battery

    with pytest.raises(ValueError, match="DTLAB_MAX_CAPACITY"):
        Battery(capacity=1001, start_soc=100)
    monkeypatch.setenv("DTLAB_MAX_CAPACITY", "2000")
    assert Battery(capacity=1001, start_soc=100).n_soc == 1002
    monkeypatch.setenv("DTLAB_MAX_CAPACITY", "lots")
    with pytest.raises(ValueError, match="expected a positive integer"):
        Battery(capacity=1001, start_soc=100)


def test_hostile_q_model_files(tmp_path):
    from dtlab.algos.qlearning import QTablePlanner

    cfg = {"params": {"alpha": 0.2}, "trainer": {"max_iterations": 1, "tensorboard": False}}
    _, model = fit("qlearning", cfg, [compute_tables(generate_scene("cloud", T=500, seed=1))], [], tmp_path / "r", Battery())
    z = read_npz(model)
    for change, expect in (({"Q": np.full_like(z["Q"], np.nan)}, "non-finite"), ({"battery": z["battery"][:2]}, "5 entries"),
                           ({"unvisited": None}, "unvisited")):
        arrays = {**z, **change}
        arrays = {k: v for k, v in arrays.items() if v is not None}
        p = tmp_path / "bad.npz"
        np.savez(p, **arrays)
        with pytest.raises(ValueError, match=expect):
            QTablePlanner.load(p)


def test_env_step_says_what_it_expects():
    import torch
    from tensordict import TensorDict

    from dtlab.envs.make import make_env

    env = make_env(days=[generate_scene("cloud", 300, 201, 0)], batch_size=4, seed=2**70)  # any size of seed
    env.reset()
    with pytest.raises(ValueError, match=r"batch_size \[4\].*got \[\]"):
        env.step(TensorDict({"action": torch.zeros(3, dtype=torch.int64)}, batch_size=[]))
    with pytest.raises(ValueError, match=r"action 'action' must have shape \[4\], got \[4, 1\]"):
        env.step(TensorDict({"action": torch.zeros(4, 1, dtype=torch.int64)}, batch_size=[4]))
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        make_env(days=[generate_scene("cloud", 300, 201, 0)], batch_size=4, seed=-1)


def test_a_folder_named_like_a_shipped_config_does_not_hide_it(tmp_path, monkeypatch):
    """``dtlab train --config dqn_features`` from a folder that holds a run folder ``dqn_features/``."""
    from dtlab.config import CONFIG_DIR, resolve_config

    monkeypatch.chdir(tmp_path)
    (tmp_path / "dqn_features").mkdir()
    assert resolve_config("dqn_features", "method") == CONFIG_DIR / "methods" / "dqn_features.yaml"
