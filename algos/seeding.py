"""The one place that makes a training run deterministic: seeds and threads (docs/learners.md, Seeds).

:func:`deterministic_run` seeds every global random source (Python's ``random``, numpy's legacy
global generator, torch's CPU generator, numba's per-thread generator) from one integer, pins
torch's and numba's thread counts, and turns on ``torch.use_deterministic_algorithms`` (on CPU it
costs nothing measurable for these networks); everything is restored when the block ends.
Learners still draw their own generators from ``ctx.seed`` (``numpy.random.default_rng([seed,
...])``, ``torch.Generator().manual_seed(...)``), so what a run draws does not depend on what ran
before it in the same process.
"""

from __future__ import annotations

import contextlib
import random

import numba as nb
import numpy as np


@nb.njit(cache=True)
def _seed_numba(seed: int) -> None:  # numba keeps its own generator state, separate from numpy's
    np.random.seed(seed)


@contextlib.contextmanager
def deterministic_run(seed: int, threads: int | None = 1, numba_threads: int | None = None):
    """Run the block with every global random source seeded from ``seed`` and threads pinned.

    Args:
        seed: integer >= 0 (any size; numpy's and numba's legacy seeds take it modulo 2**32).
        threads: torch intra-op threads in the block (``None``: leave torch's setting). One thread
            is both the fastest for the project's small networks on a shared CPU and the one whose
            float sums are ordered the same on every run.
        numba_threads: numba's threads in the block (``None``: leave numba's setting; the
            ``prange`` kernels write disjoint outputs, so their results do not depend on it).
    """
    import torch

    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    py_state, np_state, torch_state = random.getstate(), np.random.get_state(), torch.get_rng_state()
    old_threads, old_det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    old_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    old_nb = nb.get_num_threads()
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    _seed_numba(seed % 2**32)
    if threads is not None:
        torch.set_num_threads(int(threads))
    if numba_threads is not None:
        nb.set_num_threads(min(int(numba_threads), nb.config.NUMBA_NUM_THREADS))
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(old_det, warn_only=old_warn)
        torch.set_num_threads(old_threads)
        nb.set_num_threads(old_nb)
        random.setstate(py_state)
        np.random.set_state(np_state)
        torch.set_rng_state(torch_state)
