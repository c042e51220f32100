"""Planners by name with the configured thresholds, and the summaries every report prints.

Evaluation itself is :func:`dtlab.algos.evaluate.evaluate_days` (the one evaluation path); this module
resolves a method name into a planner for a scenario and a variant, and summarises results.
"""

from __future__ import annotations

import numpy as np

from dtlab.algos.base import Planner
from dtlab.algos.evaluate import DayResult, evaluate_days
from dtlab.algos.heuristics import HeuristicRule
from dtlab.algos.variants import problem_of
from dtlab.envs import variants
from dtlab.envs.battery import Battery


def rules_from_config(heuristics: dict, scenario: str, tuned: bool = False, variant=None) -> dict[str, HeuristicRule]:
    """Heuristic rules with the thresholds of ``heuristics`` (a validated heuristics.yaml) for
    ``scenario`` in ``variant`` (its problem's :meth:`~dtlab.algos.variants.Problem.heuristic_rules`)."""
    return problem_of(variants.coerce(variant)).heuristic_rules(heuristics, scenario, tuned)


def is_fixed(method: str) -> bool:
    """Whether ``method`` needs no training (the DP oracle and the heuristics, default or tuned)."""
    from dtlab.algos.registry import get_method

    try:
        return not get_method(method).learned
    except ValueError:
        return False


def make_planner(method: str, scenario: str, model=None, cfg=None, variant=None) -> Planner:
    """A planner by name with the thresholds of ``cfg`` (default ``configs/reproduce.yaml``) for ``scenario``.

    Heuristics (and ``greedy_*_tuned``) take the calibrated thresholds of the scenario; learned
    methods need ``model`` (a saved model file); ``dp`` needs nothing. ``variant``: the variant's
    options (:mod:`dtlab.envs.variants`; ``None``: the base problem).
    """
    from dtlab.algos.registry import builtin_planner, get_method, get_planner, method_names

    if cfg is None:
        from dtlab.config import load_reproduce

        cfg = load_reproduce()
    variant = variants.coerce(variant)
    tuned = method.endswith("_tuned")
    base = method[: -len("_tuned")] if tuned else method
    try:
        m = get_method(base)
    except ValueError:
        m = None
    if m is not None and not m.learned and scenario in cfg.scenarios:
        if tuned and m.kind != "heuristic":
            raise ValueError(f"unknown method {method!r}: only heuristics have tuned thresholds")
        planner = builtin_planner(base, variant, rules_from_config(cfg.heuristics, scenario, tuned, variant))
        planner.name = method
        return planner
    if tuned:
        raise ValueError(f"unknown method {method!r}; expected one of {method_names()} (or greedy_*_tuned)")
    return get_planner(method, model, variant=variant)


def evaluate_planner(planner: Planner, days, battery: Battery, variant=None, split: str = "test") -> list[DayResult]:
    """Evaluate ``planner`` on test days (the one evaluation path, :func:`dtlab.algos.evaluate.evaluate_days`)."""
    return evaluate_days(planner, days, battery, split=split, variant=variant)


def summarise(results: list[DayResult]) -> dict:
    """Mean and spread of percent of optimum and mean sampling mix (percent of steps) over days."""
    pct = np.array([r.percent_of_optimum for r in results])
    mix = np.array([r.mix_shares() for r in results]) * 100 if results else np.zeros((0, 4))
    steps = np.array([r.steps for r in results])
    pooled = (np.array([r.mix for r in results]).sum(axis=0) / max(1, steps.sum()) * 100) if results else np.zeros(4)
    return {
        "days": len(results),
        "pct_mean": float(pct.mean()) if len(pct) else float("nan"),
        "pct_std": float(pct.std(ddof=1)) if len(pct) > 1 else 0.0,
        "pct_min": float(pct.min()) if len(pct) else float("nan"),
        "pct_max": float(pct.max()) if len(pct) else float("nan"),
        "mix_mean": mix.mean(axis=0).tolist() if len(mix) else [float("nan")] * 4,
        "mix_pooled": pooled.tolist(),
        "cells_moved_mean": float(np.mean([r.moved for r in results])) if results else 0.0,
    }
