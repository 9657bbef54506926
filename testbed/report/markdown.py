"""``write_report``: ``DIR/report.md``, ``DIR/report.html`` and ``DIR/figures/*.png``, one function per
section of the report, in their order (``report_blocks``). The sections live beside it: the first screen
(``glance``), the estimators' accuracy (``estimator_sections``), the rollover warning
(``warning_sections``), the runs, IMU ranges and findings (``run_sections``); what they share in ``parts``.

Each section returns blocks (``testbed.report.document``: Markdown text, tables, figures); the same
blocks are rendered to ``report.md`` and to the self-contained ``report.html`` (figures embedded), so
the two say the same. Every sensor profile of the campaign is shown: the r.m.s. bars one row per
profile, the estimator comparison one bar per profile, the time courses and the warning evaluation per
profile; every caption names its profile. The paper's findings and the IMU ranges use the primary
profile (``ideal`` when the campaign has it, as in the paper).

Every file is written atomically (``testbed.io.files.atomic_write``): a reader sees the old file or
the whole new one.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from testbed.experiment.metrics import TRUTH
from testbed.experiment.warning_eval import (
    best_operating_points,
    evaluate_warnings,
)
from testbed.io.files import atomic_write
from testbed.report.closed_loop import closed_loop_blocks
from testbed.report.document import Block, fmt, render_html, render_markdown
from testbed.report.estimator_sections import COMPARISON_COLUMNS as COMPARISON_COLUMNS
from testbed.report.estimator_sections import _comparison_section, _rms_section, _timecourse_section
from testbed.report.glance import BEST_MARK as BEST_MARK
from testbed.report.glance import GLANCE_COLUMNS as GLANCE_COLUMNS
from testbed.report.glance import GLANCE_EVENT as GLANCE_EVENT
from testbed.report.glance import _glance_section
from testbed.report.glance import glance_table as glance_table
from testbed.report.parts import _profile_runs, _profiles_text
from testbed.report.run_sections import _findings_section, _imu_section, _runs_section
from testbed.report.views import (
    PAPER_ESTIMATOR,
    _check,
    _primary_sensors,
    profile_view,
    sensor_profiles,
)
from testbed.report.warning_sections import REPORT_THRESHOLDS as REPORT_THRESHOLDS
from testbed.report.warning_sections import _warning_section

__all__ = ["write_report", "report_blocks", "REPORT_THRESHOLDS", "HTML_NAME"]

HTML_NAME = "report.html"
_fmt = fmt  # the former name


# --------------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------------
def write_report(
    metrics: pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    timecourses: Mapping[str, pd.DataFrame] | None = None,
    title: str = "LLT estimation campaign",
    description: str = "",
    failed: Mapping[str, str] | None = None,
    estimator: str = PAPER_ESTIMATOR,
    summaries: Mapping[str, Mapping[str, Any]] | None = None,
    warnings: pd.DataFrame | None = None,
) -> Path:
    """Write ``DIR/report.md``, ``DIR/report.html`` and ``DIR/figures/*.png``; return the path of ``report.md``.

    ``metrics``: the tidy table (``testbed.experiment.metrics.METRIC_COLUMNS``). ``timecourses``: run id →
    ``testbed.experiment.campaign.timecourse_frame`` table, for the time-course figures and the warning
    evaluation (optional). ``summaries``: run id → run summary (``testbed.experiment.campaign.load_summaries``),
    for the warning events, the IMU ranges and the per-run index (optional). ``warnings``: the campaign's
    warning table (``warning_eval.campaign_warnings`` of the same metrics, time courses and summaries, the rows
    of ``warnings.csv``) when the caller has computed it: each profile's rows stand in for the sweep the report
    would otherwise run again (optional). ``report.html`` is the same report as one self-contained page
    (figures embedded); its per-run index links ``runs/<id>.mcap``.
    """
    out = Path(out_dir)
    blocks = report_blocks(
        metrics,
        out,
        timecourses=timecourses,
        title=title,
        description=description,
        failed=failed,
        estimator=estimator,
        summaries=summaries,
        warnings=warnings,
    )
    path = out / "report.md"
    text = render_markdown(blocks)
    atomic_write(path, lambda f: f.write(text), "w")
    page = render_html(blocks, out / "figures", title=title)
    atomic_write(out / HTML_NAME, lambda f: f.write(page), "w")
    return path


def report_blocks(
    metrics: pd.DataFrame,
    out_dir: str | os.PathLike,
    *,
    timecourses: Mapping[str, pd.DataFrame] | None = None,
    title: str = "LLT estimation campaign",
    description: str = "",
    failed: Mapping[str, str] | None = None,
    estimator: str = PAPER_ESTIMATOR,
    summaries: Mapping[str, Mapping[str, Any]] | None = None,
    warnings: pd.DataFrame | None = None,
) -> list[Block]:
    """The report's blocks (``testbed.report.document``); writes its figures to ``DIR/figures``. ``warnings``: as
    ``write_report``'s."""
    df = _check(metrics)
    out = Path(out_dir)
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    tcs = dict(timecourses or {})
    sensors = _primary_sensors(df)
    profiles = sensor_profiles(df)
    estimators = [e for e in pd.unique(df["estimator"]) if e != TRUTH]
    estimators.sort(key=lambda e: (e != estimator, e))

    blocks: list[Block] = _header_lines(
        df,
        title=title,
        description=description,
        failed=failed,
        estimators=estimators,
        sensors=sensors,
        profiles=profiles,
    )
    blocks += _output_problem_lines(summaries)
    # the warning sweep of each profile, once: the first screen, the time courses' operating points and the
    # warning section all read it (about 1.5 s a profile on the paper campaign)
    runs = df.drop_duplicates("run_id")
    mans = {str(r): str(m) for r, m in zip(runs["run_id"], runs["manoeuvre"])}
    given: dict[str, pd.DataFrame] = {}
    if warnings is not None and "sensors" in warnings.columns:
        for p, rows in warnings.groupby(warnings["sensors"].astype(str), sort=False):
            given[str(p)] = rows.drop(columns="sensors").reset_index(drop=True)
    sweeps = {
        p: given[p]
        if p in given
        else evaluate_warnings(tcs, summaries, run_ids=_profile_runs(df, p), estimators=None, manoeuvres=mans)
        for p in profiles
    }
    blocks += _glance_section(
        df, warnings=sweeps if tcs else {}, estimators=estimators, profiles=profiles, figdir=figdir
    )
    blocks += _comparison_section(df, estimators=estimators, profiles=profiles, figdir=figdir)
    blocks += _rms_section(profile_view(df), estimators=estimators, profiles=profiles, figdir=figdir)
    operating = {p: best_operating_points(sweeps[p]) for p in (profiles if tcs and summaries else [])}
    blocks += _timecourse_section(
        df,
        timecourses=tcs,
        summaries=summaries,
        estimators=estimators,
        profiles=profiles,
        figdir=figdir,
        operating=operating,
    )
    blocks += _warning_section(
        df,
        warnings=sweeps,
        timecourses=tcs,
        summaries=summaries,
        estimators=estimators,
        profiles=profiles,
        figdir=figdir,
    )
    blocks += closed_loop_blocks(summaries, figdir)  # nothing without closed-loop runs
    blocks += _imu_section(df, summaries=summaries, sensors=sensors)
    blocks += _findings_section(df, estimator=estimator, sensors=sensors)
    blocks += _runs_section(df, summaries=summaries, estimators=estimators, out=out)
    return blocks


def _header_lines(
    df: pd.DataFrame,
    *,
    title: str,
    description: str,
    failed: Mapping[str, str] | None,
    estimators: Sequence[str],
    sensors: str | None,
    profiles: Sequence[str],
) -> list[Block]:
    lines: list[Block] = [f"# {title}\n"]
    if description:
        lines.append(f"{description}\n")
    lines.append(
        f"{df['run_id'].nunique()} completed runs; manoeuvres: {', '.join(sorted(set(df['manoeuvre'])))}; "
        f"sensor profiles: {', '.join(profiles)}; estimators: {', '.join(estimators)}. "
        f"Figures and tables show every sensor profile ({_profiles_text(profiles)}; each caption names the "
        f"profile it shows), averaged over seeds; the paper's findings and the IMU ranges use the `{sensors}` "
        f"profile. Metric definitions: `testbed.experiment.metrics`.\n"
    )
    if failed:
        lines.append(f"**{len(failed)} run(s) failed** and are not in this report:\n")
        lines += [f"- `{rid}`: {err}" for rid, err in sorted(failed.items())]
        lines.append("")
    return lines


def _output_problem_lines(summaries: Mapping[str, Mapping[str, Any]] | None) -> list[Block]:
    """The estimators' output problems summed over the runs (samples flagged valid but not finite or beyond
    |LLT| = 1, the runs' ``estimator_output_problems``), as the console states them: a report never hides
    them. Nothing when there are none or no summaries."""
    from estimators.tables import format_output_problems, merge_output_problems

    total: dict[str, dict[str, int]] = {}
    for summary in (summaries or {}).values():
        problems = summary.get("estimator_output_problems") if isinstance(summary, Mapping) else None
        merge_output_problems(total, problems or {})
    lines = format_output_problems(total)
    if not lines:
        return []
    return ["**Estimator output problems** (over every run):\n", *[f"- {line}" for line in lines], ""]
