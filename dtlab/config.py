"""Experiment specs from ``configs/``: strict YAML loading with one-line errors.

``configs/reproduce.yaml`` describes a whole reproduction (battery, geometry, benchmark days,
heuristic thresholds, the methods and the files of their hyperparameters). :func:`load_reproduce`
reads and validates it and returns a :class:`ReproduceConfig` whose ``resolved()`` dict is written
into every run folder.
"""

from __future__ import annotations

import copy
import importlib.resources
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from dtlab.algos.schema import ConfigError, apply_overrides, parse_override
from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.benchmark import BenchmarkSpec
from dtlab.envs.files import FileProblem, read_text_file
from dtlab.envs.geometry import Geometry
from dtlab.envs.scenarios import SCENARIOS
from dtlab.envs.synthetic import FieldSpec

#: the shipped configs (package data of the ``configs`` package; the repo's ``configs/`` folder)
CONFIG_DIR = Path(str(importlib.resources.files("dtlab.configs")))
DEFAULT_REPRODUCE = CONFIG_DIR / "reproduce.yaml"
_KIND_FOLDERS = {"reproduce": ("",), "method": ("methods",), "sweep": ("sweeps",)}


def shipped_configs(kind: str = "reproduce") -> list[str]:
    """Names of the shipped configs of ``kind`` (``reproduce`` | ``method`` | ``sweep``)."""
    names = []
    for folder in _KIND_FOLDERS[kind]:
        root = CONFIG_DIR / folder
        pattern = "*.yaml" if kind != "method" else "**/*.yaml"
        names += sorted(str(p.relative_to(root).with_suffix("")) for p in root.glob(pattern)
                        if kind != "reproduce" or p.stem.startswith("reproduce"))
    return names


def shipped_name(path: str | Path) -> str:
    """``configs/<name>.yaml`` for a config that ships with dtlab, else the absolute path (what a
    run folder records as its ``config_file``: informational, its content is recorded inline)."""
    p = Path(path).resolve()
    try:
        return f"configs/{p.relative_to(CONFIG_DIR.resolve()).as_posix()}"
    except ValueError:
        return str(p)


def resolve_config(arg: str | Path, kind: str = "reproduce", variant: str | None = None) -> Path:
    """``arg`` if it names a file (or ends in ``.yaml``), else the shipped config of that name:
    ``qlearning`` -> ``configs/methods/qlearning.yaml`` (``configs/methods/<variant>/`` first for
    the slew and constellation variants), ``slew/bc`` -> ``configs/methods/slew/bc.yaml``,
    ``reproduce_slew`` -> ``configs/reproduce_slew.yaml``. Works from any directory and after a
    non-editable install (a folder of the same name, such as a run folder ``dqn_features/``, does
    not hide the shipped config). ``ConfigError`` lists the shipped names when nothing matches."""
    p = Path(arg)
    if (p.exists() and not p.is_dir()) or p.suffix in (".yaml", ".yml"):
        return p
    folders = _KIND_FOLDERS[kind]
    if kind == "method" and variant:  # a variant's own form of a method first (configs/methods/slew/bc.yaml)
        folders = (f"methods/{variant}", *folders)
    for folder in folders:
        cand = CONFIG_DIR / folder / f"{arg}.yaml"
        if cand.is_file():
            return cand
    if p.is_dir():
        raise ConfigError(f"{arg}: is a directory, not a config file (and no shipped {kind} config has that name)")
    raise ConfigError(f"{arg}: no such config file, and no shipped {kind} config of that name "
                      f"(shipped: {', '.join(shipped_configs(kind))})")


def load_yaml(path: str | Path) -> dict:
    """Read a YAML mapping; raise :class:`ConfigError` naming the file on any problem."""
    path = Path(path)
    try:
        text = read_text_file(path, "config")
    except FileProblem as exc:
        raise ConfigError(str(exc)) from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({str(exc).splitlines()[0]})") from None
    except RecursionError:
        raise ConfigError(f"{path}: nested deeper than YAML's parser allows (at most {MAX_YAML_DEPTH} levels)") from None
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(doc).__name__}")
    check_yaml_values(doc, str(path))
    return doc


#: YAML documents dtlab reads: nesting depth, and nodes visited (aliases count each time they are used)
MAX_YAML_DEPTH = 32
MAX_YAML_NODES = 1_000_000
_YAML_SCALARS = (str, int, float, bool, type(None))


def check_yaml_values(doc: Any, where: str) -> None:
    """Every value of a loaded YAML document is a plain scalar (string, number, bool, null), a list
    or a mapping with scalar keys; nesting is at most :data:`MAX_YAML_DEPTH` deep and the document,
    its aliases expanded, at most :data:`MAX_YAML_NODES` nodes (``ConfigError`` naming the place).
    A date or a set (which YAML makes of ``2020-01-01`` and ``!!set``) is refused: quote it."""
    stack, nodes = [(doc, "", 0)], 0
    while stack:
        v, at, depth = stack.pop()
        nodes += 1
        if nodes > MAX_YAML_NODES:
            raise ConfigError(f"{where}: more than {MAX_YAML_NODES:,} values once its aliases are expanded")
        if depth > MAX_YAML_DEPTH:
            raise ConfigError(f"{where}: {at or 'the document'} is nested more than {MAX_YAML_DEPTH} levels deep")
        if isinstance(v, dict):
            for k, x in v.items():
                if not isinstance(k, _YAML_SCALARS):
                    raise ConfigError(f"{where}: {at or 'a mapping'} has a key of type {type(k).__name__} ({k!r})")
                stack.append((x, f"{at}.{k}" if at else str(k), depth + 1))
        elif isinstance(v, list):
            stack.extend((x, f"{at}[{i}]", depth + 1) for i, x in enumerate(v))
        elif not isinstance(v, _YAML_SCALARS):
            raise ConfigError(f"{where}: {at} is a {type(v).__name__} ({v!s}); only strings, numbers, true/false, null, "
                              "lists and mappings are allowed (quote a date to make it a string)")


#: reproduce-config keys that only ``dtlab reproduce`` reads (its experiment: methods, seeds, report ...)
EXPERIMENT_KEYS = ("methods", "learned", "ablations", "price", "formations", "crosslink", "report", "seeds")


def load_command_config(path, overrides, command: str):
    """:func:`load_reproduce` for a command that runs one method (``solve``, ``evaluate``, ``scenes
    make``, ``calibrate``): an override of a key only the reproduce experiment reads is refused,
    naming the command, instead of being ignored."""
    for o in overrides:
        keys, _ = parse_override(o)
        if keys[0] in EXPERIMENT_KEYS:
            raise ConfigError(f"--set {o!r}: {keys[0]} is a setting of dtlab reproduce's experiment; dtlab {command} "
                              "does not use it")
    return load_reproduce(path, overrides)


def check_keys(d: Any, allowed: set[str], where: str, required: set[str] = frozenset()) -> dict:
    """Raise :class:`ConfigError` unless ``d`` is a mapping with only ``allowed`` and all ``required`` keys."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(d).__name__}")
    unknown = set(d) - allowed
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(allowed)}")
    missing = set(required) - set(d)
    if missing:
        raise ConfigError(f"{where}: missing key(s) {sorted(missing)}")
    return d


def _typed(value: Any, types, where: str):
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise ConfigError(f"{where}: expected {types}, got bool")
    if not isinstance(value, types):
        raise ConfigError(f"{where}: expected {getattr(types, '__name__', types)}, got {type(value).__name__} ({value!r})")
    return value


def _check_field_types(cls, d: dict, where: str) -> None:
    """Each value of ``d`` has the type its field of dataclass ``cls`` is annotated with (``int``:
    an integer, not a bool; ``float``: a finite number, not a bool; ``str``; ``bool``), before the
    dataclass or any kernel sees it. Fields of other annotations are left to the dataclass."""
    hints = typing.get_type_hints(cls)
    for key, v in d.items():
        kind = hints.get(key)
        if kind is int and (isinstance(v, bool) or not isinstance(v, int)):
            raise ConfigError(f"{where}.{key}: expected an integer, got {v!r}")
        if kind is float and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise ConfigError(f"{where}.{key}: expected a finite number, got {v!r}")
        if kind is str and not isinstance(v, str):
            raise ConfigError(f"{where}.{key}: expected a string, got {v!r}")
        if kind is bool and not isinstance(v, bool):
            raise ConfigError(f"{where}.{key}: expected true or false, got {v!r}")


def _build(cls, d: dict, where: str):
    """Construct dataclass ``cls`` from ``d`` with key and type checks; its own validation errors become ConfigError."""
    names = set(cls.__dataclass_fields__)
    check_keys(d, names, where)
    _check_field_types(cls, d, where)
    try:
        return cls(**d)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


@dataclass
class ReproduceConfig:
    """A validated ``reproduce.yaml`` (see that file for the meaning of each key)."""

    path: Path
    raw: dict
    seed: int
    scenarios: list[str]
    battery: Battery
    geometry: Geometry
    benchmarks: dict[str, BenchmarkSpec]
    quick_benchmarks: dict[str, BenchmarkSpec]
    heuristics: dict
    tuned: bool
    methods: list[str]
    learned: dict[str, dict]
    ablations: dict[str, dict] = field(default_factory=dict)
    variant: Any = None  # the variant's options (dtlab.envs.variants; the base problem's when the config has none)
    price: dict = field(default_factory=dict)  # the price-of-X grid over the variant's options (dtlab.price)
    formations: dict = field(default_factory=dict)  # constellation experiment: name -> Constellation options
    crosslinks: list = field(default_factory=list)  # constellation experiment: crosslink settings to run
    overrides: list = field(default_factory=list)  # the --set KEY=VALUE strings it was loaded with
    seeds: int = 3  # training runs (seeds seed, seed + 1, ...) of every learned method whose training depends on it
    report: str = "paper"  # the report template: paper (Tables 2 and 3), variant (one variant's table), formations

    def benchmark(self, scenario: str, quick: bool) -> BenchmarkSpec:
        """Benchmark spec of ``scenario`` (full or quick)."""
        return (self.quick_benchmarks if quick else self.benchmarks)[scenario]

    def resolved(self) -> dict:
        """The config with every referenced file inlined (written to the run folder)."""
        out = copy.deepcopy(self.raw)
        out["heuristics"] = self.heuristics
        out["methods"] = list(self.methods)
        out["tuned"] = bool(self.tuned)
        out["learned"] = self.learned
        out["ablations"] = self.ablations
        out["config_file"] = shipped_name(self.path)
        out["seeds"] = int(self.seeds)
        if self.formations:
            out["formations"] = {k: v.as_dict() for k, v in self.formations.items()}
        return out


def _thresholds(doc: dict, where: str, scenarios: list[str]) -> dict:
    check_keys(doc, {"random_p", "thresholds", "tuned_thresholds", "slew_price", "slew_tuned"}, where, {"thresholds"})
    price = doc.get("slew_price", 2.0)
    if isinstance(price, bool) or not isinstance(price, (int, float)) or not (price >= 0 and price < float("inf")):
        raise ConfigError(f"{where}: slew_price must be a finite number >= 0, got {price!r}")
    for scen, rules in (doc.get("slew_tuned") or {}).items():
        if scen not in SCENARIOS:
            raise ConfigError(f"{where}: slew_tuned has an unknown scenario {scen!r}")
        check_keys(rules, {"greedy_nadir", "greedy_lateral", "greedy_radar", "greedy_window"}, f"{where}: slew_tuned.{scen}")
        for name, spec in rules.items():
            check_keys(spec, {"thresholds", "price"}, f"{where}: slew_tuned.{scen}.{name}", {"thresholds", "price"})
            thr, pr = spec["thresholds"], spec["price"]
            if not (isinstance(thr, list) and len(thr) == 3 and all(isinstance(x, int) and 0 <= x <= 1000 for x in thr)):
                raise ConfigError(f"{where}: slew_tuned.{scen}.{name}.thresholds must be three integer SOC thresholds, got {thr!r}")
            if isinstance(pr, bool) or not isinstance(pr, (int, float)) or not (0 <= pr < float("inf")):
                raise ConfigError(f"{where}: slew_tuned.{scen}.{name}.price must be a finite number >= 0, got {pr!r}")
    p = _typed(doc.get("random_p", 0.2), (int, float), f"{where}: random_p")
    if not 0 <= p <= 1:
        raise ConfigError(f"{where}: random_p must be in [0, 1], got {p}")
    for key in ("thresholds", "tuned_thresholds"):
        block = doc.get(key, {})
        check_keys(block, set(SCENARIOS), f"{where}: {key}")
        for scen, rules in block.items():
            check_keys(rules, {"greedy_nadir", "greedy_lateral", "greedy_radar", "greedy_window"}, f"{where}: {key}.{scen}")
            for name, thr in rules.items():
                if not (isinstance(thr, list) and len(thr) == 3 and all(isinstance(x, int) and 0 <= x <= 1000 for x in thr)):
                    raise ConfigError(f"{where}: {key}.{scen}.{name} must be three integer SOC thresholds, got {thr!r}")
    for scen in scenarios:
        if scen not in doc["thresholds"]:
            raise ConfigError(f"{where}: thresholds has no entry for scenario {scen!r}")
    return doc


def _variant(doc: Any, where: str):
    """The variant options of a config's ``variant:`` section (``None``: the base problem)."""
    try:
        return variants.from_section(doc, where)
    except variants.OptionError as exc:
        raise ConfigError(str(exc)) from None


def _formations(doc: Any, crosslink: Any, where: str) -> tuple[dict, list]:
    """The constellation experiment's formations (name -> options) and crosslink settings."""
    if doc is None:
        return {}, []
    if not isinstance(doc, dict) or not doc:
        raise ConfigError(f"{where}: formations must be a non-empty mapping of name -> options")
    out = {}
    cls = variants.get("constellation").Options
    for name, opts in doc.items():
        check_keys(opts, set(cls.option_names()) - {"crosslink"}, f"{where}.{name}")
        try:
            out[name] = cls.from_mapping(opts)
        except variants.OptionError as exc:
            raise ConfigError(f"{where}.{name}: {exc}") from None
    cl = [True] if crosslink is None else crosslink
    if not (isinstance(cl, list) and cl and all(isinstance(x, bool) for x in cl)):
        raise ConfigError(f"{where.rsplit('.', 1)[0]}: crosslink must be a list of true/false, got {crosslink!r}")
    return out, list(dict.fromkeys(cl))


def _price(doc: Any, where: str, variant) -> dict:
    """A ``price`` section (:mod:`dtlab.price`): a grid over the variant's options, the days, a title."""
    if doc is None:
        return {}
    check_keys(doc, {"grid", "days", "quick_days", "title"}, where, {"grid"})
    grid = doc["grid"]
    if not isinstance(grid, dict) or not grid or len(grid) > 2:
        raise ConfigError(f"{where}.grid: expected a mapping of one or two {variant.variant} options to lists of values")
    for key, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"{where}.grid.{key}: expected a non-empty list of values, got {vals!r}")
    for key in ("days", "quick_days"):
        v = doc.get(key, 5 if key == "days" else 2)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{where}.{key}: expected a positive integer, got {v!r}")
    title = doc.get("title", "")
    if not isinstance(title, str):
        raise ConfigError(f"{where}.title: expected text, got {title!r}")
    import itertools

    for vals in itertools.product(*grid.values()):  # every grid point must be valid options of the variant
        try:
            variant.replace(**dict(zip(grid, vals)))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}.grid: {exc}") from None
    return {"grid": {k: list(v) for k, v in grid.items()}, "days": doc.get("days", 5), "quick_days": doc.get("quick_days", 2),
            "title": title}


def load_reproduce(path: str | Path = DEFAULT_REPRODUCE, overrides: list[str] | tuple = ()) -> ReproduceConfig:
    """Load and validate a reproduce config (default ``configs/reproduce.yaml``).

    ``extends: FILE`` (relative to the config) takes every key of ``FILE`` that the config does
    not set itself (one level; so a variant's config shares the benchmark days of the base one).
    ``overrides``: ``KEY=VALUE`` strings with dotted keys (``--set geometry.lookahead_radius=60``,
    ``--set learned.qlearning.params.alpha=0.1``), applied before validation.
    """
    path = resolve_config(path, "reproduce").resolve()
    doc = load_yaml(path)
    if "extends" in doc:
        ref = doc.pop("extends")
        if not isinstance(ref, str):
            raise ConfigError(f"{path}: extends must name a config file, got {ref!r}")
        parent = load_yaml(path.parent / ref)
        if "extends" in parent:
            raise ConfigError(f"{path.parent / ref}: a config named by 'extends' cannot extend another")
        doc = {**parent, **doc}
    sub = ("learned",)  # overrides inside the files this section names: applied once they are read
    late = [o for o in overrides if parse_override(o)[0][0] in sub and len(parse_override(o)[0]) > 2]
    doc = apply_overrides(doc, [o for o in overrides if o not in late], str(path))
    top = {"seed", "scenarios", "battery", "geometry", "benchmark", "quick", "heuristics", "tuned", "methods", "learned",
           "ablations", "variant", "price", "formations", "crosslink", "seeds", "report"}
    check_keys(doc, top, str(path), {"scenarios", "benchmark", "heuristics", "methods"})
    seed = _typed(doc.get("seed", 0), int, f"{path}: seed")
    if seed < 0:
        raise ConfigError(f"{path}: seed must be >= 0, got {seed}")
    n_seeds = _typed(doc.get("seeds", 3), int, f"{path}: seeds")
    if n_seeds < 1:
        raise ConfigError(f"{path}: seeds must be >= 1, got {n_seeds}")
    scenarios = doc["scenarios"]
    if not (isinstance(scenarios, list) and scenarios and all(s in SCENARIOS for s in scenarios)):
        raise ConfigError(f"{path}: scenarios must be a non-empty list of {sorted(SCENARIOS)}, got {scenarios!r}")
    battery = _build(Battery, doc.get("battery", {}), f"{path}: battery")
    geometry = _build(Geometry, doc.get("geometry", {}), f"{path}: geometry")
    bench_doc = check_keys(doc["benchmark"], set(SCENARIOS), f"{path}: benchmark")
    quick = check_keys(doc.get("quick", {"steps": 12000, "split": {}}), {"steps", "split"}, f"{path}: quick")
    benchmarks, quicks = {}, {}
    for scen in scenarios:
        if scen not in bench_doc:
            raise ConfigError(f"{path}: benchmark has no entry for scenario {scen!r}")
        b = check_keys(bench_doc[scen], {"split", "steps", "seed", "field", "width"}, f"{path}: benchmark.{scen}", {"split"})
        split = b["split"]
        if not (isinstance(split, list) and len(split) == 3 and all(isinstance(x, int) and x >= 0 for x in split) and split[2] > 0):
            raise ConfigError(f"{path}: benchmark.{scen}.split must be [train, val, test] day counts with test > 0, got {split!r}")
        fspec = _build(FieldSpec, b.get("field", {}), f"{path}: benchmark.{scen}.field")
        steps = _typed(b.get("steps", 86400), int, f"{path}: benchmark.{scen}.steps")
        width = _typed(b.get("width", 201), int, f"{path}: benchmark.{scen}.width")
        bseed = _typed(b.get("seed", 0), int, f"{path}: benchmark.{scen}.seed")
        try:
            benchmarks[scen] = BenchmarkSpec(scen, tuple(split), steps, width, bseed, fspec, geometry)
            qsplit = quick.get("split", {}).get(scen, [2, 1, 3])
            qsteps = _typed(quick.get("steps", 12000), int, f"{path}: quick.steps")
            quicks[scen] = BenchmarkSpec(scen, tuple(qsplit), qsteps, width, bseed, fspec, geometry)
        except ValueError as exc:
            raise ConfigError(f"{path}: benchmark.{scen}: {exc}") from None
        for key, n in ((f"benchmark.{scen}.steps", steps), ("quick.steps", qsteps)):
            if n <= geometry.lookahead_radius:
                raise ConfigError(f"{path}: {key} ({n}) must exceed the lookahead radius ({geometry.lookahead_radius})")
    heur_ref = doc["heuristics"]
    if isinstance(heur_ref, str):
        heuristics = _thresholds(load_yaml(path.parent / heur_ref), str(path.parent / heur_ref), scenarios)
    else:
        heuristics = _thresholds(heur_ref, f"{path}: heuristics", scenarios)
    tuned = _typed(doc.get("tuned", False), bool, f"{path}: tuned")
    methods = doc["methods"]
    if not (isinstance(methods, list) and methods and all(isinstance(m, str) for m in methods)):
        raise ConfigError(f"{path}: methods must be a non-empty list of method names")
    if len(set(methods)) != len(methods):
        raise ConfigError(f"{path}: methods lists a method twice")
    learned = {}
    for name, ref in (doc.get("learned") or {}).items():
        learned[name] = load_yaml(path.parent / ref) if isinstance(ref, str) else check_keys(ref, set(ref), f"{path}: learned.{name}")
    ablations = {}
    for name, ref in (doc.get("ablations") or {}).items():  # sweep files (dtlab.sweep), checked when they run
        if not isinstance(ref, str):
            raise ConfigError(f"{path}: ablations.{name} must name a sweep file, got {ref!r}")
        ablations[name] = str((path.parent / ref).resolve())
    for o in late:
        keys, _ = parse_override(o)
        section = learned
        if keys[1] not in section:
            raise ConfigError(f"--set {o!r}: {path} has no {keys[0]} entry {keys[1]!r} (it has {sorted(section)})")
        section[keys[1]] = apply_overrides(section[keys[1]], [".".join(keys[2:]) + "=" + o.partition("=")[2]], str(path))
    variant = _variant(doc.get("variant"), f"{path}: variant")
    price = _price(doc.get("price"), f"{path}: price", variant)
    if doc.get("crosslink") is not None and doc.get("formations") is None:
        raise ConfigError(f"{path}: crosslink is a setting of the constellation's formations, and this config has none "
                          f"(for one run: --variant constellation --no-crosslink)")
    formations, crosslinks = _formations(doc.get("formations"), doc.get("crosslink"), f"{path}: formations")
    report = doc.get("report", "formations" if formations else "variant" if doc.get("variant") is not None else "paper")
    if report not in REPORTS:
        raise ConfigError(f"{path}: report must be one of {list(REPORTS)}, got {report!r}")
    if report == "formations" and not formations:
        raise ConfigError(f"{path}: report 'formations' needs a formations section")
    try:
        variant.check_battery(battery)
        for f in formations.values():
            f.check_battery(battery)
    except variants.OptionError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return ReproduceConfig(path, doc, seed, scenarios, battery, geometry, benchmarks, quicks, heuristics, tuned, methods,
                           learned, ablations, variant, price, formations, crosslinks, list(overrides), n_seeds, report)


#: the report templates of a reproduction (``report:`` in its config)
REPORTS = ("paper", "variant", "formations")
