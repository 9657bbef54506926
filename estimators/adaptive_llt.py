"""``adaptive_llt``: our own LLT estimator, built from production signals only, to be what a supplier
would put on a truck (``docs/estimators.md``, "adaptive_llt").

Inputs: the ten ABS wheel speeds, the ABS reference speed, the tractor yaw rate and the trailer IMU's
lateral specific force and roll rate (``SAMPLE_FIELDS``; a_x and a_z are not used). Parameters: the
paper's Table 2 (``NominalParams``) and the values of ``AdaptiveTuning``, every one with its reason;
the coefficients of the two load-transfer models were fitted on ``campaigns/tuning.toml`` (loadings,
speeds and seeds the paper campaign does not use) by ``testbed.experiment.tuning``. It never sees the
simulator's truth model.

What it does, per sample (10 Hz):

1. **Sample gate** (``estimators.plausibility.SampleGate``): a non-finite or physically impossible value
   is dropped for that sample and counted; a gap or a late sample is bridged by integrating over the
   actual time step.
2. **Straight-driving calibration.** While the tractor drives straight at a steady speed (yaw rate,
   lateral specific force and reference speed all steady), it learns
   - the roll and yaw gyro biases (a roll observer, below, and the mean yaw rate),
   - the static trailer roll (a lateral c.g. offset shows as a steady a_y on the straight; an
     accelerometer bias is indistinguishable from it and is absorbed into it),
   - **per-wheel rolling radii**: the non-driven wheels (steer, trailer) are scaled to their common
     mean, the four drive wheels to theirs (so the drive wheels keep their traction slip relative to
     the free-rolling ones, and a radius mismatch between wheels is calibrated out).
   Outputs are flagged valid only after ``calib_min_s`` of straight driving.
3. **Roll observer**: a two-state Kalman filter [φ, b_p] (trailer body roll, roll-gyro bias) that
   integrates the roll gyro and, on straights, measures roll from a_y = g sin φ.
4. **Load estimation**: the trailer's quasi-static roll gain dφ/da_y in the lash region gives the
   roll moment m_s h_r = K_φs,r dφ/da_y (recursive least squares); with Table 2's h_r it gives the sprung
   mass m_s, and with the static roll the lateral c.g. offset y = φ_0 (K_φs,r − m_s g h_r)/(m_s g). They are
   exposed (``load``) and the mass scales the static-offset term of the LLT_B model (a lateral offset of
   a light trailer transfers more of its axle load than the same roll of a heavy one).
5. **LLT_A** from the drive-wheel slips with a linear tyre (F_x = C F_z s, equal drive torques:
   LLT = (s_l − s_r)/(s_l + s_r) per axle, eq. 12 with μ ∝ s instead of Table 2's convex curve), the
   contact speeds from the calibrated steer-axle speed, the yaw rate and the track (eq. 6-7), and the
   steer-axle speed reduced to the drive axle by the kinematic steer angle. Fused with a roll-plane
   model of the tractor (lateral acceleration, the trailer's a_y, the fifth-wheel coupling) through an
   innovation gate; the slip channel's variance grows as the traction slip vanishes.
6. **LLT_B** from a coupled roll-plane model: the lateral specific force (the trailer's overturning
   moment), the static offset, the roll displacement, the tractor's lateral acceleration, the roll rate
   and acceleration (damping and inertia), and the fifth-wheel coupling, a saturating function of the
   trailer's roll relative to the tractor with a dead band fitted on the tuning campaign (``lash_rad``).
7. **Variance**: the model's own error (a function of |LLT|, calibrated on the tuning campaign so that the
   ±1.645 σ band covers 90 %) plus the observer's roll variance through the model.
8. **Prediction**: LLT_B ``horizon_s`` ahead (``llt_b_pred``), from the current estimate and its
   filtered rate of change, for the rollover warning.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .adaptive_tuning import LLT_A_FEATURES, LLT_B_FEATURES, PREDICTION_FEATURES, AdaptiveTuning
from .base import WHEEL_NAMES, Estimate, Estimator, wheel_speed_field
from .nominal import NominalParams
from .plausibility import SampleGate, check_time

__all__ = [
    "AdaptiveTuning",
    "AdaptiveLLT",
    "LLT_B_FEATURES",
    "LLT_A_FEATURES",
    "PREDICTION_FEATURES",
    "coupling_feature",
]

_WHEEL_FIELDS = tuple(wheel_speed_field(w) for w in WHEEL_NAMES)
_NON_DRIVEN = tuple(i for i, w in enumerate(WHEEL_NAMES) if not w.startswith("drive"))
_DRIVEN = tuple(i for i, w in enumerate(WHEEL_NAMES) if w.startswith("drive"))
_STEER = (WHEEL_NAMES.index("steer_l"), WHEEL_NAMES.index("steer_r"))
_DRIVE_AXLES = (
    (WHEEL_NAMES.index("drive1_l"), WHEEL_NAMES.index("drive1_r")),
    (WHEEL_NAMES.index("drive2_l"), WHEEL_NAMES.index("drive2_r")),
)


def coupling_feature(relative_roll_rad: float, lash_rad: float, width_rad: float) -> float:
    """The fifth-wheel coupling's share of the trailer's roll moment, in [−1, 1]: 0 inside the dead band
    ``lash_rad``, rising linearly over ``width_rad`` beyond it, then saturated. The saturation is a fitted
    shape, not a separation: the latched coupler holds its kingpin and never lifts off the plate, but a
    saturating feature of the quasi-static roll proxy still fits the coupling's share of the roll moment."""
    excess = abs(relative_roll_rad) - lash_rad
    if excess <= 0.0:
        return 0.0
    return math.copysign(min(excess / width_rad, 1.0), relative_roll_rad)


@dataclass
class LoadEstimate:
    """What the estimator has learnt about the trailer's load (``nan``: not yet)."""

    roll_gain_rad_per_mps2: float = math.nan
    roll_moment_kg_m: float = math.nan  # m_s h_r
    sprung_mass_kg: float = math.nan
    cg_height_m: float = math.nan  # Table 2's h_r above the roll axis: not separately observable here
    lateral_offset_m: float = math.nan  # positive to the left (conventions.md)
    static_roll_rad: float = math.nan


@dataclass
class _Calibration:
    straight_s: float = 0.0
    n: int = 0
    yaw_sum: float = 0.0
    yaw_diff_sq: float = 0.0
    yaw_diff_n: int = 0
    wheel_sum: np.ndarray = field(default_factory=lambda: np.zeros(len(WHEEL_NAMES)))
    wheel_n: int = 0

    @property
    def yaw_noise(self) -> float:
        """The yaw-rate sensor's noise (rad/s), from successive straight samples: σ = rms(Δr)/√2."""
        return math.sqrt(self.yaw_diff_sq / (2.0 * self.yaw_diff_n)) if self.yaw_diff_n else 0.0

    @property
    def yaw_bias(self) -> float:
        return self.yaw_sum / self.n if self.n else 0.0

    def wheel_factors(self) -> np.ndarray:
        k = np.ones(len(WHEEL_NAMES))
        if self.wheel_n == 0:
            return k
        mean = self.wheel_sum / self.wheel_n
        if np.any(mean <= 0):
            return k
        nd = np.mean(mean[list(_NON_DRIVEN)])
        dr = np.mean(mean[list(_DRIVEN)])
        for i in _NON_DRIVEN:
            k[i] = nd / mean[i]
        for i in _DRIVEN:
            k[i] = dr / mean[i]
        return k


class AdaptiveLLT(Estimator):
    """Our estimator (module docstring). ``load`` holds the load estimate, ``features`` the last
    regressors (for tuning and inspection), ``rejected_counts`` the gate's rejections per field."""

    name = "adaptive_llt"
    signals = ("llt_a", "llt_b")
    prediction_horizon_s = AdaptiveTuning.horizon_s  # the default tuning's horizon (llt_b_pred)

    def __init__(
        self,
        params: NominalParams | None = None,
        dt_s: float = 0.1,
        tuning: AdaptiveTuning | None = None,
        clip_llt: bool = True,
    ):
        """``clip_llt`` (default True): report LLT clipped to [−1, 1], as every built-in does."""
        super().__init__(params, dt_s)
        self.tuning = tuning if tuning is not None else AdaptiveTuning()
        self.clip_llt = bool(clip_llt)
        self.reset()

    # ------------------------------------------------------------------------------------------
    def reset(self) -> None:
        tu = self.tuning
        self.gate = SampleGate(dt_s=self.dt_s, wheel_radius_m=self.params.wheel_radius_m, who=self.name)
        self._t: float | None = None
        self._dt_last = self.dt_s
        self._t0: float | None = None
        self._x = np.array([0.0, 0.0])  # roll, roll-gyro bias
        self._P = np.diag([tu.roll_sigma0_rad**2, tu.gyro_bias_sigma0_radps**2])
        self._roll_initialised = False
        self._cal = _Calibration()
        self._wheel_k: tuple[int, np.ndarray] | None = None  # (wheel_n, wheel_factors()) last computed
        self._r_prev_straight: float | None = None
        self._phi0 = 0.0
        self._z_sum = 0.0
        self._last: dict[str, float] = {}
        self._v_prev: float | None = None
        self._used: dict[str, float] = {}
        self._pending: dict[str, float] = {}
        self.held_counts: dict[str, int] = {}
        self._p_prev: float | None = None
        self._rls = [0.0, 0.0, 0.0, 0.0, 0.0]  # Σ 1, Σ da, Σ φ, Σ da², Σ da φ
        self.load = LoadEstimate()
        self._prev_now: dict[str, float] | None = None
        self._rates = {"llt_b": 0.0, "a_tractor": 0.0, "da": 0.0}
        self._diffs: dict[str, list[float]] = {}
        self.prediction_features: dict[str, float] = {}
        self.features: dict[str, float] = {}
        self.roll_rate_confirmed = math.nan  # the roll gyro's last good value, before the bias correction (rad/s)
        self.llt_a_gated = 0
        self.slip_llt_a = math.nan

    @property
    def rejected_counts(self) -> dict[str, int]:
        return dict(self.gate.counts)

    # ------------------------------------------------------------------------------------------
    def _value(self, clean: Mapping[str, float], name: str) -> float:
        """The field's value now, or its last good value (a dropped or rejected field is held)."""
        v = clean.get(name, math.nan)
        if math.isfinite(v):
            self._last[name] = v
            return v
        return self._last.get(name, math.nan)

    def _confirmed(self, name: str, x: float, step: float) -> float:
        """A jump larger than ``step`` since the last used value is held for one sample and used only once the
        next sample confirms it (lies beyond half the jump, on the same side): a single-sample glitch inside
        the gate's limits then never reaches the model, at the cost of one sample's delay on real jumps
        that large (rare: ``AdaptiveTuning.confirm_*``)."""
        used = self._used.get(name)
        pending = self._pending.get(name)
        if used is None or not math.isfinite(x) or abs(x - used) <= step:
            self._pending.pop(name, None)
            self._used[name] = x
            return x
        if pending is not None and (pending - used) * (x - used) > 0 and abs(x - used) >= 0.5 * abs(pending - used):
            self._pending.pop(name, None)
            self._used[name] = x
            return x
        self._pending[name] = x
        self.held_counts[name] = self.held_counts.get(name, 0) + 1
        return used

    def step(self, sample: Mapping[str, float]) -> Estimate:
        tu, p = self.tuning, self.params
        clean, _rejected = self.gate.check(sample)
        t = clean["time_s"] if "time_s" in clean else float(sample["time_s"])
        check_time(self._t, t, self.name)
        dt = self.dt_s if self._t is None else t - self._t
        self._t = t
        self._dt_last = dt

        ay = self._confirmed("ay_trailer_imu_mps2", self._value(clean, "ay_trailer_imu_mps2"), tu.confirm_ay_mps2)
        pr = self._confirmed(
            "roll_rate_trailer_radps", self._value(clean, "roll_rate_trailer_radps"), tu.confirm_roll_rate_radps
        )
        self.roll_rate_confirmed = pr
        r = self._confirmed(
            "yaw_rate_tractor_radps", self._value(clean, "yaw_rate_tractor_radps"), tu.confirm_yaw_rate_radps
        )
        v = self._value(clean, "v_ref_mps")
        omega = np.array([self._value(clean, f) for f in _WHEEL_FIELDS])
        if not (math.isfinite(ay) and math.isfinite(pr)):
            return Estimate()  # nothing to go on yet

        # 1. roll observer: predict over the actual step (a gap is bridged by the last good roll rate)
        F = np.array([[1.0, -dt], [0.0, 1.0]])
        Q = np.diag([(tu.gyro_noise_radps * dt) ** 2 * max(dt / self.dt_s, 1.0), tu.gyro_bias_walk_radps2**2 * dt])
        if self._roll_initialised:
            self._x = F @ self._x + np.array([pr * dt, 0.0])
            self._P = F @ self._P @ F.T + Q
        g = p.g_mps2

        # 2. straight driving?
        r_c = r - self._cal.yaw_bias if math.isfinite(r) else math.nan
        v_ok = math.isfinite(v) and v > tu.min_speed_mps
        dv = abs(v - (v if self._v_prev is None else self._v_prev)) if math.isfinite(v) else math.inf
        self._v_prev = v
        a0 = g * math.sin(self._phi0)
        p_now = pr - float(self._x[1])
        straight = (
            v_ok
            and math.isfinite(r_c)
            and abs(r_c) < (tu.straight_yaw_rate_radps if self._cal.n >= 5 else tu.straight_yaw_rate_uncal_radps)
            and (abs(ay - a0) < tu.straight_ay_dev_mps2 or self._cal.n == 0)
            and dv < tu.straight_dv_mps
            and abs(p_now) < (tu.straight_roll_rate_radps if self._cal.n >= 5 else tu.straight_yaw_rate_uncal_radps)
        )
        if straight:
            # roll from the specific force less the (small) kinematic lateral acceleration v r
            a_kin = v * r_c if self._cal.n >= 5 else 0.0  # before the yaw bias is known, v r_c is mostly bias
            z = math.asin(max(-1.0, min(1.0, (ay - a_kin) / g)))
            if not self._roll_initialised:
                self._x = np.array([z, 0.0])
                self._roll_initialised = True
            else:
                H = np.array([1.0, 0.0])
                # the trailer answers the tractor's yaw late: v r is its lateral acceleration only roughly,
                # so the measurement's noise grows with it (a 0.1 m/s² kinematic term: ± 0.6°)
                sz = tu.straight_roll_sigma_rad + abs(a_kin) / g
                s = float(H @ self._P @ H) + sz * sz
                k = (self._P @ H) / s
                self._x = self._x + k * (z - self._x[0])
                self._P = self._P - np.outer(k, H @ self._P)
            self._cal.straight_s += dt
            self._cal.n += 1
            self._cal.yaw_sum += r
            if self._r_prev_straight is not None:
                self._cal.yaw_diff_sq += (r - self._r_prev_straight) ** 2
                self._cal.yaw_diff_n += 1
            self._r_prev_straight = r
            if np.all(np.isfinite(omega)) and np.all(omega > 0):
                self._cal.wheel_sum += omega
                self._cal.wheel_n += 1
            # the static roll: the plain mean of the straight-line roll measurements (not the observer's
            # state, whose bias estimate a short straight does not fix)
            self._z_sum += z
            self._phi0 = self._z_sum / self._cal.n
            self.load.static_roll_rad = self._phi0
        else:
            self._r_prev_straight = None
        if not straight and not self._roll_initialised:
            self._x = np.array([math.asin(max(-1.0, min(1.0, ay / g))), 0.0])
            self._roll_initialised = True
        if self._t0 is None:
            self._t0 = t
        # valid after calib_min_s of straight driving, or, with no straight at all, after calib_timeout_s on
        # the defaults (no static offset, zero biases, equal radii)
        calibrated = self._cal.straight_s >= tu.calib_min_s - 1e-9 or t - self._t0 >= tu.calib_timeout_s

        phi, bias = float(self._x[0]), float(self._x[1])
        p_c = pr - bias
        p_acc = 0.0 if self._p_prev is None or dt <= 0 else (p_c - self._p_prev) / dt
        self._p_prev = p_c
        a0 = g * math.sin(self._phi0)
        da = ay - a0
        a_tr = v * (r - self._cal.yaw_bias) if (math.isfinite(v) and math.isfinite(r)) else 0.0

        # 3. load: the roll gain dφ/da_y while the coupler is inside its lash (the trailer rolls on its own
        # axles only), quasi-static: least squares of φ on a_y with an intercept over those samples
        free = abs(phi - tu.tractor_roll_gain_rad_per_mps2 * a_tr) < tu.lash_rad
        if calibrated and not straight and free and abs(da) <= tu.gain_da_max_mps2 and abs(p_acc) < 0.05:
            for i, x in enumerate((1.0, da, phi, da * da, da * phi)):
                self._rls[i] += x
        n_s, s_a, s_p, s_aa, s_ap = self._rls
        var_da = s_aa - s_a * s_a / n_s if n_s > 0 else 0.0
        m_nom = p.sprung_mass_kg
        m_hat = m_nom
        if n_s >= 5 and var_da > n_s * tu.gain_da_min_mps2**2:
            gain = (s_ap - s_a * s_p / n_s) / var_da
            mhr = p.roll_stiffness_rear_nm_per_rad * gain
            m_hat = min(max(mhr / p.cg_to_roll_axis_m, tu.mass_min_kg), tu.mass_max_kg)
            self.load.roll_gain_rad_per_mps2 = gain
            self.load.roll_moment_kg_m = mhr
            self.load.sprung_mass_kg = m_hat
            self.load.cg_height_m = p.roll_axis_height_m + p.cg_to_roll_axis_m
            k_eff = p.roll_stiffness_rear_nm_per_rad - m_hat * g * p.cg_to_roll_axis_m
            self.load.lateral_offset_m = -self._phi0 * k_eff / (m_hat * g)

        # the trailer's roll relative to the tractor, quasi-static: static roll + roll gain × specific force
        # (the gyro-integrated roll drifts by degrees over a run with a realistic gyro bias: not used here)
        rho = (m_hat if tu.mass_in_model else m_nom) * p.cg_to_roll_axis_m / p.roll_stiffness_rear_nm_per_rad
        if tu.roll_gain_in_model and math.isfinite(self.load.roll_gain_rad_per_mps2):
            rho = self.load.roll_gain_rad_per_mps2
        u = self._phi0 + rho * da - tu.tractor_roll_gain_rad_per_mps2 * a_tr
        coup = coupling_feature(u, tu.lash_rad, tu.coupling_width_rad)
        feats = {
            "da": da,
            "static": a0 * (m_nom / m_hat if tu.mass_in_model else 1.0),
            "a_tractor": a_tr,
            "roll_rate": p_c,
            "roll_acc": p_acc,
            "coupling": coup,
        }
        self.features = feats

        # 4. LLT_B
        llt_b = sum(c * feats[n] for c, n in zip(tu.llt_b_coef, LLT_B_FEATURES))
        rate_b = abs(self._rates["llt_b"])  # the smoothed rate up to the previous sample
        noise = min(self._cal.yaw_noise, tu.noise_cap_radps)
        self.sensor_noise_radps = noise
        sb = tu.llt_b_sigma[0] + tu.llt_b_sigma[1] * abs(llt_b) + tu.llt_b_sigma[2] * rate_b + tu.llt_b_sigma[3] * noise
        var_b = sb * sb
        if self.clip_llt:
            llt_b = max(-1.0, min(1.0, llt_b))

        # 5. LLT_A: model, and slips through a gate
        llt_a_model = sum(c * feats[n] for c, n in zip(tu.llt_a_coef, LLT_A_FEATURES))
        sa = tu.llt_a_model_sigma[0] + tu.llt_a_model_sigma[1] * abs(llt_a_model) + tu.llt_a_model_sigma[2] * rate_b
        var_model = sa * sa
        llt_a, var_a = llt_a_model, var_model
        slip = (
            self._slip_llt(omega, r - self._cal.yaw_bias if math.isfinite(r) else math.nan, v) if calibrated else None
        )
        self.slip_llt_a = math.nan if slip is None else slip[0]
        if slip is not None:
            llt_s, var_s = slip
            if abs(llt_s - llt_a_model) <= tu.llt_a_gate_sigma * math.sqrt(var_s + var_model):
                w = var_model / (var_model + var_s)
                llt_a = llt_a_model + w * (llt_s - llt_a_model)
                var_a = var_model * var_s / (var_model + var_s)
            else:
                self.llt_a_gated += 1
        # the reported variance of the fused LLT_A: its own residual model (the fusion's variance assumes
        # independent channel errors, which they are not: both follow the trailer)
        so = tu.llt_a_sigma[0] + tu.llt_a_sigma[1] * abs(llt_a) + tu.llt_a_sigma[2] * rate_b + tu.llt_a_sigma[3] * noise
        var_a = max(var_a, so * so)
        if self.clip_llt:
            llt_a = max(-1.0, min(1.0, llt_a))

        # 6. prediction: smoothed rates of LLT_B, the tractor's lateral acceleration and the trailer's a_y
        now = {"llt_b": llt_b, "a_tractor": a_tr, "da": da}
        if self._prev_now is not None and dt > 0:
            alpha = min(1.0, dt / tu.rate_tau_s)
            for key, x in now.items():
                # the median of the last three finite differences: a one-sample spike makes a +/- pair of
                # differences, which the median drops; a ramp passes one sample late
                diffs = self._diffs.setdefault(key, [])
                diffs.append((x - self._prev_now[key]) / dt)
                del diffs[:-3]
                d = sorted(diffs)[len(diffs) // 2] if len(diffs) == 3 else 0.0
                self._rates[key] += alpha * (d - self._rates[key])
        self._prev_now = now
        vs = (v if math.isfinite(v) else 0.0) / 25.0
        pf = {
            "llt_b": llt_b,
            "llt_b_rate": self._rates["llt_b"],
            "a_tractor": a_tr,
            "a_tractor_rate": self._rates["a_tractor"],
            "da_rate": self._rates["da"],
            "a_tractor_v": a_tr * vs,
            "a_tractor_rate_v": self._rates["a_tractor"] * vs,
        }
        self.prediction_features = pf
        pred = sum(c * pf[n] for c, n in zip(tu.prediction_coef, PREDICTION_FEATURES))
        if self.clip_llt:
            pred = max(-1.0, min(1.0, pred))

        valid = bool(calibrated and v_ok)
        return Estimate(
            llt_a=llt_a,
            llt_b=llt_b,
            llt_a_valid=valid,
            llt_b_valid=valid,
            llt_a_var=var_a,
            llt_b_var=var_b,
            llt_b_pred=pred,
            llt_b_pred_valid=valid,
        )

    # ------------------------------------------------------------------------------------------
    def _slip_llt(self, omega: np.ndarray, yaw_rate: float, v_ref: float) -> tuple[float, float] | None:
        """(LLT_A, variance) from the calibrated drive-wheel slips with a linear tyre, or None."""
        tu, p = self.tuning, self.params
        if not (np.all(np.isfinite(omega)) and math.isfinite(yaw_rate) and math.isfinite(v_ref)):
            return None
        # the factors change only with the wheel calibration (wheel_sum and wheel_n are updated together)
        if self._wheel_k is None or self._wheel_k[0] != self._cal.wheel_n:
            self._wheel_k = (self._cal.wheel_n, self._cal.wheel_factors())
        w = omega * self._wheel_k[1] * p.wheel_radius_m
        v_steer = 0.5 * (w[_STEER[0]] + w[_STEER[1]])
        if v_steer < tu.min_speed_mps:
            return None
        # the steer axle runs on a larger radius than the drive tandem: kinematic steer angle from the yaw rate
        v_drive = v_steer / math.sqrt(1.0 + (p.tractor_wheelbase_m * yaw_rate / v_steer) ** 2)
        half = 0.5 * p.track_m * yaw_rate
        llts, vars_ = [], []
        for il, ir in _DRIVE_AXLES:
            vl, vr = v_drive - half, v_drive + half
            sl, sr = (w[il] - vl) / vl, (w[ir] - vr) / vr
            tot = sl + sr
            if tot < tu.min_slip_sum or sl <= -tot or sr <= -tot:
                continue
            llt = (sl - sr) / tot
            if abs(llt) > 1.0:
                continue
            # d llt / d s_l = 2 s_r / tot², d / d s_r = −2 s_l / tot²
            var = (4.0 * (sl * sl + sr * sr) / tot**4) * tu.slip_noise**2 + tu.slip_model_sigma**2
            llts.append(llt)
            vars_.append(var)
        if not llts:
            return None
        # the means of one or two values as np.mean computes them: a, or (a + b) / 2
        if len(llts) == 1:
            return float(llts[0]), float(vars_[0]) + 0.0
        return float((llts[0] + llts[1]) / 2), float((vars_[0] + vars_[1]) / 2) / 2 + 0.0
