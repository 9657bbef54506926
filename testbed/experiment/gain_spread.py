"""The per-run gain of ``adaptive_llt``'s LLT_B against the truth, and what the first steer shows of it.

    python3 -m testbed.experiment.gain_spread reports/tuning [--fit-on campaigns-folder] [--out runs.csv]

The warning's ceiling (``testbed.experiment.warning_bound --gain-sigma``) puts the targets' requirement on this
number: a run-long gain error of the LLT_B estimate with a s.d. above about 0.04 costs lifts at the nuisance
budget, even with perfect timing. This measures it, run by run, on a campaign folder's logs (``adaptive_llt`` run on
each log's recorded sensor input, as ``llt-testbed replay`` does; the spiral and lane-change runs).

**The gain** of a run: the least-squares slope of the estimate's departure from its straight-line value on the
truth's, over the samples whose true LLT_B departs by ``GAIN_RANGE`` (0.2 ... 0.97) from its own straight-line
value (each the mean of the run's first ``N_STRAIGHT`` valid samples), up to the first that departs by more or
whose true |LLT_B| exceeds 0.97 (the lift comes after it). 1: the estimate follows the truth's swing.

Beside ``adaptive_llt``'s, the gain of eq. 22 on the measured roll, 2 K_φs,r φ / (T F) + 2 z_r a / (g T) with the
axle-load signal F and Table 2's values (``gain_eq22``: the roll integrated from ``adaptive_llt``'s bias-corrected
roll rate; ``gain_eq22_raw``: from the raw gyro): a load transfer read off the suspension's deflection, which the
c.g. height enters only through the roll itself.

**The measured-roll gain** (``gain_measured_roll``): the same gain of the base ``predictive_llt`` starts its
prediction from with ``MEASURED_ROLL`` (``PredictiveTuning.roll_gain_correction`` on, κ 1.06, W 1;
docs/predictive_llt.md, "Fifth round"): the straight-line value plus ``adaptive_llt``'s departure times the learnt
scale. With a run's configuration (``load_runs``) the sensor errors it had are rebuilt from its seed, as the
simulator drew them (``RunConfig.sensor_model``): ``gyro_bias_error_mradps``, the bias the option
measured on the straight less the true one, and ``axle_load_error_rel``, the axle-load signal's error over the true
load. ``twin_effect`` compares each realistic run's measured-roll gain with its ideal twin's (the same manoeuvre,
loading, speed and parameters) and regresses the ratio on those two errors.

**The first steer's quantities** (what an estimator could know before the lift; from the steer's onset, the
first sample with |a_y − a_y,0| > ``ONSET_MPS2``, from 3 samples before it, until |a_y − a_y,0| first reaches
``FIRST_STEER_MPS2``):

- ``r1``: the trailer's specific force per unit of the tractor's lateral acceleration (least squares);
- ``rho_mrad``: the gyro-integrated roll per unit of specific force, mrad per m/s² (the roll gradient);
- ``axle_load_100kn``: the EBS axle-load signal, 100 kN;
- ``q``: ``rho_mrad`` per ``axle_load_100kn`` (the roll moment per unit of axle load: the c.g. height's
  signature for a centred load);
- ``static_dir``: the static roll's specific force, signed by the first steer's direction;
- ``t_first_steer_s``: how long the first steer took to reach ``FIRST_STEER_MPS2``.

``fit`` regresses the gain on a set of these (``FEATURE_SETS``) and gives the residual s.d. per sensor profile;
``--fit-on DIR2`` fits on another folder's runs (for example a loading grid, ``campaigns/cg_grid.toml``) and
gives the gain left after dividing by the fitted one, per profile and loading, here. Nothing here is an
estimator: it is the measurement a load-aware LLT_B would start from.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from estimators.adaptive_llt import AdaptiveLLT
from estimators.base import sensor_sample
from estimators.nominal import NominalParams
from estimators.predictive_llt import PredictiveLLT, PredictiveTuning, steer_model
from testbed.experiment.tuning import TuningRun, load_runs

__all__ = [
    "GAIN_RANGE",
    "FEATURE_SETS",
    "MEASURED_ROLL",
    "run_gain",
    "gains",
    "fit",
    "apply_fit",
    "twin_effect",
    "main",
]

_P = NominalParams()
MEASURED_ROLL = PredictiveTuning(roll_gain_correction=1.0, roll_gain_prior_weight=1.0)
"""The measured-roll gain as the fifth round measured it (off in ``predictive_llt``'s defaults)."""
_EQ22 = steer_model(_P, PredictiveTuning())[2]
"""Eq. 22's row of ``predictive_llt``'s model, on [a_A, a_B, φ, φ̇]: 2 z_r / (g T) on a_B, 2 K_φs,r / (T F) on φ."""

GAIN_RANGE = (0.2, 0.97)
N_STRAIGHT = 5
ONSET_MPS2 = 0.3
FIRST_STEER_MPS2 = 1.2
MANOEUVRES = ("spiral", "dlc")
FEATURE_SETS: dict[str, tuple[str, ...]] = {
    "r1": ("r1",),
    "rho": ("rho_mrad",),
    "axle load": ("axle_load_100kn",),
    "rho, axle load": ("rho_mrad", "axle_load_100kn"),
    "q, axle load": ("q", "axle_load_100kn"),
    "r1, rho, axle load, static_dir": ("r1", "rho_mrad", "axle_load_100kn", "static_dir"),
}


def run_gain(run: TuningRun) -> dict[str, float | str] | None:
    """One run's gain and first-steer quantities (module docstring); None if it has too few samples for either."""
    est = AdaptiveLLT(dt_s=0.1)
    measured = PredictiveLLT(dt_s=0.1, predictive=MEASURED_ROLL)
    rows = []
    for rec in run.samples.to_dict("records"):
        sample = sensor_sample(rec)  # type: ignore[arg-type]
        e = est.step(sample)
        measured.step(sample)
        if e.llt_b_valid:
            f = est.features
            base = measured.measured_roll.base  # nan before the first straight: the estimate itself
            rows.append(
                (
                    base if math.isfinite(base) else e.llt_b,
                    float(rec["time_s"]),
                    e.llt_b,
                    float(rec["llt_b_true"]),
                    f["da"],
                    f["a_tractor"],
                    f["roll_rate"],
                    f["static"],
                    float(rec.get("trailer_axle_load_n", math.nan)),
                    float(rec["roll_rate_trailer_radps"]),
                )
            )
    if len(rows) <= N_STRAIGHT:
        return None
    b_roll, t, b, truth, da, a_tr, p, static, load, p_raw = (np.array(c, dtype=float) for c in zip(*rows))
    dt = float(np.median(np.diff(t)))
    x, y = truth - truth[:N_STRAIGHT].mean(), b - b[:N_STRAIGHT].mean()
    # before the lift only: after it the roll runs on while the load transfer stays at 1 (or lands, or tips over)
    beyond = np.flatnonzero((np.abs(x) > GAIN_RANGE[1]) | (np.abs(truth) > GAIN_RANGE[1]))
    before = np.arange(len(x)) < (beyond[0] if beyond.size else len(x))
    m = (np.abs(x) >= GAIN_RANGE[0]) & before
    on = np.flatnonzero(np.abs(da) > ONSET_MPS2)
    if m.sum() < 5 or not on.size:
        return None
    i0 = int(on[0])
    end = np.flatnonzero(np.abs(da) >= FIRST_STEER_MPS2)
    i1 = int(end[0]) if end.size else min(i0 + 10, len(t) - 1)
    sl = slice(max(i0 - 3, 0), i1 + 1)
    roll = np.cumsum(p * dt)
    roll = roll[sl] - roll[max(i0 - 3, 0)]
    rho = float((roll * da[sl]).sum() / (da[sl] ** 2).sum()) * 1000.0
    f_100kn = float(load[0]) / 1e5
    eq22 = {
        f"gain_eq22{suffix}": _slope(x[m], _eq22(da, rate, dt, float(load[0]))[m])
        for suffix, rate in (("", p), ("_raw", p_raw))
    }
    return {
        "run_id": run.run_id,
        "sensors": run.sensors,
        "manoeuvre": run.manoeuvre,
        "loading": run.loading,
        "gain": _slope(x[m], y[m]),
        "gain_measured_roll": _slope(x[m], (b_roll - b_roll[:N_STRAIGHT].mean())[m]),
        **eq22,
        **_sensor_errors(run, measured, float(load[-1])),
        "r1": float((da[sl] * a_tr[sl]).sum() / (a_tr[sl] ** 2).sum()),
        "rho_mrad": rho,
        "axle_load_100kn": f_100kn,
        "q": rho / f_100kn if f_100kn > 0 else math.nan,
        "static_dir": float(static[0] * np.sign(da[i0])),
        "t_first_steer_s": float(t[i1] - t[i0]),
    }


def _sensor_errors(run: TuningRun, roll: PredictiveLLT, load_signal_n: float) -> dict[str, float | str]:
    """The run's own roll-gyro bias and axle-load error, rebuilt from its configuration: the measured-roll gain's
    bias error (mrad/s) and the axle-load error over the true load; the twin key. Empty without a configuration."""
    c = run.config
    if c is None:
        return {}
    model = c.sensor_model()
    true_load = load_signal_n - model.axle_load_error_n
    params = ",".join(f"{k}={v}" for k, v in sorted((c.manoeuvre_params or {}).items()))
    return {
        "twin": f"{c.manoeuvre}|{c.loading}|{c.speed_kmh:g}|{params}",
        "gyro_bias_error_mradps": 1e3 * (roll.measured_roll.gyro_bias_radps - model.roll_gyro_bias_radps),
        "axle_load_error_rel": model.axle_load_error_n / true_load if true_load > 0 else math.nan,
    }


def twin_effect(df: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, float]]:
    """Each realistic run's ``gain_measured_roll`` over its ideal twin's, less 1 (``effect``), with its sensor
    errors; and the figures: the effect's s.d., its correlation with each error, and the residual s.d. after a
    least-squares fit on both (with an intercept). Needs the columns ``_sensor_errors`` adds."""
    ideal = df[df["sensors"] == "ideal"].set_index("twin")["gain_measured_roll"]
    real = df[(df["sensors"] == "realistic") & df["twin"].isin(ideal.index)].copy()
    real["effect"] = real["gain_measured_roll"].to_numpy(float) / ideal.loc[real["twin"]].to_numpy(float) - 1.0
    if len(real) < 4:
        return real, {}
    e = real["effect"].to_numpy(float)
    errs = real[["gyro_bias_error_mradps", "axle_load_error_rel"]].to_numpy(float)
    x = np.column_stack([np.ones(len(real)), errs])
    res = e - x @ np.linalg.lstsq(x, e, rcond=None)[0]
    return real, {
        "runs": float(len(real)),
        "effect_sd": float(np.std(e, ddof=1)),
        "r_gyro_bias": float(np.corrcoef(e, errs[:, 0])[0, 1]),
        "r_axle_load": float(np.corrcoef(e, errs[:, 1])[0, 1]),
        "residual_sd": float(np.std(res, ddof=1)),
    }


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    """The least-squares slope of y on x through the origin."""
    return float((x * y).sum() / (x * x).sum())


def _eq22(da: np.ndarray, rate: np.ndarray, dt: float, axle_load_n: float) -> np.ndarray:
    """The LLT_B departure of eq. 22 on the measured roll: 2 K_φs,r φ / (T F) + 2 z_r a / (g T), φ the roll
    integrated from ``rate`` since the first valid sample, a = a_y − a_y,0 − g φ the trailer's lateral
    acceleration, F the axle-load signal (Table 2's where it is missing), Table 2's K_φs,r, T and z_r; less its
    value over the first ``N_STRAIGHT`` samples."""
    f = axle_load_n if math.isfinite(axle_load_n) and axle_load_n > 0 else _P.rear_load_static_n
    phi = np.cumsum(rate * dt)
    phi = phi - phi[0]
    y = _EQ22[2] * (_P.rear_load_static_n / f) * phi + _EQ22[1] * (da - _P.g_mps2 * phi)
    return y - y[:N_STRAIGHT].mean()


def gains(runs: Sequence[TuningRun]) -> pd.DataFrame:
    """``run_gain`` of every spiral and lane-change run (in name order)."""
    rows = [g for r in runs if r.manoeuvre in MANOEUVRES and (g := run_gain(r)) is not None]
    return pd.DataFrame(rows)


def _design(df: pd.DataFrame, cols: Sequence[str]) -> np.ndarray:
    return np.column_stack([np.ones(len(df)), *(df[c].to_numpy(float) for c in cols)])


def fit(df: pd.DataFrame, cols: Sequence[str]) -> tuple[np.ndarray, dict[str, float]]:
    """Least squares of the gain on ``cols`` (with an intercept) over every row: the coefficients, and the residual
    s.d. per sensor profile."""
    coef = np.linalg.lstsq(_design(df, cols), df["gain"].to_numpy(float), rcond=None)[0]
    res = df["gain"].to_numpy(float) - _design(df, cols) @ coef
    return coef, {
        str(s): float(np.std(res[(df["sensors"] == s).to_numpy()], ddof=1)) for s in sorted(set(df["sensors"]))
    }


def apply_fit(df: pd.DataFrame, cols: Sequence[str], coef: np.ndarray) -> pd.DataFrame:
    """``df`` with ``gain_fitted`` (the fit's gain) and ``gain_left`` (gain / fitted)."""
    g = _design(df, cols) @ coef
    return df.assign(gain_fitted=g, gain_left=df["gain"].to_numpy(float) / g)


def _spread(df: pd.DataFrame, col: str) -> pd.DataFrame:
    g = df.groupby("sensors")[col]
    return pd.DataFrame({"runs": g.count(), "mean": g.mean(), "sd": g.std(), "min": g.min(), "max": g.max()})


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m testbed.experiment.gain_spread", description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="a campaign folder (runs/*.mcap)")
    ap.add_argument("--fit-on", metavar="DIR", help="fit the gain on (q, axle load) over this folder's runs instead")
    ap.add_argument("--out", help="write the per-run rows to this CSV")
    args = ap.parse_args(argv)
    for folder in (args.folder, args.fit_on):
        if folder is not None and not Path(folder).is_dir():
            raise SystemExit(f"error: {folder}: no such campaign folder")
    df = gains(load_runs(args.folder))
    if df.empty:
        raise SystemExit(f"error: {args.folder}: no spiral or lane-change run with a swing of LLT_B to measure")
    print(f"{Path(args.folder).name}: adaptive_llt's per-run LLT_B gain against the truth")
    print(_spread(df, "gain").to_string(float_format=lambda x: f"{x:.3f}"))
    for col, what in (("gain_eq22", "adaptive_llt's bias-corrected roll rate"), ("gain_eq22_raw", "the raw roll gyro")):
        print(f"eq. 22 on the roll integrated from {what} and the axle load:")
        print(_spread(df, col).to_string(float_format=lambda x: f"{x:.3f}"))
    print("the base of the prediction with the measured-roll gain (MEASURED_ROLL), per manoeuvre:")
    print(
        df.groupby(["sensors", "manoeuvre"])[["gain", "gain_measured_roll"]]
        .agg(["mean", "std"])
        .to_string(float_format=lambda x: f"{x:.3f}")
    )
    if "twin" in df:
        real, figs = twin_effect(df)
        if figs:
            print(
                f"realistic against the ideal twin ({int(figs['runs'])} runs): the measured-roll gain moves by s.d. "
                f"{figs['effect_sd']:.3f}; r with the gyro-bias error {figs['r_gyro_bias']:+.2f} (s.d. "
                f"{real['gyro_bias_error_mradps'].std():.2f} mrad/s), with the axle-load error "
                f"{figs['r_axle_load']:+.2f} (s.d. {real['axle_load_error_rel'].std():.3f}); left after both: "
                f"{figs['residual_sd']:.3f}"
            )
    print(
        df.groupby(["sensors", "loading"])[["gain", "gain_eq22", "gain_eq22_raw", "q"]]
        .mean()
        .to_string(float_format=lambda x: f"{x:.3f}")
    )
    print("residual s.d. of the gain on the first steer's quantities (least squares over these runs):")
    for name, cols in FEATURE_SETS.items():
        _coef, sd = fit(df, cols)
        print(f"  {name:34s} " + "  ".join(f"{s} {v:.3f}" for s, v in sd.items()))
    if args.fit_on:
        other = gains(load_runs(args.fit_on))
        if other.empty:
            raise SystemExit(f"error: {args.fit_on}: no spiral or lane-change run with a swing of LLT_B to fit on")
        cols = FEATURE_SETS["q, axle load"]
        coef, sd = fit(other, cols)
        print(
            f"fitted on {Path(args.fit_on).name} ({len(other)} runs): "
            f"gain = {coef[0]:.4f} + {coef[1]:.4f} q + {coef[2]:.4f} F"
        )
        df = apply_fit(df, cols, coef)
        print(_spread(df, "gain_left").to_string(float_format=lambda x: f"{x:.3f}"))
        print(df.groupby(["sensors", "loading"])["gain_left"].mean().to_string(float_format=lambda x: f"{x:.3f}"))
    if args.out:
        df.to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
