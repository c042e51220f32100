"""The two science scenarios of the paper: class names, rewards and class shares.

A scene pixel holds a class index: ``0`` low, ``1`` medium, ``2`` high science value, and
``NO_DATA = 255`` for pixels with no data (never rewarded). Rewards follow the paper (Section 4):
off = 0, low = 1, medium = 10, high = 100, identical in both scenarios.

Class shares are the paper's Table 2 *Random* column renormalised over the sampled steps (random
samples are taken at nadir, so they estimate the share of each class in the data).
"""

from __future__ import annotations

from dataclasses import dataclass


NO_DATA = 255
N_CLASSES = 3
VALID_VALUES = (0, 1, 2, NO_DATA)


@dataclass(frozen=True)
class Scenario:
    """One scenario: names of the three classes, their rewards and their share of the data."""

    name: str
    class_names: tuple[str, str, str]
    rewards: tuple[int, int, int]
    shares: tuple[float, float, float]



SCENARIOS: dict[str, Scenario] = {
    "cloud": Scenario(
        name="cloud",
        class_names=("cloud", "mid-cloud", "clear"),
        rewards=(1, 10, 100),
        shares=(0.678, 0.221, 0.101),
    ),
    "storm": Scenario(
        name="storm",
        class_names=("no storm", "rainy anvil", "convective core"),
        rewards=(1, 10, 100),
        shares=(0.9585, 0.04, 0.0015),
    ),
}


def get_scenario(name: str) -> Scenario:
    """Return the scenario called ``name`` or raise ``ValueError`` naming the valid ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; expected one of {sorted(SCENARIOS)}") from None
