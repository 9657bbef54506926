"""The report from a synthetic tidy metrics table: files written, verdicts computed as defined.

The synthetic r.m.s. values are built so that each finding's per-case test has a known outcome
(e.g. r.m.s. LLT_B rising by 0.001 per km/h passes every "worse with speed" case), so the verdicts
are exact, not statistical.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from _report_folder import campaign_folder as _campaign_folder  # noqa: E402

from testbed.experiment.metrics import METRIC_COLUMNS, TRUTH
from testbed.report.campaign_report import (
    POSITION_LOADINGS,
    alarm_table,
    bootstrap_ci,
    comparison_table,
    figure_rms_bars,
    findings,
    paper_view,
    rollover_table,
    spearman,
    timecourse_cases,
    write_report,
)
from testbed.report.figures import SIGNAL_TITLES
from testbed.report.markdown import COMPARISON_COLUMNS
from testbed.vehicle.params import LOADINGS

SPEEDS = (40.0, 60.0, 80.0, 100.0)
FULL_MASS = LOADINGS["full"].mass_kg


def synthetic(speed_sign=+1.0, turn_ratio=0.8, coverage=(0.8, 0.3), band_halfwidth=None):
    rows = []
    for man in ("spiral", "dlc"):
        for load in LOADINGS:
            light = 1.0 - LOADINGS[load].mass_kg / FULL_MASS  # 0 at full, 0.79 empty
            pos = 1.0 if load in POSITION_LOADINGS else 0.0
            for spd in SPEEDS:
                rid = f"{man}-{load}-{int(spd):03d}"
                rolled = man == "dlc" and load == "upward" and spd == 100.0
                info = dict(
                    run_id=rid, manoeuvre=man, loading=load, speed_kmh=spd, sensors="ideal", seed=0, rolled_over=rolled
                )
                a = 0.03 + (0.0005 * spd + 0.01 * light if man == "dlc" else 0.0)
                b = 0.05 + speed_sign * 0.001 * spd + 0.05 * pos + 0.01 * light
                vals = {
                    ("kamnik2003", "llt_a"): {"rms": a, "bias": 0.001, "peak_error": 3 * a, "lag_s": 0.1},
                    ("kamnik2003", "llt_b"): {
                        "rms": b,
                        "bias": -0.002,
                        "peak_error": 3 * b,
                        "lag_s": 0.2,
                        "coverage_90": coverage[0] if spd <= 80 else coverage[1],
                        **({} if band_halfwidth is None else {"band_halfwidth_90": band_halfwidth}),
                        "turning_error_ratio": turn_ratio,
                        "hit@0.8": float(rolled),
                        "miss@0.8": 0.0,
                        "false_alarm@0.8": float(load == "empty" and spd == 100.0),
                        "lead_time_s@0.8": 0.9 if rolled else math.nan,
                        "wheel_lift_missed": 0.0 if rolled else math.nan,
                        "wheel_lift_delay_s": 0.1 if rolled else math.nan,
                    },
                    ("static_ay", "llt_b"): {"rms": 2 * b, "bias": 0.01, "peak_error": 5 * b, "lag_s": 0.0},
                    (TRUTH, "llt_b"): {"max_abs": 1.0 if rolled else 0.6, "lift_time_s": 7.0 if rolled else math.nan},
                }
                for (est, sig), ms in vals.items():
                    for metric, v in ms.items():
                        rows.append({**info, "estimator": est, "signal": sig, "metric": metric, "value": v})
    return pd.DataFrame(rows, columns=list(METRIC_COLUMNS))


def by_key(fs):
    return {f.key: f for f in fs}


def test_statistics_helpers():
    assert spearman([1, 2, 3, 4], [10, 20, 25, 100]) == pytest.approx(1.0)
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == pytest.approx(-1.0)
    # Ties take average ranks: x ranks (1.5, 1.5, 3), y ranks (1, 2, 3); centred (-.5, -.5, 1) and
    # (-1, 0, 1): rho = 1.5 / sqrt(1.5 * 2).
    assert spearman([1, 1, 2], [1, 2, 3]) == pytest.approx(1.5 / math.sqrt(1.5 * 2.0))
    assert math.isnan(spearman([1, 2], [1, 2])) and math.isnan(spearman([1, 1, 1], [1, 2, 3]))
    lo, hi = bootstrap_ci([1.0, 2.0, 3.0, 4.0, 5.0])
    assert lo < 3.0 < hi and 1.0 <= lo and hi <= 5.0
    assert bootstrap_ci([1.0, 2.0, 3.0]) == bootstrap_ci([1.0, 2.0, 3.0])  # seeded
    assert all(math.isnan(v) for v in bootstrap_ci([1.0]))


def test_verdicts_on_designed_table():
    f = by_key(findings(synthetic()))
    assert set(f) == {
        "llt_a_low_variance",
        "llt_a_dlc_speed_payload",
        "llt_b_position_vs_mass",
        "llt_b_worse_with_speed",
        "llt_b_90_band",
        "llt_b_error_peaks_at_turns",
    }
    assert f["llt_a_low_variance"].verdict == "reproduced"
    assert f["llt_a_low_variance"].n_cases == 8  # 2 manoeuvres x 4 speeds
    assert f["llt_a_dlc_speed_payload"].verdict == "reproduced"
    assert f["llt_a_dlc_speed_payload"].n_cases == 11 + 4  # loadings (speed part) + speeds (payload)
    assert f["llt_b_position_vs_mass"].verdict == "reproduced"
    assert f["llt_b_position_vs_mass"].numbers["cases_pass_without_lateral_offsets"] == "8/8"
    assert f["llt_b_worse_with_speed"].verdict == "reproduced"
    assert f["llt_b_worse_with_speed"].numbers["median_rho"] == pytest.approx(1.0)
    assert f["llt_b_90_band"].verdict == "reproduced"
    assert f["llt_b_90_band"].n_cases == 2 * 11 * 3  # runs at <= 80 km/h
    assert f["llt_b_90_band"].numbers["median_coverage_above_80"] == pytest.approx(0.3)
    assert f["llt_b_error_peaks_at_turns"].verdict == "not reproduced"  # ratio 0.8 < 1 everywhere


def test_a_band_as_wide_as_the_signal_cannot_reproduce_the_90_band_finding():
    """Coverage is judged with the band's width: the same coverage passes with a narrow band (half-width
    0.1 against a true peak of 0.6) and fails with one as wide as the signal (0.6), where it says nothing."""
    narrow = by_key(findings(synthetic(band_halfwidth=0.1)))["llt_b_90_band"]
    assert narrow.verdict == "reproduced"
    assert narrow.numbers["runs_with_a_narrow_band_up_to_80"] == 2 * 11 * 3
    wide = by_key(findings(synthetic(band_halfwidth=0.6)))["llt_b_90_band"]
    assert wide.verdict == "not reproduced"
    assert wide.numbers["runs_with_a_narrow_band_up_to_80"] == 0
    assert all("too wide" in line for line in wide.cases)


def test_verdicts_flip_and_inconclusive():
    f = by_key(findings(synthetic(speed_sign=-1.0, turn_ratio=1.5, coverage=(0.2, 0.9))))
    assert f["llt_b_worse_with_speed"].verdict == "not reproduced"
    assert f["llt_b_error_peaks_at_turns"].verdict == "reproduced"
    assert f["llt_b_90_band"].verdict == "not reproduced"
    # Two runs only: fewer than MIN_CASES = 3 cases for every finding.
    small = synthetic()
    small = small[small["run_id"].isin(["dlc-full-080", "dlc-upward-080"])]
    assert {x.verdict for x in findings(small)} == {"inconclusive"}
    # Another estimator name: inconclusive with a note.
    g = findings(synthetic(), estimator="nonexistent")
    assert all(x.verdict == "inconclusive" and "nonexistent" in x.note for x in g)


def test_tables():
    m = synthetic()
    comp = comparison_table(m)
    row = comp[(comp.manoeuvre == "dlc") & (comp.signal == "llt_b") & (comp.estimator == "kamnik2003")].iloc[0]
    expect = m[(m.manoeuvre == "dlc") & (m.signal == "llt_b") & (m.estimator == "kamnik2003") & (m.metric == "rms")]
    assert row["runs"] == 44 and row["rms_mean"] == pytest.approx(expect["value"].mean())
    assert row["rms_ci_low"] < row["rms_mean"] < row["rms_ci_high"]
    assert TRUTH not in set(comp["estimator"])
    roll = rollover_table(m).set_index("manoeuvre")
    assert roll.loc["dlc", "rolled_over"] == 1 and roll.loc["dlc", "rolled_over_runs"] == "dlc-upward-100"
    assert roll.loc["spiral", "rolled_over"] == 0
    al = alarm_table(m)
    r = al[(al.estimator == "kamnik2003") & (al.signal == "llt_b") & (al.threshold == "0.8")].iloc[0]
    assert (r["hits"], r["misses"], r["false_alarms"]) == (1, 0, 2)  # empty-100 in both manoeuvres
    assert r["lead_time_s_median"] == pytest.approx(0.9)


def test_paper_view_averages_seeds_and_prefers_ideal():
    m = synthetic()
    m2 = m.copy()
    m2["seed"] = 1
    m2["run_id"] = m2["run_id"] + "-s1"
    m2.loc[m2.metric == "rms", "value"] += 0.02
    m3 = m.copy()
    m3["sensors"] = "realistic"
    m3["value"] = 99.0
    v = paper_view(pd.concat([m, m2, m3]))
    sel = v[
        (v.manoeuvre == "dlc")
        & (v.loading == "full")
        & (v.speed_kmh == 80)
        & (v.estimator == "kamnik2003")
        & (v.signal == "llt_b")
        & (v.metric == "rms")
    ].iloc[0]
    assert sel["value"] == pytest.approx(0.05 + 0.08 + 0.01)  # mean of b and b + 0.02
    assert sel["n_seeds"] == 2


def test_rms_bars_mark_rollovers():
    fig = figure_rms_bars(paper_view(synthetic()), "dlc", "kamnik2003")
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert texts.count("R") == 2  # one rolled run, on both panels
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_write_report_files(tmp_path):
    m = synthetic()
    t = np.arange(151) / 10.0
    tc = pd.DataFrame(
        {
            "time_s": t,
            "llt_a_true": 0.5 * np.sin(t),
            "llt_b_true": 0.7 * np.sin(t),
            "kamnik2003.llt_a": 0.5 * np.sin(t) + 0.02,
            "kamnik2003.llt_b": 0.7 * np.sin(t - 0.2),
            "kamnik2003.llt_b_var": 0.003,
            "static_ay.llt_b": 0.8 * np.sin(t),
        }
    )
    cases = timecourse_cases(m)
    assert [(c["manoeuvre"], c["loading"], c["speed_kmh"]) for c in cases] == [
        ("spiral", "full", 80.0),
        ("spiral", "upward", 80.0),
        ("dlc", "full", 80.0),
        ("dlc", "upward", 80.0),
    ]
    path = write_report(
        m,
        tmp_path,
        timecourses={c["run_id"]: tc for c in cases},
        title="Synthetic",
        failed={"dlc-half-040": "RuntimeError: boom"},
    )
    assert path == tmp_path / "report.md"
    text = path.read_text()
    figs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "rms_spiral_kamnik2003.png" in figs and "rms_dlc_kamnik2003.png" in figs
    assert "rms_dlc_static_ay.png" in figs
    assert {f"timecourse_{c['run_id']}.png" for c in cases} <= set(figs)
    for name in figs:
        assert (tmp_path / "figures" / name).stat().st_size > 5000  # a real PNG, not an empty file
        assert f"figures/{name}" in text
    assert text.count("**Verdict: ") == 6
    assert "**Verdict: reproduced** (8 of 8 cases pass)" in text
    assert "**Verdict: not reproduced**" in text
    assert "dlc-half-040" in text and "RuntimeError: boom" in text
    assert not list(tmp_path.glob("*.tmp-*")) and not list((tmp_path / "figures").glob("*.tmp-*"))


def test_report_rejects_non_tidy_table(tmp_path):
    with pytest.raises(ValueError, match="lacks column 'metric'"):
        write_report(synthetic().drop(columns="metric"), tmp_path)


def test_report_of_a_campaign_where_every_run_failed(tmp_path):
    empty = pd.DataFrame(columns=list(METRIC_COLUMNS))
    path = write_report(empty, tmp_path, failed={"dlc-full-080": "ValueError: bad samples"})
    text = path.read_text()
    assert "0 completed runs" in text and "dlc-full-080" in text and "ValueError: bad samples" in text
    assert text.count("**Verdict: inconclusive**") == 6


# --------------------------------------------------------------------------------------------------
# From a tiny synthetic campaign folder: warning figures and tables, IMU ranges, "R" marks
# --------------------------------------------------------------------------------------------------


def test_report_from_campaign_folder_has_warning_and_imu_sections(tmp_path):
    from testbed.experiment.campaign import collect_metrics, load_summaries, load_timecourses
    from testbed.experiment.warning_eval import campaign_warnings
    from testbed.report.campaign_report import (
        PAPER_IMU_RANGES,
        figure_warning_lead,
        figure_warning_nuisance,
        imu_range_table,
    )

    ids = _campaign_folder(tmp_path)
    metrics = collect_metrics(tmp_path, ids)
    tcs, sums = load_timecourses(tmp_path, ids), load_summaries(tmp_path, ids)
    assert set(tcs) == set(sums) == set(ids)
    path = write_report(metrics, tmp_path, timecourses=tcs, summaries=sums, title="Folder")
    text = path.read_text()
    figs = {p.name for p in (tmp_path / "figures").glob("*.png")}
    for man in ("spiral", "dlc"):
        for kind in ("lead", "nuisance", "tradeoff"):
            assert f"warning_{kind}_{man}_ideal.png" in figs
    for name in figs:
        assert (tmp_path / "figures" / name).stat().st_size > 5000 and f"figures/{name}" in text
    assert "## Rollover warning" in text and "### Best operating point" in text
    # the ceiling: a perfect 2 s predictor warns each manoeuvre's one lift (8.0 s, where the ramp reaches 1) and its
    # two-wheeling (8.2 s) ≥ 1 s ahead at θ = 1.00, and none of the 3 runs without a lift (peaks 0.52, 0.60) alarms
    ceiling = text[text.index("### The ceiling: a perfect predictor on these runs") :]
    rows = [r for r in ceiling.splitlines() if r.startswith("| ideal |")][:2]
    assert rows == [f"| ideal | {man} | 1.00 | yes | no | 4 | 1 | 1 | 1 | 1 | 3 | 0 |" for man in ("spiral", "dlc")]
    assert "### Warnings at θ = 0.8 and 0.9" in text
    # every estimator in the θ = 0.8 / 0.9 table, both thresholds
    sec = text.split("### Warnings at θ = 0.8 and 0.9")[1].split("## Trailer IMU")[0]
    for est in ("kamnik2003", "static_ay"):
        assert f"| {est} | llt_b | rollover | 0.80 |" in sec and f"| {est} | llt_b | rollover | 0.90 |" in sec
    assert "| kamnik2003 | llt_a | rollover | 0.80 |" in sec and "| static_ay | llt_a |" not in sec
    # kamnik2003 LLT_B at 0.8: the two rolled runs warned 0.1 s before truth reaches 0.8 at 6.4 s
    w = campaign_warnings(metrics, tcs, sums)
    rows = w[
        (w.estimator == "kamnik2003") & (w.signal == "llt_b") & (w.event == "rollover") & np.isclose(w.threshold, 0.8)
    ]
    assert len(rows) == 2 and set(rows.manoeuvre) == {"spiral", "dlc"}  # one row per manoeuvre, never pooled
    assert tuple(rows[["runs", "hits", "misses", "false_alarms"]].sum()) == (8, 2, 0, 0)
    r = rows[rows.hits > 0].iloc[0]
    assert r["lead_s_median"] == pytest.approx(8.5 - 6.3)
    # static_ay (+0.1 bias): the 100 km/h full-load runs (true peak 0.6, safe) cross 0.6 and 0.7
    r = w[
        (w.estimator == "static_ay")
        & (w.signal == "llt_b")
        & (w.event == "trailer_wheel_lift")
        & np.isclose(w.threshold, 0.7)
    ][["false_alarms", "false_alarms_safe", "nuisance_alarms", "nuisance_alarms_safe"]].sum()
    assert tuple(r) == (2, 2, 2, 2)
    # IMU ranges: the old-format run is left out; roll rate up to 3 + 4 = 7 deg/s exceeds the paper's
    imu = imu_range_table(metrics, sums).set_index(["manoeuvre", "speed_kmh"])
    assert imu.loc[("spiral", 60.0), "runs"] == 1 and imu.loc[("dlc", 60.0), "runs"] == 2
    assert imu.loc[("dlc", 100.0), "roll_rate_dps_max"] == pytest.approx(7.0)
    assert imu.loc[("dlc", 100.0), "ay_g_max"] == pytest.approx(0.3)
    assert list(imu.reset_index()["manoeuvre"]) == ["spiral", "spiral", "dlc", "dlc"]  # paper order
    assert PAPER_IMU_RANGES["roll_rate_dps"] == (-4.0, 4.0) and PAPER_IMU_RANGES["ay_g"] == (-0.4, 0.4)
    assert "paper (Kamnik et al. 2003)" in text and "| ±0.1 | ±0.4 | ≈ 1 | ±4 |" in text
    assert "Roll rates exceed the paper's ±4 deg/s (up to 7.0 deg/s here)" in text
    assert 'section "Scale against the paper" of docs/paper-campaign.md' in text
    # the r.m.s. bars mark the rolled-over run (dlc upward 100 km/h) on both panels
    fig = figure_rms_bars(paper_view(metrics), "dlc", "kamnik2003")
    assert [t.get_text() for ax in fig.axes for t in ax.texts].count("R") == 2
    import matplotlib.pyplot as plt

    plt.close(fig)
    # one line per estimator and signal in the warning figures, LLT_B solid and LLT_A dashed
    sub = campaign_warnings(metrics, tcs, sums, manoeuvre="dlc")
    for fn in (figure_warning_lead, figure_warning_nuisance):
        fig = fn(sub, "dlc")
        styles = {
            (line.get_label(), line.get_linestyle())
            for line in fig.axes[0].get_lines()
            if not line.get_label().startswith("_")
        }
        assert styles == {("kamnik2003 LLT_B", "-"), ("kamnik2003 LLT_A", "--"), ("static_ay LLT_B", "-")}
        plt.close(fig)


def test_report_without_summaries_has_no_imu_table_but_warnings(tmp_path):
    ids = _campaign_folder(tmp_path)
    from testbed.experiment.campaign import collect_metrics, load_timecourses

    metrics = collect_metrics(tmp_path, ids)
    text = write_report(metrics, tmp_path, timecourses=load_timecourses(tmp_path, ids)).read_text()
    assert "has `imu_ranges`" in text and "### Best operating point" in text
    assert "| trailer_wheel_lift |" not in text  # no summaries: no events, the threshold view only


# --------------------------------------------------------------------------------------------------
# Both sensor profiles, any set of estimators, the figure defects, the per-run index
# --------------------------------------------------------------------------------------------------
def test_rms_bars_one_row_per_profile_no_empty_panel_legend_below(two_profiles):
    import matplotlib.pyplot as plt

    from testbed.report.views import profile_view

    _, _, metrics, *_ = two_profiles
    view = profile_view(metrics)
    assert list(pd.unique(view["sensors"])) == ["ideal", "realistic"]
    for est, signals in (("kamnik2003", ("llt_a", "llt_b")), ("static_ay", ("llt_b",)), ("lowpass_ay", ("llt_b",))):
        fig = figure_rms_bars(view, "dlc", est)
        # an estimator without LLT_A gets no LLT_A panel (the empty roll_plane_kf panel of before)
        assert [ax.get_title() for ax in fig.axes] == [
            f"{SIGNAL_TITLES[s]}, {p} sensors" for p in ("ideal", "realistic") for s in signals
        ]
        assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
        leg = fig.legends[0]
        labels = [t.get_text() for t in leg.get_texts()]
        assert labels == ["60 km/h", "100 km/h"]
        colours = {tuple(h.get_facecolor()) for h in leg.legend_handles}
        assert len(colours) == 2  # one swatch per speed, each its own colour
        # the legend sits below every panel (and its tick labels): it cannot hide a bar
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        below = min(ax.get_tightbbox(renderer).y0 for ax in fig.axes)
        assert leg.get_window_extent(renderer).y1 <= below + 1.0
        # "R" over the rolled-over run (dlc upward 100 km/h) in every panel, once per profile and signal
        assert [t.get_text() for ax in fig.axes for t in ax.texts].count("R") == 2 * len(signals)
        assert "rows: ideal sensors, realistic sensors" in fig._suptitle.get_text()
        plt.close(fig)


def test_estimator_comparison_figure_draws_the_comparison_table(two_profiles):
    import matplotlib.pyplot as plt
    from _report_folder import REALISTIC_BIAS

    from testbed.report.figures import figure_estimator_comparison

    _, _, metrics, *_ = two_profiles
    table = comparison_table(metrics)
    ests = ["kamnik2003", "lowpass_ay", "static_ay"]
    fig = figure_estimator_comparison(table, "dlc", ests, ["ideal", "realistic"])
    assert [ax.get_title() for ax in fig.axes] == ["LLT_A (tractor)", "LLT_B (trailer)"]
    for ax, sig in zip(fig.axes, ("llt_a", "llt_b")):
        sub = table[(table.manoeuvre == "dlc") & (table.signal == sig)]
        shown = [e for e in ests if e in set(sub.estimator)]
        assert [t.get_text() for t in ax.get_xticklabels()] == shown
        heights = sorted(round(p.get_height(), 9) for p in ax.patches)
        assert heights == sorted(round(v, 9) for v in sub["rms_mean"])  # one bar per estimator and profile
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["ideal sensors", "realistic sensors"]
    plt.close(fig)
    # the numbers behind it: the realistic profile moves kamnik2003 only (by construction + 0.08, and
    # rms(e + 0.08) >= 0.08 while the lag error e stays <= 0.1 s x 1/8 per s = 0.0125)
    t = table[(table.manoeuvre == "dlc") & (table.signal == "llt_b")].set_index(["estimator", "sensors"])
    assert t.loc[("kamnik2003", "realistic"), "rms_mean"] - t.loc[("kamnik2003", "ideal"), "rms_mean"] > (
        REALISTIC_BIAS - 0.0125 - 1e-9
    )
    for est in ("static_ay", "lowpass_ay"):
        assert t.loc[(est, "realistic"), "rms_mean"] == pytest.approx(t.loc[(est, "ideal"), "rms_mean"], abs=1e-12)


def test_every_caption_names_its_sensor_profile(two_profiles):
    import re

    out, ids, _, tcs, _, text, _ = two_profiles
    figs = re.findall(r"^!\[([^\]]*)\]\(figures/([^)]+)\)$", text, flags=re.M)  # (caption, name)
    names = {name for _, name in figs}
    for caption, name in figs:
        assert "ideal" in caption or "realistic" in caption, caption
        assert f"\n*{caption}*\n" in text  # the caption is printed under the figure too
        assert (out / "figures" / name).stat().st_size > 5000
    for man in ("spiral", "dlc"):
        assert f"compare_{man}.png" in names
        for prof in ("ideal", "realistic"):
            for kind in ("lead", "nuisance", "tradeoff"):
                assert f"warning_{kind}_{man}_{prof}.png" in names
    for est in ("kamnik2003", "static_ay", "lowpass_ay"):  # the plug-in too: nothing is fixed to three names
        assert {f"rms_spiral_{est}.png", f"rms_dlc_{est}.png"} <= names
    # a realistic run's time course says so (the smoke report captioned it as if ideal)
    tc = {name: cap for cap, name in figs if name.startswith("timecourse_")}
    assert len(tc) == 8  # 2 manoeuvres x {full, upward} x 2 profiles
    for name, cap in tc.items():
        prof = "realistic" if name.endswith("-realistic.png") else "ideal"
        assert f"{prof} sensors" in cap and ("realistic" not in cap) == (prof == "ideal")
    assert re.search(r"\| realistic \| dlc \| kamnik2003 \| llt_b \| rollover \| 0\.80 \|", text)
    assert "were run on different manoeuvre × loading" not in text  # both profiles ran the same cases
    # kamnik2003 LLT_B reaches 0.8 at 6.3 s with ideal sensors and, biased by +0.08, at 5.7 s with
    # realistic ones: lead before the rollover at 8.5 s 2.2 s and 2.8 s
    sec = text.split("### Warnings at θ = 0.8 and 0.9")[1].split("## Trailer IMU")[0]
    row = {  # the manoeuvre whose runs roll over (each manoeuvre has its own row)
        p: next(
            r
            for r in sec.splitlines()
            if r.startswith(f"| {p} | ")
            and "| kamnik2003 | llt_b | rollover | 0.80 |" in r
            and r.split(" | ")[-2][:1].isdigit()
        )
        for p in ("ideal", "realistic")
    }
    assert row["ideal"].split(" | ")[-2] == "2.200" and row["realistic"].split(" | ")[-2] == "2.800"


def test_run_index_has_events_and_key_errors(two_profiles):
    from testbed.report.tables import run_index

    _, ids, metrics, _, sums, *_ = two_profiles
    idx = run_index(metrics, sums, estimators=["kamnik2003", "static_ay", "lowpass_ay"]).set_index("run_id")
    assert list(idx.index) == ids
    assert [c for c in idx.columns if c.startswith("rms:")] == [
        "rms:kamnik2003:llt_a",
        "rms:kamnik2003:llt_b",
        "rms:static_ay:llt_b",  # static_ay has no LLT_A column: no estimate
        "rms:lowpass_ay:llt_b",
    ]
    r = idx.loc["dlc-upward-100-realistic"]
    assert (r["trailer_wheel_lift_s"], r["rollover_s"]) == (8.0, 8.5)
    assert r["other_events"] == "two_wheeling_start 8.20"  # phases left out
    assert math.isnan(idx.loc["dlc-full-060", "rollover_s"]) and idx.loc["dlc-full-060", "other_events"] == ""
    old = idx.loc["spiral-full-060"]  # the old-format summary: no events
    assert math.isnan(old["trailer_wheel_lift_s"]) and old["sensors"] == "ideal"
    m = metrics[(metrics.metric == "rms") & (metrics.run_id == "dlc-upward-100-realistic")].set_index(
        ["estimator", "signal"]
    )["value"]
    assert r["rms:kamnik2003:llt_b"] == pytest.approx(float(m[("kamnik2003", "llt_b")]), rel=1e-12)
    assert r["rms:lowpass_ay:llt_b"] == pytest.approx(float(m[("lowpass_ay", "llt_b")]), rel=1e-12)


def test_timecourse_legend_lists_each_estimator_once_below_the_panels(two_profiles):
    import matplotlib.pyplot as plt

    from testbed.report.figures import figure_timecourse

    tcs = two_profiles[3]
    fig = figure_timecourse(tcs["dlc-upward-100-realistic"], "t", ["kamnik2003", "lowpass_ay", "static_ay"])
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
    leg = fig.legends[0]
    # static_ay and lowpass_ay estimate LLT_B only, kamnik2003 both: each listed once, in the report's order
    assert [t.get_text() for t in leg.get_texts()] == ["actual", "kamnik2003", "lowpass_ay", "static_ay"]
    lines = {ln.get_label(): ln.get_color() for ax in fig.axes for ln in ax.get_lines()}
    assert len(set(lines.values())) == 4  # one colour per estimator (and black truth), the same in both panels
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    assert leg.get_window_extent(r).y1 <= min(ax.get_tightbbox(r).y0 for ax in fig.axes) + 1.0
    plt.close(fig)


def test_warning_figures_draw_a_predicted_llt_b_dotted(two_profiles):
    import matplotlib.pyplot as plt

    from testbed.experiment.warning_eval import evaluate_warnings
    from testbed.report.figures import figure_warning_lead

    _, ids, _, tcs, sums, text, _ = two_profiles
    dlc_ideal = [r for r in ids if r.startswith("dlc-") and not r.endswith("-realistic")]
    fig = figure_warning_lead(evaluate_warnings(tcs, sums, run_ids=dlc_ideal), "dlc", sensors="ideal")
    styles = {(ln.get_label(), ln.get_linestyle()) for ln in fig.axes[0].get_lines() if ln.get_label()[0] != "_"}
    assert ("lowpass_ay LLT_B predicted", ":") in styles and ("lowpass_ay LLT_B", "-") in styles
    assert "dotted LLT_B predicted" in fig._suptitle.get_text() and "ideal sensors" in fig._suptitle.get_text()
    plt.close(fig)
    # the prediction, 0.5 s ahead of lowpass_ay's own LLT_B (0.3 s ahead of the truth, + 0.03), reaches
    # 0.8 at 5.4 s: 3.1 s before the rollover at 8.5 s (its LLT_B: 5.9 s, 2.6 s before)
    sec = text.split("### Warnings at θ = 0.8 and 0.9")[1].split("## Trailer IMU")[0]
    for sig, lead in (("llt_b_pred", "3.100"), ("llt_b", "2.600")):
        row = next(
            r for r in sec.splitlines() if r.startswith(f"| ideal | dlc | lowpass_ay | {sig} | rollover | 0.80 |")
        )
        assert row.split(" | ")[-2] == lead, row


def test_unpaired_profiles_are_said_to_be_unpaired(two_profiles):
    from testbed.report.estimator_sections import _paired

    metrics = two_profiles[2]
    assert _paired(metrics, ["ideal", "realistic"]) and _paired(metrics, ["ideal"])
    # as in the smoke campaign: one loading with ideal sensors, another with realistic ones
    smoke_like = metrics[
        ((metrics.sensors == "ideal") & (metrics.loading == "full"))
        | ((metrics.sensors == "realistic") & (metrics.loading == "upward"))
    ]
    assert not _paired(smoke_like, ["ideal", "realistic"])


def test_comparison_table_gives_runs_scored_over_runs_and_the_valid_fraction_beside_the_rms():
    # issue 20: a mean r.m.s. that silently uses 43 of 44 runs must say so, and every r.m.s. its valid fraction
    rows = []
    for k, (rms, valid) in enumerate([(0.1, 0.9), (0.3, 0.5), (math.nan, 0.0)]):
        info = {"run_id": f"dlc-full-0{k}0", "manoeuvre": "dlc", "loading": "full", "speed_kmh": 80.0}
        info.update({"sensors": "ideal", "seed": 0, "rolled_over": False, "estimator": "est", "signal": "llt_b"})
        rows += [{**info, "metric": "rms", "value": rms}, {**info, "metric": "valid_fraction", "value": valid}]
        rows += [{**info, "metric": "rms_valid_only", "value": rms / 2}]
    t = comparison_table(pd.DataFrame(rows))
    r = t.iloc[0]
    assert (r["runs_scored"], r["runs_total"], r["scored"]) == (2, 3, "2/3")
    assert r["rms_mean"] == pytest.approx(0.2)
    assert r["valid_fraction_mean"] == pytest.approx((0.9 + 0.5 + 0.0) / 3)
    assert r["rms_valid_only_mean"] == pytest.approx(0.1)
    assert {"scored", "valid_fraction_mean"} <= {c for c, _ in COMPARISON_COLUMNS}


def test_a_time_course_marks_every_event_of_its_run():
    """Issue 21, figures an engineer can trust: wheel lift, two-wheeling and rollover as vertical lines, each
    kind once in the legend; the manoeuvre's phases are not events of the vehicle."""
    import matplotlib

    matplotlib.use("Agg")
    from testbed.report.figures import EVENT_STYLES, figure_timecourse

    t = np.linspace(0.0, 10.0, 101)
    tc = pd.DataFrame({"time_s": t, "llt_a_true": 0.05 * t, "llt_b_true": 0.09 * t, "static_ay.llt_b": 0.08 * t})
    events = {"trailer_wheel_lift": [6.0, 8.0], "two_wheeling_start": [8.5], "rollover": [9.5], "manoeuvre_end": [9.0]}
    fig = figure_timecourse(tc, "t", ["static_ay"], events=events)
    for ax in fig.axes:
        xs = sorted(ln.get_xdata()[0] for ln in ax.get_lines() if ln.get_label().replace(" ", "_") in EVENT_STYLES)
        assert xs == [6.0, 8.0, 8.5, 9.5]
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert labels.count("trailer wheel lift") == 1 and "rollover" in labels and "manoeuvre end" not in labels


def test_a_bar_without_a_valid_estimate_says_no_estimate():
    """Issue 21: an estimator that ran but gave no finite r.m.s. is drawn as "no estimate", not left out."""
    import matplotlib

    matplotlib.use("Agg")
    from testbed.report.figures import figure_estimator_comparison

    rows = [
        {
            "sensors": "ideal",
            "manoeuvre": "dlc",
            "signal": "llt_b",
            "estimator": e,
            "rms_mean": v,
            "rms_ci_low": math.nan,
            "rms_ci_high": math.nan,
        }
        for e, v in (("kamnik2003", 0.1), ("broken", math.nan))
    ]
    fig = figure_estimator_comparison(pd.DataFrame(rows), "dlc", ["kamnik2003", "broken"], ["ideal"])
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["kamnik2003", "broken"]
    assert "no estimate" in [t.get_text() for t in ax.texts]


def test_lead_curves_say_how_many_warned_occurrences_each_point_rests_on(two_profiles):
    """Issue 21: beside the median lead, the number of warned occurrences it is the median of."""
    import matplotlib

    matplotlib.use("Agg")
    from testbed.experiment.warning_eval import evaluate_warnings
    from testbed.report.figures import figure_warning_lead

    metrics, timecourses, summaries = two_profiles[2:5]
    runs = metrics.drop_duplicates("run_id")
    mans = dict(zip(runs["run_id"], runs["manoeuvre"]))
    table = evaluate_warnings(timecourses, summaries, manoeuvres=mans)
    man = next(m for m in ("dlc", "spiral") if m in set(table["manoeuvre"]))
    fig = figure_warning_lead(table[table["manoeuvre"] == man], man)
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any(t.isdigit() for t in texts), texts
    assert any("n: warned" in ax.get_title() for ax in fig.axes)


def test_rms_figures_of_a_manoeuvre_share_one_y_range_per_signal(two_profiles):
    """Issue 21: the r.m.s. figures of different estimators read against each other: one y range per signal."""
    import matplotlib

    matplotlib.use("Agg")
    from testbed.report.figures import figure_rms_bars
    from testbed.report.views import profile_view

    view = profile_view(two_profiles[2])
    man = "dlc"
    rms = view[(view["manoeuvre"] == man) & (view["metric"] == "rms") & (view["signal"] == "llt_b")]
    top = float(np.nanmax(rms["value"].to_numpy(float)))
    ests = sorted(set(rms["estimator"]))
    assert len(ests) >= 2
    tops = set()
    for est in ests:
        sub = view[(view["manoeuvre"] == man) & (view["estimator"] == est) & (view["metric"] == "rms")]
        fig = figure_rms_bars(sub, man, est, y_top={"llt_b": top})
        ax = next(a for a in fig.axes if a.get_title().startswith("LLT_B"))
        tops.add(round(ax.get_ylim()[1], 9))
    assert tops == {round(top * 1.15, 9)}


def test_a_time_course_draws_the_shown_estimators_alarms():
    """Issue 21: the alarms of each estimator at its operating point, as bars in its colour, in the panel of
    the signal it warns on, named with the signal and θ in the legend."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.colors import to_hex

    from testbed.colours import estimator_colour
    from testbed.report.figures import figure_timecourse

    t = np.linspace(0.0, 10.0, 101)
    tc = pd.DataFrame({"time_s": t, "llt_a_true": 0.05 * t, "llt_b_true": 0.09 * t, "static_ay.llt_b": 0.08 * t})
    fig = figure_timecourse(tc, "t", ["static_ay"], alarms={"static_ay": ("llt_b", 0.5, [(6.3, 10.0)])})
    bottom = fig.axes[1]
    bars = [c for c in bottom.collections if c.get_label().startswith("static_ay alarm")]
    assert len(bars) == 1 and to_hex(bars[0].get_colors()[0]) == estimator_colour("static_ay")
    assert not [c for c in fig.axes[0].collections if c.get_label().startswith("static_ay alarm")]
    labels = [x.get_text() for lg in fig.legends for x in lg.get_texts()]
    assert "static_ay alarm (llt_b ≥ 0.50)" in labels
