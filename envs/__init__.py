"""dtlab's world: scenes, geometry, battery, per-step tables, and the env interfaces."""

__all__ = ["make_env"]


def __getattr__(name: str):
    """Lazy exports: ``envs.make_env`` imports the torchrl env only when first used."""
    if name == "make_env":
        from envs.make import make_env

        return make_env
    raise AttributeError(f"module 'envs' has no attribute {name!r}")
