"""One simulation run: ``simulate(config) -> RunResult``, and the ``llt-testbed simulate`` command.

The loop knows neither MCAP nor plots (style.md): it builds the manoeuvre's path (for a yaw-history
manoeuvre, the path it implies at the run's speed), the driver (the path follower, or the yaw follower
for a yaw history) and the speed controller, places the vehicle on the settling straight at speed,
settles for ``settle_s`` (not recorded), then records ``duration_s``. Order within a recorded run:

- every control period (``CONTROL_RATE_HZ``, 100 Hz): the path or yaw follower's steer angle and the speed
  controller's drive torque from the state at that instant, held until the next control instant;
- between two control or output events: ``Simulator.advance`` (the physics steps, controls held);
- every output sample (``output_rate_hz``, t = 0 included, the last at ``duration_s``): a ``SimState``,
  the sensor sample (``testbed.scenario.sensors``; the IMU acceleration is the mean over the output interval),
  the truth monitor (wheel lift, rollover: ``testbed.vehicle.truth``), the poses of ``DRAWN_LINKS`` and the
  manoeuvre phase; a rollover ends the run after its sample (an outcome, not an error);
- after the run: every ``estimator_stride / output_stride``-th sensor sample goes to each estimator
  (``estimators.run_estimator``) and the r.m.s. errors against the truth LLT are summarised; outputs
  flagged valid that are not finite or have |LLT| > 1 are counted (``summary["estimator_output_problems"]``).
  An estimator that raises (``SystemExit`` included) fails the run with an ``EstimatorError`` naming it.

Time: t = 0 is the end of settling, when the front axle reaches the path's origin (the vehicle starts
``settle_s · v`` before it). Simulated time is the integer step count times ``dt_s``.

The loop's parts (the clock, the driver, settling, the recorder and the time-series columns) live in
``testbed.experiment.recording``; this module builds them, runs the estimators and writes the outputs.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Mapping
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import pandas as pd

from estimators.base import SAMPLE_FIELDS, Estimator
from estimators.registry import build_estimators
from estimators.tables import format_output_problems, output_problems, run_estimator, sample_records
from testbed.control.loop import closed_loop_for
from testbed.experiment.config import (
    AUTO_DURATION,
    DEFAULT_ESTIMATORS,
    MANOEUVRES,
    ConfigError,
    RunConfig,
    RunResult,
    auto_duration_s,
    jsonable,
)
from testbed.experiment.metrics import rms_scored
from testbed.experiment.recording import CONTROL_RATE_HZ as CONTROL_RATE_HZ
from testbed.experiment.recording import POSE_FIELDS as POSE_FIELDS
from testbed.experiment.recording import TIMESERIES_COLUMNS as TIMESERIES_COLUMNS
from testbed.experiment.recording import _clock, _Driver, _none_if_nan, _record, _Recorder, _settle
from testbed.io.files import temporary_name
from testbed.scenario.driver import PathFollower, SpeedController, YawFollower
from testbed.scenario.manoeuvres import PAPER_DURATION_S, build_path, build_yaw_history, manoeuvre_kind
from testbed.sim.simulator import DEFAULT_CONTACT, DRAWN_LINKS, Simulator
from testbed.vehicle.params import G_MPS2, VehicleParams
from testbed.vehicle.truth import EVENT_KINDS, TruthMonitor, static_wheel_loads_n

__all__ = [
    "CONTROL_RATE_HZ",
    "TIMESERIES_COLUMNS",
    "POSE_FIELDS",
    "DRAWN_LINKS",
    "simulate",
    "imu_ranges",
    "summary_json",
    "cli_simulate",
]


def _estimate(
    built: Mapping[str, Estimator], samples: pd.DataFrame
) -> tuple[
    dict[str, pd.DataFrame], dict[str, dict[str, float | None]], dict[str, dict[str, int]], dict[str, dict[str, int]]
]:
    """Each estimator over ``samples``: its table, its r.m.s. errors of LLT_A / LLT_B (None if NaN), its
    output problems (``estimators.tables.output_problems``) and the inputs its plausibility gate rejected
    (``rejected_counts``, field -> count); the last two only for estimators that have any."""
    estimates: dict[str, pd.DataFrame] = {}
    rms: dict[str, dict[str, float | None]] = {}
    problems: dict[str, dict[str, int]] = {}
    rejections: dict[str, dict[str, int]] = {}
    records = sample_records(samples)  # converted once for all the estimators
    for label, est in built.items():
        table = run_estimator(est, records)
        estimates[label] = table
        counts = output_problems(table)
        if any(counts.values()):
            problems[label] = counts
        # inputs the estimator's plausibility gate rejected (estimators.plausibility), per field
        rejected = {f: int(n) for f, n in dict(getattr(est, "rejected_counts", None) or {}).items() if n}
        if rejected:
            rejections[label] = rejected
        rms[label] = {
            s: _none_if_nan(  # every sample, an invalid one at the last valid output (metrics.rms_scored)
                rms_scored(samples[f"{s}_true"].to_numpy(), table[s].to_numpy(), table[f"{s}_valid"].to_numpy())
            )
            if s in table.attrs.get("signals", ("llt_a", "llt_b"))
            else None  # a signal the estimator does not estimate
            for s in ("llt_a", "llt_b")
        }
    return estimates, rms, problems, rejections


def _summary(
    config: RunConfig,
    recorder: _Recorder,
    timeseries: pd.DataFrame,
    n_samples: int,
    rms: dict[str, dict[str, float | None]],
    problems: dict[str, dict[str, int]],
    rejections: dict[str, dict[str, int]],
    wall: float,
    simulated: float,
) -> dict[str, Any]:
    """The run's summary (``RunResult.summary``)."""
    monitor = recorder.monitor
    return {
        "run_id": config.run_id,
        "rolled_over": recorder.rolled,
        "rollover_time_s": monitor.rollover_time_s,
        "rollover_unit": monitor.rollover_unit,
        "events": [e.to_dict() for e in recorder.events if e.kind in EVENT_KINDS],
        "two_wheeling_s": monitor.two_wheeling_s,
        "wheel_lift_time_s": dict(monitor.unit_lift_time_s),
        "wheel_lift_time_by_wheel_s": dict(monitor.wheel_lift_time_s),
        "imu_ranges": imu_ranges(timeseries),
        "imu_ranges_before_lift": imu_ranges(timeseries, until_s=monitor.unit_lift_time_s["trailer"]),
        "max_abs_llt_a_true": _none_if_nan(float(np.nanmax(np.abs(timeseries["llt_a_true"])))),
        "max_abs_llt_b_true": _none_if_nan(float(np.nanmax(np.abs(timeseries["llt_b_true"])))),
        "max_abs_ay_trailer_mps2": float(np.max(np.abs(timeseries["ay_trailer_mps2"]))),
        "max_abs_path_error_m": float(np.nanmax(np.abs(timeseries["path_error_m"]))),
        "duration_recorded_s": float(timeseries["time_s"].iloc[-1]),
        "n_samples": int(n_samples),
        "rms": rms,
        "estimator_output_problems": problems,
        "estimator_input_rejections": rejections,
        "config": config.to_dict(),
        "timing": {
            "wall_time_s": wall,
            "simulated_s": simulated,
            "real_time_factor": simulated / wall if wall > 0 else None,
        },
    }


def simulate(config: RunConfig, *, vehicle: VehicleParams | None = None, contact: str = DEFAULT_CONTACT) -> RunResult:
    """Simulate one run (module docstring) and return its ``RunResult``.

    ``vehicle`` overrides the truth model (default: ``config.vehicle()``, the loading's ``default_vehicle``
    with the run's ``vehicle_params``); ``contact``
    selects the tyre normal-force model (``testbed.sim.simulator.CONTACT_MODELS``; default
    ``testbed.sim.simulator.DEFAULT_CONTACT``). Raises
    ``ConfigError`` for a configuration that cannot run and ``testbed.sim.simulator.SimulationError`` on a
    divergence; a rollover ends the run cleanly (``summary["rolled_over"]``).
    """
    if not isinstance(config, RunConfig):
        raise TypeError(f"config must be a RunConfig, got {type(config).__name__}")
    wall0 = time.perf_counter()
    veh = vehicle if vehicle is not None else config.vehicle()
    if not isinstance(veh, VehicleParams):
        raise TypeError(f"vehicle must be a VehicleParams, got {type(veh).__name__}")
    clock = _clock(config)
    v0 = config.speed_mps

    # estimators first: a bad name fails before any simulation
    built = build_estimators(config.estimators, dt_s=1.0 / config.estimator_rate_hz, options=config.estimator_options)

    path = build_path(config.manoeuvre, v0, config.duration_s, config.settle_s, config.manoeuvre_params)
    tr = veh.tractor
    wheelbase = tr.steer.x_m - tr.tandem_x_m
    follower: PathFollower | YawFollower
    if manoeuvre_kind(config.manoeuvre) == "yaw":  # a desired yaw history; the path it implies is measured
        follower = YawFollower(build_yaw_history(config.manoeuvre, config.manoeuvre_params), wheelbase, path=path)
    else:
        follower = PathFollower(path, wheelbase)
    driver = _Driver(follower, SpeedController(v0, veh), clock.dt_ctrl_s, t0_s=clock.n_settle * clock.dt_s)
    sensors = config.sensor_model(rolling_radius_m=tr.steer.tyre.rolling_radius_m)
    monitor = TruthMonitor(static_wheel_loads_n(veh), coupler_unlatched=veh.fifth_wheel.coupler_unlatched)
    recorder = _Recorder(path, sensors, monitor, driver)
    loop = closed_loop_for(config, veh, clock.dt_ctrl_s, clock.est_every)  # None: the open loop

    x_front0 = -v0 * config.settle_s  # front axle on the settling straight
    with Simulator(
        veh, clock.dt_s, initial_speed_mps=v0, initial_pose_W=(x_front0 - tr.steer.x_m, 0.0, 0.0), contact=contact
    ) as sim:
        prev_out = _settle(sim, driver, clock)
        _record(sim, driver, recorder, clock, prev_out, loop)

    timeseries = pd.DataFrame(recorder.rows, columns=list(TIMESERIES_COLUMNS))
    if loop is not None:
        timeseries = loop.extend(timeseries)
    poses = pd.DataFrame(
        recorder.pose_rows, columns=["time_s", *(f"{lk}_{f}" for lk in DRAWN_LINKS for f in POSE_FIELDS)]
    )
    samples = timeseries.iloc[:: clock.est_every][[*SAMPLE_FIELDS, "llt_a_true", "llt_b_true"]].reset_index(drop=True)
    estimates, rms, problems, rejections = _estimate(built, samples)

    wall = time.perf_counter() - wall0
    simulated = (clock.n_settle + (len(recorder.rows) - 1) * clock.out_stride) * clock.dt_s
    summary = _summary(config, recorder, timeseries, len(samples), rms, problems, rejections, wall, simulated)
    if loop is not None:
        summary["closed_loop"] = loop.summary(timeseries)
    return RunResult(
        config=config,
        timeseries=timeseries,
        poses=poses,
        samples=samples,
        estimates=estimates,
        events=recorder.events,
        summary=summary,
    )


def imu_ranges(ts: pd.DataFrame, until_s: float | None = None) -> dict[str, list[float]]:
    """[min, max] of the trailer IMU's signals over the recorded run (up to ``until_s`` if given), in the
    paper's units (g, deg/s): the sensor profile's output, so ideal sensors give the exact signals."""
    if until_s is not None:
        ts = ts[ts["time_s"] <= until_s]
    out = {}
    for key, col, scale in (
        ("ax_g", "ax_trailer_imu_mps2", 1.0 / G_MPS2),
        ("ay_g", "ay_trailer_imu_mps2", 1.0 / G_MPS2),
        ("az_g", "az_trailer_imu_mps2", 1.0 / G_MPS2),
        ("roll_rate_dps", "roll_rate_trailer_radps", 180.0 / math.pi),
    ):
        x = ts[col].to_numpy(float) * scale
        x = x[np.isfinite(x)]
        out[key] = [float(x.min()), float(x.max())] if x.size else [math.nan, math.nan]
    return out


def summary_json(summary: dict) -> str:
    """The summary as JSON (numpy scalars converted; NaN written as null)."""
    return json.dumps(jsonable(summary), indent=2, sort_keys=True)


def cli_simulate(args) -> int:
    """``llt-testbed simulate``: build the ``RunConfig`` from the parsed arguments, simulate, write
    ``DIR/timeseries.csv`` and ``DIR/summary.json`` (and ``DIR/run.mcap`` with its Foxglove layout
    ``DIR/layout.json`` with ``--mcap``).

    ``DIR`` is checked before simulating (a file, a folder that cannot be created or one holding files
    simulate did not write is refused) and written all at once: into a temporary folder beside it,
    renamed into place (``_OutputFolder``), so a failed or killed run never mixes its files with a
    previous run's.

    Estimator outputs flagged valid that are not finite or out of range are reported on stderr (one line
    per estimator); with ``--strict`` they make the command fail (exit 1, the files still written). An
    estimator that raises fails the command (``EstimatorError``: one line naming it, exit 2)."""
    duration = args.duration_s
    if duration == AUTO_DURATION:
        ok = args.manoeuvre in MANOEUVRES and args.speed_kmh > 0  # else RunConfig names the bad field
        duration = auto_duration_s(args.manoeuvre, args.speed_kmh) if ok else PAPER_DURATION_S
    vehicle_params: dict[str, Any] = {}
    tag = []
    lash = getattr(args, "lash_deg", None)
    if lash is not None:
        vehicle_params["fifth_wheel_lash_deg"] = lash
        tag.append(f"fifth_wheel_lash_deg{lash:g}".replace(".", "p").replace("-", "m"))
    if getattr(args, "coupler_unlatched", False):
        vehicle_params["coupler_unlatched"] = True
        tag.append("coupler_unlatchedtrue")
    config = RunConfig(
        manoeuvre=args.manoeuvre,
        loading=args.loading,
        speed_kmh=args.speed_kmh,
        duration_s=duration,
        dt_s=args.dt_s,
        sensors=args.sensors,
        estimators=tuple(args.estimator) if args.estimator else DEFAULT_ESTIMATORS,
        seed=args.seed,
        vehicle_params=vehicle_params,
        tag="-".join(tag),
        controller=getattr(args, "controller", None) or "none",
    )
    from estimators.registry import build_estimators
    from testbed.experiment.campaign.limits import RunTimeoutError, _Expiry, _soft_time_limit
    from testbed.experiment.campaign.spec import auto_run_timeout_s

    build_estimators(config.estimators, 1.0 / config.estimator_rate_hz, config.estimator_options)  # before the folder
    limit = getattr(args, "timeout_s", None) or auto_run_timeout_s(config)
    expiry = _Expiry()
    out = FsPath(args.out)
    with _OutputFolder(out) as tmp:  # checked (and its temporary folder made) before simulating
        try:
            with _soft_time_limit(limit, expiry):
                result = simulate(config)
        except Exception:
            if expiry.fired:
                raise RunTimeoutError(f"run {config.run_id} timed out after {limit:g} s (--timeout-s)") from None
            raise
        if expiry.fired:
            raise RunTimeoutError(f"run {config.run_id} timed out after {limit:g} s (--timeout-s)")
        try:
            written = _write_outputs(result, config, tmp, mcap=bool(getattr(args, "mcap", False)))
        except OSError as exc:
            from testbed.io.files import DISK_FULL_ERRNOS

            if exc.errno in DISK_FULL_ERRNOS and not exc.filename:  # name the folder: "disk full" alone helps nobody
                raise OSError(exc.errno, f"{exc.strerror or 'disk full'} (writing into {out})", str(out)) from exc
            raise
    s = result.summary
    rolled = (
        f"rolled over at {s['rollover_time_s']:.2f} s ({s['rollover_unit']})" if s["rolled_over"] else "no rollover"
    )
    print(
        f"{config.run_id}: {s['duration_recorded_s']:.2f} s simulated, {rolled}, "
        f"max |LLT_A| {s['max_abs_llt_a_true']:.3f}, max |LLT_B| {s['max_abs_llt_b_true']:.3f}, "
        f"wall {s['timing']['wall_time_s']:.1f} s; wrote {', '.join(written)} to {out}"
    )
    strict = bool(getattr(args, "strict", False))
    for line in format_output_problems(s["estimator_output_problems"]):
        tail = "" if strict else " (--strict makes this a failure)"
        print(f"llt-testbed simulate: {'error' if strict else 'warning'}: {line}{tail}", file=sys.stderr)
    return 1 if strict and s["estimator_output_problems"] else 0


_OUTPUT_FILES = ("timeseries.csv", "summary.json", "run.mcap", "layout.json")
"""What ``simulate`` writes into ``--out``: a folder holding anything else is not replaced."""


class _OutputFolder:
    """``--out`` written all at once: entering checks the folder can be written (``ConfigError``
    naming it, before any simulation) and makes a temporary folder beside it; a clean exit renames
    the temporary folder into place (a previous run's folder is moved aside first and removed after),
    any failure removes it. A kill mid-write leaves the previous run's files whole, never a mix."""

    def __init__(self, out: FsPath) -> None:
        self.out = FsPath(os.path.abspath(out))
        self.tmp: FsPath | None = None
        self._made: list[FsPath] = []  # parent folders this run created (removed again on failure)

    def __enter__(self) -> FsPath:
        out = self.out
        if out.is_symlink():
            raise ConfigError(f"--out {str(out)!r} is a symbolic link: give the folder itself")
        if out.exists():
            if not out.is_dir():
                raise ConfigError(f"--out {str(out)!r} exists and is not a folder")
            foreign = sorted(p.name for p in out.iterdir() if p.name not in _OUTPUT_FILES)
            if foreign:
                raise ConfigError(
                    f"--out {str(out)!r} holds {foreign[0]!r}, which simulate did not write: give a new "
                    f"folder, an empty one or a previous simulate's"
                )
        missing = []
        for anc in out.parents:
            if anc.exists():
                if not anc.is_dir():
                    raise ConfigError(f"--out {str(out)!r} cannot be created: {str(anc)!r} is not a folder")
                break
            missing.append(anc)
        try:
            for d in reversed(missing):
                d.mkdir()
                self._made.append(d)
            self.tmp = temporary_name(out)
            self.tmp.mkdir()
        except OSError as exc:
            self._cleanup()
            raise ConfigError(f"--out {str(out)!r} cannot be written: {exc.strerror or exc}") from None
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._cleanup()
            return
        assert self.tmp is not None
        out, old = self.out, None
        try:
            if out.exists():
                old = temporary_name(out)
                old.mkdir()
                os.replace(out, old / "prev")  # moved aside (the same file system): one rename
            os.replace(self.tmp, out)
        except BaseException:
            if old is not None and (old / "prev").exists() and not out.exists():
                os.replace(old / "prev", out)  # put the previous run back
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
            self._cleanup()
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _cleanup(self) -> None:
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        for d in reversed(self._made):
            with contextlib.suppress(OSError):
                d.rmdir()  # only if still empty
        self._made = []


def timeseries_with_estimates(result: RunResult) -> pd.DataFrame:
    """``timeseries.csv``'s table: the 100 Hz timeseries, then per estimator ``<name>_llt_a``,
    ``<name>_llt_a_valid`` (1/0), ``<name>_llt_a_var`` and the same for ``llt_b``, on the rows of its
    10 Hz samples (matched by time, exactly: the samples are rows of the timeseries) and empty between."""
    ts = result.timeseries
    columns: dict[str, np.ndarray] = {}
    for name, est in result.estimates.items():
        rows = ts["time_s"].searchsorted(est["time_s"].to_numpy())
        if not np.array_equal(ts["time_s"].to_numpy()[np.minimum(rows, len(ts) - 1)], est["time_s"].to_numpy()):
            raise ValueError(f"estimates[{name!r}]: a sample time is not an output sample time")
        for col in (c for s in ("llt_a", "llt_b") for c in (s, f"{s}_valid", f"{s}_var")):
            values = np.full(len(ts), np.nan)
            values[rows] = est[col].to_numpy(dtype=float)
            columns[f"{name}_{col}"] = values
    return pd.concat([ts, pd.DataFrame(columns, index=ts.index)], axis=1) if columns else ts


def _write_outputs(result: RunResult, config: RunConfig, folder: FsPath, *, mcap: bool) -> list[str]:
    """Write the run's files into ``folder``; returns their names (``timeseries.csv``:
    ``timeseries_with_estimates``)."""
    timeseries_with_estimates(result).to_csv(folder / "timeseries.csv", index=False, float_format="%.10g")
    (folder / "summary.json").write_text(summary_json(result.summary) + "\n", encoding="utf-8")
    written = ["timeseries.csv", "summary.json"]
    if mcap:
        try:
            from testbed.io.mcap_log import write_run_log
        except ImportError as exc:  # the logging helper's module is optional here
            print(f"llt-testbed simulate: MCAP log skipped ({exc})", file=sys.stderr)
        else:
            from testbed.io.layout import write_layout
            from testbed.io.writer import run_layout

            with open(folder / "run.mcap", "wb") as fh:
                write_run_log(result, config.vehicle(), fh)
            write_layout(run_layout(result), folder / "layout.json")  # the log's own (its attachment)
            written += ["run.mcap", "layout.json"]
    return written
