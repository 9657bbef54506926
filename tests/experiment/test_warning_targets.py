"""``testbed.experiment.warning_targets`` (issue 20's targets table of ``predictive_llt``) and the choice rule of
``testbed.experiment.predictive_tuning`` (stage 4), on synthetic runs and tables with known answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from estimators.predictive_llt import PredictiveLLT
from testbed.experiment.predictive_tuning import choose
from testbed.experiment.tuning import TuningRun
from testbed.experiment.warning_targets import per_run, targets_table
from tests.estimators.test_estimators_predictive import _steer_stream


def _run(rid: str, ay: float, llt_true: float) -> TuningRun:
    rows = _steer_stream(ay=ay, n_turn=40)
    df = pd.DataFrame(rows)
    df["llt_b_true"] = llt_true
    df["llt_a_true"] = 0.0
    return TuningRun(rid, "ideal", "dlc", df)


def test_per_run_scores_the_estimators_own_alarm_against_the_summarys_events():
    """A strong turn that the estimator predicts (|llt_b_pred| ≥ 0.5 from some sample on): a lift recorded 2 s
    after that onset is warned 2.0 s ahead; a weak run without an event and a true peak of 0.3 is clearly safe,
    and its alarms (if any) are nuisance alarms."""
    strong, weak = _run("a", 2.5, 0.9), _run("b", 0.3, 0.3)
    est = PredictiveLLT()
    onset = math.inf
    for rec in strong.samples.drop(columns=["llt_a_true", "llt_b_true"]).to_dict("records"):
        e = est.step(rec)
        if e.llt_b_pred_valid and abs(e.llt_b_pred) >= 0.5:
            onset = rec["time_s"]
            break
    assert math.isfinite(onset)
    summaries = {
        "a": {"events": [{"kind": "trailer_wheel_lift", "time_s": onset + 2.0}], "max_abs_llt_b_true": 1.0},
        "b": {"events": [], "max_abs_llt_b_true": 0.3},
    }
    df = per_run([strong, weak], summaries, 0.5)
    a, b = df.set_index("run_id").loc["a"], df.set_index("run_id").loc["b"]
    assert a["trailer_wheel_lift_n"] == 1 and a["trailer_wheel_lift_leads"] == [pytest.approx(2.0)]
    assert not a["safe"] and b["safe"] and b["trailer_wheel_lift_n"] == 0
    assert b["trailer_wheel_lift_nuisance"] == b["alarms"]
    # the r.m.s. counts every sample: before LLT_B's first valid sample the estimate counts as 0
    assert a["llt_b_rms"] > 0


def _row(rid, lifts=(), tw=(), nuisance=0, alarms=0, safe=False, rms=0.05):
    return {
        "run_id": rid,
        "sensors": "ideal",
        "manoeuvre": "dlc",
        "peak": 0.5 if safe else 1.0,
        "safe": safe,
        "alarms": alarms,
        "trailer_wheel_lift_n": len(lifts),
        "trailer_wheel_lift_leads": [x for x in lifts if x is not None],
        "trailer_wheel_lift_nuisance": nuisance,
        "two_wheeling_start_n": len(tw),
        "two_wheeling_start_leads": list(tw),
        "two_wheeling_start_nuisance": 0,
        "rollover_n": 0,
        "rollover_leads": [],
        "rollover_nuisance": 0,
        "llt_b_rms": rms,
    }


def test_the_targets_table_counts_what_the_issue_asks():
    df = pd.DataFrame(
        [
            _row("l1", lifts=[1.3], tw=[2.0], alarms=1),
            _row("l2", lifts=[0.9], alarms=1),
            _row("l3", lifts=[None], alarms=0),  # a lift not warned
            _row("s1", safe=True, nuisance=2, alarms=2, rms=0.03),
            _row("s2", safe=True, rms=0.03),
            _row("n1", nuisance=1, alarms=1),
        ]
    )
    t = targets_table(df).iloc[0]
    assert (t["runs"], t["lifts"], t["lifts_warned_1s"]) == (6, 3, 1)
    assert t["lead_min_s"] == pytest.approx(0.9) and t["lead_median_s"] == pytest.approx(1.1)
    assert (t["two_wheeling"], t["two_wheeling_warned_1s"]) == (1, 1)
    assert (t["safe_runs"], t["nuisance_alarms_safe"]) == (2, 2)
    assert (t["runs_without_lift"], t["runs_without_lift_alarmed"]) == (3, 2)
    assert t["llt_b_rms_mean"] == pytest.approx(np.mean([0.05, 0.05, 0.05, 0.03, 0.03, 0.05]))


def test_by_seed_the_table_has_a_row_per_seed_whose_counts_add_up_to_the_pooled_row():
    """``--by-seed``: the figures of each sensor seed on its own (how much of a figure is one draw); the counts of
    the seeds' rows add up to the pooled row's."""
    rows = [
        dict(_row("l1", lifts=[1.3], alarms=1), seed=0),
        dict(_row("l2", lifts=[0.9], alarms=1), seed=1),
        dict(_row("n1", nuisance=1, alarms=1), seed=0),
        dict(_row("n2"), seed=1),
    ]
    df = pd.DataFrame(rows)
    per_seed = targets_table(df, ("sensors", "manoeuvre", "seed"))
    pooled = targets_table(df).iloc[0]
    assert list(per_seed["seed"]) == [0, 1]
    assert list(per_seed["lifts_warned_1s"]) == [1, 0] and list(per_seed["runs_without_lift_alarmed"]) == [1, 0]
    for col in ("runs", "lifts", "lifts_warned_1s", "runs_without_lift", "runs_without_lift_alarmed"):
        assert per_seed[col].sum() == pooled[col]


def _sweep_rows(cand, theta, lift=(4, 0, 1.2, 0, 3), tw=(1, 0, 2.0)):
    events, misses, lead, safe, false_alarms = lift
    return [
        {
            "cand": cand,
            "sensors": "ideal",
            "manoeuvre": "dlc",
            "event": "trailer_wheel_lift",
            "threshold": theta,
            "events": events,
            "misses": misses,
            "lead_s_min": lead,
            "nuisance_alarms_safe": safe,
            "false_alarms": false_alarms,
        },
        {
            "cand": cand,
            "sensors": "ideal",
            "manoeuvre": "dlc",
            "event": "two_wheeling_start",
            "threshold": theta,
            "events": tw[0],
            "misses": tw[1],
            "lead_s_min": tw[2],
            "nuisance_alarms_safe": 0,
            "false_alarms": 0,
        },
    ]


def test_the_choice_rule_takes_the_fewest_alarmed_runs_among_those_that_warn_everything_1s_ahead():
    rows = (
        _sweep_rows("few_alarms_but_a_miss", 0.9, lift=(4, 1, 1.5, 0, 0))
        + _sweep_rows("short_lead", 0.9, lift=(4, 0, 0.9, 0, 1))
        + _sweep_rows("safe_run_alarms", 0.9, lift=(4, 0, 1.5, 1, 1))
        + _sweep_rows("late_two_wheeling", 0.9, lift=(4, 0, 1.5, 0, 1), tw=(1, 0, 0.8))
        + _sweep_rows("ok", 0.8, lift=(4, 0, 1.5, 0, 3))
        + _sweep_rows("ok", 0.9, lift=(4, 0, 1.2, 0, 2))
        + _sweep_rows("ok2", 0.9, lift=(4, 0, 1.1, 0, 2))
    )
    best = choose(pd.DataFrame(rows))
    assert best.iloc[0][["cand", "threshold", "alarmed"]].tolist() == ["ok", 0.9, 2]  # tie with ok2: grid order
    bad = best[~best["ok"]]["cand"].tolist()
    assert set(bad) == {"few_alarms_but_a_miss", "short_lead", "safe_run_alarms", "late_two_wheeling"}


def test_the_fourth_rounds_grid_is_24_valid_candidates_with_each_preview_once_per_w_and_horizon():
    """docs/predictive_llt.md "Fourth round": rate-and-hold, harmonic 0.1 / 0.15 Hz and both ways at 0.1 / 0.15 /
    0.2 Hz, each at W 3 and 1 and horizons 1.5 and 2.0 s."""
    from estimators.predictive_llt import PredictiveTuning
    from testbed.experiment.predictive_tuning import GRID_FOURTH

    assert len(GRID_FOURTH) == 24
    previews = {(c["steer_frequency_hz"], c["steer_preview_hold"]) for c in GRID_FOURTH}
    assert previews == {(0.0, 0.0), (0.1, 0.0), (0.15, 0.0), (0.1, 1.0), (0.15, 1.0), (0.2, 1.0)}
    for c in GRID_FOURTH:
        PredictiveTuning(**c)  # every candidate is a valid tuning


def test_a_variant_is_set_by_name_and_a_bad_setting_stops_in_one_line():
    """``--set NAME=VALUE`` gives the docs' variants (the fourth round's winner) a command; a name that is no number
    field, a value that is no number and an impossible value each stop with one line naming the setting."""
    from testbed.experiment.warning_targets import tuning_with

    pt = tuning_with(["gain_prior_weight=1", "horizon_s=2.0"])
    assert (pt.gain_prior_weight, pt.horizon_s, pt.steer_frequency_hz) == (1.0, 2.0, 0.15)
    for bad, msg in [
        (["horizon=2"], "expected NAME=VALUE"),
        (["load_range_n=5"], "expected NAME=VALUE"),  # a tuple field, not a number
        (["horizon_s"], "expected NAME=VALUE"),
        (["horizon_s=abc"], "'abc' is not a number"),
        (["horizon_s=-1"], "horizon_s must be positive"),
    ]:
        with pytest.raises(SystemExit, match=msg):
            tuning_with(bad)
