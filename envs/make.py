"""``make_world`` and ``make_env``: one factory for every variant's world and its torchrl env.

``make_world`` needs only numpy and numba (the Gymnasium and PettingZoo adapters build their
worlds here); ``make_env`` wraps the world in the torchrl adapter, imported only when called.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.pool import build_pool, resolve_days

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
    """Build the :class:`~dtlab.envs.world.World` of ``variant`` over a scene pool (see :func:`make_env`).

    ``variant`` is a variant's name (its ``options`` as keyword arguments) or its options object
    (:mod:`dtlab.envs.variants`); an unknown option is a ``TypeError`` naming the variant's options.
    """
    v, opts = resolve_variant(variant, options)
    pool_days, geometry = resolve_days(scenario, days, split, mode, quick, cache_dir)
    pool = build_pool(pool_days, capability, geometry)
    opts.check_battery(battery or Battery())
    return v.make_world(pool, batch_size, opts, mode=mode, horizon=horizon, start_soc=start_soc, battery=battery, seed=seed,
                        observations=observations, check_actions=check_actions)


def resolve_variant(variant, options: dict):
    """``(Variant, options)`` from a variant name and keyword options, or an options object."""
    if isinstance(variant, variants.VariantOptions):
        if options:
            raise variants.OptionError(f"got an unexpected keyword argument {next(iter(options))!r}: the variant's options "
                                       "are already given as an options object")
        return variants.of(variant), variant
    v = variants.get(variant)
    return v, v.Options.from_mapping(options)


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
        variant: a variant's name with its options as keyword arguments, or its options object
            (:mod:`dtlab.envs.variants`, docs/variants.md): ``"base"`` (the paper), ``"slew"`` (a
            pointing cell that costs charge to move; options ``cell``, ``rate``, ``slew_cost``),
            ``"constellation"`` (N satellites sharing targets; options ``n_satellites``, ``lags``,
            ``offsets``, ``revisit_value``, ``crosslink``; a multi-agent env), ``"eclipse"`` (no
            charging in Earth's shadow; options ``eclipse_fraction``, ``orbit_steps``,
            ``eclipse_phase``, ``eclipse_recharge``). See docs/env.md.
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
    v, opts = resolve_variant(variant, {k: kw.pop(k) for k in list(kw) if k not in _WORLD_KEYS})
    world = make_world(scenario, 1 if unbatched else batch_size, variant=opts, seed=seed, **kw)
    if world.multi_agent:
        if unbatched:
            raise ValueError(f"batch_size=() (an unbatched env) is for single-satellite variants; the {v.name} env is "
                             "batched: batch_size=B")
        from dtlab.envs.multiagent_env import ConstellationEnv

        return ConstellationEnv(world, device=device, seed=seed, scenario=scenario, reward_scale=reward_scale,
                                shared_reward=shared_reward)
    if shared_reward is not True:
        raise variants.OptionError("got an unexpected keyword argument 'shared_reward': it is for multi-agent variants "
                                   f"(constellation), not {v.name}")
    from dtlab.envs.targeting_env import DynamicTargetingEnv

    return DynamicTargetingEnv(world, device=device, seed=seed, scenario=scenario, reward_scale=reward_scale,
                               unbatched=unbatched)


#: keyword arguments of :func:`make_world` that are not variant options
_WORLD_KEYS = ("mode", "split", "quick", "days", "horizon", "start_soc", "observations", "capability", "battery",
               "check_actions", "cache_dir")
