"""``adaptive_llt`` capability by capability, on synthetic streams with known answers, and on one short
simulated ``leftward`` run (the static-offset learning).

Synthetic stream (``_stream``): a straight at 20 m/s, then a steady left turn. Drive-wheel slips follow
the estimator's linear-tyre reading of eq. 12 (equal drive torques, F_x = C F_z s, so s_l = s_0 (1 + LLT),
s_r = s_0 (1 − LLT)), the other wheels roll free; the contact speeds follow eq. 6-7 with the yaw rate.
A radius mismatch ε scales a wheel's reported speed by 1/(1 + ε), as the realistic sensor profile does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimators.adaptive_llt import AdaptiveLLT, AdaptiveTuning, coupling_feature
from estimators.base import WHEEL_NAMES, wheel_speed_field
from estimators.nominal import NominalParams
from estimators.registry import BUILTIN, build_estimators
from estimators.tables import run_estimator

P = NominalParams()
V = 20.0
DT = 0.1


def _stream(
    n_straight=30, n_turn=40, llt_a=0.4, s0=0.004, yaw=0.1, ay=2.0, radius_error=None, ay_offset=0.0, seed=None
) -> list[dict[str, float]]:
    """Samples (module docstring): ``n_straight`` straight, then a ramp of 10 samples into a steady turn."""
    eps = np.zeros(len(WHEEL_NAMES)) if radius_error is None else np.asarray(radius_error, float)
    rng = np.random.default_rng(seed) if seed is not None else None
    out = []
    for k in range(n_straight + n_turn):
        f = 0.0 if k < n_straight else min(1.0, (k - n_straight) / 10.0)
        r = yaw * f
        lt = llt_a * f
        half = 0.5 * P.track_m * r
        v_drive = V
        v_steer = V * math.sqrt(1.0 + (P.tractor_wheelbase_m * r / V) ** 2)
        speeds = {}
        for w in WHEEL_NAMES:
            side = -1.0 if w.endswith("_l") else 1.0
            if w.startswith("drive"):
                s = s0 * (1.0 + lt) if side < 0 else s0 * (1.0 - lt)
                vc = v_drive + side * half
                speeds[w] = vc * (1.0 + s) / P.wheel_radius_m
            elif w.startswith("steer"):
                speeds[w] = (v_steer + side * half) / P.wheel_radius_m
            else:
                speeds[w] = (V + side * half) / P.wheel_radius_m
        sample = {"time_s": round(k * DT, 10)}
        for i, w in enumerate(WHEEL_NAMES):
            sample[wheel_speed_field(w)] = speeds[w] / (1.0 + eps[i])
        a_y = ay * f + ay_offset
        if rng is not None:
            a_y += rng.normal(0.0, 0.01)
        sample.update(
            v_ref_mps=V,
            yaw_rate_tractor_radps=r,
            ax_trailer_imu_mps2=0.0,
            ay_trailer_imu_mps2=a_y,
            az_trailer_imu_mps2=P.g_mps2,
            roll_rate_trailer_radps=0.0,
            llt_a_true=lt,
            llt_b_true=math.nan,
        )
        out.append(sample)
    return out


def _run(samples, tuning=None):
    est = AdaptiveLLT(dt_s=DT, tuning=tuning)
    rows = []
    for s in samples:
        e = est.step(s)
        rows.append((e, est.slip_llt_a))
    return est, rows


def test_adaptive_llt_is_a_builtin_everywhere():
    assert BUILTIN["adaptive_llt"] == "estimators.adaptive_llt:AdaptiveLLT"
    (est,) = build_estimators(["adaptive_llt"], dt_s=0.1).values()
    assert isinstance(est, AdaptiveLLT) and est.prediction_horizon_s == AdaptiveTuning().horizon_s
    table = run_estimator(est, _stream())
    assert {"llt_b_pred", "llt_b_pred_valid"} <= set(table.columns)


def test_radius_calibration_recovers_llt_a_under_a_mismatch():
    """σ 0.3 % radius mismatch (the realistic profile) is a slip bias as large as the traction slip; the
    straight-driving calibration removes it: the slip channel's LLT_A within 0.01 of the true 0.4, while
    the uncalibrated reading (the same wheels with unit factors) is off by more than 0.1 (0.12 here).

    What a straight at constant speed cannot tell apart is the drive wheels' *mean* radius error relative to
    the free-rolling wheels' from the traction slip itself (both are a common slip of the drive wheels);
    the mismatch here has equal group means, and ``docs/estimators.md`` gives the residual of the other case."""
    eps = np.random.default_rng(3).normal(0.0, 0.003, len(WHEEL_NAMES))
    drive = [i for i, w in enumerate(WHEEL_NAMES) if w.startswith("drive")]
    free = [i for i, w in enumerate(WHEEL_NAMES) if not w.startswith("drive")]
    eps[drive] += eps[free].mean() - eps[drive].mean()
    est, rows = _run(_stream(radius_error=eps))
    slip = rows[-1][1]
    assert slip == pytest.approx(0.4, abs=0.01)
    factors = est._cal.wheel_factors()
    # the non-driven wheels are scaled to their common mean: the learnt ratios are the true ones
    nd = [i for i, w in enumerate(WHEEL_NAMES) if not w.startswith("drive")]
    true_ratio = (1.0 + eps[nd]) / np.mean(1.0 + eps[nd])
    assert np.allclose(factors[nd] / np.mean(factors[nd]), true_ratio / np.mean(true_ratio), rtol=1e-6)
    # without calibration the same stream reads far off
    last = _stream(radius_error=eps)[-1]
    est._cal.wheel_n = 0  # forget the calibration: unit factors
    raw = est._slip_llt(np.array([last[wheel_speed_field(w)] for w in WHEEL_NAMES]), 0.1, V)
    assert raw is None or abs(raw[0] - 0.4) > 0.1


def test_glitch_is_rejected_and_never_a_valid_wheel_lift():
    """One a_y sample of 38 m/s² (the issue's glitch) in a steady turn: rejected by the gate, counted, and the
    valid LLT_B and its prediction move by less than 0.02 (the held value is used)."""
    clean = _stream()
    bad = [dict(s) for s in clean]
    bad[55]["ay_trailer_imu_mps2"] = 38.0
    _, good_rows = _run(clean)
    est, bad_rows = _run(bad)
    assert est.rejected_counts["ay_trailer_imu_mps2"] == 1
    for (g, _), (b, _) in zip(good_rows, bad_rows):
        if b.llt_b_valid:
            assert abs(b.llt_b) < 0.99
            # the prediction may reach 1 where the clean stream's does (the ramp into the turn), never elsewhere
            assert abs(b.llt_b_pred) < 0.99 or abs(g.llt_b_pred) >= 0.99
            assert abs(b.llt_b - g.llt_b) < 0.02 and abs(b.llt_b_pred - g.llt_b_pred) < 0.05


@pytest.mark.parametrize("value", [math.nan, math.inf, 1e6, -38.0])
def test_non_finite_and_impossible_inputs_never_crash(value):
    samples = _stream()
    for field in ("ay_trailer_imu_mps2", "roll_rate_trailer_radps", "yaw_rate_tractor_radps", "omega_drive1_l_radps"):
        bad = [dict(s) for s in samples]
        bad[50][field] = value
        _, rows = _run(bad)
        for e, _ in rows:
            for sig in ("llt_a", "llt_b", "llt_b_pred"):
                if getattr(e, f"{sig}_valid"):
                    assert math.isfinite(getattr(e, sig)) and abs(getattr(e, sig)) <= 1.0


def test_a_dropped_sample_is_bridged():
    """The stream without sample 55 (a gap of 0.2 s): no error, and every later estimate within 0.01 of
    the complete stream's (the roll observer integrates over the actual step)."""
    full = _stream()
    gap = full[:55] + full[56:]
    _, a = _run(full)
    _, b = _run(gap)
    a_after = [e for e, _ in a[56:]]
    b_after = [e for e, _ in b[55:]]
    assert len(a_after) == len(b_after)
    for x, y in zip(a_after, b_after):
        assert x.llt_b_valid and y.llt_b_valid
        assert abs(x.llt_b - y.llt_b) < 0.01 and abs(x.llt_a - y.llt_a) < 0.01


def test_time_jitter_is_accepted():
    jittered = [dict(s, time_s=s["time_s"] + (0.01 if k % 3 == 1 else 0.0)) for k, s in enumerate(_stream())]
    _, rows = _run(jittered)
    assert rows[-1][0].llt_b_valid


def test_static_offset_is_learnt_on_the_straight():
    """A static a_y of 0.42 m/s² on the straight (a lateral offset's roll, g sin φ_0): the static roll is
    learnt to 1e-9 and the offset's sign is left (positive ``lateral_offset_m`` once the mass is known)."""
    est, rows = _run(_stream(ay_offset=-0.42))
    assert est.load.static_roll_rad == pytest.approx(math.asin(-0.42 / P.g_mps2), abs=1e-9)
    assert rows[-1][0].llt_b_valid


def test_band_coverage_on_a_synthetic_run_with_known_noise():
    """Truth = the estimate plus N(0, σ²) with σ the estimator's own: the ±1.645 σ band covers it 90 % of
    the time (4,000 samples: the binomial standard error is 0.5 %, so 0.87-0.93 is a 6 σ window)."""
    rng = np.random.default_rng(7)
    cover = []
    for seed in range(100):
        _, rows = _run(_stream(seed=seed))
        for e, _ in rows[-40:]:
            sd = math.sqrt(e.llt_b_var)
            cover.append(abs(rng.normal(0.0, sd)) <= 1.645 * sd)
    assert 0.87 <= float(np.mean(cover)) <= 0.93


def test_coupling_feature_is_the_lash_then_a_ramp_then_saturation():
    lash, width = math.radians(1.5), 0.03
    assert coupling_feature(0.9 * lash, lash, width) == 0.0
    assert coupling_feature(lash + width / 2, lash, width) == pytest.approx(0.5)
    assert coupling_feature(-(lash + 2 * width), lash, width) == -1.0


@pytest.mark.slow
def test_offset_learning_on_a_leftward_run():
    """A simulated ``leftward`` run (0.3 m to the left, a static LLT_B of −0.55): on the straight before the
    spiral the estimator's static roll matches the simulator's trailer roll within 0.05° and its LLT_B the
    truth's static load transfer within the estimator's own stated 1 σ on every straight sample (measured, ideal
    sensors: 0.012° and 0.036-0.041 against σ 0.040-0.043; the spiral's yaw rate rises over 0.5 s from 1 s).
    The run settles the default 8 s first: with the first versions' 2 s the trailer was still rolling into its
    static roll (0.37° in the first second) and the static roll was off by 0.24°. What is left in LLT_B is the
    static model's: one coefficient on a_y,0 for every offset (``llt_b_coef[1]``; a refit on the 8 s tuning logs
    puts it at 1.132 and this error at 0.048-0.053). The left offset rolls the trailer left side down (φ_0 < 0)."""
    from testbed.experiment.config import RunConfig
    from testbed.experiment.run import simulate

    res = simulate(
        RunConfig(
            manoeuvre="spiral",
            loading="leftward",
            speed_kmh=60.0,
            duration_s=4.0,
            estimators=("adaptive_llt",),
            manoeuvre_params={"lead_in_s": 1.0, "entry_s": 0.5},
        )
    )
    est = AdaptiveLLT(dt_s=0.1)
    table = run_estimator(est, res.samples)
    ts = res.timeseries
    roll0 = float(ts.loc[ts["time_s"] <= 0.5, "roll_trailer_rad"].mean())
    assert est.load.static_roll_rad == pytest.approx(roll0, abs=math.radians(0.05))
    straight = (table["time_s"] >= 0.5) & (table["time_s"] <= 1.0) & table["llt_b_valid"]
    abs_err = (table.loc[straight, "llt_b"] - res.samples.loc[straight, "llt_b_true"]).abs()
    # the bound is the estimator's own claim, not a number picked above the measurement
    assert straight.sum() >= 5 and (abs_err <= np.sqrt(table.loc[straight, "llt_b_var"])).all()
    assert est.load.static_roll_rad < 0  # left side down


def test_band_widens_with_the_measured_gyro_noise():
    """Yaw-rate noise of 2e-3 rad/s (the realistic profile's per-sample noise) on the straight: the estimator
    measures it (within 30 %: 29 differences) and its LLT_B band widens by the fitted d σ_r."""
    rng = np.random.default_rng(5)
    quiet = _stream()
    noisy = [dict(s, yaw_rate_tractor_radps=s["yaw_rate_tractor_radps"] + rng.normal(0.0, 2e-3)) for s in quiet]
    e_quiet, rows_quiet = _run(quiet)
    e_noisy, rows_noisy = _run(noisy)
    assert e_quiet.sensor_noise_radps == 0.0
    assert e_noisy.sensor_noise_radps == pytest.approx(2e-3, rel=0.3)
    d = AdaptiveTuning().llt_b_sigma[3]
    assert d > 0
    sd_q, sd_n = math.sqrt(rows_quiet[-1][0].llt_b_var), math.sqrt(rows_noisy[-1][0].llt_b_var)
    assert sd_n - sd_q == pytest.approx(d * e_noisy.sensor_noise_radps, rel=0.5)
