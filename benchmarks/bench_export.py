"""Per-decision latency of every exported planner (docs/export.md), in one run.

Trains each learned planner on the quick benchmark (``dtlab train --quick``), exports it
(``dtlab export``) and times it with ``dtlab bench --export`` (one core, batch 1, the first quick
cloud test day: the extractor's step and the policy, median and p99, beside the Python planner's
``act`` on one row in the same run). Prints a Markdown table and the machine it ran on; a model or
export already in ``--work`` is reused.

    python benchmarks/bench_export.py                        # every row (a few minutes)
    python benchmarks/bench_export.py --only bc,qlearning    # some rows
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import platform
import sys
from pathlib import Path

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

#: (row name, method config, export format, variant arguments of train / export)
ROWS = (
    ("dqn_features", "dqn_features", "onnx", ()),
    ("dqn_features", "dqn_features", "torchscript", ()),
    ("bc", "bc", "onnx", ()),
    ("qlearning", "qlearning", "npz", ()),
    ("mpc", "mpc", "npz", ()),
    ("ppo_image", "ppo_image", "onnx", ()),
    ("eclipse bc (rich)", "bc", "onnx", ("--variant", "eclipse")),
    ("slew qlearning", "qlearning", "npz", ("--variant", "slew")),
    ("slew dqn_features", "dqn_features", "onnx", ("--variant", "slew")),
    ("slew bc", "bc", "onnx", ("--variant", "slew")),
    ("constellation ippo", "ippo", "onnx", ("--variant", "constellation")),
)


def _quiet(fn, *args):
    """Run ``fn(*args)`` with its stdout captured; its exit status."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn(*args)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", default="runs/bench_export", help="folder of the trained models and exports (reused)")
    ap.add_argument("--steps", type=int, default=3000, help="decisions timed per export (default 3000)")
    ap.add_argument("--only", default=None, help="comma-separated row names or method configs (default: every row)")
    args = ap.parse_args(argv)
    from dtlab.algos.export import ExportError, bench_export
    from dtlab.cli import main as dtlab
    from dtlab.config import load_reproduce
    from dtlab.envs.benchmark import Benchmark

    if args.steps < 10:
        print("bench_export: --steps must be >= 10", file=sys.stderr)
        return 2
    rows = ROWS
    if args.only:
        want = {x.strip() for x in args.only.split(",") if x.strip()}
        rows = tuple(r for r in ROWS if r[0] in want or r[1] in want)
        if not rows:
            print(f"bench_export: --only {args.only!r} names no row (rows: {', '.join(r[0] for r in ROWS)})", file=sys.stderr)
            return 2
    work = Path(args.work)
    cfg = load_reproduce()
    day = Benchmark(cfg.benchmark("cloud", True), progress=False).split("test")[0]
    print(f"# exported planners, one core, batch 1, {args.steps} decisions of the first quick cloud test day; {_cpu()}, "
          f"{os.cpu_count()} cores\n")
    print("| export | decision median (µs) | p99 | step | inputs + policy | compiled extractor: decision | p99 | step "
          "| inputs + policy | baseline `act` |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, config, fmt, variant in rows:
        key = name.replace(" ", "_").replace("(", "").replace(")", "")
        run, out = work / "models" / key, work / "exports" / f"{key}-{fmt}"
        model = next(iter(sorted(run.glob("model.*"))), None) if run.is_dir() else None
        if model is None:
            if _quiet(dtlab, ["train", "--config", config, "--quick", "--out", str(run), "--no-progress", *variant]) != 0:
                print(f"bench_export: training {name} failed", file=sys.stderr)
                return 1
            model = next(iter(sorted(run.glob("model.*"))))
        if not (out / "spec.json").is_file():
            if _quiet(dtlab, ["export", "--model", str(model), "--format", fmt, "--out", str(out), "--force", *variant]) != 0:
                print(f"bench_export: exporting {name} as {fmt} failed", file=sys.stderr)
                return 1
        try:
            r = bench_export(out, day, cfg.battery, steps=args.steps)
        except ExportError as exc:
            print(f"bench_export: {exc}", file=sys.stderr)
            return 2
        comp = (f"{r['compiled_decision_median_us']:.1f} | {r['compiled_decision_p99_us']:.0f} | "
                f"{r['compiled_step_median_us']:.1f} | {r['compiled_policy_median_us']:.1f}"
                if "compiled_decision_median_us" in r else "- | - | - | -")
        print(f"| {name} {fmt} | {r['decision_median_us']:.0f} | {r['decision_p99_us']:.0f} | {r['step_median_us']:.0f} "
              f"| {r['policy_median_us']:.1f} | {comp} | {r['planner_act_median_us']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
