"""Running a campaign: ``execute_run`` (one run, as a worker task) and ``run_campaign`` (every run not
yet complete, then the campaign's tables, report and outcome).

Tasks are the top-level function ``execute_run(task: dict)``; the run, log and report functions travel
as ``"module:function"`` strings (or picklable callables), so that workers import them themselves and
this room imports no higher one (the default report writer is ``testbed.report``'s, found by name).

Beside it: the checks before a campaign starts (``checks``), the executors its runs go to and the ledger
they share (``execution``), the time limits and the ways a run fails (``limits``).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import importlib
import importlib.util
import inspect
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from testbed.experiment.campaign.checks import MAX_RUN_ID_LEN as MAX_RUN_ID_LEN
from testbed.experiment.campaign.checks import (
    FunctionSpec,
    _check_before_start,
    _check_importable,
    _check_same_campaign,
)
from testbed.experiment.campaign.execution import _execute_all, _Ledger
from testbed.experiment.campaign.executors import (
    announce_start,
    check_scheduler,
)
from testbed.experiment.campaign.limits import HARD_LIMIT_GRACE_S as HARD_LIMIT_GRACE_S
from testbed.experiment.campaign.limits import (
    MAIN_GUARD_EXIT,
    MAIN_GUARD_MESSAGE,
    DiskFullError,
    RunTimeoutError,
    _disk_full,
    _Expiry,
    _one_line,
    _soft_time_limit,
    _timeout_message,
)
from testbed.experiment.campaign.limits import STARTUP_LIMIT_S as STARTUP_LIMIT_S
from testbed.experiment.campaign.limits import WATCH_POLL_S as WATCH_POLL_S
from testbed.experiment.campaign.limits import hard_limit_s as hard_limit_s
from testbed.experiment.campaign.limits import startup_limit_s as startup_limit_s
from testbed.experiment.campaign.progress import Progress
from testbed.experiment.campaign.spec import Campaign, load_campaign
from testbed.experiment.campaign.store import (
    JSON_FORMAT,
    RUNS_DIR,
    _clean_temporaries,
    _paths,
    _sealed,
    _write_csv,
    _write_json,
    campaign_lock,
    collect_metrics,
    load_summaries,
    load_timecourses,
    provenance,
    run_check,
    timecourse_frame,
)
from testbed.experiment.closed_loop_eval import write_closed_loop_csv
from testbed.experiment.config import ConfigError, RunConfig
from testbed.experiment.metrics import run_info_from, run_metrics
from testbed.experiment.warning_eval import campaign_warnings
from testbed.io.files import atomic_write, file_sha256

__all__ = [
    "DEFAULT_RUN_FN",
    "DEFAULT_LOG_FN",
    "DEFAULT_REPORT_FN",
    "CampaignOutcome",
    "DiskFullError",
    "execute_run",
    "run_campaign",
]

DEFAULT_RUN_FN = "testbed.experiment.run:simulate"
DEFAULT_LOG_FN = "testbed.io.mcap_log:write_run_log"
DEFAULT_REPORT_FN = "testbed.report.campaign_report:write_report"
METRICS_CSV = "metrics.csv"
WARNINGS_CSV = "warnings.csv"


def _resolve(fn: FunctionSpec | None, default: str) -> Callable[..., Any]:
    spec = default if fn is None else fn
    if callable(spec):
        return spec
    mod, _, attr = str(spec).partition(":")
    if not mod or not attr:
        raise ConfigError(f"function {spec!r} must look like 'package.module:function'")
    fn_: Callable[..., Any] = getattr(importlib.import_module(mod), attr)
    return fn_


# --------------------------------------------------------------------------------------------------
# One run (a worker task)
# --------------------------------------------------------------------------------------------------
def _run_document(cfg: RunConfig, task: Mapping[str, Any]) -> dict[str, Any]:
    """The head of a run's JSON: format, id, config, campaign, worker and seeds (status "running")."""
    digest = hashlib.sha256(cfg.canonical_json().encode()).hexdigest()
    return {
        "format": JSON_FORMAT,
        "run_id": cfg.run_id,
        "status": "running",
        "config": cfg.to_dict(),
        "campaign": dict(task.get("campaign", {})),
        "worker": {"host": socket.gethostname(), "pid": os.getpid()},
        "seeds": {
            "seed": cfg.seed,
            "rng": "sha256(RunConfig.canonical_json) first 16 bytes, little-endian",
            "config_sha256": digest,
        },
    }


def _task_provenance(task: Mapping[str, Any]) -> dict[str, Any]:
    """This worker's ``provenance()``, completed by the submitting checkout's git facts it lacks."""
    prov = provenance()
    for k, v in dict(task.get("git", {})).items():  # the worker's own checkout first, else the submitter's
        if v is not None and prov.get(k) is None:
            prov[k] = v
    return prov


def _simulate_and_write(
    cfg: RunConfig, paths: Mapping[str, Path], run_fn: Callable[..., Any], write_log: Callable[..., Any] | None
) -> dict[str, Any]:
    """Simulate, write the log (unless ``write_log`` is None) and the LLT CSV; the JSON fields of success."""
    result = run_fn(cfg)
    summary = dict(result.summary or {})
    metrics = run_metrics(run_info_from(cfg, summary), result.samples, result.estimates)
    if write_log is not None:
        vehicle = cfg.vehicle()
        atomic_write(paths["mcap"], lambda f: write_log(result, vehicle, f))
    _write_csv(paths["csv"], timecourse_frame(result.samples, result.estimates), float_format="%.9g")
    files = {k: p.name for k, p in paths.items() if k != "json" and (k != "mcap" or write_log is not None)}
    return {
        "status": "ok",
        "rolled_over": bool(summary.get("rolled_over", False)),
        "summary": summary,
        "files": files,
        "sha256": {k: file_sha256(paths[k]) for k in files},  # resume, replay and export verify them
        "metrics": metrics.to_dict("records"),
    }


def _import_builtin_estimators() -> None:
    """Import the built-in estimators (filterpy and scipy.stats: ~2 s the first time in a process), so
    that their import is not charged to a run's time limit. A failure is left to the run to report."""
    try:
        from estimators.registry import registry

        registry()
    except Exception:  # the run's own build_estimators names the problem
        pass


def execute_run(task: Mapping[str, Any]) -> dict[str, Any]:
    """One run, as a worker task: simulate, write the log, the LLT CSV and (last) the JSON.

    ``task``: ``config`` (``RunConfig.to_dict()``), ``out_dir``, ``run_fn`` and ``log_fn``
    (``"module:function"`` or callables), ``campaign`` (name, sha256), ``git`` (the submitting
    checkout's commit), ``timeout_s`` (the run's wall-time limit, or None). Never raises for a failing
    run: the failure is recorded in the JSON and returned. A run past its time limit is failed with
    "timed out after N s" (``_soft_time_limit``). Returns the JSON document without its metrics.
    """
    t0 = time.perf_counter()
    out_dir = Path(task["out_dir"])
    cfg = RunConfig.from_dict(task["config"])
    paths = _paths(out_dir, cfg.run_id)
    paths["json"].parent.mkdir(parents=True, exist_ok=True)
    doc = _run_document(cfg, task)
    limit_s = task.get("timeout_s")
    expiry = _Expiry()
    try:
        doc["provenance"] = _task_provenance(task)
        # the imports are the worker's start-up (done once per worker, ~3 s), not the run: before the limit
        run_fn = _resolve(task.get("run_fn"), DEFAULT_RUN_FN)
        log_fn = task.get("log_fn", DEFAULT_LOG_FN)
        write_log = None if log_fn is None else _resolve(log_fn, DEFAULT_LOG_FN)
        _import_builtin_estimators()
        announce_start(cfg.run_id)
        with _soft_time_limit(limit_s, expiry):
            fields = _simulate_and_write(cfg, paths, run_fn, write_log)
        if expiry.fired:  # the code under the limit caught the error and finished late: still a timeout
            raise RunTimeoutError("finished after its time limit")
        doc.update(fields)
    except Exception as exc:  # a failing run is an outcome of the campaign, recorded, not raised
        doc.update({"status": "failed", "error": _one_line(exc), "traceback": traceback.format_exc()})
        if expiry.fired and limit_s:  # whatever the limit's error became on its way out (e.g. an EstimatorError)
            doc.update({"error": _timeout_message(limit_s), "timed_out": True})
        elif _disk_full(exc):
            doc["disk_full"] = True  # the campaign stops (``_Ledger.record``)
    doc["wall_time_s"] = time.perf_counter() - t0
    try:
        _write_json(paths["json"], _sealed(doc))
    except OSError as exc:
        if not _disk_full(exc):
            raise
        doc.update({"status": "failed", "error": _one_line(exc), "disk_full": True})  # not even the JSON fits
    doc.pop("metrics", None)
    doc.pop("traceback", None)
    return doc


# --------------------------------------------------------------------------------------------------
# A campaign
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CampaignOutcome:
    """What ``run_campaign`` did. ``failed``: (run_id, one-line error) of every run that failed."""

    campaign: Campaign
    out_dir: Path
    n_total: int
    n_skipped: int
    n_simulated: int
    failed: tuple[tuple[str, str], ...]
    rolled_over: tuple[str, ...]
    metrics_path: Path
    report_path: Path | None
    wall_time_s: float
    metrics: pd.DataFrame | None = field(repr=False, compare=False, default=None)

    @property
    def n_failed(self) -> int:
        return len(self.failed)

    @property
    def ok(self) -> bool:
        return not self.failed

    @property
    def exit_status(self) -> int:
        return 0 if self.ok else 1


def _prepare_folder(out: Path, campaign: Campaign) -> None:
    """``out/runs`` made, temporaries of an interrupted campaign deleted, the campaign file copied in
    (with the folder's lock held)."""
    (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    _clean_temporaries(out)
    if campaign.source_text:
        atomic_write(out / "campaign.toml", lambda f: f.write(campaign.source_text), mode="w")


def _todo(out: Path, campaign: Campaign) -> list[RunConfig]:
    """The runs not complete in ``out``; a run whose files do not verify is named on stderr."""
    todo = []
    for c in campaign.runs:
        status, problem = run_check(out, c)
        if status != "done":
            todo.append(c)
        if problem is not None:
            print(f"notice: rerunning {c.run_id}: {problem}", file=sys.stderr)
    return todo


def _progress_bar(campaign: Campaign, n_skipped: int) -> Progress:
    """A bar on a terminal, else periodic single lines (``progress.Progress``)."""
    return Progress(f"campaign {campaign.name}", len(campaign.runs), "run", initial=n_skipped)


def _task_common(
    campaign: Campaign, out: Path, prov: Mapping[str, Any], run_fn: FunctionSpec, log_fn: FunctionSpec | None
) -> dict[str, Any]:
    """The fields of every run's task but its ``config``."""
    return {
        "out_dir": str(out.resolve()),
        "run_fn": run_fn,
        "log_fn": log_fn,
        "campaign": {"name": campaign.name, "sha256": campaign.source_sha256},
        "git": {"git_commit": prov.get("git_commit"), "git_dirty": prov.get("git_dirty")},
    }


def _write_tables(
    out: Path, campaign: Campaign
) -> tuple[pd.DataFrame, dict[str, pd.DataFrame], dict[str, dict[str, Any]], pd.DataFrame]:
    """Write ``metrics.csv`` and ``warnings.csv`` of the campaign's completed runs; return the metrics,
    time courses and summaries they came from, and the warning table."""
    metrics = collect_metrics(out, campaign.runs)
    _write_csv(out / METRICS_CSV, metrics)
    timecourses = load_timecourses(out, campaign.runs)
    summaries = load_summaries(out, campaign.runs)
    warnings = campaign_warnings(metrics, timecourses, summaries)
    _write_csv(out / WARNINGS_CSV, warnings)
    write_closed_loop_csv(out, summaries)  # closed-loop runs against their twins (docs/closed_loop.md)
    return metrics, timecourses, summaries, warnings


def _takes(fn: Callable[..., Any], name: str) -> bool:
    """Whether ``fn`` accepts the keyword ``name`` (a plug-in report function may not)."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == name or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def _stage_lines(campaign: Campaign, *, enabled: bool) -> Callable[[str], None]:
    """The stages after the runs (scoring, the report), one stderr line each with the seconds since the
    runs ended, so that the ~15 s of a large campaign's report after "176/176 runs" are not silent."""
    t0 = time.perf_counter()

    def stage(text: str) -> None:
        if enabled:
            print(f"campaign {campaign.name}: {text} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

    return stage


def _rolled_over(metrics: pd.DataFrame) -> tuple[str, ...]:
    """The run ids of the runs that rolled over, sorted."""
    if not len(metrics):
        return ()
    return tuple(sorted(set(metrics.loc[metrics["rolled_over"].astype(bool), "run_id"])))


def _refuse_in_spawned_reimport(caller: object) -> None:
    """A worker started by ``spawn`` runs the user's script again as ``__mp_main__``; a ``run_campaign`` at
    its top level (no ``if __name__ == "__main__":`` guard) would start a campaign in every worker. Refuse
    in one line that names the guard: the worker prints it and exits (``MAIN_GUARD_EXIT``) before
    it takes a run, and the parent records its runs as failed."""
    # _inheriting: the spawned child is still importing its parent's __main__ (parent_process() is set later)
    inheriting = getattr(multiprocessing.current_process(), "_inheriting", False)
    if caller == "__mp_main__" and (inheriting or multiprocessing.parent_process() is not None):
        print(f"error: {MAIN_GUARD_MESSAGE}", file=sys.stderr, flush=True)
        raise SystemExit(MAIN_GUARD_EXIT)  # one line, no traceback: the worker ends, its parent's runs fail


def run_campaign(
    campaign: Campaign | str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    executor: cf.Executor | None = None,
    workers: int | None = None,
    scheduler: Any = None,
    run_fn: FunctionSpec = DEFAULT_RUN_FN,
    log_fn: FunctionSpec | None = DEFAULT_LOG_FN,
    progress: bool = True,
    report: bool = True,
    report_fn: FunctionSpec = DEFAULT_REPORT_FN,
    force: bool = False,
) -> CampaignOutcome:
    """Run every run of ``campaign`` not already complete in ``out_dir``; write metrics and the report.

    - ``force``: write into a folder that holds another campaign (``campaign.json`` names another);
      without it that is refused (``ConfigError``), as its runs of the same ids would be replaced.

    - ``executor``: any ``concurrent.futures.Executor`` (not shut down here); otherwise ``scheduler``
      (a Dask address ``tcp://HOST:PORT`` or a ``Client``), otherwise a local process pool of
      ``workers`` processes (default: the CPU count).
    - ``run_fn(config) -> RunResult`` (default ``testbed.experiment.run.simulate``) and
      ``log_fn(result, vehicle, stream)`` (default ``testbed.io.mcap_log.write_run_log``; ``None`` writes no
      log): ``"module:function"`` strings or picklable top-level callables.
    - ``report_fn(metrics, out_dir, *, timecourses, summaries, title, description, failed) -> Path``
      (default ``testbed.report.campaign_report.write_report``), called unless ``report`` is false.
    - A KeyboardInterrupt (or SIGTERM, raised as one while the campaign runs in the main thread)
      cancels the runs not yet started and propagates; every run already written stays complete on
      disk and is skipped by the next call. Local workers exit when this process dies.
    - The folder's lock (``store.campaign_lock``) is held throughout: ``CampaignLockError`` if another
      live campaign holds it. A full disk raises ``DiskFullError`` (one line), resumable.
    """
    _refuse_in_spawned_reimport(sys._getframe(1).f_globals.get("__name__"))
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    out = Path(out_dir)
    _check_before_start(campaign, out, workers=None if executor or scheduler else workers)
    if scheduler is not None:
        check_scheduler(scheduler)
    for spec, default in ((run_fn, DEFAULT_RUN_FN), (log_fn, DEFAULT_LOG_FN)):
        if spec is not None:
            _check_importable(spec, default)
    if report:
        _resolve(report_fn, DEFAULT_REPORT_FN)
    with _sigterm_as_keyboard_interrupt(), campaign_lock(out, campaign.source_sha256):
        try:
            _check_same_campaign(out, campaign, force)
            return _run_locked(
                campaign,
                out,
                executor=executor,
                workers=workers,
                scheduler=scheduler,
                run_fn=run_fn,
                log_fn=log_fn,
                progress=progress,
                report=report,
                report_fn=report_fn,
            )
        except OSError as exc:
            if isinstance(exc, DiskFullError) or not _disk_full(exc):
                raise
            raise DiskFullError(exc.errno, f"disk full while writing in {out}: {_one_line(exc)}") from exc
        finally:
            _clean_temporaries(out)


def _raise_keyboard_interrupt(signum: int, frame: Any) -> None:
    from estimators.interrupts import raise_interrupt

    raise_interrupt(signum, frame)  # recorded as a signal: not a plug-in's own KeyboardInterrupt


@contextmanager
def _sigterm_as_keyboard_interrupt() -> Iterator[None]:
    """For the ``with``: SIGTERM raises KeyboardInterrupt in the main thread (a campaign killed with
    ``kill`` or by a scheduler stops like one interrupted with Ctrl-C: runs not started are cancelled,
    the lock and temporaries are removed). The former handler is restored after; nothing is installed
    outside the main thread (where signals cannot be handled)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


RUN_RECORD_JSON = "campaign.run.json"
"""What the last invocation did (runs skipped and simulated, wall time, provenance: git commit, versions):
beside ``campaign.json``, apart from it so that a committed campaign folder stays unchanged when the same
campaign is run again on another checkout (``.gitignore`` lists it)."""


def _campaign_document(
    campaign: Campaign, n_skipped: int, n_simulated: int, failed: Mapping[str, str], prov: Mapping[str, Any]
) -> dict[str, Any]:
    """``campaign.json``: the campaign and its outcome, nothing that depends on when or where it ran."""
    return {
        "name": campaign.name,
        "sha256": campaign.source_sha256,
        "runs": len(campaign.runs),
        "failed": dict(failed),
    }


def _run_record(n_skipped: int, n_simulated: int, prov: Mapping[str, Any], wall_time_s: float | None) -> dict[str, Any]:
    """``campaign.run.json`` (``RUN_RECORD_JSON``)."""
    return {"skipped": n_skipped, "simulated": n_simulated, "wall_time_s": wall_time_s, "provenance": dict(prov)}


def _run_locked(
    campaign: Campaign,
    out: Path,
    *,
    executor: cf.Executor | None,
    workers: int | None,
    scheduler: Any,
    run_fn: FunctionSpec,
    log_fn: FunctionSpec | None,
    progress: bool,
    report: bool,
    report_fn: FunctionSpec,
) -> CampaignOutcome:
    """``run_campaign`` with the folder's lock held."""
    t0 = time.perf_counter()
    _prepare_folder(out, campaign)
    todo = _todo(out, campaign)
    n_skipped = len(campaign.runs) - len(todo)
    prov = provenance()
    ledger = _Ledger(
        run_task=execute_run,
        common=_task_common(campaign, out, prov, run_fn, log_fn),
        out=out,
        bar=_progress_bar(campaign, n_skipped) if progress else None,
        limits={c.run_id: campaign.time_limit_s(c) for c in todo},
    )

    def record_stop(exc: BaseException) -> None:
        """Stopped by a full disk: every run completed stays complete; record the stop if the disk lets us."""
        doc = _campaign_document(campaign, n_skipped, len(todo), ledger.failed, prov)
        doc["stopped"] = str(exc) if isinstance(exc, DiskFullError) else f"disk full: {_one_line(exc)}"
        try:
            _write_json(out / "campaign.json", doc)
        except OSError:
            pass

    try:
        _execute_all(todo, ledger, executor=executor, scheduler=scheduler, workers=workers)
    except DiskFullError as exc:
        record_stop(exc)
        raise
    stage = _stage_lines(campaign, enabled=progress)
    try:
        stage(f"scoring {len(campaign.runs)} runs: {METRICS_CSV}, {WARNINGS_CSV} ...")
        metrics, timecourses, summaries, warnings = _write_tables(out, campaign)
        report_path = None
        if report:
            write_report = _resolve(report_fn, DEFAULT_REPORT_FN)
            stage("writing the report (figures, report.md, report.html) ...")
            # the warning sweep once per campaign: the report reads warnings.csv's table (if it takes it)
            extra = {"warnings": warnings} if _takes(write_report, "warnings") else {}
            report_path = write_report(
                metrics,
                out,
                timecourses=timecourses,
                summaries=summaries,
                title=f"Campaign {campaign.name}",
                description=campaign.description,
                failed=dict(ledger.failed),
                **extra,
            )
        stage(f"report stage done: {report_path or out / METRICS_CSV}")
    except OSError as exc:  # the tables or the report filled the disk: the runs are complete, a rerun redoes these
        if _disk_full(exc):
            record_stop(exc)
        raise
    outcome = CampaignOutcome(
        campaign=campaign,
        out_dir=out,
        n_total=len(campaign.runs),
        n_skipped=n_skipped,
        n_simulated=len(todo),
        failed=tuple(sorted(ledger.failed.items())),
        rolled_over=_rolled_over(metrics),
        metrics_path=out / METRICS_CSV,
        report_path=report_path,
        wall_time_s=time.perf_counter() - t0,
        metrics=metrics,
    )
    doc = _campaign_document(campaign, n_skipped, outcome.n_simulated, ledger.failed, prov)
    doc["rolled_over"] = list(outcome.rolled_over)
    _write_json(out / "campaign.json", doc)
    _write_json(out / RUN_RECORD_JSON, _run_record(n_skipped, outcome.n_simulated, prov, outcome.wall_time_s))
    return outcome
