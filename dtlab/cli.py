"""The ``dtlab`` command line: make scenes, solve a scene with any method, train, reproduce, bench.

Every subcommand has ``--help``. Bad input (a malformed scene file, an unknown method, a broken
config) ends with a one-line ``dtlab: error: ...`` on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path

from dtlab.options import add_set_argument, add_variant_arguments, nonneg_int, positive_float, positive_int, variant_from_args

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")


# ---------------------------------------------------------------- scenes
def cmd_scenes_make(args) -> int:
    from dtlab.algos.schema import ConfigError
    from dtlab.config import load_command_config
    from dtlab.envs.scene import save_scene
    from dtlab.envs.synthetic import FieldSpec, generate_scene
    from tqdm.auto import tqdm

    cfg = load_command_config(args.config, args.overrides, "scenes make")
    base = cfg.benchmarks[args.scenario].field if args.scenario in cfg.benchmarks else FieldSpec()
    spec = FieldSpec(
        args.scale_along if args.scale_along else base.scale_along,
        args.scale_cross if args.scale_cross else base.scale_cross,
        args.spectrum or base.spectrum,
        base.beta,
    )
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a folder (--out names the folder of the scene files)")
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in tqdm(range(args.days), desc="scenes", disable=args.days < 2):
        seed = args.seed + i
        scene = generate_scene(args.scenario, args.steps, args.width, seed, spec, f"{args.scenario}-s{seed}")
        paths.append(str(save_scene(scene, out / f"{scene.name}.npz")))
    print("\n".join(paths))
    return 0


def cmd_scenes_info(args) -> int:
    import numpy as np

    from dtlab.envs.scene import load_scene

    scene = load_scene(args.scene)
    counts = np.bincount(scene.classes.ravel(), minlength=256)
    names = scene.spec.class_names
    info = {
        "file": str(args.scene),
        "scenario": scene.scenario,
        "steps": scene.T,
        "width": scene.W,
        "shares": {names[k]: round(float(counts[k]) / scene.classes.size, 5) for k in range(3)},
        "no_data": round(float(counts[255]) / scene.classes.size, 5),
        "meta": {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in scene.meta.items()},
    }
    print(json.dumps(info, indent=2))
    return 0


# ---------------------------------------------------------------- solve
def cmd_solve(args) -> int:
    from dtlab.algos.base import variant_name
    from dtlab.algos.evaluate import evaluate_days
    from dtlab.algos.variants import problem_of
    from dtlab.config import load_command_config
    from dtlab.runner import make_planner
    from dtlab.envs.scene import load_scene
    from dtlab.envs.tables import compute_tables

    cfg = load_command_config(args.config, args.overrides, "solve")
    variant = variant_from_args(args, cfg)
    scene = load_scene(args.scene)
    planner = make_planner(args.method, scene.scenario, args.model, cfg, variant)
    battery = cfg.battery
    if args.start_soc is not None:
        from dataclasses import replace

        if not 0 <= args.start_soc <= battery.capacity:
            raise ValueError(f"--start-soc must be in [0, {battery.capacity}], got {args.start_soc}")
        battery = replace(battery, start_soc=args.start_soc)
    tables = compute_tables(scene, cfg.geometry)
    from dtlab.algos.base import DayInput

    day = DayInput(tables, battery, args.seed, scene, scene.name, variant)
    res = evaluate_days(planner, [day], battery, "", variant)[0]
    names = scene.spec.class_names
    shares = res.mix_shares()
    out = {
        "method": args.method,
        "scene": str(args.scene),
        "scenario": scene.scenario,
        "variant": variant_name(variant),
        "steps": res.steps,
        "start_soc": battery.start_soc,
        "total_reward": res.total_reward,
        "dp_optimum": res.dp_optimum,
        "percent_of_optimum": round(res.percent_of_optimum, 4),
        "samples": int(res.mix[1:].sum()),
        "mix": {"off": float(shares[0]), **{names[k]: float(shares[1 + k]) for k in range(3)}},
    }
    problem = problem_of(variant)
    out = problem.report(res, variant, out)  # the variant's own keys
    if args.lagrangian:
        out = problem.lagrangian_bound(day, args.lagrangian, out)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{args.method} on {args.scene} ({scene.scenario}, {out['steps']} steps, variant {variant.describe()})")
        print(f"  total reward      {res.total_reward}")
        if "upper_bound" in out:
            print(f"  upper bound       {float(out['upper_bound']):.1f}  ({out['percent_of_upper']:.2f} %)")
            print(f"  lower bound       {float(out['lower_bound']):.1f}  ({out['percent_of_lower']:.2f} %)")
            print(f"  gap               {out['gap_percent']:.3f} % of the upper bound")
            if "lagrangian_bound" in out:
                print(f"  Lagrangian bound  {out['lagrangian_bound']}  ({out['lagrangian_iterations']} iterations, "
                      f"{out['lagrangian_seconds']:.1f} s)")
                print(f"  owner bound       {out['owner_bound']}  ({out['owner_seconds']:.1f} s)")
        else:
            print(f"  DP optimum        {res.dp_optimum}")
            print(f"  percent of optimum {res.percent_of_optimum:.2f} %")
        print("  mix               " + ", ".join(f"{k} {100 * v:.2f} %" for k, v in out["mix"].items()))
        if "cells_moved" in out:
            print(f"  cells moved       {res.moved}")
    return 0


def cmd_evaluate(args) -> int:
    from dtlab.config import load_command_config
    from dtlab.runner import evaluate_planner, make_planner, summarise
    from dtlab.envs.benchmark import Benchmark

    cfg = load_command_config(args.config, args.overrides, "evaluate")
    variant = variant_from_args(args, cfg)
    if args.scenario not in cfg.scenarios:
        raise ValueError(f"scenario {args.scenario!r} is not in {cfg.path}")
    planner = make_planner(args.method, args.scenario, args.model, cfg, variant)
    bench = Benchmark(cfg.benchmark(args.scenario, args.quick), progress=True)
    results = evaluate_planner(planner, bench.split(args.split), cfg.battery, variant, split=args.split)
    summ = summarise(results)
    if args.json:
        print(json.dumps({"method": args.method, "scenario": args.scenario, "split": args.split, "summary": summ, "days": [r.as_row() for r in results]}))
        return 0
    print(f"{args.method} on {args.scenario} {args.split} days ({'quick' if args.quick else 'full'} benchmark)")
    print("| day | total reward | DP optimum | % of optimum |\n|---|---:|---:|---:|")
    for r in results:
        print(f"| {r.day} | {r.total_reward} | {r.dp_optimum} | {r.percent_of_optimum:.2f} |")
    print(f"mean {summ['pct_mean']:.2f} % ± {summ['pct_std']:.2f} (min {summ['pct_min']:.2f}, max {summ['pct_max']:.2f}) over {summ['days']} days")
    return 0


# ---------------------------------------------------------------- reproduce / calibrate / bench
def cmd_reproduce(args) -> int:
    from dtlab.config import load_reproduce
    from dtlab.reproduce import reproduce

    cfg = load_reproduce(args.config, args.overrides)
    if args.methods is not None:
        cfg.methods = method_list(args.methods)
    if args.no_tuned:
        cfg.tuned = False
    if args.no_ablations:
        cfg.ablations = {}
    reproduce(cfg, args.out, quick=args.quick, progress=not args.no_progress, resume=args.resume,
              scenes=_scene_files(args.scenes, "--scenes"), train_scenes=_scene_files(args.train_scenes, "--train-scenes"),
              seeds=args.seeds, workers=args.workers,
              rerun=method_list(args.rerun, "--rerun") if args.rerun is not None else None)
    return 0


def _scene_files(arg: str | None, flag: str) -> list[str] | None:
    """``--scenes DIR`` (every ``*.npz`` in it) or a single file, as a sorted list; ``None`` if unset."""
    from dtlab.algos.schema import ConfigError

    if arg is None:
        return None
    p = Path(arg)
    files = sorted(str(f) for f in p.glob("*.npz")) if p.is_dir() else [str(p)]
    if not files:
        raise ConfigError(f"{flag} {arg}: no .npz scene files in this folder")
    return files


def method_list(text: str, flag: str = "--methods") -> list[str]:
    """``--methods a,b,c`` as a list: no empty entry, no duplicate (``ConfigError`` naming it)."""
    from dtlab.algos.schema import ConfigError

    names = [m.strip() for m in text.split(",")]
    if not text.strip() or any(not m for m in names):
        raise ConfigError(f"{flag} {text!r}: expected comma-separated method names with no empty entry")
    dup = [m for i, m in enumerate(names) if m in names[:i]]
    if dup:
        raise ConfigError(f"{flag} {text!r}: method {dup[0]!r} is named twice")
    return names


def cmd_sweep(args) -> int:
    from dtlab.sweep import sweep

    _, failed = sweep(args.file, args.out, backend=args.backend, workers=args.workers, address=args.address,
                      resume=args.resume, progress=not args.no_progress, quick=args.quick, overrides=args.overrides,
                      max_cells=args.max_cells)
    return 1 if failed else 0


def cmd_report(args) -> int:
    from dtlab.readme import readme_differs, update_readme

    if args.check:
        if readme_differs(args.readme, args.run):
            print(f"{args.readme}: its results table differs from {args.run} (run: dtlab report {args.run} "
                  f"--readme {args.readme})", file=sys.stderr)
            return 1
        print(f"{args.readme}: results table matches {args.run}")
        return 0
    changed = update_readme(args.readme, args.run)
    print(f"{args.readme}: results table {'updated from' if changed else 'already matches'} {args.run}")
    return 0


def cmd_calibrate(args) -> int:
    from dtlab.algos.evaluate import day_input
    from dtlab.algos.variants import problem_of
    from dtlab.calibrate import CALIBRATIONS
    from dtlab.config import load_command_config
    from dtlab.envs.benchmark import Benchmark
    from dtlab.runner import rules_from_config

    cfg = load_command_config(args.config, args.overrides, "calibrate")
    variant = variant_from_args(args, cfg)
    tuning = problem_of(variant).tuning
    if tuning not in CALIBRATIONS:
        raise ValueError(f"the {variant.variant} variant has no heuristic thresholds to calibrate")
    fit, write = CALIBRATIONS[tuning]
    result = {}
    for scen in cfg.scenarios:
        bench = Benchmark(cfg.benchmark(scen, args.quick), progress=True)
        days = [day_input(d, cfg.battery, i, variant=variant) for i, d in enumerate(bench.split("train"))]
        result[scen] = fit(rules_from_config(cfg.heuristics, scen, variant=variant), days, scen)
    path = write(result, args.out, float(cfg.heuristics.get("random_p", 0.2)))
    print(Path(path).read_text())
    print(f"wrote {path}")
    return 0


def cmd_bench(args) -> int:
    from dtlab.bench import run_bench

    if args.export is not None:
        from dtlab.bench import bench_export_command

        return bench_export_command(args.export, args.steps, args.out)
    run_bench(quick=args.quick, out=args.out)
    return 0


class Parser(argparse.ArgumentParser):
    """argparse with dtlab's error contract: one line ``dtlab: error: ...`` and exit status 2."""

    def error(self, message: str):  # noqa: D401 - argparse's hook
        cmd = self.prog.split(" ", 1)[1] + ": " if " " in self.prog else ""
        self.exit(2, f"dtlab: error: {cmd}{message.splitlines()[0] if message else 'bad arguments'} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from dtlab.config import DEFAULT_REPRODUCE

    p = Parser(
        prog="dtlab",
        description="Dynamic targeting lab: scenes, the DP oracle, heuristics and learned planners "
        "for Earth-observation satellites (reproduces Breitfeld et al.).",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sc = sub.add_parser("scenes", help="make or inspect scene files")
    scs = sc.add_subparsers(dest="scenes_command", required=True, metavar="SUBCOMMAND")
    mk = scs.add_parser("make", help="write synthetic scene files (.npz)", description="Write N synthetic days as scene files.")
    mk.add_argument("--scenario", required=True, choices=["cloud", "storm"], help="class shares of the paper's scenario")
    mk.add_argument("--days", type=positive_int, default=1, help="number of scenes (default 1)")
    mk.add_argument("--seed", type=nonneg_int, default=0, help="seed of the first scene; scene i uses seed+i")
    mk.add_argument("--out", required=True, help="output folder")
    mk.add_argument("--steps", type=positive_int, default=86_400, help="steps (rows) per scene (default 86400 = one day)")
    mk.add_argument("--width", type=positive_int, default=201,
                    help="cross-track pixels (default 201; wider scenes leave room for the offset tracks of a constellation)")
    mk.add_argument("--scale-along", type=positive_float, default=None, help="along-track correlation length, px (default: benchmark's)")
    mk.add_argument("--scale-cross", type=positive_float, default=None, help="cross-track correlation length, px (default: benchmark's)")
    mk.add_argument("--spectrum", choices=["gaussian", "powerlaw"], default=None, help="field spectrum (default: benchmark's)")
    mk.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="reproduce config giving the benchmark's field statistics")
    add_set_argument(mk)
    mk.set_defaults(func=cmd_scenes_make)
    info = scs.add_parser("info", help="validate a scene file and print its summary")
    info.add_argument("scene", help="scene file (.npz)")
    info.set_defaults(func=cmd_scenes_info)
    from dtlab import importing, render

    im = scs.add_parser("import", help="MOD35 / GPM 2A-DPR / IMERG product files -> scene files",
                        description="Import real product files as scene files (docs/data.md); needs pip install 'dtlab[data]'.")
    importing.add_arguments(im)
    im.set_defaults(func=importing.run)

    so = sub.add_parser("solve", help="run one method on a scene file", description="Run a method on a scene file and report its reward against the DP optimum.")
    so.add_argument("--scene", required=True, help="scene file (.npz with 'classes' and 'scenario')")
    so.add_argument("--method", required=True, help="dp, random, greedy_nadir, greedy_lateral, greedy_radar, greedy_window, greedy_*_tuned, or a learned method with --model")
    so.add_argument("--model", default=None, help="saved model of a learned method (from `dtlab train`)")
    so.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    so.add_argument("--start-soc", type=int, default=None, help="start state of charge, percent (default 100)")
    so.add_argument("--seed", type=nonneg_int, default=0, help="seed of stochastic methods (random, stochastic BC)")
    so.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="config giving battery, geometry and heuristic thresholds")
    so.add_argument("--lagrangian", type=nonneg_int, default=0, metavar="ITERS",
                    help="constellation: also certify upper bounds by Lagrangian relaxation (per-step prices, and "
                         "run ownership on tracks of 3+ satellites, which the oracle prices with 600 steps), ITERS "
                         "subgradient steps each at most (docs/constellation.md)")
    add_variant_arguments(so)
    add_set_argument(so)
    so.set_defaults(func=cmd_solve)

    import importlib

    try:
        train_mod = importlib.import_module("dtlab.train")
    except ModuleNotFoundError as exc:
        if exc.name != "dtlab.train":
            raise
        train_mod = None
    if train_mod is not None:
        tr = sub.add_parser("train", help="train a learned method from a config", description="Train a learned method on the benchmark's training days (model selection on validation days).")
        train_mod.add_arguments(tr)
        tr.set_defaults(func=train_mod.run)

    ev = sub.add_parser("evaluate", help="evaluate a method on benchmark days", description="Evaluate a method on the days of one benchmark split; per-day table against the DP optimum.")
    ev.add_argument("--method", required=True, help="method name (as for solve)")
    ev.add_argument("--model", default=None, help="saved model of a learned method")
    ev.add_argument("--scenario", required=True, choices=["cloud", "storm"], help="benchmark scenario")
    ev.add_argument("--split", default="test", choices=["train", "val", "test"], help="which days (default test)")
    ev.add_argument("--quick", action="store_true", help="the quick benchmark's days")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="reproduce config (battery, benchmark, thresholds)")
    add_variant_arguments(ev)
    add_set_argument(ev)
    ev.set_defaults(func=cmd_evaluate)

    rp = sub.add_parser("reproduce", help="reproduce the paper's tables on the synthetic benchmark", description="Run every method on the benchmark of both scenarios; write tables, per-day CSV and plots into one run folder.")
    rp.add_argument("--quick", action="store_true", help="a few short days (about a minute)")
    rp.add_argument("--out", default=None, help="run folder (default runs/reproduce-<time>); must be new or empty unless --resume")
    rp.add_argument("--resume", action="store_true",
                    help="finish the interrupted reproduction in --out (same config and options, but --seeds may be "
                         "larger: a complete run then trains only the new seeds and writes its tables again)")
    rp.add_argument("--rerun", default=None, metavar="METHODS",
                    help="comma-separated methods whose rows the finished reproduction in --out recomputes under the "
                         "current config, keeping the other rows (every other setting must be the recorded one; "
                         "provenance.json and the report say which rows came from which run)")
    rp.add_argument("--scenes", default=None, metavar="DIR",
                    help="test on these scene files (a folder of .npz, e.g. from 'dtlab scenes import') instead of the benchmark's test days")
    rp.add_argument("--train-scenes", default=None, metavar="DIR",
                    help="with --scenes: train learned methods on these scene files instead of the benchmark's training days")
    rp.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="reproduce config (default configs/reproduce.yaml)")
    rp.add_argument("--methods", default=None, help="comma-separated subset of methods to run")
    rp.add_argument("--no-tuned", action="store_true", help="skip the *_tuned heuristic rows")
    rp.add_argument("--no-ablations", action="store_true", help="skip the ablation figures")
    rp.add_argument("--seeds", type=int, default=None, metavar="N",
                    help="training runs (seeds) of every learned method that depends on its seed (default: the config's "
                         "'seeds', 3); Table 3 gives the mean and the sd over seeds")
    rp.add_argument("--workers", type=int, default=None, metavar="N",
                    help="training runs at once, each in its own process on one thread (default: the cores, at most 8)")
    rp.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_set_argument(rp)
    rp.set_defaults(func=cmd_reproduce)

    ca = sub.add_parser("calibrate", help="fit the heuristics' default thresholds on training days", description="Fit heuristic thresholds on training days: defaults approach the paper's Table 3, tuned maximise reward.")
    ca.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="reproduce config")
    ca.add_argument("--out", default=str(Path(DEFAULT_REPRODUCE).parent / "heuristics.yaml"), help="heuristics file to write")
    ca.add_argument("--quick", action="store_true", help="calibrate on the quick benchmark")
    add_variant_arguments(ca)
    add_set_argument(ca)
    ca.set_defaults(func=cmd_calibrate)

    rd = sub.add_parser("render", help="picture of a scene strip with the DP's and a method's samples",
                        description="Draw a window of a scene: classes, ground track, lookahead view, primary disk and samples.")
    render.add_arguments(rd)
    add_set_argument(rd)
    rd.set_defaults(func=render.run)

    sw = sub.add_parser("sweep", help="run a sweep file: a grid of train + evaluate cells over config keys",
                        description="Train and evaluate every cell of a sweep file (a grid over dotted config keys: "
                                    "params.alpha, geometry.lookahead_radius, seed ...) on a process pool or on Ray; "
                                    "results.csv (one row per cell and test day), summary.md and one plot per swept key "
                                    "in one folder. See docs/sweeps.md.")
    sw.add_argument("file", help="sweep file, or a shipped sweep name (smoke, lookahead, primary, battery, field_scale, "
                                 "seeds, stepsize, ...)")
    sw.add_argument("--backend", choices=["local", "ray", "serial"], default="local",
                    help="local: a pool of processes (default); ray: Ray tasks (pip install 'dtlab[ray]'); serial: "
                         "one cell after another in this process")
    sw.add_argument("--address", default=None, help="with --backend ray: a running Ray cluster (e.g. auto, ray://host:10001)")
    sw.add_argument("--workers", type=positive_int, default=None, help="cells at once (default: the cores, at most 8)")
    sw.add_argument("--out", default=None, help="run folder (default runs/sweep-<name>-<time>); must be new unless --resume")
    sw.add_argument("--resume", action="store_true", help="finish the sweep in --out: finished cells are kept, failed ones rerun")
    sw.add_argument("--quick", action="store_true", default=None,
                    help="the quick benchmark days, the methods' quick overrides and the file's quick_* entries")
    sw.add_argument("--no-progress", action="store_true", help="no progress bar")
    sw.add_argument("--max-cells", type=positive_int, default=10_000,
                    help="refuse a sweep of more cells than this (default 10,000), before any work")
    add_set_argument(sw, "the reproduce config of every cell")
    sw.set_defaults(func=cmd_sweep)

    rep = sub.add_parser("report", help="put a reproduction's Table 3 into the README (or check that it is there)",
                         description="Replace the README's generated results block with RUN's Table 3 and provenance "
                                     "line; with --check only compare (exit 1 when they differ).")
    rep.add_argument("run", help="a complete reproduction folder (e.g. docs/results/paper)")
    rep.add_argument("--readme", default="README.md", help="the README holding the markers (default README.md)")
    rep.add_argument("--check", action="store_true", help="change nothing; exit 1 when the README differs")
    rep.set_defaults(func=cmd_report)

    from dtlab import exporting

    ex = sub.add_parser("export", help="a trained planner as an ONNX / TorchScript / npz policy folder, or --check one",
                        description="Export a learned planner (network or table) of the base problem, the eclipse or slew variant, or "
                        "one satellite's IPPO / MAPPO actor of a constellation, with spec.json and a numpy feature "
                        "extractor; give the variant and options it was trained with. --check replays an export "
                        "through the world (docs/export.md).")
    exporting.add_arguments(ex)
    ex.set_defaults(func=exporting.run)

    be = sub.add_parser("bench", help="speed benchmarks (DP, tables, generator, heuristics)", description="Time the hot paths against plain baselines measured in the same run.")
    be.add_argument("--quick", action="store_true", help="short runs only")
    be.add_argument("--out", default=None, help="also write the Markdown table to this file")
    be.add_argument("--export", default=None, metavar="DIR", help="instead: per-decision latency of the export in DIR on "
                    "one core (features + policy, batch 1, median and p99)")
    be.add_argument("--steps", type=int, default=2000, help="--export: decisions timed (default 2000)")
    be.set_defaults(func=cmd_bench)
    return p


def os_error_line(exc: OSError) -> str:
    """One line for an operating-system error: what went wrong and the path(s) it concerns."""
    what = exc.strerror or exc.__class__.__name__
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    return f"{what.lower()} ({' -> '.join(paths)})" if paths else what.lower()


#: a comma list of numbers whose first entry is negative (``-80,80``): argparse takes it for an option
_NEGATIVE_LIST = re.compile(r"^-\d+(\.\d*)?(e[+-]?\d+)?(,\s*-?\d+(\.\d*)?(e[+-]?\d+)?)+$", re.IGNORECASE)


def join_negative_lists(argv: list[str]) -> list[str]:
    """``["--offsets", "-80,80"]`` -> ``["--offsets=-80,80"]`` (argparse reads a value that starts
    with ``-`` and is not one number as an option; a list of numbers never is one)."""
    out: list[str] = []
    for tok in argv:
        if out and _NEGATIVE_LIST.match(tok) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``dtlab`` console script."""
    parser = build_parser()
    args = parser.parse_args(join_negative_lists(list(sys.argv[1:] if argv is None else argv)))
    from dtlab.algos.schema import ConfigError
    from dtlab import provenance

    provenance.COMMAND = list(sys.argv[1:] if argv is None else argv)  # what run records name as their command
    from dtlab.envs.scene import SceneError

    try:
        return int(args.func(args) or 0)
    except (SceneError, ConfigError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"dtlab: error: {msg}", file=sys.stderr)
        return 2
    except OSError as exc:  # a path that is a file, lies under a file, is not writable, a full disk ...
        print(f"dtlab: error: {os_error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("dtlab: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
