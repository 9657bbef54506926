"""Campaign files, execution (in-process, local processes, Dask), resume, failures, interrupts.

Most tests inject a fake run function (``fake_run``: synthetic truth and estimates, no physics) and a
fake log writer, so that they test the campaign machinery in well under a second per run. The smoke
campaign through the real simulator (``testbed.experiment.run.simulate``) runs at the end, through local worker
processes and through a Dask ``LocalCluster``; it is skipped until ``testbed.experiment.run`` exists.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _synthetic_run import InlineExecutor  # noqa: E402

from testbed.experiment.campaign import Campaign, execute_run, load_campaign, parse_campaign, run_campaign, run_status
from testbed.experiment.config import ConfigError, RunConfig, RunResult
from testbed.experiment.metrics import METRIC_COLUMNS
from testbed.scenario.manoeuvres import MANOEUVRES, run_duration_s
from testbed.vehicle.params import LOADINGS

ROOT = Path(__file__).resolve().parents[2]
ESTIMATORS = ("kamnik2003", "static_ay", "roll_plane_kf")
# the paper's, ours, ours with the steering predictor, and the two baselines
PAPER_ESTIMATORS = ("kamnik2003", "adaptive_llt", "predictive_llt", "static_ay", "roll_plane_kf")


# --------------------------------------------------------------------------------------------------
# Fakes (top-level, so that worker processes can import them by name)
# --------------------------------------------------------------------------------------------------
CALLS: list[str] = []  # run ids simulated in this process (in-process executors only)


def fake_run(config: RunConfig) -> RunResult:
    """Synthetic run: LLT_B a sine whose amplitude grows with speed; the empty trailer at 100 km/h
    lifts a wheel (|LLT| pinned at 1: a rollover outcome). Estimates: truth plus seeded noise."""
    CALLS.append(config.run_id)
    t = np.arange(int(round(config.duration_s * config.estimator_rate_hz)) + 1) / config.estimator_rate_hz
    amp = min(1.0, config.speed_kmh / 100.0 * (1.6 if config.loading == "empty" else 0.8))
    llt_b = (
        np.clip(1.2 * amp * np.sin(2 * np.pi * 0.3 * t), -1.0, 1.0) if amp >= 1.0 else amp * np.sin(2 * np.pi * 0.3 * t)
    )
    llt_a = 0.6 * llt_b
    rng = config.rng()
    samples = pd.DataFrame({"time_s": t, "llt_a_true": llt_a, "llt_b_true": llt_b})
    estimates = {}
    for k, name in enumerate(config.estimators):
        estimates[name] = pd.DataFrame(
            {
                "time_s": t,
                "llt_a": llt_a + 0.01 * (k + 1) * rng.standard_normal(t.size),
                "llt_b": llt_b + 0.02 * (k + 1) * rng.standard_normal(t.size),
                "llt_a_valid": True,
                "llt_b_valid": True,
                "llt_a_var": np.nan,
                "llt_b_var": (0.03 * (k + 1)) ** 2,
            }
        )
    rolled = bool(np.max(np.abs(llt_b)) >= 1.0)
    summary = {
        "rolled_over": rolled,
        "rollover_time_s": float(t[np.argmax(np.abs(llt_b) >= 1.0)]) if rolled else None,
        "max_abs_llt_b_true": float(np.max(np.abs(llt_b))),
        "note": np.float64(1.5),
    }
    return RunResult(
        config=config,
        timeseries=pd.DataFrame({"time_s": t}),
        poses=pd.DataFrame({"time_s": t}),
        samples=samples,
        estimates=estimates,
        events=[],
        summary=summary,
    )


def failing_run(config: RunConfig) -> RunResult:
    if config.loading == "half":
        raise RuntimeError(f"synthetic divergence in {config.run_id}\nsecond line of the message")
    return fake_run(config)


def crashing_run(config: RunConfig) -> RunResult:
    """Dies like a segfault in native code would: the worker process is gone, no exception."""
    if config.loading == "half":
        os._exit(11)
    return fake_run(config)


def fake_log(result: RunResult, vehicle, stream) -> None:
    stream.write(b"FAKE-MCAP " + result.config.canonical_json().encode())


def interrupted_log(result: RunResult, vehicle, stream) -> None:
    """Half a log, then Ctrl-C (as if the user pressed it while this run was being written)."""
    stream.write(b"HALF")
    if result.config.loading == "empty":
        raise KeyboardInterrupt


FAKE_TOML = """
[campaign]
name = "fake"
description = "machinery test"
[grid]
manoeuvres = ["spiral", "dlc"]
loadings = ["full", "half", "empty"]
speeds_kmh = [60, 100]
[run]
duration_s = 5.0
estimators = ["kamnik2003", "static_ay", "roll_plane_kf"]
"""


@pytest.fixture
def fake_campaign() -> Campaign:
    return parse_campaign(FAKE_TOML, "fake.toml")


def _run(camp, out, **kw):
    CALLS.clear()
    kw.setdefault("executor", InlineExecutor())
    kw.setdefault("run_fn", fake_run)
    kw.setdefault("log_fn", fake_log)
    kw.setdefault("progress", False)
    kw.setdefault("report", False)
    return run_campaign(camp, out, **kw)


# --------------------------------------------------------------------------------------------------
# Campaign files
# --------------------------------------------------------------------------------------------------
def test_paper_campaign_is_the_papers_grid():
    c = load_campaign(ROOT / "campaigns" / "paper.toml")
    assert c.name == "paper" and len(c.runs) == 176  # 2 x 11 x 4, each with ideal and realistic sensors
    assert {r.manoeuvre for r in c.runs} == {"spiral", "dlc"}
    assert [r.loading for r in c.runs[:88:8]] == list(LOADINGS)  # Table 1 order, speeds and sensors inner
    assert sorted({r.speed_kmh for r in c.runs}) == [40, 60, 80, 100]
    for r in c.runs:
        # "auto": the whole manoeuvre plus 2 s, at least the paper's 15 s: the paper's 15 s at every speed
        # (both manoeuvres are yaw histories, the same in time at every speed)
        assert r.duration_s == run_duration_s(r.manoeuvre, r.speed_kmh / 3.6) == 15.0
        assert (r.dt_s, r.estimator_rate_hz, r.seed) == (0.001, 10.0, 0)
        assert r.estimators == PAPER_ESTIMATORS
    assert [r.sensors for r in c.runs[:2]] == ["ideal", "realistic"] and len({r.run_id for r in c.runs}) == 176
    assert all(r.manoeuvre_params == {} for r in c.runs)  # the registry's defaults
    assert len(c.source_sha256) == 64 and "[grid]" in c.source_text


def test_smoke_campaign_is_small_and_covers_both_manoeuvres_and_sensors():
    c = load_campaign(ROOT / "campaigns" / "smoke.toml")
    assert len(c.runs) == 4
    assert {r.manoeuvre for r in c.runs} == {"spiral", "dlc"}
    assert {r.sensors for r in c.runs} == {"ideal", "realistic"}
    assert len({r.loading for r in c.runs}) == 2
    assert all(6.0 <= r.duration_s <= 8.0 for r in c.runs)


BASE = {
    "campaign": 'name = "t"',
    "grid": 'manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40]',
}


def _toml(campaign=None, grid=None, run=None, extra=""):
    parts = [
        f"[campaign]\n{campaign if campaign is not None else BASE['campaign']}",
        f"[grid]\n{grid if grid is not None else BASE['grid']}",
    ]
    if run is not None:
        parts.append(f"[run]\n{run}")
    return "\n".join(parts) + "\n" + extra


@pytest.mark.parametrize(
    "text, key",
    [
        (_toml(extra="[other]\nx = 1\n"), "other"),  # unknown table
        (_toml(campaign='name = "t"\nauthor = "me"'), "campaign.author"),  # unknown key
        (_toml(grid=BASE["grid"] + "\nspeed = [1]"), "grid.speed"),
        (_toml(run="duration = 15.0"), "run.duration"),
        (_toml(run="[run.manoeuvre_params.dlc]\nstart = 1.0"), "run.manoeuvre_params.dlc.start"),
        (_toml(run="[run.manoeuvre_params.slalom]\nstart_s = 1.0"), "run.manoeuvre_params.slalom"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = "fast"'), "grid.speeds_kmh"),  # type
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40, "60"]'), "grid.speeds_kmh[1]"),
        (_toml(run='duration_s = "15"'), "run.duration_s"),
        (_toml(run='estimators = "kamnik2003"'), "run.estimators"),
        (_toml(campaign="name = 3"), "campaign.name"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full", "heavy"]\nspeeds_kmh = [40]'), "grid.loadings[1]"),
        (_toml(grid='manoeuvres = ["slalom"]\nloadings = ["full"]\nspeeds_kmh = [40]'), "grid.manoeuvres[0]"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40, -60]'), "grid.speeds_kmh[1]"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [400]'), "grid.speeds_kmh"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = []'), "grid.speeds_kmh"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40, 40]'), "grid.speeds_kmh[1]"),
        (_toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40]\nseeds = [-1]'), "grid.seeds[0]"),
        (
            _toml(grid='manoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40]\nsensors = ["perfect"]'),
            "grid.sensors[0]",
        ),
        (_toml(grid='manoeuvres = ["dlc"]\nspeeds_kmh = [40]'), "grid.loadings"),  # missing
        (_toml(run="duration_s = -1.0"), "run.duration_s"),  # RunConfig range
        (_toml(run="estimator_rate_hz = 7.0"), "run.estimator_rate_hz"),  # rate must divide 1/dt
        (_toml(run="[run.manoeuvre_params.dlc]\nstart_s = true"), "run.manoeuvre_params.dlc.start_s"),
        ("[campaign]\nname = 't'\n", "grid"),  # missing table
        (
            '[campaign]\nname = "t"\n[[grid]]\nmanoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40]\n'
            '[[grid]]\nmanoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [40]\n',
            "grid[1]",
        ),  # repeated run
    ],
)
def test_bad_campaign_files_name_the_key(tmp_path, text, key):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_campaign(p)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{p}: {key}: "), msg


def test_malformed_toml_and_missing_file(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text('[campaign\nname = "x"\n')
    with pytest.raises(ConfigError, match=r"broken\.toml: malformed TOML: .*line 1") as info:
        load_campaign(p)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError, match="campaign file not found"):
        load_campaign(tmp_path / "nope.toml")


def test_unknown_estimator_named_when_registry_available():
    with pytest.raises(ConfigError, match=r"run\.estimators\[1\]: .*'nonesuch'"):
        parse_campaign(_toml(run='estimators = ["kamnik2003", "nonesuch"]'), "e.toml")


def test_manoeuvre_params_go_to_their_manoeuvre_only():
    c = parse_campaign(
        _toml(
            grid='manoeuvres = ["spiral", "dlc"]\nloadings = ["full"]\nspeeds_kmh = [40]',
            run="[run.manoeuvre_params.spiral]\nyaw_rate_dps = 3.0",
        ),
        "p.toml",
    )
    assert [(r.manoeuvre, dict(r.manoeuvre_params)) for r in c.runs] == [
        ("spiral", {"yaw_rate_dps": 3.0}),
        ("dlc", {}),
    ]


def test_multiple_grids_and_all_loadings():
    c = parse_campaign(
        '[campaign]\nname = "m"\n[[grid]]\nmanoeuvres = "all"\nloadings = "all"\nspeeds_kmh = [50]\n'
        '[[grid]]\nmanoeuvres = ["dlc"]\nloadings = ["full"]\nspeeds_kmh = [50]\nseeds = [1, 2]\n'
        'sensors = ["realistic"]\n',
        "m.toml",
    )
    assert len(c.runs) == len(MANOEUVRES) * 11 + 2  # "all": every registered manoeuvre
    assert c.run_ids[-2:] == ("dlc-full-050-realistic-s1", "dlc-full-050-realistic-s2")


# --------------------------------------------------------------------------------------------------
# Execution, resume, failures
# --------------------------------------------------------------------------------------------------
def test_run_then_rerun_skips_everything(tmp_path, fake_campaign):
    out = _run(fake_campaign, tmp_path, report=True)
    assert out.ok and out.exit_status == 0 and out.n_simulated == 12 and out.n_skipped == 0
    assert sorted(CALLS) == sorted(fake_campaign.run_ids)
    runs = tmp_path / "runs"
    for rid in fake_campaign.run_ids:
        doc = json.loads((runs / f"{rid}.json").read_text())
        assert doc["status"] == "ok" and doc["config"] == RunConfig.from_dict(doc["config"]).to_dict()
        assert doc["campaign"]["sha256"] == fake_campaign.source_sha256
        assert doc["seeds"]["seed"] == 0 and len(doc["seeds"]["config_sha256"]) == 64
        assert "numpy" in doc["provenance"]["packages"] and doc["provenance"]["python"]
        assert (runs / f"{rid}.mcap").read_bytes().startswith(b"FAKE-MCAP")
        assert (runs / f"{rid}.llt.csv").is_file()
    # The empty trailer at 100 km/h lifts a wheel: an outcome (status ok), not a failure.
    assert set(out.rolled_over) == {"spiral-empty-100", "dlc-empty-100"}
    assert json.loads((runs / "dlc-empty-100.json").read_text())["rolled_over"] is True
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert list(m.columns) == list(METRIC_COLUMNS) and set(m["run_id"]) == set(fake_campaign.run_ids)
    assert set(m["estimator"]) == set(ESTIMATORS) | {"truth"}
    assert (tmp_path / "report.md").is_file() and list((tmp_path / "figures").glob("rms_dlc_*.png"))
    assert (tmp_path / "campaign.toml").read_text() == fake_campaign.source_text
    # Rerun: nothing simulated, no run file rewritten, identical metrics. (Structural, not timed: a
    # wall-clock limit here failed on a loaded 2-core machine while proving nothing more than this.)
    stamps = {p.name: p.stat().st_mtime_ns for p in runs.iterdir()}
    again = _run(fake_campaign, tmp_path, report=True)
    assert CALLS == [] and again.n_skipped == 12 and again.n_simulated == 0 and again.ok
    assert {p.name: p.stat().st_mtime_ns for p in runs.iterdir()} == stamps
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "metrics.csv"), m)


def test_a_campaign_sweeps_the_warnings_once_and_reports_what_a_report_of_its_own_sweep_says(
    tmp_path, fake_campaign, monkeypatch
):
    """The warning sweep (``evaluate_warnings``, once per sensor profile) is the campaign's: ``warnings.csv``'s
    table is handed to the report, which ran the same sweep again before. The report is byte for byte the one
    that sweeps for itself."""
    import testbed.experiment.warning_eval as we
    import testbed.report.markdown as md
    from testbed.experiment.campaign.store import collect_metrics, load_summaries, load_timecourses

    calls = []
    real = we.evaluate_warnings

    def counting(*args, **kwargs):
        calls.append(kwargs.get("run_ids"))
        return real(*args, **kwargs)

    monkeypatch.setattr(we, "evaluate_warnings", counting)
    monkeypatch.setattr(md, "evaluate_warnings", counting)
    out = tmp_path / "c"
    _run(fake_campaign, out, report=True)
    profiles = {r.sensors for r in fake_campaign.runs}
    assert len(calls) == len(profiles)  # the code before swept twice: warnings.csv, then the report
    calls.clear()
    ids = fake_campaign.runs
    own = tmp_path / "own"
    own.mkdir()
    (own / "runs").symlink_to(out / "runs")  # the per-run index links the logs it finds
    md.write_report(
        collect_metrics(out, ids),
        own,
        timecourses=load_timecourses(out, ids),
        summaries=load_summaries(out, ids),
        title=f"Campaign {fake_campaign.name}",
        description=fake_campaign.description,
        failed={},
    )
    assert len(calls) == len(profiles)  # without the table the report sweeps for itself
    assert (own / "report.md").read_text() == (out / "report.md").read_text()


def test_resume_reruns_half_written_runs(tmp_path, fake_campaign):
    _run(fake_campaign, tmp_path)
    runs = tmp_path / "runs"
    # 1: log present, JSON missing (killed between the two renames).
    (runs / "dlc-full-060.json").unlink()
    # 2: JSON only as a temporary file (killed while writing it), plus a stale temporary log.
    (runs / "spiral-half-100.json").rename(runs / "spiral-half-100.json.tmp-123-abc")
    (runs / "dlc-half-060.mcap.tmp-9-x").write_bytes(b"partial")
    # 3: the log itself is gone although the JSON says ok.
    (runs / "dlc-empty-060.mcap").unlink()
    # 4: a run made with another configuration (stale).
    doc = json.loads((runs / "spiral-full-060.json").read_text())
    doc["config"]["duration_s"] = 4.0
    (runs / "spiral-full-060.json").write_text(json.dumps(doc))
    assert run_status(tmp_path, fake_campaign.runs[0]) == "stale"
    out = _run(fake_campaign, tmp_path)
    assert sorted(CALLS) == sorted(["dlc-full-060", "spiral-half-100", "dlc-empty-060", "spiral-full-060"])
    assert out.n_skipped == 8 and out.ok
    assert not [p for p in runs.iterdir() if ".tmp-" in p.name]
    assert all(run_status(tmp_path, c) == "done" for c in fake_campaign.runs)


def test_failed_run_is_recorded_and_the_rest_complete(tmp_path, fake_campaign):
    out = _run(fake_campaign, tmp_path, run_fn=failing_run)
    failed_ids = {"spiral-half-060", "spiral-half-100", "dlc-half-060", "dlc-half-100"}
    assert {rid for rid, _ in out.failed} == failed_ids and out.exit_status == 1 and not out.ok
    doc = json.loads((tmp_path / "runs" / "dlc-half-060.json").read_text())
    assert doc["status"] == "failed"
    assert doc["error"] == "RuntimeError: synthetic divergence in dlc-half-060"  # one line
    assert "Traceback" in doc["traceback"]
    assert not (tmp_path / "runs" / "dlc-half-060.mcap").exists()
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert set(m["run_id"]) == set(fake_campaign.run_ids) - failed_ids
    # A rerun retries the failed runs only.
    out = _run(fake_campaign, tmp_path)
    assert sorted(CALLS) == sorted(failed_ids) and out.ok


def test_keyboard_interrupt_keeps_completed_runs(tmp_path, fake_campaign):
    with pytest.raises(KeyboardInterrupt):
        _run(fake_campaign, tmp_path, log_fn=interrupted_log)
    runs = tmp_path / "runs"
    done = [c.run_id for c in fake_campaign.runs if run_status(tmp_path, c) == "done"]
    # Runs are submitted in campaign order: spiral-full-060, -100, spiral-half-060, -100, then
    # spiral-empty-060 is interrupted while its log is written.
    assert done == ["spiral-full-060", "spiral-full-100", "spiral-half-060", "spiral-half-100"]
    assert not (runs / "spiral-empty-060.json").exists() and not (runs / "spiral-empty-060.mcap").exists()
    assert not [p for p in runs.iterdir() if ".tmp-" in p.name]  # the writer cleaned its temp file
    out = _run(fake_campaign, tmp_path)
    assert out.n_skipped == 4 and len(CALLS) == 8 and out.ok


def test_execute_run_returns_status_without_raising(tmp_path):
    cfg = RunConfig(manoeuvre="dlc", loading="half", speed_kmh=60, duration_s=3.0)
    doc = execute_run(
        {"config": cfg.to_dict(), "out_dir": str(tmp_path), "run_fn": "test_campaign:failing_run", "log_fn": None}
    )
    assert doc["status"] == "failed" and doc["error"].startswith("RuntimeError: synthetic divergence")
    doc = execute_run({"config": cfg.to_dict(), "out_dir": str(tmp_path), "run_fn": "no_such_module:f", "log_fn": None})
    assert doc["status"] == "failed" and "ModuleNotFoundError" in doc["error"]


def test_scheduler_without_dask_is_one_clear_line(tmp_path, fake_campaign, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # as if the extra were not installed
    with pytest.raises(ConfigError, match=r"^--scheduler needs Dask: pip install 'llt-testbed\[dask\]'$"):
        run_campaign(
            fake_campaign,
            tmp_path,
            scheduler="tcp://127.0.0.1:1",
            run_fn=fake_run,
            log_fn=fake_log,
            progress=False,
            report=False,
        )


def test_cli_bad_file_is_one_line(tmp_path, capsys):
    from testbed.cli import main

    p = tmp_path / "bad.toml"
    p.write_text(_toml(grid='manoeuvres = ["dlc"]\nloadings = ["heavy"]\nspeeds_kmh = [40]'))
    assert main(["campaign", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "grid.loadings[0]" in err and "heavy" in err


def test_local_process_pool_with_fake_run(tmp_path):
    # spawn workers (reused across runs: tests/experiment/test_worker_reuse.py); the fakes are imported by name.
    camp = parse_campaign(FAKE_TOML.replace('["full", "half", "empty"]', '["full"]'), "fake.toml")
    out = run_campaign(
        camp,
        tmp_path,
        workers=2,
        run_fn="test_campaign:fake_run",
        log_fn="test_campaign:fake_log",
        progress=False,
        report=False,
    )
    assert out.ok and out.n_simulated == 4
    assert all(run_status(tmp_path, c) == "done" for c in camp.runs)
    pids = [json.loads((tmp_path / "runs" / f"{r}.json").read_text())["worker"]["pid"] for r in camp.run_ids]
    assert 1 <= len(set(pids)) <= 2 and os.getpid() not in pids  # the two workers, not this process


def test_worker_crash_is_charged_to_its_run_only(tmp_path):
    camp = parse_campaign(
        FAKE_TOML.replace('["full", "half", "empty"]', '["full", "half"]').replace("[60, 100]", "[60]"), "fake.toml"
    )
    out = run_campaign(
        camp,
        tmp_path,
        workers=2,
        run_fn="test_campaign:crashing_run",
        log_fn="test_campaign:fake_log",
        progress=False,
        report=False,
    )
    assert {rid for rid, _ in out.failed} == {"spiral-half-060", "dlc-half-060"}
    assert all("worker process died" in err for _, err in out.failed)
    assert run_status(tmp_path, camp.runs[0]) == "done" and run_status(tmp_path, camp.runs[2]) == "done"
    assert json.loads((tmp_path / "runs" / "dlc-half-060.json").read_text())["status"] == "failed"


def _dask_cluster():
    pytest.importorskip("dask.distributed")
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None, processes=True)


def test_dask_local_cluster_with_fake_run(tmp_path, capsys):
    camp = parse_campaign(FAKE_TOML.replace('["full", "half", "empty"]', '["full", "half"]'), "fake.toml")
    with _dask_cluster() as cluster:
        out = run_campaign(
            camp,
            tmp_path,
            scheduler=cluster.scheduler_address,
            run_fn="test_campaign:failing_run",
            log_fn="test_campaign:fake_log",
            progress=False,
            report=False,
        )
    assert out.n_simulated == 8 and out.n_failed == 4
    assert all(err.startswith("RuntimeError: synthetic divergence") for _, err in out.failed)
    # no time limit on Dask (a Dask worker cannot stop a running task), and the campaign says so
    assert "notice: runs on Dask have no time limit (run_timeout_s)" in capsys.readouterr().err
    assert set(pd.read_csv(tmp_path / "metrics.csv")["loading"]) == {"full"}


# --------------------------------------------------------------------------------------------------
# The smoke campaign through the real simulator
# --------------------------------------------------------------------------------------------------
def _check_smoke(out, tmp_path):
    assert out.ok, out.failed
    assert out.n_simulated == 4
    from testbed.io.mcap_log import read_run_log

    for rid, cfg in zip(out.campaign.run_ids, out.campaign.runs):
        log = read_run_log(tmp_path / "runs" / f"{rid}.mcap")
        assert log.config == cfg  # the log is this run's, whole
        assert len(log.samples) == len(pd.read_csv(tmp_path / "runs" / f"{rid}.llt.csv")) > 0
        assert set(log.estimates) == set(cfg.estimators)
    m = pd.read_csv(tmp_path / "metrics.csv")
    assert set(m["run_id"]) == set(out.campaign.run_ids)
    rms = m[(m.metric == "rms") & (m.estimator == "kamnik2003")]["value"]
    assert np.isfinite(rms).all()
    assert (tmp_path / "report.md").is_file()


@pytest.mark.slow
def test_smoke_campaign_local_workers(tmp_path):
    camp = load_campaign(ROOT / "campaigns" / "smoke.toml")
    out = run_campaign(camp, tmp_path, workers=2, progress=False)
    _check_smoke(out, tmp_path)


@pytest.mark.slow
def test_smoke_campaign_dask(tmp_path):
    camp = load_campaign(ROOT / "campaigns" / "smoke.toml")
    with _dask_cluster() as cluster:
        out = run_campaign(camp, tmp_path, scheduler=cluster.scheduler_address, progress=False)
    _check_smoke(out, tmp_path)
