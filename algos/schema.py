"""Config schemas: one error type, typed fields with defaults and bounds, and the trainer's options.

Every config a user can write (method configs, ablation configs, the trainer section) is checked
against a schema of :class:`Field` entries by :func:`check_section`: unknown keys, wrong types,
non-finite numbers and out-of-range values are refused with one :class:`ConfigError` line naming
the key (docs/learners.md lists the keys of every method).
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from dataclasses import dataclass
from typing import Any

import numpy as np


class ConfigError(ValueError):
    """A config that breaks its schema (message: one line naming the key and the problem)."""


@dataclass(frozen=True)
class Field:
    """One config key: its type(s), default, and optional choices / bounds.

    ``kind`` is ``int``, ``float``, ``bool``, ``str``, ``list`` or ``dict``; ``float`` accepts ints;
    ``int`` rejects bools. ``nullable`` admits ``None`` (YAML ``null``). A ``list`` with ``item``
    set must be non-empty and each element of that kind; ``min`` / ``max`` then bound the elements,
    and ``above`` is a strict lower bound (of the value, or of each element).
    """

    kind: type
    default: Any = None
    nullable: bool = False
    choices: tuple | None = None
    min: float | None = None
    max: float | None = None
    doc: str = ""
    item: type | None = None
    above: float | None = None


def _type_ok(value: Any, kind: type) -> bool:
    if kind is int:
        return isinstance(value, (int, np.integer)) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    return isinstance(value, kind)


def check_section(given: dict | None, schema: dict[str, Field], where: str) -> dict:
    """Validate ``given`` against ``schema`` and fill defaults; raises :class:`ConfigError` (one line)."""
    given = {} if given is None else given
    if not isinstance(given, dict):
        raise ConfigError(f"{where}: expected a mapping, got {type(given).__name__}")
    unknown = sorted(set(given) - set(schema))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; expected one of {sorted(schema)}")
    out = {}
    for key, f in schema.items():
        v = given.get(key, copy.deepcopy(f.default))
        if v is None:
            if key in given and not f.nullable:
                raise ConfigError(f"{where}.{key}: must not be null")
            out[key] = None
            continue
        if not _type_ok(v, f.kind):
            raise ConfigError(f"{where}.{key}: expected {f.kind.__name__}, got {type(v).__name__} ({v!r})")
        if f.kind is list and f.item is not None:
            if not v:
                raise ConfigError(f"{where}.{key}: expected a non-empty list of {f.item.__name__}s")
            v = [_scalar(x, f, f"{where}.{key}[{i}]") for i, x in enumerate(v)]
        else:
            v = _scalar(v, f, f"{where}.{key}")
        out[key] = v
    return out


def _scalar(v: Any, f: Field, where: str) -> Any:
    """One value (or list element) checked against ``f``'s kind, choices and bounds."""
    kind = f.item if f.kind is list and f.item is not None else f.kind
    if not _type_ok(v, kind):
        raise ConfigError(f"{where}: expected {kind.__name__}, got {type(v).__name__} ({v!r})")
    if kind is float:
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f"{where}: must be a finite number, got {v}")
    elif kind is int:
        v = int(v)
    if f.choices is not None and v not in f.choices:
        raise ConfigError(f"{where}: {v!r} is not one of {list(f.choices)}")
    if f.min is not None and v < f.min:
        raise ConfigError(f"{where}: must be >= {f.min}, got {v}")
    if f.above is not None and v <= f.above:
        raise ConfigError(f"{where}: must be > {f.above}, got {v}")
    if f.max is not None and v > f.max:
        raise ConfigError(f"{where}: must be <= {f.max}, got {v}")
    return v


#: schema of the ``trainer:`` section of a method config
TRAINER_FIELDS: dict[str, Field] = {
    "max_iterations": Field(int, None, nullable=True, min=0, doc="stop after this many batches"),
    "max_frames": Field(int, None, nullable=True, min=0, doc="stop after this many env frames"),
    "max_seconds": Field(float, None, nullable=True, min=0, doc="stop after this much wall time (all sessions)"),
    "eval_every": Field(int, 1, nullable=True, min=1, doc="evaluate on validation every N iterations"),
    "eval_every_frames": Field(int, None, nullable=True, min=1, doc="... or every N frames"),
    "eval_every_seconds": Field(float, None, nullable=True, min=0, doc="... or every S seconds"),
    "checkpoint_every": Field(int, None, nullable=True, min=1, doc="checkpoint every N iterations (default: at each evaluation)"),
    "log_every": Field(int, 1, min=1, doc="write a train row every N iterations"),
    "select": Field(str, "best_val", choices=("best_val", "last"), doc="which planner becomes the model file"),
    "tensorboard": Field(bool, True, doc="also log to TensorBoard when it is installed"),
}

#: top-level keys of a method config file
METHOD_CONFIG_KEYS = ("method", "params", "trainer", "description", "quick", "scenarios")


def first_difference(old: Any, new: Any, where: str = "") -> tuple[str, Any, Any] | None:
    """The first dotted key at which two JSON-like values differ, with both values (``None``: equal)."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in list(old) + [k for k in new if k not in old]:
            if k not in old or k not in new:
                return (f"{where}{k}", old.get(k, "<absent>"), new.get(k, "<absent>"))
            d = first_difference(old[k], new[k], f"{where}{k}.")
            if d is not None:
                return d
        return None
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        for i, (a, b) in enumerate(zip(old, new)):
            d = first_difference(a, b, f"{where}{i}.")
            if d is not None:
                return d
        return None
    return None if old == new else (where.rstrip(".") or "<root>", old, new)


def check_resume(record: Any, current: Any, path: Path, flag: str = "--resume") -> None:
    """Refuse to resume a run whose recorded settings (``path``) differ from the current ones."""
    norm = json.loads(json.dumps(current, default=str))
    d = first_difference(record, norm)
    if d is not None:
        key, a, b = d
        raise ConfigError(f"{flag}: {path} was started with {key} = {a!r}, not {b!r}; {flag[2:]} with the same "
                          "settings or start a new run")


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"params.alpha=0.1"`` -> ``(["params", "alpha"], 0.1)``: a dotted key and a YAML value
    (``0.1`` float, ``3`` int, ``true`` bool, ``null`` None, ``[1, 2]`` list, anything else a string)."""
    import yaml

    key, sep, raw = str(text).partition("=")
    parts = key.strip().split(".")
    if not sep or not all(p.strip() for p in parts):
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE with a dotted KEY, e.g. params.alpha=0.1")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        raise ConfigError(f"--set {text!r}: the value is not valid YAML") from None
    if isinstance(value, str):  # YAML 1.1 reads 1e-9 (no dot) as a string; a user means the number
        try:
            value = float(value) if value.strip().lower() not in ("", "nan", "inf", "-inf", "infinity") else value
        except ValueError:
            pass
    return [p.strip() for p in parts], value


def apply_overrides(doc: dict, overrides: list[str] | tuple = (), where: str = "config") -> dict:
    """A deep copy of ``doc`` with every ``KEY=VALUE`` of ``overrides`` set (missing mappings are
    created; setting below a value that is not a mapping raises :class:`ConfigError`). The result
    is validated by the config's own reader, so an unknown key or a wrong type fails there."""
    out = copy.deepcopy(doc)
    for text in overrides:
        keys, value = parse_override(text)
        node = out
        for i, k in enumerate(keys[:-1]):
            nxt = node.get(k)
            if nxt is None:
                nxt = node[k] = {}
            if not isinstance(nxt, dict):
                raise ConfigError(f"--set {text!r}: {where}: {'.'.join(keys[: i + 1])} is {nxt!r}, not a mapping")
            node = nxt
        node[keys[-1]] = value
    return out


def split_overrides(overrides: list[str] | tuple, local_keys: tuple | set) -> tuple[list[str], list[str]]:
    """``(those whose first key is in local_keys, the others)``: e.g. a method config's ``params.*`` /
    ``trainer.*`` overrides apart from the reproduce config's ``geometry.*``, ``battery.*`` ..."""
    mine, rest = [], []
    for text in overrides:
        (mine if parse_override(text)[0][0] in local_keys else rest).append(text)
    return mine, rest
