"""``make_world`` and ``make_env``: one factory for every variant's world and its torchrl env.

``make_world`` needs only numpy and numba (the Gymnasium and PettingZoo adapters build their
worlds here); ``make_env`` wraps the world in the torchrl adapter, imported only when called.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtlab.envs.battery import Battery
from dtlab.envs.pool import build_pool, resolve_days

VARIANTS = ("base", "slew", "constellation")
#: options that only one variant takes: option -> variant
VARIANT_OPTIONS = {
    "cell": "slew", "rate": "slew", "cost": "slew",
    "n_satellites": "constellation", "lags": "constellation", "offsets": "constellation",
    "revisit_value": "constellation", "crosslink": "constellation",
}


def check_variant_options(variant: str, options: dict) -> None:
    """Refuse an unknown variant, an unknown option, or an option of another variant (one-line ValueError)."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown variant {variant!r}; expected one of {VARIANTS}")
    for key in options:
        owner = VARIANT_OPTIONS.get(key)
        if owner is None:
            raise ValueError(f"unknown option {key!r}; variant options are {sorted(VARIANT_OPTIONS)}")
        if owner != variant:
            raise ValueError(f"option {key!r} belongs to the {owner!r} variant, not to variant={variant!r}")


def make_world(
    scenario: str = "cloud",
    batch_size=None,
    *,
    variant: str = "base",
    mode: str = "train",
    split: str | None = None,
    quick: bool = False,
    days: Sequence | None = None,
    horizon: int | str | None = "auto",
    start_soc=None,
    observations: Sequence[str] | None = None,
    capability: str = "disk",
    battery: Battery | None = None,
    seed: int | None = None,
    check_actions: bool = True,
    cache_dir=None,
    **options,
):
    """Build the :class:`~dtlab.envs.world.World` of ``variant`` over a scene pool (see :func:`make_env`)."""
    check_variant_options(variant, options)
    pool_days, geometry = resolve_days(scenario, days, split, mode, quick, cache_dir)
    pool = build_pool(pool_days, capability, geometry)
    kw = dict(mode=mode, horizon=horizon, start_soc=start_soc, battery=battery, seed=seed, observations=observations,
              check_actions=check_actions)
    if variant == "base":
        from dtlab.envs.world import BaseWorld

        return BaseWorld(pool, batch_size, **kw)
    if variant == "slew":
        from dtlab.envs.slew import Slew, SlewWorld

        return SlewWorld(pool, batch_size, slew=Slew(**options), **kw)
    from dtlab.envs.constellation import Constellation, ConstellationWorld

    return ConstellationWorld(pool, batch_size, constellation=Constellation(**options), **kw)


def make_env(
    scenario: str = "cloud",
    batch_size=None,
    device="cpu",
    *,
    variant: str = "base",
    seed: int | None = None,
    reward_scale: float = 1.0,
    shared_reward: bool = True,
    **kw,
):
    """Build the batched torchrl env of one variant (``EnvBase``, ``batch_size=[B]``).

    Args:
        scenario: ``"cloud"`` or ``"storm"`` (which benchmark; also checked against given scenes).
        batch_size: ``B`` passes stepped together. Train mode: any ``B >= 1`` (default 1). Eval
            mode: ``B`` must equal the number of days ``D`` (default ``D``): row ``i`` plays day
            ``i`` once, whole, from the battery's start SOC. ``()`` gives an unbatched env (one
            pass, ``batch_size=[]``, every tensor without the leading ``B``: the shape of
            torchrl's tutorials and ``GymEnv``).
        device: torch device of every output tensor (the world steps on the CPU).
        variant: ``"base"`` (the paper), ``"slew"`` (a pointing cell that costs charge to move;
            options ``cell``, ``rate``, ``cost``) or ``"constellation"`` (N satellites sharing
            targets; options ``n_satellites``, ``lags``, ``offsets``, ``revisit_value``,
            ``crosslink``; a multi-agent env). See docs/env.md.
        mode: ``"train"`` (random windows of ``horizon`` steps from random days, optional random
            start SOC) or ``"eval"`` (whole days, each day of the pool exactly once).
        split: benchmark split ``train`` | ``val`` | ``test`` (default ``train`` in train mode,
            ``test`` in eval mode); ignored when ``days`` is given.
        quick: use the small quick benchmark (fast; for tests and smoke runs).
        days: explicit pool instead of the benchmark: Scenes, SceneTables, (Scene, SceneTables)
            pairs or benchmark Days.
        horizon: train-mode window length in steps; ``"auto"`` (default) = 1000 or the shortest
            day if shorter; ``None`` = whole days; an explicit int longer than a day is an error.
        start_soc: train-mode start SOC: ``None`` (battery start, 100), an int, ``"random"``
            (uniform 0..capacity) or an inclusive ``(lo, hi)`` range.
        observations: which observation keys to produce (default: the variant's defaults).
        capability: ``disk`` | ``lateral`` | ``nadir``: what a sample can reach (base variant).
        battery: battery rule (default :class:`Battery()`).
        seed: seed of the world's reset generator (default: drawn from torch's global RNG).
        check_actions: validate actions at every step.
        cache_dir: benchmark cache folder (default ``$DTLAB_CACHE`` or ``~/.cache/dtlab``).
        reward_scale: rewards are multiplied by this (default 1 keeps the class rewards).
        shared_reward: constellation only: every agent gets the team reward (default) or its own.
    """
    unbatched = batch_size is not None and not isinstance(batch_size, (int, np.integer)) and len(batch_size) == 0
    world = make_world(scenario, 1 if unbatched else batch_size, variant=variant, seed=seed, **kw)
    if unbatched and variant == "constellation":
        raise ValueError("batch_size=() (an unbatched env) is for single-satellite variants; the constellation env "
                         "is batched: batch_size=B")
    if variant == "constellation":
        from dtlab.envs.multiagent_env import ConstellationEnv

        return ConstellationEnv(world, device=device, seed=seed, scenario=scenario, reward_scale=reward_scale,
                                shared_reward=shared_reward)
    if shared_reward is not True:
        raise ValueError("option 'shared_reward' belongs to the 'constellation' variant")
    from dtlab.envs.targeting_env import DynamicTargetingEnv

    return DynamicTargetingEnv(world, device=device, seed=seed, scenario=scenario, reward_scale=reward_scale,
                               unbatched=unbatched)
