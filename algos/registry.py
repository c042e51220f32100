"""The one registry of methods: names -> traits, planners, learners and model loaders, per variant.

A :class:`Method` holds what the rest of dtlab needs to know of a method (its traits: kind,
whether its training depends on the seed, whether it is multi-agent, its rough cost, its display
name) and its implementations, each registered for a variant by the module that writes it:

* ``register_builtin(name, variant)``: a parameter-free planner (the DP oracle, the heuristics);
* ``register_learner(name, variant, params=...)``: a learner factory (params + context -> :class:`~dtlab.algos.base.Learner`);
* ``register_learned(name, variant)``: a model-file loader (path -> :class:`~dtlab.algos.base.Planner`).

Lookups go through a variant's *lineage* (the variant, then those it extends,
:meth:`dtlab.envs.variants.Variant.lineage`), so a method written for ``base`` over timelines plays
every variant that extends it; a variant may also *lift* a method of another variant
(:meth:`dtlab.algos.variants.Problem.lift`: the constellation flies a single-satellite planner on
every satellite). Where the maths really differs by variant, the method registers its own
implementation for that variant (``qlearning`` for ``slew``). Nothing here asks which variant
it is: a method plays a variant iff an implementation is found for it.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from dtlab.algos.base import Learner, Planner, TrainContext, variant_name
from dtlab.algos.heuristics import HEURISTIC_NAMES, HeuristicRule, default_rules
from dtlab.algos.schema import ConfigError, Field, check_section
from dtlab.envs import variants
from dtlab.envs.files import atomic_write_text

KINDS = ("oracle", "heuristic", "learned")


@dataclass
class Method:
    """A method and its implementations per variant (module docstring).

    Attributes:
        name: ``--method`` name.
        kind: ``oracle`` | ``heuristic`` | ``learned``.
        display: name in reports (default: the name).
        seeded: whether the seed changes what the learner trains (``False`` for a deterministic
            learner such as the Q-learning sweep over days in their given order), or a function of
            the validated params saying so; ``dtlab reproduce --seeds N`` trains an unseeded learner once.
        multi_agent: a joint policy over a formation (trained in a multi-agent world).
        cost: rough relative training cost (the runner starts the slowest first).
        curves: its trainer records learning curves worth a plot (the collector-driven learners and BC).
        params: schema of the config's ``params:`` section (``None``: the factory validates).
    """

    name: str
    kind: str = "learned"
    display: str = ""
    seeded: bool | Callable[[dict], bool] = True
    multi_agent: bool = False
    cost: int = 1
    curves: bool = False
    params: dict[str, Field] | None = None
    builders: dict = field(default_factory=dict)
    learners: dict = field(default_factory=dict)
    loaders: dict = field(default_factory=dict)

    @property
    def learned(self) -> bool:
        return self.kind == "learned"

    def uses_seed(self, config: dict | None) -> bool:
        """Whether training with method config ``config`` depends on the seed."""
        if not self.learned:
            return False
        if callable(self.seeded):
            p = (config or {}).get("params")
            return bool(self.seeded(check_section(p, self.params, f"{self.name}.params") if self.params is not None
                                    else dict(p or {})))
        return bool(self.seeded)

    def variants(self) -> list[str]:
        """The variants it plays (directly, through a variant it extends, or lifted)."""
        kind = "learner" if self.learned else "builder"
        return [v for v in variants.names() if _find(self, self.learners if self.learned else self.builders, v, kind) is not None]


#: every method by name
METHODS: dict[str, Method] = {}

#: short names that stand for whichever method the model file holds (``--method dqn --model F``)
ALIASES: dict[str, tuple[str, ...]] = {"dqn": ("dqn_features", "dqn_image"), "ppo": ("ppo_features", "ppo_image")}

#: modules that register learned methods (imported lazily: they import torch)
_LEARNED_MODULES = ("dtlab.algos.qlearning", "dtlab.algos.bc", "dtlab.algos.bc_image", "dtlab.algos.dqn",
                    "dtlab.algos.ppo", "dtlab.algos.mpc", "dtlab.algos.variants.constellation.mappo",
                    "dtlab.algos.variants.constellation.bc_joint")


def register_method(name: str, kind: str = "learned", **traits) -> Method:
    """Create (or update the traits of) the :class:`Method` called ``name``."""
    if kind not in KINDS:
        raise ValueError(f"unknown method kind {kind!r}")
    m = METHODS.get(name)
    if m is None:
        m = METHODS[name] = Method(name, kind)
    m.kind = kind
    for k, v in traits.items():
        if not hasattr(m, k):
            raise TypeError(f"unknown method trait {k!r}")
        setattr(m, k, v)
    return m


def register_builtin(name: str, variant: str = "base", kind: str = "heuristic", **traits):
    """Decorator: ``f(rules, options) -> Planner`` builds the parameter-free method ``name`` in ``variant``."""

    def deco(fn):
        _put(register_method(name, kind, **traits).builders, variant, fn, ())
        return fn

    return deco


_UNSET = object()
ANY = "*"
"""The variant of an implementation written over what a world offers (its observations), not
over one variant: it plays every single-satellite variant whose worlds offer its ``needs``."""


def _put(table: dict, variant: str, fn, needs: tuple[str, ...]) -> None:
    """Every entry is ``(needs, fn)``: ``needs`` matters only under :data:`ANY` (a variant's own
    implementation plays it whatever its worlds produce)."""
    table[variant] = (tuple(needs), fn)


def register_learner(name: str, params: dict[str, Field] | None = None, seeded=_UNSET, variant: str = "base",
                     needs: tuple[str, ...] = (), **traits):
    """Decorator: register ``f(params, ctx) -> Learner`` as the learner of method ``name`` in ``variant``
    (:data:`ANY` with ``needs``: in every single-satellite variant whose worlds produce those observations).

    ``params`` is the schema of the config's ``params:`` section (one per method, shared by its
    variants); when given, the trainer validates and fills it before calling ``f``. When ``None``,
    ``f`` receives the raw dict and must validate. Traits (``seeded`` ...) given here set the
    method's (:class:`Method`); the first registration of a method sets them, later ones for other
    variants usually give none.
    """

    def deco(fn):
        if seeded is not _UNSET:
            traits["seeded"] = seeded
        m = register_method(name, "learned", **traits)
        if params is not None or m.params is None:
            m.params = params if params is not None else m.params
        _put(m.learners, variant, fn, needs)
        return fn

    return deco


def register_learned(name: str, variant: str = "base", needs: tuple[str, ...] = ()):
    """Decorator: register ``f(path) -> Planner`` as the model loader of method ``name`` in ``variant``
    (:data:`ANY`: as :func:`register_learner`)."""

    def deco(fn):
        _put(register_method(name, METHODS[name].kind if name in METHODS else "learned").loaders, variant, fn, needs)
        return fn

    return deco


def _import_all() -> None:
    from dtlab.algos.variants import import_all

    for mod in _LEARNED_MODULES:
        importlib.import_module(mod)
    import_all()


def _find(method: Method, table: dict, options, kind: str = "learner"):
    """The implementation of ``method`` in ``table`` for a variant (options or name): its own, the
    nearest variant's it extends, or one its problem lifts from another variant; else ``None``."""
    from dtlab.algos.variants import problem_of

    v = variants.of(options) if not isinstance(options, str) else variants.get(options)
    for name in v.lineage():
        if name in table:
            return table[name][1]
    if ANY in table:
        needs, fn = table[ANY]
        if not v.multi_agent and set(needs) <= set(v.observations):
            return fn
    return problem_of(v).lift(method, kind)


def get_method(name: str) -> Method:
    """The :class:`Method` called ``name`` (``ValueError`` naming the known ones)."""
    _import_all()
    base = name[: -len("_tuned")] if name.endswith("_tuned") else name
    if base not in METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {method_names()}")
    return METHODS[base]


def _refuse(method: Method, options) -> ValueError:
    plays = method.variants()
    return ValueError(f"method {method.name!r} does not play the {variant_name(options)} variant (it plays "
                      f"{', '.join(plays) if plays else 'none'})")


# ----------------------------------------------------------------------------------------------
# planners
# ----------------------------------------------------------------------------------------------
def method_names() -> list[str]:
    """All method names the CLI accepts."""
    _import_all()
    return [*METHODS, *(a for a, c in ALIASES.items() if all(m in METHODS for m in c))]


def builtin_planner(name: str, variant=None, rules: dict[str, HeuristicRule] | None = None) -> Planner:
    """``dp`` or a heuristic (``greedy_radar``, ``greedy_radar_coord`` ...) in ``variant``, with ``rules``."""
    _import_all()
    m = METHODS.get(name)
    if m is None or m.learned:
        raise ValueError(f"unknown built-in method {name!r}")
    opts = variants.coerce(variant)
    fn = _find(m, m.builders, opts, "builder")
    if fn is None:
        raise _refuse(m, opts)
    return fn(rules or default_rules(), opts)


def get_planner(name: str, model: str | Path | None = None, rules: dict[str, HeuristicRule] | None = None,
                variant=None) -> Planner:
    """The planner called ``name`` in ``variant``; learned methods need ``model`` (a saved model file)."""
    _import_all()
    opts = variants.coerce(variant)
    if name in METHODS and not METHODS[name].learned:
        return builtin_planner(name, opts, rules)
    if name in ALIASES and all(m in METHODS for m in ALIASES[name]):
        path = _model_path(name, model)
        for cand in ALIASES[name]:
            try:
                return _load(METHODS[cand], path, opts)
            except ValueError as exc:
                if "variant" in str(exc):
                    raise
                continue
        raise ValueError(f"{path} is not a model of any of {list(ALIASES[name])}")
    if name in METHODS:
        return _load(METHODS[name], _model_path(name, model), opts)
    raise ValueError(f"unknown method {name!r}; expected one of {method_names()}")


def _load(m: Method, path: Path, opts) -> Planner:
    fn = _find(m, m.loaders, opts, "loader")
    if fn is None:
        raise _refuse(m, opts)
    planner = fn(path)
    if not planner.plays(opts):
        raise ValueError(f"{path}: this model plays the {planner.variant!r} variant, not {opts.variant!r}")
    return planner


def _model_path(name: str, model) -> Path:
    if model is None:
        raise ValueError(f"method {name!r} is learned: pass --model PATH (train one with `dtlab train`)")
    path = Path(model)
    if not path.exists():
        raise ValueError(f"model file {path} does not exist")
    return path


# ----------------------------------------------------------------------------------------------
# learners
# ----------------------------------------------------------------------------------------------
def learner_names() -> list[str]:
    """Every method the trainer can train (learned methods, and ``dp`` / heuristics as static)."""
    _import_all()
    return sorted(METHODS)


def learner_params(name: str) -> dict[str, Field] | None:
    """The params schema of method ``name``."""
    _import_all()
    if name not in METHODS:
        raise ConfigError(f"unknown method {name!r}; trainable methods: {sorted(METHODS)}")
    m = METHODS[name]
    return m.params if m.learned else {}


def learner_uses_seed(name: str, config: dict | None) -> bool:
    """Whether training ``name`` with method config ``config`` depends on the seed."""
    return get_method(name).uses_seed(config)


def make_learner(name: str, params: dict | None, ctx: TrainContext) -> Learner:
    """Build the learner of method ``name`` in ``ctx.variant`` from (unvalidated) ``params``."""
    schema = learner_params(name)
    m = METHODS[name]
    p = check_section(params, schema, f"{name}.params") if schema is not None else dict(params or {})
    if not m.learned:
        builtin_planner(name, ctx.variant)  # refuses a variant the method does not play
        return StaticLearner(name, ctx.variant)
    fn = _find(m, m.learners, ctx.variant, "learner")
    if fn is None:
        raise _refuse(m, ctx.variant)
    return fn(p, ctx)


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


# ----------------------------------------------------------------------------------------------
# the base problem's built-in methods (they play every variant that extends it)
# ----------------------------------------------------------------------------------------------
@register_builtin("dp", "base", kind="oracle", display="Oracle (DP)")
def _dp(rules, options) -> Planner:
    from dtlab.algos.planners import DPPlanner

    return DPPlanner(options.variant)


def _heuristic_builder(n: str):
    def build(rules, options) -> Planner:
        from dtlab.algos.planners import HeuristicPlanner

        return HeuristicPlanner(rules[n], options.variant)

    return build


for _n in HEURISTIC_NAMES:
    register_builtin(_n, "base", display=_n.replace("_", " ").title())(_heuristic_builder(_n))
