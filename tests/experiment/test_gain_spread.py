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


@pytest.mark.parametrize("k", [0.8, 1.0, 1.6])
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
