"""The measured-roll gain of ``predictive_llt`` (``PredictiveTuning.roll_gain_correction``; docs/predictive_llt.md,
"Fifth round").

``adaptive_llt``'s LLT_B departs from its straight-line value with a per-run gain error (the c.g. height its
quasi-static model cannot see). Eq. 22 on the roll the gyro measures, y = 2 K_φs,r φ / (T F) + 2 z_r (a_y − a_y,0 −
g φ) / (g T), reads the suspension's moment instead and needs no c.g. height. ``MeasuredRollGain`` keeps:

- the raw gyro integrated over every sample (``integrate``);
- on the straight samples of the first straight (until the first sample off it once ``min_straight`` are in), their
  count and the sums of the rate, the integral and the time: the gyro bias is the mean rate there, and the roll φ
  is the integral less its straight-line mean and less that bias times the time from the straight's mean time (a
  settled straight: the roll is then its static value). Later straights are left out: after a lane change the
  trailer still swings in roll (with an exact gyro they would move the bias by 0.57 mrad/s, s.d. over the tuning
  lane changes, against 0.05 at the end of the first straight);
- α, the least-squares ratio of the departure D to y, α = (W / κ + Σ D y) / (W + Σ y²), over the samples off the
  straight with ``learn_llt`` ≤ |D| < ``learn_max_llt``; the scale 1 / (κ α), held in ``scale_range``.
"""

from __future__ import annotations

import math

import numpy as np

from .nominal import NominalParams

__all__ = ["MeasuredRollGain"]


class MeasuredRollGain:
    """The state and the update of the measured-roll gain (module docstring). ``eq22`` is eq. 22's row on
    [a_A, a_B, φ, φ̇] (``predictive_llt.steer_model``'s C)."""

    def __init__(
        self,
        params: NominalParams,
        eq22: np.ndarray,
        *,
        kappa: float,
        prior_weight: float,
        learn_llt: float,
        learn_max_llt: float,
        scale_range: tuple[float, float],
        min_straight: int,
    ):
        self.params, self.eq22 = params, eq22
        self.kappa, self.prior_weight = kappa, prior_weight
        self.learn_llt, self.learn_max_llt = learn_llt, learn_max_llt
        self.scale_range, self.min_straight = scale_range, min_straight
        self.roll_int = 0.0  # the raw gyro integrated since the first sample (rad)
        self.rate = math.nan  # the last confirmed raw roll rate (rad/s)
        self.straight_sums = np.zeros(4)  # straight samples: n, Σ rate, Σ roll_int, Σ t
        self.calibrated = False  # the first straight is over: the bias and the roll's reference are fixed
        self._sdy = 0.0
        self._syy = 0.0
        self.alpha = 1.0 / kappa
        self.scale = 1.0
        self.measured_llt = math.nan
        self.base = math.nan  # the last LLT_B returned by ``update``: the one the prediction starts from
        self.gyro_bias_radps = math.nan

    def integrate(self, rate: float, dt: float) -> None:
        """One sample's raw roll rate (``nan``: none; the last one bridges the gap) over the step ``dt``."""
        if math.isfinite(rate):
            self.rate = rate
        if math.isfinite(self.rate):
            self.roll_int += self.rate * dt

    def update(self, t: float, llt_b: float, b0: float, da: float, load_n: float, straight: bool, valid: bool) -> float:
        """The LLT_B the prediction starts from: ``b0`` (the straight-line value) plus the departure
        ``llt_b`` − ``b0`` times the scale; ``llt_b`` itself until the gyro bias is measured."""
        p, rs = self.params, self.straight_sums
        if straight and not self.calibrated and math.isfinite(self.rate):
            rs += (1.0, self.rate, self.roll_int, t)
        elif not straight and rs[0] >= self.min_straight:
            self.calibrated = True
        d = llt_b - b0
        if rs[0] < self.min_straight:
            self.base = llt_b
            return llt_b
        n = rs[0]
        self.gyro_bias_radps = bias = rs[1] / n
        phi = (self.roll_int - rs[2] / n) - bias * (t - rs[3] / n)
        f = load_n if math.isfinite(load_n) else p.rear_load_static_n
        y = self.eq22[2] * (p.rear_load_static_n / f) * phi + self.eq22[1] * (da - p.g_mps2 * phi)
        self.measured_llt = b0 + y / self.kappa
        if not straight and valid and self.learn_llt <= abs(d) < self.learn_max_llt:
            self._sdy += d * y
            self._syy += y * y
        w = self.prior_weight
        self.alpha = (w / self.kappa + self._sdy) / (w + self._syy)
        lo, hi = self.scale_range
        scale = 1.0 / (self.kappa * self.alpha) if self.alpha > 0 else hi
        self.scale = min(hi, max(lo, scale))
        self.base = b0 + self.scale * d
        return self.base
