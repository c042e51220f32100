"""The one trainer loop: budgets, evaluation schedule, best-on-validation, resume, configs, DP."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import pytest

from dtlab.algos.base import DayInput, Learner, Planner, TrainContext
from dtlab.algos.evaluate import evaluate_days
from dtlab.algos.registry import get_planner, learner_names, register_learner
from dtlab.algos.schema import ConfigError
from dtlab.algos.trainer import Trainer, fit, split_config
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables


@pytest.fixture(scope="module")
def days():
    return [compute_tables(generate_scene("cloud", T=2000, seed=s)) for s in (21, 22, 23, 24)]


class ThresholdPlanner(Planner):
    """Sample iff SOC >= threshold (a stand-in policy whose quality depends on the threshold)."""

    name = "toy"

    def __init__(self, threshold: int):
        self.threshold = int(threshold)

    def action_table(self, day: DayInput) -> np.ndarray:
        soc = np.arange(day.battery.n_soc)
        return np.repeat((soc >= self.threshold)[None, :], day.tables.T, 0).astype(np.int8)

    def save(self, path) -> None:
        Path(path).write_text(json.dumps({"threshold": self.threshold}))


class ToyLearner(Learner):
    """Batch k sets the threshold to ``schedule[k % len]``; ``frames`` = 10 per batch."""

    name = "toy"
    model_suffix = ".json"

    def __init__(self, schedule, n_batches=None, sleep=0.0):
        self.schedule, self.n, self.sleep = list(schedule), n_batches, sleep
        self.total_batches = n_batches
        self.pos, self.threshold, self.updates = 0, 100, []

    def batches(self):
        k = self.pos
        while self.n is None or k < self.n:
            yield k
            k += 1

    def update(self, batch):
        if self.sleep:
            time.sleep(self.sleep)
        self.threshold = self.schedule[batch % len(self.schedule)]
        self.updates.append(batch)
        self.pos = batch + 1
        return {"threshold": self.threshold}

    def frames(self, batch):
        return 10

    def planner(self):
        return ThresholdPlanner(self.threshold)

    def state_dict(self):
        return {"pos": self.pos, "threshold": self.threshold}

    def load_state_dict(self, state):
        self.pos, self.threshold = state["pos"], state["threshold"]

    def load_planner(self, path, variant=None):
        return ThresholdPlanner(json.loads(Path(path).read_text())["threshold"])


def rows(run: Path, kind: str) -> list[dict]:
    with (run / "metrics.csv").open() as f:
        return [r for r in csv.DictReader(f) if r["kind"] == kind]


def test_iteration_budget_and_eval_schedule(days, tmp_path):
    L = ToyLearner([100, 5, 50])
    Trainer(L, days[:1], Battery(), tmp_path, {"max_iterations": 10, "eval_every": 3}).run()
    assert L.updates == list(range(10))
    assert [int(r["iteration"]) for r in rows(tmp_path, "val")] == [3, 6, 9, 10]  # and once at the end
    assert len(rows(tmp_path, "train")) == 10
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["iterations"] == 10 and s["stopped_by"] == "iterations" and s["frames"] == 100


def test_frame_budget_and_frame_schedule(days, tmp_path):
    L = ToyLearner([5])
    Trainer(L, days[:1], Battery(), tmp_path, {"max_frames": 45, "eval_every": None, "eval_every_frames": 20}).run()
    assert len(L.updates) == 5  # 10 frames per batch: stops at the first batch reaching 45
    assert [int(r["frames"]) for r in rows(tmp_path, "val")] == [20, 40, 50]


def test_seconds_budget(days, tmp_path):
    L = ToyLearner([5], sleep=0.05)
    t0 = time.perf_counter()
    Trainer(L, days[:1], Battery(), tmp_path, {"max_seconds": 0.3, "eval_every": None}).run()
    assert 3 <= len(L.updates) <= 8 and time.perf_counter() - t0 < 5


def test_data_source_end_and_unbounded_source(days, tmp_path):
    L = ToyLearner([5], n_batches=4)
    Trainer(L, days[:1], Battery(), tmp_path / "a", {"eval_every": 100}).run()
    assert len(L.updates) == 4
    with pytest.raises(ConfigError, match="unbounded"):
        Trainer(ToyLearner([5]), days[:1], Battery(), tmp_path / "b", {}).run()


def test_keeps_best_on_validation(days, tmp_path):
    # thresholds: never sample (0 %), sample whenever allowed (good), never again
    L = ToyLearner([101, 5, 101, 101])
    tr = Trainer(L, days[:2], Battery(), tmp_path, {"max_iterations": 4, "eval_every": 1})
    path = tr.run()
    assert json.loads(path.read_text())["threshold"] == 5
    assert tr.state.best_iteration == 2
    last = Trainer(ToyLearner([101, 5, 101, 101]), days[:2], Battery(), tmp_path / "last",
                   {"max_iterations": 4, "select": "last"}).run()
    assert json.loads(last.read_text())["threshold"] == 101


def test_resume_continues_where_it_stopped(days, tmp_path):
    """Q-learning over 4 days: 2 iterations, then resume to 4, equals 4 in one go."""
    cfg = {"params": {"alpha": 0.1}, "trainer": {"max_iterations": 2, "select": "last"}}
    fit("qlearning", cfg, days, days[:1], tmp_path / "r", Battery())
    cfg2 = {"params": {"alpha": 0.1}, "trainer": {"max_iterations": 4, "select": "last"}}
    resumed, _ = fit("qlearning", cfg2, days, days[:1], tmp_path / "r", Battery(), resume=True)
    straight, _ = fit("qlearning", cfg2, days, days[:1], tmp_path / "s", Battery())
    np.testing.assert_array_equal(resumed.Q, straight.Q)
    np.testing.assert_array_equal(resumed.N, straight.N)
    it = [int(r["iteration"]) for r in rows(tmp_path / "r", "train")]
    assert it == [1, 2, 3, 4]  # the resumed run continued at batch 3
    assert [int(r["day"].split(".")[0]) for r in rows(tmp_path / "r", "train")] == [0, 1, 2, 3]


class _Payload:
    """A pickled object whose unpickling would create a file (what a hostile checkpoint does)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_checkpoint_is_data_only(days, tmp_path):
    """numpy arrays round-trip through a checkpoint read with weights_only=True; a file that
    would run code on load, or a damaged one, is refused with a one-line ConfigError naming it."""
    import torch

    from dtlab.algos.model_file import read_checkpoint, write_checkpoint

    Q = np.arange(12, dtype=np.float64).reshape(3, 4)
    write_checkpoint({"learner": {"Q": Q, "n": np.int64(3), "rows": [np.float32(1.5)]}}, tmp_path / "c.pt")
    back = read_checkpoint(tmp_path / "c.pt")
    np.testing.assert_array_equal(back["learner"]["Q"], Q)
    assert back["learner"]["n"] == 3 and back["learner"]["rows"] == [1.5]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]  # no temporary file left behind

    cfg = {"params": {"alpha": 0.1}, "trainer": {"max_iterations": 1}}
    run = tmp_path / "run"
    fit("qlearning", cfg, days[:1], [], run, Battery())
    marker = tmp_path / "code-ran"
    torch.save({"method": "qlearning", "learner": _Payload(marker)}, run / "checkpoint.pt")
    with pytest.raises(ConfigError, match="checkpoint.pt: not a readable checkpoint"):
        fit("qlearning", cfg, days[:1], [], run, Battery(), resume=True)
    assert not marker.exists()
    (run / "checkpoint.pt").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ConfigError, match="not a readable checkpoint"):
        fit("qlearning", cfg, days[:1], [], run, Battery(), resume=True)


def test_resume_bc_matches_uninterrupted(days, tmp_path):
    p = {"fraction": 0.01, "epochs": 2, "batch_size": 256, "stochastic": False}
    fit("bc", {"params": p, "trainer": {"max_iterations": 5, "select": "last"}}, days[:1], [], tmp_path / "r", Battery(), seed=3)
    full = {"params": p, "trainer": {"max_iterations": 12, "select": "last"}}
    a, _ = fit("bc", full, days[:1], [], tmp_path / "r", Battery(), seed=3, resume=True)
    b, _ = fit("bc", full, days[:1], [], tmp_path / "s", Battery(), seed=3)
    import torch

    sa, sb = a.net.state_dict(), b.net.state_dict()
    assert all(torch.allclose(sa[k], sb[k]) for k in sa)


def test_config_validation():
    assert "qlearning" in learner_names() and "bc" in learner_names() and "dp" in learner_names()
    with pytest.raises(ConfigError, match="unknown key 'alpah'"):
        split_config("qlearning", {"params": {"alpah": 0.1}})
    with pytest.raises(ConfigError, match=r"qlearning.params.sweeps: expected int"):
        split_config("qlearning", {"params": {"sweeps": "two"}})
    with pytest.raises(ConfigError, match="is not one of"):
        split_config("qlearning", {"params": {"step_size": "adam"}})
    with pytest.raises(ConfigError, match="trainer: unknown key"):
        split_config("bc", {"trainer": {"max_epochs": 3}})
    with pytest.raises(ConfigError, match="for method 'bc'"):
        split_config("qlearning", {"method": "bc"})
    with pytest.raises(ConfigError, match="unknown key 'epochz'"):
        split_config("bc", {"quick": {"params": {"epochz": 1}}})
    with pytest.raises(ConfigError, match="unknown method"):
        split_config("nope", {})
    params, trainer = split_config("qlearning", {"params": {"alpha": 1}})
    assert params["alpha"] == 1.0 and params["gamma"] == 0.99 and trainer["select"] == "best_val"



def test_scenario_entries_apply_to_their_scenario_under_quick_and_are_validated(days, tmp_path):
    """``scenarios: {storm: {params: ...}}`` changes what a storm run trains with (recorded in its
    config.json), leaves a cloud run (and a run with no scenario named) on the base sections, sits
    under the ``quick`` overrides, and a typo in any entry fails before training."""
    from dtlab.algos.trainer import apply_sections

    cfg = {"params": {"fraction": 0.01, "epochs": 1, "lr": 0.001}, "trainer": {"eval_every": None},
           "scenarios": {"storm": {"params": {"lr": 0.005, "epochs": 2}}}, "quick": {"params": {"epochs": 3}}}
    recorded = {}
    for scen in ("cloud", "storm", None):
        fit("bc", cfg, days[:1], [], tmp_path / str(scen), Battery(), seed=0, scenario=scen)
        recorded[scen] = json.loads((tmp_path / str(scen) / "config.json").read_text())["params"]
    assert (recorded["cloud"]["lr"], recorded["cloud"]["epochs"]) == (0.001, 1)
    assert (recorded["storm"]["lr"], recorded["storm"]["epochs"]) == (0.005, 2)
    assert (recorded[None]["lr"], recorded[None]["epochs"]) == (0.001, 1)
    quick_storm = apply_sections("bc", cfg, "storm", quick=True)
    assert quick_storm["params"] == {"fraction": 0.01, "epochs": 3, "lr": 0.005} and "scenarios" not in quick_storm
    with pytest.raises(ConfigError, match="unknown key 'lrr'"):
        split_config("bc", {"scenarios": {"storm": {"params": {"lrr": 1}}}})
    with pytest.raises(ConfigError, match="scenarios must map scenario names"):
        split_config("bc", {"scenarios": {"storms": {"params": {"lr": 1}}}})
    with pytest.raises(ConfigError, match=r"scenarios.cloud must be a mapping with keys params"):
        split_config("bc", {"scenarios": {"cloud": {"epochs": 2}}})

def test_shipped_configs_are_valid():
    """Every method config shipped under configs/ (all variants), and every reproduce config."""
    import yaml

    from dtlab.config import load_reproduce

    root = Path(__file__).resolve().parents[1] / "configs"
    files = sorted((root / "methods").rglob("*.yaml"))
    assert len(files) >= 7
    for f in files:
        cfg = yaml.safe_load(f.read_text())
        split_config(cfg["method"], cfg)
    for f in sorted(root.glob("reproduce*.yaml")):
        cfg = load_reproduce(f)
        for name, mcfg in cfg.learned.items():
            split_config(name, mcfg)


def test_dp_goes_through_the_same_entry(days, tmp_path):
    planner, path = fit("dp", {}, days[:1], days[1:2], tmp_path, Battery())
    assert json.loads(path.read_text()) == {"method": "dp"}
    assert evaluate_days(planner, days[1:2], Battery())[0].percent_of_optimum == 100.0
    assert json.loads((tmp_path / "summary.json").read_text())["best_val_percent"] == 100.0
    assert get_planner("dp", path).name == "dp"


def test_registered_learner_plugs_in(days, tmp_path):
    """A new method (as algos/deep.py registers DQN/PPO) runs under fit without touching the loop."""

    @register_learner("toy_for_test", params={})
    def make(params, ctx: TrainContext):
        assert ctx.train_days and ctx.battery == Battery()
        return ToyLearner([101, 5], n_batches=3)

    planner, path = fit("toy_for_test", {"trainer": {"eval_every": 1}}, days[:1], days[1:2], tmp_path, Battery())
    assert planner.threshold == 5 and path.name == "model.json"


class TinyBench:
    """A stand-in benchmark: ``split(name)`` returns lists of small days."""

    def __init__(self, scenario: str, seeds=(31, 32, 33, 34)):
        d = [compute_tables(generate_scene(scenario, T=1500, seed=s)) for s in seeds]
        self.splits = {"train": d[:2], "val": d[2:3], "test": d[3:]}

    def split(self, name):
        return self.splits[name]


def test_ablation_sweeps_write_rows_and_figures(tmp_path):
    """The three ablation sweeps (cut down to a few quick cells) give the figures' rows and PNGs."""
    from dtlab.sweep import run_ablation
    from dtlab.config import load_reproduce

    cfg = load_reproduce()
    files = {
        "qlearning_stepsize": "ablation: qlearning_stepsize\nbase: {method: qlearning, scenario: cloud, method_config: {}}\n"
                              "cells: [{label: paper, params.alpha: 0.4}, {label: 1/n, params.step_size: 1/n}]\n",
        "fig5_qlearning_n": "ablation: fig5_qlearning_n\nbase: {method: qlearning, scenario: cloud, method_config: {}, "
                            "measure: [candidates]}\nfixed: {trainer.eval_every: 1, params.alpha: 0.1}\n"
                            "grid: {params.first_n: [300, 1500], params.mode: [per_day, pooled]}\ncells: [{label: a}]\n",
        "fig6_bc_fraction": "ablation: fig6_bc_fraction\nbase: {method: bc, scenario: cloud, method_config: {}, "
                            "measure: [bc_acting]}\nfixed: {trainer.max_iterations: 30, trainer.eval_every: null}\n"
                            "grid: {params.fraction: [0.01, 0.03]}\n",
    }
    figs = []
    for name, text in files.items():
        (tmp_path / f"{name}.yaml").write_text(text)
        figs.append(run_ablation(tmp_path / f"{name}.yaml", cfg, tmp_path, quick=True, workers=1))
    assert [f.name for f in figs] == ["qlearning_stepsize.png", "fig5_qlearning_n.png", "fig6_bc_fraction.png"]
    assert all(f.exists() and f.stat().st_size > 1000 for f in figs)
    fig5 = json.loads((tmp_path / "ablations" / "fig5_qlearning_n.json").read_text())
    assert [r["n"] for r in fig5] == [300, 1500] and all(r["models"] == 2 for r in fig5)  # one per training day
    assert all(r["per_day_min"] <= r["selected_test"] <= r["per_day_max"] for r in fig5)
    fig6 = json.loads((tmp_path / "ablations" / "fig6_bc_fraction.json").read_text())
    assert fig6[1]["demonstrations"] > fig6[0]["demonstrations"]
    steps = json.loads((tmp_path / "ablations" / "qlearning_stepsize.json").read_text())
    assert [r["step_size"] for r in steps] == ["constant", "1/n"]
    (tmp_path / "bad.yaml").write_text("ablation: fig5_qlearning_n\nbase: {method: qlearning}\ngrid: {params.n_valuez: [1]}\n")
    with pytest.raises(ConfigError, match="unknown key"):
        run_ablation(tmp_path / "bad.yaml", cfg, tmp_path, quick=True)


def test_cli_train_on_scene_files_then_solve(tmp_path, capsys):
    from dtlab.cli import main
    from dtlab.envs.scene import save_scene

    files = []
    for s in (41, 42):
        p = tmp_path / f"s{s}.npz"
        save_scene(generate_scene("cloud", T=1500, seed=s), p)
        files.append(str(p))
    cfg = tmp_path / "q.yaml"
    cfg.write_text("method: qlearning\nparams: {alpha: 0.1}\n")
    out = tmp_path / "run"
    assert main(["train", "--config", str(cfg), "--train-scenes", files[0], "--val-scenes", files[1],
                 "--out", str(out), "--no-progress"]) == 0
    model = capsys.readouterr().out.strip().splitlines()[-1].split("model: ")[1]
    assert main(["solve", "--scene", files[1], "--method", "qlearning", "--model", model, "--json"]) == 0
    solved = json.loads(capsys.readouterr().out)
    val = json.loads((out / "summary.json").read_text())["best_val_percent"]
    assert solved["percent_of_optimum"] == pytest.approx(val, abs=1e-3)
    cfg.write_text("method: qlearning\nparams: {alpha: fast}\n")
    assert main(["train", "--config", str(cfg), "--train-scenes", files[0], "--out", str(tmp_path / "r2")]) == 2
    assert "expected float" in capsys.readouterr().err
