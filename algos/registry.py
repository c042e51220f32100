"""The one registry of methods: names -> planners (``dtlab solve``) and names -> learners (``dtlab train``).

* Parameter-free methods (``dp`` and the five heuristics) are built from their config, in the
  base or the slew variant.
* Learned methods register a *loader* (:func:`register_learned`: model file -> planner) and a
  *learner factory* (:func:`register_learner`: params + context -> :class:`~dtlab.algos.base.Learner`).
* ``dp`` and the heuristics also go through the trainer as :class:`StaticLearner`.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from dtlab.algos.base import Learner, Planner, TrainContext, variant_name
from dtlab.algos.heuristics import HEURISTIC_NAMES, HeuristicRule, default_rules
from dtlab.algos.schema import ConfigError, Field, check_section
from dtlab.envs.files import atomic_write_text

#: loaders of learned planners: name -> f(model_path) -> Planner
LEARNED: dict[str, Callable[[Path], Planner]] = {}

#: short names that stand for whichever variant the model file holds (``--method dqn --model F``)
ALIASES: dict[str, tuple[str, ...]] = {"dqn": ("dqn_features", "dqn_image"), "ppo": ("ppo_features", "ppo_image")}

#: modules that register learned methods (imported lazily: they import torch)
_LEARNED_MODULES = ("dtlab.algos.qlearning", "dtlab.algos.bc", "dtlab.algos.bc_image", "dtlab.algos.dqn", "dtlab.algos.ppo", "dtlab.algos.mappo", "dtlab.algos.mpc")


@dataclass
class _Factory:
    fn: Callable[[dict, TrainContext], Learner]
    params: dict[str, Field] | None
    seeded: bool | Callable[[dict], bool] = True


#: learner factories: method name -> factory
LEARNERS: dict[str, _Factory] = {}


def register_learned(name: str):
    """Decorator: register ``f(path) -> Planner`` as the loader of learned method ``name``."""

    def deco(fn):
        LEARNED[name] = fn
        return fn

    return deco


def register_learner(name: str, params: dict[str, Field] | None = None, seeded: bool | Callable[[dict], bool] = True):
    """Decorator: register ``f(params, ctx) -> Learner`` as the learner of method ``name``.

    ``params`` is the schema of the config's ``params:`` section; when given, the trainer validates
    and fills it before calling ``f``. When ``None``, ``f`` receives the raw dict and must validate.
    ``seeded``: whether the seed changes what the learner trains (``False`` for a deterministic
    learner such as the Q-learning sweep over days in their given order), or a function of the
    validated params saying so; ``dtlab reproduce --seeds N`` trains an unseeded learner once.
    """

    def deco(fn):
        LEARNERS[name] = _Factory(fn, params, seeded)
        return fn

    return deco


def learner_uses_seed(name: str, config: dict | None) -> bool:
    """Whether training ``name`` with method config ``config`` depends on the seed (see :func:`register_learner`)."""
    _import_learned()
    f = LEARNERS[name]
    if callable(f.seeded):
        params = (config or {}).get("params")
        return bool(f.seeded(check_section(params, f.params, f"{name}.params") if f.params is not None else dict(params or {})))
    return bool(f.seeded)


def _import_learned() -> None:
    for mod in _LEARNED_MODULES:
        importlib.import_module(mod)


# ----------------------------------------------------------------------------------------------
# planners
# ----------------------------------------------------------------------------------------------
def method_names() -> list[str]:
    """All method names the CLI accepts."""
    _import_learned()
    return ["dp", *HEURISTIC_NAMES, *COORDINATED, *LEARNED,
            *(a for a, c in ALIASES.items() if all(m in LEARNED for m in c))]


#: coordinated heuristics of the constellation variant (they skip what another satellite took)
COORDINATED = tuple(f"{n}_coord" for n in HEURISTIC_NAMES if n != "random")


def builtin_planner(name: str, variant=None, rules: dict[str, HeuristicRule] | None = None) -> Planner:
    """``dp`` or a heuristic in the base problem (``variant=None``), the slew or the constellation variant."""
    v = variant_name(variant)
    if v == "constellation":
        from dtlab.algos.constellation import CoordinatedHeuristicPlanner, IndependentPlanner, SequentialDPPlanner
        from dtlab.algos.planners import HeuristicPlanner

        rules = rules or default_rules()
        if name == "dp":
            return SequentialDPPlanner()
        if name in COORDINATED:
            return CoordinatedHeuristicPlanner(rules[name.removesuffix("_coord")], name)
        if name in HEURISTIC_NAMES:
            return IndependentPlanner(HeuristicPlanner(rules[name]), name)
        raise ValueError(f"unknown built-in method {name!r}")
    if name in COORDINATED:
        raise ValueError(f"method {name!r} belongs to the constellation variant (--variant constellation)")
    if name == "dp":
        if v == "slew":
            from dtlab.algos.planners import SlewDPPlanner

            return SlewDPPlanner()
        from dtlab.algos.planners import DPPlanner

        return DPPlanner()
    if name in HEURISTIC_NAMES:
        rules = rules or default_rules()
        if v == "slew":
            from dtlab.algos.slew_heuristics import SlewHeuristicPlanner

            return SlewHeuristicPlanner(rules[name])
        from dtlab.algos.planners import HeuristicPlanner

        return HeuristicPlanner(rules[name])
    raise ValueError(f"unknown built-in method {name!r}")


def get_planner(name: str, model: str | Path | None = None, rules: dict[str, HeuristicRule] | None = None,
                variant=None) -> Planner:
    """The planner called ``name``; learned methods need ``model`` (a saved model file).

    In the constellation variant a single-satellite model (trained in the base problem) is flown
    by every satellite on its own track (:class:`dtlab.algos.constellation.IndependentPlanner`).
    """
    if name == "dp" or name in HEURISTIC_NAMES or name in COORDINATED:
        return builtin_planner(name, variant, rules)
    _import_learned()
    if name in ALIASES and all(m in LEARNED for m in ALIASES[name]):
        path = _model_path(name, model)
        for cand in ALIASES[name]:
            try:
                return _checked(LEARNED[cand](path), variant, path)
            except ValueError as exc:
                if "variant" in str(exc):
                    raise
                continue
        raise ValueError(f"{path} is not a model of any of {list(ALIASES[name])}")
    if name in LEARNED:
        path = _model_path(name, model)
        return _checked(LEARNED[name](path), variant, path)
    raise ValueError(f"unknown method {name!r}; expected one of {method_names()}")


def _model_path(name: str, model) -> Path:
    if model is None:
        raise ValueError(f"method {name!r} is learned: pass --model PATH (train one with `dtlab train`)")
    path = Path(model)
    if not path.exists():
        raise ValueError(f"model file {path} does not exist")
    return path


def _checked(planner: Planner, variant, path: Path) -> Planner:
    if variant_name(variant) == "constellation" and planner.variant == "base":
        from dtlab.algos.constellation import IndependentPlanner

        return IndependentPlanner(planner)
    if planner.variant != variant_name(variant):
        raise ValueError(f"{path}: this model plays the {planner.variant!r} variant, not {variant_name(variant)!r}")
    return planner


# ----------------------------------------------------------------------------------------------
# learners
# ----------------------------------------------------------------------------------------------
def learner_names() -> list[str]:
    """Every method the trainer can train (learned methods, and ``dp`` / heuristics as static)."""
    _import_learned()
    return sorted(LEARNERS)


def learner_params(name: str) -> dict[str, Field] | None:
    """The params schema of method ``name``."""
    _import_learned()
    if name not in LEARNERS:
        raise ConfigError(f"unknown method {name!r}; trainable methods: {sorted(LEARNERS)}")
    return LEARNERS[name].params


def make_learner(name: str, params: dict | None, ctx: TrainContext) -> Learner:
    """Build the learner of method ``name`` from (unvalidated) ``params``."""
    schema = learner_params(name)
    p = check_section(params, schema, f"{name}.params") if schema is not None else dict(params or {})
    return LEARNERS[name].fn(p, ctx)


class StaticLearner(Learner):
    """A method without parameters (DP oracle, heuristics): "training" is nothing.

    Its data source is empty, so the loop ends at once, evaluates on validation and writes a model
    file ``model.json`` (``{"method": name}``) that :func:`get_planner` accepts.
    """

    model_suffix = ".json"
    total_batches = 0

    def __init__(self, method: str, variant=None):
        self.name = method
        self.variant = variant

    def batches(self):
        return iter(())

    def update(self, batch):  # pragma: no cover - never called: no batches
        return {}

    def planner(self) -> Planner:
        p = builtin_planner(self.name, self.variant)
        method = self.name

        def save(path, _m=method):
            atomic_write_text(path, json.dumps({"method": _m}) + "\n")

        p.save = save  # parameter-free: the model file names the method
        return p

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass

    def load_planner(self, path: Path, variant=None) -> Planner:
        return self.planner()


def _register_static() -> None:
    for m in ("dp", *HEURISTIC_NAMES, *COORDINATED):
        LEARNERS.setdefault(m, _Factory(lambda params, ctx, _m=m: StaticLearner(_m, ctx.variant), {}))


_register_static()
