"""Rollover-warning evaluation: a threshold sweep of each estimator's LLT over a set of runs, read as an
engineer reads a warning: per manoeuvre, an alarm counted for an event only if it is on shortly
before it, every other alarm a nuisance.

Pure pandas / numpy (no simulator). Input per run: its time course (``runs/<run_id>.llt.csv``, the
table of ``testbed.experiment.campaign.timecourse_frame``: ``time_s``, ``llt_a_true``, ``llt_b_true`` and per
estimator ``<est>.<signal>``, ``<est>.<signal>_var``, ``<est>.<signal>_valid``) and its summary (the
``summary`` of ``runs/<run_id>.json``, ``testbed.experiment.campaign.load_summaries``).

**Alarms.** At threshold θ the alarm is *on* at every **valid** sample with |estimate| ≥ θ (samples whose
``<signal>_valid`` is 0 never raise it; a CSV without the validity column counts every finite sample as
valid). An *alarm* is one maximal stretch of consecutive samples with the alarm on (``alarm_episodes``); its
onset is its first sample. θ runs over ``THRESHOLDS`` = 0.20, 0.21, ..., 0.99: low enough that the best
operating point at the nuisance budget sits inside the sweep, and ``best_operating_points`` flags one that
does not (``at_sweep_edge``).

**Per manoeuvre, never pooled.** Every row belongs to one manoeuvre (column ``manoeuvre``: from
``manoeuvres=``, else the run summary's ``config.manoeuvre``, else ``""``); a lane change's leads and
nuisance alarms are never mixed with a spiral's.

Views (column ``event``):

``llt_threshold``       detection of "true |LLT| ≥ θ" (the same signal's truth). Per run: **hit** if the
                        truth crosses θ and the estimate crosses θ (at any time); **miss** if the truth
                        crosses and the estimate never does; **false alarm** if the estimate crosses in a
                        run whose truth never crosses. Lead (s) = t(truth crosses) − t(estimate crosses):
                        positive = the estimate was early. ``nuisance_alarms`` here are the false alarms.
``trailer_wheel_lift``, ``two_wheeling_start``, ``rollover``
                        prediction of the run's physical events as the summary records them: the first
                        of each, but every ``two_wheeling_start`` (a run can two-wheel more than once;
                        ``event_occurrences``, ``REPEATABLE_EVENTS``; for summaries without
                        ``events``, ``wheel_lift_time_s["trailer"]`` and ``rollover_time_s``). An event
                        occurrence at t_E is **warned** (a hit) if an alarm is on at some sample in
                        [t_E − ``HIT_WINDOW_S``, t_E], 3 s; its lead = t_E − the onset of the earliest such
                        alarm. Otherwise it is a **miss** (an alarm that ended more than 3 s before the
                        event, or one that starts after it, does not warn of it). An alarm that warns of
                        no occurrence and does not start after one (a late alarm is already counted as a
                        miss) is a **nuisance alarm**: ``nuisance_alarms`` counts them over the runs,
                        ``nuisance_alarms_safe`` those in the clearly safe runs. ``false_alarms`` counts the
                        runs without the event that raised any alarm, ``false_alarms_safe`` those among the
                        clearly safe runs.

Clearly safe: true max |LLT_B| < 0.8 (``SAFE_LEVEL``; the summary's ``max_abs_llt_b_true``, at the full
output rate, else the time course).

``runs``: the runs of the manoeuvre evaluated for that row: those whose time course has a finite value of
the estimator's signal (an estimator that does not estimate a signal gets no rows for it), and for the
event views only those with a summary (without one the event times are unknown; with no summary at all the
event views have no rows). ``events``: the event occurrences in those runs (hits + misses).
``lead_s_median`` / ``lead_s_min``: over the hits; NaN without hits.

**Open-loop runs only.** A run whose configuration drives a controller (its summary's ``config.controller``
is not ``"none"``) is left out of every view: the controller acts on the warning, so its events are no longer
the vehicle's own (a rollover it prevented would score the alarm that prevented it as a nuisance alarm).
``testbed.experiment.closed_loop_eval`` scores those runs against their open-loop twins; ``controlled_runs``
names them.

Sensor profiles: the functions here evaluate the runs they are given. ``campaign_warnings`` (what the
campaign writes to ``DIR/warnings.csv``) evaluates each sensor profile on its own, with a leading
``sensors`` column.

``best_operating_points``: per (sensors ×) manoeuvre × estimator × signal × event, the operating point at
the nuisance budget ``NUISANCE_BUDGET_PER_RUN`` (0.1: at most one nuisance alarm per ten runs of the
manoeuvre): among the θ within the budget, the most hits, then the longest median lead, then the higher
θ. ``budget_met`` is False where no θ of the sweep keeps within it (then the θ with the fewest nuisance
alarms, ties to the higher θ), and ``at_sweep_edge`` flags a point at the sweep's lowest or highest θ, where
the sweep may not have reached the optimum.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from testbed.experiment.alarms import THRESHOLDS as THRESHOLDS
from testbed.experiment.alarms import _episodes, _finite, _on
from testbed.experiment.alarms import alarm_episodes as alarm_episodes
from testbed.experiment.alarms import event_occurrences as event_occurrences
from testbed.experiment.alarms import event_times as event_times
from testbed.experiment.alarms import first_crossings as first_crossings
from testbed.records.config import OPEN_LOOP

__all__ = [
    "THRESHOLDS",
    "EVENTS",
    "PREDICTED_EVENTS",
    "SAFE_LEVEL",
    "HIT_WINDOW_S",
    "NUISANCE_BUDGET_PER_RUN",
    "WARNING_COLUMNS",
    "BEST_COLUMNS",
    "event_times",
    "event_occurrences",
    "first_crossings",
    "alarm_episodes",
    "timecourse_estimators",
    "controlled_runs",
    "evaluate_warnings",
    "primary_runs",
    "campaign_warnings",
    "best_operating_points",
    "warnings_at",
]

SIGNALS: tuple[str, ...] = ("llt_a", "llt_b", "llt_b_pred")
"""Warned-on signals; ``llt_b_pred`` (a predicting estimator's LLT_B ahead) is judged against LLT_B's truth."""
TRUTH_OF: dict[str, str] = {"llt_a": "llt_a", "llt_b": "llt_b", "llt_b_pred": "llt_b"}
EVENTS: tuple[str, ...] = ("llt_threshold", "trailer_wheel_lift", "two_wheeling_start", "rollover")
PREDICTED_EVENTS: tuple[str, ...] = EVENTS[1:]
SAFE_LEVEL = 0.8  # a run whose true max |LLT_B| stays below this is "clearly safe"
HIT_WINDOW_S = 3.0
"""An alarm warns of an event only if it is on within this many seconds before it (module docstring). 3 s:
longer than the 1 s of lead a useful warning needs (Bouton et al. 2007) and than a lane change's 1.2-1.5 s
from steering to trailer lift, shorter than the 4-5 s between the two lane changes of the course, so an
alarm in the first lane change never counts for a lift in the second."""
REPEATABLE_EVENTS: tuple[str, ...] = ("two_wheeling_start",)
"""Events scored at every occurrence (a run can two-wheel, land and two-wheel again); the others at their
first (the first trailer wheel lift, the rollover)."""
NUISANCE_BUDGET_PER_RUN = 0.1
"""The nuisance budget of ``best_operating_points``: nuisance alarms per run of the manoeuvre (0.1: one in
ten runs)."""
WARNING_COLUMNS: tuple[str, ...] = (
    "manoeuvre",
    "estimator",
    "signal",
    "event",
    "threshold",
    "runs",
    "events",
    "hits",
    "misses",
    "false_alarms",
    "lead_s_median",
    "lead_s_min",
    "false_alarms_safe",
    "nuisance_alarms",
    "nuisance_alarms_safe",
)
BEST_COLUMNS: tuple[str, ...] = (
    "manoeuvre",
    "estimator",
    "signal",
    "event",
    "threshold",
    "nuisance_budget",
    "budget_met",
    "at_sweep_edge",
    "runs",
    "events",
    "hits",
    "misses",
    "nuisance_alarms",
    "nuisance_alarms_safe",
    "false_alarms",
    "false_alarms_safe",
    "lead_s_median",
    "lead_s_min",
)


# --------------------------------------------------------------------------------------------------
# Per run
# --------------------------------------------------------------------------------------------------


def _score_events(
    episodes: list[tuple[float, float]], occurrences: Sequence[float], window_s: float
) -> tuple[list[float], int, int]:
    """(lead of each warned occurrence, misses, nuisance alarms) of one run at one θ (module docstring)."""
    leads: list[float] = []
    misses = 0
    used = [False] * len(episodes)
    for t_ev in occurrences:
        onsets = [(k, a) for k, (a, b) in enumerate(episodes) if a <= t_ev + 1e-9 and b >= t_ev - window_s - 1e-9]
        if onsets:
            for k, _ in onsets:
                used[k] = True
            leads.append(t_ev - min(a for _, a in onsets))
        else:
            misses += 1
    first = min(occurrences) if occurrences else math.inf
    nuisance = sum(1 for k, (a, _) in enumerate(episodes) if not used[k] and a <= first + 1e-9)
    return leads, misses, nuisance


def timecourse_estimators(tc: pd.DataFrame) -> list[str]:
    """Estimator names of a time-course table (columns ``<name>.llt_a`` / ``<name>.llt_b``), in column order."""
    names: list[str] = []
    for c in tc.columns:
        name, dot, sig = str(c).rpartition(".")
        if dot and name and sig in SIGNALS and name not in names:
            names.append(name)
    return names


def _safe(tc: pd.DataFrame, summary: Mapping[str, Any] | None) -> bool:
    peak = (summary or {}).get("max_abs_llt_b_true")
    if not _finite(peak):
        x = tc["llt_b_true"].to_numpy(float) if "llt_b_true" in tc.columns else np.array([])
        peak = float(np.nanmax(np.abs(x))) if np.isfinite(x).any() else math.nan
    return bool(peak < SAFE_LEVEL)  # unknown (nan) is not "clearly safe"


# --------------------------------------------------------------------------------------------------
# Over runs
# --------------------------------------------------------------------------------------------------
def _empty() -> pd.DataFrame:
    ints = ("runs", "events", "hits", "misses", "false_alarms", "false_alarms_safe")
    types: dict[str, type] = {c: int for c in (*ints, "nuisance_alarms", "nuisance_alarms_safe")}
    types.update(threshold=float, lead_s_median=float, lead_s_min=float)
    return pd.DataFrame({c: pd.Series(dtype=types.get(c, object)) for c in WARNING_COLUMNS})


def _row(
    man: str, est: str, sig: str, event: str, th: float, runs: int, leads: list[float], misses: int, **counts: int
) -> dict[str, Any]:
    lj = np.asarray(leads, dtype=float)
    return {
        "manoeuvre": man,
        "estimator": est,
        "signal": sig,
        "event": event,
        "threshold": float(th),
        "runs": int(runs),
        "events": int(lj.size + misses),
        "hits": int(lj.size),
        "misses": int(misses),
        "false_alarms": counts["false_alarms"],
        "lead_s_median": float(np.median(lj)) if lj.size else math.nan,
        "lead_s_min": float(np.min(lj)) if lj.size else math.nan,
        "false_alarms_safe": counts["false_alarms_safe"],
        "nuisance_alarms": counts["nuisance_alarms"],
        "nuisance_alarms_safe": counts["nuisance_alarms_safe"],
    }


def _threshold_rows(
    man: str, est: str, sig: str, thr: np.ndarray, ref: np.ndarray, t_est: np.ndarray, safe: np.ndarray
) -> list[dict[str, Any]]:
    """The ``llt_threshold`` view. ``ref``, ``t_est``: (runs, thresholds) first-crossing times (nan: none)."""
    has = np.isfinite(ref)
    crossed = np.isfinite(t_est)
    hit = has & crossed
    miss = has & ~crossed
    fa = ~has & crossed
    lead = np.where(hit, ref - t_est, np.nan)
    rows = []
    for j, th in enumerate(thr):
        n_fa, n_fa_safe = int(fa[:, j].sum()), int((fa[:, j] & safe).sum())
        rows.append(
            _row(
                man,
                est,
                sig,
                "llt_threshold",
                th,
                ref.shape[0],
                list(lead[:, j][hit[:, j]]),
                int(miss[:, j].sum()),
                false_alarms=n_fa,
                false_alarms_safe=n_fa_safe,
                nuisance_alarms=n_fa,
                nuisance_alarms_safe=n_fa_safe,
            )
        )
    return rows


@dataclass
class _Tally:
    """One event view at one θ, summed over runs."""

    leads: list[float] = field(default_factory=list)
    misses: int = 0
    false_alarms: int = 0
    false_alarms_safe: int = 0
    nuisance_alarms: int = 0
    nuisance_alarms_safe: int = 0


def _event_rows(
    man: str,
    est: str,
    sig: str,
    events: Sequence[str],
    thr: np.ndarray,
    runs: Sequence[tuple[_RunView, np.ndarray, np.ndarray]],
) -> list[dict[str, Any]]:
    """The event views over the runs (with a summary): ``(view, |estimate| where it may alarm, ok)`` each.
    A run's alarms at a θ are found once and scored for every event."""
    acc = {e: [_Tally() for _ in thr] for e in events}
    for r, level, _ok in runs:
        occ = {e: r.occurrences.get(e, []) for e in events}
        occ = {e: (o if e in REPEATABLE_EVENTS else o[:1]) for e, o in occ.items()}
        for j, th in enumerate(thr):
            episodes = _episodes(r.t, level >= th)
            for e in events:
                a = acc[e][j]
                if not episodes and not occ[e]:
                    continue
                lj, m, n = _score_events(episodes, occ[e], HIT_WINDOW_S)
                a.leads += lj
                a.misses += m
                a.nuisance_alarms += n
                a.nuisance_alarms_safe += n if r.safe else 0
                if not occ[e] and episodes:
                    a.false_alarms += 1
                    a.false_alarms_safe += 1 if r.safe else 0
    rows = []
    for e in events:
        for j, th in enumerate(thr):
            a = acc[e][j]
            rows.append(
                _row(
                    man,
                    est,
                    sig,
                    e,
                    th,
                    len(runs),
                    a.leads,
                    a.misses,
                    false_alarms=a.false_alarms,
                    false_alarms_safe=a.false_alarms_safe,
                    nuisance_alarms=a.nuisance_alarms,
                    nuisance_alarms_safe=a.nuisance_alarms_safe,
                )
            )
    return rows


@dataclass(frozen=True)
class _RunView:
    """What the sweep needs of one run: its time course and times, its manoeuvre, whether it has a summary,
    its event occurrences, whether it is clearly safe, and the truth's first crossing of each threshold per
    signal."""

    tc: pd.DataFrame
    t: np.ndarray
    manoeuvre: str
    has_summary: bool
    occurrences: dict[str, list[float]]
    safe: bool
    truth: dict[str, np.ndarray]


def _manoeuvre_of(rid: str, summary: Mapping[str, Any] | None, manoeuvres: Mapping[str, str] | None) -> str:
    if manoeuvres and rid in manoeuvres:
        return str(manoeuvres[rid])
    cfg = (summary or {}).get("config")
    man = cfg.get("manoeuvre") if isinstance(cfg, Mapping) else None
    return str(man) if isinstance(man, str) else ""


def _run_view(tc: pd.DataFrame, summary: Mapping[str, Any] | None, thr: np.ndarray, manoeuvre: str) -> _RunView:
    t = tc["time_s"].to_numpy(float)
    return _RunView(
        tc=tc,
        t=t,
        manoeuvre=manoeuvre,
        has_summary=summary is not None,
        occurrences=event_occurrences(summary) if summary is not None else {},
        safe=_safe(tc, summary),
        truth={
            s: first_crossings(t, tc[f"{TRUTH_OF[s]}_true"].to_numpy(float), thr)
            if f"{TRUTH_OF[s]}_true" in tc.columns
            else np.full(thr.shape, np.nan)
            for s in SIGNALS
        },
    )


def controlled_runs(summaries: Mapping[str, Mapping[str, Any]] | None) -> list[str]:
    """The run ids whose summary's configuration drives a controller (``config.controller`` other than
    ``"none"``): closed-loop runs, which the warning views leave out (module docstring)."""
    out = []
    for rid, s in (summaries or {}).items():
        cfg = s.get("config") if isinstance(s, Mapping) else None
        ctl = cfg.get("controller", OPEN_LOOP) if isinstance(cfg, Mapping) else OPEN_LOOP
        if (ctl or OPEN_LOOP) != OPEN_LOOP:
            out.append(str(rid))
    return out


def evaluate_warnings(
    timecourses: Mapping[str, pd.DataFrame],
    summaries: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    run_ids: Iterable[str] | None = None,
    thresholds: Sequence[float] = THRESHOLDS,
    estimators: Sequence[str] | None = None,
    manoeuvres: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """The threshold sweep over the given runs (see the module docstring): one row per manoeuvre ×
    estimator × signal × event × threshold, columns ``WARNING_COLUMNS``.

    ``timecourses``: run id → time-course table; ``summaries``: run id → run summary (runs without
    one are left out of the event views); ``run_ids``: the runs to evaluate (default: every run with a
    time course; ids without a time course are skipped); ``estimators``: default every estimator found in
    the time courses; ``manoeuvres``: run id → manoeuvre (default: the summary's ``config.manoeuvre``).
    Runs of different manoeuvres are evaluated apart, never pooled; closed-loop runs (``controlled_runs``) are
    left out.
    """
    summaries = summaries or {}
    skip = set(controlled_runs(summaries))
    ids = [r for r in (run_ids if run_ids is not None else timecourses) if r in timecourses and r not in skip]
    thr = np.asarray(thresholds, dtype=float)
    if estimators is None:
        estimators = []
        for rid in ids:
            estimators += [e for e in timecourse_estimators(timecourses[rid]) if e not in estimators]
    per_run = [
        _run_view(timecourses[rid], summaries.get(rid), thr, _manoeuvre_of(rid, summaries.get(rid), manoeuvres))
        for rid in ids
    ]
    groups: dict[str, list[_RunView]] = {}
    for r in per_run:
        groups.setdefault(r.manoeuvre, []).append(r)
    rows: list[dict[str, Any]] = []
    for man, views in groups.items():
        for est in estimators:
            for sig in SIGNALS:
                col = f"{est}.{sig}"
                runs = []
                for r in views:
                    if col not in r.tc.columns:
                        continue
                    y = r.tc[col].to_numpy(float)
                    if not np.isfinite(y).any():
                        continue
                    vcol = f"{col}_valid"
                    level, ok = _on(y, r.tc[vcol].to_numpy() if vcol in r.tc.columns else None)
                    runs.append((r, level, ok))
                if not runs:
                    continue
                t_est = np.array([first_crossings(r.t, lv, thr) for r, lv, _ in runs]).reshape(len(runs), thr.size)
                ref = np.array([r.truth[sig] for r, _, _ in runs]).reshape(len(runs), thr.size)
                safe = np.array([r.safe for r, _, _ in runs], dtype=bool)
                rows += _threshold_rows(man, est, sig, thr, ref, t_est, safe)
                with_summary = [x for x in runs if x[0].has_summary]
                if with_summary:
                    rows += _event_rows(man, est, sig, PREDICTED_EVENTS, thr, with_summary)
    if not rows:
        return _empty()
    return pd.DataFrame(rows, columns=list(WARNING_COLUMNS))


def primary_runs(metrics: pd.DataFrame, *, manoeuvre: str | None = None) -> tuple[str | None, list[str]]:
    """The primary sensor profile of a tidy metrics table (``ideal`` if present, else the first
    profile) and its run ids, in table order (of one manoeuvre if ``manoeuvre`` is given)."""
    if metrics is None or metrics.empty:
        return None, []
    runs = metrics.drop_duplicates("run_id")
    profiles = [str(p) for p in pd.unique(runs["sensors"].astype(str))]
    sensors = "ideal" if "ideal" in profiles else profiles[0]
    sel = runs["sensors"].astype(str) == sensors
    if manoeuvre is not None:
        sel &= runs["manoeuvre"].astype(str) == manoeuvre
    return sensors, [str(r) for r in runs.loc[sel, "run_id"]]


def campaign_warnings(
    metrics: pd.DataFrame,
    timecourses: Mapping[str, pd.DataFrame],
    summaries: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    manoeuvre: str | None = None,
    thresholds: Sequence[float] = THRESHOLDS,
) -> pd.DataFrame:
    """``evaluate_warnings`` over the campaign's runs of each sensor profile in turn (of one manoeuvre if
    given; every row is of one manoeuvre, from the metrics), with a leading ``sensors`` column: the table the
    campaign writes to ``DIR/warnings.csv``."""
    if metrics is None or metrics.empty:
        return _empty().assign(sensors=pd.Series(dtype=object))[["sensors", *WARNING_COLUMNS]]
    runs = metrics.drop_duplicates("run_id")
    if manoeuvre is not None:
        runs = runs[runs["manoeuvre"].astype(str) == manoeuvre]
    profiles = [str(p) for p in pd.unique(runs["sensors"].astype(str))]
    profiles.sort(key=lambda p: (p != "ideal", p))
    tables = []
    for prof in profiles:
        ids = [str(r) for r in runs.loc[runs["sensors"].astype(str) == prof, "run_id"]]
        mans = {str(r): str(m) for r, m in zip(runs["run_id"], runs["manoeuvre"])}
        t = evaluate_warnings(timecourses, summaries, run_ids=ids, thresholds=thresholds, manoeuvres=mans)
        t.insert(0, "sensors", prof)
        tables.append(t)
    if not tables:
        return _empty().assign(sensors=pd.Series(dtype=object))[["sensors", *WARNING_COLUMNS]]
    return pd.concat(tables, ignore_index=True)


def best_operating_points(table: pd.DataFrame, nuisance_budget: float = NUISANCE_BUDGET_PER_RUN) -> pd.DataFrame:
    """Per (sensors ×) manoeuvre × estimator × signal × event of a warning table: the operating point at
    ``nuisance_budget`` nuisance alarms per run (module docstring), with ``budget_met`` and ``at_sweep_edge``.
    Columns ``BEST_COLUMNS`` (``sensors`` first when the table has it)."""
    lead = [c for c in ("sensors",) if c in table.columns]
    cols = [*lead, *BEST_COLUMNS]
    if table.empty:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in cols})
    keys = [*lead, "manoeuvre", "estimator", "signal", "event"]
    order = {e: i for i, e in enumerate(EVENTS)}
    df = table.reset_index(drop=True)
    ok = df["nuisance_alarms"].to_numpy(float) <= nuisance_budget * df["runs"].to_numpy(float) + 1e-9
    lead_s = np.nan_to_num(df["lead_s_median"].to_numpy(float), nan=-np.inf)
    g = df.groupby(keys, sort=False)["threshold"]
    df = df.assign(
        _ok=ok,
        # within the budget: most hits, longest lead, higher θ; none within it: fewest nuisance alarms, higher θ
        _k2=np.where(ok, df["hits"].to_numpy(float), -df["nuisance_alarms"].to_numpy(float)),
        _k3=np.where(ok, lead_s, 0.0),
        _lo=g.transform("min"),
        _hi=g.transform("max"),
        _met=pd.Series(ok).groupby([df[k] for k in keys], sort=False).transform("any").to_numpy(bool),
    )
    best = df.sort_values(["_ok", "_k2", "_k3", "threshold"], ascending=False, kind="stable").drop_duplicates(
        keys, keep="first"
    )
    th = best["threshold"].to_numpy(float)
    lo, hi = best["_lo"].to_numpy(float), best["_hi"].to_numpy(float)
    edge = (np.isclose(th, lo, rtol=0, atol=1e-9) | np.isclose(th, hi, rtol=0, atol=1e-9)) & (lo < hi)
    best = best.assign(
        nuisance_budget=float(nuisance_budget), budget_met=best["_met"].to_numpy(bool), at_sweep_edge=edge
    )
    best = best.assign(_e=best["event"].map(lambda e: order.get(e, len(order))))
    best = best.sort_values([*lead, "manoeuvre", "estimator", "signal", "_e"], kind="stable")
    return best[cols].reset_index(drop=True)


def warnings_at(table: pd.DataFrame, thresholds: Sequence[float] = (0.8, 0.9)) -> pd.DataFrame:
    """The rows of a warning table at the given thresholds (matched to 1e-9)."""
    if table.empty:
        return table
    sel = np.zeros(len(table), dtype=bool)
    for th in thresholds:
        sel |= np.isclose(table["threshold"].to_numpy(float), th, rtol=0, atol=1e-9)
    return table[sel].reset_index(drop=True)
