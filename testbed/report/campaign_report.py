"""Paper-style report of a campaign: ``DIR/report.md``, ``DIR/report.html`` (the same report as one
self-contained page, figures embedded) and ``DIR/figures/*.png`` from the tidy metrics.

Every sensor profile of the campaign is shown side by side (``ideal`` first, then ``realistic``, then
any other), and every caption names the profile it shows. Nothing is fixed to the built-in
estimators: every estimator of the metrics table (plug-ins included) gets its figures, the paper's
(``kamnik2003``) first, and a signal an estimator does not estimate gets no panel.

What it draws and computes (estimators.md, "What the paper reports"):

- the estimators compared (``compare_<manoeuvre>.png``): per signal, every estimator's mean r.m.s.
  error over the runs with its bootstrap 95 % interval, one bar per sensor profile;
- bar charts like the paper's Fig. 6 (spiral) and Fig. 8 (double lane change): r.m.s. error of LLT_A
  and LLT_B by loading (the 11 loadings of Table 1 on the x axis) and speed (grouped bars), one figure
  per manoeuvre and estimator with one row of panels per sensor profile, "R" above runs that rolled over;
- time courses like Fig. 7 and 9: truth and estimates of LLT_A and LLT_B for full load and upward
  load at 80 km/h (or the campaign's speed closest to it) in each manoeuvre, for each sensor profile.
  They are read from the per-run CSV ``runs/<run_id>.llt.csv`` that each campaign task writes beside its MCAP log
  (``testbed.experiment.campaign.load_timecourses``), not decoded from the log: a 150-row file per run, no
  decoder needed;
- a table comparing the estimators (runs scored / runs, mean r.m.s. over every sample with a bootstrap 95 %
  interval over runs, the valid fraction and the valid-only r.m.s. beside it, r.m.s. where |LLT| ≥ 0.5, peak
  error, bias, lag) and rollover counts;
- the rollover warning (``testbed.experiment.warning_eval``, a sweep of the threshold θ = 0.20 ... 0.99 over the
  per-run time courses and the summaries' events, an alarm counted for an event only within 3 s before
  it), each sensor profile and manoeuvre on its own: per manoeuvre and profile a figure of the lead time
  (median and minimum) and one of the nuisance alarms against θ, and one of lead against nuisance alarms
  over θ, for the first trailer wheel lift, two-wheeling and the rollover, one line per estimator and
  signal (LLT_B solid, LLT_A dashed, a predicting estimator's LLT_B ahead, ``llt_b_pred``, dotted); tables
  (with sensors and manoeuvre columns) of each estimator's best operating point at the nuisance budget,
  flagged where it sits on the sweep's edge; the warned events, misses, nuisance alarms and lead times at
  θ = 0.8 and 0.9; the ceiling (``testbed.experiment.warning_bound``): what a perfect 2 s predictor, carrying
  only the load transfer its run's own trailer-accelerometer bias reads as a static offset, warns on these runs.
  Without time courses the older per-run alarm table from the metrics (``alarm_table``) stands in;
- the trailer IMU's ranges (``summary.imu_ranges``) per manoeuvre and speed next to the paper's
  (``imu_range_table``, ``PAPER_IMU_RANGES``);
- a per-run index (``run_index``): run id, manoeuvre, loading, speed, sensors, a link to the log
  ``runs/<id>.mcap`` (relative to the report), the first trailer wheel lift, the rollover and the other
  events, the r.m.s. LLT_A and LLT_B error of every estimator;
- a computed verdict for each qualitative finding of the paper (``findings``), each defined below
  by a per-case test, a count of cases that pass, and one rule:
  **reproduced** if at least 2/3 of the cases pass, **not reproduced** if at most 1/3 pass,
  **inconclusive** in between or with fewer than ``MIN_CASES`` cases.

Findings use one estimator (``kamnik2003``, the paper's) and one sensor profile (``ideal`` when the
campaign has it, as in the paper), averaging over seeds; rolled-over runs are included, as in the
paper's bars. Plotting is separate from computing: ``findings`` and the table functions return data.

Where it lives (this module re-exports every name, so ``testbed.report.campaign_report:write_report``
and the imports from here keep working): ``testbed.report.views`` (the checked table, ``paper_view``,
``timecourse_cases``, the paper's figure numbers and manoeuvre titles ``FIG_NUMBERS``,
``MANOEUVRE_TITLES``), ``testbed.report.stats`` (``spearman``, ``bootstrap_ci``),
``testbed.report.findings`` (``findings``, ``Finding`` and the tests), ``testbed.report.tables`` (the
tables, ``PAPER_IMU_RANGES``), ``testbed.report.figures`` (the matplotlib figures) and
``testbed.report.markdown`` (``write_report``, one function per section, each returning blocks) and
``testbed.report.document`` (the blocks rendered to Markdown and to HTML: markdown-it-py with raw HTML
off, tables through pandas, figures as base64 PNG).
"""

from __future__ import annotations

# ruff: noqa: F401  (a re-export module: the names not in __all__ stay importable for old callers)
from testbed.report.figures import (
    EVENT_TITLES,
    SIGNAL_TITLES,
    figure_estimator_comparison,
    figure_rms_bars,
    figure_timecourse,
    figure_warning_lead,
    figure_warning_nuisance,
)
from testbed.report.findings import (
    BAND_SPEED_KMH,
    COVERAGE_MOSTLY,
    FAIL_FRACTION,
    MASS_LOADINGS,
    MIN_CASES,
    PASS_FRACTION,
    POSITION_LOADINGS,
    REFERENCE_LOADING,
    Finding,
    findings,
)
from testbed.report.markdown import HTML_NAME, REPORT_THRESHOLDS, report_blocks, write_report
from testbed.report.stats import bootstrap_ci, spearman
from testbed.report.tables import (
    IMU_QUANTITIES,
    PAPER_IMU_RANGES,
    PAPER_IMU_TEXT,
    alarm_table,
    comparison_table,
    imu_range_table,
    rollover_table,
    run_index,
)
from testbed.report.views import (
    FIG_NUMBERS,
    MANOEUVRE_TITLES,
    PAPER_ESTIMATOR,
    TIMECOURSE_CASES,
    TIMECOURSE_SPEED_KMH,
    paper_view,
    profile_view,
    sensor_profiles,
    timecourse_cases,
)

__all__ = [
    "write_report",
    "report_blocks",
    "findings",
    "Finding",
    "comparison_table",
    "alarm_table",
    "rollover_table",
    "imu_range_table",
    "run_index",
    "figure_estimator_comparison",
    "figure_warning_lead",
    "figure_warning_nuisance",
    "PAPER_IMU_RANGES",
    "bootstrap_ci",
    "spearman",
    "paper_view",
    "profile_view",
    "sensor_profiles",
    "timecourse_cases",
    "POSITION_LOADINGS",
    "MASS_LOADINGS",
    "MIN_CASES",
]
