"""``testbed.experiment.tuning``: the fit of ``adaptive_llt``'s models recovers known coefficients.

Synthetic runs (the adaptive estimator's own test stream at several turn strengths, realistic-like noise
on a_y) get a "truth" that is an exact linear function of the estimator's regressors with chosen
coefficients; least squares must give them back to 1e-6 (the design is well conditioned: the streams differ
in a_y, yaw rate and offset), and the σ model must cover 90 % of a known Gaussian residual per group.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from estimators.adaptive_llt import LLT_A_FEATURES, LLT_B_FEATURES, AdaptiveLLT, AdaptiveTuning
from testbed.experiment.tuning import TuningRun, fit
from tests.estimators.test_estimators_adaptive import _stream

COEF_B = (0.4, 1.1, -0.05, 0.5, -0.3, -0.2)
COEF_A = (0.08, 0.06, 0.1, 0.12)


def _runs(noise_sd: float = 0.0) -> list[TuningRun]:
    rng = np.random.default_rng(11)
    runs = []
    for i, (ay, yaw, off) in enumerate([(1.0, 0.05, 0.0), (2.0, 0.1, 0.2), (1.5, -0.08, -0.3), (2.5, 0.12, 0.1)]):
        samples = pd.DataFrame(_stream(ay=ay, yaw=yaw, ay_offset=off, seed=i))
        est = AdaptiveLLT(dt_s=0.1)
        b, a = [], []
        for rec in samples.to_dict("records"):
            est.step(rec)
            f = est.features
            b.append(sum(c * f.get(n, 0.0) for c, n in zip(COEF_B, LLT_B_FEATURES)))
            a.append(sum(c * f.get(n, 0.0) for c, n in zip(COEF_A, LLT_A_FEATURES)))
        samples["llt_b_true"] = np.asarray(b) + rng.normal(0.0, noise_sd, len(b))
        samples["llt_a_true"] = a
        runs.append(TuningRun(f"r{i}", "ideal", "dlc" if i % 2 else "spiral", samples))
    return runs


def test_fit_recovers_the_coefficients_of_an_exact_model():
    fitted, report = fit(_runs(), AdaptiveTuning(), grid=False)
    assert fitted.llt_b_coef == pytest.approx(COEF_B, abs=2e-4)  # rounded to 4 decimals
    assert fitted.llt_a_coef == pytest.approx(COEF_A, abs=2e-4)
    assert report["llt_b_model_rms_mean"] < 1e-6


def test_sigma_model_covers_a_known_gaussian_residual():
    """Residuals N(0, 0.05²): the estimator with the fitted tuning reports a σ whose ±1.645 σ band covers
    85-95 % of the truth (the fit aims at 90 % per group; 300 samples give a binomial s.e. of 1.7 %), with a
    mean σ within 40 % of 0.05."""
    runs = _runs(noise_sd=0.05)
    fitted, _ = fit(runs, AdaptiveTuning(), grid=False)
    inside, sds = [], []
    for run in runs:
        est = AdaptiveLLT(dt_s=0.1, tuning=fitted)
        for rec in run.samples.to_dict("records"):
            e = est.step(rec)
            if e.llt_b_valid:
                sd = float(np.sqrt(e.llt_b_var))
                inside.append(abs(rec["llt_b_true"] - e.llt_b) <= 1.645 * sd)
                sds.append(sd)
    assert 0.85 <= float(np.mean(inside)) <= 0.95
    assert 0.03 <= float(np.mean(sds)) <= 0.07


def test_the_first_fit_keeps_the_default_spirals_and_lane_changes_only():
    """The shipped coefficients were fitted on the spiral and lane-change runs at their default parameters; the
    grids added to campaigns/tuning.toml since (sine lane changes, lifting spirals) override parameters and must
    not enter a refit made with --first-fit."""
    from testbed.experiment.tuning import first_fit_runs

    df = pd.DataFrame({"time_s": [0.0]})
    runs = [
        TuningRun("spiral-a", "ideal", "spiral", df),
        TuningRun("dlc-a", "realistic", "dlc", df, {}),
        TuningRun("spiral-a-yaw_rate_dps7", "ideal", "spiral", df, {"yaw_rate_dps": 7.0}),
        TuningRun("sine_lane_change-a", "ideal", "sine_lane_change", df, {"amplitude_g": 0.25}),
        TuningRun("iso3888_2-a", "ideal", "iso3888_2", df),
    ]
    assert [r.run_id for r in first_fit_runs(runs)] == ["spiral-a", "dlc-a"]


@pytest.mark.parametrize("module", ["testbed.experiment.tuning", "testbed.experiment.predictive_tuning"])
def test_a_first_fit_on_a_folder_without_its_runs_is_refused_in_one_line(module, monkeypatch):
    """--first-fit on a campaign folder holding no spiral or lane change at default parameters (a held-out set)
    stops with one line naming the option, instead of fitting on nothing."""
    import importlib

    mod = importlib.import_module(module)
    df = pd.DataFrame({"time_s": [0.0]})
    monkeypatch.setattr(mod, "load_runs", lambda folder: [TuningRun("s", "ideal", "spiral", df, {"yaw_rate_dps": 5.0})])
    with pytest.raises(SystemExit, match="--first-fit: no spiral or dlc run at default parameters in DIR"):
        mod.main(["DIR", "--first-fit"])
