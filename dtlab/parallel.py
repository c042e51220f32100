"""Run independent jobs (training runs of several seeds, sweep cells) on a backend.

``serial`` runs them in this process; ``local`` on a pool of processes forked from a forkserver
(one torch and one numba thread each; they end when the run is killed); ``ray`` as Ray tasks (``pip install dtlab[ray]``), on a Ray instance started
here or on a cluster (``address``). A job is ``fn(*args)`` with a module-level ``fn`` and
picklable arguments; its result comes back in completion order as ``(index, Outcome)``. A job that
raises becomes a failed :class:`Outcome` carrying the error: it never stops the others.
See docs/sweeps.md.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

BACKENDS = ("local", "ray", "serial")


@dataclass
class Outcome:
    """What one job gave: ``value`` (when ``ok``) or ``error`` (one line) and its traceback."""

    ok: bool
    value: Any = None
    error: str = ""
    traceback: str = ""
    seconds: float = 0.0


def _die_with_parent(exit_if_orphan: bool = True) -> None:
    """Pool initializer: on Linux, ask the kernel to end this worker when the process that started
    it dies (killed, or stopped by a signal without cleanup), so no worker keeps training for a run
    that is gone."""
    import ctypes
    import signal
    import sys

    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except OSError:
            pass
        if exit_if_orphan and os.getppid() == 1:  # the parent died before the request took effect
            os._exit(1)


def _limit_threads() -> None:
    """A worker's torch and numba run on one thread each (workers share the machine's cores)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import numba
    import torch

    torch.set_num_threads(1)
    numba.set_num_threads(1)


def call(fn: Callable, args: tuple, limit_threads: bool = True) -> Outcome:
    """``fn(*args)`` as an :class:`Outcome` (exceptions captured, never raised; Ctrl-C is)."""
    if limit_threads:
        _limit_threads()
    t0 = time.perf_counter()
    try:
        value = fn(*args)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:  # noqa: BLE001 - a job's failure is data for the caller
        msg = str(exc).splitlines()[0] if str(exc) else ""
        return Outcome(False, error=f"{type(exc).__name__}: {msg}".rstrip(": "), traceback=traceback.format_exc(),
                       seconds=time.perf_counter() - t0)
    return Outcome(True, value, seconds=time.perf_counter() - t0)


def default_workers() -> int:
    """Worker processes by default: the cores this process may use (at most 8)."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        n = os.cpu_count() or 1
    return max(1, min(8, n))


def run_jobs(fn: Callable, jobs: Sequence[tuple], backend: str = "local", workers: int | None = None,
             address: str | None = None) -> Iterator[tuple[int, Outcome]]:
    """Run ``fn(*job)`` for every job; yields ``(index, Outcome)`` as jobs finish.

    ``workers``: processes (``local``) or concurrent Ray tasks (``ray``); default
    :func:`default_workers`. ``local`` with one worker, or one job, runs in this process (no pool
    to start). ``address``: a Ray cluster (``ray://host:10001`` or ``auto``); ``None`` starts Ray
    on this machine with ``workers`` CPUs.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {list(BACKENDS)}")
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if address is not None and backend != "ray":
        raise ValueError("--address needs --backend ray")
    if backend == "ray":
        yield from _run_ray(fn, jobs, workers, address)
    elif backend == "serial" or workers == 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            yield i, call(fn, tuple(job), limit_threads=False)
    else:
        yield from _run_local(fn, jobs, workers)


def _run_local(fn: Callable, jobs: Sequence[tuple], workers: int) -> Iterator[tuple[int, Outcome]]:
    # forkserver, not fork: a forked child of a process that already ran torch/OpenMP threads can
    # hang; the server imports torch and dtlab once (before any thread starts), so each worker
    # starts in milliseconds instead of the seconds a spawned one spends importing them
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["dtlab._pool_server", "torch", "numba", "torchrl", "dtlab.cells", "dtlab.sweep", "dtlab.reproduce",
                                "dtlab.algos.trainer"])
    pool = ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx, initializer=_die_with_parent)
    try:
        pending = {pool.submit(call, fn, tuple(job)): i for i, job in enumerate(jobs)}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                i = pending.pop(fut)
                try:
                    out = fut.result()
                except Exception as exc:  # the worker process died (killed, out of memory)
                    out = Outcome(False, error=f"worker died: {type(exc).__name__}: {exc}")
                yield i, out
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def ray_module():
    """``ray``, or ``ValueError`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install 'dtlab[ray]'") from None
    return ray


def _run_ray(fn: Callable, jobs: Sequence[tuple], workers: int, address: str | None) -> Iterator[tuple[int, Outcome]]:
    ray = ray_module()
    started = False
    if not ray.is_initialized():
        kw = {"address": address} if address else {"num_cpus": workers, "include_dashboard": False}
        # workers import dtlab from this checkout; env vars (cache folder ...) go with them
        env = {k: v for k, v in os.environ.items() if k.startswith(("DTLAB_", "OMP_", "NUMBA_"))}
        ray.init(log_to_driver=False, logging_level="ERROR", runtime_env={"env_vars": env} if env else None, **kw)
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(call)
        queue = list(enumerate(jobs))
        running: dict = {}
        while queue or running:
            while queue and len(running) < workers:
                i, job = queue.pop(0)
                running[task.remote(fn, tuple(job))] = i
            done, _ = ray.wait(list(running), num_returns=1)
            for ref in done:
                i = running.pop(ref)
                try:
                    out = ray.get(ref)
                except Exception as exc:  # the task's worker died
                    out = Outcome(False, error=f"worker died: {type(exc).__name__}: {str(exc).splitlines()[0]}")
                yield i, out
    finally:
        if started:
            ray.shutdown()
