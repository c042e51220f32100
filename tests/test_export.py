"""dtlab export: every learned planner of the base problem as an ONNX / TorchScript / npz policy
folder; the export replayed through the world acts exactly as its planner; the folder runs
without dtlab; bad models and folders are refused with one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from dtlab.algos.base import DayInput  # noqa: E402
from dtlab.algos.export import EXPORTABLE, bench_export, check_export, export_model, load_export  # noqa: E402
from dtlab.algos.trainer import fit  # noqa: E402
from dtlab.cli import main  # noqa: E402
from dtlab.envs.battery import Battery  # noqa: E402
from dtlab.envs.synthetic import generate_scene  # noqa: E402
from dtlab.envs.tables import compute_tables  # noqa: E402

B = Battery()
T0 = {"tensorboard": False, "max_seconds": None}
_DEEP = {"num_envs": 8, "steps_per_batch": 32, "horizon": 300}
#: method -> a config that trains in a second or two (the point is the export, not the skill)
CONFIGS = {
    "qlearning": {"params": {"alpha": 0.1}, "trainer": T0},
    "qlearning_egreedy": {"params": {"episodes": 1, "driver": "tables"}, "trainer": T0},
    "mpc": {"params": {"scale_grid": [0.5, 1.0]}, "trainer": T0},
    "bc": {"params": {"fraction": 0.05, "epochs": 2, "stochastic": True}, "trainer": {**T0, "max_iterations": 20}},
    "dqn_features": {"params": {**_DEEP, "learning_starts": 256, "updates_per_batch": 4, "n_steps": 4},
                     "trainer": {**T0, "max_frames": 2048, "eval_every_frames": 2048}},
    "ppo_features": {"params": {**_DEEP, "epochs": 2, "minibatch_size": 128},
                     "trainer": {**T0, "max_frames": 2048, "eval_every_frames": 2048}},
    "ppo_image": {"params": {**_DEEP, "epochs": 1, "minibatch_size": 128},
                  "trainer": {**T0, "max_frames": 1024, "eval_every_frames": 1024}},
}
FORMATS = {"qlearning": ("npz",), "qlearning_egreedy": ("npz",), "mpc": ("npz",), "bc": ("onnx", "torchscript"),
           "dqn_features": ("onnx", "torchscript"), "ppo_features": ("onnx",), "ppo_image": ("onnx",)}


def _day(seed: int, scenario: str = "cloud", T: int = 600) -> DayInput:
    sc = generate_scene(scenario, T=T, seed=seed, name=f"{scenario}-x{seed}")
    return DayInput(compute_tables(sc), B, seed, sc, sc.name)


@pytest.fixture(scope="module")
def days():
    return [_day(s) for s in (61, 62, 63)] + [_day(64, "storm")]


@pytest.fixture(scope="module")
def models(days, tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    out = {}
    for m, cfg in CONFIGS.items():
        _, path = fit(m, cfg, days[:2], days[2:3], root / m, B, seed=0)
        out[m] = path
    return out


def test_every_exportable_method_is_covered():
    # the last three: the formation test
    assert set(CONFIGS) | {"dqn_image", "bc_image", "ippo", "mappo", "bc_joint"} == set(EXPORTABLE)


@pytest.mark.parametrize("method", list(CONFIGS))
def test_export_replays_its_planner_action_for_action(method, models, days, tmp_path):
    """Through the world, on days it was not trained on (cloud and storm), every action of the
    exported policy (its own runtime, batch 1, the numpy extractor on the lookahead images) equals
    the Python planner's, and so do the day totals."""
    for fmt in FORMATS[method]:
        spec_path = export_model(models[method], tmp_path / fmt, fmt)
        spec = json.loads(spec_path.read_text())
        assert spec["method"] == method and spec["runtime"] == fmt and spec["variant"] == "base"
        assert set(spec["files"]) == {spec["policy_file"], "features.py", "policy_numpy.py"}
        if fmt == "onnx":
            import onnx

            onnx.checker.check_model(onnx.load(str(tmp_path / fmt / "policy.onnx")), full_check=True)
        rows = check_export(tmp_path / fmt, None, days[2:3], B) + check_export(tmp_path / fmt, None, days[3:], B)
        for r in rows:
            assert r.mismatches == 0, (method, fmt, r)
            assert r.reward == r.planner_reward, (method, fmt, r)
        assert sum(r.reward for r in rows) > 0


@pytest.mark.parametrize("method,fmt", [("qlearning", "npz"), ("bc", "onnx")])
def test_bench_times_both_extractors_and_they_act_alike(method, fmt, models, days, tmp_path):
    """``bench_export`` replays a day through the numpy extractor and the compiled one (it raises if
    any action differs) and reports both."""
    spec_path = export_model(models[method], tmp_path / fmt, fmt)
    r = bench_export(spec_path.parent, days[3], B, steps=200, rounds=1)
    assert r["method"] == method and r["steps"] == 200
    for k in ("", "compiled_"):
        assert 0 < r[f"{k}step_median_us"] < r[f"{k}decision_median_us"] <= r[f"{k}decision_p99_us"], (k, r)


def _refused_when_tampered(folder: Path, name: str) -> None:
    """One byte of the export's ``name`` flipped: the folder is refused before anything is loaded."""
    f = folder / name
    raw = bytearray(f.read_bytes())
    raw[-100] ^= 0xFF
    f.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=f"{name}: its SHA-256 does not match"):
        load_export(folder)


def _run_loop(name: str, folder: Path, frames, tmp_path: Path) -> list:
    """Run the docs' onboard loop ``docs/<name>`` on ``frames`` in a process of its own, which must
    never import dtlab or torch; returns the actions it prints."""
    np.save(tmp_path / "frames.npy", np.stack(frames))
    loop = (Path(__file__).resolve().parents[1] / "docs" / name).read_text()
    script = tmp_path / "loop.py"
    script.write_text(loop + "\nimport sys\nassert not any(m == 'dtlab' or m.startswith(('dtlab.', 'torch')) "
                      "for m in sys.modules), sorted(m for m in sys.modules if 'dtlab' in m or 'torch' in m)\n")
    res = subprocess.run([sys.executable, str(script), str(folder), str(tmp_path / "frames.npy")], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_the_onboard_loop_runs_without_dtlab(models, days, tmp_path):
    """The docs' onboard loop: only numpy, onnxruntime and the folder's features.py; its actions
    on a day equal the Python planner's action table along its own trajectory."""
    folder = tmp_path / "dqn"
    export_model(models["dqn_features"], folder, "onnx")
    d = days[2]
    from dtlab.envs.make import make_world

    world = make_world("cloud", 1, days=[(d.scene, d.tables)], mode="eval", observations=("lookahead",), battery=B)
    frames = [world.observe()["lookahead"][0].copy()]
    for _ in range(d.T - 1):
        frames.append(world.step(np.zeros(1, dtype=np.int64))["lookahead"][0].copy())
    actions = np.array(_run_loop("export_loop.py", folder, frames, tmp_path))
    from dtlab.algos.deep_base import DeepPlanner

    table = DeepPlanner.load(models["dqn_features"]).action_table(d)
    soc, expect = B.start_soc, []
    for t in range(d.T):
        a = int(table[t, soc])
        expect.append(a)
        r = int(d.tables.best_reward("disk")[t])
        took = a and soc >= B.min_soc and r > 0
        soc = min(B.capacity, soc - (B.sample_cost if took else 0) + B.recharge)
    assert actions.tolist() == expect


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("dtlab: error:"), err
    return err


def test_bad_models_and_folders_are_refused_with_one_line(models, days, tmp_path, capsys):
    run = lambda *a: main(["export", *map(str, a)])  # noqa: E731
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model at all")
    assert run("--model", junk, "--format", "onnx", "--out", tmp_path / "a") == 2
    assert "not a dtlab model" in _err(capsys)
    other = tmp_path / "other.npz"
    np.savez(other, method=np.asarray("simulated_annealing"))  # a method dtlab export does not know
    assert run("--model", other, "--format", "npz", "--out", tmp_path / "b") == 2
    assert "does not know" in _err(capsys)
    assert run("--model", models["qlearning"], "--format", "onnx", "--out", tmp_path / "c") == 2
    assert "--format npz" in _err(capsys)
    assert run("--model", models["bc"], "--format", "npz", "--out", tmp_path / "c") == 2
    assert "network" in _err(capsys)
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("mine")
    assert run("--model", models["bc"], "--format", "onnx", "--out", full) == 2
    assert "not empty" in _err(capsys)
    assert run("--model", models["bc"], "--format", "onnx", "--out", full, "--force") == 0
    capsys.readouterr()
    assert (full / "x").read_text() == "mine"  # --force replaces the export's files only
    # a slew-trained model is another variant's
    from dtlab.envs.variants.slew import SlewOptions

    _, slew_q = fit("qlearning", {"params": {"alpha_grid": [0.1], "first_n": 200}, "trainer": T0}, days[:1], [],
                    tmp_path / "slewq", B, seed=0, variant=SlewOptions(9, 1, 1))
    assert run("--model", slew_q, "--format", "npz", "--out", tmp_path / "d") == 2
    assert "variant" in _err(capsys)
    # a folder whose files no longer match its spec
    ts = tmp_path / "ts"
    assert run("--model", models["dqn_features"], "--format", "torchscript", "--out", ts) == 0
    capsys.readouterr()
    pol = ts / "policy.pt"
    raw = bytearray(pol.read_bytes())
    raw[len(raw) // 2] ^= 0xFF  # one byte flipped
    pol.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="SHA-256 does not match"):
        load_export(ts)
    assert main(["export", "--check", str(ts), "--quick"]) == 2
    assert "SHA-256" in _err(capsys)
    spec = json.loads((full / "spec.json").read_text())
    spec["runtime"] = "torchscript"
    (full / "spec.json").write_text(json.dumps(spec))
    assert main(["export", "--check", str(full), "--quick"]) == 2
    assert "do not fit together" in _err(capsys)
    assert main(["export", "--check", str(tmp_path / "nothing"), "--quick"]) == 2
    assert "no spec.json" in _err(capsys)


# ---------------------------------------------------------------- the eclipse variant (a periodic timeline)
ECL_CONFIGS = {
    "qlearning": CONFIGS["qlearning"], "mpc": CONFIGS["mpc"],
    "bc": {"params": {"fraction": 0.05, "epochs": 2, "features": "presence"}, "trainer": {**T0, "max_iterations": 20}},
    "bc_rich": {"params": {"fraction": 0.05, "epochs": 2, "features": "rich"}, "trainer": {**T0, "max_iterations": 20}},
    "dqn_features": {"params": {**CONFIGS["dqn_features"]["params"], "features": "rich"},
                     "trainer": CONFIGS["dqn_features"]["trainer"]},
}


@pytest.mark.heavy
@pytest.mark.slow  # make test's budget (CI runs it in make test-slow)
def test_eclipse_exports_carry_the_timeline_and_replay_action_for_action(days, tmp_path, capsys):
    """Models trained in the eclipse variant export with one orbit of its timeline
    (``timeline.npz``: recharge, context, extra features) and replay their planner's every action
    on cloud and storm days; the model's variant and options are checked against those given."""
    from dtlab.envs import variants

    ecl = variants.options("eclipse", eclipse_fraction=0.36, orbit_steps=240, eclipse_phase=30)
    edays = [DayInput(d.tables, B, d.day_seed, d.scene, d.name, ecl) for d in days]
    for method, cfg in ECL_CONFIGS.items():
        _, path = fit(method.removesuffix("_rich"), cfg, edays[:2], edays[2:3], tmp_path / "m" / method, B, seed=0, variant=ecl)
        fmt = "npz" if method in ("qlearning", "mpc") else "onnx"
        spec_path = export_model(path, tmp_path / method, fmt, variant=ecl)
        spec = json.loads(spec_path.read_text())
        assert spec["variant"] == "eclipse" and spec["variant_options"]["orbit_steps"] == 240
        assert spec["timeline"]["period"] == 240 and spec["timeline"]["n_context"] == 8
        assert "timeline.npz" in spec["files"]
        if method in ("bc", "bc_rich", "dqn_features"):
            names = [c["name"] for c in spec["inputs"][0]["columns"]]
            assert names[13:15] == ["illumination", "to_transition"] and len(names) == spec["inputs"][0]["shape"][1]
            assert len(names) == (15 if method == "bc" else 20)  # presence BC reads columns of the default vector
        for group in (edays[2:3], edays[3:]):  # cloud, then storm
            rows = check_export(spec_path.parent, None, group, B)
            assert all(r.mismatches == 0 and r.reward == r.planner_reward for r in rows), (method, rows)
        if method == "dqn_features":
            run = lambda *a: main(["export", *map(str, a)])  # noqa: E731
            assert run("--model", path, "--format", "onnx", "--out", tmp_path / "as_base") == 2
            assert "'eclipse' variant" in _err(capsys)  # exported as the base problem's
            assert run("--model", path, "--format", "onnx", "--out", tmp_path / "other", "--variant", "eclipse",
                       "--orbit-steps", "300", "--eclipse-phase", "30") == 2
            assert "orbit_steps" in _err(capsys)  # trained with another orbit
            assert main(["export", "--check", str(tmp_path / method), "--quick", "--variant", "slew"]) == 2
            assert "spec.json names" in _err(capsys)
            _refused_when_tampered(tmp_path / method, "timeline.npz")
    # a base model is not an eclipse one
    _, base_q = fit("qlearning", CONFIGS["qlearning"], days[:2], days[2:3], tmp_path / "bq", B, seed=0)
    with pytest.raises(ValueError, match="plays the 'base' variant, not 'eclipse'"):
        export_model(base_q, tmp_path / "bq_ecl", "npz", variant=ecl)


SLEW_CONFIGS = {
    "qlearning": CONFIGS["qlearning"],
    "bc": {"params": {"fraction": 0.05, "epochs": 2, "stochastic": True}, "trainer": {**T0, "max_iterations": 20}},
    "bc_window": {"params": {"fraction": 0.05, "epochs": 2, "slew_window": True, "stochastic": False},
                  "trainer": {**T0, "max_iterations": 20}},
    "dqn_features": CONFIGS["dqn_features"],
    "ppo_features": CONFIGS["ppo_features"],
}


@pytest.mark.heavy
@pytest.mark.slow
def test_slew_exports_carry_the_cells_and_replay_action_for_action(days, tmp_path, capsys):
    """Models trained in the slew variant export with its pointing-cell grid (``cells.npz``) and
    replay their planner's every action code (move and sample) on cloud and storm days, the
    export's own loop tracking where the boresight points; the slew options are checked."""
    from dtlab.envs import variants

    slew = variants.options("slew", rate=2, slew_cost=1)
    sdays = [DayInput(d.tables, B, d.day_seed, d.scene, d.name, slew) for d in days]
    for method, cfg in SLEW_CONFIGS.items():
        _, path = fit(method.removesuffix("_window"), cfg, sdays[:2], sdays[2:3], tmp_path / "m" / method, B, seed=0,
                      variant=slew)
        fmts = {"qlearning": ("npz",), "dqn_features": ("onnx", "torchscript")}.get(method, ("onnx",))
        for fmt in fmts:
            spec_path = export_model(path, tmp_path / method, fmt, variant=slew, force=True)
            spec = json.loads(spec_path.read_text())
            assert spec["variant"] == "slew" and spec["variant_options"]["rate"] == 2 and spec["timeline"] is None
            assert spec["cells"]["n_moves"] == 25 and spec["cells"]["n_actions"] == 50 and "cells.npz" in spec["files"]
            if method == "bc_window":  # + the cell one-hot and 19 blocks of classes 1, 2 per cell
                assert spec["inputs"][0]["feature_set"] == "window"
                assert spec["inputs"][0]["shape"] == [None, 65 + 45 + 2 * 19 * 45] == [None, len(spec["inputs"][0]["columns"])]
            elif method != "qlearning":
                assert spec["inputs"][0]["shape"] == [None, 15 + 50] and len(spec["inputs"][0]["columns"]) == 65
            for group in (sdays[2:3], sdays[3:]):  # cloud, then storm
                rows = check_export(spec_path.parent, None, group, B)
                assert all(r.mismatches == 0 and r.reward == r.planner_reward for r in rows), (method, fmt, rows)
        if method == "dqn_features":
            run = lambda *a: main(["export", *map(str, a)])  # noqa: E731
            assert run("--model", path, "--format", "onnx", "--out", tmp_path / "as_base") == 2
            assert "'slew' variant" in _err(capsys)
            assert run("--model", path, "--format", "onnx", "--out", tmp_path / "rate1", "--variant", "slew") == 2
            assert "rate" in _err(capsys)  # trained with rate 2
            _refused_when_tampered(tmp_path / method, "cells.npz")


@pytest.mark.parametrize("method", ["dqn_features", "bc_window"])
def test_the_slew_onboard_loop_runs_without_dtlab(days, tmp_path, method):
    """The docs' slew loop (numpy, onnxruntime, the folder's features.py, cells.npz and
    policy_numpy.py): its action codes on a day equal the Python planner's acting in the slew world
    (a DQN on the features; the slew BC on the features, the cell and the cells' class window)."""
    from dtlab.envs import variants
    from dtlab.envs.make import make_world

    slew = variants.options("slew", rate=2, slew_cost=1)
    sdays = [DayInput(d.tables, B, d.day_seed, d.scene, d.name, slew) for d in days]
    name = method.removesuffix("_window")
    _, path = fit(name, SLEW_CONFIGS[method], sdays[:2], sdays[2:3], tmp_path / "m", B, seed=0, variant=slew)
    folder = tmp_path / "sdqn"
    export_model(path, folder, "onnx", variant=slew)
    from dtlab.algos.registry import get_planner

    planner = get_planner(name, model=path, variant=slew)
    d = sdays[2]
    planner.bind([d])
    world = make_world("cloud", 1, days=[(d.scene, d.tables)], mode="eval", battery=B, variant=slew,
                       observations=("lookahead", *planner.required_observations()))
    obs, frames, expect = world.reset(), [], []
    for _ in range(d.T):
        frames.append(obs["lookahead"][0].copy())
        a = planner.act(obs)
        expect.append(int(a[0]))
        obs = world.step(a)
    assert len(set(c >> 1 for c in expect)) > 1  # it moves
    assert _run_loop("export_loop_slew.py", folder, frames, tmp_path) == expect


@pytest.mark.slow  # make test's budget (CI runs it in make test-slow)
def test_formation_exports_replay_every_satellite(days, tmp_path, capsys):
    """IPPO, MAPPO and joint-plan BC actors of a formation export as one satellite's policy with the formation
    in spec.json; replayed with one extractor and ``Crosslink`` per satellite (each fed the pixels
    the others' exports took), every satellite's every action equals the planner's and every
    sample earns the world's reward, crosslink on (trio, rho 0.5) and off (pair)."""
    from dtlab.envs import variants

    # default initialisation (a random actor that samples somewhere): the replay must see samples
    cfg = {"params": {"num_envs": 8, "steps_per_batch": 32, "horizon": 400, "minibatch_size": 256, "init_sample_prob": None},
           "trainer": {**T0, "max_frames": 2048, "eval_every_frames": 2048}}
    forms = {"ippo": (variants.options("constellation", lags=(0, 1, 30), offsets=(0, 0, 20), revisit_value=0.5), "onnx"),
             "mappo": (variants.options("constellation", lags=(0, 40), crosslink=False), "torchscript"),
             "ippo+eclipse": (variants.options("constellation+eclipse", lags=(0, 40), eclipse_fraction=0.36, orbit_steps=240),
                              "onnx"),
             "bc_joint": (variants.options("constellation", lags=(0, 40)), "onnx"),
             # the rich look-ahead columns of each satellite's own track (two tracks: offsets 0 and 30)
             "bc_joint_rich": (variants.options("constellation", lags=(0, 20), offsets=(0, 30)), "onnx")}
    bc_cfg = {"params": {"fraction": 0.5, "batch_size": 512}, "trainer": {**T0, "max_iterations": 100, "eval_every": 100}}
    rich_cfg = {**bc_cfg, "params": {**bc_cfg["params"], "features": "rich"}}
    for name, (c, fmt) in forms.items():
        m = name.split("+")[0].removesuffix("_rich")
        cdays = [DayInput(d.tables, B, d.day_seed, d.scene, d.name, c) for d in days]
        mcfg = rich_cfg if name.endswith("_rich") else bc_cfg if m == "bc_joint" else cfg
        _, path = fit(m, mcfg, cdays[:2], cdays[2:3], tmp_path / "m" / name, B, seed=0, variant=c)
        spec_path = export_model(path, tmp_path / name, fmt, variant=c)
        spec = json.loads(spec_path.read_text())
        f = c.parts()[0] if "+" in name else c
        assert spec["variant"] == c.variant and spec["formation"]["lags"] == list(f.lags)
        if "+" in name:  # the formation flies through an eclipse: one orbit of satellite 0's timeline, the others offset
            assert spec["timeline"]["period"] == 240 and spec["formation"]["timeline_offsets"] == [0, 40]
        width = 21 if name.endswith("_rich") else 16
        assert spec["formation"]["scene_width"] == days[0].scene.W and spec["inputs"][0]["shape"] == [None, width]
        with pytest.raises(ValueError, match="px wide"):  # the model records its scenes' width
            export_model(path, tmp_path / f"{name}-w", fmt, variant=c, scene_width=days[0].scene.W - 20)
        sampled = 0
        for group in (cdays[2:3], cdays[3:]):  # cloud, then storm
            rows = check_export(spec_path.parent, None, group, B)
            assert all(r.mismatches == 0 and r.reward == r.planner_reward for r in rows), (m, rows)
            sampled += sum(r.reward for r in rows)
        assert sampled > 0
    run = lambda *a: main(["export", *map(str, a)])  # noqa: E731
    ippo = tmp_path / "m" / "ippo" / "model.pt"
    assert run("--model", ippo, "--format", "onnx", "--out", tmp_path / "as_base") == 2
    assert "plays constellation" in _err(capsys)
    assert run("--model", ippo, "--format", "onnx", "--out", tmp_path / "pair", "--variant", "constellation",
               "--lags", "0,5") == 2
    err = _err(capsys)
    assert "n_satellites = 3" in err, err
    _, base_q = fit("qlearning", CONFIGS["qlearning"], days[:2], days[2:3], tmp_path / "bq", B, seed=0)
    with pytest.raises(ValueError, match="variant"):
        export_model(base_q, tmp_path / "bq_c", "npz", variant=forms["ippo"][0])
    sp = tmp_path / "ippo" / "spec.json"  # a formation section that cannot be read: one line, before any day is built
    doc = json.loads(sp.read_text())
    del doc["formation"]["lags"]
    sp.write_text(json.dumps(doc))
    assert main(["export", "--check", str(tmp_path / "ippo"), "--quick"]) == 2
    assert "formation" in _err(capsys)
    with pytest.raises(ValueError, match="trained in the constellation[+]eclipse variant"):  # not without its eclipse
        export_model(tmp_path / "m" / "ippo+eclipse" / "model.pt", tmp_path / "no_ecl", "onnx",
                     variant=variants.options("constellation", lags=(0, 40)))


@pytest.mark.parametrize("method", ["ippo", "bc_joint"])
def test_the_formation_onboard_loop_runs_without_dtlab(days, tmp_path, method):
    """The docs' formation loop (every satellite's extractor and Crosslink in one process, numpy and
    onnxruntime only): each satellite's actions over a day equal the planner's for the formation,
    given the images and SOCs the world showed each satellite, and what its samples earned (with
    the others' messages: without crosslink a pixel another took earns half) equals the world's.
    The joint-plan BC actor reads the rich look-ahead columns too (the loop appends them)."""
    from dtlab.envs import variants
    from dtlab.envs.make import make_world
    from dtlab.algos.registry import get_planner

    c = variants.options("constellation", lags=(0, 1, 30), offsets=(0, 0, 20), revisit_value=0.5, crosslink=False)
    cdays = [DayInput(d.tables, B, d.day_seed, d.scene, d.name, c) for d in days]
    # default initialisation (a random actor that samples somewhere): the replay must see samples
    cfg = {"params": {"num_envs": 8, "steps_per_batch": 32, "horizon": 400, "minibatch_size": 256, "init_sample_prob": None},
           "trainer": {**T0, "max_frames": 2048, "eval_every_frames": 2048}}
    if method == "bc_joint":
        cfg = {"params": {"fraction": 0.5, "batch_size": 512, "features": "rich"},
               "trainer": {**T0, "max_iterations": 100, "eval_every": 100}}
    _, path = fit(method, cfg, cdays[:2], cdays[2:3], tmp_path / "m", B, seed=0, variant=c)
    export_model(path, tmp_path / "ex", "onnx", variant=c)
    planner = get_planner(method, model=path, variant=c)
    d = cdays[2]  # a test day
    planner.bind([d])
    world = make_world("cloud", 1, days=[(d.scene, d.tables)], mode="eval", battery=B, variant=c,
                       observations=("lookahead", "soc_level", *planner.required_observations()))
    N, T = 3, d.T
    frames = np.zeros((N, T, 101, 201), dtype=np.uint8)
    socs = np.zeros((N, T), dtype=np.int64)
    expect, rewards = [[] for _ in range(N)], np.zeros(N)
    obs = world.reset()
    for g in range(T + max(c.lags)):
        a = planner.act(obs)
        for i in range(N):
            t = g - c.lags[i]
            if 0 <= t < T:
                frames[i, t], socs[i, t] = obs["lookahead"][0, i], obs["soc_level"][0, i]
                expect[i].append(int(a[0, i]))
        obs = world.step(a)
        rewards += obs["reward"][0, :, 0]
    assert sum(map(sum, expect)) > 50  # it samples
    np.save(tmp_path / "socs.npy", socs)
    np.save(tmp_path / "frames.npy", frames)
    loop = (Path(__file__).resolve().parents[1] / "docs" / "export_loop_formation.py").read_text()
    script = tmp_path / "loop.py"
    script.write_text(loop + "\nimport sys\nassert not any(m == 'dtlab' or m.startswith(('dtlab.', 'torch')) "
                      "for m in sys.modules)\n")
    res = subprocess.run([sys.executable, str(script), str(tmp_path / "ex"), str(tmp_path / "frames.npy"),
                          str(tmp_path / "socs.npy")], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert got["actions"] == expect
    np.testing.assert_allclose(got["earned"], rewards)
