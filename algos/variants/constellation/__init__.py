"""The constellation variant's algorithms side: oracle bounds, the methods of a formation, and lifts.

The joint DP is exponential in the number of satellites, so the oracle gives bounds
(:mod:`.bounds`): the upper bound is the variant's "optimum" in every percentage, the lower bound
is reported beside it. Its own methods are the oracle's best joint plan (``dp``), the coordinated
heuristics (``greedy_*_coord``: they skip what another satellite took), every satellite's MPC
on what the others left (:mod:`.mpc`) and IPPO / MAPPO (:mod:`.mappo`). Every single-satellite
method of the base problem is *lifted*: each satellite flies it on its own track
(:class:`~dtlab.algos.variants.constellation.planners.IndependentPlanner`), trained, where it
learns, in the base problem (docs/constellation.md).
"""

from __future__ import annotations

import copy
from pathlib import Path

from dtlab.algos.base import Learner, Planner, TrainContext
from dtlab.algos.heuristics import HEURISTIC_NAMES
from dtlab.algos.registry import register_builtin, register_learned, register_learner
from dtlab.algos.variants import Problem
from dtlab.envs import variants

#: coordinated heuristics of the constellation variant (they skip what another satellite took)
COORDINATED = tuple(f"{n}_coord" for n in HEURISTIC_NAMES if n != "random")


class ConstellationProblem(Problem):
    """The constellation's bounds and report columns; it lifts single-satellite methods."""

    def compute_optimum(self, day) -> float:
        from dtlab.algos.variants.constellation.planners import day_bounds

        return day_bounds(day).upper

    def lower_bound(self, day) -> float:
        seeded = self._seeded(day, "lower_bound")
        if seeded is not None:
            return seeded
        from dtlab.algos.variants.constellation.planners import day_bounds

        return day_bounds(day).lower

    def lagrangian_bound(self, day, iterations: int, out: dict) -> dict:
        """``out`` (:meth:`report`) with the Lagrangian upper bounds of the day (docs/constellation.md):
        the per-step prices (:mod:`.lagrangian`: ``lagrangian_bound``, ``lagrangian_iterations``,
        ``lagrangian_seconds``) and the priced run ownership on tracks of three or more satellites
        (:func:`.pair_bound.owner_team_bound`: ``owner_bound``, ``owner_seconds``); the upper bound,
        its percent and the gap from the least of them and the oracle's."""
        import time

        from dtlab.algos.variants.constellation.bounds import single_optima
        from dtlab.algos.variants.constellation.lagrangian import lagrangian_bound
        from dtlab.algos.variants.constellation.pair_bound import owner_team_bound
        from dtlab.algos.variants.constellation.planners import formation_of

        t0 = time.perf_counter()
        df = formation_of(day)
        res = lagrangian_bound(df, day.battery, self.lower_bound(day), iterations=iterations)
        t1 = time.perf_counter()
        owner = owner_team_bound(df, day.battery, single_optima(df, day.battery), self.lower_bound(day), iterations)[0]
        up, low = min(float(out["upper_bound"]), res.bound, owner), float(out["lower_bound"])
        return {**out, "lagrangian_bound": round(res.bound, 3), "lagrangian_iterations": res.iterations,
                "lagrangian_seconds": round(t1 - t0, 3), "owner_bound": round(owner, 3),
                "owner_seconds": round(time.perf_counter() - t1, 3), "upper_bound": up,
                "percent_of_upper": round(100.0 * out["total_reward"] / up, 4) if up else 100.0,
                "gap_percent": _gap(up, low)}

    def optimum_label(self, options) -> str:
        return "upper bound"

    def report(self, result, options, out: dict) -> dict:
        """The bounds instead of one optimum; ``steps`` of the episode (``T + max lag``) and
        ``agent_steps`` summed over the satellites."""
        low = result.lower_bound
        out = {k: v for k, v in out.items() if k not in ("dp_optimum", "percent_of_optimum")}
        return {**out, "constellation": options.as_dict(), "agent_steps": out["steps"],
                "steps": out["steps"] // options.n_satellites, "upper_bound": result.dp_optimum, "lower_bound": low,
                "percent_of_upper": round(result.percent_of_optimum, 4),
                "percent_of_lower": round(100.0 * result.total_reward / low, 4) if low else 100.0,
                "gap_percent": _gap(result.dp_optimum, low)}

    def lift(self, method, kind: str):
        """A single-satellite method flown by every satellite on its own track (module docstring),
        in the single-satellite variant each satellite flies (the base problem, or the profile of a
        composed variant: :meth:`dtlab.envs.variants.Variant.satellite_options`)."""
        from dtlab.algos.registry import _find

        table = {"learner": method.learners, "loader": method.loaders, "builder": method.builders}[kind]
        if _find(method, table, variants.get("base").Options(), kind) is None:
            return None
        from dtlab.algos.variants.constellation.planners import IndependentPlanner

        def single(options):
            return variants.of(options).satellite_options(options, 0)

        if kind == "builder":
            return lambda rules, options: IndependentPlanner(_find(method, table, single(options), kind)(rules, single(options)),
                                                             method.name)
        if kind == "loader":
            return lambda path: IndependentPlanner(_find(method, table, variants.get("base").Options(), kind)(path),
                                                   method.name)
        return lambda params, ctx: LiftedLearner(_find(method, table, single(ctx.variant), kind)(params, _single(ctx)),
                                                 method.name)


def _gap(upper: float, lower: float) -> float:
    """``(upper - lower) / upper`` in percent (0 for an empty day)."""
    return round(100.0 * (upper - lower) / upper, 4) if upper else 0.0


PROBLEM = ConstellationProblem(variants.get("constellation"))


def _single(ctx: TrainContext) -> TrainContext:
    """The context of a lifted learner: the days of the single-satellite variant its satellites fly."""
    c = copy.copy(ctx)
    c.variant = variants.of(ctx.variant).satellite_options(ctx.variant, 0)
    return c


class LiftedLearner(Learner):
    """A base learner trained in the base problem whose planners every satellite flies (module docstring).

    Everything but the planner is the base learner's; its planners (and the model file read back)
    are wrapped in :class:`~dtlab.algos.variants.constellation.planners.IndependentPlanner`, so the
    trainer selects on the constellation's validation days.
    """

    def __init__(self, base: Learner, name: str):
        self.base = base
        self.name = name
        self.model_suffix = base.model_suffix
        self.total_batches = base.total_batches

    @property
    def planner_name(self) -> str:
        return self.base.planner_name

    def batches(self):
        return self.base.batches()

    def update(self, batch):
        return self.base.update(batch)

    def frames(self, batch) -> int:
        return self.base.frames(batch)

    def planner(self) -> Planner:
        from dtlab.algos.variants.constellation.planners import IndependentPlanner

        p = self.base.planner()
        out = IndependentPlanner(p, self.name)
        out.save = p.save
        return out

    def state_dict(self) -> dict:
        return self.base.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.base.load_state_dict(state)

    def load_planner(self, path: Path, variant=None) -> Planner | None:
        from dtlab.algos.variants.constellation.planners import IndependentPlanner

        p = self.base.load_planner(path)
        return None if p is None else IndependentPlanner(p, self.name)

    def summary(self) -> dict:
        return self.base.summary()

    def close(self) -> None:
        self.base.close()


# ----------------------------------------------------------------------------------------------
# the methods of a formation
# ----------------------------------------------------------------------------------------------
@register_builtin("dp", "constellation", kind="oracle")
def _dp(rules, options) -> Planner:
    from dtlab.algos.variants.constellation.planners import SequentialDPPlanner

    return SequentialDPPlanner()


def _coordinated(name: str):
    def build(rules, options) -> Planner:
        from dtlab.algos.variants.constellation.planners import CoordinatedHeuristicPlanner

        return CoordinatedHeuristicPlanner(rules[name.removesuffix("_coord")], name)

    return build


for _n in COORDINATED:
    register_builtin(_n, "constellation", display=f"{_n.removesuffix('_coord').replace('_', ' ').title()} (coordinated)")(
        _coordinated(_n))


class TeamMPCLearner(LiftedLearner):
    """The base problem's MPC fitted on each satellite's single-satellite days (its terminal value
    and horizon), flown as every satellite's MPC on what the others left
    (:class:`~dtlab.algos.variants.constellation.mpc.TeamMPCPlanner`)."""

    def planner(self) -> Planner:
        from dtlab.algos.variants.constellation.mpc import TeamMPCPlanner

        return TeamMPCPlanner(self.base.planner())

    def load_planner(self, path: Path, variant=None) -> Planner | None:
        return _load_mpc(path)


@register_learner("mpc", variant="constellation")
def _mpc(params: dict, ctx: TrainContext) -> Learner:
    from dtlab.algos.mpc import MPCLearner

    return TeamMPCLearner(MPCLearner(params, _single(ctx)), "mpc")


@register_learned("mpc", variant="constellation")
def _load_mpc(path: Path) -> Planner:
    from dtlab.algos.mpc import MPCPlanner
    from dtlab.algos.variants.constellation.mpc import TeamMPCPlanner

    return TeamMPCPlanner(MPCPlanner.load(path))
