"""Run folders: unique default names, a status file written last, resume checks, finished parts.

Every run folder (``dtlab train``, ``dtlab reproduce``) holds ``status.json``: ``running`` while it
is written (with the process id), then ``complete``, ``interrupted`` (Ctrl-C) or ``failed`` (with
the error), written after every other file. A ``running`` status whose process is gone was killed.
``--resume`` continues a run only with the settings it was started with. docs/files.md has the
whole contract.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any, Iterator

from dtlab.algos.schema import ConfigError, check_resume, first_difference  # noqa: F401 - re-exported
from dtlab.envs.files import atomic_write_text

STATUS_FILE = "status.json"
STATES = ("running", "complete", "interrupted", "failed")
#: a line of every report.md: reports are written only by a run that finished (status.json says so too)
STATUS_LINE = "Status: complete (every method and ablation ran; see status.json)."


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_status(run_dir: str | Path) -> dict | None:
    """The run's status record, or ``None`` when it has none (or an unreadable one).

    A ``running`` record whose process no longer exists on this host reads as ``interrupted``
    with ``"killed": true``.
    """
    path = Path(run_dir) / STATUS_FILE
    try:
        st = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(st, dict) or st.get("state") not in STATES:
        return None
    if st["state"] == "running" and st.get("host") == socket.gethostname() and isinstance(st.get("pid"), int) \
            and not _pid_alive(st["pid"]):
        st = {**st, "state": "interrupted", "killed": True}
    return st


def _write_status(run_dir: Path, record: dict) -> None:
    atomic_write_text(run_dir / STATUS_FILE, json.dumps(record, indent=2) + "\n")


def claim_run_dir(out: str | Path | None, tag: str, resume: bool = False, complete_ok: bool = False) -> Path:
    """The run folder of a new run (or of the run to resume), created.

    ``out=None`` names a fresh ``runs/<tag>-<time>`` folder, adding ``-2``, ``-3`` ... when another
    run took that name in the same second (the folder is claimed by ``mkdir``, so two runs never
    share one). A given ``out`` must be a new or empty folder, or with ``resume`` a run folder
    whose process is not running and that is not complete (unless ``complete_ok``: the caller
    found pieces it lacks).
    """
    if out is None:
        if resume:
            raise ConfigError("--resume needs --out (the run folder to continue)")
        base = Path("runs") / f"{tag}-{time.strftime('%Y%m%d-%H%M%S')}"
        base.parent.mkdir(parents=True, exist_ok=True)
        for i in range(1, 10_000):
            cand = base if i == 1 else base.with_name(f"{base.name}-{i}")
            try:
                cand.mkdir()
                return cand
            except FileExistsError:
                continue
        raise ConfigError(f"{base}: no free run folder name")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a folder (--out names the run folder)")
    if resume:
        if not out.is_dir():
            raise ConfigError(f"--resume: {out} is not a run folder")
        st = read_status(out)
        if st is not None and st["state"] == "running":
            raise ConfigError(f"--resume: {out} is being written by process {st.get('pid')} (status running)")
        if st is not None and st["state"] == "complete" and not complete_ok:
            raise ConfigError(f"--resume: {out} is complete; nothing to resume")
        return out
    if out.exists() and any(out.iterdir()):
        raise ConfigError(f"output folder {out} is not empty; pass a new --out" + (" or --resume" if tag.startswith("train") else ""))
    out.mkdir(parents=True, exist_ok=True)
    return out


@contextlib.contextmanager
def run_status(run_dir: str | Path, kind: str, resume: bool = False) -> Iterator[dict]:
    """Mark ``run_dir`` ``running`` for the body of the ``with`` block, then ``complete``,
    ``interrupted`` (KeyboardInterrupt) or ``failed`` (any other error, message recorded).

    ``sessions`` counts the processes that worked on the run and ``elapsed_s`` their wall time in
    all (seconds; ``elapsed_before_s`` while one runs: the earlier sessions' sum)."""
    run_dir = Path(run_dir)
    old = read_status(run_dir) if resume else None
    from dtlab.provenance import invocation

    record = {"state": "running", "kind": kind, "command": invocation(), "pid": os.getpid(),
              "host": socket.gethostname(), "started": (old or {}).get("started", _now()), "updated": _now(),
              "sessions": int((old or {}).get("sessions", 0)) + 1, "finished": None, "error": None,
              "elapsed_before_s": float((old or {}).get("elapsed_s", 0.0))}
    if old is not None and (old.get("killed") or old.get("elapsed_partial") or "elapsed_s" not in old):
        record["elapsed_partial"] = True  # a session that ended without recording its time
    t0 = time.time()
    _write_status(run_dir, record)

    def ended(state: str, **more) -> dict:
        out = {k: v for k, v in record.items() if k != "elapsed_before_s"}
        return {**out, "state": state, "updated": _now(),
                "elapsed_s": round(record["elapsed_before_s"] + time.time() - t0, 1), **more}

    try:
        yield record
    except KeyboardInterrupt:
        _write_status(run_dir, ended("interrupted"))
        raise
    except ConfigError:
        if old is not None:  # a refused resume (other settings) leaves the run as it was
            _write_status(run_dir, old)
        else:
            exc = sys.exc_info()[1]
            _write_status(run_dir, ended("failed", error=f"ConfigError: {exc}"))
        raise
    except BaseException as exc:
        line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _write_status(run_dir, ended("failed", error=f"{type(exc).__name__}: {line}"))
        raise
    _write_status(run_dir, ended("complete", finished=_now()))


INFORMATIONAL = ("config_file",)
"""Recorded settings a resume does not compare: where the config was read from (its content is
recorded inline), so a run folder moved to another clone or machine can still be resumed."""


def without_informational(record):
    """``record`` without the :data:`INFORMATIONAL` keys (a non-dict is returned as it is)."""
    return {k: v for k, v in record.items() if k not in INFORMATIONAL} if isinstance(record, dict) else record


def open_recorded_run(out, kind: str, record: dict, file_name: str, resume: bool, complete_ok: bool = False,
                      can_grow: tuple[str, ...] = ()) -> Path:
    """Claim a run folder (:func:`claim_run_dir`) and write ``record`` (JSON-able settings) as YAML
    into ``file_name`` there; with ``resume``, the folder's recorded settings must equal ``record``
    (``ConfigError`` naming the first difference; :data:`INFORMATIONAL` keys are not compared), but
    for the integer settings named in ``can_grow``, which may be larger now (the record is then
    rewritten with them)."""
    import yaml

    run_dir = claim_run_dir(out, kind, resume=resume, complete_ok=complete_ok)
    record = json.loads(json.dumps(record, default=str))
    path = run_dir / file_name
    if resume:
        try:
            old = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError):
            raise ConfigError(f"--resume: {run_dir} has no readable {file_name} (not a {kind.split('-')[0]} run folder)") from None
        grown = {k for k in can_grow if isinstance(old, dict) and isinstance(old.get(k), int)
                 and isinstance(record.get(k), int) and record[k] > old[k]}
        check_resume(without_informational({**old, **{k: record[k] for k in grown}} if grown else old),
                     without_informational(record), path)
        if grown:
            atomic_write_text(path, yaml.safe_dump(record, sort_keys=False))
    else:
        atomic_write_text(path, yaml.safe_dump(record, sort_keys=False))
    return run_dir


class Parts:
    """Finished pieces of a long run (``<run>/parts/<key>.json``), so ``--resume`` skips them."""

    def __init__(self, run_dir: str | Path):
        self.dir = Path(run_dir) / "parts"

    def _path(self, key: str) -> Path:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in key)
        return self.dir / f"{safe}.json"

    def get(self, key: str) -> Any | None:
        """The stored result of ``key``, or ``None`` (absent or unreadable: it is recomputed)."""
        try:
            doc = json.loads(self._path(key).read_text())
        except (OSError, ValueError):
            return None
        return doc.get("value") if isinstance(doc, dict) and doc.get("key") == key else None

    def run(self, key: str, compute) -> Any:
        """The stored result of ``key``, or ``compute()`` stored under ``key``."""
        done = self.get(key)
        return done if done is not None else self.put(key, compute())

    def discard(self, key: str) -> None:
        """Forget the stored result of ``key`` (if any): a resume computes it again."""
        self._path(key).unlink(missing_ok=True)

    def put(self, key: str, value: Any) -> Any:
        """Store ``value`` (JSON-able) under ``key``; returns it as a JSON round trip gives it back."""
        text = json.dumps({"key": key, "value": value}, default=_jsonable)
        atomic_write_text(self._path(key), text)
        return json.loads(text)["value"]


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON-able: {type(x).__name__}")
