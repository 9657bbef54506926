"""simulate() and `llt-testbed simulate`: columns, sampling, determinism, estimators, events, CLI."""

import json

import numpy as np
import pandas as pd
import pytest

from estimators.base import SAMPLE_FIELDS, EstimatorError
from testbed.cli import main
from testbed.experiment import run as run_mod
from testbed.experiment.config import ConfigError, RunConfig
from testbed.experiment.run import POSE_FIELDS, TIMESERIES_COLUMNS, simulate
from testbed.scenario.manoeuvres import run_duration_s
from testbed.sim.simulator import DRAWN_LINKS
from testbed.vehicle.params import WHEEL_NAMES, default_vehicle
from testbed.vehicle.truth import EVENT_KINDS

SHORT = dict(manoeuvre="dlc", loading="full", speed_kmh=60.0, duration_s=1.0, settle_s=0.5)


@pytest.fixture(scope="module")
def realistic_pair():
    cfg = RunConfig(**SHORT, sensors="realistic", seed=3, estimators=("static_ay",))
    return simulate(cfg), simulate(cfg)


def test_result_tables_have_the_documented_columns_and_sampling(realistic_pair):
    r, _ = realistic_pair
    ts = r.timeseries
    assert list(ts.columns) == list(TIMESERIES_COLUMNS)
    assert len(set(TIMESERIES_COLUMNS)) == len(TIMESERIES_COLUMNS)
    for f in SAMPLE_FIELDS:
        assert f in ts.columns
    for w in WHEEL_NAMES:
        assert f"fz_{w}_n" in ts.columns
    # 100 Hz from t = 0 to t = duration inclusive, on the integer step grid
    np.testing.assert_allclose(ts["time_s"], np.arange(101) * 0.01, atol=1e-12)
    assert np.all(np.isfinite(ts.drop(columns=["path_error_m"]).to_numpy()))
    assert list(r.poses.columns) == ["time_s", *(f"{lk}_{f}" for lk in DRAWN_LINKS for f in POSE_FIELDS)]
    assert len(r.poses) == len(ts) and np.array_equal(r.poses["time_s"], ts["time_s"])
    q = r.poses[[f"trailer_{c}" for c in ("qx", "qy", "qz", "qw")]].to_numpy()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    # estimator samples: every 10th output sample (10 Hz), with the truth beside the sensor fields
    assert list(r.samples.columns) == [*SAMPLE_FIELDS, "llt_a_true", "llt_b_true"]
    np.testing.assert_allclose(r.samples["time_s"], np.arange(11) * 0.1, atol=1e-12)
    np.testing.assert_array_equal(r.samples["llt_b_true"], ts["llt_b_true"].iloc[::10])
    assert list(r.estimates) == ["static_ay"] and len(r.estimates["static_ay"]) == len(r.samples)
    s = r.summary
    for k in (
        "rolled_over",
        "rollover_time_s",
        "wheel_lift_time_s",
        "max_abs_llt_a_true",
        "max_abs_llt_b_true",
        "rms",
        "config",
        "timing",
    ):
        assert k in s, k
    assert s["config"] == r.config.to_dict() and s["rolled_over"] is False and s["rollover_time_s"] is None
    assert set(s["rms"]["static_ay"]) == {"llt_a", "llt_b"}
    assert s["timing"]["wall_time_s"] > 0
    assert s["max_abs_llt_b_true"] == pytest.approx(np.abs(ts["llt_b_true"]).max())
    assert [e.message for e in r.events if e.kind == "phase"][0] == "manoeuvre phase: lead-in"
    json.loads(run_mod.summary_json(s))  # JSON-ready


def test_same_configuration_gives_identical_results(realistic_pair):
    a, b = realistic_pair
    pd.testing.assert_frame_equal(a.timeseries, b.timeseries, check_exact=True)
    pd.testing.assert_frame_equal(a.poses, b.poses, check_exact=True)
    pd.testing.assert_frame_equal(a.samples, b.samples, check_exact=True)
    pd.testing.assert_frame_equal(a.estimates["static_ay"], b.estimates["static_ay"], check_exact=True)
    strip = lambda s: {k: v for k, v in s.items() if k != "timing"}  # noqa: E731 - wall time differs
    assert strip(a.summary) == strip(b.summary)
    assert a.events == b.events


def test_sensor_noise_does_not_touch_the_physics(realistic_pair):
    noisy, _ = realistic_pair
    ideal = simulate(RunConfig(**SHORT, sensors="ideal", estimators=()))
    truth_cols = [c for c in TIMESERIES_COLUMNS if c not in SAMPLE_FIELDS]
    pd.testing.assert_frame_equal(noisy.timeseries[truth_cols], ideal.timeseries[truth_cols], check_exact=True)
    assert not np.array_equal(noisy.timeseries["ay_trailer_imu_mps2"], ideal.timeseries["ay_trailer_imu_mps2"])
    # ideal sensors report the exact signals
    ts = ideal.timeseries
    np.testing.assert_array_equal(ts["roll_rate_trailer_radps"], ts["roll_rate_trailer_true_radps"])
    np.testing.assert_array_equal(ts["v_ref_mps"], ts["speed_mps"])


@pytest.fixture(scope="module")
def spiral_past_rollover():
    # full load, 60 km/h, a spiral far harsher than the default (its yaw rate rising slowly over 14 s to
    # 12 deg/s, 0.36 g): the trailer lifts its wheels near its lift threshold (0.24 g), then the drive
    # axles, and the combination two-wheels and rolls over as one unit (the latched fifth wheel)
    mp = {"yaw_rate_dps": 12.0, "entry_s": 14.0}
    return simulate(
        RunConfig(
            manoeuvre="spiral", loading="full", speed_kmh=60.0, duration_s=15.0, estimators=(), manoeuvre_params=mp
        )
    )


def test_a_spiral_past_rollover_records_lift_then_rollover_and_ends_cleanly(spiral_past_rollover):
    r = spiral_past_rollover
    s = r.summary
    kinds = [e["kind"] for e in s["events"]]
    assert kinds[0] == "trailer_wheel_lift" and kinds[-1] == "rollover" and kinds.count("rollover") == 1
    assert set(kinds) <= set(EVENT_KINDS)
    assert all(set(e) == {"kind", "time_s", "unit", "detail"} for e in s["events"])
    lift, roll = s["events"][0], s["events"][-1]
    assert lift["unit"] == "trailer" and roll["unit"] == "vehicle" and "rolled over" in roll["detail"]
    assert 8.0 < lift["time_s"] < roll["time_s"] < 15.0
    t = {k: [e["time_s"] for e in s["events"] if e["kind"] == k][0] for k in kinds}
    assert t["trailer_wheel_lift"] < t["drive_axle_lift"] <= t["two_wheeling_start"] < t["rollover"]
    # rolled_over and its time follow from the rollover event alone; the run ends at that sample
    assert s["rolled_over"] is True and s["rollover_time_s"] == roll["time_s"] == r.timeseries["time_s"].iloc[-1]
    assert s["rollover_unit"] == "vehicle" and len(r.poses) == len(r.timeseries)
    assert s["wheel_lift_time_s"]["trailer"] == lift["time_s"]
    # the trailer's lateral acceleration at lift is near its static lift threshold (0.243 g at full load:
    # validate's tilt test; the quasi-static spiral's roll lags a little: within 0.02 g)
    ts = r.timeseries
    ay_lift = float(np.interp(lift["time_s"], ts["time_s"], ts["ay_trailer_mps2"])) / 9.81
    assert ay_lift == pytest.approx(0.243, abs=0.02)
    assert [e.kind for e in r.events][-1] == "rollover"
    assert s["imu_ranges"]["ay_g"][1] > 0.2 and set(s["imu_ranges"]) == {"ax_g", "ay_g", "az_g", "roll_rate_dps"}


def test_a_two_wheeling_lane_change_that_lands_is_no_rollover():
    # the latched fifth wheel (the default) couples the tractor in, so the drive axles lift too: full
    # load, 80 km/h, the ISO course stretched by 1.4 two-wheels for about 0.5 s (every wheel of one side
    # off but the steer axle's) and lands
    v = default_vehicle("full")
    mp = {"length_scale": 1.4}
    cfg = RunConfig(
        manoeuvre="dlc_iso",
        loading="full",
        speed_kmh=80.0,
        duration_s=run_duration_s("dlc_iso", 80 / 3.6, mp),
        estimators=(),
        manoeuvre_params=mp,
    )
    s = simulate(cfg, vehicle=v).summary
    kinds = [e["kind"] for e in s["events"]]
    assert "rollover" not in kinds and s["rolled_over"] is False and s["rollover_time_s"] is None
    assert {"trailer_wheel_lift", "drive_axle_lift", "two_wheeling_start", "two_wheeling_end"} <= set(kinds)
    starts = [e for e in s["events"] if e["kind"] == "two_wheeling_start"]
    ends = [e for e in s["events"] if e["kind"] == "two_wheeling_end"]
    assert len(starts) == len(ends) and all(a["time_s"] < b["time_s"] for a, b in zip(starts, ends))
    assert s["two_wheeling_s"] == pytest.approx(sum(b["time_s"] - a["time_s"] for a, b in zip(starts, ends)))
    assert s["two_wheeling_s"] > 0.1 and "after" in ends[0]["detail"]
    assert s["duration_recorded_s"] == cfg.duration_s


def test_configurations_that_cannot_run_fail_before_simulating():
    with pytest.raises(ConfigError, match="control"):
        simulate(RunConfig(**SHORT, dt_s=0.004, output_rate_hz=50.0, estimator_rate_hz=10.0, estimators=()))
    with pytest.raises(EstimatorError, match="unknown estimator"):
        simulate(RunConfig(**SHORT, estimators=("no_such_estimator",)))
    with pytest.raises(TypeError, match="RunConfig"):
        simulate({"manoeuvre": "dlc"})


def test_cli_simulate_writes_the_files(tmp_path, capsys):
    out = tmp_path / "run"
    status = main(
        [
            "simulate",
            "--manoeuvre",
            "spiral",
            "--loading",
            "empty",
            "--speed-kmh",
            "40",
            "--out",
            str(out),
            "--duration-s",
            "0.3",
            "--estimator",
            "static_ay",
            "--mcap",
        ]
    )
    assert status == 0
    ts = pd.read_csv(out / "timeseries.csv")
    est_cols = [f"static_ay_{s}{x}" for s in ("llt_a", "llt_b") for x in ("", "_valid", "_var")]
    assert list(ts.columns) == [*TIMESERIES_COLUMNS, *est_cols] and len(ts) == 31
    # the estimates on the rows of the 10 Hz estimator samples (every tenth 100 Hz row), empty between
    est = ts["static_ay_llt_b"]
    assert est.iloc[::10].notna().all() and est.drop(index=ts.index[::10]).isna().all()
    assert (ts["static_ay_llt_b_valid"].iloc[::10] == 1).all()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["loading"] == "empty" and summary["config"]["estimators"] == ["static_ay"]
    assert "wall_time_s" in summary["timing"]
    assert (out / "run.mcap").stat().st_size > 0
    # with the log, its Foxglove layout (the log's own attachment) beside it
    from testbed.io.reader import read_run_log

    assert json.loads((out / "layout.json").read_text()) == read_run_log(out / "run.mcap").layout
    assert "spiral-empty-040" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--manoeuvre", "slalom", "--loading", "full", "--speed-kmh", "60"], "manoeuvre"),
        (["--manoeuvre", "dlc", "--loading", "heavy", "--speed-kmh", "60"], "loading"),
        (["--manoeuvre", "dlc", "--loading", "full", "--speed-kmh", "0"], "speed_kmh"),
        (["--manoeuvre", "dlc", "--loading", "full", "--speed-kmh", "60", "--estimator", "nope"], "nope"),
    ],
)
def test_cli_simulate_bad_arguments_give_one_line_and_a_nonzero_exit(tmp_path, capsys, argv, needle):
    status = main(["simulate", *argv, "--out", str(tmp_path / "x"), "--duration-s", "0.1"])
    err = capsys.readouterr().err.strip()
    assert status != 0 and len(err.splitlines()) == 1 and needle in err
    assert not (tmp_path / "x").exists()


def test_a_yaw_history_run_tracks_the_desired_yaw_angle():
    # the paper's lane change as a desired yaw angle (manoeuvres.md): on the simulated truck the yaw
    # follower keeps the tractor's yaw within 1 deg of ψ_des (measured 0.13 deg at full load, 80 km/h,
    # the default lane change over 15 s), and the lateral deviation from the path it implies is measured,
    # not fed back
    from testbed.scenario.manoeuvres import build_yaw_history

    cfg = RunConfig("dlc", "full", 80.0, duration_s=8.0, estimators=())
    r = simulate(cfg)
    p = r.poses
    qx, qy, qz, qw = (p[f"tractor_{k}"].to_numpy() for k in ("qx", "qy", "qz", "qw"))
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy**2 + qz**2))
    psi_des = build_yaw_history("dlc").yaw_at(p["time_s"].to_numpy())
    assert np.abs(psi_des).max() > np.radians(3.0)
    assert np.degrees(np.abs(yaw - psi_des)).max() < 1.0
    err = r.timeseries["path_error_m"].to_numpy()
    assert np.all(np.isfinite(err)) and np.abs(err).max() < 2.0
    phases = [e.message for e in r.events if e.kind == "phase"]
    assert phases[:3] == [
        "manoeuvre phase: lead-in",
        "manoeuvre phase: lane change 1",
        "manoeuvre phase: lane change 2",
    ]


@pytest.mark.parametrize("settle_s, settled", [(None, True), (2.0, False)])
def test_the_default_settling_leaves_an_offset_load_in_its_static_roll(settle_s, settled):
    """``RunConfig.SETTLE_S``: the first recorded second is the straight every estimator calibrates on, so an
    offset load must have settled into its static roll by t = 0. The slowest case of Table 1, ``leftward`` at
    40 km/h (the tyres' lateral damping falls with speed): with the default 8 s its mean roll rate over that second
    (ideal gyro) is below the realistic gyro's white noise on a one-second mean at 10 Hz (0.17 mrad/s; measured
    0.06); with the first versions' 2 s it was 14.7 mrad/s."""
    from testbed.records.config import SETTLE_S

    extra = {} if settle_s is None else {"settle_s": settle_s}
    cfg = RunConfig("dlc", "leftward", 40.0, duration_s=1.0, estimators=(), **extra)
    assert cfg.settle_s == (SETTLE_S if settle_s is None else settle_s)
    rate = simulate(cfg).timeseries["roll_rate_trailer_radps"].to_numpy()
    mean = abs(float(rate[:100].mean()))
    assert (mean < 0.17e-3) == settled, mean
