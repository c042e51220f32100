"""Snapshots of a learner's stream for an exact resume: a torchrl collector's env rows and carry,
and a replay buffer's contents, as plain tensors a checkpoint holds (docs/learners.md, "Resume").

A torchrl ``Collector`` keeps, between two batches, the env's state (its world rows and reset
generator) and its *carrier*: the observation every row will act on next. Restoring both (and
torch's global generator, which exploration and minibatch draws use) makes the next batch the one
an uninterrupted run would have collected.
"""

from __future__ import annotations

import torch


def _flat(td) -> dict:
    """``{"keys": [[k, ...], ...], "values": [tensor, ...]}`` of every leaf of a TensorDict."""
    keys, values = [], []
    for k, v in td.items(include_nested=True, leaves_only=True):
        keys.append(list(k) if isinstance(k, tuple) else [k])
        values.append(v.clone())
    return {"keys": keys, "values": values}


def _check_flat(state, what: str) -> list:
    if not isinstance(state, dict) or not isinstance(state.get("keys"), list) or not isinstance(state.get("values"), list) \
            or len(state["keys"]) != len(state["values"]) or not all(isinstance(v, torch.Tensor) for v in state["values"]):
        raise ValueError(f"{what}: not a snapshot of tensors")
    return [tuple(k) if len(k) > 1 else k[0] for k in state["keys"]]


def env_world(env):
    """The :class:`dtlab.envs.world.World` under a (transformed) dtlab torchrl env."""
    while not hasattr(env, "world") and hasattr(env, "base_env"):
        env = env.base_env
    return env.world


def collector_snapshot(collector) -> dict:
    """What the next batch of ``collector`` depends on: ``world`` (:meth:`World.get_state`), the
    carrier's leaves (without the collector's own trajectory ids) and torch's generator state."""
    carrier = collector._carrier.exclude("collector")
    return {"world": env_world(collector.env).get_state(), "carrier": _flat(carrier), "torch_rng": torch.get_rng_state()}


def restore_collector(collector, snap: dict) -> None:
    """Put a freshly built ``collector`` (same env settings) where :func:`collector_snapshot` was
    taken; ``ValueError`` when the snapshot does not fit it."""
    if not isinstance(snap, dict) or not {"world", "carrier", "torch_rng"} <= set(snap):
        raise ValueError("collector snapshot: missing world, carrier or torch_rng")
    env_world(collector.env).set_state(snap["world"])
    keys = _check_flat(snap["carrier"], "collector snapshot carrier")
    carrier = collector._carrier
    have = set(carrier.keys(include_nested=True, leaves_only=True))
    for k, v in zip(keys, snap["carrier"]["values"]):
        if k in have and carrier.get(k).shape != v.shape:
            raise ValueError(f"collector snapshot: {k} has shape {tuple(v.shape)}, the env gives {tuple(carrier.get(k).shape)}")
        carrier.set(k, v.clone())
    torch.set_rng_state(snap["torch_rng"])


def replay_snapshot(rb) -> dict:
    """A replay buffer's filled rows and its writer's position (``{"n": 0}`` when empty)."""
    n = len(rb)
    if n == 0:
        return {"n": 0}
    return {"n": n, "rows": _flat(rb.storage[:n]), "writer": {k: int(v) for k, v in rb._writer.state_dict().items()}}


def restore_replay(rb, snap: dict) -> None:
    """Refill an empty replay buffer from :func:`replay_snapshot` (same rows, same next write)."""
    from tensordict import TensorDict

    n = int(snap.get("n", 0)) if isinstance(snap, dict) else -1
    if n < 0 or (n and not isinstance(snap.get("writer"), dict)):
        raise ValueError("replay snapshot: not a snapshot")
    if n == 0:
        return
    keys = _check_flat(snap["rows"], "replay snapshot rows")
    td = TensorDict({}, batch_size=[n])
    for k, v in zip(keys, snap["rows"]["values"]):
        if v.shape[:1] != (n,):
            raise ValueError(f"replay snapshot: {k} has {v.shape[0] if v.ndim else 0} rows, not {n}")
        td.set(k, v)
    rb.storage.set(torch.arange(n), td)
    rb._writer.load_state_dict(snap["writer"])
