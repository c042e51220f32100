"""The per-step data of one satellite's pass that the battery rule and the observations read.

A single-satellite variant whose agent state is ``(t, SOC)`` (the base problem and variants that
change only the battery profile or the knowledge, docs/variants.md) gives each day a
:class:`Timeline`: the recharge of every step, a small per-step *context* index that tabular
learners add to their state, and extra per-step features that feature learners append to
theirs. The base problem's timeline is uniform (the battery's recharge at every step, context 0,
no extra features), and every algorithm written over timelines reduces to the paper's exactly on
it. Variants are therefore data here, not code paths.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Timeline:
    """Per-step data of one pass of ``T`` steps (module docstring).

    Attributes:
        recharge: ``(T,) int64``: SOC (percent) the battery gains in the step taken at ``t``.
        context: ``(T,) int64`` in ``0 .. n_context - 1``: the state index tabular learners
            add at ``t`` (``0`` everywhere in the base problem).
        n_context: number of context values (1 in the base problem).
        extras: ``(T, k) float32`` in ``[0, 1]``: features appended to the 13 scene features at ``t``.
        extra_names: the ``k`` names of those features.
        uniform: the base problem's timeline (constant recharge, one context, no extras).
    """

    recharge: np.ndarray
    context: np.ndarray
    n_context: int = 1
    extras: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    extra_names: tuple[str, ...] = ()
    uniform: bool = False

    def __post_init__(self) -> None:
        T = self.recharge.shape[0]
        if self.recharge.shape != (T,) or self.context.shape != (T,):
            raise ValueError(f"timeline: recharge and context must be (T,), got {self.recharge.shape} / {self.context.shape}")
        if self.extras.shape != (T, len(self.extra_names)):
            raise ValueError(f"timeline: extras must be (T, {len(self.extra_names)}), got {self.extras.shape}")
        if T and (self.context.min() < 0 or self.context.max() >= self.n_context):
            raise ValueError(f"timeline: context must lie in 0 .. {self.n_context - 1}")
        if T and self.recharge.min() < 0:
            raise ValueError("timeline: recharge must be >= 0")

    @property
    def T(self) -> int:
        return int(self.recharge.shape[0])

    @property
    def n_extras(self) -> int:
        return len(self.extra_names)

    @classmethod
    def constant(cls, T: int, battery) -> "Timeline":
        """The base problem's timeline of ``T`` steps: the battery's recharge, context 0, no extras."""
        return cls(np.full(T, int(battery.recharge), dtype=np.int64), np.zeros(T, dtype=np.int64), 1,
                   np.zeros((T, 0), dtype=np.float32), (), True)

    def padded(self, n: int) -> "Timeline":
        """The timeline extended to ``n >= T`` steps (the tail: the last step's values; a pool's
        padding rows, where nothing is reachable)."""
        T = self.T
        if n == T:
            return self
        if n < T:
            raise ValueError(f"cannot pad a timeline of {T} steps to {n}")
        idx = np.minimum(np.arange(n), max(T - 1, 0))
        if T == 0:
            return Timeline(np.zeros(n, np.int64), np.zeros(n, np.int64), self.n_context,
                            np.zeros((n, self.n_extras), np.float32), self.extra_names, self.uniform)
        return Timeline(self.recharge[idx], self.context[idx], self.n_context, self.extras[idx], self.extra_names, self.uniform)


def cumulative_recharge(recharge: np.ndarray) -> np.ndarray:
    """``(T + 1,) int64``: ``R[t]`` = recharge of steps ``0 .. t - 1`` (``R[t + d] - R[t]`` is what
    ``d`` steps from ``t`` add)."""
    out = np.zeros(recharge.shape[0] + 1, dtype=np.int64)
    np.cumsum(recharge, out=out[1:])
    return out
