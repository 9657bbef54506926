"""The warning's targets table of ``predictive_llt``'s warning (lifts and two-wheeling warned >= 1 s ahead, lead,
nuisance alarms), per sensor profile and manoeuvre, at one θ.

    python3 -m testbed.experiment.warning_targets reports/paper [--threshold 0.99]

The estimator (its defaults, as fitted on the tuning campaign) is run on every log's recorded sensor input
(``/estimator_input``, as ``llt-testbed replay`` does; no simulation), and its ``llt_b_pred`` is scored with
the warning evaluation's own rules (``testbed.experiment.warning_eval``: an alarm warns of an event only if it
is on within ``HIT_WINDOW_S`` before it; clearly safe = true max |LLT_B| < ``SAFE_LEVEL``). Per (profile,
manoeuvre): runs; trailer-wheel lifts and how many were warned ≥ 1 s ahead; the minimum and median lead;
two-wheeling starts (every one) warned ≥ 1 s; rollovers warned and their minimum lead; nuisance alarms in the
clearly safe runs; the runs without a lift that raised any alarm; and LLT_B's r.m.s. over every sample (an
invalid sample at the last valid output, 0 before the first), mean over the runs. Nothing here is fitted.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estimators.base import sensor_sample
from estimators.predictive_llt import ALARM_THRESHOLD, PredictiveLLT, PredictiveTuning
from testbed.experiment.tuning import TuningRun, load_runs
from testbed.experiment.warning_eval import (
    HIT_WINDOW_S,
    SAFE_LEVEL,
    _score_events,
    alarm_episodes,
    event_occurrences,
)

__all__ = ["LEAD_TARGET_S", "warned_ahead", "run_outputs", "per_run", "targets_table", "tuning_with", "main"]

LEAD_TARGET_S = 1.0  # the warning's target: warned >= 1.0 s before the lift / the two-wheeling


def warned_ahead(leads: Sequence[float]) -> int:
    """How many of the warned events' ``leads`` (s) meet the target, ≥ ``LEAD_TARGET_S`` (to 1e-9 s)."""
    return sum(x >= LEAD_TARGET_S - 1e-9 for x in leads)


def run_outputs(run: TuningRun, pt: PredictiveTuning | None = None) -> dict[str, np.ndarray]:
    """``predictive_llt`` stepped over the run's sensor samples: its llt_b_pred, validity, and LLT_B."""
    est = PredictiveLLT(dt_s=0.1, predictive=pt)
    n = len(run.samples)
    pred, valid, llt_b = np.full(n, np.nan), np.zeros(n, bool), np.full(n, np.nan)
    for i, rec in enumerate(run.samples.to_dict("records")):
        e = est.step(sensor_sample(rec))  # type: ignore[arg-type]
        pred[i], valid[i] = e.llt_b_pred, e.llt_b_pred_valid
        if e.llt_b_valid:
            llt_b[i] = e.llt_b
    return {"pred": pred, "valid": valid, "llt_b": llt_b}


def per_run(
    runs: Sequence[TuningRun], summaries: dict, theta: float, pt: PredictiveTuning | None = None
) -> pd.DataFrame:
    """One row per run: its events, the leads of the warned ones, the nuisance alarms, the every-sample r.m.s."""
    rows = []
    for run in runs:
        out = run_outputs(run, pt)
        s = summaries.get(run.run_id) or {}
        t = run.samples["time_s"].to_numpy(float)
        truth = run.samples["llt_b_true"].to_numpy(float)
        peak = s.get("max_abs_llt_b_true", float(np.nanmax(np.abs(truth))))
        episodes = alarm_episodes(t, out["pred"], theta, out["valid"])
        occ = event_occurrences(s)
        seed = run.config.seed if run.config is not None else -1  # -1: a run without its configuration
        row = {"run_id": run.run_id, "sensors": run.sensors, "manoeuvre": run.manoeuvre, "seed": seed, "peak": peak}
        row["safe"] = peak < SAFE_LEVEL
        row["alarms"] = len(episodes)
        for ev in ("trailer_wheel_lift", "two_wheeling_start", "rollover"):
            o = occ.get(ev, [])
            o = o if ev == "two_wheeling_start" else o[:1]
            leads, _misses, nuisance = _score_events(episodes, o, HIT_WINDOW_S)
            row[f"{ev}_n"], row[f"{ev}_leads"], row[f"{ev}_nuisance"] = len(o), list(leads), nuisance
        held = pd.Series(out["llt_b"]).ffill().fillna(0.0).to_numpy()
        row["llt_b_rms"] = float(np.sqrt(np.mean((held - truth) ** 2)))
        rows.append(row)
    return pd.DataFrame(rows)


def targets_table(df: pd.DataFrame, by: Sequence[str] = ("sensors", "manoeuvre")) -> pd.DataFrame:
    """Per (sensors, manoeuvre), or per ``by`` (which must start with those two, e.g. with ``"seed"`` after them:
    the figures of each sensor seed on its own): the targets' figures (module docstring)."""
    rows = []
    for key, g in df.groupby(list(by), sort=True):
        sens, man = key[0], key[1]
        leads = [x for ls in g["trailer_wheel_lift_leads"] for x in ls]
        tw = [x for ls in g["two_wheeling_start_leads"] for x in ls]
        ro = [x for ls in g["rollover_leads"] for x in ls]
        without = g[g["trailer_wheel_lift_n"] == 0]
        rows.append(
            {
                "sensors": sens,
                "manoeuvre": man,
                **{k: v for k, v in zip(by[2:], key[2:])},
                "runs": len(g),
                "lifts": int(g["trailer_wheel_lift_n"].sum()),
                "lifts_warned_1s": warned_ahead(leads),
                "lead_min_s": min(leads) if leads else math.nan,
                "lead_median_s": float(np.median(leads)) if leads else math.nan,
                "two_wheeling": int(g["two_wheeling_start_n"].sum()),
                "two_wheeling_warned_1s": warned_ahead(tw),
                "rollovers": int(g["rollover_n"].sum()),
                "rollovers_warned": len(ro),
                "rollover_lead_min_s": min(ro) if ro else math.nan,
                "safe_runs": int(g["safe"].sum()),
                "nuisance_alarms_safe": int(g[g["safe"]]["trailer_wheel_lift_nuisance"].sum()),
                "runs_without_lift": len(without),
                "runs_without_lift_alarmed": int((without["alarms"] > 0).sum()),
                "llt_b_rms_mean": float(g["llt_b_rms"].mean()),
            }
        )
    return pd.DataFrame(rows)


def tuning_with(settings: Sequence[str]) -> PredictiveTuning:
    """``PredictiveTuning`` with ``NAME=VALUE`` settings (numbers) over its defaults; a setting that names no
    field or whose value is not a number stops with one line naming it."""
    default = PredictiveTuning()
    names = {f.name for f in dataclasses.fields(default) if isinstance(getattr(default, f.name), float)}
    values: dict[str, Any] = {}
    for item in settings:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in names:
            raise SystemExit(f"error: --set {item!r}: expected NAME=VALUE, NAME a number field of PredictiveTuning")
        try:
            values[name] = float(text)
        except ValueError:
            raise SystemExit(f"error: --set {item!r}: {text!r} is not a number") from None
    try:
        return dataclasses.replace(default, **values)
    except (ValueError, TypeError) as exc:
        raise SystemExit(f"error: --set: {exc}") from None


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python3 -m testbed.experiment.warning_targets", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("folder", help="a campaign folder (runs/*.mcap and runs/*.json)")
    ap.add_argument("--threshold", type=float, default=ALARM_THRESHOLD, help=f"θ (default {ALARM_THRESHOLD})")
    ap.add_argument("--out", help="write the per-run rows to this CSV")
    ap.add_argument(
        "--by-seed",
        action="store_true",
        help="one row per sensor seed as well (a campaign of several seeds: how much of a figure is one draw)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a PredictiveTuning value other than the default (repeatable), e.g. --set horizon_s=2.0: the "
        "figures of a variant the docs report (the fourth round's stage-4 winner: --set gain_prior_weight=1 "
        "--set horizon_s=2.0 --threshold 0.86)",
    )
    args = ap.parse_args(argv)
    from testbed.experiment.campaign.store import load_summaries

    pt = tuning_with(args.set)
    runs = load_runs(args.folder)
    summaries = load_summaries(args.folder, [r.run_id for r in runs])
    df = per_run(runs, summaries, args.threshold, pt)
    if args.out:
        df.to_csv(args.out, index=False)
    variant = f" ({', '.join(args.set)})" if args.set else ""
    print(f"{Path(args.folder).name}: predictive_llt{variant}, llt_b_pred at θ = {args.threshold}")
    by = ("sensors", "manoeuvre", "seed") if args.by_seed else ("sensors", "manoeuvre")
    print(targets_table(df, by).to_string(index=False))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
