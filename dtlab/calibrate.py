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

from dtlab.algos.heuristics import HEURISTIC_NAMES, HeuristicRule, run_rule, tune_thresholds
from dtlab.config import load_yaml
from dtlab.paper import TABLE3
from dtlab.envs.files import atomic_write_text


def _optima_and_recharges(days: list) -> tuple[np.ndarray, list | None]:
    from dtlab.algos.evaluate import day_optimum

    opt = np.array([day_optimum(d) for d in days], dtype=np.float64)
    lines = [d.timeline() for d in days]
    return opt, None if all(tl.uniform for tl in lines) else [tl.recharge for tl in lines]


def fit_to_paper(rule: HeuristicRule, days: list, scenario: str) -> tuple[HeuristicRule, float]:
    """Thresholds whose mean percent of optimum on ``days`` (``DayInput``) is closest to the paper's;
    returns (rule, pct)."""
    opt, rch = _optima_and_recharges(days)
    tables, battery = [d.tables for d in days], days[0].battery
    target = TABLE3[rule.name][scenario]
    fitted, _ = tune_thresholds(rule, tables, battery, objective=lambda tot: -abs(100 * np.mean(tot / opt) - target),
                                recharges=rch)
    totals, _ = run_rule(fitted, tables, battery, recharges=rch)
    return fitted, float(100 * np.mean(totals / opt))


def calibrate(rules: dict[str, HeuristicRule], days: list, scenario: str, progress: bool = True) -> dict[str, dict]:
    """Fitted thresholds per heuristic on training ``days`` (``DayInput``): ``{name: {"paper":
    [t0, t1, t2], "tuned": [...]}}``."""
    from tqdm.auto import tqdm

    out = {}
    opt, rch = _optima_and_recharges(days)
    tables, battery = [d.tables for d in days], days[0].battery
    names = [n for n in HEURISTIC_NAMES if rules[n].kind != "random"]
    for name in tqdm(names, desc=f"calibrating {scenario}", disable=not progress, leave=False):
        paper_rule, _ = fit_to_paper(rules[name], days, scenario)
        tuned_rule, _ = tune_thresholds(rules[name], tables, battery, objective=lambda tot: float(np.mean(tot / opt)),
                                        recharges=rch)
        out[name] = {"paper": list(paper_rule.thresholds), "tuned": list(tuned_rule.thresholds)}
    return out


def calibrate_slew(rules: dict[str, HeuristicRule], days: list, scenario: str, progress: bool = True) -> dict[str, dict]:
    """Slew forms of the greedy heuristics tuned on ``days`` (training ``DayInput`` of the slew
    variant): thresholds and slew price maximising the mean percent of the slew DP optimum.
    Returns ``{name: {"thresholds": [t0, t1, t2], "price": p}}``."""
    from tqdm.auto import tqdm

    from dtlab.algos.evaluate import day_optimum
    from dtlab.algos.variants.slew.heuristics import tune_slew_rule

    opt = np.array([day_optimum(d) for d in days], dtype=np.float64)
    out = {}
    names = [n for n in HEURISTIC_NAMES if rules[n].kind != "random"]
    for name in tqdm(names, desc=f"calibrating slew {scenario}", disable=not progress, leave=False):
        tuned, _ = tune_slew_rule(rules[name], days, objective=lambda tot: float(np.mean(tot / opt)))
        out[name] = {"thresholds": list(tuned.thresholds), "price": float(tuned.price)}
    return out


HEADER = (
    "# Heuristic thresholds: SOC (percent) needed to sample class 0 / 1 / 2.\n"
    "# 'thresholds' are the defaults, fitted on TRAINING days so each heuristic's percent of the DP\n"
    "# optimum approaches the paper's Table 3 row; 'tuned_thresholds' maximise reward on the same\n"
    "# training days (the *_tuned rows). 'slew_price' is the price (reward per percent SOC) the slew\n"
    "# forms put on slewing; 'slew_tuned' holds their thresholds and price fitted on the training days\n"
    "# of the slew variant. Written by `dtlab calibrate [--variant slew]`; edit by hand if you like.\n"
)


def write_slew_tuned(result: dict[str, dict[str, dict]], path: str | Path, p_random: float = 0.2) -> Path:
    """Add (or replace) the ``slew_tuned`` block of a heuristics file, keeping every other key."""
    path = Path(path)
    doc = (load_yaml(path) if path.exists() else {}) or {}
    doc.setdefault("slew_price", 2.0)
    doc["slew_tuned"] = {**(doc.get("slew_tuned") or {}), **result}
    return atomic_write_text(path, HEADER + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def write_heuristics_yaml(result: dict[str, dict[str, dict]], path: str | Path, p_random: float = 0.2) -> Path:
    """Write ``configs/heuristics.yaml`` from ``{scenario: calibrate(...)}`` (keeps the slew blocks)."""
    path = Path(path)
    old = (load_yaml(path) or {}) if path.exists() else {}
    doc = {"random_p": p_random, "thresholds": {}, "tuned_thresholds": {}}
    for key in ("slew_price", "slew_tuned"):
        if key in old:
            doc[key] = old[key]
    for scen, res in result.items():
        doc["thresholds"][scen] = {n: r["paper"] for n, r in res.items()}
        doc["tuned_thresholds"][scen] = {n: r["tuned"] for n, r in res.items()}
    atomic_write_text(path, HEADER + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
    return path


#: what ``dtlab calibrate`` fits, by the variant problem's :attr:`~dtlab.algos.variants.Problem.tuning`:
#: ``(fit(rules, days, scenario) -> result, write(results, path, p_random) -> path)``
CALIBRATIONS = {"thresholds": (calibrate, write_heuristics_yaml), "slew": (calibrate_slew, write_slew_tuned)}
