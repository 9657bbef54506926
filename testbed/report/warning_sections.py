"""The report's rollover-warning section: warning lead before the first wheel lift and nuisance alarms
per threshold, as figures and tables (or the alarm counts of a campaign without wheel lifts).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from testbed.experiment.warning_bound import COLUMNS as CEILING_COLUMNS
from testbed.experiment.warning_bound import STATIC_LLT_PER_MPS2, THETAS, campaign_ceiling
from testbed.experiment.warning_eval import (
    EVENTS,
    HIT_WINDOW_S,
    NUISANCE_BUDGET_PER_RUN,
    SAFE_LEVEL,
    THRESHOLDS,
    best_operating_points,
    controlled_runs,
    warnings_at,
)
from testbed.report.document import Block, Figure, Table
from testbed.report.figures import (
    figure_warning_lead,
    figure_warning_nuisance,
    figure_warning_tradeoff,
)
from testbed.report.parts import _manoeuvres, _profile_runs, _profiles_text, _safe, _save
from testbed.report.tables import (
    alarm_table,
)
from testbed.report.views import (
    MANOEUVRE_TITLES,
)

REPORT_THRESHOLDS = (0.8, 0.9)
CEILING_PREVIEW_S = 2.0  # the ceiling's look-ahead: a warning >= 1 s ahead of a lift needs more than 1 s


def _warning_section(
    df: pd.DataFrame,
    *,
    warnings: Mapping[str, pd.DataFrame],
    timecourses: Mapping[str, pd.DataFrame] | None = None,
    summaries: Mapping[str, Mapping[str, Any]] | None,
    estimators: Sequence[str],
    profiles: Sequence[str],
    figdir: Path,
) -> list[Block]:
    lines: list[Block] = ["\n## Rollover warning\n"]
    tables = {p: warnings[p] for p in profiles if p in warnings and not warnings[p].empty}
    if not tables:
        return lines + _alarm_fallback_lines(df)
    controlled = set(controlled_runs(summaries))
    counts = ", ".join(
        f"`{p}` {sum(1 for r in _profile_runs(df, p) if r in (summaries or {}) and r not in controlled)}"
        for p in profiles
        if p in tables
    )
    closed = (
        f" The {len(controlled)} closed-loop runs (a controller acted on the warning, so their events are not the "
        f"vehicle's own) are left out of every warning figure and table here; the closed-loop section scores them "
        f"against their open-loop twins."
        if controlled
        else ""
    )
    lines.append(
        f"`testbed.experiment.warning_eval`, each sensor profile on its own ({_profiles_text(list(tables))}), "
        f"threshold θ on abs(LLT) from {min(THRESHOLDS):.2f} to {max(THRESHOLDS):.2f} in steps of 0.01 (the full "
        f"sweep of every profile is in `warnings.csv` beside this report when a campaign wrote it). Every figure "
        f"and table is of one manoeuvre: leads and nuisance alarms are never pooled across manoeuvres. An alarm "
        f"is a stretch of *valid* samples with abs(estimate) ≥ θ. Events from the run summaries (runs with a "
        f"summary: {counts}): the first trailer wheel lift, every start of two-wheeling, the rollover. An event is "
        f"warned (a hit) only if an alarm is on within {HIT_WINDOW_S:g} s before it, lead = event time − that "
        f"alarm's onset; else it is a miss. Every other alarm before the event, or in a run without it, is a "
        f"nuisance alarm; false alarms count the runs without the event that alarmed; *safe runs*: true max "
        f"abs(LLT_B) < {SAFE_LEVEL:g}. View `llt_threshold`: detection of true abs(LLT) ≥ θ of the same signal, "
        f"lead = t(truth crosses) − t(estimate crosses).{closed}\n"
    )
    lines += _warning_figure_lines(df, tables=tables, estimators=estimators, figdir=figdir)
    lines += _warning_table_lines(tables, estimators=estimators)
    lines += _ceiling_lines(timecourses or {}, summaries, profiles, _manoeuvres(df))
    return lines


def _ceiling_lines(
    timecourses: Mapping[str, pd.DataFrame],
    summaries: Mapping[str, Mapping[str, Any]] | None,
    profiles: Sequence[str],
    manoeuvres: Sequence[str],
) -> list[Block]:
    """The ceiling of the campaign's runs (``testbed.experiment.warning_bound``, each run's own bias); nothing
    without summaries and time courses."""
    table = campaign_ceiling(
        timecourses, summaries, budget_per_run=NUISANCE_BUDGET_PER_RUN, preview_s=CEILING_PREVIEW_S
    )
    if table.empty:
        return []
    rank = {p: i for i, p in enumerate(profiles)}
    order = {m: i for i, m in enumerate(manoeuvres)}
    table = table.assign(
        _p=table["sensors"].map(lambda p: rank.get(p, len(rank))),
        _m=table["manoeuvre"].map(lambda m: order.get(m, len(order))),
    ).sort_values(["_p", "_m", "manoeuvre"], kind="stable")
    counts = [c for c in CEILING_COLUMNS if c in table.columns]  # whole runs and events: the runs' own bias
    table = table.assign(
        **{c: table[c].round().astype(int) for c in counts},
        threshold=table["threshold"].map(lambda v: f"{v:.2f}"),
        budget_met=table["budget_met"].map(lambda b: "yes" if b else "**no**"),
        at_sweep_edge=table["at_sweep_edge"].map(lambda b: "**yes**" if b else "no"),
    )
    return [
        "\n### The ceiling: a perfect predictor on these runs\n",
        f"`testbed.experiment.warning_bound`: a predictor that knows the true LLT_B {CEILING_PREVIEW_S:g} s ahead "
        f"and alarms when abs(LLT_B + e) reaches θ anywhere in that window, scored by the rules above (θ from "
        f"{min(THETAS):.2f} to {max(THETAS):.2f}). e is the load transfer that the run's own trailer-accelerometer "
        f"bias b reads as a static offset, e = k b with k = {STATIC_LLT_PER_MPS2:g} per m/s² (none with `ideal` "
        "sensors): on a straight no estimator on that accelerometer can tell b from a lateral load offset. Per "
        "sensor profile and manoeuvre, the θ that warns the most first trailer-wheel lifts ≥ 1 s ahead with at "
        f"most {NUISANCE_BUDGET_PER_RUN:g} runs without a lift alarming per run of the manoeuvre. Noise, latency "
        "and the unknown load are left out: it is the best a perfect prediction does with the bias every estimator "
        "on this accelerometer carries, not a bound on luck.\n",
        Table(
            table,
            [
                ("sensors", "sensors"),
                ("manoeuvre", "manoeuvre"),
                ("threshold", "θ"),
                ("budget_met", "budget met"),
                ("at_sweep_edge", "on sweep edge"),
                ("runs", "runs"),
                ("lifts", "lifts"),
                ("lifts_warned_1s", "lifts warned ≥ 1 s"),
                ("two_wheeling", "two-wheelings"),
                ("two_wheeling_warned_1s", "two-wheelings warned ≥ 1 s"),
                ("runs_without_lift", "runs without a lift"),
                ("runs_without_lift_alarmed", "of them alarming"),
            ],
        ),
    ]


def _alarm_fallback_lines(df: pd.DataFrame) -> list[Block]:
    """Without time courses: the per-run alarm outcomes from the metrics."""
    return [
        "No time courses of the campaign's runs: the threshold sweep is not available. "
        "Outcomes from the per-run metrics instead, per sensor profile. Hit: the estimate crossed the threshold "
        "at or before the true wheel lift (abs(LLT) ≥ 0.999); miss: it did not; false alarm: it crossed "
        "in a run without wheel lift. Lead time: lift time minus first crossing.\n",
        Table(
            alarm_table(df),
            [
                ("sensors", "sensors"),
                ("estimator", "estimator"),
                ("signal", "signal"),
                ("threshold", "threshold"),
                ("hits", "hits"),
                ("misses", "misses"),
                ("false_alarms", "false alarms"),
                ("lead_time_s_median", "median lead (s)"),
                ("lifts_missed", "lifts never reached"),
                ("wheel_lift_delay_s_median", "median lift delay (s)"),
            ],
        ),
    ]


def _warning_figure_lines(
    df: pd.DataFrame,
    *,
    tables: Mapping[str, pd.DataFrame],
    estimators: Sequence[str],
    figdir: Path,
) -> list[Block]:
    """Per manoeuvre (the paper's order first) and sensor profile (``tables``: each profile's warning table,
    its rows per manoeuvre): the lead-time, the nuisance-alarm and the trade-off figure."""
    lines: list[Block] = []
    for man in _manoeuvres(df):
        for prof, table in tables.items():
            sub = table[table["manoeuvre"] == man]
            if sub.empty:
                continue
            ests = [e for e in estimators if e in set(sub["estimator"])]
            for kind, fn, what in (
                ("lead", figure_warning_lead, "lead time against θ"),
                ("nuisance", figure_warning_nuisance, "nuisance alarms against θ"),
                ("tradeoff", figure_warning_tradeoff, "lead against nuisance alarms over θ"),
            ):
                name = _safe(f"warning_{kind}_{man}_{prof}.png")
                _save(fn(sub, man, ests, sensors=prof), figdir / name)
                lines.append(Figure(name, f"Warning {what}, {MANOEUVRE_TITLES.get(man, man)}, {prof} sensors"))
    return lines


def _ordered(t: pd.DataFrame, estimators: Sequence[str], profiles: Sequence[str] = ()) -> pd.DataFrame:
    """Rows by sensor profile (if the table has them), estimator (the report's order), signal, event
    (``EVENTS`` order) and threshold."""
    if t.empty:
        return t
    ests_rank = {e: i for i, e in enumerate(estimators)}
    ev_rank = {e: i for i, e in enumerate(EVENTS)}
    prof_rank = {p: i for i, p in enumerate(profiles)}
    t = t.assign(
        _p=t["sensors"].map(lambda p: prof_rank.get(p, len(prof_rank))) if "sensors" in t.columns else 0,
        _e=t["estimator"].map(lambda e: ests_rank.get(e, len(ests_rank))),
        _v=t["event"].map(lambda e: ev_rank.get(e, len(ev_rank))),
    )
    man = ["manoeuvre"] if "manoeuvre" in t.columns else []
    return t.sort_values(["_p", *man, "_e", "signal", "_v", "threshold"], kind="stable").drop(
        columns=["_p", "_e", "_v"]
    )


def _threshold_text(t: pd.DataFrame) -> pd.DataFrame:
    return t.assign(threshold=t["threshold"].map(lambda v: f"{v:.2f}")) if not t.empty else t


def _stack(tables: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    parts = [t.assign(sensors=p) for p, t in tables.items() if not t.empty]
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _warning_table_lines(tables: Mapping[str, pd.DataFrame], *, estimators: Sequence[str]) -> list[Block]:
    """The best operating point of each sensor profile, estimator, signal and event; the warnings at
    ``REPORT_THRESHOLDS``."""
    profiles = list(tables)
    best = _threshold_text(
        _ordered(_stack({p: best_operating_points(t) for p, t in tables.items()}), estimators, profiles)
    )
    at = _threshold_text(
        _ordered(_stack({p: warnings_at(t, REPORT_THRESHOLDS) for p, t in tables.items()}), estimators, profiles)
    )
    return [
        "### Best operating point\n",
        f"Per sensor profile, manoeuvre, estimator, signal and event: the operating point at a nuisance budget of "
        f"{NUISANCE_BUDGET_PER_RUN:g} nuisance alarms per run of the manoeuvre. Among the θ within the budget, the "
        "most warned events, then the longest median lead, then the higher θ. *budget met* no: no θ of the sweep "
        "keeps within the budget (the θ with the fewest nuisance alarms is shown); *on sweep edge* yes: the point "
        "is the sweep's lowest or highest θ, so the optimum may lie beyond it.\n",
        Table(
            best.assign(
                budget_met=best["budget_met"].map(lambda b: "yes" if b else "**no**") if len(best) else [],
                at_sweep_edge=best["at_sweep_edge"].map(lambda b: "**yes**" if b else "no") if len(best) else [],
            ),
            [
                ("sensors", "sensors"),
                ("manoeuvre", "manoeuvre"),
                ("estimator", "estimator"),
                ("signal", "signal"),
                ("event", "event"),
                ("threshold", "θ"),
                ("budget_met", "budget met"),
                ("at_sweep_edge", "on sweep edge"),
                ("runs", "runs"),
                ("events", "events"),
                ("hits", "warned"),
                ("misses", "missed"),
                ("nuisance_alarms", "nuisance alarms"),
                ("nuisance_alarms_safe", "in safe runs"),
                ("lead_s_median", "median lead (s)"),
                ("lead_s_min", "min lead (s)"),
            ],
        ),
        "\n### Warnings at θ = " + " and ".join(f"{t:g}" for t in REPORT_THRESHOLDS) + "\n",
        Table(
            at,
            [
                ("sensors", "sensors"),
                ("manoeuvre", "manoeuvre"),
                ("estimator", "estimator"),
                ("signal", "signal"),
                ("event", "event"),
                ("threshold", "θ"),
                ("runs", "runs"),
                ("events", "events"),
                ("hits", "warned"),
                ("misses", "missed"),
                ("nuisance_alarms", "nuisance alarms"),
                ("nuisance_alarms_safe", "in safe runs"),
                ("false_alarms", "runs without the event that alarmed"),
                ("lead_s_median", "median lead (s)"),
                ("lead_s_min", "min lead (s)"),
            ],
        ),
    ]
