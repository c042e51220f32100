"""The slew variant's algorithms side: its exact DP, replay, and the methods written for its state.

The agent state is ``(t, SOC, cell)`` (docs/slew.md), so the methods whose maths depends on the
state have their own form here: the DP oracle over cells (:func:`dtlab.algos.dp.solve_slew_dp`),
the heuristics choosing a cell net of a slew price (:mod:`.heuristics`), Q-learning whose state
gains the cell (:mod:`.qlearning`) and behavioural cloning of moves (:mod:`.bc`). DQN and PPO on
features need nothing of their own: they play the slew world's ``features`` and ``action_mask``
(:mod:`dtlab.algos.deep_base`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dtlab.algos.base import DayInput, Planner
from dtlab.algos.registry import register_builtin, register_learned, register_learner
from dtlab.algos.variants import Problem
from dtlab.algos.variants.slew.days import cell_classes, cell_rewards, slew_geometry
from dtlab.envs import variants


class SlewProblem(Problem):
    """The slew variant's oracle (the exact slew DP), replay and report columns."""

    tuning = "slew"

    def compute_optimum(self, day) -> int:
        from dtlab.algos.dp import slew_dp_optimum

        return slew_dp_optimum(cell_rewards(day), slew_geometry(day.variant), day.battery).optimum()

    def play_table(self, table, day, capability: str = "disk"):
        from dtlab.envs.variants.slew import play_slew_table

        b, sg = day.battery, slew_geometry(day.variant)
        if table.shape != (day.T, b.n_soc, sg.n_cells):
            raise ValueError(f"slew action table must have shape {(day.T, b.n_soc, sg.n_cells)}, got {table.shape}")
        total, mix, moved = play_slew_table(np.ascontiguousarray(table, dtype=np.int8), cell_classes(day),
                                            np.asarray(day.tables.rewards, np.int64), sg.move_target, sg.move_dist,
                                            b.start_soc, sg.center, b.capacity, b.sample_cost, b.recharge, b.min_soc,
                                            int(sg.slew.slew_cost))
        return int(total), mix, int(moved)

    def report(self, result, options, out: dict) -> dict:
        return {**out, "slew": options.as_dict(), "cells_moved": int(result.moved)}

    def charge_potential(self, days, battery, options):
        """The value of cell and charge ``(P, n_soc)`` of ``days``' slew DP
        (:func:`~dtlab.algos.variants.slew.mpc.slew_value_of_charge`), indexed by the ``cell`` observation."""
        from dtlab.algos.variants.slew.mpc import slew_value_of_charge

        return slew_value_of_charge(days, battery, options), ("cell",)

    tuned_note = "thresholds and slew price fitted on the slew training days to maximise reward"

    def heuristic_rules(self, heuristics: dict, scenario: str, tuned: bool = False) -> dict:
        """The slew forms weigh a target against the charge of pointing there: ``slew_price`` (reward
        units per percent of SOC); the tuned rows take ``slew_tuned`` (thresholds and price fitted on
        the slew training days by ``dtlab calibrate --variant slew``)."""
        from dataclasses import replace

        if tuned:
            spec = heuristics.get("slew_tuned", {}).get(scenario)
            if spec is None:
                raise ValueError(f"no tuned slew thresholds for {scenario!r} in the heuristics config "
                                 "(run `dtlab calibrate --variant slew`)")
            rules = super().heuristic_rules(heuristics, scenario, False)
            for name, r in spec.items():
                rules[name] = replace(rules[name].with_thresholds(r["thresholds"]), price=float(r["price"]))
            return rules
        price = float(heuristics.get("slew_price", 2.0))
        return {n: replace(r, price=price) for n, r in super().heuristic_rules(heuristics, scenario, False).items()}


PROBLEM = SlewProblem(variants.get("slew"))


class SlewDPPlanner(Planner):
    """The slew oracle: the exact DP over ``(t, SOC, cell)`` on the day it is given (docs/slew.md)."""

    name = "dp"
    variant = "slew"
    table_keys = ("soc_level", "cell")

    def action_table(self, day: DayInput) -> np.ndarray:
        from dtlab.algos.dp import solve_slew_dp

        return solve_slew_dp(cell_rewards(day), slew_geometry(day.variant), day.battery).action


# ----------------------------------------------------------------------------------------------
# the methods of the slew state
# ----------------------------------------------------------------------------------------------
@register_builtin("dp", "slew", kind="oracle")
def _dp(rules, options) -> Planner:
    return SlewDPPlanner()


def _heuristic(name: str):
    def build(rules, options) -> Planner:
        from dtlab.algos.variants.slew.heuristics import SlewHeuristicPlanner

        return SlewHeuristicPlanner(rules[name])

    return build


def _register_heuristics() -> None:
    from dtlab.algos.heuristics import HEURISTIC_NAMES

    for n in HEURISTIC_NAMES:
        register_builtin(n, "slew")(_heuristic(n))


_register_heuristics()


@register_learner("qlearning", variant="slew")
def _qlearning(params: dict, ctx):
    from dtlab.algos.variants.slew.qlearning import SlewSweepQLearner

    return SlewSweepQLearner(params, ctx)


@register_learned("qlearning", variant="slew")
def _load_qlearning(path: Path) -> Planner:
    from dtlab.algos.variants.slew.qlearning import SlewQTablePlanner

    return SlewQTablePlanner.load(path)


@register_learner("bc", variant="slew")
def _bc(params: dict, ctx):
    from dtlab.algos.variants.slew.bc import SlewBCLearner

    return SlewBCLearner(params, ctx)


@register_learned("bc", variant="slew")
def _load_bc(path: Path) -> Planner:
    from dtlab.algos.model_file import read_model
    from dtlab.algos.variants.slew.bc import SlewBCPlanner

    return read_model(path, ("bc",), "slew BC", SlewBCPlanner.from_blob)


@register_learner("mpc", variant="slew")
def _mpc(params: dict, ctx):
    from dtlab.algos.variants.slew.mpc import SlewMPCLearner

    return SlewMPCLearner(params, ctx)


@register_learned("mpc", variant="slew")
def _load_mpc(path: Path) -> Planner:
    from dtlab.algos.variants.slew.mpc import SlewMPCPlanner

    return SlewMPCPlanner.load(path)
