"""The whole benchmark (``run_bench``): every measurement, one stage after another, then the figures."""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any, TypeVar

from testbed.bench.campaign import campaign_file_rtf, campaign_throughput, extrapolate_paper, paper_shape
from testbed.bench.dask_scaling import dask_scaling
from testbed.bench.estimators import estimator_costs
from testbed.bench.figures import (
    BenchResult,
    campaign_figures,
    campaign_file_figures,
    check_figures,
    dask_figures,
    estimator_figures,
    realtime_figures,
    snapshot_figures,
    startup_figures,
    step_figures,
)
from testbed.bench.loop import contact_models, step_costs
from testbed.bench.machine import machine_info, note_loadavg_end
from testbed.bench.profiling import profile_simulate, pybullet_call_costs
from testbed.bench.realtime import realtime_run
from testbed.bench.replay import replay_rate
from testbed.bench.sizes import FULL, BenchSizes
from testbed.bench.startup import kernel_startup

__all__ = ["run_bench"]

_T = TypeVar("_T")


class _Stages:
    """Runs a measurement as a named stage: one ``log`` line before it, its wall time in ``seconds``."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self.log = log
        self.seconds: dict[str, float] = {}

    def run(self, name: str, what: str, fn: Callable[..., _T], *a: Any, **kw: Any) -> _T:
        self.log(what)
        t0 = time.perf_counter()
        out = fn(*a, **kw)
        self.seconds[name] = time.perf_counter() - t0
        return out


def _step_costs_by_contact(stages: _Stages, sizes: BenchSizes) -> tuple[str | None, dict[str | None, Any]]:
    """``step_costs`` for every tyre contact model, the default first; (default model, costs by model)."""
    default_contact, contacts = contact_models()
    by_contact: dict[str | None, Any] = {}
    for model in contacts:
        label = "" if model is None else f" (contact={model})"
        by_contact[model] = stages.run(
            f"step_costs[{model}]",
            f"step costs{label}: bare stepSimulation / Simulator.step / simulate(), interleaved ...",
            step_costs,
            sizes,
            model,
        )
    return default_contact, by_contact


def _warnings(rt: dict[str, Any], by_contact: dict[str | None, Any]) -> list[str]:
    """A rolled-over real-time run; contact counts that differ between the bare and the full blocks."""
    warnings = []
    if rt["rolled_over"]:
        warnings.append(f"the real-time run rolled over at {rt['rollover_time_s']} s: shorter than a paper run")
    for model, m in by_contact.items():
        cs = m["contacts"]
        if len({cs["saved"], *cs["after_restore"], *cs["after_bare"], *cs["after_step"]}) > 1:
            warnings.append(f"contact={model}: contact counts differ between the bare and the full blocks: {cs}")
    return warnings


def run_bench(
    sizes: BenchSizes = FULL,
    *,
    work_dir: str | os.PathLike[str] | None = None,
    log: Callable[[str], None] | None = None,
    campaign: str | os.PathLike[str] | None = None,
    dask: str | os.PathLike[str] | None = None,
) -> BenchResult:
    """Every measurement (``testbed.bench.benchmark``'s docstring) with ``sizes``; campaign outputs go to
    ``work_dir`` (default: a temporary folder, removed afterwards). ``log`` receives one line per stage.
    ``campaign``: a campaign file also RUN with 2 workers for ``campaign_rtf`` (``campaign_file_rtf``), its
    logs then replayed on 2 workers; ``dask``: a campaign file RUN on a Dask ``LocalCluster`` of 1 and 2
    workers (``testbed.bench.dask_scaling``)."""
    stages = _Stages(log or (lambda s: None))
    machine = machine_info()
    details: dict[str, Any] = {"sizes": asdict(sizes)}
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="llt-bench-") as tmp:
        wd = Path(work_dir) if work_dir is not None else Path(tmp)
        default_contact, by_contact = _step_costs_by_contact(stages, sizes)
        rt = stages.run(
            "realtime",
            "real-time factor: a paper-length campaign task in a worker of its own ...",
            realtime_run,
            sizes,
            wd / "realtime",
        )
        samples = rt.pop("samples")
        ec = stages.run(
            "estimators",
            "estimators ...",
            estimator_costs,
            samples,
            estimator_rate_hz=rt["estimator_rate_hz"],
            repeats=sizes.estimator_repeats,
        )
        camp = stages.run(
            "campaign",
            "campaign with 1 and 2 workers, then its report ...",
            campaign_throughput,
            sizes,
            wd / "campaign",
        )
        rp = stages.run(
            "replay",
            "replay of the campaign's logs, and of the real-time run's ...",
            replay_rate,
            camp["w1"]["dir"],
            sizes.replay_repeats,
        )
        rp_long = replay_rate(rt["log_path"], sizes.replay_repeats)
        cfile = (
            stages.run(
                "campaign_file",
                f"campaign {campaign} with 2 workers, report included ...",
                campaign_file_rtf,
                campaign,
                wd / "campaign_file",
            )
            if campaign is not None
            else None
        )
        dk = (
            stages.run(
                "dask",
                f"campaign {dask} on a Dask LocalCluster of 1, then 2 workers ...",
                dask_scaling,
                dask,
                wd / "dask",
            )
            if dask is not None
            else None
        )
    su = stages.run(
        "startup",
        "start-up of the compiled kernels in fresh processes ...",
        kernel_startup,
        3 if sizes == FULL else 1,
    )
    paper = paper_shape()
    ex = extrapolate_paper(camp, rt, rp_long, paper)
    prof = stages.run("profile", "profile of simulate() and PyBullet call costs ...", profile_simulate, sizes)
    calls = pybullet_call_costs(sizes)
    note_loadavg_end(machine)
    details.update(
        {
            "contact_default": default_contact,
            "step_costs": by_contact[default_contact],
            "step_costs_other_contact": {m: v for m, v in by_contact.items() if m != default_contact},
            "realtime": rt,
            "estimators": ec,
            "campaign": camp,
            "replay": rp,
            "replay_paper_length_log": rp_long,
            "paper_extrapolation": ex,
            "profile_scale": {k: v for k, v in prof.items() if k != "top"},
            "pybullet_call_us": calls,
            "kernel_startup": su,
            **({"campaign_file": cfile} if cfile is not None else {}),
            **({"dask_scaling": dk} if dk is not None else {}),
            "stages_s": stages.seconds,
            "bench_wall_s": time.perf_counter() - t_start,
            "warnings": _warnings(rt, by_contact),
        }
    )
    figs = [
        *step_figures(by_contact, default_contact, sizes),
        *snapshot_figures(calls),
        *realtime_figures(rt),
        *estimator_figures(ec),
        *campaign_figures(camp, rp, ex, rt, paper),
        *(campaign_file_figures(cfile) if cfile is not None else []),
        *(dask_figures(dk) if dk is not None else []),
        *startup_figures(su),
    ]
    check_figures(figs)
    return BenchResult(figures=figs, details=details, profile=prof["top"], machine=machine, quick=sizes != FULL)
