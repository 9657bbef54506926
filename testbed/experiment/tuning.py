"""Fitting ``adaptive_llt``'s models on the tuning campaign (``campaigns/tuning.toml``), never on the paper's.

    llt-testbed campaign campaigns/tuning.toml --out reports/tuning   # simulate the tuning set once
    python3 -m testbed.experiment.tuning reports/tuning               # fit; prints the tuning values

The estimator's regressors (``estimators.adaptive_llt.LLT_B_FEATURES``, ``LLT_A_FEATURES``) depend on its
calibration and observer only, not on the model coefficients, so one pass over the logs gives the design
matrix and ordinary least squares the coefficients. The three fifth-wheel values (lash, width, tractor
roll gain) shape the coupling regressor and are chosen on a small grid by the mean r.m.s. error over runs.
The σ models are the residuals' quantiles: a + b |LLT| such that 90 % of the residuals fall inside
±1.645 σ, both profiles pooled. Samples where the true |LLT_B| ≥ 0.98 (a wheel off the ground, after
which LLT is no longer a load transfer) are left out of every fit.

What is printed is what ``AdaptiveTuning``'s defaults are set to; the README and docs/estimators.md quote
the fit's figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from estimators.adaptive_llt import LLT_A_FEATURES, LLT_B_FEATURES, PREDICTION_FEATURES, AdaptiveLLT, AdaptiveTuning
from estimators.base import sensor_sample
from testbed.records.config import RunConfig

__all__ = ["TuningRun", "FIRST_FIT_MANOEUVRES", "first_fit_runs", "load_runs", "design", "fit", "main"]

LIFT_LEVEL = 0.98
"""Samples with true |LLT_B| at or above this are left out (a wheel is off the ground)."""


@dataclasses.dataclass(frozen=True)
class TuningRun:
    run_id: str
    sensors: str
    manoeuvre: str
    samples: pd.DataFrame  # the sensor fields of /estimator_input, and llt_a_true, llt_b_true joined from /truth
    manoeuvre_params: Mapping[str, object] = dataclasses.field(default_factory=dict)  # the run's overrides
    loading: str = ""  # the run's loading (its name; a custom loading's too)
    config: RunConfig | None = None  # the run's configuration (``load_runs``): its speed, its sensor draws


FIRST_FIT_MANOEUVRES = ("spiral", "dlc")
"""The manoeuvres of the 90 runs the shipped coefficients were fitted on (``campaigns/tuning.toml``'s first two
grids): the spiral and the lane change at their default parameters."""


def first_fit_runs(runs: Sequence[TuningRun]) -> list[TuningRun]:
    """The runs of the tuning campaign that the shipped defaults of ``adaptive_llt`` and ``predictive_llt``'s model
    were fitted on: ``FIRST_FIT_MANOEUVRES`` with no manoeuvre parameter overridden. The grids added since (the
    path-driven sine lane changes, the lifting spirals) override parameters and are left out, so a refit with
    ``--first-fit`` reproduces the defaults on the whole campaign's folder."""
    return [r for r in runs if r.manoeuvre in FIRST_FIT_MANOEUVRES and not r.manoeuvre_params]


def load_runs(folder: str | Path) -> list[TuningRun]:
    """Every run log of a campaign folder (``runs/*.mcap``), in name order. ``read_run_log(...).samples`` holds
    the sensor fields the estimators consumed and the truth (``llt_a_true``, ``llt_b_true``) taken from the log's
    ``/truth`` topic at the same instants (``/estimator_input`` no longer carries it); a run without that truth
    cannot be fitted on and is refused."""
    from testbed.io.reader import read_run_log

    runs = []
    for path in sorted(Path(folder, "runs").glob("*.mcap")):
        logged = read_run_log(path)
        c = logged.config
        truth = logged.samples.get("llt_b_true")
        if truth is None or not np.isfinite(truth.to_numpy(float)).any():
            raise SystemExit(f"error: {path} has no truth on /truth at the estimator samples: cannot fit on it")
        runs.append(
            TuningRun(c.run_id, c.sensors, c.manoeuvre, logged.samples, dict(c.manoeuvre_params or {}), c.loading, c)
        )
    if not runs:
        raise SystemExit(f"error: no run logs in {Path(folder, 'runs')}")
    return runs


def design(run: TuningRun, tuning: AdaptiveTuning) -> pd.DataFrame:
    """The estimator's regressors per sample (valid samples only) with the truth, for one run."""
    est = AdaptiveLLT(dt_s=_dt(run.samples), tuning=tuning)
    rows = []
    est.reset()
    records: list[dict[str, float]] = run.samples.to_dict("records")  # type: ignore[assignment]
    truth = np.clip(run.samples["llt_b_true"].to_numpy(float), -1.0, 1.0)
    ahead = int(round(tuning.horizon_s / est.dt_s))
    future = np.concatenate([truth[ahead:], np.full(min(ahead, truth.size), truth[-1] if truth.size else np.nan)])
    for i, rec in enumerate(records):
        e = est.step(sensor_sample(rec))  # the sensor fields only, as in a run; the truth stays in rec
        if e.llt_b_valid:
            rows.append(
                {
                    "group": f"{run.sensors}/{run.manoeuvre}",
                    **est.features,
                    **{f"pred_{k}": v for k, v in est.prediction_features.items()},
                    "llt_a_true": rec["llt_a_true"],
                    "llt_b_true": rec["llt_b_true"],
                    "llt_b_future": future[i],
                    "llt_a_out": e.llt_a,
                    "noise": est.sensor_noise_radps,
                }
            )
    return pd.DataFrame(rows)


def _with_coupling(table: pd.DataFrame, rho: float, tu: AdaptiveTuning, g: float) -> pd.DataFrame:
    """``table`` with its coupling column recomputed for ``tu``'s lash, width and tractor roll gain."""
    if not len(table):
        return table
    phi0 = np.arcsin(np.clip(table["static"].to_numpy(float) / g, -1.0, 1.0))
    u = (
        phi0
        + rho * table["da"].to_numpy(float)
        - tu.tractor_roll_gain_rad_per_mps2 * table["a_tractor"].to_numpy(float)
    )
    excess = np.abs(u) - tu.lash_rad
    coup = np.where(excess <= 0.0, 0.0, np.copysign(np.minimum(excess / tu.coupling_width_rad, 1.0), u))
    return table.assign(coupling=coup)


def _dt(samples: pd.DataFrame) -> float:
    t = samples["time_s"].to_numpy(float)
    return float(np.median(np.diff(t))) if t.size > 1 else 0.1


def _lsq(
    tables: Sequence[pd.DataFrame], feats: Sequence[str], target: str, *, keep_lifted: bool = False
) -> tuple[np.ndarray, float]:
    """Coefficients by least squares over all kept samples, and the mean over runs of the r.m.s. error."""
    kept = [t if keep_lifted else t[np.abs(t["llt_b_true"]) < LIFT_LEVEL] for t in tables if len(t)]
    x = np.concatenate([t[list(feats)].to_numpy(float) for t in kept])
    y = np.concatenate([t[target].to_numpy(float) for t in kept])
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    per = [
        math.sqrt(float(np.mean((t[target].to_numpy(float) - t[list(feats)].to_numpy(float) @ coef) ** 2)))
        for t in kept
    ]
    return coef, float(np.mean(per))


def _sigma_model(
    tables: Sequence[pd.DataFrame], target: str, estimate: Callable[[pd.DataFrame], np.ndarray]
) -> tuple[float, float, float, float]:
    """(a, b, c, d) of σ = a + b |estimate| + c |LLT_B rate| + d σ_r (σ_r the measured yaw-rate noise): on a
    grid, the narrowest band whose ±1.645 σ covers the truth 90 % of the time in *each* group of runs
    (every sensor profile and manoeuvre of the tuning campaign), so that no group is covered far more or
    less than the others."""
    kept = [t[np.abs(t["llt_b_true"]) < LIFT_LEVEL] for t in tables if len(t)]
    groups = sorted({str(t["group"].iloc[0]) for t in kept})
    data = []
    for grp in groups:
        sub = pd.concat([t for t in kept if str(t["group"].iloc[0]) == grp])
        est = np.clip(estimate(sub), -1, 1)
        data.append(
            (
                np.abs(sub[target].to_numpy(float) - est),
                np.abs(est),
                np.abs(sub["pred_llt_b_rate"].to_numpy(float)),
                sub["noise"].to_numpy(float),
            )
        )
    best = (math.inf, 0.0, 0.0, 0.0, 0.0)
    for a in np.linspace(0.005, 0.1, 20):
        for b in np.linspace(0.0, 0.2, 11):
            for c in np.linspace(0.0, 0.2, 11):
                for d in (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0):
                    covers, widths = [], []
                    for res, mag, rate, noise in data:
                        sd = a + b * mag + c * rate + d * noise
                        covers.append(float(np.mean(res <= 1.645 * sd)))
                        widths.append(float(np.mean(sd)))
                    score = 10 * max(abs(cv - 0.90) for cv in covers) + float(np.mean(widths))
                    if score < best[0]:
                        best = (score, float(a), float(b), float(c), float(d))
    return best[1], best[2], best[3], best[4]


def _round4(x: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    return (round(x[0], 4), round(x[1], 4), round(x[2], 4), round(x[3], 4))


def fit(
    runs: Iterable[TuningRun], base: AdaptiveTuning | None = None, *, grid: bool = True
) -> tuple[AdaptiveTuning, dict]:
    """Fit the models (module docstring); returns the fitted tuning and a report of the figures."""
    runs = list(runs)
    base = base or AdaptiveTuning()
    candidates = [(base.lash_rad, base.coupling_width_rad, base.tractor_roll_gain_rad_per_mps2)]
    if grid:
        candidates = list(
            itertools.product(
                [math.radians(x) for x in (1.0, 1.25, 1.5, 1.75, 2.0)],
                [0.01, 0.02, 0.03, 0.05],
                [0.0, 0.005, 0.01, 0.02],
            )
        )
    # The three shape values enter the LLT_B regressors through the coupling feature only (the load estimate
    # they also shape is not in the model: ``mass_in_model``, ``roll_gain_in_model`` off), and the coupling is a
    # function of columns every design has: u = φ_0 + ρ (a_y − a_y,0) − k_A v r, with sin φ_0 = static / g. So
    # one design pass gives every candidate's regressors, bit for bit what a pass per candidate gives (up to
    # asin(sin φ_0) rounding); the chosen candidate then gets its own pass for the prediction and σ fits.
    if base.mass_in_model or base.roll_gain_in_model:
        raise ValueError("fit: the one-pass grid needs mass_in_model and roll_gain_in_model off")
    tables0 = [design(r, base) for r in runs]
    p = AdaptiveLLT(tuning=base).params
    rho = p.sprung_mass_kg * p.cg_to_roll_axis_m / p.roll_stiffness_rear_nm_per_rad
    best = None
    for lash, width, gain in candidates:
        tu = dataclasses.replace(base, lash_rad=lash, coupling_width_rad=width, tractor_roll_gain_rad_per_mps2=gain)
        tables = [_with_coupling(t, rho, tu, p.g_mps2) for t in tables0]
        coef_b, err_b = _lsq(tables, LLT_B_FEATURES, "llt_b_true")
        if best is None or err_b < best[0]:
            best = (err_b, tu)
    assert best is not None
    err_b, tu = best
    tables = [design(r, tu) for r in runs]
    coef_b, err_b = _lsq(tables, LLT_B_FEATURES, "llt_b_true")
    coef_a, err_a = _lsq(tables, LLT_A_FEATURES, "llt_a_true")
    # the prediction keeps the samples before a lift whose future is the lift (held at ±1): those matter most
    coef_p, err_p = _lsq(tables, [f"pred_{f}" for f in PREDICTION_FEATURES], "llt_b_future", keep_lifted=True)
    sig_b = _sigma_model(tables, "llt_b_true", lambda t: t[list(LLT_B_FEATURES)].to_numpy(float) @ coef_b)
    sig_a_model = _sigma_model(tables, "llt_a_true", lambda t: t[list(LLT_A_FEATURES)].to_numpy(float) @ coef_a)
    sig_a = _sigma_model(tables, "llt_a_true", lambda t: t["llt_a_out"].to_numpy(float))
    fitted = dataclasses.replace(
        tu,
        llt_b_coef=tuple(round(float(c), 4) for c in coef_b),
        llt_a_coef=tuple(round(float(c), 4) for c in coef_a),
        llt_b_sigma=_round4(sig_b),
        llt_a_model_sigma=_round4(sig_a_model)[:3],
        llt_a_sigma=_round4(sig_a),
        prediction_coef=tuple(round(float(c), 4) for c in coef_p),
    )
    report = {
        "runs": len(runs),
        "llt_b_model_rms_mean": err_b,
        "llt_a_model_rms_mean": err_a,
        "prediction_rms_mean": err_p,
        "lash_deg": math.degrees(tu.lash_rad),
        "coupling_width_rad": tu.coupling_width_rad,
        "tractor_roll_gain_rad_per_mps2": tu.tractor_roll_gain_rad_per_mps2,
    }
    return fitted, report


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m testbed.experiment.tuning", description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="a campaign folder of campaigns/tuning.toml (runs/*.mcap)")
    ap.add_argument("--no-grid", action="store_true", help="keep the fifth-wheel values; fit the coefficients only")
    ap.add_argument(
        "--first-fit",
        action="store_true",
        help="fit on the 90 spiral and lane-change runs the shipped coefficients were fitted on (first_fit_runs)",
    )
    args = ap.parse_args(argv)
    runs = load_runs(args.folder)
    if args.first_fit:
        runs = first_fit_runs(runs)
        if not runs:
            raise SystemExit(f"error: --first-fit: no spiral or dlc run at default parameters in {args.folder}")
    fitted, report = fit(runs, grid=not args.no_grid)
    for k, v in report.items():
        print(f"{k}: {v}")
    for f in (
        "lash_rad",
        "coupling_width_rad",
        "tractor_roll_gain_rad_per_mps2",
        "llt_b_coef",
        "llt_a_coef",
        "llt_b_sigma",
        "llt_a_model_sigma",
        "llt_a_sigma",
        "prediction_coef",
    ):
        print(f"{f} = {getattr(fitted, f)!r}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
