"""The rollover-warning threshold sweep (testbed.experiment.warning_eval) on synthetic runs with known crossings.

Runs at 10 Hz over 10 s, sample k at t = k / 10 s. Truths are built from k / 100, so a ramp crosses
θ = k / 100 exactly at sample k (the grid's thresholds are the same doubles):

- ``lift``: true LLT_B = k / 100 (crosses θ at 10 θ s); trailer wheel lift at 9.5 s, rollover at 9.9 s.
- ``safe``: true LLT_B = 0.3 sin(t) (max 0.3: a clearly safe run), no event.
- ``near``: true LLT_B = min(k, 85) / 100 (crosses θ ≤ 0.85, max 0.85: not safe), no event.

Estimators (LLT_B): ``early`` = truth 0.3 s ahead ((k + 3) / 100, clipped at 1; in ``safe`` a spike to
0.95 flagged invalid, which must be ignored); ``never`` = 0.45 truth (never reaches 0.5); ``noisy`` =
truth, but in ``safe`` a valid spike to 0.85 at 4 s (a nuisance alarm in a safe run). Only ``early``
estimates LLT_A (= its LLT_B / 2; true LLT_A = true LLT_B / 2).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from _synthetic_run import InlineExecutor  # noqa: E402

from testbed.experiment.campaign import load_summaries, load_timecourses, parse_campaign, run_campaign, timecourse_frame
from testbed.experiment.config import RunConfig, RunResult
from testbed.experiment.warning_eval import (
    BEST_COLUMNS,
    EVENTS,
    HIT_WINDOW_S,
    NUISANCE_BUDGET_PER_RUN,
    THRESHOLDS,
    WARNING_COLUMNS,
    alarm_episodes,
    best_operating_points,
    campaign_warnings,
    controlled_runs,
    evaluate_warnings,
    event_occurrences,
    event_times,
    first_crossings,
    primary_runs,
    timecourse_estimators,
    warnings_at,
)

K = np.arange(101)
T = K / 10.0


def _tc(truth_b, est_b: dict, valid_b: dict | None = None, early_a=None) -> pd.DataFrame:
    cols = {"time_s": T, "llt_a_true": truth_b / 2, "llt_b_true": truth_b}
    for name, y in est_b.items():
        cols[f"{name}.llt_a"] = early_a if (name == "early" and early_a is not None) else np.full(T.size, np.nan)
        cols[f"{name}.llt_a_var"] = np.full(T.size, np.nan)
        cols[f"{name}.llt_a_valid"] = np.ones(T.size, dtype=np.int8)
        cols[f"{name}.llt_b"] = y
        cols[f"{name}.llt_b_var"] = np.full(T.size, 0.01)
        cols[f"{name}.llt_b_valid"] = (valid_b or {}).get(name, np.ones(T.size, dtype=np.int8))
    return pd.DataFrame(cols)


def synthetic_runs():
    lift = K / 100.0
    early = np.minimum(K + 3, 100) / 100.0
    tcs, sums = {}, {}
    tcs["lift"] = _tc(lift, {"early": early, "never": 0.45 * lift, "noisy": lift.copy()}, early_a=early / 2)
    sums["lift"] = {
        "rolled_over": True,
        "rollover_time_s": 9.9,
        "events": [
            {"kind": "drive_axle_lift", "time_s": 9.7, "unit": "tractor", "detail": ""},
            {"kind": "trailer_wheel_lift", "time_s": 9.6, "unit": "trailer", "detail": "later wheel"},
            {"kind": "trailer_wheel_lift", "time_s": 9.5, "unit": "trailer", "detail": "first wheel"},
            {"kind": "rollover", "time_s": 9.9, "unit": "trailer", "detail": ""},
        ],
    }

    safe = 0.3 * np.sin(T)
    spike = safe.copy()
    spike[20] = 0.95
    invalid = np.ones(T.size, dtype=np.int8)
    invalid[20] = 0
    nuisance = safe.copy()
    nuisance[40] = 0.85
    tcs["safe"] = _tc(
        safe, {"early": spike, "never": 0.45 * safe, "noisy": nuisance}, {"early": invalid}, early_a=spike / 2
    )
    sums["safe"] = {"rolled_over": False, "rollover_time_s": None, "events": []}

    near = np.minimum(K, 85) / 100.0
    tcs["near"] = _tc(
        near,
        {"early": np.minimum(K + 3, 88) / 100.0, "never": 0.45 * near, "noisy": near.copy()},
        early_a=np.minimum(K + 3, 88) / 200.0,
    )
    sums["near"] = {"rolled_over": False, "rollover_time_s": None, "events": []}
    return tcs, sums


def row(table, est, sig, event, thr):
    r = table[
        (table.estimator == est) & (table.signal == sig) & (table.event == event) & np.isclose(table.threshold, thr)
    ]
    assert len(r) == 1, (est, sig, event, thr)
    return r.iloc[0]


def counts(r):
    return int(r["runs"]), int(r["hits"]), int(r["misses"]), int(r["false_alarms"]), int(r["false_alarms_safe"])


def test_threshold_grid_and_columns():
    assert THRESHOLDS[0] == 0.2 and THRESHOLDS[-1] == 0.99 and len(THRESHOLDS) == 80
    assert 0.8 in THRESHOLDS and 0.9 in THRESHOLDS
    assert np.all(np.diff(THRESHOLDS) > 0) and np.max(np.diff(THRESHOLDS)) <= 0.02 + 1e-12
    tcs, sums = synthetic_runs()
    w = evaluate_warnings(tcs, sums)
    assert list(w.columns)[:12] == [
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
    ]
    assert list(w.columns) == list(WARNING_COLUMNS) and WARNING_COLUMNS[12] == "false_alarms_safe"
    assert sorted(set(w.threshold)) == list(THRESHOLDS)
    assert set(w.event) == set(EVENTS)
    # early estimates LLT_A too; the others' LLT_A is all nan: no rows.
    assert set(zip(w.estimator, w.signal)) == {
        ("early", "llt_a"),
        ("early", "llt_b"),
        ("never", "llt_b"),
        ("noisy", "llt_b"),
    }
    assert len(w) == 4 * 4 * 80
    assert timecourse_estimators(tcs["lift"]) == ["early", "never", "noisy"]


def test_llt_threshold_view():
    w = evaluate_warnings(*synthetic_runs())
    r = row(w, "early", "llt_b", "llt_threshold", 0.8)
    assert counts(r) == (3, 2, 0, 0, 0)  # lift and near: hits 0.3 s early; safe: invalid spike ignored
    assert r["lead_s_median"] == pytest.approx(0.3) and r["lead_s_min"] == pytest.approx(0.3)
    r = row(w, "early", "llt_b", "llt_threshold", 0.87)
    assert counts(r) == (3, 1, 0, 1, 0)  # near: estimate reaches 0.88, its truth only 0.85 (not safe)
    r = row(w, "never", "llt_b", "llt_threshold", 0.8)
    assert counts(r) == (3, 0, 2, 0, 0) and math.isnan(r["lead_s_median"]) and math.isnan(r["lead_s_min"])
    r = row(w, "noisy", "llt_b", "llt_threshold", 0.8)
    assert counts(r) == (3, 2, 0, 1, 1)  # the valid spike in the safe run
    assert r["lead_s_median"] == pytest.approx(0.0)
    r = row(w, "noisy", "llt_b", "llt_threshold", 0.86)
    assert counts(r) == (3, 1, 0, 0, 0)  # spike 0.85 < 0.86; near's truth 0.85 < 0.86 too
    r = row(w, "early", "llt_a", "llt_threshold", 0.5)  # LLT_A = LLT_B / 2 reaches 0.5 only in lift
    assert counts(r) == (3, 1, 0, 0, 0) and r["lead_s_median"] == pytest.approx(0.3)


def test_event_prediction_views():
    w = evaluate_warnings(*synthetic_runs())
    r = row(w, "early", "llt_b", "trailer_wheel_lift", 0.8)
    assert counts(r) == (3, 1, 0, 1, 0)  # near crosses 0.8 without a lift: nuisance, not a safe run
    assert r["lead_s_median"] == pytest.approx(9.5 - 7.7) and r["lead_s_min"] == pytest.approx(1.8)
    r = row(w, "early", "llt_b", "rollover", 0.8)
    assert counts(r) == (3, 1, 0, 1, 0) and r["lead_s_median"] == pytest.approx(9.9 - 7.7)
    # At 0.99 the estimate crosses at 9.6 s: after the lift (9.5 s, a miss) but before the rollover.
    r = row(w, "early", "llt_b", "trailer_wheel_lift", 0.99)
    assert counts(r) == (3, 0, 1, 0, 0) and math.isnan(r["lead_s_median"])
    r = row(w, "early", "llt_b", "rollover", 0.99)
    assert counts(r) == (3, 1, 0, 0, 0) and r["lead_s_median"] == pytest.approx(0.3)
    r = row(w, "never", "llt_b", "rollover", 0.5)
    assert counts(r) == (3, 0, 1, 0, 0)
    r = row(w, "noisy", "llt_b", "trailer_wheel_lift", 0.8)
    assert counts(r) == (3, 1, 0, 2, 1) and r["lead_s_median"] == pytest.approx(1.5)
    r = row(w, "noisy", "llt_b", "trailer_wheel_lift", 0.96)
    assert counts(r) == (3, 0, 1, 0, 0)  # truth-exact estimate crosses 0.96 at 9.6 s > 9.5 s


def test_best_operating_point_and_table_at_thresholds():
    w = evaluate_warnings(*synthetic_runs())
    best = best_operating_points(w)
    assert list(best.columns) == list(BEST_COLUMNS)
    b = best.set_index(["estimator", "signal", "event"])
    # early: near's nuisance alarm (it crosses θ ≤ 0.88 without a lift) is over the budget of 0.1 per run
    # (3 runs: none allowed) up to 0.88; the lift is warned up to 0.98: the lowest θ in the budget, 0.89,
    # has the longest lead (9.5 − 8.6 s)
    r = b.loc[("early", "llt_b", "trailer_wheel_lift")]
    assert r["threshold"] == pytest.approx(0.89) and r["nuisance_budget"] == pytest.approx(NUISANCE_BUDGET_PER_RUN)
    assert r["budget_met"] and not r["at_sweep_edge"] and r["hits"] == 1 and r["nuisance_alarms"] == 0
    assert r["lead_s_median"] == pytest.approx(0.9)
    # never = 0.45 truth: warns of the rollover from θ 0.20 (5.4 s ahead) to 0.45; near raises it up to 0.38
    r = b.loc[("never", "llt_b", "rollover")]
    assert r["threshold"] == pytest.approx(0.39) and r["hits"] == 1 and r["lead_s_median"] == pytest.approx(1.2)
    at = warnings_at(w)
    assert sorted(set(at.threshold)) == [0.8, 0.9] and len(at) == 4 * 4 * 2


def test_best_operating_point_on_the_sweeps_edge_is_flagged():
    tcs, sums = synthetic_runs()
    # the lift run alone: early's alarm from θ = 0.20 on (1.7 s) stays on to the lift, no nuisance anywhere,
    # so the longest lead in the budget is at the sweep's lowest θ: flagged
    b = best_operating_points(evaluate_warnings({"lift": tcs["lift"]}, {"lift": sums["lift"]}))
    r = b.set_index(["estimator", "signal", "event"]).loc[("early", "llt_b", "trailer_wheel_lift")]
    assert r["threshold"] == pytest.approx(min(THRESHOLDS)) and r["at_sweep_edge"] and r["budget_met"]
    assert r["lead_s_median"] == pytest.approx(9.5 - 1.7)
    # the safe run alone on a short sweep: noisy's valid spike (0.85) is a nuisance at every θ, the budget
    # is never met; the fewest nuisance alarms at the highest θ, flagged too
    w = evaluate_warnings({"safe": tcs["safe"]}, {"safe": sums["safe"]}, thresholds=[0.5, 0.6, 0.7, 0.8])
    r = best_operating_points(w).set_index(["estimator", "signal", "event"]).loc[("noisy", "llt_b", "rollover")]
    assert not r["budget_met"] and r["at_sweep_edge"] and r["threshold"] == pytest.approx(0.8)
    assert r["nuisance_alarms"] == 1 and r["nuisance_alarms_safe"] == 1


def _one_alarm_run(alarms_s, lift_s=9.0, rollover_s=None):
    """10 s at 10 Hz: estimate 0.1 but 0.9 over each (start, end) of ``alarms_s``; a trailer lift at ``lift_s``."""
    y = np.full(T.size, 0.1)
    for a, b in alarms_s:
        y[(T >= a - 1e-9) & (T <= b + 1e-9)] = 0.9
    truth = np.where(T >= lift_s, 1.0, 0.5)
    tc = _tc(truth, {"e": y})
    events = [{"kind": "trailer_wheel_lift", "time_s": lift_s}]
    if rollover_s is not None:
        events.append({"kind": "rollover", "time_s": rollover_s})
    return tc, {"rolled_over": rollover_s is not None, "events": events, "max_abs_llt_b_true": 1.0}


def test_an_alarm_5_s_before_the_event_is_a_nuisance_not_a_hit():
    assert HIT_WINDOW_S == 3.0
    tc, summary = _one_alarm_run([(4.0, 4.1)])  # over by 4.1 s, the lift at 9.0 s: 4.9 s before
    r = row(evaluate_warnings({"r": tc}, {"r": summary}), "e", "llt_b", "trailer_wheel_lift", 0.8)
    assert (r["hits"], r["misses"], r["nuisance_alarms"]) == (0, 1, 1) and math.isnan(r["lead_s_median"])
    tc, summary = _one_alarm_run([(7.0, 7.1)])  # 2 s before: inside the window, a hit
    r = row(evaluate_warnings({"r": tc}, {"r": summary}), "e", "llt_b", "trailer_wheel_lift", 0.8)
    assert (r["hits"], r["misses"], r["nuisance_alarms"]) == (1, 0, 0) and r["lead_s_median"] == pytest.approx(2.0)
    # an alarm in the first lane change and another in the second: the lift (in the second) is warned from the
    # second alarm's onset, not the run's first alarm; the first is a nuisance alarm
    tc, summary = _one_alarm_run([(2.0, 2.5), (8.0, 9.0)])
    r = row(evaluate_warnings({"r": tc}, {"r": summary}), "e", "llt_b", "trailer_wheel_lift", 0.8)
    assert (r["hits"], r["nuisance_alarms"]) == (1, 1) and r["lead_s_median"] == pytest.approx(1.0)
    # an alarm that starts after the event is late (a miss), not a nuisance
    tc, summary = _one_alarm_run([(9.5, 10.0)])
    r = row(evaluate_warnings({"r": tc}, {"r": summary}), "e", "llt_b", "trailer_wheel_lift", 0.8)
    assert (r["hits"], r["misses"], r["nuisance_alarms"]) == (0, 1, 0)
    assert alarm_episodes(T, tc["e.llt_b"], 0.8) == [(9.5, 10.0)]


def test_a_closed_loop_run_is_left_out_of_the_warning_views():
    """A run whose controller braked on the alarm and so prevented the lift would otherwise score that alarm as a
    nuisance alarm in a run without a lift; the views take the open-loop runs only."""
    tc, summary = _one_alarm_run([(7.0, 9.0)])  # open loop: the alarm 2 s before the lift
    open_loop = {**summary, "config": {"manoeuvre": "dlc", "controller": "none"}}
    twin_tc = tc.assign(llt_b_true=0.5)  # the same alarm; the brakes kept the wheels down
    braked = {"rolled_over": False, "events": [], "max_abs_llt_b_true": 0.7}
    braked["config"] = {"manoeuvre": "dlc", "controller": "llt_brake"}
    summaries = {"r": open_loop, "r-llt_brake": braked, "old": summary}  # "old": a summary without a config
    assert controlled_runs(summaries) == ["r-llt_brake"]
    t = evaluate_warnings({"r": tc, "r-llt_brake": twin_tc}, summaries)
    r = row(t, "e", "llt_b", "trailer_wheel_lift", 0.8)
    assert (r["runs"], r["hits"], r["nuisance_alarms"], r["false_alarms"]) == (1, 1, 0, 0)
    assert row(t, "e", "llt_b", "llt_threshold", 0.8)["runs"] == 1


def test_two_wheeling_is_scored_at_every_start_and_every_row_is_of_one_manoeuvre():
    tc, summary = _one_alarm_run([(2.0, 3.0), (6.5, 7.0)])
    summary["events"] += [
        {"kind": "two_wheeling_start", "time_s": 3.5},
        {"kind": "two_wheeling_end", "time_s": 4.0},
        {"kind": "two_wheeling_start", "time_s": 8.0},
    ]
    assert event_occurrences(summary)["two_wheeling_start"] == [3.5, 8.0]
    r = row(evaluate_warnings({"r": tc}, {"r": summary}), "e", "llt_b", "two_wheeling_start", 0.8)
    assert (r["events"], r["hits"], r["misses"]) == (2, 2, 0) and r["lead_s_median"] == pytest.approx(1.5)
    # a lane change warned 1 s ahead and a spiral 3 s ahead: per manoeuvre, never a pooled median of 2 s
    dlc, s_dlc = _one_alarm_run([(8.0, 9.0)])
    spiral, s_spiral = _one_alarm_run([(6.0, 9.0)])
    w = evaluate_warnings({"a": dlc, "b": spiral}, {"a": s_dlc, "b": s_spiral}, manoeuvres={"a": "dlc", "b": "spiral"})
    assert set(w["manoeuvre"]) == {"dlc", "spiral"}
    lead = {
        m: row(w[w.manoeuvre == m], "e", "llt_b", "trailer_wheel_lift", 0.8)["lead_s_median"] for m in ("dlc", "spiral")
    }
    assert lead == {"dlc": pytest.approx(1.0), "spiral": pytest.approx(3.0)}
    assert (w.groupby(["manoeuvre", "event", "threshold"]).size() == 1).all()  # e's llt_b: one row each
    # the manoeuvre also comes from the run summary's configuration
    s_dlc["config"] = {"manoeuvre": "dlc"}
    assert set(evaluate_warnings({"a": dlc}, {"a": s_dlc})["manoeuvre"]) == {"dlc"}


def test_invalid_samples_and_old_csv_without_validity():
    tcs, sums = synthetic_runs()
    t = first_crossings(T, tcs["safe"]["early.llt_b"], [0.9], tcs["safe"]["early.llt_b_valid"])
    assert math.isnan(t[0])
    old = tcs["safe"].drop(columns=[c for c in tcs["safe"].columns if c.endswith("_valid")])
    assert first_crossings(T, old["early.llt_b"], [0.9])[0] == pytest.approx(2.0)  # all valid
    w = evaluate_warnings({"safe": old}, {"safe": sums["safe"]})
    assert counts(row(w, "early", "llt_b", "rollover", 0.9)) == (1, 0, 0, 1, 1)
    # nan in a validity column counts as valid; a nan estimate is never a crossing
    assert first_crossings(T[:3], [0.2, np.nan, 0.95], [0.9], [1, 1, np.nan])[0] == pytest.approx(0.2)
    assert math.isnan(first_crossings(T[:2], [np.nan, 0.1], [0.5])[0])


def test_event_times_new_and_old_summaries():
    _, sums = synthetic_runs()
    assert event_times(sums["lift"]) == {"drive_axle_lift": 9.7, "trailer_wheel_lift": 9.5, "rollover": 9.9}
    assert event_times(sums["safe"]) == {}
    old = {"rolled_over": True, "rollover_time_s": 7.0, "wheel_lift_time_s": {"tractor": None, "trailer": 6.0}}
    assert event_times(old) == {"trailer_wheel_lift": 6.0, "rollover": 7.0}
    assert (
        event_times(
            {"rolled_over": False, "rollover_time_s": None, "wheel_lift_time_s": {"tractor": 3.0, "trailer": None}}
        )
        == {}
    )
    assert event_times(None) == {}
    # Old summary in the evaluation: lift at 6 s, truth ramp crossing 0.5 at 5 s.
    tcs, _ = synthetic_runs()
    w = evaluate_warnings({"lift": tcs["lift"]}, {"lift": old})
    r = row(w, "noisy", "llt_b", "trailer_wheel_lift", 0.5)
    assert counts(r) == (1, 1, 0, 0, 0) and r["lead_s_median"] == pytest.approx(1.0)
    assert counts(row(w, "noisy", "llt_b", "trailer_wheel_lift", 0.61)) == (1, 0, 1, 0, 0)
    # No summaries at all: the threshold view only.
    w = evaluate_warnings({"lift": tcs["lift"]})
    assert set(w.event) == {"llt_threshold"}
    assert evaluate_warnings({}).columns.tolist() == list(WARNING_COLUMNS)


def test_primary_profile_selection():
    tcs, sums = synthetic_runs()
    metrics = pd.DataFrame(
        {
            "run_id": ["lift", "lift", "safe", "near"],
            "manoeuvre": ["dlc", "dlc", "dlc", "spiral"],
            "sensors": ["ideal", "ideal", "realistic", "ideal"],
        }
    )
    assert primary_runs(metrics) == ("ideal", ["lift", "near"])
    assert primary_runs(metrics, manoeuvre="dlc") == ("ideal", ["lift"])
    w = campaign_warnings(metrics, tcs, sums)
    assert list(pd.unique(w["sensors"])) == ["ideal", "realistic"]  # every profile, ideal first
    ideal, realistic = w[w["sensors"] == "ideal"], w[w["sensors"] == "realistic"]
    # every row is of one manoeuvre: lift (dlc) and near (spiral) apart, the safe run apart by profile
    assert counts(row(ideal[ideal.manoeuvre == "dlc"], "noisy", "llt_b", "llt_threshold", 0.8)) == (1, 1, 0, 0, 0)
    assert counts(row(ideal[ideal.manoeuvre == "spiral"], "noisy", "llt_b", "llt_threshold", 0.8)) == (1, 1, 0, 0, 0)
    assert row(realistic, "noisy", "llt_b", "llt_threshold", 0.8)["runs"] == 1  # the safe run on its own


def test_timecourse_frame_writes_validity_and_round_trips(tmp_path):
    samples = pd.DataFrame({"time_s": T, "llt_a_true": K / 200.0, "llt_b_true": K / 100.0})
    valid = np.ones(T.size, dtype=bool)
    valid[80:83] = False
    est = pd.DataFrame(
        {
            "time_s": T,
            "llt_a": K / 200.0,
            "llt_a_valid": True,
            "llt_a_var": np.nan,
            "llt_b": K / 100.0,
            "llt_b_valid": valid,
            "llt_b_var": 0.01,
        }
    )
    tc = timecourse_frame(samples, {"e": est})
    assert {"e.llt_a_valid", "e.llt_b_valid"} <= set(tc.columns)
    p = tmp_path / "x.llt.csv"
    tc.to_csv(p, index=False, float_format="%.9g")
    text = p.read_text().splitlines()
    back = pd.read_csv(p)
    assert set(back["e.llt_b_valid"].unique()) == {0, 1} and back["e.llt_b_valid"].sum() == 98
    assert ",True" not in text[1] and ",False" not in "\n".join(text)
    w = evaluate_warnings({"r": back})
    r = row(w, "e", "llt_b", "llt_threshold", 0.8)  # truth at 8.0 s, estimate invalid until 8.3 s
    assert counts(r) == (1, 1, 0, 0, 0) and r["lead_s_median"] == pytest.approx(-0.3)


# --------------------------------------------------------------------------------------------------
# Through a campaign: DIR/warnings.csv and the report's sections
# --------------------------------------------------------------------------------------------------
def eventful_run(config: RunConfig) -> RunResult:
    """LLT_B a ramp to a peak that grows with speed; at 100 km/h the trailer lifts a wheel and rolls."""
    t = np.arange(int(round(config.duration_s * config.estimator_rate_hz)) + 1) / config.estimator_rate_hz
    peak = config.speed_kmh / 100.0
    llt_b = np.minimum(peak, t / config.duration_s * 1.2)
    samples = pd.DataFrame({"time_s": t, "llt_a_true": 0.6 * llt_b, "llt_b_true": llt_b})
    estimates = {}
    for k, name in enumerate(config.estimators):
        lead = np.interp(t + 0.2 * (k + 1), t, llt_b)
        estimates[name] = pd.DataFrame(
            {
                "time_s": t,
                "llt_a": 0.6 * lead,
                "llt_b": lead,
                "llt_a_valid": True,
                "llt_b_valid": t > 0.5,
                "llt_a_var": np.nan,
                "llt_b_var": 0.01,
            }
        )
    rolled = peak >= 1.0
    t_lift = float(t[np.argmax(llt_b >= 0.999)]) if rolled else None
    events = (
        [
            {"kind": "trailer_wheel_lift", "time_s": t_lift, "unit": "trailer", "detail": ""},
            {"kind": "rollover", "time_s": t_lift + 0.3, "unit": "trailer", "detail": ""},
        ]
        if rolled
        else []
    )
    summary = {
        "rolled_over": rolled,
        "rollover_time_s": t_lift + 0.3 if rolled else None,
        "events": events,
        "max_abs_llt_b_true": float(llt_b.max()),
        "imu_ranges": {
            "ax_g": [-0.05, 0.04],
            "ay_g": [-0.1, 0.2 * peak + 0.1],
            "az_g": [0.9, 1.1],
            "roll_rate_dps": [-2.0, 9.0 * peak],
        },
    }
    return RunResult(
        config=config,
        timeseries=pd.DataFrame({"time_s": t}),
        poses=pd.DataFrame({"time_s": t}),
        samples=samples,
        estimates=estimates,
        events=[],
        summary=summary,
    )


CAMPAIGN = """
[campaign]
name = "warn"
[grid]
manoeuvres = ["dlc"]
loadings = ["full", "empty"]
speeds_kmh = [60, 100]
[run]
duration_s = 5.0
estimators = ["kamnik2003", "static_ay"]
"""


def test_campaign_writes_warnings_csv_and_report_sections(tmp_path):
    camp = parse_campaign(CAMPAIGN, "warn.toml", check_estimators=False)
    out = run_campaign(
        camp, tmp_path, executor=InlineExecutor(), run_fn=eventful_run, log_fn=None, progress=False, report=True
    )
    assert out.ok
    w = pd.read_csv(tmp_path / "warnings.csv")
    assert list(w.columns) == ["sensors", *WARNING_COLUMNS]  # every profile's sweep (this campaign: ideal only)
    assert set(w.sensors) == {"ideal"}
    assert set(w.estimator) == {"kamnik2003", "static_ay"} and set(w.event) == set(EVENTS)
    r = row(w, "kamnik2003", "llt_b", "rollover", 0.9)
    # 2 rolled runs (100 km/h) warned; 60 km/h runs peak at 0.6: no crossing, and safe.
    assert counts(r) == (4, 2, 0, 0, 0)
    # truth 1.2 t / 5 s: crosses 0.9 at 3.8 s (the estimate 0.2 s earlier), lifts at 4.2 s, rolls 0.3 s later
    assert r["lead_s_median"] == pytest.approx(4.2 + 0.3 - (3.8 - 0.2))
    sums = load_summaries(tmp_path, camp.run_ids)
    assert set(sums) == set(camp.run_ids) and sums["dlc-empty-100"]["config"]["loading"] == "empty"
    tc = load_timecourses(tmp_path, ["dlc-empty-100"])["dlc-empty-100"]
    assert tc["kamnik2003.llt_b_valid"].iloc[:6].tolist() == [0] * 6 and tc["kamnik2003.llt_b_valid"].iloc[6] == 1
    text = (tmp_path / "report.md").read_text()
    for kind in ("lead", "nuisance"):
        name = f"warning_{kind}_dlc_ideal.png"  # one per manoeuvre and sensor profile
        assert (tmp_path / "figures" / name).stat().st_size > 5000 and f"figures/{name}" in text
    assert "### Best operating point" in text and "### Warnings at θ = 0.8 and 0.9" in text
    assert "## Trailer IMU ranges against the paper" in text and "paper (Kamnik et al. 2003)" in text
    assert "Roll rates exceed the paper's ±4 deg/s (up to 9.0 deg/s here)" in text
    assert 'section "Scale against the paper" of docs/paper-campaign.md' in text
