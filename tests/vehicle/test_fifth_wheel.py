"""The fifth wheel's roll coupling: lash and stiffness; latched by default (the combination rolls over as
one unit), the plate's roll-moment limit (separation) only under the opt-in ``coupler_unlatched`` fault."""

import dataclasses
import math

import numpy as np
import pytest

from testbed.experiment.config import RunConfig
from testbed.experiment.run import simulate
from testbed.sim import simulator as sim_mod
from testbed.vehicle.params import FifthWheelParams, ParameterError, default_vehicle
from testbed.vehicle.suspension import fifth_wheel_roll_torque_nm
from testbed.vehicle.truth import kingpin_static_load_n

# a quick spiral past rollover at full load: the yaw rate rising from 0.5 s over 6 s towards 15 deg/s
# (0.59 g at 80 km/h; about 0.1 g/s on average; measured: trailer wheel lift 3.89 s, drive axle 4.56 s,
# two-wheeling 4.61 s, steer axle 4.75 s, rollover 5.63 s)
SPIRAL = RunConfig(
    manoeuvre="spiral",
    loading="full",
    speed_kmh=80.0,
    duration_s=7.0,
    estimators=(),
    manoeuvre_params={"yaw_rate_dps": 15.0, "lead_in_s": 0.5, "entry_s": 6.0},
)


def _unlatched(loading: str = "full"):
    v = default_vehicle(loading)
    return dataclasses.replace(v, fifth_wheel=dataclasses.replace(v.fifth_wheel, coupler_unlatched=True))


def _first(summary, kind):
    t = [e["time_s"] for e in summary["events"] if e["kind"] == kind]
    return t[0] if t else None


def test_a_latched_coupler_has_no_roll_moment_limit_and_the_fault_has_the_plate_limit():
    fw = FifthWheelParams()
    assert fw.coupler_unlatched is False  # latched by default
    assert fw.roll_moment_limit_nm(115e3) == math.inf == fw.roll_moment_limit_nm(0.0)
    lash, k = fw.roll_lash_rad, fw.roll_stiffness_nm_per_rad
    assert fifth_wheel_roll_torque_nm(0.5 * lash, 0.0, fw, 115e3) == 0.0
    assert fifth_wheel_roll_torque_nm(lash + 0.1, 0.0, fw, 115e3) == pytest.approx(-k * 0.1, rel=1e-12)
    bad = FifthWheelParams(coupler_unlatched=True)
    assert bad.plate_width_m == pytest.approx(0.914)  # a 36 in top plate
    assert bad.roll_moment_limit_nm(115e3) == pytest.approx(0.457 * 115e3, rel=1e-12)
    assert bad.roll_moment_limit_nm(-1.0) == 0.0 == bad.roll_moment_limit_nm(0.0)  # nothing holds a lifted plate
    small = lash + 0.001
    assert fifth_wheel_roll_torque_nm(small, 0.0, bad, 115e3) == pytest.approx(-k * 0.001, rel=1e-12)
    assert fifth_wheel_roll_torque_nm(lash + 0.1, 0.0, bad, 115e3) == pytest.approx(-0.457 * 115e3, rel=1e-12)
    assert fifth_wheel_roll_torque_nm(-lash - 0.1, 0.0, bad, 115e3) == pytest.approx(0.457 * 115e3, rel=1e-12)
    # without a load the coupling is the unlimited spring
    assert fifth_wheel_roll_torque_nm(lash + 0.1, 0.0, bad) == pytest.approx(-k * 0.1, rel=1e-12)
    # vectorised form agrees with the scalar one, both states of the coupler
    phi = np.array([0.0, small, lash + 0.1, -lash - 0.1])
    load = np.array([115e3, 115e3, 115e3, -5.0])
    for f in (fw, bad):
        vec = fifth_wheel_roll_torque_nm(phi, np.zeros(4), f, load)
        ref = [fifth_wheel_roll_torque_nm(float(a), 0.0, f, float(b)) for a, b in zip(phi, load)]
        np.testing.assert_allclose(vec, ref, rtol=1e-12, atol=0)
    with pytest.raises(ParameterError, match="plate_width_m"):
        FifthWheelParams(plate_width_m=0.0)
    with pytest.raises(ParameterError, match="coupler_unlatched"):
        FifthWheelParams(coupler_unlatched=1)


def _spy(monkeypatch):
    seen = []
    orig = sim_mod.fifth_wheel_roll_torque_nm

    def spy(phi, rate, fw, load):
        tau = orig(phi, rate, fw, load)
        seen.append((phi, load, tau))
        return tau

    monkeypatch.setattr(sim_mod, "fifth_wheel_roll_torque_nm", spy)
    return seen


def test_the_combination_rolls_over_as_one_unit_with_a_coupling_that_never_separates(monkeypatch):
    """Default (latched) coupler, a spiral past rollover: trailer wheels lift, then the drive axles,
    then two-wheeling, then the whole vehicle rolls over; the coupling carries more than the old plate
    limit F_k b/2 and the relative roll stays within the lash plus 3°."""
    seen = _spy(monkeypatch)
    veh = default_vehicle("full")
    r = simulate(SPIRAL)
    s = r.summary
    t_lift, t_drive, t_two, t_roll = (
        _first(s, k) for k in ("trailer_wheel_lift", "drive_axle_lift", "two_wheeling_start", "rollover")
    )
    assert s["rolled_over"] and s["rollover_unit"] == "vehicle"
    assert None not in (t_lift, t_drive, t_two, t_roll)
    assert t_lift < t_drive <= t_two < t_roll
    a = np.array(seen)
    half_b = 0.5 * veh.fifth_wheel.plate_width_m
    # the coupling passed more than the plate could have (measured: up to 2.08 F_k b/2, 103 kN m)
    assert np.max(np.abs(a[:, 2]) - half_b * np.maximum(a[:, 1], 0.0)) > 0.1 * half_b * kingpin_static_load_n(veh)
    # relative roll within lash + 3 deg until the rollover (measured: 3.2 deg = lash + 1.7 deg)
    n_settle = 2000
    n_roll = n_settle + int(round(t_roll * 1000))
    assert np.max(np.abs(a[:n_roll, 0])) < veh.fifth_wheel.roll_lash_rad + math.radians(3.0)
    # the margin in the time series: positive until the rollover's sample, negative there
    m = r.timeseries["rollover_margin_m"].to_numpy()
    assert np.all(m[:-1] > 0.0) and m[-1] < 0.0 and m[0] > 1.0


def test_the_coupler_unlatched_fault_separates_at_the_plate_limit_and_tips_the_trailer_alone(monkeypatch):
    """Under the fault the plate separates (the coupling saturates at ± F_k b/2, never beyond) and the
    trailer tips over its outer tyres and the plate edge before the tractor's drive axles lift
    (measured: lift 3.89 s, trailer rollover 5.09 s, no drive-axle lift)."""
    seen = _spy(monkeypatch)
    cfg = dataclasses.replace(SPIRAL, vehicle_params={"coupler_unlatched": True})  # the run's own setting
    veh = cfg.vehicle()
    assert veh == _unlatched()
    r = simulate(cfg)
    s = r.summary
    assert s["rolled_over"] and s["rollover_unit"] == "trailer"
    assert _first(s, "drive_axle_lift") is None and _first(s, "two_wheeling_start") is None
    assert _first(s, "trailer_wheel_lift") < _first(s, "rollover")
    a = np.array(seen)
    half_b = 0.5 * veh.fifth_wheel.plate_width_m
    static = kingpin_static_load_n(veh)
    n_settle = cfg.n_settle_steps
    # straight driving (the last second of settling, the lead-in): the lever-rule load within 0.1 %
    np.testing.assert_allclose(a[n_settle - 1000 : n_settle + 400, 1], static, rtol=1e-3)
    assert np.all(np.abs(a[:, 2]) <= half_b * np.maximum(a[:, 1], 0.0) * (1 + 1e-12) + 1e-9)
    saturated = np.abs(np.abs(a[:, 2]) - half_b * a[:, 1]) < 1e-6 * static
    assert saturated.any(), "the spiral past lift must reach the plate limit"
    t_sat = (np.argmax(saturated) - n_settle) * 1e-3
    assert _first(s, "trailer_wheel_lift") - 1.0 < t_sat < _first(s, "rollover")


def test_the_coupler_fault_lowers_the_dynamic_threshold():
    # a lane change (ISO course x 1.75, 80 km/h, full load) tips the trailer over with the coupler
    # unlatched and only lifts trailer wheels with it latched (measured: lift 3.51 s both, trailer tip-over
    # 10.64 s with the fault)
    mp = {"length_scale": 1.75}
    cfg = RunConfig(
        manoeuvre="dlc_iso", loading="full", speed_kmh=80.0, duration_s=12.0, estimators=(), manoeuvre_params=mp
    )
    assert simulate(cfg, vehicle=_unlatched()).summary["rolled_over"] is True
    assert simulate(cfg).summary["rolled_over"] is False
