"""Calibration of the heuristics' default thresholds on training days (docs/calibration.md).

The paper does not publish its heuristics' thresholds. dtlab's *default* thresholds are those that
bring each heuristic's percent of the DP optimum on the **training** days closest to the paper's
Table 3 row (so that the default rows mimic the paper's baselines); the ``*_tuned`` variants are
fitted on the same training days to *maximise* reward instead. Test days are never looked at.
``dtlab calibrate`` rewrites ``configs/heuristics.yaml`` with the result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from algos.dp import dp_optimum
from algos.heuristics import HEURISTIC_NAMES, HeuristicRule, run_rule, tune_thresholds
from dtlab.paper import TABLE3
from envs.battery import Battery
from envs.tables import SceneTables


def fit_to_paper(rule: HeuristicRule, tables: list[SceneTables], battery: Battery, scenario: str) -> tuple[HeuristicRule, float]:
    """Thresholds whose mean percent of optimum on ``tables`` is closest to the paper's; returns (rule, pct)."""
    opt = np.array([dp_optimum(t.best_reward("disk"), battery)[battery.start_soc] for t in tables], dtype=np.float64)
    target = TABLE3[rule.name][scenario]
    fitted, _ = tune_thresholds(rule, tables, battery, objective=lambda tot: -abs(100 * np.mean(tot / opt) - target))
    totals, _ = run_rule(fitted, tables, battery)
    return fitted, float(100 * np.mean(totals / opt))


def calibrate(rules: dict[str, HeuristicRule], tables: list[SceneTables], battery: Battery, scenario: str, progress: bool = True) -> dict[str, dict]:
    """Fitted thresholds per heuristic: ``{name: {"paper": [t0, t1, t2], "tuned": [...]}}``."""
    from tqdm.auto import tqdm

    out = {}
    opt = np.array([dp_optimum(t.best_reward("disk"), battery)[battery.start_soc] for t in tables], dtype=np.float64)
    names = [n for n in HEURISTIC_NAMES if rules[n].kind != "random"]
    for name in tqdm(names, desc=f"calibrating {scenario}", disable=not progress, leave=False):
        paper_rule, _ = fit_to_paper(rules[name], tables, battery, scenario)
        tuned_rule, _ = tune_thresholds(rules[name], tables, battery, objective=lambda tot: float(np.mean(tot / opt)))
        out[name] = {"paper": list(paper_rule.thresholds), "tuned": list(tuned_rule.thresholds)}
    return out


def write_heuristics_yaml(result: dict[str, dict[str, dict]], path: str | Path, p_random: float = 0.2) -> Path:
    """Write ``configs/heuristics.yaml`` from ``{scenario: calibrate(...)}``."""
    path = Path(path)
    doc = {"random_p": p_random, "thresholds": {}, "tuned_thresholds": {}}
    for scen, res in result.items():
        doc["thresholds"][scen] = {n: r["paper"] for n, r in res.items()}
        doc["tuned_thresholds"][scen] = {n: r["tuned"] for n, r in res.items()}
    header = (
        "# Heuristic thresholds: SOC (percent) needed to sample class 0 / 1 / 2.\n"
        "# 'thresholds' are the defaults, fitted on TRAINING days so each heuristic's percent of the DP\n"
        "# optimum approaches the paper's Table 3 row; 'tuned_thresholds' maximise reward on the same\n"
        "# training days (the *_tuned rows). Written by `dtlab calibrate`; edit by hand if you like.\n"
    )
    path.write_text(header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return path
