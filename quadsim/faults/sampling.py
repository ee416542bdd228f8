"""Random fault schedules, one per episode, from a seeded distribution (for training and fault campaigns).

:class:`FaultDistribution` draws ``bias_gain`` actuator faults s_f = alpha s + beta: with probability
``probability`` an episode has between 1 and ``max_faults`` faulty channels, each with alpha uniform in
``alpha``, beta uniform in +-``beta_fraction`` of the paper's bias on that channel (beta = [2 N, 0.3, 0.15,
0.1 N m], §VI) and an onset uniform in ``onset`` (s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.faults.schedule import FaultSchedule
from quadsim.faults.spec import Channel, ChannelGroup, FaultSpec

__all__ = ["PAPER_BETA", "FaultDistribution"]

#: The paper's actuator biases (N, N m), scenarios 1 and 2.
PAPER_BETA = {"T": 2.0, "tau_phi": 0.3, "tau_theta": 0.15, "tau_psi": 0.1}


@dataclass(frozen=True, kw_only=True)
class FaultDistribution:
    """Random actuator faults per episode; ``sample(rng)`` returns a :class:`~quadsim.faults.FaultSchedule`."""

    channels: tuple[str, ...] = ("T", "tau_phi", "tau_theta", "tau_psi")
    probability: float = 0.5
    max_faults: int = 2
    alpha: tuple[float, float] = (0.5, 1.0)
    beta_fraction: float = 1.0
    onset: tuple[float, float] = (10.0, 80.0)

    def __post_init__(self) -> None:
        parsed = tuple(Channel.parse(c, field_name="channels") for c in self.channels)
        if not parsed or any(c.group is not ChannelGroup.ACTUATOR for c in parsed):
            raise ValueError(
                f"FaultDistribution.channels must be actuator channels {list(PAPER_BETA)}, got {self.channels}"
            )
        object.__setattr__(self, "channels", tuple(c.value for c in parsed))
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"FaultDistribution.probability must lie in [0, 1], got {self.probability!r}")
        if not 1 <= self.max_faults <= len(parsed):
            raise ValueError(f"FaultDistribution.max_faults must lie in [1, {len(parsed)}], got {self.max_faults!r}")
        lo, hi = self.alpha
        if not (0.0 < lo <= hi < 2.0):
            raise ValueError(f"FaultDistribution.alpha must satisfy 0 < low <= high < 2, got {self.alpha}")
        if not (np.isfinite(self.beta_fraction) and self.beta_fraction >= 0):
            raise ValueError(f"FaultDistribution.beta_fraction must be finite and >= 0, got {self.beta_fraction!r}")
        t0, t1 = self.onset
        if not (0.0 <= t0 <= t1 and np.isfinite(t1)):
            raise ValueError(f"FaultDistribution.onset must satisfy 0 <= low <= high (s), got {self.onset}")

    def sample(self, rng: np.random.Generator) -> FaultSchedule:
        """One schedule drawn with ``rng`` (possibly empty)."""
        if rng.random() >= self.probability:
            return FaultSchedule((), name="random")
        count = int(rng.integers(1, self.max_faults + 1))
        chosen = rng.choice(len(self.channels), size=count, replace=False)
        faults = []
        for i in sorted(chosen):
            channel = self.channels[i]
            bound = self.beta_fraction * PAPER_BETA[channel]
            faults.append(
                FaultSpec(
                    target=channel,
                    onset=float(rng.uniform(*self.onset)),
                    alpha=float(rng.uniform(*self.alpha)),
                    beta=float(rng.uniform(-bound, bound)),
                )
            )
        return FaultSchedule(faults, seed=int(rng.integers(2**31)), name="random")
