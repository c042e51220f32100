"""Model files of the torch-based planners (BC, DQN, PPO): one dict saved with ``torch.save``."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Callable, TypeVar

import torch

P = TypeVar("P")


def write_model(blob: dict, path: str | Path) -> None:
    """Write ``blob`` (tensors, numbers, strings, lists, dicts; key ``method`` names the method) to ``path``."""
    buf = io.BytesIO()
    torch.save(blob, buf)
    Path(path).write_bytes(buf.getvalue())


def read_model(path: str | Path, methods: tuple[str, ...], kind: str, build: Callable[[dict], P]) -> P:
    """Read a file written by :func:`write_model` whose ``method`` is one of ``methods`` and build the planner.

    Any problem (unreadable file, other method, missing key, shape mismatch in ``build``) becomes a
    one-line ``ValueError`` naming the file and ``kind`` (e.g. ``"BC"``).
    """
    path = Path(path)
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
        if not isinstance(blob, dict) or blob.get("method") not in methods:
            raise ValueError(f"method {blob.get('method') if isinstance(blob, dict) else None!r}")
        return build(blob)
    except Exception as exc:  # noqa: BLE001 - one clear line for any unreadable file
        raise ValueError(f"{path}: not a {kind} model file ({type(exc).__name__}: {exc})") from None
