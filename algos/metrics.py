"""The metrics log of a training run: ``metrics.csv`` rows (and TensorBoard when installed)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from dtlab.envs.files import atomic_write


class MetricsLog:
    """Rows of metrics to ``metrics.csv`` (header grows when new keys appear) and TensorBoard."""

    FIXED = ("kind", "iteration", "frames", "seconds")

    def __init__(self, path: Path, tensorboard: bool = True, resume: bool = False):
        self.path = path
        self.rows: list[dict] = []
        self.columns: list[str] = list(self.FIXED)
        if resume and path.exists():
            text = path.read_text()
            cut = bool(text) and not text.endswith("\n")  # a run killed mid-append left a partial last row
            if cut:
                text = text[: text.rfind("\n") + 1]
            with io.StringIO(text, newline="") as f:
                r = csv.DictReader(f)
                self.columns = list(r.fieldnames or self.FIXED)
                self.rows = list(r)
            if cut:
                self._rewrite()
        elif path.exists():
            path.unlink()
        self.tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter  # needs the tensorboard package

                self.tb = SummaryWriter(str(path.parent / "tb"))
            except ImportError:
                self.tb = None

    def truncate(self, iteration: int) -> None:
        """Drop rows logged after ``iteration`` (a resumed run repeats them)."""
        keep = [r for r in self.rows if int(float(r["iteration"])) <= iteration]
        if len(keep) != len(self.rows):
            self.rows = keep
            self._rewrite()

    def _rewrite(self) -> None:
        def write(tmp: Path) -> None:
            with tmp.open("w", newline="") as f:
                w = csv.DictWriter(f, self.columns, extrasaction="ignore")
                w.writeheader()
                w.writerows(self.rows)

        atomic_write(self.path, write)

    def log(self, kind: str, iteration: int, frames: int, seconds: float, metrics: dict) -> None:
        row = {"kind": kind, "iteration": iteration, "frames": frames, "seconds": round(seconds, 4)}
        for k, v in metrics.items():
            row[k] = float(v) if isinstance(v, (int, float, np.integer, np.floating)) else v
        new = [k for k in row if k not in self.columns]
        self.rows.append(row)
        if new or not self.path.exists():
            self.columns += new
            self._rewrite()
        else:
            with self.path.open("a", newline="") as f:
                csv.DictWriter(f, self.columns, extrasaction="ignore").writerow(row)
        if self.tb is not None:
            for k, v in metrics.items():
                if isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(float(v)):
                    self.tb.add_scalar(f"{kind}/{k}", float(v), iteration)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.close()
