"""dtlab: dynamic targeting of Earth-observation satellites (README, docs/).

``import dtlab`` registers the Gymnasium id :data:`GYM_ID` (``dtlab/DynamicTargeting-v0``) and
offers the env factories under the package's own name, so code that has its own ``envs`` folder
can still write ``dtlab.make_env(...)``: :func:`make_env` (torchrl), :func:`make_world` (the
world core, numpy only) and :func:`gym_make` (Gymnasium).
"""

from __future__ import annotations

GYM_ID = "dtlab/DynamicTargeting-v0"
__all__ = ["GYM_ID", "gym_make", "make_env", "make_world"]
SUBPACKAGES = ("envs", "algos", "configs")


def _map_checkout_subpackages() -> None:
    """Map ``dtlab.envs``, ``dtlab.algos`` and ``dtlab.configs`` onto a source checkout's folders.

    An install puts them inside ``dtlab/``; the repository keeps them at its top level
    (``envs/``, ``algos/``, ``configs/``; docs/variants.md). When ``dtlab/`` has no such folder but
    its parent has, a finder resolves exactly these three names there (nothing else: a user's own
    ``envs`` package stays theirs).
    """
    import importlib.abc
    import importlib.util
    import sys
    from pathlib import Path

    here = Path(__file__).resolve().parent
    subs = {f"{__name__}.{n}": here.parent / n for n in SUBPACKAGES
            if not (here / n).is_dir() and (here.parent / n / "__init__.py").is_file()}
    if not subs or any(getattr(f, "_dtlab_subs", None) == subs for f in sys.meta_path):
        return

    class _CheckoutFinder(importlib.abc.MetaPathFinder):
        _dtlab_subs = subs

        def find_spec(self, fullname, path=None, target=None):
            d = subs.get(fullname)
            if d is None:
                return None
            return importlib.util.spec_from_file_location(fullname, d / "__init__.py", submodule_search_locations=[str(d)])

    sys.meta_path.insert(0, _CheckoutFinder())


_map_checkout_subpackages()


def _register_gym() -> None:
    try:
        import gymnasium as gym
    except ImportError:  # gymnasium is a dependency; a stripped install simply has no Gymnasium id
        return
    if GYM_ID not in gym.registry:
        gym.register(id=GYM_ID, entry_point="dtlab.envs.gym_adapter:DynamicTargetingGym")


_register_gym()


def gym_make(**kwargs):
    """``gymnasium.make(GYM_ID, **kwargs)`` (see :class:`dtlab.envs.gym_adapter.DynamicTargetingGym`)."""
    import gymnasium as gym

    return gym.make(GYM_ID, **kwargs)


def __getattr__(name: str):
    """Lazy exports: the factories import torch / torchrl only when first used."""
    if name == "make_env":
        from dtlab.envs.make import make_env

        return make_env
    if name == "make_world":
        from dtlab.envs.make import make_world

        return make_world
    raise AttributeError(f"module 'dtlab' has no attribute {name!r}")
