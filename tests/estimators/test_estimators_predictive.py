"""``predictive_llt``: the steering → lateral acceleration → roll model against its closed forms, the
predictor against the roll-only predictor on a steering step (known answer), and glitches of the steering."""

from __future__ import annotations

import math
from dataclasses import replace as dataclasses_replace

import numpy as np
import pytest

from estimators.adaptive_llt import AdaptiveLLT
from estimators.base import STEERING_RATIO
from estimators.kamnik2003 import expm_small
from estimators.nominal import NominalParams
from estimators.predictive_llt import (
    PredictiveLLT,
    PredictiveTuning,
    _augmented,
    load_gain,
    steady_state_ay,
    steer_model,
)
from tests.estimators._rk4 import rk4
from tests.estimators.test_estimators_adaptive import _stream

P = NominalParams()
V = 20.0  # the synthetic stream's speed


def test_steady_state_lateral_acceleration_is_the_single_track_closed_form():
    assert steady_state_ay(20.0, 0.01, 5.6, 0.0) == pytest.approx(400 * 0.01 / 5.6)
    assert steady_state_ay(25.0, 0.01, 5.6, 0.004) == pytest.approx(625 * 0.01 / (5.6 + 0.004 * 625))
    # the model's steady state for a constant input u: both accelerations u, the roll of eq. 17, eq. 22's LLT
    pt = PredictiveTuning(tau_tractor_s=0.4, tau_trailer_s=0.3)
    a, b, c = steer_model(P, pt)
    u = 2.0
    x = np.linalg.solve(a, -b * u)
    mh = P.sprung_mass_kg * P.cg_to_roll_axis_m
    phi = mh * u / (P.roll_stiffness_nm_per_rad - mh * P.g_mps2)
    np.testing.assert_allclose(x, [u, u, phi, 0.0], rtol=1e-12, atol=1e-15)
    llt = 2 * P.roll_stiffness_rear_nm_per_rad * phi / (
        P.track_m * P.rear_load_static_n
    ) + 2 * P.roll_axis_height_m * u / (P.g_mps2 * P.track_m)
    assert float(c @ x) == pytest.approx(llt, rel=1e-12)
    assert 0.35 < llt / u < 0.45  # about 0.39 per m/s² with Table 2


@pytest.mark.parametrize("tau", [0.2, 0.45, 0.8])
def test_step_response_of_the_tractor_lag_has_its_time_constant(tau):
    pt = PredictiveTuning(tau_tractor_s=tau, tau_trailer_s=0.3)
    a, b, _ = steer_model(P, pt)
    m = _augmented(a, b, ramp=False)
    z0 = np.zeros(6)
    z0[4] = 1.0  # a unit step of a_y,ss at t = 0
    assert (expm_small(m * tau) @ z0)[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)
    assert (expm_small(m * 5 * tau) @ z0)[0] == pytest.approx(1.0 - math.exp(-5.0), rel=1e-9)
    # the trailer's acceleration lags further: second order, below the tractor's at every time
    for t in (0.1, 0.3, 0.6):
        z = expm_small(m * t) @ z0
        assert 0 < z[1] < z[0]


def _steer_stream(n_straight=20, n_turn=40, ay=2.5, lead=5, offset_sw=0.0, ay_start=0.0):
    """adaptive_llt's synthetic stream (a straight, then a 1 s ramp into a steady left turn of ``ay``), with a
    steering-wheel angle that steps ``lead`` samples before the turn to the angle of that turn."""
    rows = _stream(n_straight=n_straight, n_turn=n_turn, ay=ay, yaw=ay / V, llt_a=ay / 6.0)
    delta = ay * P.tractor_wheelbase_m / V**2  # the neutral-steer angle of a_y = ay
    for k, r in enumerate(rows):
        r.pop("llt_a_true", None)
        r.pop("llt_b_true", None)
        r["steering_wheel_angle_rad"] = offset_sw + (STEERING_RATIO * delta if k >= n_straight - lead else 0.0)
        r["trailer_axle_load_n"] = P.rear_load_static_n
    return rows


def _first(rows, est, theta):
    for r in rows:
        e = est.step(r)
        if e.llt_b_pred_valid and abs(e.llt_b_pred) >= theta:
            return r["time_s"]
    return math.inf


def test_the_steering_predictor_warns_earlier_than_the_roll_only_predictor():
    rows = _steer_stream()
    pt = PredictiveTuning(tau_tractor_s=0.4, tau_trailer_s=0.4, gain=1.0)
    t_steer = _first(rows, PredictiveLLT(P, predictive=pt), 0.5)
    t_roll = _first(rows, AdaptiveLLT(P), 0.5)
    # the steering steps at 1.5 s, the lateral acceleration starts at 2.0 s: the predictor sees the whole turn
    # at once (u = 2.5 m/s², eq. 22 gain ≈ 0.39: ≈ 0.98 within 1.5 s), the roll-only predictor only as a_y rises
    assert t_steer <= 1.6 + 1e-9
    assert t_roll >= t_steer + 0.4


def test_without_a_steering_signal_the_prediction_is_adaptive_llts_and_the_estimates_are_unchanged():
    rows = _steer_stream()
    no_steer = [{k: v for k, v in r.items() if k != "steering_wheel_angle_rad"} for r in rows]
    a, p, q = AdaptiveLLT(P), PredictiveLLT(P, early_llt_b_valid=False), PredictiveLLT(P, early_llt_b_valid=False)
    early = PredictiveLLT(P)
    for r, n in zip(rows, no_steer):
        ea, ep, eq, ee = a.step(r), p.step(r), q.step(n), early.step(r)
        for sig in ("llt_a", "llt_b", "llt_a_var", "llt_b_var", "llt_a_valid", "llt_b_valid"):
            assert getattr(ep, sig) == getattr(ea, sig) or (
                math.isnan(getattr(ep, sig)) and math.isnan(getattr(ea, sig))
            )
        assert eq.llt_b_pred == ea.llt_b_pred or (math.isnan(eq.llt_b_pred) and math.isnan(ea.llt_b_pred))
        # the default flags LLT_B valid from the first straight sample, with the same value
        assert ee.llt_b == ea.llt_b and ee.llt_b_valid
        assert ee.llt_a_valid == ea.llt_a_valid


def test_the_steering_offset_is_learnt_on_the_straight():
    rows = _steer_stream(ay=0.0, offset_sw=math.radians(2.5))
    est = PredictiveLLT(P)
    for r in rows:
        e = est.step(r)
    assert est.steer_offset_rad == pytest.approx(math.radians(2.5), abs=1e-12)
    assert abs(e.llt_b_pred) < 0.05


@pytest.mark.parametrize("how", ["nan", "inf", "-inf", "1e6", "38", "0", "x-1", "x2", "x5", "x20"])
@pytest.mark.parametrize("k", [25, 33, 45])
def test_one_steering_glitch_raises_no_wheel_lift_nor_a_predictive_alarm(how, k):
    """A calm turn (0.1 g), one steering sample replaced: no valid |LLT| ≥ 0.99 and no |llt_b_pred| above the
    clean stream's by more than 0.05 (a glitch must not fire the warning)."""
    clean = _steer_stream(ay=0.1 * 9.81, n_turn=30)
    bad = [dict(r) for r in clean]
    true = clean[k]["steering_wheel_angle_rad"]
    bad[k]["steering_wheel_angle_rad"] = {"x-1": -true, "x2": 2 * true, "x5": 5 * true, "x20": 20 * true}.get(
        how, float(how) if how[0] != "x" else 0.0
    )
    ref, est = PredictiveLLT(P), PredictiveLLT(P)
    for rc, rb in zip(clean, bad):
        g, e = ref.step(rc), est.step(rb)
        for sig in ("llt_a", "llt_b", "llt_b_pred"):
            if getattr(e, f"{sig}_valid"):
                assert abs(getattr(e, sig)) < 0.99, (sig, getattr(e, sig))
        if e.llt_b_pred_valid:
            assert abs(e.llt_b_pred) <= abs(g.llt_b_pred) + 0.05, (rb["time_s"], e.llt_b_pred, g.llt_b_pred)


def test_a_non_numeric_steering_signal_raises_naming_it():
    rows = _steer_stream()
    rows[0]["steering_wheel_angle_rad"] = "left"
    with pytest.raises(ValueError, match="steering_wheel_angle_rad"):
        PredictiveLLT(P).step(rows[0])


def test_the_load_gain_is_eq_17_and_22_at_the_sprung_mass_the_axle_load_implies():
    assert load_gain(P, P.rear_load_static_n) == pytest.approx(1.0, rel=1e-12)
    assert load_gain(P, math.nan) == 1.0 and load_gain(P, 0.0) == 1.0
    # an empty trailer (Table 1: 5,470 kg, the c.g. height of the full one): m_s and F scale together, so only
    # the roll compliance's share falls: y/a = 2 K_r (φ/a) / (T F) + 2 z_r / (g T), φ/a = m_s h_r / (K − m_s g h_r)
    f = 0.2 * P.rear_load_static_n
    mh = 0.2 * P.sprung_mass_kg * P.cg_to_roll_axis_m
    per_a = 2 * P.roll_stiffness_rear_nm_per_rad * mh / (P.roll_stiffness_nm_per_rad - mh * P.g_mps2) / (
        P.track_m * f
    ) + 2 * P.roll_axis_height_m / (P.g_mps2 * P.track_m)
    _, _, c = steer_model(P, PredictiveTuning())
    mh0 = P.sprung_mass_kg * P.cg_to_roll_axis_m
    nominal = c[2] * mh0 / (P.roll_stiffness_nm_per_rad - mh0 * P.g_mps2) + c[1]
    assert load_gain(P, f) == pytest.approx(per_a / nominal, rel=1e-12)
    assert 0.8 < load_gain(P, f) < 0.9  # lighter trailers transfer less per m/s², but not in proportion
    assert load_gain(P, 0.5 * P.rear_load_static_n) < load_gain(P, 0.8 * P.rear_load_static_n) < 1.0


def _scaled_roll(rows, k):
    """The same steering, the trailer's lateral specific force ``k`` times larger (a trailer of larger roll gain:
    higher c.g.)."""
    out = [dict(r) for r in rows]
    for r in out:
        r["ay_trailer_imu_mps2"] *= k
    return out


def test_the_learnt_gain_follows_a_trailer_that_answers_the_steering_more_strongly():
    """The fault the learnt gain is for: a trailer whose LLT_B answers the same steering 1.6 times as strongly as
    the nominal one. Without learning (W huge) the gain stays g_0 and the prediction under-reads the turn; with
    the default W the gain rises by about that factor, and it is the closed-form least-squares ratio."""
    rows = _steer_stream(ay=1.5, n_turn=40)
    base, strong = PredictiveLLT(P), PredictiveLLT(P)
    fixed = PredictiveLLT(P, predictive=PredictiveTuning(gain_prior_weight=1e9))
    sxy = syy = b_sum = 0.0
    b_n = 0
    for r, rs in zip(rows, _scaled_roll(rows, 1.6)):
        n_straight = strong._cal.n
        base.step(r)
        fixed.step(rs)
        e = strong.step(rs)
        if strong._cal.n > n_straight:
            b_sum, b_n = b_sum + e.llt_b, b_n + 1
        elif b_n and e.llt_b_valid and abs(e.llt_b) < 0.9:
            yf = load_gain(P, P.rear_load_static_n) * strong.model_llt
            sxy, syy = sxy + (e.llt_b - b_sum / b_n) * yf, syy + yf * yf
    pt = PredictiveTuning()
    assert strong.learnt_gain == pytest.approx((pt.gain_prior_weight * pt.gain + sxy) / (pt.gain_prior_weight + syy))
    assert fixed.learnt_gain == pytest.approx(pt.gain, rel=1e-6)
    assert 1.3 < strong.learnt_gain / base.learnt_gain < 1.8


@pytest.mark.parametrize("f_hz", [0.1, 0.3])
def test_the_harmonic_preview_is_the_model_driven_by_the_sinusoid_through_the_steerings_value_and_rate(f_hz):
    """The horizon rows against an independent integration (RK4, 1 ms) of ẋ = A x + B u(t) with
    u(t) = u_0 cos ωt + (w_0 / ω) sin ωt from a state x_0: the model LLT_B at every horizon step."""
    pt = PredictiveTuning(steer_frequency_hz=f_hz, horizon_s=1.5)
    est = PredictiveLLT(P, predictive=pt)
    a, b, c = steer_model(P, pt)
    x0, u0, w0 = np.array([0.5, 0.2, 0.004, 0.01]), 1.2, 0.8
    omega = 2 * math.pi * f_hz
    z0 = np.concatenate([x0, [u0, w0]])

    def u(t):
        return u0 * math.cos(omega * t) + w0 / omega * math.sin(omega * t)

    def fx(t, x):
        return a @ x + b * u(t)

    h, x, t, ys = 1e-3, x0.copy(), 0.0, []
    for _ in range(est._horizon.shape[0]):
        x, t = rk4(fx, x, t, h, 100)
        ys.append(float(c @ x))
    np.testing.assert_allclose(est._horizon @ z0, ys, rtol=1e-8, atol=1e-10)


def test_the_harmonic_preview_returns_the_steering_where_the_held_preview_keeps_it():
    """A lane change's first steer (the steering at its peak, rate 0): held, the model rises to the steady turn;
    the harmonic preview lets the steering return, so its predicted increment at the horizon's end is smaller."""
    held = PredictiveLLT(P, predictive=PredictiveTuning(horizon_s=2.0, steer_frequency_hz=0.0))
    harm = PredictiveLLT(P, predictive=PredictiveTuning(horizon_s=2.0, steer_frequency_hz=0.25))
    z0 = np.array([0.0, 0.0, 0.0, 0.0, 1.0, 0.0])
    y_held, y_harm = held._horizon @ z0, harm._horizon @ z0
    assert y_harm[-1] < 0.6 * y_held[-1]
    assert np.all(y_harm <= y_held + 1e-12)


@pytest.mark.parametrize(
    "field, value",
    [
        ("gain_prior_weight", 0.0),
        ("horizon_s", 0.0),
        ("steer_frequency_hz", -0.1),
        ("steer_extrapolation_s", -0.5),
        ("gain", math.nan),
        ("physical_load_gain", True),
    ],
)
def test_impossible_predictive_tuning_values_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PredictiveTuning(**{field: value})


@pytest.mark.parametrize("scale", [1.0, 12.0])
def test_the_roll_damping_scale_scales_the_roll_modes_damping_ratio(scale):
    """Table 2's C_φs gives the linearised eq. 17 a damping ratio of 0.043 at 0.59 Hz; the fitted scale
    multiplies it (the roll mode's eigenvalues, closed form of a second-order system)."""
    a, _, _ = steer_model(P, PredictiveTuning(roll_damping_scale=scale))
    lam = np.linalg.eigvals(a[2:, 2:])
    j = P.roll_inertia_about_axis_kg_m2
    k = P.roll_stiffness_nm_per_rad - P.sprung_mass_kg * P.cg_to_roll_axis_m * P.g_mps2
    zeta = scale * P.roll_damping_nms_per_rad / (2.0 * math.sqrt(k * j))
    assert float(-lam[0].real / abs(lam[0])) == pytest.approx(zeta, rel=1e-9)
    assert math.sqrt(k / j) / (2 * math.pi) == pytest.approx(0.59, abs=0.01)
    assert scale * 0.043 == pytest.approx(zeta, rel=0.01)


def _sine_steer_stream(amp=2.0, f_hz=0.5, n_straight=20, n=60):
    """A straight, then one period of a_y,ss = amp sin(2π f t) driven by the steering wheel (the sine lane change's
    steering as the nominal single-track model reads it)."""
    rows = _steer_stream(ay=0.1, n_straight=n_straight, n_turn=n - n_straight, lead=0)
    pt = PredictiveTuning()
    for k, r in enumerate(rows):
        t = (k - n_straight) * 0.1
        u = amp * math.sin(2 * math.pi * f_hz * t) if 0 <= t <= 1.0 / f_hz else 0.0
        delta = u * (P.tractor_wheelbase_m + pt.understeer_gradient_s2_per_m * V**2) / V**2
        r["steering_wheel_angle_rad"] = STEERING_RATIO * delta
    return rows


@pytest.mark.parametrize("f_hz", [0.3, 0.5])
def test_the_rate_driven_preview_frequency_is_the_lane_changes_own(f_hz):
    """For a_y = A sin ωt over one period the lane change's offset is D = 2π A / ω² and its peak rate J = A ω:
    with D given, (2π J / D)^(1/3) is ω again. Fed that steering, the preview's frequency is f from the first
    half-wave on, and the merged version's fixed 0.15 Hz when off. Within 10 % below: the rate is the median of
    three one-sample differences, which at 10 Hz reads 0.88 of a 0.5 Hz sine's peak rate (f ∝ J^(1/3): −4 %)."""
    amp = 2.0
    d = 2 * math.pi * amp / (2 * math.pi * f_hz) ** 2
    rows = _sine_steer_stream(amp=amp, f_hz=f_hz)
    est = PredictiveLLT(P, predictive=PredictiveTuning(steer_lane_offset_m=d))
    off = PredictiveLLT(P, predictive=PredictiveTuning(steer_lane_offset_m=0.0))
    seen = []
    for r in rows:
        est.step(r)
        off.step(r)
        t = r["time_s"] - rows[20]["time_s"]
        if 0.25 <= t <= 0.8 / f_hz:
            seen.append(est.preview_frequency_hz)
        assert off.preview_frequency_hz == 0.15
    assert seen and all(0.9 * f_hz <= f <= f_hz + 0.01 for f in seen[2:]), seen


def test_a_fast_steer_is_not_held_but_a_glitch_in_it_is():
    """The path follower steers up to 0.57 rad per sample: the plain confirmation rule (jump from the last value,
    0.2 rad) held every other sample of such a steer; measured from the linear extrapolation, none is held,
    and a single glitch inside it still is."""
    rows = _steer_stream(ay=0.1, n_straight=20, n_turn=40, lead=0)
    for k, r in enumerate(rows):  # a smooth steer and back: 1.3 (1 − cos πt) rad over 2 s
        t = (k - 20) * 0.1
        r["steering_wheel_angle_rad"] = 1.3 * (1.0 - math.cos(math.pi * t)) if 0 <= t <= 2.0 else 0.0
    steps = np.abs(np.diff([r["steering_wheel_angle_rad"] for r in rows]))
    assert steps.max() > 0.3  # faster than the plain rule's 0.2 rad
    plain = PredictiveLLT(P, predictive=PredictiveTuning(confirm_steer_extrapolated=0.0))
    extra = PredictiveLLT(P, predictive=PredictiveTuning(confirm_steer_extrapolated=1.0))
    for r in rows:
        plain.step(r)
        extra.step(r)
    assert plain.held_counts.get("steering_wheel_angle_rad", 0) >= 3
    assert extra.held_counts.get("steering_wheel_angle_rad", 0) == 0
    bad = [dict(r) for r in rows]
    bad[24]["steering_wheel_angle_rad"] = 0.0
    glitch = PredictiveLLT(P, predictive=PredictiveTuning(confirm_steer_extrapolated=1.0))
    for r in bad:
        glitch.step(r)
    assert glitch.held_counts.get("steering_wheel_angle_rad", 0) == 1


def test_the_both_ways_preview_predicts_the_larger_of_return_and_hold():
    """``steer_preview_hold``: over the horizon the steering may return (the harmonic preview) or be held
    (rate-and-hold); the prediction is the larger of the two. Fed the same rising steer, its ``llt_b_pred`` is at
    least each single preview's and equals the larger one's (exactly: the same model, the same gain)."""
    rows = _sine_steer_stream(amp=2.0, f_hz=0.2)
    both = PredictiveLLT(P, predictive=PredictiveTuning(steer_preview_hold=1.0, gain_prior_weight=1e9))
    harm = PredictiveLLT(P, predictive=PredictiveTuning(gain_prior_weight=1e9))
    hold = PredictiveLLT(P, predictive=PredictiveTuning(steer_frequency_hz=0.0, gain_prior_weight=1e9))
    hold_wins = harm_wins = 0
    for r in rows:
        b, h1, h2 = (e.step(r).llt_b_pred for e in (both, harm, hold))
        larger = h1 if abs(h1) >= abs(h2) else h2
        assert b == pytest.approx(larger, abs=1e-12)
        hold_wins += abs(h2) > abs(h1) + 0.01
        harm_wins += abs(h1) > abs(h2) + 0.01
    assert hold_wins > 2 and harm_wins > 2  # each continuation sets the prediction somewhere on this steer


ROLL_GAIN = PredictiveTuning(roll_gain_correction=1.0, roll_gain_kappa=1.06)


def _rolling_stream(bias=0.0, roll_per_ay=0.029, ay=1.5, n_turn=40):
    """``_steer_stream`` with a trailer that rolls ``roll_per_ay`` rad per m/s² of its specific force, read by a
    roll gyro with a constant ``bias`` (rad/s): the rate is the roll's backward difference, so the integral of the
    bias-free rate is the roll exactly. At 0.029 rad per m/s² eq. 22 on that roll, over κ, is about
    ``adaptive_llt``'s departure on this stream (0.54 at 1.5 m/s²): the scale is then near 1, inside its range."""
    rows = _steer_stream(ay=ay, n_turn=n_turn)
    phi = [roll_per_ay * r["ay_trailer_imu_mps2"] for r in rows]
    for k, r in enumerate(rows):
        r["roll_rate_trailer_radps"] = bias + (phi[k] - phi[k - 1]) / 0.1 if k else bias
    return rows, phi


def test_the_measured_roll_gain_reads_eq_22_on_the_debiased_gyro_roll_and_learns_its_least_squares_ratio():
    """``roll_gain_correction``: the gyro bias is the mean roll rate on the straight; the roll is the raw gyro's
    integral less its straight-line mean and less that bias; eq. 22 on it, over κ, is
    ``measured_roll.measured_llt``; α is the closed-form least-squares ratio of the LLT_B departure to eq. 22 with
    its prior 1 / κ."""
    bias = 0.003  # 0.17 deg/s: the realistic gyro's bias sigma is 0.2 deg/s
    rows, phi = _rolling_stream(bias=bias)
    est = PredictiveLLT(P, predictive=ROLL_GAIN)
    c = steer_model(P, ROLL_GAIN)[2]
    sdy = syy = 0.0
    for k, r in enumerate(rows):
        n_straight = est._cal.n
        e = est.step(r)
        measured = est.measured_roll.straight_sums[0] >= ROLL_GAIN.roll_gain_min_straight
        if est._cal.n > n_straight or not est._b_n or not measured:
            continue
        b0 = est._b_sum / est._b_n
        da = est.features["da"]  # adaptive_llt's a_y less its straight-line value
        y = c[2] * (phi[k] - phi[0]) + c[1] * (da - P.g_mps2 * (phi[k] - phi[0]))
        assert est.measured_roll.gyro_bias_radps == pytest.approx(bias, abs=1e-12)
        assert est.measured_roll.measured_llt == pytest.approx(b0 + y / ROLL_GAIN.roll_gain_kappa, abs=1e-9)
        d = e.llt_b - b0
        if ROLL_GAIN.roll_gain_learn_llt <= abs(d) < ROLL_GAIN.gain_learn_max_llt:
            sdy, syy = sdy + d * y, syy + y * y
    w, kappa = ROLL_GAIN.roll_gain_prior_weight, ROLL_GAIN.roll_gain_kappa
    assert syy > 0.5  # the turn taught it
    assert est.measured_roll.alpha == pytest.approx((w / kappa + sdy) / (w + syy), rel=1e-9)
    assert est.measured_roll.scale == pytest.approx(1.0 / (kappa * est.measured_roll.alpha), rel=1e-12)


def test_the_measured_roll_does_not_drift_with_the_gyro_bias():
    """The fault the straight's bias is removed for: a gyro bias of 0.003 rad/s integrates to 12 mrad of false roll
    over the 4 s stream. With it removed, the measured-roll LLT_B and the learnt scale are those of an exact gyro;
    left in, it would shift the measured roll by b t. (``adaptive_llt``'s own straight-line LLT_B, b0, feels the
    bias in its first samples; the measured roll's departure from it does not.)"""
    exact, _ = _rolling_stream(bias=0.0)
    biased, _ = _rolling_stream(bias=0.003)
    a, b = PredictiveLLT(P, predictive=ROLL_GAIN), PredictiveLLT(P, predictive=ROLL_GAIN)
    for r0, r1 in zip(exact, biased):
        a.step(r0)
        b.step(r1)
        if math.isfinite(a.measured_roll.measured_llt):
            da, db = (e.measured_roll.measured_llt - e._b_sum / e._b_n for e in (a, b))
            assert db == pytest.approx(da, abs=1e-9)
    assert a.measured_roll.measured_llt - a._b_sum / a._b_n > 0.25  # the turn rolled it
    # the scale divides adaptive_llt's departure, which b0's 0.0015 moves by 0.3 %
    assert b.measured_roll.scale == pytest.approx(a.measured_roll.scale, rel=5e-3)
    # the fault: the same stream with the bias estimate not subtracted drifts by c_phi * b * (t - t_straight)
    c = steer_model(P, ROLL_GAIN)[2]
    n, _, _, t_sum = b.measured_roll.straight_sums
    drift = (c[2] - c[1] * P.g_mps2) * 0.003 * (biased[-1]["time_s"] - t_sum / n) / ROLL_GAIN.roll_gain_kappa
    assert abs(drift) > 0.02  # 0.02 of LLT_B would be visible in the assertions above


def test_the_measured_roll_gain_scales_a_departure_that_eq_22_does_not_confirm():
    """A trailer whose suspension rolls 1.3 times less than its accelerometer-based LLT_B says (a c.g. the
    quasi-static model misreads): eq. 22 on that roll is smaller by s / 1.3 + (1 − s), s the roll term's share of it
    (the lateral-acceleration term is the same), so the scale the prediction starts from is that factor times the
    scale of the same stream where the two agree (with W ≈ 0, α is the plain least-squares ratio); measured within
    0.5 % (s varies a little over the turn), asserted within 1 %. The prediction's base is the straight-line value
    plus the scaled departure."""
    rows, phi = _rolling_stream()
    c = steer_model(P, ROLL_GAIN)[2]
    k_roll = c[2] - c[1] * P.g_mps2  # eq. 22 per rad of roll, its a_y − g φ term included
    share = k_roll * 0.029 / (k_roll * 0.029 + c[1])  # the stream's roll of 0.029 rad per m/s²
    est = PredictiveLLT(P, predictive=dataclasses_replace(ROLL_GAIN, roll_gain_prior_weight=1e-6))
    ref = PredictiveLLT(P, predictive=dataclasses_replace(ROLL_GAIN, roll_gain_prior_weight=1e-6))
    weak = [dict(r) for r in rows]
    for r in weak:
        r["roll_rate_trailer_radps"] /= 1.3  # the suspension rolls 1.3 times less than the specific force implies
    for r, rw in zip(rows, weak):
        ref.step(r)
        last = est.step(rw).llt_b
    assert est.measured_roll.scale / ref.measured_roll.scale == pytest.approx(share / 1.3 + (1.0 - share), rel=0.01)
    assert est.measured_roll.scale / ref.measured_roll.scale == pytest.approx(1.0 / 1.3, rel=0.1)
    b0 = est._b_sum / est._b_n
    assert est.measured_roll.base == pytest.approx(b0 + est.measured_roll.scale * (last - b0), rel=1e-12)


def test_the_measured_roll_gain_is_off_by_default_and_leaves_every_output_unchanged():
    """Off by default, it never moves (on a stream with a gyro bias and a turn). On with its scale held at 1
    (``roll_gain_range`` (1, 1)) it must give the default's outputs (to rounding): the option changes the prediction
    only through the scale."""
    rows, _ = _rolling_stream(bias=0.003)
    a = PredictiveLLT(P)
    b = PredictiveLLT(P, predictive=dataclasses_replace(ROLL_GAIN, roll_gain_range=(1.0, 1.0)))
    free = PredictiveLLT(P, predictive=ROLL_GAIN)
    moved = False
    for r in rows:
        ea, eb, ef = a.step(r), b.step(r), free.step(r)
        assert (ea.llt_b_valid, ea.llt_b_pred_valid) == (eb.llt_b_valid, eb.llt_b_pred_valid)
        for name in ("llt_a", "llt_b", "llt_b_pred"):  # b0 + 1 · (llt_b − b0) is llt_b to rounding
            va, vb = getattr(ea, name), getattr(eb, name)
            assert va == pytest.approx(vb, abs=1e-12) or (math.isnan(va) and math.isnan(vb)), name
        moved = moved or (math.isfinite(ef.llt_b_pred) and ef.llt_b_pred != ea.llt_b_pred)
    assert moved  # the free scale does change the prediction: the comparison above can fail
    assert PredictiveTuning().roll_gain_correction == 0.0
    assert a.measured_roll.scale == 1.0 and math.isnan(a.measured_roll.measured_llt)
    assert a.measured_roll.straight_sums[0] == 0 and b.measured_roll.straight_sums[0] > 0


@pytest.mark.parametrize(
    "field, value",
    [
        ("roll_gain_kappa", 0.0),
        ("roll_gain_range", (1.2, 1.6)),
        ("roll_gain_range", (0.0, 1.5)),
        ("roll_gain_learn_llt", -0.1),
    ],
)
def test_impossible_roll_gain_values_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PredictiveTuning(**{field: value})


def test_the_gyro_bias_is_the_first_straights_and_a_later_straight_does_not_move_it():
    """The fault: after a lane change the trailer still swings in roll on the next straight, and a bias averaged
    over every straight sample would take that swing for bias. Here the stream returns to its first straight's
    readings with the roll gyro reading 4 mrad/s more (a swinging trailer): the later straight samples are
    straights to ``adaptive_llt`` but the measured bias stays the first straight's."""
    bias = 0.003
    rows, _ = _rolling_stream(bias=bias)
    t_end = rows[-1]["time_s"]
    later = [
        dict(rows[k], time_s=round(t_end + 0.1 * (k + 1), 10), roll_rate_trailer_radps=bias + 0.004) for k in range(20)
    ]
    est = PredictiveLLT(P, predictive=ROLL_GAIN)
    for r in rows:
        est.step(r)
    assert est.measured_roll.calibrated
    assert est.measured_roll.gyro_bias_radps == pytest.approx(bias, abs=1e-12)
    n_before = est._cal.n
    for r in later:
        est.step(r)
    assert est._cal.n > n_before + 10  # they are straight samples
    assert est.measured_roll.gyro_bias_radps == pytest.approx(bias, abs=1e-12)
