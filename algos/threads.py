"""The one place that pins torch's CPU threads.

Tiny networks and batched numba kernels gain nothing from torch's intra-op threads, and on a
shared 2-core machine two threads are often 10-20x slower than one (oversubscription), so
training, inference and the env benchmark run their torch work on the thread count given here.
"""

from __future__ import annotations

import contextlib


@contextlib.contextmanager
def torch_threads(n: int | None):
    """Run the block with ``torch.set_num_threads(n)`` (restored after); ``None`` leaves it alone."""
    if n is None:
        yield
        return
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def set_torch_threads(n: int | None) -> int | None:
    """Set torch's thread count to ``n`` (``None``: leave it); returns the previous count (or ``None``)."""
    if n is None:
        return None
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(int(n))
    return old
