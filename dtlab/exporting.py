"""``dtlab export``: a trained planner as a flight-ready policy folder, and its check (docs/export.md).

::

    dtlab export --model RUN/model.pt --format onnx|torchscript|npz --out DIR [--force] [--variant eclipse|slew|constellation ...]
    dtlab export --check DIR --scenario cloud|storm [--split test] [--quick] [--model RUN/model.pt]
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from dtlab.config import DEFAULT_REPRODUCE
    from dtlab.options import add_variant_arguments

    parser.add_argument("--model", default=None, help="the dtlab model file to export (model.pt / model.npz of "
                        "`dtlab train`); with --check: the model to compare with (default: the one spec.json names)")
    parser.add_argument("--format", default=None, choices=["onnx", "torchscript", "npz"],
                        help="onnx or torchscript for the networks (BC, DQN, PPO, IPPO, MAPPO), npz for the tables "
                        "(Q-learning, MPC)")
    parser.add_argument("--out", default=None, help="export folder; must be new or empty unless --force")
    parser.add_argument("--force", action="store_true", help="replace the export in a non-empty --out")
    parser.add_argument("--check", default=None, metavar="DIR", help="replay the export in DIR through the world and "
                        "compare every action with the Python planner's")
    parser.add_argument("--scenario", default="cloud", choices=["cloud", "storm"], help="--check: benchmark scenario")
    parser.add_argument("--split", default="test", choices=["train", "val", "test"], help="--check: which days (default test)")
    parser.add_argument("--quick", action="store_true", help="--check: the quick benchmark's days")
    parser.add_argument("--json", action="store_true", help="--check: print one JSON object")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--config", default=str(DEFAULT_REPRODUCE), help="reproduce config (battery, geometry, benchmark)")
    add_variant_arguments(parser)  # the variant the model was trained in (--check reads it from spec.json)


def run(args: argparse.Namespace) -> int:
    """Run ``dtlab export``; errors raise ``ValueError`` (one line, exit status 2)."""
    from dtlab.algos.export import check_export, export_model
    from dtlab.config import load_reproduce
    from dtlab.options import variant_flags_given, variant_from_args

    cfg = load_reproduce(args.config, [])
    variant = variant_from_args(args, cfg)
    if args.check is not None:
        if args.format is not None or args.out is not None or args.force:
            raise ValueError("--check replays an export: it takes no --format, --out or --force")
        if variant_flags_given(args):  # the spec's variant is the one replayed
            raise ValueError("--check replays an export in the variant its spec.json names: it takes no --variant or "
                             "variant options")
        from dtlab.envs.benchmark import Benchmark

        if args.scenario not in cfg.scenarios:
            raise ValueError(f"scenario {args.scenario!r} is not in {cfg.path}")
        from dtlab.algos.export import load_export

        pol = load_export(args.check)  # a folder whose spec does not match its files is refused before any day is built
        days = Benchmark(cfg.benchmark(args.scenario, args.quick), progress=not args.no_progress).split(args.split)
        rows = check_export(pol, args.model, days, cfg.battery, progress=not args.no_progress)
        same = all(r.mismatches == 0 for r in rows)
        if args.json:
            print(json.dumps({"export": str(args.check), "scenario": args.scenario, "split": args.split,
                              "actions_equal": same, "days": [r.__dict__ for r in rows]}))
        else:
            print(f"{args.check} on {args.scenario} {args.split} days ({'quick' if args.quick else 'full'} benchmark)")
            print("| day | steps | export reward | planner reward | actions that differ |\n|---|---:|---:|---:|---:|")
            for r in rows:
                print(f"| {r.name} | {r.steps} | {r.reward} | {r.planner_reward} | {r.mismatches} |")
            total = sum(r.reward for r in rows), sum(r.planner_reward for r in rows)
            print(f"total reward {total[0]} (planner {total[1]}); every action equal: {'yes' if same else 'no'}")
        return 0 if same and all(r.reward == r.planner_reward for r in rows) else 1
    if args.model is None or args.format is None or args.out is None:
        raise ValueError("dtlab export needs --model, --format and --out (or --check DIR)")
    from dtlab.provenance import provenance_start

    commit = provenance_start()["commit"]
    width = cfg.benchmark(cfg.scenarios[0], False).W  # a formation's scene width (its tracks, the offset input)
    spec = export_model(args.model, args.out, args.format, force=args.force, battery=cfg.battery, geometry=cfg.geometry,
                        variant=variant, commit=commit, scene_width=width)
    s = json.loads(spec.read_text())
    print(f"exported {s['method']} ({s['runtime']}) -> {spec.parent}: {', '.join(sorted(s['files']))}, spec.json")
    return 0
