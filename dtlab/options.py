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


def add_variant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--variant`` and the slew options (shared by solve, evaluate, train)."""
    parser.add_argument("--variant", choices=["base", "slew"], default=None,
                        help="problem variant (default: the config's, base for configs/reproduce.yaml)")
    parser.add_argument("--slew-cell", type=positive_int, default=None, help="slew: pointing-cell size g, odd pixels (default 9)")
    parser.add_argument("--slew-rate", type=nonneg_int, default=None, help="slew: largest move per step, cells (default 1)")
    parser.add_argument("--slew-cost", type=nonneg_int, default=None, help="slew: SOC percent per cell moved (default 1)")


def variant_from_args(args, cfg):
    """The variant options from ``--variant`` / ``--slew-*`` on top of the config's ``variant``."""
    from envs.slew import Slew

    given = {k: getattr(args, f"slew_{k}", None) for k in ("cell", "rate", "cost")}
    given = {k: v for k, v in given.items() if v is not None}
    name = args.variant or ("slew" if cfg.variant is not None else "base")
    if name == "base":
        if given:
            raise ValueError(f"--slew-{next(iter(given))} is an option of --variant slew, not of the base problem")
        return None
    base = cfg.variant.__dict__ if cfg.variant is not None else {}
    return Slew(**{**base, **given})
