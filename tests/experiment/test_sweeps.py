"""Sweeps in campaign files (issue 12): custom loadings, parameter axes, Monte Carlo draws, their run ids
and errors; that a custom loading, sensor parameters and estimator options reach the simulation; and a
4-run cut of campaigns/envelope.toml run end to end."""

from __future__ import annotations

import concurrent.futures as cf
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from estimators.registry import build_estimators
from testbed.errors import ConfigError
from testbed.experiment.campaign import load_campaign, parse_campaign, run_campaign
from testbed.experiment.config import RunConfig
from testbed.experiment.replay import make_estimators
from testbed.vehicle.params import G_MPS2, default_vehicle

ROOT = Path(__file__).resolve().parents[2]

LOADING = """
[[loading]]
name = "heavy_high"
mass_kg = 25000.0
roll_inertia_kg_m2 = 28850.0
r_x_m = 6.61
r_y_m = 0.1
r_z_m = 3.0
"""
HEAD = '[campaign]\nname = "t"\n'
GRID = '[grid]\nmanoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [80]\n'

MC = """
[monte_carlo]
runs = {runs}
seed = {seed}
manoeuvres = ["dlc"]
sensors = ["realistic"]
sensor_seeds = true
mass_kg = {{ distribution = "uniform", low = 8000.0, high = 26000.0 }}
r_z_m = {{ distribution = "normal", mean = 2.74, sd = 0.2, low = 2.44, high = 3.14 }}
r_y_m = {{ distribution = "uniform", low = -0.3, high = 0.3 }}
speed_kmh = {speed}
[run]
duration_s = 2.0
"""
UNIFORM_SPEED = '{ distribution = "uniform", low = 50.0, high = 100.0 }'


def _mc(runs: int = 5, seed: int = 1, speed: str = UNIFORM_SPEED) -> str:
    return HEAD + MC.format(runs=runs, seed=seed, speed=speed)


# --- parsing ---------------------------------------------------------------------------------------
def test_custom_loading_by_name_beside_table_1_and_tuning_loadings():
    c = parse_campaign(
        HEAD + LOADING + '[grid]\nmanoeuvres = ["dlc"]\nloadings = ["full", "heavy_high", "tune_light"]\n'
        "speeds_kmh = [80]\n"
    )
    assert c.run_ids == ("dlc-full-080", "dlc-heavy_high-080", "dlc-tune_light-080")
    full, heavy, tune = c.runs
    assert full.loading_params == {} and tune.loading_params == {}
    assert heavy.loading_params == {
        "mass_kg": 25000.0,
        "roll_inertia_kg_m2": 28850.0,
        "r_x_m": 6.61,
        "r_y_m": 0.1,
        "r_z_m": 3.0,
    }
    load = heavy.vehicle_loading()
    assert (load.name, load.mass_kg, load.r_z_m) == ("heavy_high", 25000.0, 3.0)
    # the configuration alone rebuilds the run (a log's or a run JSON's config)
    assert RunConfig.from_dict(heavy.to_dict()) == heavy


def test_axes_multiply_the_grid_and_tag_the_run_ids():
    c = parse_campaign(
        HEAD
        + '[grid]\nmanoeuvres = ["dlc", "spiral"]\nloadings = ["full"]\nspeeds_kmh = [80]\nsensors = ["realistic"]\n'
        "manoeuvre_params.dlc.period_s = [8.0, 10.0]\n"
        "sensor_params.radius_mismatch_sigma = [0.003, 0.01]\n"
        "estimator_options.static_ay.tau_s = [0.5]\n"
        "estimator_options.kamnik2003.tuning.sd_ay_mps2 = [0.4]\n"
        '[run]\nduration_s = 2.0\nestimators = ["kamnik2003", "static_ay"]\n'
    )
    # the dlc axis multiplies the dlc runs only; one-value axes set every run but add no tag
    assert c.run_ids == (
        "dlc-full-080-realistic-period_s8-radius_mismatch_sigma0p003",
        "dlc-full-080-realistic-period_s8-radius_mismatch_sigma0p01",
        "dlc-full-080-realistic-period_s10-radius_mismatch_sigma0p003",
        "dlc-full-080-realistic-period_s10-radius_mismatch_sigma0p01",
        "spiral-full-080-realistic-radius_mismatch_sigma0p003",
        "spiral-full-080-realistic-radius_mismatch_sigma0p01",
    )
    r = c.runs[1]
    assert r.manoeuvre_params == {"period_s": 8.0}
    assert r.sensor_params == {"radius_mismatch_sigma": 0.01}
    assert r.sensor_profile().radius_mismatch_sigma == 0.01
    assert r.sensor_profile().abs_teeth == 100  # the rest of the realistic profile is kept
    assert r.estimator_options == {"kamnik2003": {"tuning": {"sd_ay_mps2": 0.4}}, "static_ay": {"tau_s": 0.5}}
    assert c.runs[4].manoeuvre_params == {}


def test_run_table_sets_sensor_params_and_estimator_options_for_every_run():
    c = parse_campaign(
        HEAD + GRID + "[run]\nsensor_params = { imu_latency_s = 0.02 }\n"
        'estimators = ["static_ay"]\nestimator_options = { static_ay = { tau_s = 0.25 } }\n'
    )
    (r,) = c.runs
    assert r.run_id == "dlc-full-080"  # no axis: no tag
    assert r.sensor_profile().imu_latency_s == 0.02
    assert r.estimator_options == {"static_ay": {"tau_s": 0.25}}


def test_existing_campaign_files_keep_their_run_ids_and_configurations():
    paper = load_campaign(ROOT / "campaigns" / "paper.toml")
    assert len(paper.runs) == 176
    pattern = re.compile(r"(spiral|dlc)-[a-z_]+-\d{3}(-realistic)?")
    assert all(pattern.fullmatch(rid) for rid in paper.run_ids), paper.run_ids
    keys = set(RunConfig("dlc", "full", 80.0).to_dict())
    assert all(set(r.to_dict()) == keys for r in paper.runs)  # no sweep field appears
    assert not ({"loading_params", "sensor_params", "estimator_options", "tag"} & keys)
    # the random stream of a run without sweep fields is the one it had (the paper's noise)
    a = RunConfig("dlc", "full", 80.0, sensors="realistic")
    b = RunConfig("dlc", "full", 80.0, sensors="realistic", estimator_options={}, sensor_params={}, tag="")
    assert a == b and a.rng().random() == b.rng().random()


def test_every_shipped_campaign_file_loads_and_none_drives_a_tuning_run():
    """Every file in campaigns/ parses (a held-out set is run rarely and would otherwise break unseen), and the
    paper grid and the held-out sets share no run (manoeuvre, loading, speed, manoeuvre parameters) with the
    tuning campaign, on which the estimators are fitted."""

    def keys(c):
        return {(r.manoeuvre, r.loading, float(r.speed_kmh), tuple(sorted(r.manoeuvre_params.items()))) for r in c.runs}

    files = sorted((ROOT / "campaigns").glob("*.toml"))
    assert len(files) >= 10
    campaigns = {f.name: load_campaign(f) for f in files}
    assert all(c.runs for c in campaigns.values())
    tuning = keys(campaigns["tuning.toml"])
    held_out = [n for n in campaigns if n == "paper.toml" or n.startswith("heldout")]
    assert len(held_out) >= 5
    for name in held_out:
        assert not keys(campaigns[name]) & tuning, name


# --- errors: one line naming the key --------------------------------------------------------------
BAD = [
    (HEAD + LOADING.replace("r_z_m = 3.0", "r_z_m = 9.0") + GRID, "loading[0].r_z_m"),
    (HEAD + LOADING.replace("mass_kg = 25000.0", "mass_kg = -1.0") + GRID, "loading[0].mass_kg"),
    (HEAD + LOADING.replace("r_y_m = 0.1\n", "") + GRID, "loading[0].r_y_m"),
    (HEAD + LOADING.replace("r_y_m = 0.1", "r_y_m = 0.1\ncolour = 1") + GRID, "loading[0].colour"),
    (HEAD + LOADING.replace('"heavy_high"', '"full"') + GRID, "loading[0].name"),
    (HEAD + LOADING.replace('"heavy_high"', '"heavy high"') + GRID, "loading[0].name"),
    (HEAD + LOADING.replace("mass_kg = 25000.0", 'mass_kg = "heavy"') + GRID, "loading[0].mass_kg"),
    (
        HEAD + LOADING.replace("mass_kg = 25000.0", "mass_kg = 1000.0") + GRID.replace('"full"', '"heavy_high"'),
        "loading",
    ),
    (HEAD + GRID.replace('"full"', '"heavy_high"'), "grid.loadings[0]"),
    (HEAD + GRID + "manoeuvre_params.dlc.period_s = 8.0\n", "grid.manoeuvre_params.dlc.period_s"),
    (HEAD + GRID + "manoeuvre_params.dlc.wiggle = [1.8]\n", "grid.manoeuvre_params.dlc.wiggle"),
    (HEAD + GRID + "manoeuvre_params.dlc.period_s = [99.0]\n", "grid.manoeuvre_params.dlc.period_s[0]"),
    (HEAD + GRID + "sensor_params.noise = [1.0]\n", "grid.sensor_params.noise"),
    (HEAD + GRID + "sensor_params.radius_mismatch_sigma = [0.5]\n", "run.sensor_params"),
    (
        HEAD + GRID + "sensor_params.radius_mismatch_sigma = [0.01, 0.01]\n",
        "grid.sensor_params.radius_mismatch_sigma[1]",
    ),
    (HEAD + GRID + "estimator_options.static_ay.tau = [0.5]\n", "estimator_options.static_ay"),
    (HEAD + GRID + "estimator_options.kamnik2003.tuning.sd_ay = [0.5]\n", "estimator_options.kamnik2003"),
    (HEAD + GRID + "estimator_options.adaptive_llt.clip_llt = [true]\n", "run.estimator_options.adaptive_llt"),
    (HEAD + GRID + "[run]\nsensor_params = 3\n", "run.sensor_params"),
    (HEAD + GRID + "[run]\ntag = 'x'\n", "run.tag"),
    (_mc().replace("runs = 5", "runs = 0"), "monte_carlo.runs"),
    (_mc().replace("seed = 1", "seed = -1"), "monte_carlo.seed"),
    (
        _mc().replace('distribution = "uniform", low = 8000.0', 'distribution = "beta", low = 8000.0'),
        "monte_carlo.mass_kg.distribution",
    ),
    (_mc().replace("sd = 0.2, ", ""), "monte_carlo.r_z_m.sd"),
    (_mc().replace("high = 26000.0", "high = 7000.0"), "monte_carlo.mass_kg.high"),
    (_mc().replace("high = 26000.0", "high = 26000.0, mode = 1.0"), "monte_carlo.mass_kg.mode"),
    (_mc(speed="200.0"), "monte_carlo.speed_kmh"),
    (_mc().replace("low = 2.44, high = 3.14", "low = 2.44, high = 5.0"), "monte_carlo.r_z_m.high"),
    (_mc().replace('sensors = ["realistic"]', 'sensors = ["perfect"]'), "monte_carlo.sensors[0]"),
    (_mc().replace("sensor_seeds = true", "sensor_seeds = 1"), "monte_carlo.sensor_seeds"),
    (_mc().replace("sensor_seeds = true", "loading = 'nope'"), "monte_carlo.loading"),
    (HEAD, "grid"),
]


@pytest.mark.parametrize(("text", "key"), BAD, ids=[k for _, k in BAD])
def test_bad_sweeps_are_refused_in_one_line_naming_the_key(text, key):
    with pytest.raises(ConfigError) as info:
        parse_campaign(text, "c.toml")
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"c.toml: {key}"), msg


def test_a_run_id_collision_is_refused_naming_both_configurations():
    text = (
        HEAD + "[[grid]]\n" + GRID.split("\n", 1)[1] + "sensor_params.radius_mismatch_sigma = [0.003]\n"
        "[[grid]]\n" + GRID.split("\n", 1)[1] + "sensor_params.radius_mismatch_sigma = [0.01]\n"
    )
    with pytest.raises(ConfigError) as info:
        parse_campaign(text, "c.toml")
    msg = str(info.value)
    assert "run id 'dlc-full-080' names two different configurations (grid[0] and grid[1])" in msg
    assert "sensor_params {'radius_mismatch_sigma': 0.003} vs {'radius_mismatch_sigma': 0.01}" in msg


def test_the_cli_refuses_a_bad_sweep_with_exit_2_and_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(_mc().replace("runs = 5", "runs = -3"))
    p = subprocess.run(
        [sys.executable, "-m", "testbed.cli", "campaign", str(bad), "--out", str(tmp_path / "out")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "monte_carlo.runs" in lines[0], p.stderr
    assert not (tmp_path / "out").exists()


# --- Monte Carlo draws ----------------------------------------------------------------------------
def test_monte_carlo_draws_are_deterministic_readable_and_unique():
    a, b = parse_campaign(_mc()), parse_campaign(_mc())
    assert a.runs == b.runs  # same file, same draws
    assert re.fullmatch(r"dlc-mc0000-\d{3}p\d{2}-realistic-s\d+", a.run_ids[0]), a.run_ids[0]
    assert len(set(a.run_ids)) == 5
    other = parse_campaign(_mc(seed=2))
    assert [r.loading_params for r in other.runs] != [r.loading_params for r in a.runs]
    # each quantity has its own stream: a fixed speed leaves the loading draws alone
    fixed = parse_campaign(_mc(speed="80.0"))
    assert [r.loading_params for r in fixed.runs] == [r.loading_params for r in a.runs]
    assert {r.speed_kmh for r in fixed.runs} == {80.0}
    assert [r.seed for r in fixed.runs] == [r.seed for r in a.runs]


def test_monte_carlo_draws_follow_their_distributions():
    n = 1000
    c = parse_campaign(_mc(runs=n, seed=12))
    mass = np.array([r.loading_params["mass_kg"] for r in c.runs])
    r_z = np.array([r.loading_params["r_z_m"] for r in c.runs])
    r_y = np.array([r.loading_params["r_y_m"] for r in c.runs])
    speed = np.array([r.speed_kmh for r in c.runs])
    assert mass.min() >= 8000 and mass.max() <= 26000
    assert r_z.min() >= 2.44 and r_z.max() <= 3.14
    assert speed.min() >= 50 and speed.max() <= 100
    # means within 4 standard errors (uniform: sd = width / sqrt 12)
    assert abs(mass.mean() - 17000) < 4 * 18000 / math.sqrt(12 * n)
    assert abs(r_y.mean()) < 4 * 0.6 / math.sqrt(12 * n)
    assert abs(speed.mean() - 75) < 4 * 50 / math.sqrt(12 * n)
    # the truncated normal's mean: symmetric bounds would give 2.74; these (-1.5 sd, +2 sd) move it up by
    # sd (phi(-1.5) - phi(2)) / (Phi(2) - Phi(-1.5)) = 0.2 * (0.1295 - 0.0540) / 0.9104 = 0.0166 m
    sd_trunc = 0.2 * 0.86  # < sd; a bound on the standard error
    assert abs(r_z.mean() - (2.74 + 0.0166)) < 4 * sd_trunc / math.sqrt(n)
    # the roll inertia keeps the base loading's (Table 1 "full") I_x / m
    ratio = np.array([r.loading_params["roll_inertia_kg_m2"] / r.loading_params["mass_kg"] for r in c.runs])
    assert np.allclose(ratio, 30655.0 / 26561.0, atol=0.5 / 8000)
    assert len({r.seed for r in c.runs}) > 990  # sensor seeds drawn per run (from 1..999,999)


# --- the fields reach the simulation ---------------------------------------------------------------
def _static_loads_sum_n(result) -> float:
    ts = result.timeseries
    cols = [c for c in ts.columns if c.startswith("fz_")]
    return float(ts[cols].iloc[:5].to_numpy().sum(axis=1).mean())


def test_custom_loading_run_simulates_and_its_log_round_trips(tmp_path):
    from testbed.experiment.run import simulate
    from testbed.io.mcap_log import write_run_log
    from testbed.io.reader import read_run_log

    (cfg,) = parse_campaign(
        HEAD + LOADING + '[grid]\nmanoeuvres = ["spiral"]\nloadings = ["heavy_high"]\nspeeds_kmh = [60]\n'
        '[run]\nduration_s = 1.0\nestimators = ["static_ay"]\n'
    ).runs
    result = simulate(cfg)
    veh = default_vehicle(cfg.vehicle_loading())
    # the tyres carry the custom loading's weight (straight driving at t = 0: within 1 %)
    assert _static_loads_sum_n(result) == pytest.approx(veh.weight_n, rel=0.01)
    assert veh.weight_n - default_vehicle("full").weight_n == pytest.approx((25000 - 26561) * G_MPS2)
    with open(tmp_path / "run.mcap", "wb") as fh:
        write_run_log(result, veh, fh)
    log = read_run_log(tmp_path / "run.mcap")
    assert log.config == cfg and log.config.loading_params["r_z_m"] == 3.0
    assert result.summary["config"] == cfg.to_dict() or RunConfig.from_dict(result.summary["config"]) == cfg


def test_estimator_options_and_sensor_params_reach_the_run():
    from testbed.experiment.run import simulate

    fast = {"lead_in_s": 0.0, "entry_s": 2.0, "yaw_rate_dps": 20.0}  # the spiral from t = 0, 0.3 g at 1 s
    base = RunConfig("spiral", "full", 60.0, duration_s=1.0, estimators=("static_ay",), manoeuvre_params=fast)
    tuned = RunConfig(
        "spiral",
        "full",
        60.0,
        duration_s=1.0,
        estimators=("static_ay",),
        manoeuvre_params=fast,
        estimator_options={"static_ay": {"tau_s": 0.5}},
        sensor_params={"radius_mismatch_sigma": 0.02},
    )
    a, b = simulate(base), simulate(tuned)
    # sensor parameters: each wheel's reported speed is the ideal one / (1 + eps), eps ~ N(0, 0.02) drawn first
    # from the run's generator (testbed.scenario.sensors: the only per-run draw of this profile)
    eps = tuned.rng().normal(0.0, 0.02, 10)
    w = [c for c in a.timeseries.columns if c.startswith("omega_") and c.endswith("_radps")]
    ratio = a.timeseries[w].to_numpy()[10:] / b.timeseries[w].to_numpy()[10:]
    assert np.allclose(ratio, 1.0 + eps, rtol=1e-12)
    assert np.all(np.abs(eps) > 1e-6)
    # the estimator option: static_ay with tau_s = 0.5 s low-passes the same exact a_y (ideal IMU in both)
    assert np.array_equal(a.samples["ay_trailer_imu_mps2"], b.samples["ay_trailer_imu_mps2"])
    ea, eb = a.estimates["static_ay"]["llt_b"].to_numpy(), b.estimates["static_ay"]["llt_b"].to_numpy()
    assert not np.allclose(ea, eb)
    assert abs(eb[-1]) < abs(ea[-1])  # lags the rising spiral


def test_estimator_options_reach_the_constructor_and_replay():
    built = build_estimators(
        ["static_ay", "kamnik2003"],
        dt_s=0.1,
        options={"static_ay": {"tau_s": 0.7}, "kamnik2003": {"tuning": {"sd_ay_mps2": 0.55}}},
    )
    assert built["static_ay"].tau_s == 0.7
    tuning = built["kamnik2003"].tuning
    assert tuning.sd_ay_mps2 == 0.55
    assert tuning.sd_az_mps2 == build_estimators(["kamnik2003"], dt_s=0.1)["kamnik2003"].tuning.sd_az_mps2
    cfg = RunConfig("dlc", "full", 80.0, estimators=("static_ay",), estimator_options={"static_ay": {"tau_s": 0.7}})
    assert make_estimators(["static_ay"], cfg)["static_ay"].tau_s == 0.7  # replay builds the run's own


# --- campaigns/envelope.toml ----------------------------------------------------------------------
def test_envelope_parses_to_a_few_hundred_runs():
    c = load_campaign(ROOT / "campaigns" / "envelope.toml")
    assert 200 <= len(c.runs) <= 500
    assert sum(r.loading.startswith("mc") for r in c.runs) == 300


def test_a_four_run_cut_of_the_envelope_runs(tmp_path):
    text = (ROOT / "campaigns" / "envelope.toml").read_text()
    cut = (
        text.replace("runs = 300 ", "runs = 2 ")
        .replace("speeds_kmh = [60, 80]", "speeds_kmh = [80]")
        .replace("yaw_amplitude_deg = [5.95, 7.44, 8.93]", "yaw_amplitude_deg = [7.44]")
        .replace('duration_s = "auto"', "duration_s = 1.0")
    )
    assert cut.count("runs = 2 ") == 1 and "duration_s = 1.0" in cut
    camp = parse_campaign(cut, "envelope-cut.toml")
    assert len(camp.runs) == 4
    with cf.ThreadPoolExecutor(1) as ex:
        out = run_campaign(camp, tmp_path, executor=ex, progress=False, report=False)
    assert out.failed == () and out.n_simulated == 4
    for rid in camp.run_ids:
        assert (tmp_path / "runs" / f"{rid}.mcap").stat().st_size > 0
    assert any(rid.startswith("dlc-mc0001-") for rid in camp.run_ids)
