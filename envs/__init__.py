"""dtlab's world: scenes, geometry, battery, per-step tables, and the env interfaces."""

import os as _os

__all__ = ["make_env"]

if "NUMBA_THREADING_LAYER" not in _os.environ:
    # numba's default OpenMP layer shares torch's OpenMP runtime: its first parallel kernel resets
    # torch's thread count to the core count and leaves spinning workers behind, which makes small
    # torch calls 100-1000x slower on a busy 2-core machine (docs/env.md). Its own workqueue layer
    # touches neither. Set NUMBA_THREADING_LAYER to choose another. The variable is set too:
    # numba re-reads its whole config from the environment whenever a NUMBA_* variable changes.
    import numba as _numba

    _os.environ["NUMBA_THREADING_LAYER"] = "workqueue"
    _numba.config.THREADING_LAYER = "workqueue"


def __getattr__(name: str):
    """Lazy exports: ``dtlab.envs.make_env`` imports the torchrl env only when first used."""
    if name == "make_env":
        from dtlab.envs.make import make_env

        return make_env
    raise AttributeError(f"module 'envs' has no attribute {name!r}")
