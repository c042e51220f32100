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
    """``--variant`` and the options of every variant (shared by solve, evaluate, train, calibrate),
    made from the variants' option dataclasses (:func:`dtlab.envs.variants.add_arguments`)."""
    from dtlab.envs import variants

    variants.add_arguments(parser)


def variant_from_args(args, cfg):
    """The variant options from ``--variant`` and its option flags on top of the config's ``variant``."""
    from dtlab.envs import variants

    return variants.from_arguments(args, cfg.variant)


def variant_flags_given(args) -> bool:
    """Whether ``--variant`` or any variant option flag was given (not only the config's variant)."""
    from dtlab.envs import variants

    return bool(variants.arguments_given(args))


def add_set_argument(parser: argparse.ArgumentParser, what: str = "the reproduce config") -> None:
    """``--set KEY=VALUE`` (repeatable): a dotted override of ``what`` (docs/sweeps.md)."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help=f"override a key of {what} (dotted, YAML value; repeatable), e.g. "
                             "--set geometry.lookahead_radius=60 --set battery.sample_cost=8")
