"""The battery rule (docs/model.md): integer state of charge in percent.

``SOC`` lives in ``{0, ..., capacity}`` and starts at ``start_soc``. A sample is allowed only when
``SOC >= min_soc``. Each step ``SOC <- min(capacity, SOC - sample_cost * a + recharge)`` with
``a in {0, 1}`` (``recharge`` per step in variants that change the battery profile,
:mod:`dtlab.envs.timeline`); with the defaults a sample nets -4 and an idle step +1, so at most about one step
in five can be a sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dtlab.envs.limits import check_limit


@dataclass(frozen=True)
class Battery:
    """Battery parameters, all in integer percent of a full charge."""

    capacity: int = 100
    sample_cost: int = 5
    recharge: int = 1
    min_soc: int = 5
    start_soc: int = 100

    def __post_init__(self) -> None:
        for name in ("capacity", "sample_cost", "recharge", "min_soc", "start_soc"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise ValueError(f"battery {name} must be an integer (percent SOC), got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.capacity < 1:
            raise ValueError(f"battery capacity must be >= 1, got {self.capacity}")
        check_limit("capacity", self.capacity, "battery capacity")
        if self.sample_cost < 0 or self.recharge < 0:
            raise ValueError("sample_cost and recharge must be >= 0")
        if self.min_soc < self.sample_cost - self.recharge:
            raise ValueError(
                f"min_soc ({self.min_soc}) must be >= sample_cost - recharge ({self.sample_cost - self.recharge}) "
                "so that SOC never goes negative"
            )
        if not 0 <= self.start_soc <= self.capacity:
            raise ValueError(f"start_soc must be in [0, {self.capacity}], got {self.start_soc}")

    @property
    def n_soc(self) -> int:
        """Number of SOC levels (``capacity + 1``)."""
        return self.capacity + 1

    @property
    def rule(self) -> tuple[int, int, int]:
        """``(capacity, sample_cost, min_soc)``: the battery rule as the kernels take it (the
        recharge is the timeline's, per step: :mod:`dtlab.envs.timeline`)."""
        return (self.capacity, self.sample_cost, self.min_soc)
