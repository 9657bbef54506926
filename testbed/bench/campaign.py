"""Campaign throughput and parallel efficiency (a small campaign with 1 and 2 workers, then its report),
and the paper campaign EXTRAPOLATED from the measured per-run costs (``extrapolate_paper``)."""

from __future__ import annotations

import json
import os
import statistics
import time
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from testbed.bench.memory import children_maxrss_bytes
from testbed.bench.realtime import RUN_FN
from testbed.bench.sizes import BenchError, BenchSizes

if TYPE_CHECKING:
    from testbed.experiment.campaign import Campaign

__all__ = ["campaign_throughput", "campaign_file_rtf", "paper_shape", "extrapolate_paper"]

_PAPER_CAMPAIGN = Path(__file__).resolve().parents[2] / "campaigns" / "paper.toml"
_PAPER_FALLBACK = {"runs": 176, "duration_s": 15.0, "settle_s": 8.0}  # campaigns/paper.toml as written


def _campaign_text(sizes: BenchSizes) -> str:
    from testbed.experiment.config import DEFAULT_ESTIMATORS

    loadings = ", ".join(f'"{x}"' for x in sizes.campaign_loadings)
    ests = ", ".join(f'"{e}"' for e in DEFAULT_ESTIMATORS)
    return (
        "[campaign]\n"
        'name = "bench"\n'
        'description = "llt-testbed bench: throughput of a small campaign"\n'
        "[grid]\n"
        'manoeuvres = ["spiral", "dlc"]\n'
        f"loadings = [{loadings}]\n"
        f"speeds_kmh = [{sizes.speed_kmh!r}]\n"
        'sensors = ["ideal"]\n'
        "[run]\n"
        f"duration_s = {sizes.campaign_duration_s!r}\n"
        f"settle_s = {sizes.campaign_settle_s!r}\n"
        f"dt_s = {sizes.dt_s!r}\n"
        f"estimators = [{ests}]\n"
    )


def _run_docs(out_dir: Path, run_ids: Iterable[str]) -> list[dict[str, Any]]:
    """The run JSONs of a campaign folder, in ``run_ids`` order."""
    return [json.loads((out_dir / "runs" / f"{rid}.json").read_text(encoding="utf-8")) for rid in run_ids]


def _workers_pass(campaign: Campaign, d: Path, workers: int) -> dict[str, Any]:
    """The campaign run with ``workers`` local workers into ``d`` (no report): wall, runs per minute, and each
    run's in-worker wall time, simulate CPU time and peak memory (from its JSON)."""
    from testbed.experiment.campaign import run_campaign

    t0 = time.perf_counter()
    outcome = run_campaign(campaign, d, workers=workers, run_fn=RUN_FN, progress=False, report=False)
    wall = time.perf_counter() - t0
    if not outcome.ok:
        rid, err = outcome.failed[0]
        raise BenchError(f"campaign run {rid} failed with {workers} worker(s): {err}")
    docs = _run_docs(d, campaign.run_ids)
    benches = [(doc.get("summary") or {}).get("bench", {}) for doc in docs]
    return {
        "wall_s": wall,
        "runs_per_min": 60.0 * len(campaign.runs) / wall,
        "run_wall_s": [float(doc["wall_time_s"]) for doc in docs],
        "sim_cpu_s": [b.get("sim_cpu_s") for b in benches],
        "peak_rss_bytes": [b.get("peak_rss_bytes") for b in benches],
        "dir": str(d),
    }


def campaign_throughput(sizes: BenchSizes, work_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """Run the small campaign (``_campaign_text``) with 1 and with 2 local workers into
    ``work_dir/w1`` and ``work_dir/w2`` (no report), then the report alone on ``w2`` (every run done,
    so only metrics and report are made). Returns walls, runs per minute, the efficiency, each run's
    in-worker wall time (``execute_run``), the report time and ``RUSAGE_CHILDREN`` max RSS."""
    from testbed.experiment.campaign import parse_campaign, run_campaign

    campaign = parse_campaign(_campaign_text(sizes), "<bench>")
    out: dict[str, Any] = {
        "runs": len(campaign.runs),
        "run_ids": list(campaign.run_ids),
        "duration_s": sizes.campaign_duration_s,
        "settle_s": sizes.campaign_settle_s,
    }
    for w in (1, 2):
        out[f"w{w}"] = _workers_pass(campaign, Path(work_dir) / f"w{w}", w)
    out["efficiency"] = out["w1"]["wall_s"] / (2.0 * out["w2"]["wall_s"])
    t0 = time.perf_counter()
    rep = run_campaign(campaign, Path(work_dir) / "w2", workers=1, run_fn=RUN_FN, progress=False, report=True)
    out["report_s"] = time.perf_counter() - t0
    if rep.report_path is None:
        raise BenchError("the campaign report was not written")
    peaks = [x for w in (1, 2) for x in out[f"w{w}"]["peak_rss_bytes"] if x]
    out["worker_peak_rss_bytes"] = max(peaks) if peaks else None
    # kept for comparison only: includes this process's own RSS at each fork (see peak_rss_bytes)
    out["rusage_children_maxrss_bytes"] = children_maxrss_bytes()
    return out


def paper_shape() -> dict[str, Any]:
    """Runs, longest recorded and settling seconds, and the totals of recorded and of physics
    (settling + recorded) seconds over all runs of ``campaigns/paper.toml`` (or the values it was
    first written with, if the file is not beside this package)."""
    try:
        from testbed.experiment.campaign import load_campaign

        camp = load_campaign(_PAPER_CAMPAIGN, check_estimators=False)
    except Exception:  # an installed package without the campaigns folder: the file's values
        n, d, st = _PAPER_FALLBACK["runs"], _PAPER_FALLBACK["duration_s"], _PAPER_FALLBACK["settle_s"]
        return {
            **_PAPER_FALLBACK,
            "recorded_s_total": n * d,
            "physics_s_total": n * (d + st),
            "source": "built-in (campaigns/paper.toml not found)",
        }
    return {
        "runs": len(camp.runs),
        "duration_s": max(c.duration_s for c in camp.runs),
        "settle_s": max(c.settle_s for c in camp.runs),
        "recorded_s_total": sum(c.duration_s for c in camp.runs),
        "physics_s_total": sum(c.duration_s + c.settle_s for c in camp.runs),
        "source": str(_PAPER_CAMPAIGN),
    }


def extrapolate_paper(
    camp: dict[str, Any], realtime: dict[str, Any], replay_long: dict[str, Any], paper: dict[str, Any]
) -> dict[str, Any]:
    """The paper campaign's wall time with 2 workers, and its replay time on 2 workers: EXTRAPOLATED,
    not run (``llt-testbed bench --campaign campaigns/paper.toml`` runs it).

    - Its tasks: the real-time run's measured simulation and log (``sim_wall_s + log_wall_s`` of a
      double lane change in a worker of its own) per second of physics (settling + recorded), times the
      paper runs' physics seconds (``paper["physics_s_total"]``: their lengths differ), plus per run
      the median time a small-campaign task spends beyond its simulation (estimators, CSV, JSON; the
      median leaves out the imports of a worker's first task). Every run is taken at full length (a
      rollover ends a run early: on the slow side).
    - The rest, from the small campaign's 1- and 2-worker passes: the time outside its tasks (workers'
      start and imports, the pool, bookkeeping, the tail: ``wall − Σ tasks / workers``), taken once,
      not per run (4 runs cannot tell the two apart; the start dominates them), and the slow-down of a
      task when two share the machine (``contention``: mean task time with 2 workers over with 1).
    - 2 workers: ``outside(2) + Σ tasks × contention / 2 + report``; 1 worker: ``outside(1) + Σ tasks +
      report``, the report timed on the small campaign (the paper's draws the same figures, from more
      rows).
    - Replay: the measured replay time of the real-time run's log per recorded second, times the paper
      runs' recorded seconds, halved on 2 workers (``replay --workers``), plus the small campaign's
      2-worker start.

    ``paper_wall_2w_from_cpu_s`` is the same with the paper task's CPU time in place of its wall time
    (on a machine shared with other work, wall time also counts the waits for a core).
    """
    runs = paper["runs"]
    w1, w2 = camp["w1"], camp["w2"]
    n = camp["runs"]

    def tasks(w: dict[str, Any]) -> list[float]:
        return list(w["run_wall_s"]) if w.get("run_wall_s") else [w["wall_s"] / n]

    outside1 = max(w1["wall_s"] - sum(tasks(w1)), 0.0)
    outside2 = max(w2["wall_s"] - sum(tasks(w2)) / 2.0, 0.0)
    contention = max(statistics.fmean(tasks(w2)) / statistics.fmean(tasks(w1)), 1.0) if w2.get("run_wall_s") else 1.0
    rc = realtime["config"]
    rt_physics = rc["settle_s"] + rc["duration_s"]
    physics_total = paper.get("physics_s_total", runs * (paper["settle_s"] + paper["duration_s"]))
    recorded_total = paper.get("recorded_s_total", runs * paper["duration_s"])
    # per physics second: the real-time run's simulate and log (both grow with the run); per run: what a
    # small campaign task spends beyond its simulation (estimators, CSV, JSON, checks), its median (the
    # first task of a worker also pays the imports, once)
    per_physics_s = (realtime["sim_wall_s"] + realtime.get("log_wall_s", 0.0)) / rt_physics
    beyond = [rw - sc for rw, sc in zip(w1.get("run_wall_s") or [], w1.get("sim_cpu_s") or []) if sc is not None]
    per_run_extra = max(statistics.median(beyond), 0.0) if beyond else 0.0
    task_total = per_physics_s * physics_total + runs * per_run_extra
    replay_1p = replay_long["wall_s"] / replay_long["logs"] / rc["duration_s"] * recorded_total
    extra = {}
    if "sim_cpu_s" in realtime:  # the same with the task at its CPU time: what an unloaded machine gives
        cpu_total = (realtime["sim_cpu_s"] + realtime.get("log_cpu_s", 0.0)) / rt_physics * physics_total
        cpu_total += runs * per_run_extra
        extra = {
            "paper_run_from_cpu_s": cpu_total / runs,
            "paper_wall_2w_from_cpu_s": outside2 + cpu_total * contention / 2.0 + camp["report_s"],
        }
    return {
        **extra,
        "outside_tasks_1w_s": outside1,
        "outside_tasks_2w_s": outside2,
        "contention": contention,
        "per_physics_s": per_physics_s,
        "per_run_extra_s": per_run_extra,
        "paper_task_s": task_total / runs,
        "physics_scale": physics_total / runs / rt_physics,
        "paper_run_s": task_total / runs,
        "efficiency": camp["efficiency"],
        "report_s": camp["report_s"],
        "paper_wall_2w_s": outside2 + task_total * contention / 2.0 + camp["report_s"],
        "paper_wall_1w_s": outside1 + task_total + camp["report_s"],
        "paper_replay_run_s": replay_1p / runs,
        "paper_replay_1p_s": replay_1p,
        "paper_replay_s": outside2 + replay_1p / 2.0,
        "paper": paper,
    }


def campaign_file_rtf(
    path: str | os.PathLike[str], work_dir: str | os.PathLike[str], workers: int = 2
) -> dict[str, Any]:
    """``campaign_rtf``: the campaign file ``path`` RUN, not extrapolated, with ``workers`` local workers
    into ``work_dir`` (empty: every run is simulated), its report included: the simulated seconds of
    all its runs (physics steps × dt, settling included, from each run's JSON) over the wall time of
    the whole ``run_campaign``; then ``replay_s``: the replay of all its logs with their own estimators
    on ``workers`` processes, measured as a user runs it, by the CLI in a process of its own
    (``testbed.bench.replay.replay_by_cli``: start-up and imports included). A campaign that fails
    raises ``BenchError`` naming the run."""
    from testbed.experiment.campaign import load_campaign, run_campaign

    campaign = load_campaign(path)
    out = Path(work_dir)
    if out.exists() and any(out.iterdir()):
        raise BenchError(f"the campaign folder {str(out)!r} is not empty")
    t0 = time.perf_counter()
    outcome = run_campaign(campaign, out, workers=workers, run_fn=RUN_FN, progress=False, report=True)
    wall = time.perf_counter() - t0
    if not outcome.ok:
        rid, err = outcome.failed[0]
        raise BenchError(f"campaign {path}: run {rid} failed: {err}")
    benches = [(doc.get("summary") or {}).get("bench", {}) for doc in _run_docs(out, campaign.run_ids)]
    simulated = sum(float(b["physics_steps"]) * float(b["dt_s"]) for b in benches)
    peaks = [b["peak_rss_bytes"] for b in benches if b.get("peak_rss_bytes")]
    from testbed.bench.replay import replay_by_cli

    replayed = replay_by_cli(out, workers=workers)
    return {
        "is_paper": Path(path).resolve() == _PAPER_CAMPAIGN,
        "replay_s": replayed["wall_s"],
        "replay_cpu_s": replayed["cpu_s"],
        "replay_rows": replayed["metric_rows"],
        "file": str(path),
        "runs": len(campaign.runs),
        "workers": workers,
        "simulated_s": simulated,
        "wall_s": wall,
        "campaign_rtf": simulated / wall,
        "sim_cpu_s": sum(float(b.get("sim_cpu_s") or 0.0) for b in benches),
        "worker_peak_rss_bytes": max(peaks) if peaks else None,
    }
