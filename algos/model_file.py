"""Files of torch tensors and plain values: the torch planners' model files (BC, DQN, PPO,
IPPO/MAPPO) and the trainer's checkpoints. Both are read with ``torch.load(weights_only=True)``,
so a file can hold tensors, numbers, strings, lists and dicts but never code; a file that is not a
regular file or is over the size cap (docs/files.md) is refused before it is opened."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Callable, TypeVar

import numpy as np
import torch

from dtlab.envs.files import atomic_write_bytes, check_regular_file

P = TypeVar("P")
_NDARRAY = "__ndarray__"  # a numpy array, stored as a tensor under this one key


def write_model(blob: dict, path: str | Path) -> None:
    """Write ``blob`` (tensors, numbers, strings, lists, dicts; key ``method`` names the method) to ``path``."""
    buf = io.BytesIO()
    torch.save(blob, buf)
    atomic_write_bytes(path, buf.getvalue())


def _encode(obj: Any) -> Any:
    """``obj`` with numpy arrays as tagged tensors and numpy scalars as Python numbers."""
    if isinstance(obj, np.ndarray):
        return {_NDARRAY: torch.from_numpy(np.array(obj, copy=True))}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _encode(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_encode(v) for v in obj)
    return obj


def _decode(obj: Any) -> Any:
    if isinstance(obj, dict):
        if len(obj) == 1 and _NDARRAY in obj:
            return obj[_NDARRAY].numpy()
        return {k: _decode(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_decode(v) for v in obj)
    return obj


def write_checkpoint(blob: dict, path: str | Path) -> None:
    """Write a resumable state (tensors, numpy arrays, numbers, strings, lists, dicts) atomically."""
    buf = io.BytesIO()
    torch.save(_encode(blob), buf)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | Path) -> dict:
    """Read a file written by :func:`write_checkpoint`; ``ValueError`` naming the file when it is
    damaged or holds anything but data (nothing in it is executed)."""
    check_regular_file(path, "checkpoint")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict):
            raise ValueError(f"a {type(blob).__name__}, not a dict")
        return _decode(blob)
    except Exception as exc:  # noqa: BLE001 - one clear line for any unreadable file
        raise ValueError(f"{path}: not a readable checkpoint ({type(exc).__name__}: {exc})") from None


def read_model(path: str | Path, methods: tuple[str, ...], kind: str, build: Callable[[dict], P]) -> P:
    """Read a file written by :func:`write_model` whose ``method`` is one of ``methods`` and build the planner.

    Any problem (unreadable file, other method, missing key, shape mismatch in ``build``) becomes a
    one-line ``ValueError`` naming the file and ``kind`` (e.g. ``"BC"``).
    """
    path = check_regular_file(path, f"{kind} model")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or blob.get("method") not in methods:
            raise ValueError(f"method {blob.get('method') if isinstance(blob, dict) else None!r}")
        return build(blob)
    except Exception as exc:  # noqa: BLE001 - one clear line for any unreadable file
        raise ValueError(f"{path}: not a {kind} model file ({type(exc).__name__}: {exc})") from None
