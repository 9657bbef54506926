"""Scaling on Dask (``dask_scaling``): one campaign file RUN on a ``distributed.LocalCluster`` of 1 and then
of 2 single-threaded worker processes, its measured speed-up and efficiency, the per-run cost and the
per-run overhead of the scheduler, and from them the projection to N machines (``project``).

Each pass runs the whole campaign into an empty folder of its own (every run simulated and logged, no
report: the report is one process's work after the runs, the same on any cluster) through
``run_campaign(..., scheduler=<the cluster's address>)``: exactly the path of ``llt-testbed campaign FILE
--scheduler tcp://HOST:PORT``, so the same file runs unchanged against a real cluster.

Overhead: in a pass of wall time W on w workers, after the cluster's start T_0, the worker slots are
busy running runs for sum(t_i) (each run's in-worker wall time, from its JSON) and otherwise idle,
waiting for the scheduler, the client, the campaign's checks or the tail of the campaign:
o = (w (W - T_0) - sum(t_i)) / n per run. The projection to N machines of c cores (one worker per
core) for a campaign of n runs of mean cost t is T(N) = T_0 + n (t + o) / (N c), with o of the
2-worker pass. It assumes what the measurement cannot show:
that the scheduler keeps up (one task costs it well under a millisecond, a run hundreds of them) and
that the shared output folder is as fast as the local disk.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import Any

from testbed.bench.sizes import BenchError

__all__ = ["dask_scaling", "project"]


def _pass(path: str | os.PathLike[str], out: Path, workers: int) -> dict[str, Any]:
    """One pass of the campaign on a fresh ``LocalCluster`` of ``workers`` single-threaded processes."""
    import json

    from testbed.experiment.campaign import load_campaign, run_campaign

    try:
        from dask.distributed import LocalCluster
    except ImportError:
        raise BenchError("--dask needs Dask: pip install 'llt-testbed[dask]'") from None
    campaign = load_campaign(path)
    out.mkdir(parents=True, exist_ok=False)
    t0 = time.perf_counter()
    with LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        t_cluster = time.perf_counter() - t0
        outcome = run_campaign(campaign, out, scheduler=cluster.scheduler_address, progress=False, report=False)
    wall = time.perf_counter() - t0
    if not outcome.ok:
        rid, err = outcome.failed[0]
        raise BenchError(f"campaign {path} on Dask ({workers} worker(s)): run {rid} failed: {err}")
    run_s = [
        float(json.loads((out / "runs" / f"{rid}.json").read_text(encoding="utf-8"))["wall_time_s"])
        for rid in campaign.run_ids
    ]
    n = len(run_s)
    return {
        "workers": workers,
        "runs": n,
        "wall_s": wall,
        "cluster_start_s": t_cluster,
        "run_s_sum": sum(run_s),
        "run_s_mean": statistics.fmean(run_s),
        "overhead_per_run_s": (workers * (wall - t_cluster) - sum(run_s)) / n,
        "dir": str(out),
    }


def dask_scaling(
    path: str | os.PathLike[str], work_dir: str | os.PathLike[str], workers: tuple[int, ...] = (1, 2)
) -> dict[str, Any]:
    """The campaign file ``path`` RUN on a ``LocalCluster`` of each of ``workers`` (folders
    ``work_dir/dask-<w>w``): walls, speed-up and efficiency of the last against the first, per-run cost
    and overhead, and the projection (``project``) to 1-16 machines of 2 cores. ``BenchError`` when a
    run fails or Dask is missing."""
    wd = Path(work_dir)
    passes = [_pass(path, wd / f"dask-{w}w", w) for w in workers]
    first, last = passes[0], passes[-1]
    speedup = first["wall_s"] / last["wall_s"]
    efficiency = speedup * first["workers"] / last["workers"]
    t_run = statistics.fmean(p["run_s_mean"] for p in passes)
    overhead = max(0.0, last["overhead_per_run_s"])
    fixed = statistics.fmean(p["cluster_start_s"] for p in passes)
    n = first["runs"]
    return {
        "file": str(path),
        "runs": n,
        "passes": passes,
        "speedup": speedup,
        "efficiency": efficiency,
        "run_s_mean": t_run,
        "overhead_per_run_s": overhead,
        "fixed_s": fixed,
        "projection": {str(m): project(n, t_run, overhead, fixed, machines=m, cores=2) for m in (1, 2, 4, 8, 16)},
    }


def project(runs: int, run_s: float, overhead_s: float, fixed_s: float, *, machines: int, cores: int) -> float:
    """Projected wall time (s) of ``runs`` runs of ``run_s`` each on ``machines`` machines of ``cores``
    workers: ``fixed_s + runs (run_s + overhead_s) / (machines cores)`` (the module docstring's model),
    never less than one run."""
    if machines < 1 or cores < 1 or runs < 1:
        raise ValueError("runs, machines and cores must be positive")
    slots = machines * cores
    return fixed_s + max(run_s + overhead_s, runs * (run_s + overhead_s) / slots)
