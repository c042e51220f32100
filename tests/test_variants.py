"""The variant contract (docs/variants.md): the registry, options that make their own CLI flags and
errors, a variant added from outside the package in a few lines, and no variant checks outside
the variants' own modules."""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from dtlab.algos.base import DayInput
from dtlab.algos.evaluate import day_optimum, evaluate_days
from dtlab.algos.registry import builtin_planner, get_method
from dtlab.algos.trainer import fit
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.synthetic import generate_scene
from dtlab.envs.tables import compute_tables
from dtlab.envs.timeline import Timeline
from dtlab.envs.variants.base import BaseVariant

REPO = Path(__file__).resolve().parents[1]


def test_registry_and_options():
    assert variants.names()[:4] == ["base", "slew", "constellation", "eclipse"]
    assert "constellation+eclipse" in variants.composable()
    with pytest.raises(ValueError, match="unknown variant 'nope'"):
        variants.get("nope")
    s = variants.options("slew", rate=2)
    assert (s.cell, s.rate, s.slew_cost) == (9, 2, 1) and s.as_dict() == {"cell": 9, "rate": 2, "slew_cost": 1}
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'cost' \(options of the slew variant: cell, rate, "
                                        r"slew_cost\)"):
        variants.options("slew", cost=1)
    with pytest.raises(ValueError, match="slew option cell must be an odd integer >= 1, got 8"):
        variants.options("slew", cell=8)
    with pytest.raises(ValueError, match="belongs to the 'eclipse' variant"):
        variants.options("base", orbit_steps=100)
    with pytest.raises(ValueError, match="variant: unknown option 'rates'"):
        variants.from_section({"name": "slew", "rates": 2}, "cfg.yaml: variant")


def test_cli_flags_come_from_the_dataclasses():
    parser = argparse.ArgumentParser()
    variants.add_arguments(parser)
    flags = {a for act in parser._actions for a in act.option_strings}
    for name in variants.names():
        for opt_name, opt, _ in variants.get(name).Options.option_fields():
            want = opt.flag or ("--no-" if opt.kind == "bool" else "--") + opt_name.replace("_", "-")
            assert want in flags, (name, want)
    args = parser.parse_args(["--variant", "eclipse", "--eclipse-fraction", "0.2", "--orbit-steps", "300"])
    assert variants.from_arguments(args) == variants.options("eclipse", eclipse_fraction=0.2, orbit_steps=300)
    with pytest.raises(ValueError, match="--slew-rate is an option of another variant"):
        variants.from_arguments(parser.parse_args(["--variant", "eclipse", "--slew-rate", "2"]))
    with pytest.raises(SystemExit):
        parser.parse_args(["--eclipse-fraction", "1.5"])


# ---------------------------------------------------------------- a variant added from outside, in one class
@dataclass(frozen=True)
class SometimesOptions(variants.VariantOptions):
    """The battery charges only every k-th step."""

    variant = "sometimes"
    every: int = variants.option(2, "int", "charge every k-th step", low=1)


class SometimesVariant(BaseVariant):
    name = "sometimes"
    Options = SometimesOptions
    summary = "the battery charges only every k-th step"
    extends = "base"

    def timeline(self, tables, battery, options, lag=0):
        t = np.arange(tables.T)
        recharge = np.where((t + lag) % options.every == 0, battery.recharge, 0).astype(np.int64)
        return Timeline(recharge, np.zeros(tables.T, np.int64), 1, np.zeros((tables.T, 0), np.float32), (), False)


@pytest.fixture
def sometimes():
    v = variants.register(SometimesVariant())
    yield v
    variants._REGISTRY.pop("sometimes", None)


def test_a_variant_added_in_one_class_plays_every_base_method(sometimes, tmp_path):
    b = Battery()
    opts = variants.options("sometimes", every=3)
    days = [DayInput(compute_tables(s), b, i, s, s.name, opts) for i, s in
            enumerate(generate_scene("storm", 1500, 201, k) for k in (1, 2))]
    assert "sometimes" in get_method("qlearning").variants() and "sometimes" in get_method("dqn_features").variants()
    opt = [day_optimum(d) for d in days]
    base = [day_optimum(DayInput(d.tables, b, 0, None, d.name)) for d in days]
    assert all(o < bo for o, bo in zip(opt, base))  # charging a third as often costs reward
    assert [r.total_reward for r in evaluate_days(builtin_planner("dp", opts), days, b, variant=opts)] == opt
    planners = [builtin_planner(n, opts) for n in ("greedy_radar", "greedy_window", "random")]
    planners.append(fit("qlearning", {"params": {"alpha": 0.02}}, days[:1], [], tmp_path / "q", b, variant=opts)[0])
    for p in planners:
        exact = evaluate_days(p, days, b, variant=opts)
        assert all(r.total_reward <= o for r, o in zip(exact, opt)), p.name
        assert [r.total_reward for r in evaluate_days(p, days, b, variant=opts, path="rollout")] == \
            [r.total_reward for r in exact], p.name
    from torchrl.envs.utils import check_env_specs

    from dtlab.envs.make import make_env

    env = make_env("storm", batch_size=4, variant="sometimes", every=3, days=[d.scene for d in days], horizon=100)
    check_env_specs(env)


# ---------------------------------------------------------------- nothing outside a variant's module asks which it is
NAMED_CHECK = re.compile(
    r"""variant\w*\s*(==|!=)\s*["']|["'](base|slew|constellation|eclipse)["']\s*(==|!=|in\s)|variant\s+is\s+(not\s+)?None"""
    r"""|isinstance\([^)]*(Base|Slew|Constellation|Eclipse)(Options|World)|\.variant\s+in\s*\(""")


def test_no_variant_checks_outside_the_variants_modules():
    found = []
    for folder in ("envs", "algos", "dtlab", "examples", "benchmarks"):
        for path in (REPO / folder).rglob("*.py"):
            rel = path.relative_to(REPO).as_posix()
            if rel.startswith(("envs/variants/", "algos/variants/")):
                continue
            for n, line in enumerate(path.read_text().splitlines(), 1):
                if NAMED_CHECK.search(line.split("#", 1)[0]):
                    found.append(f"{rel}:{n}: {line.strip()}")
    assert not found, "variant checks outside the variants' modules:\n" + "\n".join(found)
