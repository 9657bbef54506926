"""The benchmark's figures: ``Figure`` (value, unit, target), ``BenchResult``, the targets, and the figures
made from each measurement (``step_figures`` … ``campaign_figures``, in table order)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from testbed.bench.sizes import BenchError, BenchSizes

__all__ = [
    "TARGET_LOOP_RATIO",
    "TARGET_RTF",
    "TARGET_PAPER_WALL_S",
    "TARGET_EFFICIENCY",
    "TARGET_PAPER_REPLAY_S",
    "TARGET_WORKER_RSS_MB",
    "TARGET_CAMPAIGN_RTF",
    "TARGET_STARTUP_S",
    "Figure",
    "BenchResult",
    "step_figures",
    "realtime_figures",
    "estimator_figures",
    "campaign_figures",
    "campaign_file_figures",
    "dask_figures",
    "startup_figures",
    "snapshot_figures",
    "check_figures",
]

# the speed targets (docs/performance.md), tightened by the 100 Hz path's work for the loop ratio, the real-time
# factor and the campaign's real-time factor
TARGET_LOOP_RATIO = 1.5  # full loop ≤ 1.5 × the bare step (spring contact)
TARGET_RTF = 20.0  # real-time factor ≥ 20 on one core, 15 s DLC at 1 kHz
TARGET_PAPER_WALL_S = 60.0  # paper campaign about a minute with 2 workers ...
TARGET_CAMPAIGN_RTF = 30.0  # campaign real-time factor ≥ 30 (simulated s actually run / wall, 2 workers)
TARGET_EFFICIENCY = 0.90  # parallel efficiency ≥ 90 %
TARGET_PAPER_REPLAY_S = 5.0  # replay of the whole paper campaign ≤ 5 s
TARGET_WORKER_RSS_MB = 250.0  # ≤ 250 MiB peak memory per worker
TARGET_STARTUP_S = 2.0  # added start-up per worker (the compiled kernels: import, cache load) ≤ 2 s


@dataclass(frozen=True)
class Figure:
    """One measured (or extrapolated) figure. ``sense``: ``"max"`` (met if value ≤ target), ``"min"``
    (met if value ≥ target) or ``None`` (no target)."""

    key: str
    label: str
    value: float
    unit: str
    target: float | None = None
    sense: str | None = None
    note: str = ""

    def __post_init__(self) -> None:
        if self.sense not in (None, "max", "min"):
            raise ValueError(f"sense must be 'max', 'min' or None, got {self.sense!r}")
        if (self.target is None) != (self.sense is None):
            raise ValueError(f"figure {self.key!r}: target and sense go together")

    @property
    def met(self) -> bool | None:
        if self.target is None or not math.isfinite(self.value):
            return None
        return self.value <= self.target if self.sense == "max" else self.value >= self.target

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "met": self.met}


@dataclass
class BenchResult:
    """``figures`` in table order; ``details``: every raw measurement the figures came from;
    ``profile``: ``profile_simulate`` rows; ``machine``: where and when."""

    figures: list[Figure]
    details: dict[str, Any]
    profile: list[dict[str, Any]]
    machine: dict[str, Any]
    quick: bool = False

    def figure(self, key: str) -> Figure:
        for f in self.figures:
            if f.key == key:
                return f
        raise KeyError(f"no figure {key!r}")

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": "llt-testbed-bench/1",
            "quick": self.quick,
            "machine": self.machine,
            # QUICK sizes are not representative: no figure is judged against its target
            "figures": [{**f.to_dict(), "met": None} if self.quick else f.to_dict() for f in self.figures],
            "details": self.details,
            "profile": self.profile,
        }


def step_figures(
    by_contact: dict[str | None, dict[str, Any]], default_contact: str | None, sizes: BenchSizes
) -> list[Figure]:
    """The step costs (``step_costs``) of the default contact model, then the ``[model]`` rows of the others."""
    sc = by_contact[default_contact]
    model_note = "" if default_contact is None else f"contact={default_contact}; "
    figs = [
        Figure(
            "bare_step_us",
            "bare stepSimulation, per step",
            1e6 * sc["bare_cpu_s"],
            "us",
            note=f"{model_note}CPU time; {sc['contacts']['saved']} Bullet contacts",
        ),
        Figure("sim_step_us", "Simulator.step, per step", 1e6 * sc["step_cpu_s"], "us", note="CPU time"),
        Figure(
            "sim_advance_us",
            "Simulator.advance, per step",
            1e6 * sc["adv_cpu_s"],
            "us",
            note=f"CPU time; advance({sc['advance_steps']}) calls (one per 100 Hz tick)",
        ),
        Figure(
            "loop_step_us",
            "simulate() (full loop), per step",
            1e6 * sc["loop_cpu_s"],
            "us",
            note=f"CPU time; {sc['loop_run_steps']}-step runs",
        ),
        Figure("step_ratio", "Simulator.step / bare step", sc["step_ratio"], "x"),
        Figure(
            "loop_ratio",
            "full loop / bare step",
            sc["loop_ratio"],
            "x",
            TARGET_LOOP_RATIO,
            "max",
            note=f"wall-time ratio {sc['loop_ratio_wall']:.2f}",
        ),
    ]
    for model, m in by_contact.items():
        if model == default_contact:
            continue
        figs += [
            Figure(
                f"bare_step_us.{model}",
                f"[{model}] bare stepSimulation, per step",
                1e6 * m["bare_cpu_s"],
                "us",
                note=f"contact={model}; {m['contacts']['saved']} Bullet contacts",
            ),
            Figure(f"sim_step_us.{model}", f"[{model}] Simulator.step, per step", 1e6 * m["step_cpu_s"], "us"),
            Figure(f"sim_advance_us.{model}", f"[{model}] Simulator.advance, per step", 1e6 * m["adv_cpu_s"], "us"),
            Figure(f"loop_step_us.{model}", f"[{model}] simulate(), per step", 1e6 * m["loop_cpu_s"], "us"),
            Figure(f"loop_ratio.{model}", f"[{model}] full loop / bare step", m["loop_ratio"], "x"),
            Figure(
                f"rtf_cpu.{model}",
                f"[{model}] real-time factor (CPU, from simulate())",
                sizes.dt_s / m["loop_cpu_s"],
                "x",
                note=f"{m['loop_run_steps']}-step runs, set-up included",
            ),
        ]
    return figs


def realtime_figures(rt: dict[str, Any]) -> list[Figure]:
    """Real-time factor and MCAP share of the real-time run (``realtime_run``)."""
    rt_run = (
        f"{rt['config']['manoeuvre']} {rt['config']['loading']} {rt['config']['speed_kmh']:g} km/h, "
        f"{rt['config']['duration_s']:g} s + {rt['config']['settle_s']:g} s settling"
    )
    rolled = f"; rolled over at {rt['rollover_time_s']:.2f} s" if rt["rolled_over"] else ""
    return [
        Figure(
            "rtf_wall",
            "real-time factor (wall, one worker)",
            rt["rtf_wall"],
            "x",
            TARGET_RTF,
            "min",
            note=rt_run + rolled,
        ),
        Figure("rtf_cpu", "real-time factor (CPU time)", rt["rtf_cpu"], "x", note="same run"),
        Figure(
            "mcap_share",
            "share of a run writing its MCAP log",
            100.0 * rt["log_share"],
            "%",
            note=f"of the campaign task's CPU time; {rt['log_cpu_s']:.2f} s, {rt['log_bytes'] / 2**20:.1f} MiB",
        ),
    ]


def estimator_figures(ec: dict[str, dict[str, Any]]) -> list[Figure]:
    """One per-sample cost per estimator (``estimator_costs``: the best pass, its median beside it)."""
    out = []
    for name, e in ec.items():
        med = 1e6 * e.get("cpu_s_per_sample_median", e["cpu_s_per_sample"])
        out.append(
            Figure(
                f"estimator_us_per_sample.{name}",
                f"estimator {name}, per sample",
                1e6 * e["cpu_s_per_sample"],
                "us",
                note=(
                    f"process CPU, best of {e.get('repeats', 1)} passes (median {med:.0f} us; main thread "
                    f"{1e6 * e['thread_cpu_s_per_sample']:.0f} us); {e['samples']} samples"
                ),
            )
        )
    return out


def campaign_figures(
    camp: dict[str, Any], rp: dict[str, Any], ex: dict[str, Any], rt: dict[str, Any], paper: dict[str, Any]
) -> list[Figure]:
    """Campaign throughput and efficiency (``campaign_throughput``), replay (``replay_rate``), the paper
    campaign EXTRAPOLATED (``extrapolate_paper``) and the workers' peak memory."""
    rss_worker = max(rt["peak_rss_bytes"], camp["worker_peak_rss_bytes"] or 0) / 2**20
    rt_s = rt["config"]["duration_s"]
    return [
        Figure(
            "campaign_runs_per_min_1w",
            "campaign throughput, 1 worker",
            camp["w1"]["runs_per_min"],
            "runs/min",
            note=f"{camp['runs']} runs of {camp['duration_s']:g} s",
        ),
        Figure("campaign_runs_per_min_2w", "campaign throughput, 2 workers", camp["w2"]["runs_per_min"], "runs/min"),
        Figure(
            "parallel_efficiency",
            "parallel efficiency, 2 workers",
            100.0 * camp["efficiency"],
            "%",
            100.0 * TARGET_EFFICIENCY,
            "min",
            note="T1 / (2 T2)",
        ),
        Figure("report_s", "campaign report (metrics + figures)", camp["report_s"], "s", note=f"{camp['runs']} runs"),
        Figure(
            "paper_campaign_wall_s",
            "paper campaign, 2 workers (EXTRAPOLATED)",
            ex["paper_wall_2w_s"],
            "s",
            TARGET_PAPER_WALL_S,
            "max",
            note=f"{ex['outside_tasks_2w_s']:.1f} s start + {paper['runs']} x {ex['paper_run_s']:.2f} s tasks "
            f"x {ex['contention']:.2f} / 2 + {ex['report_s']:.1f} s report",
        ),
        Figure(
            "paper_campaign_wall_from_cpu_s",
            "  the same, tasks at their CPU time (EXTRAPOLATED)",
            ex["paper_wall_2w_from_cpu_s"],
            "s",
            note="as if no other work shared the cores",
        ),
        Figure(
            "replay_runs_per_s",
            "replay throughput",
            rp["runs_per_s"],
            "runs/s",
            note=f"{rp['logs']} logs of {camp['duration_s']:g} s",
        ),
        Figure(
            "replay_paper_run_s",
            "replay of a mean paper log, one process",
            ex["paper_replay_run_s"],
            "s",
            note=f"from a {rt_s:g} s log, per recorded second: {paper['recorded_s_total'] / paper['runs']:.1f} s",
        ),
        Figure(
            "paper_replay_s",
            "replay of the paper campaign, 2 workers (EXTRAPOLATED)",
            ex["paper_replay_s"],
            "s",
            TARGET_PAPER_REPLAY_S,
            "max",
            note=f"{paper['runs']} logs: {ex['outside_tasks_2w_s']:.1f} s start + {ex['paper_replay_1p_s']:.1f} s "
            "in one process / 2",
        ),
        Figure(
            "worker_peak_rss_mb",
            "peak memory of a worker",
            rss_worker,
            "MiB",
            TARGET_WORKER_RSS_MB,
            "max",
            note="VmHWM of the real-time worker and of each campaign worker",
        ),
    ]


def campaign_file_figures(cf: dict[str, Any]) -> list[Figure]:
    """``campaign_rtf`` of a campaign file RUN by ``--campaign FILE`` (``campaign_file_rtf``)."""
    return [
        Figure(
            "campaign_rtf",
            f"campaign real-time factor, {cf['workers']} workers (RUN)",
            cf["campaign_rtf"],
            "x",
            TARGET_CAMPAIGN_RTF,
            "min",
            note=f"{cf['file']}: {cf['runs']} runs, {cf['simulated_s']:.0f} simulated s in {cf['wall_s']:.1f} s wall, "
            "report included",
        ),
        Figure(
            "campaign_wall_s", "  its wall time (RUN)", cf["wall_s"], "s", note=f"{cf['sim_cpu_s']:.0f} s simulate CPU"
        ),
        *(
            [
                Figure(
                    "campaign_worker_peak_rss_mb",
                    "  peak memory of its workers (RUN)",
                    cf["worker_peak_rss_bytes"] / 2**20,
                    "MiB",
                    TARGET_WORKER_RSS_MB,
                    "max",
                    note="VmHWM of each worker over all the runs it made",
                )
            ]
            if cf.get("worker_peak_rss_bytes")
            else []
        ),
        Figure(
            "campaign_replay_s",
            f"replay of its {cf['runs']} logs, {cf['workers']} workers (RUN)",
            cf["replay_s"],
            "s",
            TARGET_PAPER_REPLAY_S if cf.get("is_paper") else None,
            "max" if cf.get("is_paper") else None,
            note="the paper campaign: the target's figure, measured" if cf.get("is_paper") else "",
        ),
    ]


def dask_figures(dk: dict[str, Any]) -> list[Figure]:
    """Scaling on a Dask ``LocalCluster`` (``testbed.bench.dask_scaling``), RUN."""
    p1, p2 = dk["passes"][0], dk["passes"][-1]
    proj = dk["projection"]
    return [
        Figure(
            "dask_wall_1w_s",
            f"Dask LocalCluster, {p1['workers']} worker (RUN)",
            p1["wall_s"],
            "s",
            note=f"{dk['file']}: {dk['runs']} runs, cluster start {p1['cluster_start_s']:.1f} s",
        ),
        Figure("dask_wall_2w_s", f"  {p2['workers']} workers (RUN)", p2["wall_s"], "s"),
        Figure("dask_speedup", "  speed-up", dk["speedup"], "x", note="T1 / T2"),
        Figure("dask_efficiency", "  parallel efficiency", 100.0 * dk["efficiency"], "%", note="T1 / (2 T2)"),
        Figure("dask_run_s", "  mean run, in its worker", dk["run_s_mean"], "s"),
        Figure(
            "dask_overhead_per_run_s",
            "  overhead per run (scheduler, client, tail)",
            dk["overhead_per_run_s"],
            "s",
            note="(2 (T2 - start) - sum of runs) / runs",
        ),
        Figure(
            "dask_projection_8_machines_s",
            "  projected: 8 machines x 2 cores",
            proj["8"],
            "s",
            note=f"start + runs (run + overhead) / 16; 16 machines: {proj['16']:.0f} s",
        ),
    ]


def snapshot_figures(calls: dict[str, float]) -> list[Figure]:
    """The 100 Hz ``Simulator.state()`` snapshot's cost, from ``pybullet_call_costs``."""
    return [
        Figure(
            "state_us",
            "Simulator.state() (100 Hz snapshot), per call",
            calls["Simulator.state() (whole snapshot)"],
            "us",
            note="CPU time, on the settled vehicle",
        )
    ]


def startup_figures(su: dict[str, Any]) -> list[Figure]:
    """The compiled kernels' added start-up per worker (``kernel_startup``)."""
    w = su["warm"]
    return [
        Figure(
            "kernel_startup_s",
            "added start-up per worker (compiled kernels)",
            w["added_s"],
            "s",
            TARGET_STARTUP_S,
            "max",
            note=f"C extension import {w['kernel_import_s'] * 1e3:.1f} ms + first step and snapshot "
            f"{max(w['first_call_s'], 0.0) * 1e3:.1f} ms; no cache (compiled at install)",
        ),
    ]


def check_figures(figs: list[Figure]) -> None:
    """Raise ``BenchError`` naming every figure that is not finite and positive."""
    bad = [f.key for f in figs if not (math.isfinite(f.value) and f.value > 0)]
    if bad:
        raise BenchError(f"figures not finite and positive: {', '.join(bad)}")
