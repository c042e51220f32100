"""Command-line options shared by every command: ``--variant`` and its options, and number types."""

from __future__ import annotations

import argparse


def number(kind, low, strict: bool, what: str):
    """An argparse type: ``kind(text)`` that must be ``> low`` (``strict``) or ``>= low``, and finite."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if v != v or v in (float("inf"), float("-inf")) or v < low or (strict and v == low):
            raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
        return v

    return parse


positive_int = number(int, 1, False, "a positive integer")
nonneg_int = number(int, 0, False, "an integer >= 0")
positive_float = number(float, 0.0, True, "a positive finite number")


def int_list(text: str) -> list[int]:
    """An argparse type: comma-separated integers (``0,40``)."""
    try:
        vals = [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, got {text!r}") from None
    return vals


def unit_float(text: str) -> float:
    """An argparse type: a number in ``[0, 1]``."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {v}")
    return v


SLEW_ARGS = ("slew_cell", "slew_rate", "slew_cost")
CONSTELLATION_ARGS = ("lags", "offsets", "n_satellites", "revisit_value", "no_crosslink")


def add_variant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--variant`` and the options of each variant (shared by solve, evaluate, train, calibrate)."""
    parser.add_argument("--variant", choices=["base", "slew", "constellation"], default=None,
                        help="problem variant (default: the config's, base for configs/reproduce.yaml)")
    parser.add_argument("--slew-cell", type=positive_int, default=None, help="slew: pointing-cell size g, odd pixels (default 9)")
    parser.add_argument("--slew-rate", type=nonneg_int, default=None, help="slew: largest move per step, cells (default 1)")
    parser.add_argument("--slew-cost", type=nonneg_int, default=None, help="slew: SOC percent per cell moved (default 1)")
    parser.add_argument("--lags", type=int_list, default=None, help="constellation: along-track lags in steps, e.g. 0,40")
    parser.add_argument("--offsets", type=int_list, default=None,
                        help="constellation: cross-track offsets in px, e.g. 0,0 (negative first: --offsets=-60,60)")
    parser.add_argument("--n-satellites", type=positive_int, default=None, help="constellation: N (default: len(--lags))")
    parser.add_argument("--revisit-value", type=unit_float, default=None,
                        help="constellation: a sampled pixel is worth this times its reward afterwards (default 0)")
    parser.add_argument("--no-crosslink", action="store_true", default=None,
                        help="constellation: satellites do not know what the others sampled")


def variant_from_args(args, cfg):
    """The variant options from ``--variant`` and its options on top of the config's ``variant``."""
    from dtlab.envs.constellation import Constellation
    from dtlab.envs.slew import Slew

    slew = {k[5:]: getattr(args, k, None) for k in SLEW_ARGS}
    slew = {k: v for k, v in slew.items() if v is not None}
    cons = {k: getattr(args, k, None) for k in CONSTELLATION_ARGS}
    cons = {k: v for k, v in cons.items() if v is not None}
    cfg_name = getattr(cfg.variant, "name", "base") if cfg.variant is not None else "base"
    name = args.variant or cfg_name
    wrong = [f"--slew-{k}" for k in slew] if name != "slew" else []
    wrong += [f"--{k.replace('_', '-')}" for k in cons] if name != "constellation" else []
    if wrong:
        raise ValueError(f"{wrong[0]} is an option of another variant, not of --variant {name}")
    if name == "base":
        return None
    base = cfg.variant.__dict__ if (cfg.variant is not None and cfg_name == name) else {}
    if name == "slew":
        return Slew(**{**base, **slew})
    opts = dict(base)
    if "no_crosslink" in cons:
        opts["crosslink"] = not cons.pop("no_crosslink")
    opts.update(cons)
    if "n_satellites" not in cons:
        given = opts.get("lags") or opts.get("offsets")
        if given is not None:
            opts["n_satellites"] = len(given)
    return Constellation(**opts)


def add_set_argument(parser: argparse.ArgumentParser, what: str = "the reproduce config") -> None:
    """``--set KEY=VALUE`` (repeatable): a dotted override of ``what`` (docs/sweeps.md)."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override a key of {what} (dotted, YAML value; repeatable), e.g. "
                             "--set geometry.lookahead_radius=60 --set battery.sample_cost=8")
