"""Fitting ``predictive_llt``'s steering predictor on the tuning campaign (``campaigns/tuning.toml``) only.

    llt-testbed campaign campaigns/tuning.toml --out reports/tuning
    python3 -m testbed.experiment.predictive_tuning reports/tuning    # prints the PredictiveTuning values

Four stages, in order (``docs/predictive_llt.md``):

1. K_us and τ_A from the **sensor signals** alone: the tractor's measured yaw rate (less its mean on the
   first second's straight) against r_m, the first-order lag τ_A of v δ / (L_A + K_us v²), δ the steering
   sensor's angle (less its mean on that straight) over the steering ratio; a grid, least r.m.s. over runs;
2. τ_B and the model's roll-damping scale (``GRID_ROLL_DAMPING_SCALE``) from the trailer IMU's a_y (less its
   straight-line value) against the model's a_B + g φ, the trailer's lag τ_B behind the tractor's v r_m with
   eq. 17's roll; a grid, the same score;
3. the gain's prior g_0 by least squares of the true LLT_B one second ahead (held at ±1 after a lift) less the
   estimate, on the model increment × the physical load factor f(F) (``predictive_llt.load_gain``), without
   learning (the learnt gain starts from it);
4. the warning's choices by the warning figures on the tuning set (``warning_sweep``, ``choose``): the
   steering preview (rate-and-hold or harmonic at a frequency), the learnt gain's prior weight W and the
   horizon on a grid (``GRID_*``), and the alarm threshold θ: among the (preview, W, horizon, θ) at which every
   trailer-wheel lift and every two-wheeling is warned ≥ 1 s ahead in both sensor profiles with no alarm in a
   clearly safe run, the fewest runs without a lift that alarm (ties: the grid's order, then the lower θ).

Truth enters stages 3 and 4 only; nothing here reads the paper campaign. The grids are the second round's
(docs/predictive_llt.md "Second round"): its winner (a rate-driven preview frequency, roll damping × 12,
θ = 0.82) is not ``PredictiveTuning``'s default, which keeps the first round's values (that section says why).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from estimators.base import STEERING_RATIO, sensor_sample
from estimators.nominal import NominalParams
from estimators.predictive_llt import PredictiveLLT, PredictiveTuning, steer_model
from testbed.experiment.tuning import TuningRun, first_fit_runs, load_runs

__all__ = [
    "fit_yaw",
    "fit_trailer_lag",
    "predictions",
    "fit_gain",
    "warning_sweep",
    "choose",
    "GRID_SECOND",
    "GRID_FOURTH",
    "main",
]

P = NominalParams()
STRAIGHT_S = 0.8  # the runs start with 1 s of straight; its first 0.8 s give the offsets


def _lag(u: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """First-order lag, exact for a piecewise-linear input (first-order hold)."""
    a = math.exp(-dt / tau)
    b = 1.0 - a
    c = tau / dt * (1.0 - a) if dt > 0 else 1.0
    y = np.empty_like(u)
    y[0] = u[0]
    for k in range(1, u.size):
        # y' = (u − y)/τ with u linear from u[k−1] to u[k]
        y[k] = a * y[k - 1] + b * u[k - 1] + (1.0 - c) * (u[k] - u[k - 1])
    return y


def _signals(run: TuningRun) -> dict[str, np.ndarray]:
    s = run.samples
    t = s["time_s"].to_numpy(float)
    st = t - t[0] < STRAIGHT_S
    sw = s["steering_wheel_angle_rad"].to_numpy(float)
    r = s["yaw_rate_tractor_radps"].to_numpy(float)
    ay = s["ay_trailer_imu_mps2"].to_numpy(float)
    return {
        "t": t,
        "v": s["v_ref_mps"].to_numpy(float),
        "delta": (sw - np.mean(sw[st])) / STEERING_RATIO,
        "r": r - np.mean(r[st]),
        "da": ay - np.mean(ay[st]),
    }


def fit_yaw(runs: Sequence[TuningRun]) -> tuple[float, float, float]:
    """(K_us, τ_A, mean r.m.s. of the yaw rate, rad/s) on the grid (stage 1)."""
    sig = [_signals(r) for r in runs]
    best = (math.inf, 0.0, 0.0)
    for k_us in np.arange(0.0, 0.0101, 0.0005):
        for tau in np.arange(0.05, 1.01, 0.05):
            errs = []
            for s in sig:
                dt = float(np.median(np.diff(s["t"])))
                rss = s["v"] * s["delta"] / (P.tractor_wheelbase_m + k_us * s["v"] ** 2)
                errs.append(float(np.sqrt(np.mean((_lag(rss, dt, tau) - s["r"]) ** 2))))
            e = float(np.mean(errs))
            if e < best[0]:
                best = (e, float(k_us), float(tau))
    return round(best[1], 5), round(best[2], 3), best[0]


GRID_ROLL_DAMPING_SCALE = (1.0, 2.0, 4.0, 8.0, 12.0, 16.0, 24.0, 32.0)
"""Stage 2's roll-damping scales tried with τ_B (1: Table 2's C_φs only, the merged version's stage 2)."""


def fit_trailer_lag(
    runs: Sequence[TuningRun], k_us: float, tau_a: float, damping_scales: Sequence[float] = GRID_ROLL_DAMPING_SCALE
) -> tuple[float, float, float]:
    """(τ_B, the roll-damping scale, mean r.m.s. of the trailer a_y, m/s²) on the grid (stage 2)."""
    sig = [_signals(r) for r in runs]
    best = (math.inf, 0.0, 1.0)
    for tau_b, c_scale in ((t, c) for t in np.arange(0.05, 1.51, 0.05) for c in damping_scales):
        pt = PredictiveTuning(
            understeer_gradient_s2_per_m=k_us,
            tau_tractor_s=tau_a,
            tau_trailer_s=float(tau_b),
            roll_damping_scale=float(c_scale),
        )
        a, b, _ = steer_model(P, pt)
        errs = []
        for s in sig:
            dt = float(np.median(np.diff(s["t"])))
            u = s["v"] ** 2 * s["delta"] / (P.tractor_wheelbase_m + k_us * s["v"] ** 2)
            from estimators.kamnik2003 import expm_small

            m = np.zeros((6, 6))
            m[:4, :4], m[:4, 4], m[4, 5] = a, b, 1.0
            e = expm_small(m * dt)
            z = np.zeros(6)
            out = np.zeros(u.size)
            for k in range(1, u.size):
                z[4], z[5] = u[k - 1], (u[k] - u[k - 1]) / dt
                z = e @ z
                out[k] = z[1] + P.g_mps2 * z[2]
            errs.append(float(np.sqrt(np.mean((out - s["da"]) ** 2))))
        err = float(np.mean(errs))
        if err < best[0]:
            best = (err, float(tau_b), float(c_scale))
    return round(best[1], 3), best[2], best[0]


def predictions(runs: Sequence[TuningRun], pt: PredictiveTuning) -> list[dict[str, np.ndarray]]:
    """Per run: time, truth, the LLT_B estimate, validity, the model increments over the horizon, the load
    factor f(F) (the gain-free parts of the prediction)."""
    out = []
    for run in runs:
        est = PredictiveLLT(dt_s=0.1, predictive=pt)
        est.reset()
        rows = run.samples.to_dict("records")
        n = est._horizon.shape[0]
        inc = np.zeros((len(rows), n))
        llt = np.full(len(rows), np.nan)
        valid = np.zeros(len(rows), bool)
        ratio = np.zeros(len(rows))
        for i, rec in enumerate(rows):
            e = est.step(sensor_sample(rec))  # type: ignore[arg-type]
            llt[i] = e.llt_b
            valid[i] = e.llt_b_valid and est.model_increments.size == n
            if valid[i]:
                inc[i] = est.model_increments
                ratio[i] = est.load_factor
        truth = np.clip(run.samples["llt_b_true"].to_numpy(float), -1, 1)
        # held at ±1 after a lift
        lifted = np.abs(truth) >= 0.98
        if lifted.any():
            k = int(np.argmax(lifted))
            truth = truth.copy()
            truth[k:] = np.sign(truth[k])
        out.append(
            {
                "run_id": run.run_id,
                "t": run.samples["time_s"].to_numpy(float),
                "truth": truth,
                "llt": llt,
                "valid": valid,
                "inc": inc,
                "ratio": ratio,
            }
        )
    return out


def fit_gain(preds: Sequence[dict[str, np.ndarray]], horizon_s: float = 1.0) -> float:
    """g_0 by least squares (stage 3): the true LLT_B ``horizon_s`` ahead less the estimate on f(F) × the model
    increment at that horizon, over the valid samples with a true |LLT_B| < 0.98."""
    xs, ys = [], []
    for p in preds:
        k = int(round(horizon_s / 0.1)) - 1
        n = p["truth"].size
        idx = np.arange(n - k - 1)
        ok = p["valid"][idx] & (np.abs(p["truth"][idx]) < 0.98)
        idx = idx[ok]
        xs.append(p["inc"][idx, k] * p["ratio"][idx])
        ys.append(p["truth"][idx + k + 1] - p["llt"][idx])
    x, y = np.concatenate(xs), np.concatenate(ys)
    return round(float(x @ y / (x @ x)), 4)


def warning_sweep(folder: str | Path, runs: Sequence[TuningRun], pt: PredictiveTuning) -> pd.DataFrame:
    """``predictive_llt`` with these values on the runs, its ``llt_b_pred`` through the warning evaluation
    (``warning_eval.evaluate_warnings``, every θ of its sweep), per sensor profile."""
    from testbed.experiment.campaign.store import load_summaries
    from testbed.experiment.warning_eval import evaluate_warnings

    summaries = load_summaries(folder, [r.run_id for r in runs])
    tables = []
    for prof in sorted({r.sensors for r in runs}):
        tcs, mans = {}, {}
        for r in runs:
            if r.sensors != prof:
                continue
            est = PredictiveLLT(dt_s=0.1, predictive=pt)
            pred, valid = [], []
            for rec in r.samples.to_dict("records"):
                e = est.step(sensor_sample(rec))  # type: ignore[arg-type]
                pred.append(e.llt_b_pred)
                valid.append(float(e.llt_b_pred_valid))
            tcs[r.run_id] = pd.DataFrame(
                {
                    "time_s": r.samples["time_s"].to_numpy(float),
                    "llt_b_true": r.samples["llt_b_true"].to_numpy(float),
                    "predictive_llt.llt_b_pred": pred,
                    "predictive_llt.llt_b_pred_valid": valid,
                }
            )
            mans[r.run_id] = r.manoeuvre
        t = evaluate_warnings(tcs, summaries, manoeuvres=mans)
        t.insert(0, "sensors", prof)
        tables.append(t)
    out = pd.concat(tables, ignore_index=True)
    return out[out["signal"] == "llt_b_pred"]


def choose(table: pd.DataFrame, min_lead_s: float = 1.0) -> pd.DataFrame:
    """Per candidate (the columns before ``sensors``) and θ: ``ok`` if every trailer-wheel lift and every
    two-wheeling of every profile and manoeuvre is warned ≥ ``min_lead_s`` ahead and no clearly safe run alarms;
    ``alarmed`` the runs without a lift that alarm (summed over profiles and manoeuvres). Sorted best first."""
    keys = list(table.columns[: list(table.columns).index("sensors")])
    rows = []
    for key, g in table.groupby([*keys, "threshold"], sort=False):
        ev = {e: g[g["event"] == e] for e in ("trailer_wheel_lift", "two_wheeling_start")}
        warned = all(
            int(m) == 0 and (int(n) == 0 or float(lead) >= min_lead_s - 1e-9)
            for t in ev.values()
            for m, n, lead in zip(t["misses"], t["events"], t["lead_s_min"])
        )
        lift = ev["trailer_wheel_lift"]
        rows.append(
            {
                **dict(zip([*keys, "threshold"], key)),
                "ok": warned and int(lift["nuisance_alarms_safe"].sum()) == 0,
                "warned": warned,
                "lifts": int(lift["events"].sum()),
                "lead_s_min": float(lift["lead_s_min"].min()),
                "nuisance_alarms_safe": int(lift["nuisance_alarms_safe"].sum()),
                "alarmed": int(lift["false_alarms"].sum()),
            }
        )
    res = pd.DataFrame(rows)
    res["order"] = np.arange(len(res))
    # when nothing is ok (the extended tuning set): every event warned first, then the fewest safe-run alarms
    keys_sort = ["ok", "warned", "nuisance_alarms_safe", "alarmed", "order"]
    return res.sort_values(keys_sort, ascending=[False, False, True, True, True]).drop(columns="order")


GRID_STEER_FREQUENCY_HZ = (0.15,)
"""The harmonic preview's (lowest) frequency: the merged version's choice from {0 (rate-and-hold), 0.1, 0.15,
0.2} Hz on the yaw-driven tuning runs, kept (its stage 4 is in docs/predictive_llt.md)."""
GRID_LANE_OFFSET_M = (0.0, 2.5, 3.5, 5.0, 7.0)
"""D of the rate-driven preview frequency (``PredictiveTuning.steer_lane_offset_m``; 0: off, the merged version)."""
GRID_PRIOR_WEIGHT = (3.0, 1.0)
"""The learnt gain's prior weights tried (the merged version's grid also had 1e9, not learnt, and 0.3)."""
GRID_HORIZON_S = (1.5, 2.0)


GRID_SECOND = tuple(
    {"steer_frequency_hz": f, "steer_lane_offset_m": d, "gain_prior_weight": w, "horizon_s": hor}
    for f in GRID_STEER_FREQUENCY_HZ
    for d in GRID_LANE_OFFSET_M
    for w in GRID_PRIOR_WEIGHT
    for hor in GRID_HORIZON_S
)
"""The second round's stage 4 (docs/predictive_llt.md "Second round"): the harmonic preview with and without the
rate-driven frequency (D), at W 3 and 1 and horizons 1.5 and 2.0 s."""

GRID_FOURTH = tuple(
    {"steer_frequency_hz": f, "steer_preview_hold": hold, "gain_prior_weight": w, "horizon_s": hor}
    for f, hold in ((0.0, 0.0), (0.1, 0.0), (0.15, 0.0), (0.1, 1.0), (0.15, 1.0), (0.2, 1.0))
    for w in GRID_PRIOR_WEIGHT
    for hor in GRID_HORIZON_S
)
"""The fourth round's stage 4 (docs/predictive_llt.md "Fourth round", the tuning campaign with its lifting
spirals): rate-and-hold, the harmonic preview at 0.1 and 0.15 Hz, and both ways (``steer_preview_hold``) at 0.1,
0.15 and 0.2 Hz, each at W 3 and 1 and horizons 1.5 and 2.0 s, on the first fit's model."""


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python3 -m testbed.experiment.predictive_tuning", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("folder")
    ap.add_argument("--out", help="write the warning sweep of every candidate to this CSV")
    ap.add_argument(
        "--first-fit",
        action="store_true",
        help="stages 1-3 as the shipped model was fitted: on the 90 spiral and lane-change runs at their default "
        "parameters (first_fit_runs), Table 2's roll damping, stage 3 with the rate-and-hold preview; "
        "stage 4 still on every run",
    )
    ap.add_argument(
        "--grid",
        choices=("second", "fourth"),
        default="second",
        help="stage 4's candidates: the second round's (GRID_SECOND) or the fourth round's (GRID_FOURTH)",
    )
    args = ap.parse_args(argv)
    runs = load_runs(args.folder)
    fit_runs = first_fit_runs(runs) if args.first_fit else runs
    if not fit_runs:
        raise SystemExit(f"error: --first-fit: no spiral or dlc run at default parameters in {args.folder}")
    k_us, tau_a, e_r = fit_yaw(fit_runs)
    print(f"understeer_gradient_s2_per_m = {k_us}  tau_tractor_s = {tau_a}  (yaw-rate r.m.s. {e_r:.4f} rad/s)")
    scales = (1.0,) if args.first_fit else GRID_ROLL_DAMPING_SCALE
    tau_b, c_scale, e_a = fit_trailer_lag(fit_runs, k_us, tau_a, scales)
    print(f"tau_trailer_s = {tau_b}  roll_damping_scale = {c_scale}  (trailer a_y r.m.s. {e_a:.3f} m/s^2)")
    pt0 = PredictiveTuning(
        understeer_gradient_s2_per_m=k_us,
        tau_tractor_s=tau_a,
        tau_trailer_s=tau_b,
        roll_damping_scale=c_scale,
        confirm_steer_extrapolated=1.0,
    )
    pt3 = dataclasses.replace(pt0, steer_frequency_hz=0.0) if args.first_fit else pt0
    g0 = fit_gain(predictions(fit_runs, pt3))
    print(f"gain = {g0}  (the learnt gain's prior)")
    pt0 = dataclasses.replace(pt0, gain=g0)
    grid: tuple[dict[str, Any], ...] = GRID_FOURTH if args.grid == "fourth" else GRID_SECOND
    tables = []
    for c in grid:
        t = warning_sweep(args.folder, runs, dataclasses.replace(pt0, **c))
        for k, v in reversed(list(c.items())):
            t.insert(0, k, v)
        tables.append(t)
        print(f"  {c}: {choose(t).iloc[0].to_dict()}", flush=True)
    table = pd.concat(tables, ignore_index=True)
    best = choose(table)
    print(best.head(5).to_string(index=False))
    if args.out:
        table.to_csv(args.out, index=False)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
