"""The report's first screen ("at a glance"): per estimator and sensor profile, how well it tracks the
truth LLT, how early it warns of the first trailer wheel lift and how often it gives a nuisance alarm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from testbed.experiment.warning_eval import (
    HIT_WINDOW_S,
    NUISANCE_BUDGET_PER_RUN,
    best_operating_points,
)
from testbed.report.document import Block, Figure, Glance, Table, fmt
from testbed.report.figures import (
    figure_warning_tradeoff,
)
from testbed.report.parts import _manoeuvres, _profile_runs, _safe, _save
from testbed.report.tables import (
    comparison_table,
)
from testbed.report.views import (
    MANOEUVRE_TITLES,
)

GLANCE_EVENT = "trailer_wheel_lift"
"""The event the first screen's warning columns judge: the first warning sign, which every rollover follows."""


BEST_MARK = " ★"
"""Appended to the best value of a column of the first screen's table (per manoeuvre)."""


GLANCE_COLUMNS = (
    ("manoeuvre", "manoeuvre"),
    ("estimator", "estimator"),
    ("rms_llt_a", "r.m.s. LLT_A"),
    ("rms_llt_b", "r.m.s. LLT_B"),
    ("warn_signal", "warning: signal @ θ"),
    ("warned", "runs warned"),
    ("lead_median", "median lead (s)"),
    ("lead_min", "min lead (s)"),
    ("nuisance", "nuisance alarms"),
)


def glance_table(df: pd.DataFrame, warnings: pd.DataFrame, *, estimators: Sequence[str], sensors: str) -> pd.DataFrame:
    """The first screen's table of one sensor profile: per manoeuvre × estimator, the mean r.m.s. of LLT_A and
    LLT_B over the runs (every sample counted) and the warning of ``GLANCE_EVENT`` at the nuisance budget
    (``best_operating_points``; of the estimator's signals the one warning the most runs, then the longest
    median lead): runs warned / runs with the event, median and minimum lead, nuisance alarms. The best value
    of each column within a manoeuvre carries ``BEST_MARK`` (lowest r.m.s., most runs warned, longest leads,
    fewest nuisance alarms; no mark where all are equal); a cell without a value is "–", and a manoeuvre whose
    runs lift no wheel says so instead of a warning."""
    comp = comparison_table(df)
    comp = comp[comp["sensors"] == sensors] if not comp.empty else comp
    best = best_operating_points(warnings) if not warnings.empty else pd.DataFrame()
    if not best.empty:
        best = best[best["event"] == GLANCE_EVENT]
    rows: list[dict[str, Any]] = []
    for man in _manoeuvres(df[df["sensors"] == sensors]):
        for est in estimators:
            row: dict[str, Any] = {"manoeuvre": MANOEUVRE_TITLES.get(man, man), "estimator": est}
            for sig in ("llt_a", "llt_b"):
                v = comp[(comp["manoeuvre"] == man) & (comp["estimator"] == est) & (comp["signal"] == sig)]
                row[f"rms_{sig}"] = float(v["rms_mean"].iloc[0]) if len(v) else float("nan")
            if math.isnan(row["rms_llt_a"]) and math.isnan(row["rms_llt_b"]):
                continue  # the estimator did not run on this manoeuvre under this profile
            b = best[(best["manoeuvre"] == man) & (best["estimator"] == est)] if not best.empty else best
            if len(b):
                b = b.assign(_l=b["lead_s_median"].fillna(-1.0)).sort_values(["hits", "_l"], ascending=False)
                r = b.iloc[0]
                flag = "" if bool(r["budget_met"]) else " (over budget)"
                row.update(
                    warn_signal=f"{r['signal']} @ {float(r['threshold']):.2f}{flag}",
                    _hits=float(r["hits"]),
                    _events=float(r["events"]),
                    lead_median=float(r["lead_s_median"]),
                    lead_min=float(r["lead_s_min"]),
                    nuisance=float(r["nuisance_alarms"]),
                )
            rows.append(row)
    t = pd.DataFrame(rows)
    if t.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c, _ in GLANCE_COLUMNS})
    for c in ("_hits", "_events", "lead_median", "lead_min", "nuisance", "warn_signal"):
        if c not in t.columns:
            t[c] = np.nan if c != "warn_signal" else "–"
    t["warn_signal"] = t["warn_signal"].fillna("no warning evaluated")
    no_lift = t["_events"].astype(float) == 0
    t.loc[no_lift, "warn_signal"] = "no wheel lift in these runs"
    t.loc[no_lift, ["_hits", "lead_median", "lead_min"]] = np.nan
    t["warned"] = [
        f"{int(h)} / {int(e)}" if np.isfinite(h) and np.isfinite(e) else "–" for h, e in zip(t["_hits"], t["_events"])
    ]
    out = t.copy()
    for c in ("rms_llt_a", "rms_llt_b", "lead_median", "lead_min"):
        out[c] = [fmt(v, 2 if c.startswith("lead") else 3) for v in t[c]]
    out["nuisance"] = [fmt(int(v)) if np.isfinite(v) else "–" for v in t["nuisance"].astype(float)]
    rules = {
        "rms_llt_a": "min",
        "rms_llt_b": "min",
        "_hits": "max",
        "lead_median": "max",
        "lead_min": "max",
        "nuisance": "min",
    }
    for _man, g in t.groupby("manoeuvre", sort=False):
        for col, how in rules.items():
            vals = g[col].astype(float)
            if vals.notna().sum() < 2 or vals.nunique(dropna=True) < 2:
                continue  # nothing to choose between: no mark
            target = vals.min() if how == "min" else vals.max()
            shown = "warned" if col == "_hits" else col
            for i in g.index[np.isclose(vals, target, rtol=0, atol=1e-12)]:
                out.loc[i, shown] = f"{out.loc[i, shown]}{BEST_MARK}"
    return out[[c for c, _ in GLANCE_COLUMNS]]


def _glance_section(
    df: pd.DataFrame,
    *,
    warnings: Mapping[str, pd.DataFrame],
    estimators: Sequence[str],
    profiles: Sequence[str],
    figdir: Path,
) -> list[Block]:
    """The first screen ("At a glance"): per sensor profile, every estimator's r.m.s. and its warning at the nuisance
    budget in one table, and beside it the lead-versus-nuisance trade-off of the manoeuvre with the most
    trailer-wheel lifts. ``warnings``: each profile's ``evaluate_warnings`` table (none without time courses)."""
    lines: list[Block] = [
        "## At a glance\n",
        f"Per sensor profile: mean r.m.s. error over the runs (every sample counted), and the warning of the "
        f"first trailer wheel lift at the nuisance budget of {NUISANCE_BUDGET_PER_RUN:g} nuisance alarms per run "
        f"(an alarm on within {HIT_WINDOW_S:g} s before the lift warns of it); {BEST_MARK.strip()}: the best in "
        f"its column for that manoeuvre. Details in the sections below.\n",
    ]
    for prof in profiles:
        warn = warnings.get(prof, pd.DataFrame())
        table = glance_table(df, warn, estimators=estimators, sensors=prof)
        figure = None
        if not warn.empty:
            # the manoeuvre with the most trailer-wheel lifts (the first in the paper's order on a tie): the one
            # whose trade-off says the most, the lane change in the paper campaign
            have = [m for m in _manoeuvres(df) if m in set(warn["manoeuvre"])]
            lifts = warn[(warn["event"] == GLANCE_EVENT)].groupby("manoeuvre")["events"].max()
            man = max(have, key=lambda m: (float(lifts.get(m, 0.0)), -have.index(m)))
            sub = warn[warn["manoeuvre"] == man]
            ests = [e for e in estimators if e in set(sub["estimator"])]
            name = _safe(f"glance_tradeoff_{prof}.png")
            _save(figure_warning_tradeoff(sub, man, ests, sensors=prof, events=(GLANCE_EVENT,)), figdir / name)
            figure = Figure(
                name,
                f"Lead against nuisance alarms over θ, trailer wheel lift, {MANOEUVRE_TITLES.get(man, man)}, "
                f"{prof} sensors",
            )
        n = len(_profile_runs(df, prof))
        note = f"{n} run{'s' if n != 1 else ''}; runs warned: of the runs whose trailer wheels lift." + (
            "" if warnings else " No time courses: the warning is not evaluated."
        )
        lines.append(Glance(f"`{prof}` sensors", Table(table, GLANCE_COLUMNS), figure, note))
    lines.append("")
    return lines
