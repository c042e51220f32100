"""The default benchmark: synthetic days for both scenarios, split train / validation / test, cached.

The paper uses 39 cloud days and 10 storm days, half for training and half for testing. dtlab keeps
the half for test and carves a validation split out of the training half (model selection never
looks at test days):

=========  =====  =====  ====
scenario   train  val    test
=========  =====  =====  ====
cloud      15     5      19
storm      3      2      5
=========  =====  =====  ====

Days are generated once (deterministic in the spec) and cached as ``.npz`` scene files plus their
per-step tables under ``$DTLAB_CACHE`` (default ``~/.cache/dtlab``), keyed by a hash of the spec,
so a second run reads them back instead of regenerating. Each day has a manifest (content hashes);
a damaged or substituted file is detected and regenerated (docs/files.md).
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import os
from dataclasses import asdict, dataclass
from dataclasses import field as dc_field
from functools import cached_property
from pathlib import Path

from dtlab.envs.files import atomic_write, atomic_write_text, sha256_file
from dtlab.envs.geometry import Geometry
from dtlab.envs.limits import check_scene_size
from dtlab.envs.scene import Scene, load_scene, save_scene
from dtlab.envs.synthetic import DAY_STEPS, SWATH_WIDTH, FieldSpec, generate_scene
from dtlab.envs.tables import SceneTables, compute_tables

SPLITS = ("train", "val", "test")

# Field statistics calibrated on training days (see docs/calibration.md and `dtlab calibrate`).
DEFAULT_FIELDS: dict[str, FieldSpec] = {
    "cloud": FieldSpec(scale_along=160.0, scale_cross=160.0, spectrum="powerlaw", beta=3.0),
    "storm": FieldSpec(scale_along=80.0, scale_cross=80.0, spectrum="powerlaw", beta=3.0),
}
DEFAULT_SPLITS = {"cloud": (15, 5, 19), "storm": (3, 2, 5)}
QUICK_SPLITS = {"cloud": (2, 1, 3), "storm": (2, 1, 3)}
QUICK_STEPS = 12_000


@dataclass(frozen=True)
class BenchmarkSpec:
    """What the benchmark of one scenario is made of.

    Attributes:
        scenario: ``cloud`` | ``storm``.
        split: number of (train, val, test) days; days are numbered in this order.
        T: steps per day.
        W: swath width (pixels).
        seed: base seed; day ``i`` uses seed ``seed + i``.
        field: synthetic field statistics.
        geometry: sensor radii used for the cached tables.
    """

    scenario: str
    split: tuple[int, int, int]
    T: int = DAY_STEPS
    W: int = SWATH_WIDTH
    seed: int = 0
    field: FieldSpec = dc_field(default_factory=FieldSpec)
    geometry: Geometry = dc_field(default_factory=Geometry)

    def __post_init__(self) -> None:
        if len(self.split) != 3 or min(self.split) < 0 or sum(self.split) < 1:
            raise ValueError(f"split must be three non-negative day counts (train, val, test), got {self.split}")
        if self.T < 1 or self.W < 1:
            raise ValueError(f"T and W must be positive, got T={self.T}, W={self.W}")
        check_scene_size(self.T, self.W, "benchmark day")

    @property
    def n_days(self) -> int:
        """Total number of days."""
        return sum(self.split)

    def key(self) -> str:
        """Short hash identifying the generated data (cache folder name)."""
        blob = json.dumps(asdict(self), sort_keys=True, default=str)
        return hashlib.sha1(blob.encode()).hexdigest()[:12]

    def split_of(self, day: int) -> str:
        """Split name of day index ``day``."""
        n_tr, n_va, _ = self.split
        return "train" if day < n_tr else "val" if day < n_tr + n_va else "test"


def default_spec(scenario: str, quick: bool = False, seed: int | None = None) -> BenchmarkSpec:
    """The paper-sized benchmark of ``scenario`` (or the small ``quick`` one)."""
    if scenario not in DEFAULT_SPLITS:
        raise ValueError(f"unknown scenario {scenario!r}; expected one of {sorted(DEFAULT_SPLITS)}")
    base = {"cloud": 1000, "storm": 2000}[scenario] if seed is None else seed
    if quick:
        return BenchmarkSpec(scenario, QUICK_SPLITS[scenario], T=QUICK_STEPS, seed=base, field=DEFAULT_FIELDS[scenario])
    return BenchmarkSpec(scenario, DEFAULT_SPLITS[scenario], seed=base, field=DEFAULT_FIELDS[scenario])


def cache_root() -> Path:
    """Root of dtlab's on-disk cache (``$DTLAB_CACHE`` or ``~/.cache/dtlab``)."""
    return Path(os.environ.get("DTLAB_CACHE", Path.home() / ".cache" / "dtlab"))


MANIFEST_VERSION = 1
log = logging.getLogger("dtlab")


@contextlib.contextmanager
def _folder_lock(folder: Path, what: str):
    """Hold an exclusive lock on ``folder`` (``flock`` on ``folder/.lock``): one process fills or
    repairs a cache folder at a time; the others wait, then read what it wrote."""
    with open(folder / ".lock", "a+b") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log.warning("dtlab: waiting for another process filling the cache of %s (%s)", what, folder)
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@dataclass
class Day:
    """One benchmark day: its index, split, scene file and per-step tables (loaded lazily).

    Both files are checked against the day's manifest (``<name>.manifest.json``: the spec key, the
    seed and each file's SHA-256) when they are read; a damaged or substituted file is regenerated
    with a one-line notice (docs/files.md).
    """

    index: int
    split: str
    seed: int
    scene_path: Path
    tables_path: Path
    bench: "Benchmark | None" = dc_field(default=None, repr=False, compare=False)

    @property
    def manifest_path(self) -> Path:
        """The day's manifest file."""
        return self.scene_path.with_name(self.scene_path.stem + ".manifest.json")

    def problem(self, full: bool = True) -> str | None:
        """Why the cached files cannot be trusted (``None``: they can). ``full=False`` checks the
        manifest and the file sizes only; ``full=True`` also the content hashes."""
        try:
            m = json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            return "files without a manifest" if self.scene_path.exists() or self.tables_path.exists() else "not cached yet"
        except (OSError, ValueError):
            return "unreadable manifest"
        spec_key = self.bench.spec.key() if self.bench is not None else m.get("spec")
        if not isinstance(m, dict) or m.get("version") != MANIFEST_VERSION or m.get("spec") != spec_key \
                or m.get("seed") != self.seed or not isinstance(m.get("files"), dict):
            return "manifest of another benchmark spec"
        for path in (self.scene_path, self.tables_path):
            rec = m["files"].get(path.name)
            if not isinstance(rec, dict):
                return f"{path.name} missing from the manifest"
            try:
                size = path.stat().st_size
            except OSError:
                return f"{path.name} missing"
            if size != rec.get("bytes"):
                return f"{path.name} has {size} bytes, the manifest says {rec.get('bytes')}"
            if full and sha256_file(path) != rec.get("sha256"):
                return f"{path.name} content differs from the manifest (damaged or replaced)"
        return None

    def verify(self) -> None:
        """Check both files against the manifest (full hashes) and regenerate them if they fail."""
        if self.bench is not None and getattr(self, "_verified", False) is False:
            why = self.problem(full=True)
            if why is not None:
                self.bench.repair(self, why)
            self._verified = True

    @cached_property
    def scene(self) -> Scene:
        """The day's scene (read from the cache, checked against the manifest)."""
        self.verify()
        return load_scene(self.scene_path)

    @cached_property
    def tables(self) -> SceneTables:
        """The day's per-step tables (read from the cache, checked against the manifest)."""
        self.verify()
        tables = SceneTables.load(self.tables_path)
        if self.bench is not None:  # files cached before tables recorded it: the spec's geometry is the truth
            tables.visible_steps = self.bench.spec.geometry.visible_steps
        return tables

    @property
    def name(self) -> str:
        """Report label, e.g. ``cloud-d07``."""
        return self.scene_path.stem


class Benchmark:
    """The days of one :class:`BenchmarkSpec`, generated on first use and cached on disk.

    Concurrent processes share one cache folder safely: generation and repair hold a lock on the
    folder, every file is written atomically under a unique temporary name, and a day's manifest is
    written last (a day without a valid manifest is regenerated).
    """

    def __init__(self, spec: BenchmarkSpec, cache_dir: str | Path | None = None, progress: bool = False):
        self.spec = spec
        self.folder = Path(cache_dir or cache_root()) / "benchmark" / f"{spec.scenario}-{spec.key()}"
        self.days: list[Day] = []
        self._materialise(progress)

    def _day(self, i: int) -> Day:
        stem = f"{self.spec.scenario}-d{i:02d}"
        return Day(i, self.spec.split_of(i), self.spec.seed + i, self.folder / f"{stem}.npz",
                   self.folder / f"{stem}.tables.npz", self)

    def _materialise(self, progress: bool) -> None:
        from tqdm.auto import tqdm

        self.days = [self._day(i) for i in range(self.spec.n_days)]
        if all(d.problem(full=False) is None for d in self.days):
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        with _folder_lock(self.folder, f"{self.spec.scenario} days"):
            spec_file = self.folder / "spec.json"
            if not spec_file.exists():
                atomic_write_text(spec_file, json.dumps(asdict(self.spec), indent=2, default=str))
            found = [(d, d.problem(full=False)) for d in self.days]  # again: another process may have filled it
            todo = [d for d, why in found if why is not None]
            reasons: dict[str, list[str]] = {}
            for d, why in found:
                if why is not None and why != "not cached yet":
                    reasons.setdefault(why.replace(d.name, "<day>"), []).append(d.name)
            for why, names in reasons.items():  # one line per reason, not per day
                shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
                log.warning("dtlab: cache: %s: %s; regenerating (%s)", shown, why, self.folder)
            bar = tqdm(todo, desc=f"generating {self.spec.scenario} days", disable=not (progress and todo), leave=False)
            for day in bar:
                self._generate(day)

    def _generate(self, day: Day) -> None:
        """Write the day's scene, tables and (last) manifest; the caller holds the folder lock."""
        with contextlib.suppress(OSError):
            day.manifest_path.unlink()
        scene = generate_scene(self.spec.scenario, self.spec.T, self.spec.W, day.seed, self.spec.field, day.name)
        tables = compute_tables(scene, self.spec.geometry)
        save_scene(scene, day.scene_path)
        atomic_write(day.tables_path, tables.save)
        files = {p.name: {"bytes": p.stat().st_size, "sha256": sha256_file(p)} for p in (day.scene_path, day.tables_path)}
        atomic_write_text(day.manifest_path, json.dumps({"version": MANIFEST_VERSION, "spec": self.spec.key(),
                                                         "seed": day.seed, "files": files}, indent=2))
        day.__dict__.pop("scene", None)
        day.__dict__.pop("tables", None)

    def repair(self, day: Day, why: str) -> None:
        """Regenerate ``day`` (damaged or substituted cache files) with a one-line notice."""
        with _folder_lock(self.folder, f"{self.spec.scenario} days"):
            if day.problem(full=True) is None:  # another process repaired it meanwhile
                return
            log.warning("dtlab: cache: %s: %s; regenerating (%s)", day.name, why, self.folder)
            self._generate(day)

    def split(self, name: str) -> list[Day]:
        """Days of split ``name`` (``train`` | ``val`` | ``test``)."""
        if name not in SPLITS:
            raise ValueError(f"unknown split {name!r}; expected one of {SPLITS}")
        return [d for d in self.days if d.split == name]


def load_benchmark(scenario: str, quick: bool = False, cache_dir: str | Path | None = None, progress: bool = False) -> Benchmark:
    """The default benchmark of ``scenario`` (generated and cached on first call)."""
    return Benchmark(default_spec(scenario, quick), cache_dir, progress)
