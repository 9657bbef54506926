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

from testbed.metrics import METRIC_COLUMNS, TRUTH
from testbed.params import LOADINGS
from testbed.report import (POSITION_LOADINGS, alarm_table, bootstrap_ci, comparison_table,
                            figure_rms_bars, findings, paper_view, rollover_table, spearman, timecourse_cases,
                            write_report)

SPEEDS = (40.0, 60.0, 80.0, 100.0)
FULL_MASS = LOADINGS["full"].mass_kg


def synthetic(speed_sign=+1.0, turn_ratio=0.8, coverage=(0.8, 0.3)):
    rows = []
    for man in ("spiral", "dlc"):
        for load in LOADINGS:
            light = 1.0 - LOADINGS[load].mass_kg / FULL_MASS           # 0 at full, 0.79 empty
            pos = 1.0 if load in POSITION_LOADINGS else 0.0
            for spd in SPEEDS:
                rid = f"{man}-{load}-{int(spd):03d}"
                rolled = man == "dlc" and load == "upward" and spd == 100.0
                info = dict(run_id=rid, manoeuvre=man, loading=load, speed_kmh=spd, sensors="ideal", seed=0,
                            rolled_over=rolled)
                a = 0.03 + (0.0005 * spd + 0.01 * light if man == "dlc" else 0.0)
                b = 0.05 + speed_sign * 0.001 * spd + 0.05 * pos + 0.01 * light
                vals = {
                    ("kamnik2003", "llt_a"): {"rms": a, "bias": 0.001, "peak_error": 3 * a, "lag_s": 0.1},
                    ("kamnik2003", "llt_b"): {"rms": b, "bias": -0.002, "peak_error": 3 * b, "lag_s": 0.2,
                                              "coverage_90": coverage[0] if spd <= 80 else coverage[1],
                                              "turning_error_ratio": turn_ratio,
                                              "hit@0.8": float(rolled), "miss@0.8": 0.0,
                                              "false_alarm@0.8": float(load == "empty" and spd == 100.0),
                                              "lead_time_s@0.8": 0.9 if rolled else math.nan,
                                              "wheel_lift_missed": 0.0 if rolled else math.nan,
                                              "wheel_lift_delay_s": 0.1 if rolled else math.nan},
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
    assert bootstrap_ci([1.0, 2.0, 3.0]) == bootstrap_ci([1.0, 2.0, 3.0])    # seeded
    assert all(math.isnan(v) for v in bootstrap_ci([1.0]))


def test_verdicts_on_designed_table():
    f = by_key(findings(synthetic()))
    assert set(f) == {"llt_a_low_variance", "llt_a_dlc_speed_payload", "llt_b_position_vs_mass",
                      "llt_b_worse_with_speed", "llt_b_90_band", "llt_b_error_peaks_at_turns"}
    assert f["llt_a_low_variance"].verdict == "reproduced"
    assert f["llt_a_low_variance"].n_cases == 8                     # 2 manoeuvres x 4 speeds
    assert f["llt_a_dlc_speed_payload"].verdict == "reproduced"
    assert f["llt_a_dlc_speed_payload"].n_cases == 11 + 4           # loadings (speed part) + speeds (payload)
    assert f["llt_b_position_vs_mass"].verdict == "reproduced"
    assert f["llt_b_position_vs_mass"].numbers["cases_pass_without_lateral_offsets"] == "8/8"
    assert f["llt_b_worse_with_speed"].verdict == "reproduced"
    assert f["llt_b_worse_with_speed"].numbers["median_rho"] == pytest.approx(1.0)
    assert f["llt_b_90_band"].verdict == "reproduced"
    assert f["llt_b_90_band"].n_cases == 2 * 11 * 3                 # runs at <= 80 km/h
    assert f["llt_b_90_band"].numbers["median_coverage_above_80"] == pytest.approx(0.3)
    assert f["llt_b_error_peaks_at_turns"].verdict == "not reproduced"   # ratio 0.8 < 1 everywhere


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
    assert (r["hits"], r["misses"], r["false_alarms"]) == (1, 0, 2)   # empty-100 in both manoeuvres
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
    sel = v[(v.manoeuvre == "dlc") & (v.loading == "full") & (v.speed_kmh == 80) & (v.estimator == "kamnik2003")
            & (v.signal == "llt_b") & (v.metric == "rms")].iloc[0]
    assert sel["value"] == pytest.approx(0.05 + 0.08 + 0.01)       # mean of b and b + 0.02
    assert sel["n_seeds"] == 2


def test_rms_bars_mark_rollovers():
    fig = figure_rms_bars(paper_view(synthetic()), "dlc", "kamnik2003")
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert texts.count("R") == 2                                    # one rolled run, on both panels
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_write_report_files(tmp_path):
    m = synthetic()
    t = np.arange(151) / 10.0
    tc = pd.DataFrame({"time_s": t, "llt_a_true": 0.5 * np.sin(t), "llt_b_true": 0.7 * np.sin(t),
                       "kamnik2003.llt_a": 0.5 * np.sin(t) + 0.02, "kamnik2003.llt_b": 0.7 * np.sin(t - 0.2),
                       "kamnik2003.llt_b_var": 0.003, "static_ay.llt_b": 0.8 * np.sin(t)})
    cases = timecourse_cases(m)
    assert [(c["manoeuvre"], c["loading"], c["speed_kmh"]) for c in cases] == [
        ("spiral", "full", 80.0), ("spiral", "upward", 80.0), ("dlc", "full", 80.0), ("dlc", "upward", 80.0)]
    path = write_report(m, tmp_path, timecourses={c["run_id"]: tc for c in cases}, title="Synthetic",
                        failed={"dlc-half-040": "RuntimeError: boom"})
    assert path == tmp_path / "report.md"
    text = path.read_text()
    figs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert "rms_spiral_kamnik2003.png" in figs and "rms_dlc_kamnik2003.png" in figs
    assert "rms_dlc_static_ay.png" in figs
    assert {f"timecourse_{c['run_id']}.png" for c in cases} <= set(figs)
    for name in figs:
        assert (tmp_path / "figures" / name).stat().st_size > 5000       # a real PNG, not an empty file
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
