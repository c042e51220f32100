"""``dtlab scenes import``: MOD35, GPM 2A-DPR and IMERG product files into scene files.

::

    dtlab scenes import --format mod35 MOD35_L2.A2020001.0005.hdf MOD35_L2.A2020001.0010.hdf --out scenes/
    dtlab scenes import --format gpm-dpr 2A.GPM.DPR.*.HDF5 --out scenes/
    dtlab scenes import --format imerg 3B-HHR.MS.MRG.3IMERG.*.HDF5 --out scenes/ [--tle-file iss.tle] [--seconds 1800]

The conversions (and their defaults) are in docs/data.md; :mod:`dtlab.envs.importers` does the work.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``dtlab scenes import``'s options."""
    from dtlab.options import positive_int

    p.add_argument("--format", required=True, choices=["mod35", "gpm-dpr", "imerg"],
                   help="mod35: MOD35_L2/MYD35_L2 (HDF4) -> cloud; gpm-dpr: GPM 2A-DPR (HDF5) -> storm; "
                        "imerg: IMERG 3B-HHR (HDF5) sampled along an orbit -> storm")
    p.add_argument("files", nargs="+", metavar="FILE", help="product files (mod35: consecutive granules, stitched in this order)")
    p.add_argument("--out", required=True, help="folder for the scene files")
    p.add_argument("--name", default=None, help="scene name (default: the first file's stem)")
    g = p.add_argument_group("mod35")
    g.add_argument("--clear-high", type=float, default=0.9, help="clear share of a 7x7 block for 'clear' (default 0.9)")
    g.add_argument("--clear-mid", type=float, default=0.5, help="clear share for 'mid-cloud' (default 0.5)")
    g.add_argument("--min-determined", type=float, default=0.5, help="determined share below which a block is no data")
    g.add_argument("--no-stitch", action="store_true", help="one scene per granule instead of one stitched strip")
    g = p.add_argument_group("gpm-dpr")
    g.add_argument("--swath", default="FS", help="DPR swath group (default FS)")
    g = p.add_argument_group("imerg")
    g.add_argument("--anvil-rate", type=float, default=0.5, help="mm/h for 'rainy anvil' (default 0.5)")
    g.add_argument("--core-rate", type=float, default=10.0, help="mm/h for 'convective core' (default 10)")
    g.add_argument("--seconds", type=positive_int, default=1800, help="track length in steps of 1 s (default 1800)")
    g.add_argument("--start", default=None, help="track start time, ISO UTC (default: the file's start)")
    g.add_argument("--tle-file", default=None, help="two-line element set of the orbit (default: 705 km sun-synchronous)")


def run(args: argparse.Namespace) -> int:
    """Run ``dtlab scenes import``; prints the scene files written."""
    from dtlab.algos.schema import ConfigError
    from dtlab.envs.files import read_text_file, safe_file_name
    from dtlab.envs.importers import Mod35Rule, RainRule, import_dpr, import_imerg, import_mod35
    from dtlab.envs.orbit import utc
    from dtlab.envs.scene import save_scene

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a folder (--out names the folder of the scene files)")
    try:
        m_rule = Mod35Rule(args.clear_high, args.clear_mid, args.min_determined)
        r_rule = RainRule(args.anvil_rate, args.core_rate)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    scenes = []
    if args.format == "mod35":
        groups = [[f] for f in args.files] if args.no_stitch else [list(args.files)]
        scenes = [import_mod35(g, m_rule, None if args.no_stitch else args.name) for g in groups]
    elif args.format == "gpm-dpr":
        scenes = [import_dpr(f, args.swath, args.name if len(args.files) == 1 else None) for f in args.files]
    else:
        tle = None
        if args.tle_file:
            lines = [ln for ln in read_text_file(args.tle_file, "TLE").splitlines() if ln.strip()]
            tle_lines = [ln for ln in lines if ln[:2] in ("1 ", "2 ")]
            if len(tle_lines) != 2:
                raise ConfigError(f"{args.tle_file}: expected a two-line element set (lines starting '1 ' and '2 ')")
            tle = (tle_lines[0], tle_lines[1])
        start = utc(args.start) if args.start else None
        scenes = [import_imerg(f, r_rule, args.seconds, start, tle, args.name if len(args.files) == 1 else None)
                  for f in args.files]
    out.mkdir(parents=True, exist_ok=True)
    for s in scenes:  # the file name is derived from the scene name, never taken as a path
        print(save_scene(s, out / f"{safe_file_name(s.name, 'scene')}.npz"))
    return 0
