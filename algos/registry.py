"""Method names -> planners. ``dtlab solve --method NAME`` and ``dtlab reproduce`` resolve here.

Built-in, parameter-free methods (``dp`` and the five heuristics) are created from their config;
learned methods register a loader that builds the planner from a saved model (``--model PATH``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from algos.base import Planner
from algos.heuristics import HEURISTIC_NAMES, HeuristicRule, default_rules
from algos.planners import DPPlanner, HeuristicPlanner

#: loaders of learned planners: name -> f(model_path) -> Planner
LEARNED: dict[str, Callable[[Path], Planner]] = {}

#: short names that stand for whichever variant the model file holds (``--method dqn --model F``)
ALIASES: dict[str, tuple[str, ...]] = {"dqn": ("dqn_features", "dqn_image"), "ppo": ("ppo_features", "ppo_image")}


def register_learned(name: str):
    """Decorator: register ``f(path) -> Planner`` as the loader of learned method ``name``."""

    def deco(fn):
        LEARNED[name] = fn
        return fn

    return deco


def _import_learned() -> None:
    """Import the modules that register learned methods (kept lazy: they import torch)."""
    import importlib

    for mod in ("algos.qlearning", "algos.bc", "algos.deep"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:  # a module not written yet
            if exc.name != mod:
                raise


def method_names() -> list[str]:
    """All method names the CLI accepts."""
    _import_learned()
    return ["dp", *HEURISTIC_NAMES, *LEARNED, *(a for a, c in ALIASES.items() if all(m in LEARNED for m in c))]


def get_planner(name: str, model: str | Path | None = None, rules: dict[str, HeuristicRule] | None = None) -> Planner:
    """The planner called ``name``; learned methods need ``model`` (a saved model file)."""
    if name == "dp":
        return DPPlanner()
    if name in HEURISTIC_NAMES:
        rules = rules or default_rules()
        return HeuristicPlanner(rules[name])
    _import_learned()
    if name in ALIASES and all(m in LEARNED for m in ALIASES[name]):
        if model is None:
            raise ValueError(f"method {name!r} is learned: pass --model PATH (train one with `dtlab train`)")
        path = Path(model)
        if not path.exists():
            raise ValueError(f"model file {path} does not exist")
        for cand in ALIASES[name]:
            try:
                return LEARNED[cand](path)
            except ValueError:
                continue
        raise ValueError(f"{path} is not a model of any of {list(ALIASES[name])}")
    if name in LEARNED:
        if model is None:
            raise ValueError(f"method {name!r} is learned: pass --model PATH (train one with `dtlab train`)")
        path = Path(model)
        if not path.exists():
            raise ValueError(f"model file {path} does not exist")
        return LEARNED[name](path)
    raise ValueError(f"unknown method {name!r}; expected one of {method_names()}")
