"""Determinism and seeds: bit-identical trainings, ``dtlab reproduce --seeds``, the README's table."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from dtlab.cli import main

REPO = Path(__file__).resolve().parent.parent
LEARNED = ("qlearning", "qlearning_egreedy", "bc", "bc_image", "mpc", "dqn_features", "dqn_image", "ppo_features",
           "ppo_image")


def _model_arrays(path: Path) -> dict:
    """Every array of a model file (npz or torch), as numpy."""
    if path.suffix == ".npz":
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    out = {}

    def walk(x, key=""):
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{key}.{k}")
        elif isinstance(x, torch.Tensor):
            out[key] = x.numpy()
        elif isinstance(x, np.ndarray):
            out[key] = x
        elif isinstance(x, (list, tuple)):
            for i, v in enumerate(x):
                walk(v, f"{key}.{i}")
        elif isinstance(x, (int, float, str, bool)):
            out[key] = np.asarray(x)

    walk(torch.load(path, weights_only=True, map_location="cpu"))
    return out


@pytest.fixture(scope="module")
def quick_days():
    from dtlab.config import load_reproduce
    from dtlab.envs.benchmark import Benchmark

    cfg = load_reproduce()
    b = Benchmark(cfg.benchmark("storm", quick=True), progress=False)
    return cfg, b.split("train")[:1], b.split("val")


@pytest.mark.parametrize("method", [pytest.param(m, marks=[pytest.mark.slow, pytest.mark.heavy]) if m == "bc_image" else m for m in LEARNED])
def test_two_trainings_give_bit_identical_models(method, quick_days, tmp_path):
    """The same config and seed train the same model, bit for bit, whatever ran before in the process:
    the global generators are scrambled between the two runs (dtlab.algos.seeding seeds them all)."""
    from dtlab.algos.trainer import fit
    from dtlab.config import load_yaml, resolve_config

    cfg, train, val = quick_days
    mcfg = load_yaml(resolve_config(method, "method"))
    if method == "bc_image":  # its CNN's quick budget (300 minibatches, twice) would dominate the test
        mcfg["quick"]["trainer"].update(max_iterations=60, eval_every=30)
    models = []
    for k in range(2):
        torch.manual_seed(1234 + k)
        np.random.seed(99 + k)
        torch.rand(5 + k)
        _, path = fit(method, mcfg, train, val, tmp_path / f"run{k}", cfg.battery, seed=3, quick=True)
        models.append(_model_arrays(path))
    assert models[0].keys() == models[1].keys() and models[0]
    for key in models[0]:
        assert np.array_equal(models[0][key], models[1][key]), (method, key)


def test_deterministic_run_restores_the_process_state():
    from dtlab.algos.seeding import deterministic_run

    torch.set_num_threads(2)
    before = torch.get_rng_state().clone()
    with deterministic_run(7):
        assert torch.get_num_threads() == 1 and torch.are_deterministic_algorithms_enabled()
        a = torch.rand(3)
    with deterministic_run(7):
        assert torch.equal(a, torch.rand(3))
    assert torch.get_num_threads() == 2 and not torch.are_deterministic_algorithms_enabled()
    assert torch.equal(before, torch.get_rng_state())
    with pytest.raises(ValueError, match="seed"):
        with deterministic_run(-1):
            pass


@pytest.mark.slow
@pytest.mark.heavy
def test_reproduce_trains_every_seed_and_reports_the_spread(tmp_path):
    """--seeds 2: BC (seeded) twice, Q-learning (deterministic) once; per-seed rows in results.csv;
    Table 3's mean is the mean over seeds of the per-seed mean over days and its sd over seeds is
    the sd of those means; the per-seed runs equal a single training with that seed."""
    out = tmp_path / "run"
    rc = main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--no-ablations", "--no-tuned",
               "--methods", "qlearning,bc,dp", "--seeds", "2", "--workers", "2"])
    assert rc == 0
    rows = list(csv.DictReader(open(out / "results.csv")))
    summary = json.loads((out / "summary.json").read_text())["summary"]
    for scen in ("cloud", "storm"):
        bc = [r for r in rows if r["scenario"] == scen and r["method"] == "bc"]
        assert sorted({r["seed"] for r in bc}) == ["0", "1"] and len(bc) == 6
        per_seed = [np.mean([float(r["percent_of_optimum"]) for r in bc if r["seed"] == s]) for s in ("0", "1")]
        s = summary[scen]["bc"]
        assert s["seeds"] == 2 and s["per_seed"] == pytest.approx(per_seed, abs=1e-3)
        assert s["pct_mean"] == pytest.approx(np.mean(per_seed), abs=1e-3)
        assert s["seed_std"] == pytest.approx(np.std(per_seed, ddof=1), abs=1e-3)
        assert summary[scen]["qlearning"]["seeds"] == 1 and summary[scen]["qlearning"]["seed_std"] is None
        assert summary[scen]["dp"]["seeds"] == 1
    assert (out / "models" / "cloud-bc-seed1" / "model.pt").exists() and (out / "models" / "cloud-qlearning").is_dir()
    t3 = (out / "table3.md").read_text()
    assert "| Behavioural Cloning | 2 |" in t3 and "| Q-Learning (sweep) | 1 |" in t3
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["command"].startswith("dtlab reproduce") and prov["machine"]["cores"] >= 1 and prov["versions"]["torch"]
    # the seed-1 run of the reproduction is the model a lone training with seed 1 gives
    from dtlab.algos.trainer import fit
    from dtlab.config import load_reproduce
    from dtlab.envs.benchmark import Benchmark

    cfg = load_reproduce()
    b = Benchmark(cfg.benchmark("storm", quick=True), progress=False)
    _, path = fit("bc", cfg.learned["bc"], b.split("train"), b.split("val"), tmp_path / "lone", cfg.battery, seed=1,
                  quick=True)
    a, c = _model_arrays(path), _model_arrays(out / "models" / "storm-bc-seed1" / "model.pt")
    assert all(np.array_equal(a[k], c[k]) for k in a)


def test_seeds_and_workers_are_validated(capsys):
    assert main(["reproduce", "--quick", "--methods", "dp", "--seeds", "0"]) == 2
    assert "--seeds must be an integer >= 1" in capsys.readouterr().err


def test_readme_tables_are_the_committed_reproductions():
    """Every results block of the README is what `dtlab report RUN --readme README.md` writes."""
    from dtlab.readme import readme_differs, readme_runs

    runs = readme_runs(REPO / "README.md")
    assert "docs/results/paper" in runs and len(runs) >= 3, runs  # the paper's, and the variants' tables
    for run in runs:
        assert not readme_differs(REPO / "README.md", REPO / run), \
            f"README.md's results table differs from {run}: run dtlab report {run} --readme README.md"
        assert main(["report", str(REPO / run), "--readme", str(REPO / "README.md"), "--check"]) == 0


def test_report_refuses_an_unfinished_run(tmp_path, capsys):
    (tmp_path / "status.json").write_text(json.dumps({"state": "running", "kind": "reproduce"}))
    (tmp_path / "table3.md").write_text("x")
    (tmp_path / "provenance.json").write_text("{}")
    readme = tmp_path / "R.md"
    from dtlab.readme import END, begin_marker

    readme.write_text(f"a\n{begin_marker('.')}\nold\n{END}\n")  # the run folder, as seen from the README
    assert main(["report", str(tmp_path), "--readme", str(readme)]) == 2
    assert "did not finish" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "nope"), "--readme", str(readme)]) == 2


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("DTLAB_FULL_BUDGET"), reason="full budgets, about 15 minutes: DTLAB_FULL_BUDGET=1")
@pytest.mark.parametrize("method", LEARNED)
def test_full_budget_trainings_are_bit_identical(method, quick_days, tmp_path):
    """As above with each method's full budget (its config without the quick overrides): minutes per method."""
    from dtlab.algos.trainer import fit
    from dtlab.config import load_yaml, resolve_config

    cfg, train, val = quick_days
    mcfg = load_yaml(resolve_config(method, "method"))
    models = [_model_arrays(fit(method, mcfg, train, val, tmp_path / f"run{k}", cfg.battery, seed=3)[1]) for k in range(2)]
    assert models[0].keys() == models[1].keys() and models[0]
    assert all(np.array_equal(models[0][k], models[1][k]) for k in models[0]), method


def test_provenance_names_the_cpu_generation_and_torch_kernels():
    """A virtual machine's model name is often the vendor's line alone: provenance also records the
    CPU's family / model / stepping and the instruction set torch's kernels dispatch to (seeded float
    results can differ between two of them), and the one-line summary shows them when recorded
    (an older record without them reads as before)."""
    import re
    from pathlib import Path

    import torch

    from dtlab.provenance import provenance_line, provenance_start

    m = provenance_start(["reproduce"])["machine"]
    assert m["torch_cpu_capability"] == str(torch.backends.cpu.get_cpu_capability())
    info = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else ""
    got = {k: re.search(rf"^{k}\s*:\s*(\S+)", info, re.M) for k in ("cpu family", "model", "stepping")}
    if all(got.values()):  # the first processor's lines, read here with a regex
        assert m["cpu_id"] == "family {} model {} stepping {}".format(*(g.group(1) for g in got.values()))
    old = {"commit": "a" * 40, "command": "dtlab x", "machine": {"cpu": "AMD EPYC", "cores": 2},
           "versions": {"torch": "2", "numba": "0"}, "wall_seconds": 60}
    assert "AMD EPYC (2 cores), torch 2" in provenance_line(old)
    new = {**old, "machine": {**old["machine"], "cpu_id": "family 26 model 2 stepping 1", "torch_cpu_capability": "AVX512"}}
    assert "AMD EPYC (family 26 model 2 stepping 1, AVX512, 2 cores), torch 2" in provenance_line(new)
