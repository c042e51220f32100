"""dtlab: dynamic targeting of Earth-observation satellites (README, docs/).

``import dtlab`` registers the Gymnasium id :data:`GYM_ID` (``dtlab/DynamicTargeting-v0``) and
offers the env factories under the package's own name, so code that has its own ``envs`` folder
can still write ``dtlab.make_env(...)``: :func:`make_env` (torchrl), :func:`make_world` (the
world core, numpy only) and :func:`gym_make` (Gymnasium).
"""

from __future__ import annotations

GYM_ID = "dtlab/DynamicTargeting-v0"
__all__ = ["GYM_ID", "gym_make", "make_env", "make_world"]


def _register_gym() -> None:
    try:
        import gymnasium as gym
    except ImportError:  # gymnasium is a dependency; a stripped install simply has no Gymnasium id
        return
    if GYM_ID not in gym.registry:
        gym.register(id=GYM_ID, entry_point="envs.gym_adapter:DynamicTargetingGym")


_register_gym()


def gym_make(**kwargs):
    """``gymnasium.make(GYM_ID, **kwargs)`` (see :class:`envs.gym_adapter.DynamicTargetingGym`)."""
    import gymnasium as gym

    return gym.make(GYM_ID, **kwargs)


def __getattr__(name: str):
    """Lazy exports: the factories import torch / torchrl only when first used."""
    if name == "make_env":
        from envs.make import make_env

        return make_env
    if name == "make_world":
        from envs.make import make_world

        return make_world
    raise AttributeError(f"module 'dtlab' has no attribute {name!r}")
