"""``testbed.experiment.gain_spread``: the per-run LLT_B gain and the first steer's quantities, with known answers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from estimators.adaptive_llt import AdaptiveLLT
from estimators.base import sensor_sample
from testbed.experiment import gain_spread as gs
from testbed.experiment.tuning import TuningRun
from tests.estimators.test_estimators_predictive import _steer_stream

RHO = 0.02  # rad per m/s²: the synthetic trailer's roll gradient


def _run(k: float) -> TuningRun:
    """A turn whose truth swings ``k`` times as far as adaptive_llt's own estimate: the gain is 1 / k. The trailer
    rolls by ``RHO`` per m/s² of its specific force (its gyro reads the difference quotient, so the integrated roll
    is exactly RHO × the change of a_y)."""
    rows = _steer_stream(ay=2.5, n_turn=40)
    for prev, r in zip(rows, rows[1:]):
        dt = r["time_s"] - prev["time_s"]
        r["roll_rate_trailer_radps"] = RHO * (r["ay_trailer_imu_mps2"] - prev["ay_trailer_imu_mps2"]) / dt
    rows[0]["roll_rate_trailer_radps"] = 0.0
    est = AdaptiveLLT(dt_s=0.1)
    b = []
    for r in rows:
        e = est.step(sensor_sample(r))
        b.append(e.llt_b if e.llt_b_valid else np.nan)
    b = np.array(b)
    first = b[np.isfinite(b)][: gs.N_STRAIGHT].mean()
    df = pd.DataFrame(rows)
    df["llt_b_true"] = np.where(np.isfinite(b), 0.1 + k * (b - first), 0.1)
    df["llt_a_true"] = 0.0
    return TuningRun("dlc-synthetic", "ideal", "dlc", df, {}, "synthetic")


@pytest.mark.parametrize("k", [0.8, 1.0, 1.25])
def test_the_gain_is_the_estimates_swing_over_the_truths(k):
    g = gs.run_gain(_run(k))
    assert g is not None and g["gain"] == pytest.approx(1.0 / k, rel=1e-9)
    assert g["loading"] == "synthetic" and g["axle_load_100kn"] > 0 and g["t_first_steer_s"] > 0
    # the gyro-integrated roll over the first steer is RHO per m/s² of the specific force's change
    assert g["rho_mrad"] == pytest.approx(1000.0 * RHO, rel=1e-3)
    assert g["q"] == pytest.approx(g["rho_mrad"] / g["axle_load_100kn"])
    assert g["static_dir"] == pytest.approx(0.0, abs=1e-9)


def test_a_run_without_a_swing_has_no_gain():
    run = _run(1.0)
    run.samples["llt_b_true"] = 0.1  # the truth never departs by 0.2
    assert gs.run_gain(run) is None
    assert gs.gains([run]).empty


def test_the_fit_recovers_a_linear_law_and_divides_it_out():
    rng = np.random.default_rng(0)
    q, f = rng.uniform(10, 22, 40), rng.uniform(0.5, 1.5, 40)
    df = pd.DataFrame({"sensors": ["ideal", "realistic"] * 20, "q": q, "axle_load_100kn": f})
    df["gain"] = 1.4 - 0.025 * q + 0.08 * f
    coef, sd = gs.fit(df, ("q", "axle_load_100kn"))
    assert coef == pytest.approx([1.4, -0.025, 0.08], abs=1e-9)
    assert sd["ideal"] == pytest.approx(0.0, abs=1e-9) and sd["realistic"] == pytest.approx(0.0, abs=1e-9)
    assert gs.apply_fit(df, ("q", "axle_load_100kn"), coef)["gain_left"].to_numpy() == pytest.approx(1.0)


@pytest.mark.parametrize("args", [["nope"], ["{tmp}", "--fit-on", "nope"]])
def test_a_missing_folder_stops_with_one_line(tmp_path, args):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    with pytest.raises(SystemExit, match="error: nope: no such campaign folder"):
        gs.main(argv)


def test_the_command_prints_the_spread_and_the_fits(monkeypatch, capsys, tmp_path):
    runs = [_run(0.8), _run(1.0), _run(1.25)]
    for i, r in enumerate(runs):
        object.__setattr__(r, "run_id", f"dlc-{i}")
    monkeypatch.setattr(gs, "load_runs", lambda folder: runs)
    out = tmp_path / "g.csv"
    assert gs.main([str(tmp_path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "per-run LLT_B gain" in text and "q, axle load" in text
    assert pd.read_csv(out)["gain"].to_numpy() == pytest.approx([1.25, 1.0, 0.8])


def test_eq22_on_the_measured_roll_reads_the_suspension_law():
    """eq. 22's departure on a known roll: 2 K_φs,r φ / (T F) + 2 z_r (a_y − g φ) / (g T), less its straight-line
    value; at Table 2's axle load, a missing one reads as Table 2's."""
    from estimators.nominal import NominalParams

    p = NominalParams()
    rate = np.r_[np.zeros(gs.N_STRAIGHT), np.full(10, 0.01)]  # 0.01 rad/s for 1 s
    da = np.r_[np.zeros(gs.N_STRAIGHT), np.linspace(0.1, 1.0, 10)]
    y = gs._eq22(da, rate, 0.1, p.rear_load_static_n)
    phi = np.cumsum(rate * 0.1)
    want = 2 * p.roll_stiffness_rear_nm_per_rad * phi / (p.track_m * p.rear_load_static_n)
    want = want + 2 * p.roll_axis_height_m * (da - p.g_mps2 * phi) / (p.g_mps2 * p.track_m)
    assert y == pytest.approx(want - want[: gs.N_STRAIGHT].mean(), abs=1e-12)
    assert gs._eq22(da, rate, 0.1, float("nan")) == pytest.approx(y, abs=1e-12)
    half = gs._eq22(da, rate, 0.1, 2 * p.rear_load_static_n)  # twice the load: half the suspension's share
    assert half[-1] < y[-1]


def test_the_gain_stops_at_the_lift():
    """Samples after the truth first exceeds 0.97 (the lift) do not count: a truth that jumps to 1 and a roll that
    runs on afterwards leave the gain of the swing before."""
    run = _run(1.0)
    before = gs.run_gain(run)
    tr = run.samples["llt_b_true"].to_numpy().copy()
    tr[-5:] = 1.0
    run.samples["llt_b_true"] = tr
    after = gs.run_gain(run)
    assert before is not None and after is not None and after["gain"] == pytest.approx(before["gain"], rel=1e-3)


def test_the_measured_roll_gain_with_its_scale_held_at_one_is_adaptive_llts_gain(monkeypatch):
    """``gain_measured_roll`` is the gain of the base ``predictive_llt`` starts from with the measured-roll gain:
    the straight-line value plus the departure times the learnt scale. With the scale held at 1 (a prior weight
    no run can move) that base is ``adaptive_llt``'s estimate, so the two gains agree exactly; with the default
    weight the scale moves and the gain with it. Without a configuration there are no sensor errors to rebuild."""
    import dataclasses

    run = _run(1.25)
    free = gs.run_gain(run)
    monkeypatch.setattr(gs, "MEASURED_ROLL", dataclasses.replace(gs.MEASURED_ROLL, roll_gain_prior_weight=1e12))
    held = gs.run_gain(run)
    assert held is not None and free is not None
    assert held["gain_measured_roll"] == pytest.approx(held["gain"], rel=1e-12)
    assert free["gain_measured_roll"] != pytest.approx(free["gain"], rel=1e-3)
    assert "twin" not in held and "gyro_bias_error_mradps" not in held


def test_the_twin_effect_regresses_the_realistic_gain_change_on_the_sensor_errors():
    """Known answer: realistic gains whose change against the ideal twin is exactly 0.02 b − 0.5 e (b the gyro-bias
    error in mrad/s, e the relative axle-load error) leave no residual, and the correlations are numpy's."""
    rng = np.random.default_rng(3)
    b, e = rng.normal(0, 0.6, 12), rng.normal(0, 0.06, 12)
    twins = [f"dlc|load{i}|70|" for i in range(12)]
    ideal = pd.DataFrame({"sensors": "ideal", "twin": twins, "gain_measured_roll": rng.uniform(0.9, 1.1, 12)})
    effect = 0.02 * b - 0.5 * e
    real = pd.DataFrame(
        {
            "sensors": "realistic",
            "twin": twins,
            "gain_measured_roll": ideal["gain_measured_roll"] * (1 + effect),
            "gyro_bias_error_mradps": b,
            "axle_load_error_rel": e,
        }
    )
    rows, figs = gs.twin_effect(pd.concat([ideal, real], ignore_index=True))
    np.testing.assert_allclose(rows["effect"], effect, atol=1e-12)
    assert figs["runs"] == 12 and figs["residual_sd"] < 1e-12
    assert figs["effect_sd"] == pytest.approx(np.std(effect, ddof=1))
    assert figs["r_gyro_bias"] == pytest.approx(np.corrcoef(effect, b)[0, 1])
    assert figs["r_axle_load"] == pytest.approx(np.corrcoef(effect, e)[0, 1])
