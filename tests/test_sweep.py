"""`dtlab sweep`: grids over dotted keys on the serial, local and Ray backends; failures, resume; `--set`."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from dtlab.cli import main


def _rows(run):
    return list(csv.DictReader(open(run / "results.csv")))


@pytest.fixture(scope="module")
def smoke_serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "serial"
    assert main(["sweep", "smoke", "--backend", "serial", "--out", str(out), "--no-progress"]) == 0
    return out


def test_smoke_sweep_cells_rows_and_summary(smoke_serial):
    rows = _rows(smoke_serial)
    cells = {(r["params.alpha"], r["seed"]) for r in rows}
    assert cells == {("0.4", "0"), ("0.4", "1"), ("0.1", "0"), ("0.1", "1")}
    assert len(rows) == 4 * 3  # 4 cells x 3 quick test days
    assert all(int(r["reward"]) <= int(r["optimum"]) for r in rows)  # nothing beats the DP optimum
    summary = json.loads((smoke_serial / "summary.json").read_text())["groups"]
    assert sorted(g["params.alpha"] for g in summary) == [0.1, 0.4] and all(g["cells"] == 2 for g in summary)
    md = (smoke_serial / "summary.md").read_text()
    assert "| params.alpha |" in md and "Commit `" in md
    assert (smoke_serial / "params_alpha.png").stat().st_size > 1000
    assert json.loads((smoke_serial / "status.json").read_text())["state"] == "complete"


def test_local_pool_gives_the_serial_numbers(smoke_serial, tmp_path):
    out = tmp_path / "local"
    assert main(["sweep", "smoke", "--workers", "2", "--out", str(out), "--no-progress"]) == 0
    assert (out / "results.csv").read_bytes() == (smoke_serial / "results.csv").read_bytes()


@pytest.mark.slow
def test_ray_gives_the_serial_numbers(smoke_serial, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "ray"
    assert main(["sweep", "smoke", "--backend", "ray", "--workers", "2", "--out", str(out), "--no-progress"]) == 0
    assert (out / "results.csv").read_bytes() == (smoke_serial / "results.csv").read_bytes()


@pytest.mark.slow
@pytest.mark.heavy
def test_ray_cluster_address_gives_the_serial_numbers(smoke_serial, tmp_path):
    """`--backend ray --address` against a real cluster on loopback: a head and one more node started
    with `ray start` (Ray's token authentication with a token of the test's own), stopped after."""
    pytest.importorskip("ray")
    import secrets
    import socket
    import subprocess
    import sys
    from pathlib import Path

    ray_cli = Path(sys.executable).parent / "ray"
    with socket.socket() as sock:  # a free port
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    token = tmp_path / "ray_token"
    token.write_text(secrets.token_hex(32))
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    address = f"127.0.0.1:{port}"

    def ray(*args, timeout=120):
        return subprocess.run([str(ray_cli), *args], env=env, capture_output=True, text=True, timeout=timeout)

    try:
        head = ray("start", "--head", "--port", str(port), "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
                   "--include-dashboard=false", "--disable-usage-stats")
        assert head.returncode == 0, head.stderr[-2000:]
        node = ray("start", "--address", address, "--node-ip-address", "127.0.0.1", "--num-cpus", "1",
                   "--disable-usage-stats")
        assert node.returncode == 0, node.stderr[-2000:]
        nodes = subprocess.run([sys.executable, "-c", f"import ray; ray.init(address='{address}', logging_level='ERROR'); "
                                "print(sum(n['Alive'] for n in ray.nodes()))"], env=env, capture_output=True, text=True,
                               timeout=120)
        assert nodes.stdout.strip().splitlines()[-1] == "2", nodes.stderr[-2000:]
        out = tmp_path / "cluster"
        run = subprocess.run([sys.executable, "-m", "dtlab", "sweep", "smoke", "--backend", "ray", "--address", address,
                              "--workers", "2", "--out", str(out), "--no-progress"], env=env, capture_output=True,
                             text=True, timeout=600)
        assert run.returncode == 0, run.stderr[-2000:]
        assert (out / "results.csv").read_bytes() == (smoke_serial / "results.csv").read_bytes()
    finally:
        ray("stop", "--force", timeout=120)


def test_a_failed_cell_does_not_stop_the_others_and_resume_reruns_only_it(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text("base: {method: bc, scenario: cloud, quick: true}\n"
                 "fixed: {trainer.max_iterations: 20, trainer.eval_every: null}\n"
                 "grid: {params.fraction: [1.0e-9, 0.02]}\n")  # no demonstration at 1e-9: the learner refuses
    out = tmp_path / "run"
    assert main(["sweep", str(f), "--out", str(out), "--no-progress", "--workers", "2"]) == 1  # a process pool
    assert "failed: ValueError: bc: the demonstration set is empty" in capsys.readouterr().out
    rows = _rows(out)
    assert {r["params.fraction"] for r in rows} == {"0.02"} and len(rows) == 3
    assert "## Failed cells" in (out / "summary.md").read_text()
    good = next(p for p in (out / "parts").iterdir() if "0.02" in p.name)
    stamp = good.stat().st_mtime_ns
    assert main(["sweep", str(f), "--out", str(out), "--no-progress", "--backend", "serial", "--resume"]) == 1
    assert good.stat().st_mtime_ns == stamp  # the finished cell was kept, only the failed one ran again
    f.write_text(f.read_text().replace("0.02", "0.03"))
    assert main(["sweep", str(f), "--out", str(out), "--resume", "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err


@pytest.mark.parametrize("text, msg", [
    ("base: {method: qlearning}\ngrid: {params.alpha: 0.4}\n", "must be a non-empty list"),
    ("base: {method: qlearning}\ngird: {params.alpha: [0.4]}\n", "unknown key 'gird'"),
    ("base: {method: qlearning}\ngrid: {params.alpah: [0.4]}\n", "unknown key 'alpah'"),
    ("base: {method: qlerning}\n", "unknown method 'qlerning'"),
    ("base: {method: qlearning}\ngrid: {geometry.lookahead_radius: [-3]}\n", "geometry"),
    ("base: {method: qlearning}\ngrid: {seed: [-1]}\n", "seed must be an integer in [0, 2**32)"),
    ("base: {method: qlearning}\ngrid: {seed: [100000000000000000000000]}\n", "seed must be an integer in [0, 2**32)"),
    ("base: {method: dp}\ngrid: {params.alpha: [0.1]}\n", "has no params"),
    ("[1, 2]\n", "expected a mapping"),
    # hostile files: a grid too large to expand, values YAML makes into dates and sets, deep nesting, alias bombs
    ("base: {method: dp}\ngrid: {label: [%s], seed: [%s], params.x: [%s]}\n" % ((",".join(map(str, range(1000))),) * 3),
     "the grid has 1,000,000,000 cells, over the cap of 10,000 (--max-cells)"),
    ("base: {method: dp}\ngrid: {label: [2020-01-01, b]}\n", "grid.label[0] is a date"),
    ("base: {method: dp}\ngrid: {label: [!!set {a: null}]}\n", "grid.label[0] is a set"),
    ("base: " + "[" * 5000 + "]" * 5000 + "\n", "nested deeper than"),
    ("base: {method: dp}\nfixed: {x: " + "[" * 40 + "]" * 40 + "}\n", "nested more than 32 levels"),
    ("a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join(["*" + chr(97 + i)] * 10)
                                                    + "]\n" for i in range(8)) + "base: {method: dp}\n",
     "more than 1,000,000 values once its aliases are expanded"),
    ("base: {method: qlearning}\ngrid: {geometry.primary_radius: [.nan]}\n", "geometry.primary_radius: expected an integer"),
])
def test_bad_sweep_files_fail_in_one_line(tmp_path, capsys, text, msg):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    assert main(["sweep", str(f), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and not (tmp_path / "run").exists()


def test_sweep_labels_never_leave_the_run_folder(tmp_path):
    """Labels that look like paths name files inside the run folder (parts, model folders)."""
    f = tmp_path / "s.yaml"
    f.write_text("base: {method: qlearning, scenario: cloud, quick: true}\n"
                 "fixed: {trainer.max_iterations: 1, trainer.eval_every: null}\n"
                 f"grid: {{label: ['../../escape', '{tmp_path / 'absolute'}', '..']}}\n")
    out = tmp_path / "deep" / "run"
    assert main(["sweep", str(f), "--out", str(out), "--no-progress", "--backend", "serial"]) == 0
    inside = {p.resolve() for p in out.rglob("*")}
    everything = {p.resolve() for p in tmp_path.rglob("*")} - {f.resolve(), (tmp_path / "deep").resolve(), out.resolve()}
    assert everything <= inside, sorted(map(str, everything - inside))[:5]
    assert len(_rows(out)) == 3 * 3


def test_sweep_over_geometry_reaches_the_planner(tmp_path):
    """Keys outside params/trainer go to the reproduce config: a shorter lookahead view gives MPC a
    shorter plan (R_L - R_P steps) and so another result."""
    f = tmp_path / "g.yaml"
    f.write_text("base: {method: mpc, scenario: storm, quick: true}\n"
                 "fixed: {params.scale_grid: [0.2]}\n"
                 "grid: {geometry.lookahead_radius: [40, 100]}\n")
    out = tmp_path / "run"
    assert main(["sweep", str(f), "--out", str(out), "--no-progress", "--backend", "serial"]) == 0
    rows = _rows(out)
    by = {}
    for r in rows:
        by.setdefault(r["geometry.lookahead_radius"], []).append(float(r["percent_of_optimum"]))
    assert set(by) == {"40", "100"} and np.mean(by["40"]) < np.mean(by["100"]) - 1.0


def test_set_overrides_reach_the_training_config(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--config", "qlearning", "--quick", "--out", str(out), "--no-progress",
                 "--set", "params.alpha_grid=null", "--set", "params.alpha=0.1", "--set", "battery.sample_cost=8",
                 "--set", "battery.min_soc=8"]) == 0
    rec = json.loads((out / "config.json").read_text())
    assert rec["params"]["alpha"] == 0.1 and rec["params"]["alpha_grid"] is None
    assert rec["battery"]["sample_cost"] == 8
    for bad, msg in ((["--set", "params.alpah=1"], "unknown key 'alpah'"), (["--set", "params"], "expected KEY=VALUE"),
                     (["--set", "battery.capacity=nan"], "battery")):
        assert main(["train", "--config", "qlearning", "--quick", "--out", str(tmp_path / "x"), *bad]) == 2
        assert msg in capsys.readouterr().err
    assert main(["reproduce", "--quick", "--methods", "dp", "--set", "seeds=0"]) == 2
    assert "seeds must be >= 1" in capsys.readouterr().err
    assert os.path.exists(out / "model.npz")


@pytest.mark.slow
def test_pool_workers_end_when_the_run_is_killed(tmp_path):
    """A killed sweep or reproduction leaves no process behind (pool workers, their forkserver, the
    resource tracker) still running its jobs (Linux)."""
    import signal
    import subprocess
    import sys
    import time

    if not sys.platform.startswith("linux"):
        pytest.skip("the parent-death signal is Linux's")
    code = ("import time\nfrom dtlab.parallel import run_jobs\n"
            "for _ in run_jobs(time.sleep, [(60,), (60,)], 'local', 2): pass\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def ppid(pid):
        try:
            return int(open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):
            return None

    def descendants(root):
        out, frontier = [], [root]
        while frontier:
            r = frontier.pop()
            kids = [int(d) for d in os.listdir("/proc") if d.isdigit() and ppid(d) == r]
            out += kids
            frontier += kids
        return out

    deadline = time.time() + 60
    while len(descendants(parent.pid)) < 4 and time.time() < deadline:  # tracker, forkserver, 2 workers
        time.sleep(0.2)
    kids = descendants(parent.pid)
    assert len(kids) >= 4, kids
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 20
    while any(os.path.exists(f"/proc/{k}") for k in kids) and time.time() < deadline:
        time.sleep(0.2)
    alive = [k for k in kids if os.path.exists(f"/proc/{k}") and ppid(k) not in (None, 0)]
    assert not alive, f"processes {alive} outlived their killed run"


def test_dropped_worker_caches_give_the_same_numbers(smoke_serial, tmp_path, monkeypatch):
    """Over its memory budget a worker drops what its days cache before a cell (dtlab.cells.trim_caches):
    the cells recompute it, to the same numbers."""
    from dtlab import cells

    monkeypatch.setenv(cells.CACHE_ENV, "1e-9")  # below any process: every cell starts with empty caches
    trimmed = []
    real = cells.trim_caches
    monkeypatch.setattr(cells, "trim_caches", lambda: trimmed.append(real()) or trimmed[-1])
    out = tmp_path / "trimmed"
    assert main(["sweep", "smoke", "--backend", "serial", "--out", str(out), "--no-progress"]) == 0
    assert trimmed and all(trimmed[1:])  # the first cell finds no benchmark loaded yet; each later one drops caches
    assert _rows(out) == _rows(smoke_serial)
    monkeypatch.setenv(cells.CACHE_ENV, "lots")
    with pytest.raises(ValueError, match="DTLAB_WORKER_CACHE_GB='lots': expected a positive number of GiB"):
        cells.cache_budget()
    assert main(["sweep", "smoke", "--backend", "serial", "--out", str(tmp_path / "bad"), "--no-progress"]) == 2
    monkeypatch.setenv(cells.CACHE_ENV, "1000000")
    assert cells.trim_caches() is False


def test_cells_whose_oracle_others_read_run_first(tmp_path, monkeypatch):
    """A learned cell trains without waiting for its oracle cell; the runner starts the oracle cells
    first, so the learned one finds their values instead of computing the oracle again."""
    from dtlab import cells

    order = []
    monkeypatch.setattr(cells, "run_cell", lambda cfg, c, *a: order.append(c.key) or {"rows": []})
    todo = [cells.Cell("learned", "cloud", "ppo_features", oracle="oracle"),
            cells.Cell("rule", "cloud", "greedy_radar"),
            cells.Cell("oracle", "cloud", "dp")]  # the dp row, the oracle of a formation setting
    assert todo[0].cost > todo[2].cost and todo[0].after == ()  # by cost alone the learned cell would go first
    cells.run_cells(None, todo, tmp_path, backend="serial", progress=False)
    assert order == ["oracle", "learned", "rule"]
