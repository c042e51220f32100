"""Evaluate planners on days: the path every report and the CLI take.

``evaluate_planner`` asks a planner for its action table on each day and replays it through the
battery rule (:func:`algos.evaluate.replay`); the DP optimum of each day is computed once and
cached on the :class:`~envs.tables.SceneTables` object.
"""

from __future__ import annotations

import numpy as np

from algos.base import DayInput, Planner
from algos.dp import dp_optimum
from algos.evaluate import DayResult, replay
from algos.heuristics import HEURISTIC_NAMES, HeuristicRule, default_rules
from envs.battery import Battery
from envs.tables import SceneTables


def day_optimum(tables: SceneTables, battery: Battery) -> int:
    """The DP optimum of a day from the battery's start SOC (cached on ``tables``)."""
    key = ("dp_optimum", battery)
    if key not in tables._cache:
        tables._cache[key] = int(dp_optimum(tables.best_reward("disk"), battery)[battery.start_soc])
    return tables._cache[key]


def evaluate_on_tables(
    planner: Planner, tables: SceneTables, battery: Battery, day_seed: int = 0, scene=None, name: str = "day", split: str = ""
) -> DayResult:
    """Run ``planner`` on one day and return its :class:`DayResult`."""
    day = DayInput(tables, battery, day_seed, scene, name)
    action = planner.action_table(day)
    total, mix = replay(action, tables.best_class[planner.capability], tables.rewards, battery)
    return DayResult(planner.name, name, split, total, day_optimum(tables, battery), mix)


def evaluate_planner(planner: Planner, days, battery: Battery) -> list[DayResult]:
    """Run ``planner`` on benchmark days (objects with ``tables``, ``index``, ``name``, ``split`` and ``scene``)."""
    out = []
    for d in days:
        scene = d.scene if planner.needs_scene else None
        out.append(evaluate_on_tables(planner, d.tables, battery, d.index, scene, d.name, d.split))
    return out


def rules_from_config(heuristics: dict, scenario: str, tuned: bool = False) -> dict[str, HeuristicRule]:
    """Heuristic rules with the thresholds of ``heuristics`` (a validated heuristics.yaml) for ``scenario``."""
    rules = default_rules()
    rules["random"] = HeuristicRule("random", "random", "nadir", p=float(heuristics.get("random_p", 0.2)))
    block = heuristics.get("tuned_thresholds" if tuned else "thresholds", {}).get(scenario, {})
    for name, thr in block.items():
        rules[name] = rules[name].with_thresholds(thr)
    return rules


def make_planner(method: str, scenario: str, model=None, cfg=None) -> Planner:
    """A planner by name with the thresholds of ``cfg`` (default ``configs/reproduce.yaml``) for ``scenario``.

    Heuristics (and ``greedy_*_tuned``) take the calibrated thresholds of the scenario; learned
    methods need ``model`` (a saved model file); ``dp`` needs nothing.
    """
    from algos.planners import HeuristicPlanner
    from algos.registry import get_planner, method_names

    if cfg is None:
        from dtlab.config import load_reproduce

        cfg = load_reproduce()
    tuned = method.endswith("_tuned")
    base = method[: -len("_tuned")] if tuned else method
    if base in HEURISTIC_NAMES and scenario in cfg.scenarios:
        planner = HeuristicPlanner(rules_from_config(cfg.heuristics, scenario, tuned=tuned)[base])
        planner.name = method
        return planner
    if tuned:
        raise ValueError(f"unknown method {method!r}; expected one of {method_names()} (or greedy_*_tuned)")
    return get_planner(method, model)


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
    }
