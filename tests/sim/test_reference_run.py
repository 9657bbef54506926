"""Optimisation must not change the physics: a reference run before and after.

``tests/data/reference_dlc_full_080.npz`` (contact="bullet", the default) and
``reference_dlc_full_080_spring.npz`` (contact="spring") were recorded with the code as it stood before
the hot-path rewrite (commit 5e8df1f): ``simulate(RunConfig("dlc", "full", 80, duration_s=8.0,
estimators=()))``, the whole ``RunResult.timeseries`` (every truth column, the tyre forces and the ideal
sensor fields, float64) and the tractor and trailer poses, 801 samples at 100 Hz after 2 s of settling.

The current code must reproduce them. Tolerances: see ``_TOL``.
"""

from pathlib import Path

import numpy as np
import pytest

from testbed.experiment.config import RunConfig
from testbed.experiment.run import simulate
from testbed.vehicle.params import default_vehicle

DATA = Path(__file__).resolve().parents[1] / "data"
# The recorded run's manoeuvre (the lane change stretched to a 0.2 g centre-line peak, then the default)
# pinned, and the default, latched fifth wheel (no roll-moment limit, as when the run was recorded; a
# plate limit added with the rollover work is now only the opt-in ``coupler_unlatched`` fault):
# everything else in the loop must still give the recorded numbers. The recorded columns are compared;
# columns added since (``rollover_margin_m``, issue 19) are not in the files. The settling is the recording's
# 2 s (the default since is ``SETTLE_S``, 8 s).
CONFIG = RunConfig(
    "dlc_iso", "full", 80, duration_s=8.0, settle_s=2.0, estimators=(), manoeuvre_params={"peak_ay_g": 0.2}
)
VEHICLE = default_vehicle("full")
ADDED_COLUMNS = ("rollover_margin_m", "steering_wheel_angle_rad", "trailer_axle_load_n")  # added after the recording
FILES = {"bullet": "reference_dlc_full_080.npz", "spring": "reference_dlc_full_080_spring.npz"}

# Relative to each column's largest magnitude. Not bit-identical, for two reasons only: the scalar
# hot path uses libm (math.tan, atan, atan2, hypot, tanh) where the numpy code used numpy's SIMD
# kernels, which differ in the last ulp for 0.5-28 % of arguments (measured on 2e5 normal draws:
# tan 0.5 %, atan 0.15 %, atan2 3.5 %, hypot 0.5 %, tanh 28 %), and the housing-reaction torques are
# summed wheel by wheel instead of by BLAS. That is ~1e-16 relative per step; the vehicle's dynamics are
# damped (not chaotic), so after 10^4 steps the states agree to ~1e-13 relative (measured: poses
# 2e-13 m, tyre forces <= 4e-12 of their scale). The one-step accelerations (ax_trailer_mps2,
# and the IMU's) divide velocity differences by dt = 1e-3 s and come out at 1.1e-9 of their scale.
# 1e-8 is ten times the worst measured column; a physics change (a different term, constant or
# order of operations in the model) shows up at 1e-4 or more.
_TOL = {"bullet": 1e-8, "spring": 1e-8}


def _reference(contact: str):
    d = np.load(DATA / FILES[contact])
    return ([str(c) for c in d["columns"]], d["values"], [str(c) for c in d["pose_columns"]], d["poses"])


@pytest.fixture(scope="module", params=["bullet", "spring"])
def pair(request):
    contact = request.param
    return contact, _reference(contact), simulate(CONFIG, contact=contact, vehicle=VEHICLE)


def test_reference_run_timeseries_is_reproduced(pair):
    contact, (cols, values, _, _), result = pair
    ts = result.timeseries
    assert [c for c in ts.columns if c not in ADDED_COLUMNS] == cols
    got = ts[cols].to_numpy(dtype=np.float64)
    assert got.shape == values.shape
    tol = _TOL[contact]
    for j, c in enumerate(cols):
        # the scale of a column (its largest magnitude) makes one relative tolerance fit N, rad and m
        scale = max(float(np.max(np.abs(values[:, j]))), 1e-300)
        err = float(np.max(np.abs(got[:, j] - values[:, j])))
        assert err <= tol * scale, f"{contact}: column {c} differs by {err:.3g} (scale {scale:.3g}, tol {tol:g})"


def test_reference_run_poses_and_events_are_reproduced(pair):
    contact, (_, _, pcols, poses), result = pair
    got = result.poses[pcols].to_numpy(dtype=np.float64)
    tol = _TOL[contact]
    scale = np.maximum(np.max(np.abs(poses), axis=0), 1e-300)
    err = np.max(np.abs(got - poses), axis=0)
    assert np.all(err <= tol * scale), f"{contact}: poses differ by up to {dict(zip(pcols, err.tolist()))}"
    # the recorded run: no rollover, four manoeuvre phases, the full 8 s
    assert result.summary["rolled_over"] is False
    assert result.summary["duration_recorded_s"] == pytest.approx(8.0, abs=1e-12)
    assert [e.time_s for e in result.events if e.kind == "phase"] == pytest.approx([0.0, 1.01, 2.93, 6.78], abs=1e-9)


def test_scalar_tyre_forces_are_the_tyre_modules_combined_slip_law():
    """The hot path's per-wheel tyre maths (``sim._tyre_forces_scalar``) against the vectorised
    ``testbed.vehicle.tyre.tyre_forces`` over loads from 0 to 4 F_z0 per tyre (past the μ and stiffness
    floors), slips to ±1 and slip angles to ±1.5 rad (the clip), single and dual sets, including zero
    slip (the secant limits). Tolerance 1e-12 relative to the friction bound μ F_z: the only
    differences are libm vs numpy SIMD ulps in tan, atan, sin and hypot (a few 1e-16 each)."""
    from testbed.sim import simulator as sim_mod
    from testbed.vehicle.params import TyreParams
    from testbed.vehicle.tyre import tyre_forces

    tyre = TyreParams()
    consts = {n: sim_mod._tyre_consts_for(tyre, float(n)) for n in (1, 2)}
    rng = np.random.default_rng(7)
    fz = np.concatenate([[0.0, 1e-9, 1.0], rng.uniform(0.0, 8.0 * tyre.nominal_load_n, 400)])
    kap = np.concatenate([[0.0, 0.0, 1e-12], rng.uniform(-1.0, 1.0, 400)])
    alpha = np.concatenate([[0.0, 1e-12, 0.0], rng.uniform(-1.6, 1.6, 400)])
    kap[::7], alpha[::11] = 0.0, 0.0  # pure-slip cases
    for n in (1, 2):
        fx_ref, fy_ref = tyre_forces(fz, kap, alpha, tyre, n)
        ta = np.tan(np.clip(alpha, -1.5, 1.5))
        got = np.array(
            [sim_mod._tyre_forces_scalar(float(f), float(k), float(t), consts[n]) for f, k, t in zip(fz, kap, ta)]
        )
        bound = 1.2 * tyre.friction_peak * fz + 1.0  # ≥ μ(F_z) F_z (μ ≤ 1.09 μ_peak at zero load)
        assert np.all(np.abs(got[:, 0] - fx_ref) <= 1e-12 * bound)
        assert np.all(np.abs(got[:, 1] - fy_ref) <= 1e-12 * bound)
