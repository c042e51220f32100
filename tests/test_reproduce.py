"""`dtlab reproduce --quick` end to end: run folder contents agree with each other and with the DP."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from dtlab.cli import main


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "quick"
    rc = main(["reproduce", "--quick", "--out", str(out), "--no-progress", "--no-ablations",
               "--methods", "random,greedy_nadir,greedy_lateral,greedy_radar,greedy_window,dp"])
    assert rc == 0
    return out


def test_run_folder_contents(quick_run):
    for name in ("config.yaml", "results.csv", "table2.md", "table3.md", "percent_of_optimum.png", "summary.json"):
        assert (quick_run / name).stat().st_size > 0, name
    t3 = (quick_run / "table3.md").read_text()
    for label in ("Random", "Greedy Nadir", "Greedy Lateral", "Greedy Radar", "Greedy Window", "Oracle (DP)", "(tuned)"):
        assert label in t3


def test_tables_match_per_day_results(quick_run):
    rows = list(csv.DictReader(open(quick_run / "results.csv")))
    summary = json.loads((quick_run / "summary.json").read_text())["summary"]
    assert {r["split"] for r in rows} == {"test"}
    for scen in ("cloud", "storm"):
        for method, s in summary[scen].items():
            pct = [float(r["percent_of_optimum"]) for r in rows if r["scenario"] == scen and r["method"] == method]
            assert len(pct) == s["days"] == 3
            assert np.mean(pct) == pytest.approx(s["pct_mean"], abs=1e-3)
        dp = [r for r in rows if r["scenario"] == scen and r["method"] == "dp"]
        assert all(r["total_reward"] == r["dp_optimum"] for r in dp)
        for r in rows:
            assert int(r["total_reward"]) <= int(r["dp_optimum"])
            assert float(r["share_off"]) >= 0.79  # the battery rule caps sampling near 20 %


def test_existing_out_folder_refused(quick_run, capsys):
    assert main(["reproduce", "--quick", "--out", str(quick_run), "--methods", "dp"]) == 2
    assert "not empty" in capsys.readouterr().err


def test_config_benchmark_is_the_env_default():
    """configs/reproduce.yaml and dtlab.envs.benchmark.default_spec describe the same days (same cache key),
    so `make_env()`'s default days are the days the tables are reproduced on."""
    from dtlab.config import load_reproduce
    from dtlab.envs.benchmark import default_spec

    cfg = load_reproduce()
    for scen in cfg.scenarios:
        assert cfg.benchmark(scen, quick=False).key() == default_spec(scen).key()
        assert cfg.benchmark(scen, quick=True).key() == default_spec(scen, quick=True).key()


def test_variant_table_shows_cells_moved_only_where_a_method_moves():
    from dtlab.report import variant_table_markdown

    row = {"pct_mean": 90.0, "pct_std": 1.0, "cells_moved_mean": 0.0}
    still = {"cloud": {"dp": row, "greedy_radar_tuned": row}}
    md = variant_table_markdown(still, ["dp", "greedy_radar_tuned"], "eclipse DP optimum", "fitted somewhere")
    head = md.splitlines()[0]
    assert "cells moved" not in md and head.count("|") == 3 and md.splitlines()[1] == "|---|---:|"
    assert "| Greedy Radar (tuned) | 90.00 ± 1.00 |" in md and "(tuned): fitted somewhere." in md
    moving = {"cloud": {"dp": {**row, "cells_moved_mean": 412.4}}}
    md = variant_table_markdown(moving, ["dp"], "slew DP optimum")
    assert "cloud: cells moved / day" in md and "| Oracle (DP) | 90.00 ± 1.00 | 412 |" in md and "(tuned)" not in md


def test_rerun_recomputes_one_methods_rows_and_keeps_the_rest(tmp_path, capsys):
    """``--rerun METHOD`` on a finished reproduction retrains and replays that method's rows under the
    current config (here another ``first_n``) and keeps every other row byte for byte; a change of any
    other setting, or a method the run does not have, is refused (exit 2) and leaves the run as it was;
    provenance and the report say which rows came from which run."""
    out = tmp_path / "r"
    base = ["reproduce", "--quick", "--out", str(out), "--no-progress", "--no-ablations", "--no-tuned",
            "--methods", "greedy_radar,qlearning,dp", "--workers", "1"]
    assert main(base) == 0
    parts = lambda: {p.name: json.loads(p.read_text()) for p in (out / "parts").glob("*.json")}  # noqa: E731
    before, prov0 = parts(), json.loads((out / "provenance.json").read_text())
    assert main([*base, "--rerun", "qlearning", "--set", "seed=1"]) == 2
    assert "--rerun:" in capsys.readouterr().err
    assert main([*base, "--rerun", "mpc"]) == 2
    assert "mpc not among" in capsys.readouterr().err
    assert parts() == before and json.loads((out / "status.json").read_text())["state"] == "complete"
    assert main([*base, "--rerun", "qlearning", "--set", "learned.qlearning.params.first_n=300"]) == 0
    after = parts()
    assert after.keys() == before.keys()
    for k in before:
        if "qlearning" in k:
            assert after[k]["value"]["planner_meta"] != before[k]["value"]["planner_meta"], k
        else:
            assert after[k] == before[k], k
    assert "first_n: 300" in (out / "config.yaml").read_text()
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["rerun"]["methods"] == ["qlearning"] and prov["rerun"]["earlier"]["started"] == prov0["started"]
    assert "It reran the rows of `qlearning`" in (out / "report.md").read_text()
    assert json.loads((out / "status.json").read_text())["state"] == "complete"


def test_a_moved_run_folder_reruns_and_says_which_kept_cells_it_lacks(tmp_path, capsys):
    """A reproduction copied elsewhere (as ``docs/results`` holds one, read from another clone's
    config) reruns a method and keeps the other parts byte for byte; where ``parts/`` of a kept
    cell is gone, the rerun says so and computes that cell again, to the same rows."""
    import shutil

    import yaml

    out, moved = tmp_path / "r", tmp_path / "elsewhere" / "r"
    base = ["reproduce", "--quick", "--no-progress", "--no-ablations", "--no-tuned",
            "--methods", "greedy_radar,greedy_nadir,dp", "--workers", "1"]
    assert main([*base, "--out", str(out)]) == 0
    rec = yaml.safe_load((out / "config.yaml").read_text())
    assert rec["config_file"] == "configs/reproduce.yaml"  # the shipped config, not this clone's path
    shutil.copytree(out, moved)
    rec["config_file"] = "/another/clone/configs/reproduce.yaml"
    (moved / "config.yaml").write_text(yaml.safe_dump(rec, sort_keys=False))
    parts = lambda d: {p.name: p.read_bytes() for p in (d / "parts").glob("*.json")}  # noqa: E731
    before = parts(out)
    capsys.readouterr()
    assert main([*base, "--out", str(moved), "--rerun", "greedy_radar"]) == 0
    assert "have no part" not in capsys.readouterr().out
    after = parts(moved)
    assert after.keys() == before.keys()
    assert all(after[k] == before[k] for k in before if "greedy_radar" not in k)
    rows = lambda d, k: json.loads(parts(d)[k])["value"]["rows"]  # noqa: E731
    assert rows(moved, "cloud-greedy_radar.json") == rows(out, "cloud-greedy_radar.json")
    for k in [k for k in before if "greedy_nadir" in k]:
        (moved / "parts" / k).unlink()
    assert main([*base, "--out", str(moved), "--rerun", "greedy_radar"]) == 0
    assert "2 kept cell(s)" in capsys.readouterr().out
    assert rows(moved, "storm-greedy_nadir.json") == rows(out, "storm-greedy_nadir.json")
    assert (moved / "results.csv").read_text() == (out / "results.csv").read_text()


def test_resume_with_more_seeds_trains_only_the_new_seeds(tmp_path, capsys):
    """``--resume --seeds N`` on a complete reproduction of fewer seeds: the new seeds' cells run,
    every earlier part is kept byte for byte, the tables average over all seeds and the record says
    the new count; resuming it again, or with fewer seeds, is refused (nothing to resume), and so are
    more seeds with any other setting changed."""
    out = tmp_path / "r"
    base = ["reproduce", "--quick", "--out", str(out), "--no-progress", "--no-ablations", "--no-tuned",
            "--methods", "greedy_radar,bc,dp", "--workers", "1"]
    assert main([*base, "--seeds", "1"]) == 0
    parts = lambda: {p.name: p.read_bytes() for p in (out / "parts").glob("*.json")}  # noqa: E731
    before = parts()
    assert sorted(k for k in before if "-bc-" in k) == ["cloud-bc-seed0.json", "storm-bc-seed0.json"]
    assert main([*base, "--seeds", "2", "--resume"]) == 0
    after = parts()
    assert sorted(set(after) - set(before)) == ["cloud-bc-seed1.json", "storm-bc-seed1.json"]
    assert all(after[k] == before[k] for k in before)
    summary = json.loads((out / "summary.json").read_text())["summary"]
    per_seed = [json.loads(after[f"cloud-bc-seed{k}.json"])["value"]["summary"]["pct_mean"] for k in (0, 1)]
    assert summary["cloud"]["bc"]["seeds"] == 2
    assert summary["cloud"]["bc"]["pct_mean"] == pytest.approx(np.mean(per_seed))
    assert "seeds: 2" in (out / "config.yaml").read_text()
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "complete" and status["sessions"] == 2
    capsys.readouterr()
    assert main([*base, "--seeds", "2", "--resume"]) == 2
    assert "is complete; nothing to resume" in capsys.readouterr().err
    assert main([*base, "--seeds", "1", "--resume"]) == 2
    assert "is complete; nothing to resume" in capsys.readouterr().err
    assert main([*base, "--seeds", "3", "--resume", "--set", "seed=1"]) == 2  # new seeds, but another setting too
    assert "was started with seed = 0, not 1" in capsys.readouterr().err
    assert "seeds: 2" in (out / "config.yaml").read_text()
    assert parts() == after and json.loads((out / "status.json").read_text())["state"] == "complete"


@pytest.mark.slow
def test_rerun_of_the_formations_multi_agent_rows(tmp_path, capsys):
    """``--rerun`` in the constellation's formations reproduction: a multi-agent method's rows are
    retrained in every formation under its new config and every other part is kept byte for byte;
    a single-satellite learner (its model is flown in every formation) is refused, the run as it was."""
    out = tmp_path / "f"
    base = ["reproduce", "--config", "reproduce_constellation", "--quick", "--out", str(out), "--no-progress",
            "--methods", "random,qlearning,mappo,dp", "--seeds", "1", "--workers", "2"]
    assert main(base) == 0
    parts = lambda: {p.name: p.read_bytes() for p in (out / "parts").glob("*.json")}  # noqa: E731
    before = parts()
    models = lambda: {m.parent.name: m.read_bytes() for m in (out / "models").glob("*mappo*/model.pt")}  # noqa: E731
    trained = models()
    capsys.readouterr()
    assert main([*base, "--rerun", "qlearning"]) == 2
    assert "single-satellite model is flown in every formation" in capsys.readouterr().err
    assert parts() == before and json.loads((out / "status.json").read_text())["state"] == "complete"
    assert main([*base, "--rerun", "mappo", "--set", "learned.mappo.params.lr=0.002"]) == 0
    after = parts()
    assert after.keys() == before.keys()
    mappo = [k for k in before if k.endswith("_mappo.json")]
    assert len(mappo) == 12  # 3 formations x 2 crosslink settings x 2 scenarios
    assert len(trained) == 12 and models().keys() == trained.keys()
    assert all(models()[k] != trained[k] for k in trained)  # retrained under the new learning rate
    assert all(after[k] == before[k] for k in before if k not in mappo)
    assert "It reran the rows of `mappo`" in (out / "report.md").read_text()
