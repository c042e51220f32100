"""The algorithms' side of the variants: each variant's oracle, exact replay and report rows.

A :class:`Problem` is what evaluation, training and reports need of a variant
(docs/variants.md): the oracle of a day (:meth:`Problem.optimum`, and a lower bound where the
oracle gives bounds), the exact replay of an action table through the step rule
(:meth:`Problem.play_table`), the world a planner's policy is rolled out in
(:meth:`Problem.eval_world`) and the variant's own columns of a result (:meth:`Problem.report`).
A variant's module here (``dtlab.algos.variants.<name>``, same name as its world's module in
:mod:`dtlab.envs.variants`) defines ``PROBLEM`` and registers the methods written for it; a
variant without one plays as the variant it extends (:attr:`dtlab.envs.variants.Variant.extends`:
``eclipse`` is the base problem's :class:`~dtlab.algos.variants.base.TimelineProblem` over its
own timelines, and every base method plays it).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

from dtlab.envs import variants

_PROBLEMS: dict[str, "Problem"] = {}


class Problem:
    """A variant's oracle, replay, evaluation world and report columns (module docstring).

    Args:
        variant: the :class:`~dtlab.envs.variants.Variant` it is the problem of.
    """

    #: what ``dtlab calibrate`` fits in this variant (``thresholds``: the heuristics' thresholds
    #: in the base problem's form; ``None``: nothing to calibrate)
    tuning: str | None = None

    def __init__(self, variant: variants.Variant):
        self.variant = variant

    @property
    def name(self) -> str:
        return self.variant.name

    @property
    def needs_scene(self) -> bool:
        """Whether its days need their scene pixels."""
        return self.variant.needs_scene

    def optimum(self, day) -> float:
        """The oracle's value of a day from the battery's start state (the upper bound where the
        oracle gives bounds): given values (:meth:`seed_oracle`), else :meth:`compute_optimum`,
        cached on the day's tables."""
        seeded = self._seeded(day, "optimum")
        if seeded is not None:
            return seeded
        key = ("dp_optimum", day.battery, day.variant)
        cache = day.tables._cache
        if key not in cache:
            cache[key] = self.compute_optimum(day)
        return cache[key]

    def compute_optimum(self, day) -> float:
        """The oracle's value of a day, computed (:meth:`optimum` caches it)."""
        raise NotImplementedError

    def lower_bound(self, day) -> float | None:
        """The oracle's lower bound of a day, where the oracle gives bounds (else ``None``)."""
        return None

    def lagrangian_bound(self, day, iterations: int, out: dict) -> dict:
        """``out`` (a :meth:`report`) with a certified upper bound by Lagrangian relaxation, where
        the oracle gives bounds (``dtlab solve --lagrangian``); ``ValueError`` where it is exact."""
        raise ValueError(f"--lagrangian needs a variant whose oracle gives bounds (constellation); the {self.name} "
                         "variant's oracle is exact")

    def oracle_key(self, day) -> tuple:
        """The key under which a day's oracle values are cached on its tables."""
        return ("oracle", self.name, day.battery, day.variant)

    def oracle_values(self, day) -> dict:
        """``{"optimum", "lower_bound"}`` of a day (what one process computes once and every cell of
        an experiment reads, :mod:`dtlab.cells`)."""
        return {"optimum": self.optimum(day), "lower_bound": self.lower_bound(day)}

    def seed_oracle(self, day, values: dict) -> None:
        """Take a day's oracle values computed elsewhere (:meth:`oracle_values`) instead of computing them."""
        day.tables._cache[self.oracle_key(day)] = dict(values)

    def _seeded(self, day, name: str):
        got = day.tables._cache.get(self.oracle_key(day))
        return None if got is None else got.get(name)

    def play_table(self, table, day, capability: str = "disk"):
        """Replay an action table through the step rule: ``(total, mix (4,), cells moved)``."""
        raise NotImplementedError(f"the {self.name} variant has no action tables")

    def eval_world(self, days: Sequence, observations: Sequence[str], capability: str = "disk"):
        """A world in eval mode over ``days`` (row ``i`` plays day ``i``) producing ``observations``."""
        from dtlab.envs.pool import build_pool

        first = days[0]
        entries = [(d.scene, d.tables) if d.scene is not None else d.tables for d in days]
        pool = build_pool(entries, capability)
        return self.variant.make_world(pool, len(days), first.variant, mode="eval", battery=first.battery,
                                       observations=tuple(observations), check_actions=True,
                                       **self.world_kwargs(days))

    def world_kwargs(self, days: Sequence) -> dict:
        """Extra keyword arguments of the variant's world for ``days`` (a timeline, for instance)."""
        return {}

    def report(self, result, options, out: dict) -> dict:
        """``dtlab solve --json``'s object ``out`` for one :class:`~dtlab.algos.evaluate.DayResult`
        with the variant's own keys (the default: its options under its name, when it has any)."""
        opts = options.as_dict()
        return {**out, self.name: opts} if opts else out

    def heuristic_rules(self, heuristics: dict, scenario: str, tuned: bool = False) -> dict:
        """The heuristic rules of this variant with the thresholds of ``heuristics`` (a validated
        ``heuristics.yaml``) for ``scenario``: ``thresholds``, or ``tuned_thresholds`` (fitted on
        the base problem's training days) for the ``*_tuned`` rows."""
        from dtlab.algos.heuristics import HeuristicRule, default_rules

        rules = default_rules()
        rules["random"] = HeuristicRule("random", "random", "nadir", p=float(heuristics.get("random_p", 0.2)))
        block = heuristics.get("tuned_thresholds" if tuned else "thresholds", {}).get(scenario, {})
        for name, thr in block.items():
            rules[name] = rules[name].with_thresholds(thr)
        return rules

    def charge_potential(self, days: Sequence, battery, options):
        """The potential of reward shaping (``shaping: value_of_charge`` of DQN and PPO): ``(table,
        keys)``, the value of the agent's state beyond its step's reward over ``days``, indexed by
        the integer observations ``keys`` and then the SOC (``table[obs[k0], ..., SOC]``), or
        ``None`` where the variant has none (the default)."""
        return None

    def lift(self, method, kind: str):
        """An implementation of ``method`` for this variant made from one of another variant
        (``kind``: ``learner`` | ``loader`` | ``builder``), or ``None`` (the default: none)."""
        return None

    #: How the ``*_tuned`` rows' rules were fitted (a report's footnote).
    tuned_note = "the base problem's tuned thresholds (fitted on its training days to maximise reward)"

    def optimum_label(self, options) -> str:
        """What the percentages of a table are a percent of (``the slew DP optimum``)."""
        return f"{self.name} DP optimum" if self.name != "base" else "DP optimum"


def problem_of(options: Any) -> Problem:
    """The :class:`Problem` of a variant's options (or name): its own module's ``PROBLEM``, else
    the problem class of the nearest variant it extends, made for it."""
    v = variants.of(options) if not isinstance(options, variants.Variant) else options
    if v.name not in _PROBLEMS:
        for name in v.lineage():
            mod = algos_module(name)
            if mod is not None and hasattr(mod, "PROBLEM"):
                p = mod.PROBLEM
                _PROBLEMS[v.name] = p if name == v.name else type(p)(v)
                break
        else:
            raise ValueError(f"the {v.name} variant has no problem module (dtlab.algos.variants.{v.name}) and extends none "
                             "that has one")
    return _PROBLEMS[v.name]


def algos_module(name: str):
    """``dtlab.algos.variants.<name>`` (imported), or ``None`` when the variant has none."""
    try:
        return importlib.import_module(f"{__name__}.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":
            raise
        return None


def import_all() -> None:
    """Import the algos module of every registered variant (so that their methods are registered)."""
    for n in variants.names():
        algos_module(n)
