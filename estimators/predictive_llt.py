"""``predictive_llt``: ``adaptive_llt`` with a rollover warning predicted from the driver's steering
(``docs/predictive_llt.md``).

A trailer's load transfer answers the steering late: steer angle → tractor yaw rate and lateral
acceleration → the trailer's lateral acceleration → the trailer's roll. In a fast lane change the steering
starts 1-1.5 s before a trailer wheel lifts, the trailer's own LLT only a few tenths of a second before. A
warning ≥ 1 s ahead must therefore come from the steering. This estimator keeps every estimate of
``adaptive_llt`` (LLT_A, LLT_B, their variances, the calibration; the values unchanged, bit for bit; LLT_B
flagged valid from the first straight sample, ``early_llt_b_valid``) and replaces its
``llt_b_pred`` by a prediction through a dynamic model of the NOMINAL vehicle driven by the
steering-angle sensor (``steering_wheel_angle_rad``):

1. road-wheel angle δ = (δ_SW − δ_SW,0) / ``STEERING_RATIO``, with the sensor offset δ_SW,0 learnt as the
   mean steering-wheel angle on the straights that ``adaptive_llt`` calibrates on;
2. the steady-state lateral acceleration of a single-track tractor with an understeer gradient,
   u = a_y,ss = v² δ / (L_A + K_us v²), L_A Table 2's tractor wheelbase;
3. a first-order lag to the tractor's lateral acceleration, τ_A ȧ_A = u − a_A, and a second one to the
   trailer's, τ_B ȧ_B = a_A − a_B (the trailer answers the tractor late);
4. the trailer roll of eq. 17 linearised with Table 2: (I_x + m_s h_r²) φ̈ + C_φs φ̇ + (K_φs − m_s g h_r) φ =
   m_s h_r a_B;
5. the model LLT_B by eq. 22: y = 2 K_φs,r φ / (T F_z,rear) + 2 z_r a_B / (g T).

Over the horizon the steering follows the **harmonic preview**: the sinusoid of ``steer_frequency_hz``
(0.15 Hz) through the steering's present value and rate, so that a lane change's first steer is not taken for
a sustained turn (with ``steer_frequency_hz`` = 0, the first version's preview: the rate extrapolated for
``steer_extrapolation_s``, then held). The model's states are propagated exactly (matrix exponential of the
augmented linear system). The prediction
at each horizon step h is the current LLT_B estimate plus the model's increment, scaled by a gain:
LLT_B(t + h) ≈ LLT_B(t) + G f(F) (y(t + h) − y(t)), y the model's LLT_B, with

- f(F) = ``load_gain``: the steady-state LLT_B per m/s² of eq. 17/22 at the sprung mass that the trailer's EBS
  axle-load signal ``trailer_axle_load_n`` implies, over Table 2's (1 when the signal is missing or
  implausible);
- G the **learnt roll gain**: the least-squares ratio of the LLT_B estimate's change from its straight-line
  value to the model's f(F) y, learnt online over the run with g_0 as its prior (weight ``gain_prior_weight``):
  it carries what the axle load cannot tell, the c.g. height (end of the tuning spirals: 0.86-0.94 for a low
  c.g., 1.23-1.45 for a high or heavy load, g_0 = 1.15).

``llt_b_pred`` is the value of largest magnitude over h ∈ [0, ``horizon_s``] (h = 0 is the estimate itself).

Without a steering signal (a stream without the field, or a sensor that never delivered) the prediction is
``adaptive_llt``'s own (the roll-only predictor). A single steering sample that jumps beyond any real
one-sample change is held until the next sample confirms it, like ``adaptive_llt``'s other inputs.

Every fitted value (K_us, τ_A, τ_B, g_0, ``steer_extrapolation_s``, ``horizon_s``, ``gain_prior_weight``) was
fitted on the tuning campaign (``campaigns/tuning.toml``) only, by ``testbed.experiment.predictive_tuning``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from .adaptive_llt import AdaptiveLLT, AdaptiveTuning
from .base import STEERING_RATIO, Estimate
from .kamnik2003 import expm_small
from .measured_roll import MeasuredRollGain
from .nominal import NominalParams

__all__ = ["ALARM_THRESHOLD", "PredictiveTuning", "PredictiveLLT", "load_gain", "steer_model", "steady_state_ay"]

ALARM_THRESHOLD = 0.99
"""The warning threshold θ on |``llt_b_pred``| chosen on the tuning campaign (``docs/predictive_llt.md``): among
the θ at which no clearly safe tuning run (true |LLT_B| < 0.8) alarms in either sensor profile while every
trailer-wheel lift and two-wheeling is warned ≥ 1 s ahead, the one with the fewest runs without a lift that
alarm (stage 4 of ``testbed.experiment.predictive_tuning``: 6 of 78). The prediction is clipped to ±1: θ = 0.99
reads "a wheel lift predicted". The estimator does not use it; the warning evaluation sweeps θ, and this is
the operating point we state."""


@dataclass(frozen=True)
class PredictiveTuning:
    """The steering predictor's values, each with its reason. Fitted values say so."""

    understeer_gradient_s2_per_m: float = 0.002
    """K_us of a_y,ss = v² δ / (L_A + K_us v²) (rad per m/s², i.e. s² rad/m): fitted on the tuning campaign's
    sensor signals (the measured yaw rate against the steering; grid 0-0.01, yaw-rate r.m.s. 0.0022 rad/s),
    ``testbed.experiment.predictive_tuning``. At 25 m/s, K_us v² = 1.25 m against L_A = 5.6 m."""
    tau_tractor_s: float = 0.25
    """τ_A, the tractor's lateral-acceleration lag behind its steady state (fitted with K_us, grid 0.05-1 s)."""
    tau_trailer_s: float = 0.65
    """τ_B, the trailer's lateral-acceleration lag behind the tractor's: fitted on the trailer IMU's a_y against
    the model's a_B + g φ (grid 0.05-1.5 s; r.m.s. 0.124 m/s²). It lumps the trailer's own lag, the
    articulation and the roll the linear model misses."""
    gain: float = 1.1491
    """g_0, the learnt gain's prior: least squares of the true LLT_B 1 s ahead less the estimate on f(F) × the model
    increment at 1 s (stage 3 of ``testbed.experiment.predictive_tuning``, tuning campaign; eq. 22's 0.39 per
    m/s² is short of the simulated trailer's). The first version fitted 1.1046 with a linear load term."""
    gain_load_slope: float = 0.0
    """g_1: an extra linear change of the gain per unit of F/F_nom − 1. 0: the load enters by the physical law
    ``load_gain`` instead (the first version fitted g_1 = 0.048 without it)."""
    gain_prior_weight: float = 3.0
    """W, the weight of g_0 as the learnt gain's prior, in units of Σ y² (y the model LLT_B now; a 2 s turn at
    y = 0.3 gives 1.8). The gain is learnt online as the least-squares ratio of the LLT_B estimate's change from
    its straight-line value to f(F) y: ``G = (W g_0 + Σ Δb f y) / (W + Σ (f y)²)``, over the valid samples off
    the straight with |LLT_B| < ``gain_learn_max_llt``: the roll gain of this trailer and load (its c.g.
    height, which the axle-load signal does not tell) against the nominal model's. Chosen from {1e9 (not
    learnt), 3, 1, 0.3} on the tuning set (stage 4)."""
    gain_learn_max_llt: float = 0.9
    """Samples with |LLT_B| at or above this do not teach the gain (the roll response is no longer linear)."""
    physical_load_gain: float = 1.0
    """1: the model's gain follows the axle-load signal by eq. 17/22 (``load_gain``: 0.86 of Table 2's at an
    empty trailer's 25 kN); 0: it does not. On the tuning set both warn alike (6 runs without a lift alarm at
    θ = 0.99 either way): kept for the physics, which the tuning set's lightest loading (47 kN) barely tests."""
    horizon_s: float = 1.5
    """The horizon over which the largest predicted |LLT_B| is taken: a warning ≥ 1 s ahead must look that far.
    Chosen from {1.2, 1.5, 2.0} s on the tuning set (stage 4)."""
    steer_extrapolation_s: float = 0.5
    """With ``steer_frequency_hz`` = 0 only: how long the steering's rate is extrapolated before the steering is
    held (the first version's fit from {0, 0.25, 0.5} s). A steering decaying after it (0.5-3 s) lost the 1 s
    lead on the tuning set."""
    steer_frequency_hz: float = 0.15
    """The steering preview over the horizon. 0: the rate is extrapolated for ``steer_extrapolation_s`` and the
    steering then held (the first version). f > 0: a **harmonic preview**, the steering continued as the
    sinusoid of frequency f through its present value and rate (ü = −(2π f)² u): a driver's steering returns,
    a lane change's first steer is not a sustained turn, and a slow ramp (a spiral) is still extrapolated.
    Chosen from {0, 0.1, 0.15, 0.2} Hz on the tuning set (stage 4): at 0.2 Hz the 1 s lead is lost (min
    0.53-0.73 s), at 0.1 Hz more runs alarm."""
    roll_damping_scale: float = 1.0
    """The model's roll damping over Table 2's C_φs. Table 2's value gives the linearised eq. 17 a damping ratio
    of 0.043 at 0.59 Hz: a fast lane change (0.4-0.5 Hz) rings the model's roll mode, which the simulated trailer
    does not (its LLT_B decays without overshoot). Fitted with τ_B on the tuning set's sensor signals (stage 2);
    1: Table 2's (the merged version)."""
    steer_frequency_observed: float = 0.0
    """1: the harmonic preview's frequency follows the observed steering, f = max(``steer_frequency_hz``, f_obs),
    f_obs = 1 / (2 T_half) of the last completed half-wave of the steering input u (from leaving the quiet band
    |u| < ``steer_quiet_mps2`` to re-entering it, with a peak |u| ≥ ``steer_halfwave_min_mps2`` between), held
    for ``steer_frequency_memory_s`` after it completed. The first half-wave of a manoeuvre has no observed
    frequency and keeps ``steer_frequency_hz``: a frequency read off the onset (a smooth step, whose rate grows
    faster than a sinusoid's) takes a lane change's first steer for a short one and loses the lead on the
    counter-steer. 0: off (the merged version)."""
    steer_lane_offset_m: float = 0.0
    """D > 0: the harmonic preview's frequency follows the steering's rate as a lane change of lateral offset D
    would: for a_y = A sin ωt over one period the offset is D = 2π A / ω² and the peak rate of a_y is J = A ω,
    so ω = (2π J / D)^(1/3); f = max(``steer_frequency_hz``, ω / 2π) with J the largest |u̇| of the current
    half-wave of u (from its leaving the quiet band), or the present |u̇| if larger (at a zero crossing). A fast
    steer is then a short one: its amplitude J / ω
    grows as J^(2/3), not as J. 0: off (the merged version). Chosen on the tuning set (stage 4)."""
    steer_quiet_mps2: float = 0.15
    """The quiet band of the steering input u = a_y,ss (m/s²) that marks a half-wave's ends: ~6 × the realistic
    steering sensor's noise in u at 90 km/h (not fitted)."""
    steer_halfwave_min_mps2: float = 0.5
    """A half-wave counts only if |u| reached this (m/s², 0.05 g): a steering correction does not (not fitted)."""
    steer_frequency_memory_s: float = 5.0
    """How long an observed frequency is held after its half-wave completed (s): a lane change's next half-wave
    follows within it; a later manoeuvre starts afresh (not fitted)."""
    steer_rate_tau_s: float = 0.1
    """Smoothing of the steering rate (after a median of three differences): one sample."""
    confirm_steer_rad: float = 0.2
    """A steering-wheel jump above this per sample (2 rad/s at 10 Hz, ~115°/s) waits for the next sample to
    confirm it: a glitch never reaches the model (the tuning logs' largest one-sample change is set in the docs)."""
    confirm_steer_extrapolated: float = 1.0
    """1: a jump must be confirmed only if it is beyond ``confirm_steer_rad`` of both the last value and the
    steering's linear extrapolation (last value plus its last one-sample change), instead of the last value
    only: the path follower steers up to 0.57 rad per sample (5.7 rad/s) in the tuning campaign's sine lane
    changes, which the plain rule held every other sample (a staircase whose rate alternates 0 and twice the
    real one), while their largest change of the one-sample change is 0.178 rad. 0: the plain rule (the merged
    version). Not fitted: a fix of that rule, measured on the tuning logs' sensor signals."""
    steer_preview_hold: float = 0.0
    """1: the prediction is the larger of two continuations of the steering over the horizon, the harmonic preview
    and rate-and-hold (its rate extrapolated for ``steer_extrapolation_s``, then held): the driver may return the
    wheel (a lane change) or hold it (a spiral's turn), and a lift either way is warned. 0: the harmonic preview
    alone (or rate-and-hold alone with ``steer_frequency_hz`` = 0). Tried in the fourth round on the tuning set
    (docs/predictive_llt.md): it warns every lifting spiral >= 1 s ahead at theta = 0.99 but alarms in the
    yaw-driven lane changes as rate-and-hold does (11 of 22 realistic runs without a lift, against 4): off."""
    roll_gain_correction: float = 0.0
    """1: the **measured-roll gain**. ``adaptive_llt``'s LLT_B departs from its straight-line value with a per-run gain
    error of s.d. 0.08 (the c.g. height its quasi-static model cannot see), which the warning's prediction inherits.
    Eq. 22 on the roll the gyro measures, y = 2 K_φs,r φ / (T F) + 2 z_r (a_y − a_y,0 − g φ) / (g T) with F the
    axle-load signal, reads the suspension's moment instead and needs no c.g. height (its ratio to the true
    departure is ``roll_gain_kappa`` within 0.02 with an exact gyro). The roll φ is the raw gyro integrated from the
    first sample, less its mean on the first straight and less the gyro bias measured there (the mean roll rate of
    its samples, which ``adaptive_llt`` calibrates on: the straight must be a settled one;
    ``estimators.measured_roll``). The ratio α of the departure D to y is learnt online by least squares, α = (W / κ
    + Σ D y) / (W + Σ y²) over the samples off the straight with ``roll_gain_learn_llt`` ≤ |D| <
    ``gain_learn_max_llt``, W = ``roll_gain_prior_weight``, and the prediction starts from the straight-line value
    plus D / (κ α) instead of ``adaptive_llt``'s LLT_B (the learnt steer gain G is then learnt on that too).
    ``llt_b`` itself is left as ``adaptive_llt``'s. 0: off (the merged version)."""
    roll_gain_kappa: float = 1.06
    """κ, the ratio of eq. 22 on the measured roll to the true LLT_B departure: 1.06, the mean ratio of the base's
    departure with κ = 1 to the truth's on the ideal tuning runs (docs/predictive_llt.md, fifth round)."""
    roll_gain_prior_weight: float = 1.0
    """W, the weight of α's prior 1 / κ in units of Σ y² (a 1 s stretch at y = 0.3 gives 0.9)."""
    roll_gain_learn_llt: float = 0.2
    """Departures |D| below this do not teach α (the ratio of two small numbers; not fitted: gain_spread's range)."""
    roll_gain_range: tuple[float, float] = (0.6, 1.6)
    """The correction 1 / (κ α) is held in this range (a gyro or axle-load signal gone wrong cannot blow it up)."""
    roll_gain_min_straight: int = 5
    """Straight samples needed before the gyro bias counts as measured (half a second at 10 Hz)."""
    steer_range_rad: float = 16.0
    """|δ_SW| above this is impossible (a heavy truck's steering wheel turns about ±2.5 turns, ±900°): rejected."""
    load_range_n: tuple[float, float] = (10000.0, 300000.0)
    """Plausible trailer axle-load signals (N): an empty trailer's axles carry ~3 t, a legal tandem ≤ 20 t."""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            for x in v if isinstance(v, tuple) else (v,):
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise ValueError(f"PredictiveTuning.{f.name} must be finite numbers, got {v!r}")
        for name in (
            "tau_tractor_s",
            "tau_trailer_s",
            "horizon_s",
            "steer_rate_tau_s",
            "confirm_steer_rad",
            "gain_prior_weight",
            "roll_damping_scale",
            "roll_gain_kappa",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"PredictiveTuning.{name} must be positive, got {getattr(self, name)!r}")
        for name in (
            "steer_extrapolation_s",
            "steer_frequency_hz",
            "steer_frequency_observed",
            "confirm_steer_extrapolated",
            "steer_preview_hold",
            "roll_gain_correction",
            "roll_gain_prior_weight",
            "roll_gain_learn_llt",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"PredictiveTuning.{name} must be >= 0, got {getattr(self, name)!r}")
        lo, hi = self.roll_gain_range
        if not 0 < lo <= 1 <= hi:
            raise ValueError(
                f"PredictiveTuning.roll_gain_range must satisfy 0 < lo <= 1 <= hi, got {self.roll_gain_range!r}"
            )
        if self.roll_gain_min_straight < 1:
            raise ValueError(
                f"PredictiveTuning.roll_gain_min_straight must be >= 1, got {self.roll_gain_min_straight!r}"
            )


def steady_state_ay(v_mps: float, delta_rad: float, wheelbase_m: float, understeer: float) -> float:
    """a_y,ss = v² δ / (L + K_us v²) (m/s²): the single-track vehicle's steady-state lateral acceleration."""
    return v_mps * v_mps * delta_rad / (wheelbase_m + understeer * v_mps * v_mps)


def steer_model(params: NominalParams, tuning: PredictiveTuning) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of the linear model ẋ = A x + B u, y = C x with x = [a_A, a_B, φ, φ̇], u = a_y,ss, y the model
    LLT_B of eq. 22 (module docstring)."""
    p = params
    j = p.roll_inertia_about_axis_kg_m2
    mh = p.sprung_mass_kg * p.cg_to_roll_axis_m
    k_eff = p.roll_stiffness_nm_per_rad - mh * p.g_mps2
    a = np.array(
        [
            [-1.0 / tuning.tau_tractor_s, 0.0, 0.0, 0.0],
            [1.0 / tuning.tau_trailer_s, -1.0 / tuning.tau_trailer_s, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, mh / j, -k_eff / j, -tuning.roll_damping_scale * p.roll_damping_nms_per_rad / j],
        ]
    )
    b = np.array([1.0 / tuning.tau_tractor_s, 0.0, 0.0, 0.0])
    c = np.array(
        [
            0.0,
            2.0 * p.roll_axis_height_m / (p.g_mps2 * p.track_m),
            2.0 * p.roll_stiffness_rear_nm_per_rad / (p.track_m * p.rear_load_static_n),
            0.0,
        ]
    )
    return a, b, c


def load_gain(params: NominalParams, axle_load_n: float) -> float:
    """The steady-state LLT_B per m/s² of the trailer's lateral acceleration at this axle load, relative to Table 2's
    (eq. 17 and 22 in steady state): φ / a = m_s h_r / (K_φs − m_s g h_r), y / a = 2 K_φs,r (φ / a) / (T F) +
    2 z_r / (g T), with the sprung mass scaled with the axle load (m_s = m_s,nom F / F_nom) and Table 2's c.g.
    height (the axle load does not tell it). ``nan`` or a non-positive load gives 1."""
    p = params
    if not (math.isfinite(axle_load_n) and axle_load_n > 0):
        return 1.0

    def per_a(f_n: float) -> float:
        mh = p.sprung_mass_kg * f_n / p.rear_load_static_n * p.cg_to_roll_axis_m
        phi = mh / (p.roll_stiffness_nm_per_rad - mh * p.g_mps2)
        return 2.0 * p.roll_stiffness_rear_nm_per_rad * phi / (p.track_m * f_n) + 2.0 * p.roll_axis_height_m / (
            p.g_mps2 * p.track_m
        )

    return per_a(axle_load_n) / per_a(p.rear_load_static_n)


def _augmented(a: np.ndarray, b: np.ndarray, ramp: bool) -> np.ndarray:
    """The 6 × 6 matrix of z = [x, u, w]: ẋ = A x + B u, u̇ = w (if ``ramp``), ẇ = 0."""
    m = np.zeros((6, 6))
    m[:4, :4] = a
    m[:4, 4] = b
    if ramp:
        m[4, 5] = 1.0
    return m


def _number(sample: Mapping[str, float], name: str, who: str) -> float:
    """The field as a float (``nan`` when absent); a value that is not a number raises, naming the field."""
    v = sample.get(name, math.nan)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"{who}: sample field {name!r} must be a number, got {v!r}")
    return float(v)


class PredictiveLLT(AdaptiveLLT):
    """``adaptive_llt`` with the steering-driven ``llt_b_pred`` (module docstring). ``model_llt`` is the model's
    LLT_B now, ``steer_offset_rad`` the learnt steering-wheel offset."""

    name = "predictive_llt"
    signals = ("llt_a", "llt_b")
    prediction_horizon_s = PredictiveTuning.horizon_s
    _sw_used: float | None
    _sw_pending: float | None
    _sw_d: float
    _sw_m: int
    _hw_start: float | None
    _hw_quiet_t: float | None
    _hw_peak: float
    _hw_rate: float

    def __init__(
        self,
        params: NominalParams | None = None,
        dt_s: float = 0.1,
        tuning: AdaptiveTuning | None = None,
        clip_llt: bool = True,
        predictive: PredictiveTuning | None = None,
        early_llt_b_valid: bool = True,
    ):
        """``early_llt_b_valid`` (default True): flag LLT_B valid from the first straight sample (``step``); False
        keeps ``adaptive_llt``'s validity."""
        self.predictive = predictive if predictive is not None else PredictiveTuning()
        self.early_llt_b_valid = bool(early_llt_b_valid)
        super().__init__(params, dt_s, tuning, clip_llt)
        pt = self.predictive
        a, b, c = steer_model(self.params, pt)
        self._c = c
        self._m_ramp = _augmented(a, b, True)
        self._m_hold = _augmented(a, b, False)
        self._step_cache: dict[float, np.ndarray] = {}
        self._horizon_cache: dict[float, np.ndarray] = {}
        self._horizon = self._horizon_for(pt.steer_frequency_hz)  # (n, 6): model LLT_B at t + k dt from z(t)

    def _horizon_for(self, f_hz: float) -> np.ndarray:
        """The (n, 6) rows mapping z(t) to the model LLT_B at t + k dt under the preview of frequency ``f_hz``."""
        h = self._horizon_cache.get(f_hz)
        if h is not None:
            return h
        pt = self.predictive
        n = max(1, int(round(pt.horizon_s / self.dt_s)))
        n_ext = int(round(pt.steer_extrapolation_s / self.dt_s))
        e_ramp = expm_small(self._m_ramp * self.dt_s)
        e_hold = expm_small(self._m_hold * self.dt_s)
        if f_hz > 0:  # a harmonic preview: u'' = -omega^2 u over the whole horizon
            m_h = self._m_ramp.copy()
            m_h[5, 4] = -((2.0 * math.pi * f_hz) ** 2)
            e_ramp = e_hold = expm_small(m_h * self.dt_s)
        rows, m = [], np.eye(6)
        for k in range(1, n + 1):
            m = (e_ramp if k <= n_ext else e_hold) @ m
            rows.append(self._c @ m[:4, :])
        h = np.array(rows)
        if f_hz > 0 and pt.steer_preview_hold:  # and the rate-and-hold continuation beside it
            h = np.vstack([h, self._horizon_for(0.0)])
        if len(self._horizon_cache) < 256:
            self._horizon_cache[f_hz] = h
        return h

    def _confirmed_steer(self, x: float) -> float:
        """``adaptive_llt``'s confirmation rule on the steering, with the jump measured from the linear
        extrapolation of the used values (``confirm_steer_extrapolated``)."""
        step = self.predictive.confirm_steer_rad
        used, d = self._sw_used, self._sw_d
        if used is None:
            self._sw_used, self._sw_pending = x, None
            return x
        m = self._sw_m  # samples since the used value (> 1 while one is held)
        ref = used + d * m
        pending = self._sw_pending
        ok = abs(x - ref) <= step or abs(x - used) <= step  # either the extrapolation's or the plain rule
        if not ok and pending is not None:
            ok = (pending - ref) * (x - ref) > 0 and abs(x - ref) >= 0.5 * abs(pending - ref)
        if ok:
            self._sw_d = max(-3.0 * step, min(3.0 * step, (x - used) / m))
            self._sw_used, self._sw_pending, self._sw_m = x, None, 1
            return x
        self._sw_pending = x
        self.held_counts["steering_wheel_angle_rad"] = self.held_counts.get("steering_wheel_angle_rad", 0) + 1
        self._sw_m = m + 1
        return used

    def _observe_frequency(self, t: float, u: float) -> float:
        """The preview's frequency now (``steer_frequency_observed``): the default, or the last completed
        half-wave's, while remembered."""
        pt = self.predictive
        if abs(u) < pt.steer_quiet_mps2:
            if self._hw_start is not None and self._hw_peak >= pt.steer_halfwave_min_mps2:
                half = t - self._hw_start
                if half > 0:
                    self._f_obs, self._f_obs_t = 1.0 / (2.0 * half), t
            self._hw_start, self._hw_peak = None, 0.0
            self._hw_quiet_t = t
        else:
            if self._hw_start is None:
                self._hw_start = self._hw_quiet_t if self._hw_quiet_t is not None else t
            self._hw_peak = max(self._hw_peak, abs(u))
        f = pt.steer_frequency_hz
        if self._hw_start is not None:
            self._hw_rate = max(self._hw_rate, abs(self._u_rate))
        else:
            self._hw_rate = 0.0
        if pt.steer_lane_offset_m > 0:
            j = max(self._hw_rate, abs(self._u_rate))  # at a zero crossing (the quiet band) the rate is its own
            w = (2.0 * math.pi * j / pt.steer_lane_offset_m) ** (1.0 / 3.0)
            f = max(f, round(w / (2.0 * math.pi), 2))
        if (
            pt.steer_frequency_observed
            and math.isfinite(self._f_obs)
            and t - self._f_obs_t <= pt.steer_frequency_memory_s
        ):
            f = max(f, round(self._f_obs, 2))
        return f

    def reset(self) -> None:
        super().reset()
        self._z = np.zeros(6)  # [a_A, a_B, φ, φ̇, u, w]
        self._steer_sum = 0.0
        self._steer_n = 0
        self._steer_last: float | None = None
        self._u_prev: float | None = None
        self._u_diffs: list[float] = []
        self._u_rate = 0.0
        self._load_n = math.nan
        self.steer_offset_rad = 0.0
        self.model_llt = math.nan
        self.steer_pred = math.nan
        self.model_increments = np.zeros(0)
        self.load_ratio = 0.0
        self.load_factor = 1.0
        self._b_sum = 0.0
        self._b_n = 0
        self._sxy = 0.0
        self._syy = 0.0
        self.learnt_gain = self.predictive.gain
        self._sw_used = None
        self._sw_pending = None
        self._sw_d = 0.0
        self._sw_m = 1
        self._hw_start = None
        self._hw_quiet_t = None
        self._hw_peak = 0.0
        self._hw_rate = 0.0
        self._f_obs = math.nan
        self._f_obs_t = -math.inf
        self.preview_frequency_hz = self.predictive.steer_frequency_hz
        pt = self.predictive
        self.measured_roll = MeasuredRollGain(
            self.params,
            steer_model(self.params, pt)[2],
            kappa=pt.roll_gain_kappa,
            prior_weight=pt.roll_gain_prior_weight,
            learn_llt=pt.roll_gain_learn_llt,
            learn_max_llt=pt.gain_learn_max_llt,
            scale_range=pt.roll_gain_range,
            min_straight=pt.roll_gain_min_straight,
        )

    def _transition(self, dt: float) -> np.ndarray:
        e = self._step_cache.get(dt)
        if e is None:
            e = expm_small(self._m_ramp * dt)
            if len(self._step_cache) < 64:
                self._step_cache[dt] = e
        return e

    def step(self, sample: Mapping[str, float]) -> Estimate:
        n_straight = self._cal.n
        est = super().step(sample)  # validates time_s and every other field
        pt, p = self.predictive, self.params
        straight = self._cal.n > n_straight
        dt = self._dt_last
        if pt.roll_gain_correction:  # the raw (confirmed) gyro, integrated on every sample
            self.measured_roll.integrate(self.roll_rate_confirmed, dt)

        sw = _number(sample, "steering_wheel_angle_rad", self.name)
        if not (math.isfinite(sw) and abs(sw) <= pt.steer_range_rad):
            sw = self._steer_last if self._steer_last is not None else math.nan
        if math.isfinite(sw):
            sw = (
                self._confirmed_steer(sw)
                if pt.confirm_steer_extrapolated
                else self._confirmed("steering_wheel_angle_rad", sw, pt.confirm_steer_rad)
            )
            self._steer_last = sw
        load = _number(sample, "trailer_axle_load_n", self.name)
        if math.isfinite(load) and pt.load_range_n[0] <= load <= pt.load_range_n[1]:
            self._load_n = load

        # LLT_B is valid from the first straight sample: the static roll is then measured (one sample of a_y fixes
        # it to the IMU noise) and the estimate needs nothing else of the calibration; adaptive_llt waits
        # ``calib_min_s`` for the wheel radii and the biases, which LLT_B does not need to be usable
        early = self.early_llt_b_valid and self._cal.n >= 1 and math.isfinite(est.llt_b) and not est.llt_b_valid
        if early and self._v_ok():
            est = dataclasses.replace(est, llt_b_valid=True, llt_b_pred_valid=True)
        if not math.isfinite(sw):
            self.steer_pred = math.nan
            return est  # no steering: adaptive_llt's own (roll-only) prediction
        if straight:
            self._steer_sum += sw
            self._steer_n += 1
            self.steer_offset_rad = self._steer_sum / self._steer_n
        v = self._last.get("v_ref_mps", math.nan)
        v = v if math.isfinite(v) and v > 0 else 0.0
        delta = (sw - self.steer_offset_rad) / STEERING_RATIO
        u = steady_state_ay(v, delta, p.tractor_wheelbase_m, pt.understeer_gradient_s2_per_m)

        # the model's states over the last step: the input ramps from the last u to this one (first-order hold)
        if self._u_prev is not None and dt > 0:
            w = (u - self._u_prev) / dt
            z0 = self._z.copy()
            z0[4], z0[5] = self._u_prev, w
            self._z = self._transition(dt) @ z0
            # the rate for the extrapolation: median of the last three differences, then smoothed
            self._u_diffs.append(w)
            del self._u_diffs[:-3]
            d = sorted(self._u_diffs)[1] if len(self._u_diffs) == 3 else 0.0
            self._u_rate += min(1.0, dt / pt.steer_rate_tau_s) * (d - self._u_rate)
        elif self._u_prev is None:
            # start at the steady state of the first input (a stream that starts in a turn)
            self._z = self._steady(u)
        self._u_prev = u
        self._z[4], self._z[5] = u, self._u_rate
        adaptive = (pt.steer_frequency_observed or pt.steer_lane_offset_m > 0) and pt.steer_frequency_hz > 0
        if adaptive:
            self.preview_frequency_hz = self._observe_frequency(float(sample["time_s"]), u)
        y0 = float(self._c @ self._z[:4])
        self.model_llt = y0
        f_nom = p.rear_load_static_n
        ratio = (self._load_n / f_nom - 1.0) if math.isfinite(self._load_n) else 0.0
        f_load = load_gain(p, self._load_n) if pt.physical_load_gain else 1.0
        llt_b = est.llt_b
        if not math.isfinite(llt_b):
            self.steer_pred = math.nan
            return est
        if straight:
            self._b_sum += llt_b
            self._b_n += 1
        if pt.roll_gain_correction and self._b_n:
            llt_b = self.measured_roll.update(
                float(sample["time_s"]),
                llt_b,
                self._b_sum / self._b_n,
                self.features.get("da", 0.0),
                self._load_n,
                straight,
                est.llt_b_valid,
            )
        if not straight and self._b_n and est.llt_b_valid and abs(llt_b) < pt.gain_learn_max_llt:
            yf = f_load * y0
            self._sxy += (llt_b - self._b_sum / self._b_n) * yf
            self._syy += yf * yf
        w = pt.gain_prior_weight
        self.learnt_gain = (w * pt.gain + self._sxy) / (w + self._syy)
        g = (self.learnt_gain + pt.gain_load_slope * ratio) * f_load
        horizon = self._horizon
        if adaptive:
            horizon = self._horizon_for(self.preview_frequency_hz)
        self.model_increments = horizon @ self._z - y0
        self.load_ratio = ratio
        self.load_factor = f_load
        preds = llt_b + g * self.model_increments
        k = int(np.argmax(np.abs(preds)))
        pred = float(preds[k]) if abs(preds[k]) > abs(llt_b) else float(llt_b)
        if self.clip_llt:
            pred = max(-1.0, min(1.0, pred))
        self.steer_pred = pred
        return dataclasses.replace(est, llt_b_pred=pred, llt_b_pred_valid=est.llt_b_valid)

    def _v_ok(self) -> bool:
        v = self._last.get("v_ref_mps", math.nan)
        return math.isfinite(v) and v > self.tuning.min_speed_mps

    def _steady(self, u: float) -> np.ndarray:
        p = self.params
        mh = p.sprung_mass_kg * p.cg_to_roll_axis_m
        k_eff = p.roll_stiffness_nm_per_rad - mh * p.g_mps2
        return np.array([u, u, mh * u / k_eff, 0.0, u, 0.0])
