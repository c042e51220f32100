"""``dtlab train``: train one learned method from its config, select on validation days, save it.

::

    dtlab train --config configs/methods/qlearning.yaml [--scenario cloud|storm] [--out DIR]
                [--quick] [--budget-seconds S] [--resume] [--seed N]
                [--train-scenes A.npz B.npz ... [--val-scenes C.npz ...]]

By default the training and validation days are the benchmark's (``configs/reproduce.yaml``
describes them, with the battery); test days are never read. ``--train-scenes`` trains on scene
files instead (any file of the scene contract). The run folder gets the resolved config, the
metrics, a checkpoint and the model file; the last line printed is the model path, ready for
``dtlab solve --method NAME --model PATH``.
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``dtlab train``'s options to ``parser``."""
    from dtlab.config import DEFAULT_REPRODUCE
    from dtlab.options import nonneg_int, positive_float

    parser.add_argument("--config", required=True, help="method config: a file, or a shipped name (qlearning, bc, "
                        "dqn_features, ppo_features, slew/qlearning, constellation/mappo, ...)")
    parser.add_argument("--scenario", choices=["cloud", "storm"], default="cloud", help="benchmark scenario (default cloud)")
    parser.add_argument("--out", default=None, help="run folder (default runs/train-<method>-<scenario>-<time>); must be new unless --resume")
    parser.add_argument("--quick", action="store_true", help="the quick benchmark and the config's quick overrides")
    parser.add_argument("--budget-seconds", type=positive_float, default=None, help="wall-clock budget (overrides trainer.max_seconds)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    parser.add_argument("--seed", type=nonneg_int, default=None, help="seed >= 0 (default: the reproduce config's)")
    parser.add_argument("--train-scenes", nargs="+", default=None, metavar="FILE", help="train on these scene files instead of the benchmark")
    parser.add_argument("--val-scenes", nargs="+", default=None, metavar="FILE", help="validation scene files (with --train-scenes; none: keep the last model)")
    parser.add_argument("--reproduce-config", default=str(DEFAULT_REPRODUCE), help="reproduce config giving battery, geometry and benchmark days")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    from dtlab.options import add_set_argument, add_variant_arguments

    add_variant_arguments(parser)
    add_set_argument(parser, "the method config (params.*, trainer.*) or of --reproduce-config (any other key)")


def _scene_days(paths: list[str], geometry) -> list:
    from dtlab.algos.base import DayInput
    from dtlab.envs.battery import Battery
    from dtlab.envs.scene import load_scene
    from dtlab.envs.tables import compute_tables

    days = []
    for p in paths:
        scene = load_scene(p)
        days.append(DayInput(compute_tables(scene, geometry), Battery(), 0, scene, scene.name))
    return days


def run(args: argparse.Namespace) -> int:
    """Run ``dtlab train``; returns the exit status (errors raise ``ValueError`` with one line)."""
    from dtlab.algos.evaluate import evaluate_days, mean_percent
    from dtlab.algos.registry import learner_names
    from dtlab.algos.schema import METHOD_CONFIG_KEYS, ConfigError, apply_overrides, split_overrides
    from dtlab.algos.trainer import apply_sections, fit, split_config
    from dtlab.options import variant_from_args
    from dtlab.config import load_reproduce, load_yaml, resolve_config
    from dtlab.envs.benchmark import Benchmark

    args.config = resolve_config(args.config, "method", args.variant)
    mcfg = load_yaml(args.config)
    method = mcfg.get("method")
    if not isinstance(method, str):
        raise ConfigError(f"{args.config}: missing 'method' (one of {learner_names()})")
    if method not in learner_names():
        raise ConfigError(f"{args.config}: unknown method {method!r}; trainable methods: {learner_names()}")
    own, others = split_overrides(args.overrides, METHOD_CONFIG_KEYS)
    try:  # the scenario's entry and the quick overrides first: --set and --budget-seconds hold on top of them
        mcfg = apply_sections(method, mcfg, None if args.train_scenes else args.scenario, args.quick)
    except ConfigError as exc:
        raise ConfigError(f"{args.config}: {exc}") from None
    if own:
        mcfg = apply_overrides(mcfg, own, str(args.config))
    try:
        split_config(method, mcfg)
    except ConfigError as exc:
        raise ConfigError(f"{args.config}: {exc}") from None
    if args.budget_seconds is not None:
        if not args.budget_seconds > 0:
            raise ConfigError(f"--budget-seconds must be > 0, got {args.budget_seconds}")
        mcfg = {**mcfg, "trainer": {**(mcfg.get("trainer") or {}), "max_seconds": float(args.budget_seconds)}}
    rcfg = load_reproduce(args.reproduce_config, others)
    variant = variant_from_args(args, rcfg)
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed must be >= 0, got {args.seed}")
    seed = rcfg.seed if args.seed is None else int(args.seed)
    if args.val_scenes and not args.train_scenes:
        raise ConfigError("--val-scenes needs --train-scenes")
    from dtlab.runs import claim_run_dir, run_status

    out = None
    if args.resume:  # every recorded setting is checked before any day is built (a full benchmark costs GBs)
        from dtlab.algos.trainer import check_resume_settings

        out = claim_run_dir(args.out, f"train-{method}-{args.scenario}", resume=True)
        if not (out / "checkpoint.pt").exists():
            raise ConfigError(f"--resume: {out} has no checkpoint.pt")
        check_resume_settings(out, method, mcfg, seed, rcfg.battery, quick=args.quick,
                              scenario=None if args.train_scenes else args.scenario, variant=variant)
    if args.train_scenes:
        train, val = _scene_days(args.train_scenes, rcfg.geometry), _scene_days(args.val_scenes or [], rcfg.geometry)
        source = "scene files"
    else:
        if args.scenario not in rcfg.scenarios:
            raise ConfigError(f"scenario {args.scenario!r} is not in {rcfg.path}")
        bench = Benchmark(rcfg.benchmark(args.scenario, args.quick), progress=not args.no_progress)
        train, val = bench.split("train"), bench.split("val")
        source = f"{args.scenario} benchmark{' (quick)' if args.quick else ''}"
    if not train:
        raise ConfigError("no training days")
    if out is None:
        out = claim_run_dir(args.out, f"train-{method}-{args.scenario}")
    print(f"training {method} on {len(train)} days of the {source}, selecting on {len(val)} validation days -> {out}")
    with run_status(out, "train", resume=args.resume):
        planner, model_path = fit(method, mcfg, train, val, out, rcfg.battery, seed=seed, progress=not args.no_progress,
                                  resume=args.resume, quick=args.quick,
                                  scenario=args.scenario if not args.train_scenes else None, variant=variant)
    summ = json.loads((out / "summary.json").read_text())
    line = f"{summ['iterations']} iterations, {summ['frames']} frames, {summ['seconds']:.1f} s (stopped by {summ['stopped_by']})"
    print(line)
    if val:
        # the selected model's validation score is the one the loop measured when it kept it
        score = summ.get("best_val_percent") if summ.get("select") == "best_val" else None
        if score is None:
            score = mean_percent(evaluate_days(planner, val, rcfg.battery, variant=variant))
        print(f"validation: {score:.2f} % of the DP optimum (best at iteration {summ['best_iteration']})")
    print(f"model: {model_path}")
    return 0
