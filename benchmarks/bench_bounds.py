"""The constellation oracle's bounds on the benchmark's test days: the gap and the seconds per day.

For each scenario, formation (same track, lags 0, 40, ...), revisit value and crosslink setting,
``constellation_bounds`` of every test day (docs/constellation.md): the mean gap between the upper
and the lower bound (percent of the upper), its range over days, the gap without the owner bound
(tracks of 3+) and the one the sum of the single optima alone would leave, and the seconds per day
on one core. Prints a Markdown table.

    python benchmarks/bench_bounds.py                         # every setting, full test days
    python benchmarks/bench_bounds.py --days 2 --rho 0        # a quick look
    python benchmarks/bench_bounds.py --satellites 3 --rho 0 --crosslink on --owner 1200
                                                              # more owner-bound steps than the oracle's 600
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default="cloud,storm", help="comma-separated (default cloud,storm)")
    ap.add_argument("--satellites", default="2,3", help="formation sizes, same track, lags 0, 40, ... (default 2,3)")
    ap.add_argument("--rho", default="0,0.5", help="revisit values (default 0,0.5)")
    ap.add_argument("--crosslink", default="off,on", help="crosslink settings (default off,on)")
    ap.add_argument("--days", type=int, default=None, help="the first DAYS test days of each scenario (default all)")
    ap.add_argument("--owner", type=int, default=None, metavar="ITERS",
                    help="subgradient steps of the owner bound on tracks of 3+ satellites (default the oracle's, 600; "
                         "0: the pair bound alone)")
    args = ap.parse_args(argv)
    from dtlab.algos.evaluate import day_input
    from dtlab.algos.variants.constellation.bounds import constellation_bounds
    from dtlab.algos.variants.constellation.planners import formation_of
    from dtlab.envs.battery import Battery
    from dtlab.envs.benchmark import load_benchmark
    from dtlab.envs.variants.constellation import ConstellationOptions

    try:
        sizes = [int(x) for x in args.satellites.split(",")]
        rhos = [float(x) for x in args.rho.split(",")]
        links = [{"on": True, "off": False}[x] for x in args.crosslink.split(",")]
        if (min(sizes) < 2 or not all(0.0 <= r <= 1.0 for r in rhos) or (args.days is not None and args.days < 1)
                or (args.owner is not None and args.owner < 0)):
            raise ValueError
    except (ValueError, KeyError):
        print("bench_bounds: --satellites are integers >= 2, --rho in [0, 1], --crosslink on/off, --days >= 1, "
              "--owner >= 0",
              file=sys.stderr)
        return 2
    b = Battery()
    print("| scenario | satellites | rho | crosslink | gap % (mean) | min–max | without the owner bound | "
          "sum of optima − lower, % | s / day |")
    print("|---|---:|---:|---|---:|---:|---:|---:|---:|")
    for xl in links:
        for scen in args.scenarios.split(","):
            days = load_benchmark(scen).split("test")[: args.days]
            for n in sizes:
                for rho in rhos:
                    c = ConstellationOptions(n, tuple(40 * i for i in range(n)), (0,) * n, rho, xl)
                    gaps, loose, secs, pgaps = [], [], [], []
                    for d in days:
                        df = formation_of(day_input(d, b, 0, variant=c))
                        t0 = time.perf_counter()
                        bd = constellation_bounds(df, b, owner_iterations=args.owner)
                        secs.append(time.perf_counter() - t0)
                        gaps.append(bd.gap)
                        loose.append(100.0 * (sum(bd.singles) - bd.lower) / sum(bd.singles))
                        up = min(x for x in (sum(bd.singles), bd.paired, bd.pixel_dual) if x is not None)
                        pgaps.append(100.0 * (up - bd.lower) / up)
                    print(f"| {scen} | {n} | {rho:g} | {'on' if xl else 'off'} | {np.mean(gaps):.2f} | "
                          f"{np.min(gaps):.2f}–{np.max(gaps):.2f} | {np.mean(pgaps):.2f} | {np.mean(loose):.2f} | "
                          f"{np.mean(secs):.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
