"""The eclipse variant: the battery does not charge while the satellite is in Earth's shadow.

The orbit has a period of ``P`` steps (``orbit_steps``, default 5,928: 98.8 min at one step per
second), of which a fraction ``f`` (``eclipse_fraction``, default 0.36: a 705 km orbit at beta = 0)
is in eclipse; step ``t`` of a pass is in eclipse iff ``((t + phi) mod P) < round(f P)`` with
``phi`` the ``eclipse_phase``. The battery recharges ``eclipse_recharge`` (default 0) per step in
eclipse and its own recharge otherwise; everything else is the base problem (docs/eclipse.md).

The variant is data, not code: it gives each day a :class:`~dtlab.envs.timeline.Timeline` (the
recharge per step; a context of 2 x 4 values for tabular learners: the illumination and a coarse
bin of the steps to the next transition; two extra features: the illumination and the steps to
the next transition / ``P``) and plays on the base problem's world. ``f = 0`` is the base
problem exactly (a uniform timeline). Every base method plays it (it extends ``base``), and its
oracle is the base DP over the timeline's recharge. In a constellation satellite ``i`` crosses
the shadow ``L_i`` steps later (its phase is ``phi + L_i``; the ``lag`` of :meth:`EclipseVariant.timeline`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dtlab.envs.timeline import Timeline
from dtlab.envs.variants import OptionError, VariantOptions, option
from dtlab.envs.variants.base import BaseVariant

#: bins of the steps to the next transition in the tabular context (per illumination)
CONTEXT_BINS = 4
EXTRA_FEATURES = ("illumination", "to_transition")


@dataclass(frozen=True)
class EclipseOptions(VariantOptions):
    """Eclipse options (module docstring; docs/eclipse.md)."""

    variant = "eclipse"
    eclipse_fraction: float = option(0.36, "float", "share f of the orbit in Earth's shadow", low=0.0, high=1.0,
                                     high_open=True)
    orbit_steps: int = option(5928, "int", "orbit period P, steps (5928: 98.8 min at 1 s per step)", low=2)
    eclipse_phase: int = option(0, "int", "phase phi, steps: step t is in eclipse iff (t + phi) mod P < round(f P)")
    eclipse_recharge: int = option(0, "int", "recharge per step in eclipse, percent SOC (the battery's otherwise)", low=0,
                                   unit="% SOC")

    @property
    def eclipse_steps(self) -> int:
        """``round(f P)``: steps of each orbit in eclipse."""
        return int(round(self.eclipse_fraction * self.orbit_steps))

    def check_battery(self, battery) -> None:
        if battery.min_soc < battery.sample_cost - self.eclipse_recharge:
            raise OptionError(f"eclipse option eclipse_recharge {self.eclipse_recharge} breaks the battery rule: min_soc "
                              f"({battery.min_soc}) must be >= sample_cost - eclipse_recharge "
                              f"({battery.sample_cost - self.eclipse_recharge}) so that SOC never goes negative")

    def in_eclipse(self, t: np.ndarray, lag: int = 0) -> np.ndarray:
        """``(len(t),) bool``: whether steps ``t`` of a pass starting ``lag`` steps late are in eclipse."""
        return np.mod(np.asarray(t, dtype=np.int64) + self.eclipse_phase + lag, self.orbit_steps) < self.eclipse_steps


class EclipseVariant(BaseVariant):
    """The eclipse variant (module docstring): the base world over an eclipse timeline."""

    name = "eclipse"
    Options = EclipseOptions
    summary = "the battery does not charge in Earth's shadow (an orbit's eclipse)"
    extends = "base"
    profile = True

    def shifted(self, options: EclipseOptions, lag: int) -> EclipseOptions:
        """A pass ``lag`` steps later crosses the shadow ``lag`` steps later: phase ``phi + lag``."""
        return options.replace(eclipse_phase=options.eclipse_phase + int(lag))

    def timeline(self, tables, battery, options: EclipseOptions, lag: int = 0) -> Timeline:
        return self._timeline(tables.T, battery, options, lag)

    def periodic_timeline(self, battery, options: EclipseOptions) -> Timeline:
        """One orbit: step ``t`` of a pass is step ``t mod P`` of this timeline."""
        return self._timeline(options.orbit_steps, battery, options, 0)

    def _timeline(self, T: int, battery, options: EclipseOptions, lag: int) -> Timeline:
        P, E = options.orbit_steps, options.eclipse_steps
        if E == 0:  # no shadow: the base problem exactly
            return Timeline.constant(T, battery)
        u = np.mod(np.arange(T, dtype=np.int64) + options.eclipse_phase + lag, P)
        dark = u < E
        to_next = np.where(dark, E - u, P - u)  # steps until the illumination changes (1 .. phase length)
        length = np.where(dark, E, P - E)
        recharge = np.where(dark, options.eclipse_recharge, battery.recharge).astype(np.int64)
        bins = np.minimum(CONTEXT_BINS - 1, (CONTEXT_BINS * (to_next - 1)) // np.maximum(length, 1))
        context = (np.where(dark, 0, 1) * CONTEXT_BINS + bins).astype(np.int64)
        extras = np.stack([(~dark).astype(np.float32), (to_next / P).astype(np.float32)], axis=1)
        return Timeline(recharge, context, 2 * CONTEXT_BINS, extras, EXTRA_FEATURES, False)


VARIANT = EclipseVariant()
