"""``testbed.experiment.warning_bound``: the perfect predictor's ceiling, on synthetic truths with known answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from testbed.experiment import warning_bound as wb
from testbed.scenario.sensors import SENSOR_PROFILES

T = np.round(np.arange(0.0, 12.0001, 0.1), 1)


def _ramp(peak: float, t0: float = 2.0, t1: float = 6.0) -> np.ndarray:
    """LLT_B rising linearly from 0 at t0 to ``peak`` at t1, held there."""
    return np.clip((T - t0) / (t1 - t0), 0.0, 1.0) * peak


def _lift(t: float = 6.0) -> dict:
    return {"events": [{"kind": "trailer_wheel_lift", "time_s": t}], "max_abs_llt_b_true": 1.0}


def test_the_oracle_level_is_the_largest_magnitude_over_the_preview():
    x = np.array([0.0, 0.5, -1.0, 0.2, np.nan, 0.0])
    assert wb.oracle_level(x, 0.0, 1).tolist() == [0.5, 1.0, 1.0, 0.2, 0.0, 0.0]
    assert wb.oracle_level(x, 0.1, 0)[:4] == pytest.approx([0.1, 0.6, 0.9, 0.3])


def test_a_lift_is_warned_by_the_preview_and_not_without_it():
    """The ramp reaches θ = 0.9 at 5.6 s and lifts at 6.0 s: a 2 s preview alarms from 3.6 s (2.4 s ahead:
    warned), none alarms at 5.6 s (0.4 s ahead: not warned ≥ 1 s); a 1 s preview sits at 1.4 s."""
    th = [0.9]
    cols = list(wb.COLUMNS)
    for preview, warned in ((2.0, 1), (1.0, 1), (0.0, 0)):
        s = wb.score_oracle(T, _ramp(1.0), _lift(), [0.0], preview, th)[0]
        assert s[cols.index("lifts")] == 1 and s[cols.index("lifts_warned_1s")] == warned
        assert s[cols.index("runs_without_lift")] == 0


def test_a_run_without_a_lift_alarms_only_for_the_offsets_that_lift_its_peak_over_theta():
    """Peak 0.95 and θ 0.99: +0.05 alarms, −0.05 does not: half the draws; it is not clearly safe."""
    cols = list(wb.COLUMNS)
    summary = {"events": [], "max_abs_llt_b_true": 0.95}
    s = wb.score_oracle(T, _ramp(0.95), summary, [0.05, -0.05], 2.0, [0.99])[0]
    assert s[cols.index("runs_without_lift")] == 1 and s[cols.index("runs_without_lift_alarmed")] == 0.5
    assert s[cols.index("safe_runs")] == 0 and s[cols.index("nuisance_alarms_safe")] == 0


def test_the_expected_lifts_warned_follow_the_bias_distribution():
    """A lift at LLT_B = 1 held after it: a 2 s preview warns it ≥ 1 s ahead iff 1 + e ≥ θ, e = k b, b normal with
    the realistic σ: P = Φ((1 − θ) / (k σ)). With 4000 draws the mean is within 0.03 of it (4 standard errors)."""
    sigma = SENSOR_PROFILES["realistic"].accel_bias_sigma_mps2
    runs = [wb.TruthRun("a", "realistic", "dlc", T, _ramp(1.0), sigma)]
    table = wb.sweep(runs, {"a": _lift()}, draws=4000, seed=3, thetas=(0.94, 1.0))
    for th, got in zip(table["threshold"], table["lifts_warned_1s"]):
        expected = 0.5 * (1.0 + math.erf((1.0 - th) / (wb.STATIC_LLT_PER_MPS2 * sigma) / math.sqrt(2.0)))
        assert got == pytest.approx(expected, abs=0.03)
    again = wb.sweep(runs, {"a": _lift()}, draws=4000, seed=3, thetas=(0.94, 1.0))
    pd.testing.assert_frame_equal(table, again)  # the same seed, the same numbers
    ideal = wb.sweep([wb.TruthRun("a", "ideal", "dlc", T, _ramp(1.0), 0.0)], {"a": _lift()}, thetas=(1.0,))
    assert ideal["lifts_warned_1s"].tolist() == [1.0]  # no bias: the truth reaches 1.0 ≥ θ
    # the run's own bias: −0.01 m/s² (−0.012 of LLT_B) misses θ = 1.0 and warns at θ = 0.94
    own = wb.TruthRun("a", "realistic", "dlc", T, _ramp(1.0), sigma, -0.01)
    table = wb.sweep([own], {"a": _lift()}, bias="actual", thetas=(0.94, 1.0))
    assert table["lifts_warned_1s"].tolist() == [1.0, 0.0]
    with pytest.raises(SystemExit, match="its own accelerometer bias is not known"):
        wb.sweep(runs, {"a": _lift()}, bias="actual")


def test_the_ceiling_takes_the_most_lifts_within_the_budget_and_flags_the_edge():
    rows = [
        {
            "sensors": "ideal",
            "manoeuvre": "dlc",
            "threshold": th,
            "runs": 30.0,
            "two_wheeling": 0.0,
            "two_wheeling_warned_1s": 0.0,
            "lifts": 10.0,
            "lifts_warned_1s": w,
            "runs_without_lift": 20.0,
            "runs_without_lift_alarmed": a,
        }
        for th, w, a in ((0.8, 10.0, 9.0), (0.9, 9.0, 4.0), (0.95, 9.0, 2.0), (1.0, 5.0, 0.0))
    ]
    c = wb.ceiling(pd.DataFrame(rows), budget=5).iloc[0]
    assert c["threshold"] == 0.95 and c["budget_met"] and not c["at_sweep_edge"]  # ties: the higher θ
    assert c["lifts_warned_fraction"] == pytest.approx(0.9)
    assert wb.ceiling(pd.DataFrame(rows), budget=0.1, per_run=True).iloc[0]["threshold"] == 0.95  # 3 of 30 runs
    assert wb.ceiling(pd.DataFrame(rows), budget=0.05, per_run=True).iloc[0]["threshold"] == 1.0  # 1.5 runs
    c = wb.ceiling(pd.DataFrame(rows), budget=-1).iloc[0]
    assert not c["budget_met"] and c["threshold"] == 1.0 and not c["at_sweep_edge"]  # 1: no higher θ exists
    rows[0]["lifts_warned_1s"] = 10.5  # now the lowest θ wins, the sweep's edge
    assert wb.ceiling(pd.DataFrame(rows), budget=10).iloc[0]["at_sweep_edge"]


def _folder(tmp_path, csv_text: str | None = None):
    d = tmp_path / "runs"
    d.mkdir()
    for rid, sensors, truth, summary in (
        ("lift", "ideal", _ramp(1.0), _lift()),
        ("calm", "ideal", _ramp(0.5), {"events": [], "max_abs_llt_b_true": 0.5}),
    ):
        cfg = {"manoeuvre": "dlc", "loading": "full", "speed_kmh": 80, "sensors": sensors}
        summary = {**summary, "config": cfg}
        (d / f"{rid}.json").write_text(json.dumps({"status": "ok", "summary": summary}))
        pd.DataFrame({"time_s": T, "llt_a_true": 0.0, "llt_b_true": truth}).to_csv(d / f"{rid}.llt.csv", index=False)
    if csv_text is not None:
        (d / "lift.llt.csv").write_text(csv_text)
    return tmp_path


def test_the_command_prints_the_ceiling_of_a_campaign_folder(tmp_path, capsys):
    out = tmp_path / "sweep.csv"
    assert wb.main([str(_folder(tmp_path)), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "a perfect 2 s predictor" in text and "ideal" in text
    table = pd.read_csv(out)
    assert len(table) == len(wb.THETAS) and table["lifts_warned_1s"].eq(1.0).all()
    assert table["runs_without_lift_alarmed"].eq(0.0).all()
    assert wb.main([str(tmp_path), "--bias", "actual"]) == 0
    assert "each run's own bias" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "csv_text", "needle"),
    [
        (["--preview", "4"], None, "--preview 4.0"),
        (["--draws", "0"], None, "--draws 0"),
        ([], "time_s,llt_b_true\n0,x\n", "not a readable time course"),
        ([], "time_s,other\n0,1\n", "no time_s / llt_b_true"),
    ],
)
def test_bad_input_stops_with_one_line(tmp_path, args, csv_text, needle):
    with pytest.raises(SystemExit) as exc:
        wb.main([str(_folder(tmp_path, csv_text)), *args])
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg and msg.startswith("error:")


def test_a_missing_folder_stops_with_one_line(tmp_path):
    with pytest.raises(SystemExit, match="no such campaign folder"):
        wb.main([str(tmp_path / "nope")])


def test_a_runs_own_bias_is_the_one_its_configuration_draws():
    """The realistic run's bias, rebuilt from its configuration, is the simulator's own draw (the same generator
    as ``simulate`` gives ``SensorModel``), and an ideal run's is 0."""
    from testbed.records.config import RunConfig
    from testbed.scenario.sensors import SensorModel

    cfg = {"manoeuvre": "dlc", "loading": "full", "speed_kmh": 80, "sensors": "realistic"}
    config = RunConfig.from_dict(cfg)
    drawn = SensorModel(config.sensor_profile(), config.rng(), 0.1).accel_bias_mps2[1]
    tc = pd.DataFrame({"time_s": T, "llt_b_true": _ramp(1.0)})
    run = wb.truth_run("r", {"config": config.to_dict()}, tc)
    assert run.bias_mps2 == drawn != 0.0 and run.bias_sigma_mps2 == SENSOR_PROFILES["realistic"].accel_bias_sigma_mps2
    ideal = wb.truth_run("i", {"config": {**config.to_dict(), "sensors": "ideal"}}, tc)
    assert ideal.bias_mps2 == 0.0 and ideal.bias_sigma_mps2 == 0.0


def test_a_configuration_that_does_not_load_stops_with_one_line():
    tc = pd.DataFrame({"time_s": T, "llt_b_true": _ramp(1.0)})
    with pytest.raises(ValueError, match="run a: its configuration does not load") as exc:
        wb.truth_run("a", {"config": {"manoeuvre": "dlc", "loading": "nope", "speed_kmh": 80}}, tc)
    assert "\n" not in str(exc.value)


def test_a_gain_error_warns_a_lift_as_often_as_its_distribution_says():
    """The oracle reads g × LLT_B: a lift at LLT_B = 1 is warned iff g ≥ θ, P = Φ((1 − θ) / σ_g); 4000 draws: within
    0.03. The bias draws stay those of the run without a gain error (their own generator)."""
    runs = [wb.TruthRun("a", "ideal", "dlc", T, _ramp(1.0), 0.0)]
    table = wb.sweep(runs, {"a": _lift()}, draws=4000, seed=1, thetas=(0.95,), gain_sigma=0.05)
    expected = 0.5 * (1.0 + math.erf((1.0 - 0.95) / 0.05 / math.sqrt(2.0)))
    assert table["lifts_warned_1s"].iloc[0] == pytest.approx(expected, abs=0.03)
    # run b (its own row: another manoeuvre) draws its biases after run a's gains: with one generator for both,
    # its draws would move, and so would its figures at some θ of the sweep
    sigma = SENSOR_PROFILES["realistic"].accel_bias_sigma_mps2
    real = [wb.TruthRun(r, "realistic", m, T, _ramp(1.0), sigma) for r, m in (("a", "dlc"), ("b", "spiral"))]
    lifts = {"a": _lift(), "b": _lift()}
    alone = wb.sweep(real, lifts, draws=50, seed=1)
    both = wb.sweep(real, lifts, draws=50, seed=1, gain_sigma=1e-12)
    b_alone, b_both = (t[t["manoeuvre"] == "spiral"].reset_index(drop=True) for t in (alone, both))
    pd.testing.assert_frame_equal(b_both, b_alone)  # the same bias draws
    with pytest.raises(SystemExit, match="gain sigma -0.1: must be a number >= 0"):
        wb.sweep(runs, {"a": _lift()}, gain_sigma=-0.1)
