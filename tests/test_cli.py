"""The CLI: bad scene files and arguments are refused with one line and a non-zero exit; solve/JSON works."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from dtlab.algos.dp import dp_optimum
from dtlab.cli import main
from dtlab.envs.scene import Scene, SceneError, load_scene, save_scene
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables


@pytest.fixture
def good_scene(tmp_path):
    return save_scene(generate_scene("storm", T=3000, seed=4), tmp_path / "good.npz")


def _bad_files(tmp_path):
    ok = np.zeros((50, 21), dtype=np.uint8)
    cases = {
        "dtype": dict(classes=ok.astype(np.int32), scenario=np.asarray("cloud")),
        "values": dict(classes=np.full((50, 21), 7, dtype=np.uint8), scenario=np.asarray("cloud")),
        "rank": dict(classes=np.zeros((50,), dtype=np.uint8), scenario=np.asarray("cloud")),
        "missing": dict(classes=ok),
        "scenario": dict(classes=ok, scenario=np.asarray("fog")),
    }
    paths = {}
    for name, arrays in cases.items():
        p = tmp_path / f"bad_{name}.npz"
        np.savez(p, **arrays)
        paths[name] = p
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    paths["junk"] = junk
    paths["absent"] = tmp_path / "absent.npz"
    return paths


EXPECT = {"dtype": "uint8", "values": "outside", "rank": "rank 2", "missing": "missing key 'scenario'", "scenario": "unknown scenario", "junk": "not a .npz (zip) archive", "absent": "no such scene file"}


@pytest.mark.parametrize("command", ["solve", "info"])
def test_bad_scene_files_refused(tmp_path, capsys, command):
    for name, path in _bad_files(tmp_path).items():
        argv = ["solve", "--scene", str(path), "--method", "dp"] if command == "solve" else ["scenes", "info", str(path)]
        rc = main(argv)
        err = capsys.readouterr().err.strip()
        assert rc == 2, name
        assert len(err.splitlines()) == 1 and err.startswith("dtlab: error:"), err
        assert EXPECT[name] in err, (name, err)
        with pytest.raises(SceneError):
            load_scene(path)


def test_solve_json_reports_dp_and_heuristics(good_scene, capsys):
    opt = int(dp_optimum(compute_tables(load_scene(good_scene)).best_reward("disk"))[100])
    for method in ["dp", "random", "greedy_nadir", "greedy_lateral", "greedy_radar", "greedy_window", "greedy_window_tuned"]:
        assert main(["solve", "--scene", str(good_scene), "--method", method, "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["method"] == method and out["dp_optimum"] == opt
        assert 0 <= out["total_reward"] <= opt
        assert abs(sum(out["mix"].values()) - 1) < 1e-9 and out["mix"]["off"] >= 0.79
        assert out["percent_of_optimum"] == pytest.approx(100 * out["total_reward"] / opt, abs=1e-3)
    assert json.loads(json.dumps(out))  # plain JSON types


def test_bad_arguments(good_scene, tmp_path, capsys):
    assert main(["solve", "--scene", str(good_scene), "--method", "nope"]) == 2
    assert "unknown method" in capsys.readouterr().err
    assert main(["solve", "--scene", str(good_scene), "--method", "dp", "--start-soc", "300"]) == 2
    assert "--start-soc" in capsys.readouterr().err
    bad_cfg = tmp_path / "cfg.yaml"
    bad_cfg.write_text("seed: 0\nscenarios: [cloud]\nbogus: 1\n")
    assert main(["reproduce", "--quick", "--config", str(bad_cfg)]) == 2
    assert "unknown key" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["scenes", "make", "--scenario", "cloud", "--days", "0", "--out", str(tmp_path)])
    assert exc.value.code == 2


def test_scenes_make_writes_valid_files(tmp_path, capsys):
    assert main(["scenes", "make", "--scenario", "cloud", "--days", "2", "--seed", "3", "--steps", "400", "--out", str(tmp_path)]) == 0
    paths = capsys.readouterr().out.split()
    assert len(paths) == 2
    s = load_scene(paths[1])
    assert s.scenario == "cloud" and s.classes.shape == (400, 201) and s.meta["seed"] == 4


def test_console_script_exit_code(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, classes=np.zeros((5, 5), np.float32), scenario=np.asarray("cloud"))
    proc = subprocess.run([sys.executable, "-m", "dtlab", "solve", "--scene", str(bad), "--method", "dp"], capture_output=True, text=True)
    assert proc.returncode == 2 and "dtype uint8" in proc.stderr and proc.stdout == ""


def test_scene_roundtrip(tmp_path):
    s = Scene(np.array([[0, 1], [2, 255]], dtype=np.uint8), "storm", {"seed": 3, "source": "x"}, "tiny")
    back = load_scene(save_scene(s, tmp_path / "s.npz"))
    assert np.array_equal(back.classes, s.classes) and back.scenario == "storm" and back.meta["seed"] == 3


@pytest.mark.slow
def test_train_reports_the_selected_models_validation_score(tmp_path, capsys):
    """`dtlab train`'s last lines give the kept model's validation score (measured by the loop when it
    kept it): the score `dtlab evaluate` gives that model on the same days."""
    import re

    assert main(["train", "--config", "qlearning", "--quick", "--no-progress", "--out", str(tmp_path / "t")]) == 0
    score = float(re.search(r"validation: ([0-9.]+) %", capsys.readouterr().out).group(1))
    assert main(["evaluate", "--method", "qlearning", "--model", str(tmp_path / "t" / "model.npz"), "--scenario", "cloud",
                 "--split", "val", "--quick", "--json"]) == 0
    assert f"{json.loads(capsys.readouterr().out)['summary']['pct_mean']:.2f}" == f"{score:.2f}"
