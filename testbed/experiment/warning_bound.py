"""The warning's ceiling on a campaign: what a *perfect predictor* would score on its runs, on the warning
evaluation's own rules, alone and with the one error no estimator on the trailer's accelerometer can remove.

    python3 -m testbed.experiment.warning_bound reports/paper [--preview 2.0] [--budget 5]

**The oracle.** At sample t it knows the true LLT_B over the next ``preview`` seconds and alarms when
|LLT_B + e| reaches θ anywhere in [t, t + preview]: no predictor that looks ``preview`` ahead can alarm
earlier for a true excursion, and none can alarm less in a run whose truth never reaches θ. Its alarms are
scored exactly as ``testbed.experiment.warning_targets`` scores ``predictive_llt``'s (the events of the
run's summary, ``HIT_WINDOW_S``, clearly safe = true max |LLT_B| < ``SAFE_LEVEL``).

**The offset e.** The trailer's lateral accelerometer reads g sin φ_0 + b on a straight: a static roll (a
lateral load offset, a real load transfer) and the sensor's bias b give the same reading, within a trip and
with any number of further trailer sensors of the sample schema, so an estimator that reads a static offset
reads k b of LLT_B that is not there. e = k b with b drawn from the run's sensor profile
(``SENSOR_PROFILES[...].accel_bias_sigma_mps2``: 0 for ``ideal``, 0.05 m/s² for ``realistic``), ``draws``
times per run (seeded), and k = ``adaptive_llt``'s static coefficient (1.202 LLT_B per m/s²; the truth's
own static LLT_B per static a_y on the paper grid's offset loads is 0.98-1.13, larger for lighter trailers).
Every figure with e is the mean over the draws: an expected count. ``--bias actual`` takes instead each run's own
draw, which its configuration reproduces (``RunConfig.sensor_model``, the simulator's own construction): the
ceiling of exactly these runs. Everything else of a realistic profile
(noise, latency, the gyro bias, the unknown load) is left out: the ceiling is optimistic.

**A gain error** (``--gain-sigma``): the oracle may also read g × LLT_B, g = 1 + σ_g N(0, 1) drawn per run, the
error of an estimate whose gain depends on the load (``adaptive_llt``'s LLT_B runs 0.90-1.14 of the truth with
the c.g. height): how well the estimate's gain must be known for the targets.

Per (profile, manoeuvre, θ): the lifts warned ≥ 1 s ahead, the two-wheeling starts warned ≥ 1 s ahead, the
runs without a lift that raise any alarm and the nuisance alarms in the clearly safe runs (the columns of
``warning_targets``). ``ceiling`` picks, per (profile, manoeuvre), the θ that warns the most lifts ≥ 1 s
ahead with at most ``budget`` runs without a lift alarming. Reads the truth of ``runs/<id>.llt.csv`` and the
summaries; nothing here is an estimator and nothing is fitted.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estimators.adaptive_llt import LLT_B_FEATURES, AdaptiveTuning
from testbed.experiment.warning_eval import (
    HIT_WINDOW_S,
    SAFE_LEVEL,
    _score_events,
    alarm_episodes,
    controlled_runs,
    event_occurrences,
)
from testbed.experiment.warning_targets import warned_ahead

__all__ = [
    "campaign_ceiling",
    "COLUMNS",
    "STATIC_LLT_PER_MPS2",
    "THETAS",
    "TruthRun",
    "truth_run",
    "truth_runs",
    "oracle_level",
    "score_oracle",
    "sweep",
    "ceiling",
    "main",
]

STATIC_LLT_PER_MPS2 = AdaptiveTuning().llt_b_coef[LLT_B_FEATURES.index("static")]
"""k: the LLT_B read per m/s² of static lateral specific force (``adaptive_llt``'s fitted static term)."""

BIAS_MODES = ("drawn", "actual")

THETAS = tuple(round(0.80 + 0.01 * i, 2) for i in range(21))
"""θ of the sweep: 0.80 ... 1.00 (below 0.8 every run without a lift that is not clearly safe alarms)."""

COLUMNS = (
    "runs",
    "lifts",
    "lifts_warned_1s",
    "two_wheeling",
    "two_wheeling_warned_1s",
    "runs_without_lift",
    "runs_without_lift_alarmed",
    "safe_runs",
    "nuisance_alarms_safe",
)


@dataclass(frozen=True)
class TruthRun:
    """What the ceiling needs of a run: its truth and its trailer accelerometer's lateral bias (σ of the profile it
    is drawn from, and the run's own draw: nan where unknown)."""

    run_id: str
    sensors: str
    manoeuvre: str
    time_s: np.ndarray
    llt_b_true: np.ndarray
    bias_sigma_mps2: float
    bias_mps2: float = math.nan


def truth_run(run_id: str, summary: Mapping[str, Any], tc: pd.DataFrame) -> TruthRun:
    """A ``TruthRun`` from a run's summary (its ``config``) and time course. The profile's σ and the run's own bias
    come from its configuration (``sensor_params`` included); a configuration that does not load raises
    ``ValueError`` naming the run (one line)."""
    from testbed.errors import ConfigError
    from testbed.records.config import RunConfig

    cfg = summary.get("config") or {}
    try:
        config = RunConfig.from_dict(cfg)
        profile = config.sensor_profile()
        bias = float(config.sensor_model().accel_bias_mps2[1])
    except (ConfigError, TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"run {run_id}: its configuration does not load: {exc}".splitlines()[0]) from None
    return TruthRun(
        run_id,
        config.sensors,
        config.manoeuvre,
        tc["time_s"].to_numpy(float),
        tc["llt_b_true"].to_numpy(float),
        profile.accel_bias_sigma_mps2,
        bias,
    )


def oracle_level(truth: np.ndarray, offset: float, preview_n: int) -> np.ndarray:
    """max |LLT_B + offset| over the samples [i, i + preview_n] of each sample i (beyond the log's end and at
    a non-finite truth: 0, which raises no alarm)."""
    a = np.abs(np.asarray(truth, dtype=float) + offset)
    a = np.where(np.isfinite(a), a, 0.0)
    if preview_n <= 0 or a.size == 0:
        return a
    padded = np.concatenate([a, np.zeros(preview_n)])
    return np.lib.stride_tricks.sliding_window_view(padded, preview_n + 1).max(axis=1)


def score_oracle(
    time_s: np.ndarray,
    truth: np.ndarray,
    summary: Mapping[str, Any] | None,
    offsets: Sequence[float],
    preview_s: float,
    thetas: Sequence[float] = THETAS,
    gains: Sequence[float] | None = None,
) -> np.ndarray:
    """One run, mean over ``offsets`` (and the ``gains`` beside them: the oracle reads gain × LLT_B + offset; 1 if
    not given): per θ the ``COLUMNS`` (a run's lifts count its first lift, as ``warning_targets`` does; its
    two-wheeling starts count every one)."""
    t = np.asarray(time_s, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.1
    n = int(round(preview_s / dt))
    occ = event_occurrences(summary)
    lift, tw = occ.get("trailer_wheel_lift", [])[:1], occ.get("two_wheeling_start", [])
    peak = (summary or {}).get("max_abs_llt_b_true")
    if peak is None:  # an old summary: the time course's own peak (no finite truth: not clearly safe)
        finite = np.abs(np.asarray(truth, dtype=float))
        finite = finite[np.isfinite(finite)]
        peak = float(finite.max()) if finite.size else math.nan
    safe = bool(float(peak) < SAFE_LEVEL)
    out = np.zeros((len(thetas), len(COLUMNS)))
    gs = [1.0] * len(offsets) if gains is None else list(gains)
    if len(gs) != len(offsets):
        raise ValueError(f"{len(gs)} gains for {len(offsets)} offsets")
    truth = np.asarray(truth, dtype=float)
    for e, g in zip(offsets, gs):
        level = oracle_level(truth if g == 1.0 else g * truth, e, n)
        for i, th in enumerate(thetas):
            episodes = alarm_episodes(t, level, th)
            leads, _m, nuisance = _score_events(episodes, lift, HIT_WINDOW_S)
            tw_leads, _m2, _n2 = _score_events(episodes, tw, HIT_WINDOW_S)
            out[i] += (
                1.0,
                len(lift),
                warned_ahead(leads),
                len(tw),
                warned_ahead(tw_leads),
                float(not lift),
                float(not lift and bool(episodes)),
                float(safe),
                nuisance if safe else 0.0,
            )
    return out / max(len(offsets), 1)


def sweep(
    runs: Sequence[TruthRun],
    summaries: Mapping[str, Mapping[str, Any]],
    *,
    bias: str = "drawn",
    preview_s: float = 2.0,
    draws: int = 200,
    seed: int = 0,
    k: float = STATIC_LLT_PER_MPS2,
    thetas: Sequence[float] = THETAS,
    gain_sigma: float = 0.0,
) -> pd.DataFrame:
    """The oracle's figures per (sensors, manoeuvre, θ) over ``runs``. ``bias="drawn"``: expected over ``draws``
    seeded draws per run from its profile's σ (none where σ is 0); ``"actual"``: the run's own bias.
    ``gain_sigma`` > 0: the oracle also reads a run-long gain g = 1 + ``gain_sigma`` N(0, 1) on LLT_B, ``draws``
    draws per run (an estimate whose gain depends on the load, as ``adaptive_llt``'s on the c.g. height), from a
    generator of its own, so the bias draws stay those without it."""
    if bias not in BIAS_MODES:
        raise SystemExit(f"error: bias {bias!r}: expected one of {', '.join(BIAS_MODES)}")
    if not (math.isfinite(gain_sigma) and gain_sigma >= 0):
        raise SystemExit(f"error: gain sigma {gain_sigma!r}: must be a number >= 0")
    rng = np.random.default_rng(seed)
    rng_gain = np.random.default_rng([seed, 1])
    acc: dict[tuple[str, str], np.ndarray] = {}
    for run in sorted(runs, key=lambda r: r.run_id):
        if bias == "actual":
            if not math.isfinite(run.bias_mps2):
                raise SystemExit(f"error: run {run.run_id}: its own accelerometer bias is not known")
            offsets = [k * run.bias_mps2]
        else:
            sigma = run.bias_sigma_mps2
            offsets = [0.0] if sigma == 0 else list(k * sigma * rng.standard_normal(draws))
        gains = None
        if gain_sigma > 0:
            gains = list(1.0 + gain_sigma * rng_gain.standard_normal(draws))
            offsets = offsets * draws if len(offsets) == 1 else offsets
        s = score_oracle(run.time_s, run.llt_b_true, summaries.get(run.run_id), offsets, preview_s, thetas, gains)
        key = (run.sensors, run.manoeuvre)
        acc[key] = acc.get(key, 0.0) + s
    rows = []
    for (sensors, man), s in sorted(acc.items(), key=lambda kv: (kv[0][0] != "ideal", kv[0])):
        for th, vals in zip(thetas, s):
            rows.append({"sensors": sensors, "manoeuvre": man, "threshold": th, **dict(zip(COLUMNS, vals))})
    return pd.DataFrame(rows, columns=["sensors", "manoeuvre", "threshold", *COLUMNS])


def ceiling(table: pd.DataFrame, budget: float, *, per_run: bool = False) -> pd.DataFrame:
    """Per (sensors, manoeuvre): the θ with the most lifts warned ≥ 1 s ahead among those with at most ``budget``
    runs without a lift alarming (``per_run``: ``budget`` per run of the manoeuvre; ties: the higher θ);
    ``at_sweep_edge`` if it is the sweep's lowest θ (its highest, 1, is the largest |LLT_B| there is); if none
    meets the budget, ``budget_met`` false and the θ with the fewest such runs."""
    rows = []
    for (sensors, man), g in table.groupby(["sensors", "manoeuvre"], sort=False):
        allowed = budget * float(g["runs"].iloc[0]) if per_run else budget
        ok = g[g["runs_without_lift_alarmed"] <= allowed + 1e-9]
        met = not ok.empty
        pick = (
            ok.sort_values(["lifts_warned_1s", "threshold"], ascending=False).iloc[0]
            if met
            else g.sort_values(["runs_without_lift_alarmed", "threshold"], ascending=[True, False]).iloc[0]
        )
        lifts = float(pick["lifts"])
        rows.append(
            {
                "sensors": sensors,
                "manoeuvre": man,
                "threshold": float(pick["threshold"]),
                "budget_met": met,
                "runs": float(pick["runs"]),
                "lifts": lifts,
                "lifts_warned_1s": float(pick["lifts_warned_1s"]),
                "lifts_warned_fraction": float(pick["lifts_warned_1s"]) / lifts if lifts else math.nan,
                "two_wheeling": float(pick["two_wheeling"]),
                "two_wheeling_warned_1s": float(pick["two_wheeling_warned_1s"]),
                "runs_without_lift_alarmed": float(pick["runs_without_lift_alarmed"]),
                "runs_without_lift": float(pick["runs_without_lift"]),
                "at_sweep_edge": float(pick["threshold"]) == float(g["threshold"].min()),
            }
        )
    return pd.DataFrame(rows)


def truth_runs(
    summaries: Mapping[str, Mapping[str, Any]] | None,
    timecourse: Callable[[str], pd.DataFrame | None],
    *,
    strict: bool,
) -> list[TruthRun]:
    """A ``TruthRun`` of every open-loop run of ``summaries`` whose ``timecourse(run id)`` has the truth (a
    controller acts on the warning, so a closed-loop run's events are not the vehicle's own). A configuration that
    does not load raises its ``ValueError`` with ``strict``, else leaves the run out."""
    sums = dict(summaries or {})
    controlled = set(controlled_runs(sums))
    runs = []
    for rid, s in sums.items():
        tc = None if rid in controlled else timecourse(rid)
        if tc is None or not {"time_s", "llt_b_true"} <= set(tc.columns):
            continue
        try:
            runs.append(truth_run(rid, s, tc))
        except ValueError:
            if strict:
                raise
    return runs


def campaign_ceiling(
    timecourses: Mapping[str, pd.DataFrame],
    summaries: Mapping[str, Mapping[str, Any]] | None,
    *,
    budget_per_run: float,
    preview_s: float = 2.0,
) -> pd.DataFrame:
    """The ceiling of a campaign's open-loop runs with each run's own bias (``ceiling`` at ``budget_per_run`` runs
    alarming per run of the manoeuvre), for the report: a run without a summary, a time course with the truth or
    a configuration that loads is left out. Empty if none is left."""
    runs = truth_runs(summaries, timecourses.get, strict=False)
    if not runs:
        return pd.DataFrame()
    return ceiling(sweep(runs, dict(summaries or {}), bias="actual", preview_s=preview_s), budget_per_run, per_run=True)


def _read_truth(path: Path) -> pd.DataFrame | None:
    """``time_s`` and ``llt_b_true`` of a run's time course (None without the file); a damaged one stops with one
    line naming it."""
    if not path.is_file():
        return None
    try:
        return pd.read_csv(path)[["time_s", "llt_b_true"]].astype(float)
    except KeyError:
        raise SystemExit(f"error: {path}: no time_s / llt_b_true columns") from None
    except (ValueError, OSError, pd.errors.ParserError) as exc:
        raise SystemExit(f"error: {path}: not a readable time course ({type(exc).__name__})") from None


def _campaign_runs(folder: str) -> tuple[list[TruthRun], dict[str, dict[str, Any]]]:
    from testbed.experiment.campaign.store import load_summaries

    ids = sorted(p.name[: -len(".json")] for p in Path(folder, "runs").glob("*.json"))
    if not ids:
        raise SystemExit(f"error: no run results (runs/*.json) in {folder}")
    summaries = load_summaries(folder, ids)
    try:
        runs = truth_runs(summaries, lambda rid: _read_truth(Path(folder, "runs", f"{rid}.llt.csv")), strict=True)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    if not runs:
        raise SystemExit(f"error: no run in {folder} has a time course with the truth (runs/<id>.llt.csv)")
    return runs, summaries


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python3 -m testbed.experiment.warning_bound", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("folder", help="a campaign folder (runs/*.json and runs/*.llt.csv)")
    ap.add_argument("--preview", type=float, default=2.0, help="the oracle's look-ahead, s (default 2.0)")
    ap.add_argument("--budget", type=float, default=5.0, help="runs without a lift allowed to alarm (default 5)")
    ap.add_argument("--draws", type=int, default=200, help="bias draws per run (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the bias draws (default 0)")
    ap.add_argument(
        "--k", type=float, default=STATIC_LLT_PER_MPS2, help=f"LLT_B per m/s² of bias (default {STATIC_LLT_PER_MPS2})"
    )
    ap.add_argument(
        "--bias",
        choices=BIAS_MODES,
        default="drawn",
        help="drawn: expected over draws from each run's profile (default); actual: each run's own bias",
    )
    ap.add_argument(
        "--gain-sigma",
        type=float,
        default=0.0,
        help="s.d. of a run-long gain error on LLT_B, drawn --draws times per run (default 0: none)",
    )
    ap.add_argument("--out", help="write the whole sweep to this CSV")
    args = ap.parse_args(argv)
    if not (math.isfinite(args.preview) and 0 <= args.preview <= HIT_WINDOW_S):
        raise SystemExit(f"error: --preview {args.preview}: must be within 0 ... {HIT_WINDOW_S} s (the hit window)")
    if args.draws < 1:
        raise SystemExit(f"error: --draws {args.draws}: must be at least 1")
    if not Path(args.folder).is_dir():
        raise SystemExit(f"error: {args.folder}: no such campaign folder")
    runs, summaries = _campaign_runs(args.folder)
    table = sweep(
        runs,
        summaries,
        bias=args.bias,
        preview_s=args.preview,
        draws=args.draws,
        seed=args.seed,
        k=args.k,
        gain_sigma=args.gain_sigma,
    )
    if args.out:
        table.to_csv(args.out, index=False)
    how = f"expected over {args.draws} draws per run" if args.bias == "drawn" else "each run's own bias"
    if args.gain_sigma > 0:
        how += f"; a gain error of s.d. {args.gain_sigma:g}, {args.draws} draws per run"
    print(
        f"{Path(args.folder).name}: a perfect {args.preview:g} s predictor, plus k b of the trailer accelerometer's "
        f"bias (k = {args.k:g}; {how})"
    )
    print(ceiling(table, args.budget).to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
