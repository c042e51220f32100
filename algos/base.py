"""The interfaces every method implements: what a planner sees of a day, the planner, the learner.

Planner contract (docs/learners.md). A :class:`Planner` is a policy over batched observations of
a world (:meth:`Planner.act`, after :meth:`Planner.bind` to the days it will play). Where the
agent state is small (``t, SOC`` in the base problem, ``t, SOC, cell`` in the slew variant) it may
also give its decision at every state of a day as an *action table* (:meth:`Planner.action_table`)
or play a day itself through the step rule (:meth:`Planner.play`): the exact, fast path that
evaluation takes where it exists, with the same numbers as a rollout of :meth:`Planner.act`
through the world (:mod:`dtlab.algos.evaluate`).

Learner contract: see :mod:`dtlab.algos.trainer` (the one trainer loop).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from dtlab.envs import variants
from dtlab.envs.battery import Battery
from dtlab.envs.scene import Scene
from dtlab.envs.tables import SceneTables
from dtlab.envs.timeline import Timeline


def variant_name(variant) -> str:
    """The name of a variant's options object (``None``: ``"base"``)."""
    return variants.name_of(variant)


@dataclass
class DayInput:
    """What a planner may look at for one day.

    Attributes:
        tables: the per-step tables (ground track at ``tables.track_col``).
        battery: the battery rule.
        day_seed: seed of stochastic planners for this day (e.g. random, stochastic BC).
        scene: the scene pixels (image inputs and variants that need them); may be ``None``.
        name: day label for reports.
        variant: the variant's options (:mod:`dtlab.envs.variants`; ``None`` is the base problem).
    """

    tables: SceneTables
    battery: Battery
    day_seed: int = 0
    scene: Scene | None = None
    name: str = "day"
    variant: Any = None

    def __post_init__(self) -> None:
        self.variant = variants.coerce(self.variant)
        self.variant.check_battery(self.battery)

    @property
    def T(self) -> int:
        """Steps in the day."""
        return self.tables.T

    def timeline(self, lag: int = 0) -> Timeline:
        """The :class:`~dtlab.envs.timeline.Timeline` of this day's pass (``timeline`` variants;
        cached on the tables). ``lag``: the pass starts ``lag`` steps later on the orbit."""
        key = ("timeline", self.variant, self.battery, int(lag))
        cache = self.tables._cache
        if key not in cache:
            cache[key] = variants.of(self.variant).timeline(self.tables, self.battery, self.variant, int(lag))
        return cache[key]


def as_day(day, battery: Battery, variant=None) -> DayInput:
    """``day`` as a :class:`DayInput`: a ``DayInput`` passes unchanged; bare ``SceneTables`` (or a
    benchmark ``Day``) become a day of ``variant`` (default: the base problem) with ``battery``."""
    if isinstance(day, DayInput):
        return day
    return DayInput(getattr(day, "tables", day), battery, 0, getattr(day, "scene", None), getattr(day, "name", "day"), variant)


class Planner(ABC):
    """A method's decisions on days (see the module docstring).

    Subclasses implement at least one of :meth:`action_table` (the default :meth:`bind` /
    :meth:`act` then read it) or :meth:`bind` + :meth:`act`.
    """

    #: stable method name (CLI ``--method``)
    name: str = "planner"
    #: which reach the planner samples with: ``nadir`` | ``lateral`` | ``disk``
    capability: str = "disk"
    #: whether the planner needs ``DayInput.scene`` (image inputs)
    needs_scene: bool = False
    #: the name of the variant whose decisions it makes (:mod:`dtlab.envs.variants`)
    variant: str = "base"
    #: world observations :meth:`act` reads (``day`` and ``t`` are always produced)
    observations: tuple[str, ...] = ("soc_level",)
    #: the observations that index an action table after ``(day, t)`` (a slew table also takes ``cell``)
    table_keys: tuple[str, ...] = ("soc_level",)
    #: it also plays every variant that extends its own (it reads all it needs from the days)
    plays_extensions: bool = False

    def plays(self, options) -> bool:
        """Whether it makes the decisions of the variant of ``options`` (its own, or one that extends
        its own when :attr:`plays_extensions`)."""
        return variants.get(variants.name_of(options)).plays_as(self.variant, self.plays_extensions)

    # ---- exact fast paths
    def action_table(self, day: DayInput) -> np.ndarray | None:
        """The decision at every state of ``day``: ``(T, n_soc, ...) int8`` indexed by
        :attr:`table_keys` (base: ``(T, n_soc)``, 1 = sample; slew: ``(T, n_soc, P)`` codes
        ``move * 2 + sample``). ``None``: this planner has no table."""
        return None

    def play(self, day: DayInput):
        """Play ``day`` itself through the step rule: ``(total, mix (4,), cells moved)``, or ``None``
        (the default: evaluation then replays :meth:`action_table`, if there is one)."""
        return None

    # ---- the policy over observations
    def bind(self, days: Sequence[DayInput]) -> None:
        """Prepare :meth:`act` for a world over ``days`` (its ``day`` observation indexes them).

        The default stacks the days' action tables.
        """
        tables = [self.action_table(d) for d in days]
        if any(t is None for t in tables):
            raise TypeError(f"planner {self.name!r} has neither action tables nor its own bind/act")
        lengths = [t.shape[0] for t in tables]
        out = np.zeros((len(tables), max(lengths) + 1, *tables[0].shape[1:]), dtype=np.int8)
        for i, t in enumerate(tables):
            out[i, : t.shape[0]] = t
        self._bound_tables = out

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Actions ``(B,) int64`` for a batch of observations (after :meth:`bind`).

        The default reads the bound action tables at ``(day, t, *table_keys)``.
        """
        return self._bound_tables[(obs["day"], obs["t"], *(obs[k] for k in self.table_keys))].astype(np.int64)

    def required_observations(self) -> tuple[str, ...]:
        """Observations a world must produce for :meth:`act`."""
        keys = ("day", "t", *self.observations)
        if type(self).act is Planner.act:
            keys += self.table_keys
        return tuple(dict.fromkeys(keys))

    def save(self, path: str | Path) -> None:  # pragma: no cover - overridden by learned planners
        """Write the planner's parameters (learned planners override this)."""
        raise TypeError(f"planner {self.name!r} has no parameters to save")


# ----------------------------------------------------------------------------------------------
# learners
# ----------------------------------------------------------------------------------------------
@dataclass
class TrainContext:
    """What a learner factory gets besides its params.

    Attributes:
        train_days / val_days: day objects (benchmark ``Day``, ``DayInput`` or ``SceneTables``);
            use :func:`dtlab.algos.trainer.day_input` to read them uniformly. Never test days.
        battery: the battery rule.
        seed: the run's seed (learners derive every RNG from it).
        run_dir: the run folder (learners may write scratch files there).
        device: torch device string for learners that use one.
        progress: whether progress bars are wanted.
        scenario: ``cloud`` | ``storm`` when known (label for envs built over the days).
        variant: the variant's options (:mod:`dtlab.envs.variants`; ``None``: the base problem).
    """

    train_days: list
    val_days: list
    battery: Battery
    seed: int = 0
    run_dir: Path | None = None
    device: str = "cpu"
    progress: bool = False
    scenario: str | None = None
    variant: Any = None

    def __post_init__(self) -> None:
        self.variant = variants.coerce(self.variant)
        self.variant.check_battery(self.battery)


class Learner(ABC):
    """A trainable method (the contract: :mod:`dtlab.algos.trainer`)."""

    #: method name (the config's ``method``)
    name: str = "learner"
    #: extension of the model file the planner is saved to
    model_suffix: str = ".pt"
    #: length of a finite data source in batches, when known (else ``None``)
    total_batches: int | None = None

    @property
    def planner_name(self) -> str:
        """The :mod:`dtlab.algos.registry` method that loads the model file (default: :attr:`name`)."""
        return self.name

    @abstractmethod
    def batches(self) -> Iterator[Any]:
        """The data source, from the learner's current position."""

    @abstractmethod
    def update(self, batch: Any) -> dict[str, float]:
        """Consume one batch; returns scalar metrics."""

    def frames(self, batch: Any) -> int:
        """Environment transitions in ``batch`` (0 when the notion does not apply)."""
        n = getattr(batch, "numel", None)
        return int(n()) if callable(n) else 0

    @abstractmethod
    def planner(self) -> Planner:
        """The current policy as an independent :class:`Planner` snapshot."""

    @abstractmethod
    def state_dict(self) -> dict:
        """Everything needed to resume."""

    @abstractmethod
    def load_state_dict(self, state: dict) -> None:
        """Inverse of :meth:`state_dict`."""

    def load_planner(self, path: Path, variant=None) -> Planner | None:
        """Read a model file written by ``planner().save``; ``None`` (the default): the trainer
        reads it with the registry's loader of :attr:`planner_name`."""
        return None

    def summary(self) -> dict:
        """Extra facts for ``summary.json`` (e.g. state coverage)."""
        return {}

    def close(self) -> None:
        """Release resources (collectors, worker processes)."""
