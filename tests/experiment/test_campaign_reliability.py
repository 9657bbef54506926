"""A campaign folder's reliability: its lock (one campaign at a time, stale locks taken over), foreign
runs not collected, resume that verifies a run's files, temporaries of crashed predecessors removed,
and a full disk that stops the campaign in one line, resumable."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _synthetic_run import synthetic_from_config
from test_campaign import CALLS, FAKE_TOML, _run, fake_log, interrupted_log

from testbed.experiment.campaign import collect_metrics, parse_campaign, run_status
from testbed.experiment.campaign.runner import DiskFullError
from testbed.experiment.campaign.store import LOCK_NAME, CampaignLockError
from testbed.io.files import TMP_TAG

SMALL_TOML = """
[campaign]
name = "small"
[grid]
manoeuvres = ["dlc"]
loadings = ["full", "half"]
speeds_kmh = [60]
[run]
duration_s = 3.0
estimators = ["kamnik2003", "static_ay"]
"""


@pytest.fixture
def camp():
    return parse_campaign(FAKE_TOML, "fake.toml")


def _write_lock(out, pid, host=None):
    out.mkdir(parents=True, exist_ok=True)
    doc = {"pid": pid, "host": host or socket.gethostname(), "started": "2026-01-01T00:00:00+0000"}
    (out / LOCK_NAME).write_text(json.dumps(doc))


def _temporaries(out):
    return sorted(p.relative_to(out).as_posix() for p in out.rglob(f"*{TMP_TAG}*"))


# --------------------------------------------------------------------------------------------------
# (2) the lock
# --------------------------------------------------------------------------------------------------
def test_live_lock_refuses_in_one_line_before_touching_any_file(tmp_path, camp):
    _write_lock(tmp_path, os.getpid())
    (tmp_path / "runs").mkdir()
    inflight = tmp_path / "runs" / f"dlc-full-060.mcap{TMP_TAG}123-deadbeef"
    inflight.write_bytes(b"the other campaign is writing this")
    with pytest.raises(CampaignLockError) as err:
        _run(camp, tmp_path)
    msg = str(err.value)
    assert "\n" not in msg and f"PID {os.getpid()} on host {socket.gethostname()}" in msg
    assert inflight.exists()  # the live campaign's temporary file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == [LOCK_NAME, "runs"]
    assert json.loads((tmp_path / LOCK_NAME).read_text())["pid"] == os.getpid()  # still theirs
    assert CALLS == []


def test_lock_of_another_host_refuses(tmp_path, camp):
    _write_lock(tmp_path, 1, host="some-other-host.invalid")
    with pytest.raises(CampaignLockError, match="PID 1 on host some-other-host.invalid"):
        _run(camp, tmp_path)


def test_stale_lock_is_taken_over_with_a_notice(tmp_path, camp, capsys):
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    _write_lock(tmp_path, proc.pid)
    out = _run(camp, tmp_path)
    assert out.ok and out.n_simulated == len(camp.runs)
    err = capsys.readouterr().err
    assert f"taking over the stale campaign lock {tmp_path / LOCK_NAME}" in err and f"PID {proc.pid}" in err
    assert not (tmp_path / LOCK_NAME).exists()  # released at the end


def test_lock_is_released_on_keyboard_interrupt_and_held_while_running(tmp_path, camp):
    seen = []

    def spy_log(result, vehicle, stream):
        seen.append(json.loads((tmp_path / LOCK_NAME).read_text()))
        fake_log(result, vehicle, stream)

    _run(camp, tmp_path, log_fn=spy_log)
    assert seen and all(s["pid"] == os.getpid() and s["campaign_sha256"] == camp.source_sha256 for s in seen)
    assert not (tmp_path / LOCK_NAME).exists()
    (tmp_path / "runs" / "spiral-empty-060.json").unlink()
    with pytest.raises(KeyboardInterrupt):
        _run(camp, tmp_path, log_fn=interrupted_log)
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_run_json_of_another_configuration_is_not_collected(tmp_path, camp, capsys):
    _run(camp, tmp_path)
    path = tmp_path / "runs" / "dlc-half-060.json"
    doc = json.loads(path.read_text())
    doc["config"]["duration_s"] = 9.0  # another campaign's run of the same id
    path.write_text(json.dumps(doc))
    capsys.readouterr()
    metrics = collect_metrics(tmp_path, camp.runs)
    assert "dlc-half-060" not in set(metrics["run_id"]) and len(set(metrics["run_id"])) == len(camp.runs) - 1
    assert f"not collecting {path}" in capsys.readouterr().err
    # by run id alone (no configuration to compare) it is still read, as before
    assert "dlc-half-060" in set(collect_metrics(tmp_path, camp.run_ids)["run_id"])
    # the campaign itself reruns it (stale) and then collects it
    out = _run(camp, tmp_path)
    assert CALLS == ["dlc-half-060"] and "dlc-half-060" in set(out.metrics["run_id"])


# --------------------------------------------------------------------------------------------------
# (5) resume verifies the files
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "name, damage",
    [
        ("spiral-half-100.llt.csv", b""),
        ("spiral-half-100.llt.csv", b"time_s,llt_a_true,llt_b_true\n"),
        ("spiral-half-100.llt.csv", b"nonsense\n1\n"),
        ("spiral-half-100.mcap", b""),
    ],
)
def test_resume_recomputes_a_run_whose_file_does_not_verify(tmp_path, camp, capsys, name, damage):
    _run(camp, tmp_path)
    path = tmp_path / "runs" / name
    path.write_bytes(damage)
    assert run_status(tmp_path, camp.runs[3]) == "corrupt"
    capsys.readouterr()
    out = _run(camp, tmp_path)
    assert out.ok and CALLS == ["spiral-half-100"]
    assert f"rerunning spiral-half-100: {path}" in capsys.readouterr().err
    assert run_status(tmp_path, camp.runs[3]) == "done"


def test_resume_recomputes_a_truncated_mcap_log(tmp_path, capsys):
    camp = parse_campaign(SMALL_TOML, "small.toml")
    kw = {"run_fn": synthetic_from_config, "log_fn": "testbed.io.mcap_log:write_run_log"}
    _run(camp, tmp_path, **kw)
    assert [run_status(tmp_path, c) for c in camp.runs] == ["done", "done"]
    path = tmp_path / "runs" / "dlc-half-060.mcap"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    capsys.readouterr()
    _run(camp, tmp_path, **kw)
    assert f"rerunning dlc-half-060: {path}: truncated MCAP log" in capsys.readouterr().err
    assert path.read_bytes() == data and [run_status(tmp_path, c) for c in camp.runs] == ["done", "done"]


# --------------------------------------------------------------------------------------------------
# (6) temporaries and a full disk
# --------------------------------------------------------------------------------------------------
def test_temporaries_of_a_crashed_predecessor_are_removed(tmp_path, camp):
    for rel in ("runs/dlc-full-060.mcap", "runs/dlc-full-060.json", "figures/rmse.png", "metrics.csv", "report.md"):
        p = tmp_path / f"{rel}{TMP_TAG}99999-0badf00d"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(b"half")
    assert len(_temporaries(tmp_path)) == 5
    _run(camp, tmp_path)
    assert _temporaries(tmp_path) == []


def full_disk_log(result, vehicle, stream):
    stream.write(b"HALF")
    if result.config.loading == "half":
        raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_stops_the_campaign_in_one_line_resumable(tmp_path, camp):
    with pytest.raises(DiskFullError) as err:
        _run(camp, tmp_path, log_fn=full_disk_log)
    msg = str(err.value)
    assert "\n" not in msg and "No space left" in msg
    assert re.search(r"disk full while writing run (spiral|dlc)-half-(060|100) in ", msg)
    # The inline executor has run every task by the time the first result is read: the half runs
    # failed, the others completed and are kept.
    half = [c.run_id for c in camp.runs if c.loading == "half"]
    assert {c.run_id: run_status(tmp_path, c) for c in camp.runs} == {
        c.run_id: "failed" if c.run_id in half else "done" for c in camp.runs
    }
    doc = json.loads((tmp_path / "campaign.json").read_text())
    assert "disk full" in doc["stopped"] and set(doc["failed"]) <= set(half) and doc["failed"]
    assert _temporaries(tmp_path) == [] and not (tmp_path / LOCK_NAME).exists()
    assert not (tmp_path / "metrics.csv").exists()  # the campaign stopped before its tables
    out = _run(camp, tmp_path)  # space freed: resume
    assert out.ok and out.n_skipped == len(camp.runs) - len(half) and sorted(CALLS) == sorted(half)


def test_a_full_disk_that_cannot_even_record_the_failure(tmp_path, camp, monkeypatch):
    from testbed.experiment.campaign import runner

    real = runner._write_json

    def write_json(path, doc):
        if doc.get("status") == "failed" or path.name == "campaign.json":
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, doc)

    monkeypatch.setattr(runner, "_write_json", write_json)
    with pytest.raises(DiskFullError, match=r"-half-"):
        _run(camp, tmp_path, log_fn=full_disk_log)
    monkeypatch.undo()
    assert [run_status(tmp_path, c) for c in camp.runs[:3]] == ["done", "done", "missing"]
    assert not (tmp_path / "campaign.json").exists()
    assert _temporaries(tmp_path) == [] and not (tmp_path / LOCK_NAME).exists()


# --------------------------------------------------------------------------------------------------
# (3) SIGTERM and orphaned workers
# --------------------------------------------------------------------------------------------------
def sigterm_log(result, vehicle, stream):
    """Half a log, then SIGTERM to this process (as ``kill PID`` would, while this run is written)."""
    stream.write(b"HALF")
    if result.config.loading == "empty":
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises here


def test_sigterm_stops_the_campaign_like_ctrl_c_and_the_handler_is_restored(tmp_path, camp):
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt):
        _run(camp, tmp_path, log_fn=sigterm_log)
    assert signal.getsignal(signal.SIGTERM) is before
    done = [c.run_id for c in camp.runs if run_status(tmp_path, c) == "done"]
    assert done == ["spiral-full-060", "spiral-full-100", "spiral-half-060", "spiral-half-100"]
    assert _temporaries(tmp_path) == [] and not (tmp_path / LOCK_NAME).exists()
    out = _run(camp, tmp_path)
    assert out.ok and out.n_skipped == 4


ORPHAN_SCRIPT = """
import os, sys, time
from testbed.experiment.campaign.executors import _local_executor
if __name__ == "__main__":
    pool = _local_executor(1)
    print(pool.submit(os.getpid).result(), flush=True)
    pool.submit(time.sleep, 120)  # a long run in flight
    time.sleep(1.0)
    os._exit(0)  # the campaign process dies (SIGKILL, OOM killer) without shutting its pool down
"""


def _gone(pid):
    try:
        with open(f"/proc/{pid}/status") as f:
            return any(line.split()[:2] == ["State:", "Z"] for line in f)  # a zombie is dead
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc")
def test_a_worker_exits_when_its_campaign_process_dies(tmp_path):
    script = tmp_path / "orphan.py"
    script.write_text(ORPHAN_SCRIPT)
    root = Path(__file__).resolve().parents[2]  # this checkout, whatever the installed package points to
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    out, err = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    # files, not pipes: the worker inherits them, and reading a pipe to its end would wait for the worker
    with open(out, "w") as fo, open(err, "w") as fe:
        done = subprocess.run([sys.executable, str(script)], stdout=fo, stderr=fe, env=env, cwd=root, timeout=60)
    assert done.returncode == 0, err.read_text()
    worker = int(out.read_text().split()[0])
    deadline = time.monotonic() + 10.0
    while not _gone(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    gone = _gone(worker)
    if not gone:
        os.kill(worker, signal.SIGKILL)  # do not leave it behind
    assert gone, "the orphaned worker is still running its task"


RACE_SCRIPT = """
import multiprocessing as mp, os, socket, sys, json, time
from testbed.experiment.campaign.store import LOCK_NAME, CampaignLockError, campaign_lock

def racer(folder, barrier, results):
    barrier.wait()
    try:
        with campaign_lock(folder):
            results.put("won")
            time.sleep(0.3)  # hold it while the others try
    except CampaignLockError as exc:
        results.put("refused: " + str(exc))

if __name__ == "__main__":
    folder, dead_pid, rounds, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    ctx = mp.get_context("fork")
    for r in range(rounds):
        lock = os.path.join(folder, LOCK_NAME)
        with open(lock, "w") as f:  # a stale lock: its owner is gone
            json.dump({"pid": dead_pid, "host": socket.gethostname(), "started": "2026-01-01"}, f)
        barrier, results = ctx.Barrier(n), ctx.Queue()
        procs = [ctx.Process(target=racer, args=(folder, barrier, results)) for _ in range(n)]
        for p in procs:
            p.start()
        for p in procs:
            p.join()
        print(json.dumps([results.get() for _ in range(n)]), flush=True)
"""


def test_racing_starters_for_a_stale_lock_exactly_one_wins(tmp_path):
    """Six processes take over one stale lock at the same instant, eight times: each time exactly one holds
    it (the kernel's flock decides), the others refuse in one line naming the folder."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    script = tmp_path / "race.py"
    script.write_text(RACE_SCRIPT)
    folder = tmp_path / "camp"
    folder.mkdir()
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [sys.executable, str(script), str(folder), str(dead.pid), "8", "6"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    rounds = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(rounds) == 8
    for outcomes in rounds:
        assert outcomes.count("won") == 1, outcomes
        refusals = [o for o in outcomes if o != "won"]
        assert all(f"{folder} is in use by a campaign" in o and "\n" not in o for o in refusals), refusals
    assert not (folder / LOCK_NAME).exists()  # the winner released it


# --------------------------------------------------------------------------------------------------
# (8) checks before anything is written; run ids that collide name the two configurations
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("workers", ["0", "-1"])
def test_workers_zero_or_negative_refused_before_anything_is_written(tmp_path, capsys, workers):
    from testbed.cli import main

    toml = tmp_path / "c.toml"
    toml.write_text(FAKE_TOML)
    out = tmp_path / "out" / "camp"
    assert main(["campaign", str(toml), "--out", str(out), "--workers", workers, "--no-report"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"llt-testbed campaign: error: workers must be a positive integer, got {workers}"]
    assert not (tmp_path / "out").exists()  # no folder, no campaign.toml, no lock


def test_output_folder_that_is_a_file_or_cannot_be_made_is_refused_before_any_run(tmp_path, camp):
    from testbed.experiment.config import ConfigError

    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(ConfigError, match=f"^{afile}: exists and is not a folder$"):
        _run(camp, afile)
    with pytest.raises(ConfigError, match=rf"^{afile}/sub: cannot create the folder \({afile} is not a folder\)$"):
        _run(camp, afile / "sub")
    assert afile.read_text() == "x" and CALLS == []


def test_unimportable_functions_refused_before_any_run(tmp_path, camp):
    from testbed.experiment.config import ConfigError

    with pytest.raises(ConfigError, match="no module named 'no_such_module_xyz'"):
        _run(camp, tmp_path / "a", log_fn="no_such_module_xyz:write")
    with pytest.raises(ModuleNotFoundError, match="no_such_report_mod"):
        _run(camp, tmp_path / "b", report=True, report_fn="no_such_report_mod:write")
    assert CALLS == [] and not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_one_run_id_for_two_configurations_names_both():
    from testbed.experiment.campaign import Campaign
    from testbed.experiment.config import ConfigError, RunConfig

    a = RunConfig("dlc", "full", 60.0, duration_s=3.0)
    for b, diff in [
        (RunConfig("dlc", "full", 60.0, duration_s=2.0), "duration_s 3.0 vs 2.0"),
        (RunConfig("dlc", "full", 60.0, duration_s=3.0, dt_s=0.002), "dt_s 0.001 vs 0.002"),
        (RunConfig("dlc", "full", 60.0, duration_s=3.0, manoeuvre_params={"start_s": 2.0}), "manoeuvre_params"),
    ]:
        with pytest.raises(ConfigError) as err:
            Campaign("c", "", (a, b), source="c.toml")
        msg = str(err.value)
        assert msg.startswith("c.toml: run id 'dlc-full-060' names two different configurations") and diff in msg
    with pytest.raises(ConfigError, match="^c.toml: run 'dlc-full-060' repeats a run$"):
        Campaign("c", "", (a, a), source="c.toml")
    # two grids of one campaign that give the same run: the repeat names its grid
    two = FAKE_TOML.replace("[grid]", "[[grid]]") + '[[grid]]\nmanoeuvres = ["dlc"]\nloadings = ["full"]\n'
    two += "speeds_kmh = [100]\n"
    with pytest.raises(ConfigError, match=r"grid\[1\]: run 'dlc-full-100' repeats a run of grid\[0\]"):
        parse_campaign(two, "two.toml")


def test_a_run_of_another_configuration_in_the_folder_is_replaced_naming_the_difference(tmp_path, camp, capsys):
    _run(camp, tmp_path)
    path = tmp_path / "runs" / "dlc-half-060.json"
    doc = json.loads(path.read_text())
    doc["config"]["duration_s"] = 9.0
    path.write_text(json.dumps(doc))
    capsys.readouterr()
    out = _run(camp, tmp_path)
    assert out.ok and CALLS == ["dlc-half-060"]
    assert (
        f"notice: rerunning dlc-half-060: {path}: holds another configuration of this run id"
        in (err := capsys.readouterr().err)
        and "(duration_s 5.0 vs 9.0)" in err
    )


# --------------------------------------------------------------------------------------------------
# (3) the per-run wall-time limit
# --------------------------------------------------------------------------------------------------
def test_run_timeout_key_auto_formula_and_bad_values(tmp_path):
    from testbed.experiment.campaign.spec import TIMEOUT_BASE_S, TIMEOUT_PER_STEP_S
    from testbed.experiment.config import ConfigError

    camp = parse_campaign(FAKE_TOML, "fake.toml")  # duration 5 s, the default settle 8 s, dt 1 ms: 13,000 steps
    assert camp.run_timeout_s is None and (TIMEOUT_BASE_S, TIMEOUT_PER_STEP_S) == (60.0, 0.01)
    assert camp.time_limit_s(camp.runs[0]) == pytest.approx(60.0 + 0.01 * 13000)
    paper = load_campaign_file("paper.toml")  # "auto" durations: a 15 s lane change after 8 s is 23,000 steps
    dlc = next(c for c in paper.runs if c.manoeuvre == "dlc")
    assert paper.time_limit_s(dlc) == pytest.approx(60.0 + 0.01 * (dlc.n_settle_steps + dlc.n_steps))
    assert 200.0 < paper.time_limit_s(dlc) < 400.0
    explicit = parse_campaign(FAKE_TOML + "run_timeout_s = 2.5\n", "fake.toml")
    assert {explicit.time_limit_s(c) for c in explicit.runs} == {2.5}
    assert parse_campaign(FAKE_TOML + 'run_timeout_s = "auto"\n', "f").run_timeout_s is None
    assert explicit.runs == camp.runs  # the limit is no part of a run's configuration (ids, seeds)
    for bad in ("0", "-1", '"soon"', "true", "nan"):
        with pytest.raises(ConfigError, match=r"^fake.toml: run.run_timeout_s: must be a positive number"):
            parse_campaign(FAKE_TOML + f"run_timeout_s = {bad}\n", "fake.toml")


def load_campaign_file(name):
    from testbed.experiment.campaign import load_campaign

    return load_campaign(Path(__file__).resolve().parents[2] / "campaigns" / name, check_estimators=False)


def stuck_run(config):
    """The half-load runs hang (a sleep the time limit interrupts); the others are synthetic runs."""
    if config.loading == "half":
        time.sleep(60)
    return synthetic_from_config(config)


def late_run(config):
    """The half-load runs swallow the time limit's error and finish late."""
    if config.loading == "half":
        try:
            time.sleep(60)
        except Exception:
            pass
    return synthetic_from_config(config)


@pytest.mark.parametrize("run_fn", [stuck_run, late_run])
def test_a_run_past_its_time_limit_is_failed_and_the_campaign_goes_on(tmp_path, run_fn):
    camp = parse_campaign(FAKE_TOML + "run_timeout_s = 0.3\n", "fake.toml")
    t0 = time.monotonic()
    out = _run(camp, tmp_path, run_fn=run_fn)
    assert time.monotonic() - t0 < 10.0  # 4 runs x 0.3 s, not 4 x 60 s
    half = sorted(c.run_id for c in camp.runs if c.loading == "half")
    assert sorted(rid for rid, _ in out.failed) == half
    assert all(err == "timed out after 0.3 s (run_timeout_s)" for _, err in out.failed)
    for rid in half:
        doc = json.loads((tmp_path / "runs" / f"{rid}.json").read_text())
        assert doc["status"] == "failed" and doc["timed_out"] is True
    assert sorted(set(out.metrics["run_id"])) == sorted(c.run_id for c in camp.runs if c.loading != "half")
    assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)  # no timer left behind


def full_disk_report(metrics, out_dir, **kw):
    raise OSError(errno.ENOSPC, "No space left on device", str(Path(out_dir) / "figures" / "rms.png"))


def test_a_full_disk_while_writing_the_report_records_the_stop_and_a_rerun_completes(tmp_path, camp):
    with pytest.raises(DiskFullError, match="No space left") as err:
        _run(camp, tmp_path, report=True, report_fn=full_disk_report)
    assert "\n" not in str(err.value)
    doc = json.loads((tmp_path / "campaign.json").read_text())
    assert "disk full" in doc["stopped"] and "No space left" in doc["stopped"] and doc["failed"] == {}
    assert all(run_status(tmp_path, c) == "done" for c in camp.runs)  # the runs are complete
    out = _run(camp, tmp_path, report=True)  # room again: nothing rerun, the report written
    assert out.ok and out.n_skipped == len(camp.runs) and CALLS == [] and (tmp_path / "report.md").is_file()
    assert "stopped" not in json.loads((tmp_path / "campaign.json").read_text())
