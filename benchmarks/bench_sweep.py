"""Wall time of one sweep run one cell after another, on a local pool, and on Ray, in the same run.

The cells' days and tables are generated once first (cache warm), so every backend times the same
training and evaluation work; each backend writes its own run folder and the script checks that
the three ``results.csv`` files are identical. Prints a Markdown table with the ratios to serial.

    python benchmarks/bench_sweep.py                               # the 40-cell lookahead sweep, 2 workers
    python benchmarks/bench_sweep.py --sweep smoke --workers 2     # Ray's overhead on the smoke sweep
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from dtlab.sweep import cell_setup, load_sweep, sweep  # noqa: E402
from dtlab.envs.benchmark import Benchmark  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sweep", default="lookahead", help="sweep file or shipped name (default lookahead: 40 cells)")
    ap.add_argument("--workers", type=int, default=2, help="workers of the local and Ray backends (default 2)")
    ap.add_argument("--backends", default="serial,local,ray", help="comma-separated (default serial,local,ray)")
    args = ap.parse_args(argv)
    sw = load_sweep(args.sweep)
    for cell in sw["cells"]:  # generate every cell's days and tables once, outside the timings
        cfg, _, scen, _, _ = cell_setup(sw["base"], cell)
        Benchmark(cfg.benchmark(scen, sw["base"]["quick"]), progress=False).split("test")
    times, outs = {}, {}
    with tempfile.TemporaryDirectory(prefix="dtlab-bench-sweep-") as tmp:
        for backend in args.backends.split(","):
            t0 = time.perf_counter()
            out, failed = sweep(args.sweep, Path(tmp) / backend, backend=backend, workers=args.workers, progress=False,
                                echo=lambda *a: None)
            times[backend] = time.perf_counter() - t0
            outs[backend] = (out / "results.csv").read_bytes()
            if failed:
                print(f"{backend}: {failed} cells failed", file=sys.stderr)
    same = len(set(outs.values())) == 1
    base = times.get("serial")
    print(f"sweep {Path(sw['path']).stem}: {len(sw['cells'])} cells, {args.workers} workers, {os.cpu_count()} CPUs\n")
    print("| backend | wall s | ratio to serial | extra s over local |")
    print("|---|---:|---:|---:|")
    for b, t in times.items():
        ratio = f"{t / base:.2f}" if base else "–"
        extra = f"{t - times['local']:+.1f}" if "local" in times and b != "serial" else "–"
        print(f"| {b} | {t:.1f} | {ratio} | {extra} |")
    print(f"\nresults.csv identical on every backend: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
