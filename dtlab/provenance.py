"""Where a result came from: the commit, the command, the machine, the versions, the wall time.

:func:`provenance` is written as ``provenance.json`` into every reproduction (and sweep) folder
and summarised at the head of its ``report.md``; :mod:`dtlab.readme` puts the same line under the
README's results table. docs/files.md lists the fields.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

#: the dtlab command line of this process (set by :func:`dtlab.cli.main`; ``None``: ``sys.argv``)
COMMAND: list[str] | None = None


def invocation() -> list[str]:
    """The arguments of the ``dtlab`` command this process runs (``sys.argv[1:]`` outside the CLI)."""
    return list(COMMAND) if COMMAND is not None else sys.argv[1:]


_PACKAGES = ("torch", "torchrl", "tensordict", "numpy", "numba")
#: what a run imports or reads as settings: changes elsewhere (docs/results, README) do not make it "dirty"
CODE_PATHS = ("envs", "algos", "dtlab", "configs", "pyproject.toml")


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parent.parent
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else :func:`platform.processor`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_id() -> str | None:
    """``family F model M stepping S`` of ``/proc/cpuinfo`` (a virtual machine's model name is often
    just the vendor's line; these say which generation ran), ``None`` elsewhere."""
    keys = {"cpu family": "family", "model": "model", "stepping": "stepping"}
    got: dict[str, str] = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            k, _, v = line.partition(":")
            k = k.strip().lower()
            if k in keys and keys[k] not in got:
                got[keys[k]] = v.strip()
            if not line.strip() and got:
                break
    except OSError:
        return None
    return " ".join(f"{keys[k]} {got[keys[k]]}" for k in keys if keys[k] in got) or None


def torch_cpu_capability() -> str | None:
    """The instruction set torch's CPU kernels dispatch to (``AVX512``, ``AVX2``, ...): float results
    of the same seeded training can differ between two of them."""
    try:
        import torch

        return str(torch.backends.cpu.get_cpu_capability())
    except Exception:  # noqa: BLE001 - informational only
        return None


def provenance_start(command: list[str] | None = None) -> dict:
    """What a run records when it starts: the checkout's commit and whether the code it imports
    (:data:`CODE_PATHS`) had uncommitted changes then, the command, the machine and the versions."""
    commit = _git("rev-parse", "HEAD")
    dirty = _git("status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS)
    versions = {}
    for p in _PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            versions[p] = None
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {
        "commit": commit,
        "dirty": bool(dirty) if dirty is not None else None,
        "command": "dtlab " + " ".join(command if command is not None else invocation()),
        "machine": {"cpu": cpu_model(), "cpu_id": cpu_id(), "torch_cpu_capability": torch_cpu_capability(),
                    "cores": cores, "system": platform.platform()},
        "python": platform.python_version(),
        "versions": versions,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "_t0": time.time(),
    }


def provenance(start: dict, status: dict | None = None) -> dict:
    """The record of a run that began with ``start`` (:func:`provenance_start`) and ends now;
    ``status`` (the run folder's ``status.json`` while it runs) adds the sessions of a resumed run
    and their wall time in all (``wall_seconds_total``)."""
    out = {k: v for k, v in start.items() if k != "_t0"}
    out["wall_seconds"] = round(time.time() - start["_t0"], 1)
    if status is not None and int(status.get("sessions", 1)) > 1:
        out["sessions"] = int(status["sessions"])
        out["wall_seconds_total"] = round(float(status.get("elapsed_before_s", 0.0)) + out["wall_seconds"], 1)
        out["wall_seconds_total_partial"] = bool(status.get("elapsed_partial"))
    return out


def provenance_line(p: dict) -> str:
    """One Markdown line: commit, command, machine, versions, wall time."""
    commit = (p.get("commit") or "unknown")[:12] + (" (uncommitted changes)" if p.get("dirty") else "")
    m = p.get("machine", {})
    v = p.get("versions", {})
    wall = f"wall time {float(p.get('wall_seconds', 0)) / 60:.1f} min"
    if p.get("sessions"):
        wall += (f" (the last of {p['sessions']} sessions of a resumed run, "
                 f"{'at least ' if p.get('wall_seconds_total_partial') else ''}"
                 f"{float(p.get('wall_seconds_total', 0)) / 60:.1f} min in all)")
    cpu = ", ".join(x for x in (m.get("cpu_id"), m.get("torch_cpu_capability")) if x)
    cpu = f"{m.get('cpu')} ({cpu + ', ' if cpu else ''}{m.get('cores')} cores)"
    line = (f"Commit `{commit}`, command `{p.get('command')}`, {cpu}, "
            f"torch {v.get('torch')}, numba {v.get('numba')}, {wall}.")
    rerun = p.get("rerun")
    if isinstance(rerun, dict) and rerun.get("methods"):
        kept = rerun.get("earlier") if isinstance(rerun.get("earlier"), dict) else {}
        earlier = f"those of the earlier run: {provenance_line(kept)}" if kept else "those of an earlier, unfinished run."
        line += f" It reran the rows of {', '.join(f'`{x}`' for x in rerun['methods'])}; the other rows are {earlier}"
    return line


def write_provenance(run_dir: Path, started: dict | None) -> dict:
    """``provenance.json`` of a finished run (commit, command, machine, versions, wall time)."""
    import json

    from dtlab.envs.files import atomic_write_text

    from dtlab.runs import read_status

    prov = provenance(started or provenance_start(), read_status(run_dir))
    try:  # rows kept by `dtlab reproduce --rerun` (dtlab/reproduce.py): the earlier run's record
        prov["rerun"] = json.loads((Path(run_dir) / "rerun.json").read_text())
    except (OSError, ValueError):
        pass
    atomic_write_text(run_dir / "provenance.json", json.dumps(prov, indent=2) + "\n")
    return prov
