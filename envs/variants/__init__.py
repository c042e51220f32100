"""Problem variants as plug-ins: the registry and the options every variant declares (docs/variants.md).

A variant is one module of this package that defines ``VARIANT``, a :class:`Variant`: its name,
its options (one :class:`VariantOptions` dataclass, from which the CLI flags, the YAML keys, the
keyword arguments of :func:`dtlab.envs.make_env`, the defaults and the one-line validation errors
all come), its world (state and step through the one rule of :mod:`dtlab.envs.rules`) and, for
single-satellite variants whose agent state is ``(t, SOC)``, its :class:`~dtlab.envs.timeline.Timeline`
(the per-step data of the battery rule and of the observations). The modules are found here by
name; :func:`register` adds one defined elsewhere. This registry is the only place that maps a
variant's name to its module: everything else asks a variant what it *provides*
(:attr:`Variant.provides`), never which one it is.

The algorithms' side of a variant (its oracle, evaluation and the learners written for it) is
:mod:`dtlab.algos.variants`.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import pkgutil
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np


class OptionError(TypeError, ValueError):
    """A bad variant option (one line). A ``TypeError`` too: an unknown keyword argument of an env
    constructor must be one (torchrl's ``GymEnv`` drops ``frameskip`` only on a ``TypeError``)."""


# ----------------------------------------------------------------------------------------------
# options
# ----------------------------------------------------------------------------------------------
KINDS = ("int", "float", "bool", "ints")


@dataclass(frozen=True)
class Opt:
    """What one option is: its type, help, CLI flag and bounds (``option()`` builds it)."""

    kind: str
    help: str
    flag: str | None = None
    low: float | None = None
    high: float | None = None
    high_open: bool = False
    odd: bool = False
    unit: str = ""

    def describe(self) -> str:
        """The allowed values in words: ``an integer >= 1``, ``a number in [0, 1)`` ..."""
        what = {"int": "an integer", "float": "a number", "bool": "true or false", "ints": "a list of integers"}[self.kind]
        if self.odd:
            what = "an odd integer"
        if self.low is not None and self.high is not None:
            return f"{what} in [{_g(self.low)}, {_g(self.high)}{')' if self.high_open else ']'}"
        if self.low is not None:
            return f"{what} >= {_g(self.low)}"
        if self.high is not None:
            return f"{what} {'<' if self.high_open else '<='} {_g(self.high)}"
        return what


def _g(x: float) -> str:
    return f"{x:g}"


def option(default: Any, kind: str, help: str, **kw) -> Any:  # noqa: A002 - argparse's word
    """A dataclass field of a :class:`VariantOptions`: ``default``, its :class:`Opt` (``kind`` one of
    :data:`KINDS`; ``flag``: the CLI flag, default ``--`` + the name with dashes; ``low`` /
    ``high`` / ``high_open`` / ``odd``: the allowed values)."""
    if kind not in KINDS:
        raise ValueError(f"unknown option kind {kind!r}")
    return field(default=default, metadata={"opt": Opt(kind, help, **kw)})


@dataclass(frozen=True)
class VariantOptions:
    """Base of a variant's options: a frozen dataclass whose fields are made by :func:`option`.

    The field names are the YAML keys (``variant: {name: slew, rate: 2}``) and the keyword
    arguments (``make_env(variant="slew", rate=2)``); each field's flag is its CLI option.
    Construction checks every value (:class:`OptionError`, one line naming the option, what it
    must be and the value given), then :meth:`check` the values together.
    """

    variant: ClassVar[str] = "?"

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            opt = f.metadata.get("opt")
            if opt is not None:
                object.__setattr__(self, f.name, self._coerce(f.name, opt, getattr(self, f.name)))
        self.check()

    def _coerce(self, name: str, opt: Opt, v: Any) -> Any:
        bad = OptionError(f"{self.variant} option {name} must be {opt.describe()}, got {v!r}")
        if v is None:
            if self._default(name) is None:
                return None
            raise bad
        if opt.kind == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise bad
            return bool(v)
        if opt.kind == "ints":
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
                raise bad
            if not all(isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_)) for x in v):
                raise bad
            vals = tuple(int(x) for x in v)
            if any(not self._in_range(opt, x) for x in vals):
                raise bad
            return vals
        if isinstance(v, (bool, np.bool_)):
            raise bad
        if opt.kind == "int":
            if not isinstance(v, (int, np.integer)):
                raise bad
            v = int(v)
            if opt.odd and v % 2 == 0:
                raise bad
        else:
            if not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
                raise bad
            v = float(v)
        if not self._in_range(opt, v):
            raise bad
        return v

    @staticmethod
    def _in_range(opt: Opt, v) -> bool:
        if opt.low is not None and v < opt.low:
            return False
        if opt.high is not None and (v >= opt.high if opt.high_open else v > opt.high):
            return False
        return True

    @classmethod
    def _default(cls, name: str):
        return {f.name: f.default for f in dataclasses.fields(cls)}[name]

    def check(self) -> None:
        """Checks of several options together (subclasses raise :class:`OptionError`)."""

    def check_battery(self, battery) -> None:
        """Checks of the options against the battery rule (subclasses raise :class:`OptionError`)."""

    # ---- the option list, as the CLI, the configs and the errors name it
    @classmethod
    def option_fields(cls) -> list[tuple[str, Opt, Any]]:
        """``(name, Opt, default)`` of every option, in declaration order."""
        return [(f.name, f.metadata["opt"], f.default) for f in dataclasses.fields(cls) if "opt" in f.metadata]

    @classmethod
    def option_names(cls) -> list[str]:
        return [n for n, _, _ in cls.option_fields()]

    @classmethod
    def allowed(cls) -> str:
        """The option names in words, for error messages: ``options of the slew variant: cell, rate, slew_cost``."""
        names = cls.option_names()
        return f"options of the {cls.variant} variant: {', '.join(names) if names else 'none'}"

    @classmethod
    def from_mapping(cls, values: dict, where: str = "") -> "VariantOptions":
        """Options from a mapping of keyword arguments, or of a config's section (``where`` names
        it); unknown keys are refused naming the variant's options."""
        names = set(cls.option_names())
        for key in values:
            if key not in names:
                what = f"{where}: unknown option {key!r}" if where else f"got an unexpected keyword argument {key!r}"
                raise OptionError(f"{what} ({cls.allowed()})" + _owner_hint(key, cls.variant))
        return cls(**cls.infer(dict(values)))

    @classmethod
    def infer(cls, values: dict) -> dict:
        """Options that follow from the others in a mapping (a constellation's ``n_satellites`` from
        its ``lags``); the default returns ``values``."""
        return values

    @classmethod
    def complete(cls, values: dict, given: dict) -> dict:
        """Fill options that follow from the ones ``given`` on the command line (a constellation's
        ``n_satellites`` from ``--lags``); the default returns ``values`` unchanged."""
        return values

    def as_dict(self) -> dict:
        """``{name: value}`` of every option (lists for tuples: YAML and JSON ready)."""
        return {n: (list(v) if isinstance(v, tuple) else v) for n, v in ((n, getattr(self, n)) for n in self.option_names())}

    def replace(self, **changes) -> "VariantOptions":
        """A copy with other option values (checked)."""
        return dataclasses.replace(self, **changes)

    def describe(self) -> str:
        """``slew (cell 9, rate 1, slew_cost 1)``: the variant and its options, for titles."""
        d = self.as_dict()
        return self.variant + (" (" + ", ".join(f"{k} {_fmt(v)}" for k, v in d.items()) + ")" if d else "")


def _fmt(v) -> str:
    return ",".join(str(x) for x in v) if isinstance(v, list) else str(v)


def _owner_hint(key: str, variant: str) -> str:
    owners = [n for n in names() if n != variant and key in get(n).Options.option_names()]
    return f"; {key!r} belongs to the {owners[0]!r} variant" if owners else ""


# ----------------------------------------------------------------------------------------------
# variants
# ----------------------------------------------------------------------------------------------
class Variant:
    """A problem variant (docs/variants.md); subclasses set the class attributes and :meth:`make_world`.

    Attributes:
        name: the variant's name (``--variant NAME``, ``variant: {name: NAME}``).
        Options: its :class:`VariantOptions` dataclass.
        summary: one line for ``--help`` and the docs.
        provides: what the algorithms can use of its worlds and days: ``timeline`` (one satellite
            whose agent state is ``(t, SOC)``, with a per-step :class:`~dtlab.envs.timeline.Timeline`),
            ``cells`` (a pointing state), ``formation`` (several satellites per row).
        multi_agent: its worlds have several satellites per row (``[B, N, ...]`` outputs).
        needs_scene: its days need their scene pixels, not only their per-step tables.
        extends: the variant whose methods it plays when it has none of its own for a method
            (``eclipse`` extends ``base``: every base method plays it).
        observations: every observation key its worlds can produce (what methods written over a
            world's observations check for).
        info_keys: its own per-row state observations, reported in a Gymnasium env's ``info``
            (slew: ``cell``).
        formation: several satellites per row that a profile variant composes with
            (``constellation``; :class:`ComposedVariant`).
        profile: a timeline over the base problem that composes with a formation (``eclipse``).
    """

    name: ClassVar[str] = "?"
    Options: ClassVar[type[VariantOptions]] = VariantOptions
    summary: ClassVar[str] = ""
    provides: ClassVar[tuple[str, ...]] = ()
    multi_agent: ClassVar[bool] = False
    needs_scene: ClassVar[bool] = False
    extends: ClassVar[str | None] = None
    observations: ClassVar[tuple[str, ...]] = ()
    info_keys: ClassVar[tuple[str, ...]] = ()
    formation: ClassVar[bool] = False
    profile: ClassVar[bool] = False

    def make_world(self, pool, batch_size, options: VariantOptions, **kw):
        """The variant's :class:`~dtlab.envs.world.World` of ``batch_size`` rows over ``pool``."""
        raise NotImplementedError

    def timeline(self, tables, battery, options: VariantOptions, lag: int = 0):
        """``timeline`` variants: the :class:`~dtlab.envs.timeline.Timeline` of one day's pass
        (``lag``: the pass starts ``lag`` steps later on the orbit, as a constellation's follower)."""
        raise NotImplementedError(f"the {self.name} variant has no timeline")

    def periodic_timeline(self, battery, options: VariantOptions):
        """``timeline`` variants whose timeline at step ``t`` depends on ``t mod P`` alone (not on the
        day's scene nor its length): the :class:`~dtlab.envs.timeline.Timeline` of steps ``0 .. P -
        1`` of a pass (what an exported policy carries, docs/export.md); ``None``: no such period."""
        return None

    def export_data(self, options: VariantOptions, geometry) -> dict | None:
        """What an exported policy needs to compute this variant's agent inputs beyond the
        lookahead image, the SOC and the timeline (docs/export.md): ``{"kind": "cells", "arrays":
        {...}}`` (a pointing-cell grid, written as the export's ``cells.npz``) or ``{"kind":
        "formation", ...}`` (a formation's satellites and their shared-target rule, in
        ``spec.json``); ``None``: the agent state is ``(t, SOC)``."""
        return None

    def shifted(self, options: VariantOptions, lag: int) -> VariantOptions:
        """Profile variants: the options of a pass that starts ``lag`` steps later on the orbit
        (the default: ``options``, a timeline that does not depend on when the pass starts)."""
        return options

    def satellite_options(self, options: VariantOptions, i: int) -> VariantOptions:
        """Formation variants: the single-satellite variant's options satellite ``i`` flies
        (the default: the base problem's)."""
        return get("base").Options()

    def satellite_recharge(self, tables, battery, options: VariantOptions, i: int):
        """Formation variants: satellite ``i``'s recharge per step of its pass (``None``: the battery's)."""
        return None

    def plays_as(self, name: str, extensions: bool = False) -> bool:
        """Whether a decision maker written for the variant ``name`` makes this variant's decisions:
        this is ``name``, or (with ``extensions``) a variant that extends ``name``."""
        lineage = self.lineage()
        return name in (lineage if extensions else lineage[:1])

    def lineage(self) -> tuple[str, ...]:
        """This variant's name, then those it extends (nearest first)."""
        out, v = [self.name], self
        while v.extends is not None:
            out.append(v.extends)
            v = get(v.extends)
        return tuple(out)

    def __repr__(self) -> str:
        return f"<variant {self.name}>"


class ComposedOptions(VariantOptions):
    """Options of a composed variant (:class:`ComposedVariant`): every field of its two parts.

    :meth:`parts` gives the two parts' own options; an attribute neither dataclass has is looked
    up on the parts (a formation's ``max_lag``)."""

    part_classes: ClassVar[tuple] = ()

    def check(self) -> None:
        values = {n: getattr(self, n) for n in self.option_names()}
        parts = tuple(cls(**{n: values[n] for n in cls.option_names()}) for cls in self.part_classes)
        object.__setattr__(self, "_parts", parts)
        for part in parts:  # values a part completed (a formation's default lags) are the composed ones
            for n in part.option_names():
                object.__setattr__(self, n, getattr(part, n))

    def parts(self) -> tuple:
        """The options of the formation and of the profile."""
        return self.__dict__["_parts"]

    def check_battery(self, battery) -> None:
        for part in self.parts():
            part.check_battery(battery)

    @classmethod
    def infer(cls, values: dict) -> dict:
        for part in cls.part_classes:
            values = part.infer(values)
        return values

    @classmethod
    def complete(cls, values: dict, given: dict) -> dict:
        for part in cls.part_classes:
            values = part.complete(values, given)
        return values

    def __reduce__(self):  # the class is made at run time: pickle by variant name and values
        return (_composed, (self.variant, {n: getattr(self, n) for n in self.option_names()}))

    def __getattr__(self, name: str):
        parts = self.__dict__.get("_parts")
        if parts is None or name.startswith("__"):
            raise AttributeError(name)
        for part in parts:
            if hasattr(part, name):
                return getattr(part, name)
        raise AttributeError(f"{type(self).__name__!r} has no attribute {name!r}")


def _composed(name: str, values: dict) -> "ComposedOptions":
    return get(name).Options(**values)


class ComposedVariant(Variant):
    """A formation variant flown over a profile variant: ``constellation+eclipse`` (docs/variants.md).

    The formation (``Variant.formation``: several satellites per row) takes from the profile
    (``Variant.profile``: a timeline over the base problem) each satellite's timeline, shifted by
    its lag (:meth:`Variant.shifted`): satellite ``i`` of a constellation crosses the eclipse
    ``L_i`` steps later. Everything else is the formation's.
    """

    def __init__(self, formation: Variant, profile: Variant):
        if not formation.formation or not profile.profile:
            raise OptionError(f"variant {formation.name}+{profile.name}: a composed variant is a formation variant "
                              f"(constellation) over a profile variant (eclipse)")
        clash = set(formation.Options.option_names()) & set(profile.Options.option_names())
        if clash:
            raise OptionError(f"variants {formation.name} and {profile.name} share options {sorted(clash)}")
        self.formation_variant, self.profile_variant = formation, profile
        self.name = f"{formation.name}+{profile.name}"
        fields_ = [(f.name, f.type, field(default=f.default, metadata=f.metadata))
                   for cls in (formation.Options, profile.Options) for f in dataclasses.fields(cls)]
        opts = dataclasses.make_dataclass(f"{formation.Options.__name__}{profile.Options.__name__}", fields_,
                                          bases=(ComposedOptions,), frozen=True)
        opts.variant = self.name
        opts.part_classes = (formation.Options, profile.Options)
        self.Options = opts
        self.summary = f"{formation.summary}, {profile.summary}"
        self.provides = formation.provides
        self.multi_agent = formation.multi_agent
        self.needs_scene = True
        self.extends = formation.name
        self.observations = formation.observations
        self.info_keys = formation.info_keys

    def satellite_options(self, options, i: int):
        f, p = options.parts()
        return self.profile_variant.shifted(p, int(f.lags[i]))

    def satellite_recharge(self, tables, battery, options, i: int):
        f, p = options.parts()
        return self.profile_variant.timeline(tables, battery, p, int(f.lags[i])).recharge

    def periodic_timeline(self, battery, options):
        """Satellite 0's period of the profile (each satellite ``i`` reads it ``lags[i] - lags[0]``
        steps on: :meth:`export_data`'s ``timeline_offsets``); ``None`` when the profile has no period."""
        return self.profile_variant.periodic_timeline(battery, self.satellite_options(options, 0))

    def export_data(self, options, geometry):
        f, _p = options.parts()
        data = self.formation_variant.export_data(f, geometry)
        if data is not None and data.get("kind") == "formation":
            data = {**data, "timeline_offsets": [int(x) - int(f.lags[0]) for x in f.lags]}
        return data

    def make_world(self, pool, batch_size, options, **kw):
        from dtlab.envs.battery import Battery

        battery = kw.get("battery") or Battery()
        return self.formation_variant.make_world(
            pool, batch_size, options, recharge_of=lambda d, i: self.satellite_recharge(pool.tables[d], battery, options, i),
            **kw)


_REGISTRY: dict[str, Variant] = {}
_DISCOVERED = False
#: the variants in the order the CLI and the docs list them (others follow, sorted)
ORDER = ("base", "slew", "constellation", "eclipse")


def register(variant: Variant) -> Variant:
    """Add a variant defined outside this package (``ValueError`` when its name is taken)."""
    _discover()
    if variant.name in _REGISTRY and _REGISTRY[variant.name] is not variant:
        raise ValueError(f"a variant named {variant.name!r} is already registered")
    _REGISTRY[variant.name] = variant
    return variant


def _discover() -> None:
    global _DISCOVERED
    if _DISCOVERED:
        return
    _DISCOVERED = True
    for mod in pkgutil.iter_modules(__path__):
        if mod.name.startswith("_"):
            continue
        v = getattr(importlib.import_module(f"{__name__}.{mod.name}"), "VARIANT", None)
        if isinstance(v, Variant):
            _REGISTRY.setdefault(v.name, v)


def names() -> list[str]:
    """Every registered variant's name (``base`` first; composed ones are made on demand, :func:`get`)."""
    _discover()
    own = [n for n in _REGISTRY if "+" not in n]
    return [n for n in ORDER if n in own] + sorted(n for n in own if n not in ORDER)


def get(name: str) -> Variant:
    """The variant called ``name`` (:class:`OptionError` naming the known ones); ``A+B`` composes
    the formation variant ``A`` with the profile variant ``B`` (:class:`ComposedVariant`)."""
    _discover()
    if isinstance(name, str) and "+" in name and name not in _REGISTRY:
        a, _, b = name.partition("+")
        _REGISTRY[name] = ComposedVariant(get(a), get(b))
    try:
        return _REGISTRY[name]
    except (KeyError, TypeError):
        raise OptionError(f"unknown variant {name!r}; expected one of {names()} (or formation+profile: "
                          f"{', '.join(composable())})") from None


def composable() -> list[str]:
    """The composed variants the registered ones make (``constellation+eclipse``)."""
    return [f"{a}+{b}" for a in names() if get(a).formation for b in names() if get(b).profile]


def options(name: str = "base", **values) -> VariantOptions:
    """The options of variant ``name`` from keyword values (checked; unknown keys refused)."""
    return get(name).Options.from_mapping(values)


def of(opts) -> Variant:
    """The :class:`Variant` of an options object (``None``: the base problem)."""
    return get(name_of(opts))


def name_of(opts) -> str:
    """The variant name of an options object (``None``: ``base``)."""
    return "base" if opts is None else str(getattr(opts, "variant", opts))


def coerce(opts) -> VariantOptions:
    """``None`` or a variant name -> that variant's default options; options pass unchanged."""
    if isinstance(opts, VariantOptions):
        return opts
    return get(name_of(opts)).Options()


def from_section(doc: Any, where: str) -> VariantOptions:
    """The options of a config's ``variant:`` section (``None``: the base problem)."""
    if doc is None:
        return get("base").Options()
    if not isinstance(doc, dict) or "name" not in doc:
        raise OptionError(f"{where}: expected a mapping with 'name' (one of {', '.join(names())}) and the variant's options")
    opts = {k: v for k, v in doc.items() if k != "name"}
    try:
        return get(doc["name"]).Options.from_mapping(opts, where)
    except OptionError as exc:
        raise OptionError(exc if str(exc).startswith(where) else f"{where}: {exc}") from None


# ----------------------------------------------------------------------------------------------
# the command line
# ----------------------------------------------------------------------------------------------
def _flag(name: str, opt: Opt) -> str:
    return opt.flag or "--" + name.replace("_", "-")


def _arg_type(variant: str, name: str, opt: Opt):
    def parse(text: str):
        try:
            if opt.kind == "ints":
                v = [int(x) for x in text.split(",")]
            elif opt.kind == "int":
                v = int(text)
            else:
                v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {opt.describe()}, got {text!r}") from None
        probe = VariantOptions._in_range(opt, v) if opt.kind != "ints" else all(VariantOptions._in_range(opt, x) for x in v)
        if (opt.kind == "float" and not np.isfinite(v)) or not probe or (opt.odd and v % 2 == 0):
            raise argparse.ArgumentTypeError(f"expected {opt.describe()}, got {text!r}")
        return v

    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--variant`` and every variant's option flags (their help and types from the dataclasses)."""
    parser.add_argument("--variant", choices=[*names(), *composable()], default=None,
                        help="problem variant (default: the config's; base for configs/reproduce.yaml): "
                             + "; ".join(f"{n}: {get(n).summary}" for n in names()))
    for n in names():
        fields = get(n).Options.option_fields()
        if not fields:
            continue
        group = parser.add_argument_group(f"{n} variant options")
        for name, opt, default in fields:
            dest = f"variant_{n}_{name}"
            shown = _fmt(list(default)) if isinstance(default, tuple) else default
            help_ = f"{opt.help} (default {shown})" if default is not None else opt.help
            if opt.kind == "bool":
                group.add_argument(opt.flag or f"--no-{name.replace('_', '-')}", dest=dest, action="store_false", default=None,
                                   help=help_)
            else:
                group.add_argument(_flag(name, opt), dest=dest, type=_arg_type(n, name, opt), default=None, help=help_,
                                   metavar={"int": "N", "float": "X", "ints": "A,B,..."}[opt.kind])


def arguments_given(args: argparse.Namespace) -> list[str]:
    """The variant flags given on the command line (``--variant`` and any variant's option flags),
    as their ``args`` names; empty when the config's variant stands."""
    given = ["variant"] if getattr(args, "variant", None) is not None else []
    for n in names():
        for opt_name, _opt, _ in get(n).Options.option_fields():
            if getattr(args, f"variant_{n}_{opt_name}", None) is not None:
                given.append(f"variant_{n}_{opt_name}")
    return given


def from_arguments(args: argparse.Namespace, default: VariantOptions | None = None) -> VariantOptions:
    """The options ``--variant`` and the option flags give, on top of ``default`` (the config's)
    when it is of the same variant; a flag of another variant is an :class:`OptionError`."""
    default = coerce(default)
    name = getattr(args, "variant", None) or default.variant
    given = {}
    for n in names():
        for opt_name, opt, _ in get(n).Options.option_fields():
            v = getattr(args, f"variant_{n}_{opt_name}", None)
            if v is None:
                continue
            if n not in name.split("+"):  # a composed variant takes the options of its parts
                flag = _flag(opt_name, opt) if opt.kind != "bool" else (opt.flag or "--no-" + opt_name.replace("_", "-"))
                raise OptionError(f"{flag} is an option of another variant ({n}), not of --variant {name} "
                                  f"({get(name).Options.allowed()})")
            given[opt_name] = v
    base = default.as_dict() if default.variant == name else {}
    return get(name).Options.from_mapping(get(name).Options.complete({**base, **given}, given))

