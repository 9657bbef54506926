"""How much of each measurement the benchmark takes (``BenchSizes``: ``FULL``, ``QUICK``) and its one error."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from testbed.errors import TestbedError

__all__ = ["BenchError", "BenchSizes", "FULL", "QUICK"]


class BenchError(TestbedError, RuntimeError):
    """A measurement that could not be taken (a run failed, a campaign run failed)."""


@dataclass(frozen=True)
class BenchSizes:
    """How much of each measurement to take. ``FULL`` for the figures, ``QUICK`` for the smoke test.

    Durations in simulated seconds; ``*_steps`` in physics steps. The vehicle is ``loading`` at
    ``speed_kmh``: 60 km/h, inside the paper's 40–100 km/h, where the full-load double lane change
    stays upright for its 15 s (a rollover would shorten the run: ``run_bench`` warns if one happens).
    """

    loading: str = "full"
    speed_kmh: float = 60.0
    dt_s: float = 0.001
    step_settle_s: float = 1.0  # settling of the A/B vehicle before its saved state
    step_block_steps: int = 300  # steps per A or B block (≥ 30: p.restoreState puts the saved
    # contacts back into manifolds that may still hold the last
    # block's points, unless these have moved out of reach)
    step_repeats: int = 7  # A B C triples
    loop_duration_s: float = 3.0  # each C run: recorded ...
    loop_settle_s: float = 1.0  # ... and settling
    realtime_duration_s: float = 15.0  # the real-time-factor run (a paper run: 15 s + 2 s settling)
    realtime_settle_s: float = 2.0
    estimator_repeats: int = 20  # passes over the run's samples per estimator; the bench takes the best
    campaign_loadings: tuple[str, ...] = ("full", "upward")
    campaign_duration_s: float = 5.0
    campaign_settle_s: float = 2.0
    profile_duration_s: float = 2.0
    profile_settle_s: float = 0.5
    replay_repeats: int = 3
    call_repeats: int = 2000  # per PyBullet call in pybullet_call_costs

    def __post_init__(self) -> None:
        from testbed.vehicle.params import LOADINGS

        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("loading",):
                if v not in LOADINGS:
                    raise ValueError(f"loading must be one of {', '.join(LOADINGS)}, got {v!r}")
            elif f.name == "campaign_loadings":
                if isinstance(v, str) or not v or any(x not in LOADINGS for x in v):
                    raise ValueError(f"campaign_loadings must be a non-empty list of loadings, got {v!r}")
                object.__setattr__(self, f.name, tuple(v))
            elif f.type in ("int",):
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ValueError(f"{f.name} must be a positive integer, got {v!r}")
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{f.name} must be a positive number, got {v!r}")


FULL = BenchSizes()
QUICK = BenchSizes(
    step_settle_s=0.05,
    step_block_steps=50,
    step_repeats=2,
    loop_duration_s=0.05,
    loop_settle_s=0.05,
    realtime_duration_s=0.2,
    realtime_settle_s=0.1,
    estimator_repeats=1,
    campaign_loadings=("full",),
    campaign_duration_s=0.1,
    campaign_settle_s=0.05,
    profile_duration_s=0.05,
    profile_settle_s=0.05,
    replay_repeats=1,
    call_repeats=20,
)
