"""Ground truth: LLT sign and values, reference statics, wheel-lift and rollover events (no pybullet)."""

import math

import numpy as np
import pytest

from testbed.params import G_MPS2, LOADINGS, WHEEL_NAMES, default_vehicle
from testbed.truth import (LIFT_FRACTION, ROLLOVER_ROLL_RAD, UNIT_WHEELS, TruthMonitor, kingpin_static_load_n, llt,
                           llt_units, static_axle_loads_n, static_wheel_loads_n)

I = {w: i for i, w in enumerate(WHEEL_NAMES)}


def test_llt_is_right_minus_left_over_the_sum():
    # conventions.md: LLT = (F_r - F_l) / (F_r + F_l), +1 when the left side carries nothing
    assert llt(30e3, 10e3) == pytest.approx(0.5)
    assert llt([20e3, 20e3], [0.0, 0.0]) == 1.0
    assert llt([0.0, 0.0], [5e3, 5e3]) == -1.0
    assert math.isnan(llt([0.0, 0.0], [0.0, 0.0]))          # airborne: undefined, not 0
    np.testing.assert_allclose(llt(np.array([[3.0, 1.0], [1.0, 1.0]]), np.array([[1.0, 1.0], [1.0, 3.0]])),
                               [2 / 6, -2 / 6])


def test_llt_units_use_drive_axles_for_a_and_trailer_axles_for_b_never_the_steer_axle():
    fz = np.full(10, 10e3)
    # a left turn: right wheels loaded; the steer axle is made extreme to prove it is ignored
    fz[I["steer_l"]], fz[I["steer_r"]] = 0.0, 50e3
    for w in ("drive1_r", "drive2_r"):
        fz[I[w]] = 30e3
    for w in ("trailer1_r", "trailer2_r"):
        fz[I[w]] = 20e3
    a, b = llt_units(fz)
    assert a == pytest.approx((60e3 - 20e3) / 80e3)
    assert b == pytest.approx((40e3 - 20e3) / 60e3)
    assert set(UNIT_WHEELS["tractor"]) == {"drive1_l", "drive1_r", "drive2_l", "drive2_r"}
    # vectorised over rows
    a2, b2 = llt_units(np.vstack([fz, fz]))
    np.testing.assert_allclose(a2, [a, a])
    with pytest.raises(ValueError, match="10 wheels"):
        llt_units(np.ones(9))


@pytest.mark.parametrize("loading", list(LOADINGS))
def test_static_loads_sum_to_the_weight_and_balance_moments(loading):
    v = default_vehicle(loading)
    loads = static_axle_loads_n(v)
    assert list(loads) == [a.name for a in v.axles]
    assert sum(loads.values()) == pytest.approx(v.weight_n, rel=1e-12)
    # Pitch moment of the whole vehicle about O: sum F_i x_i = sum m_j g x_j (level ground, vertical forces)
    t = v.tractor
    moment_masses = G_MPS2 * (t.sprung_mass_kg * t.sprung_cg_x_m + sum(a.unsprung_mass_kg * a.x_m for a in v.axles)
                              + v.trailer_sprung_mass_kg * v.trailer_cg_x_m)
    assert sum(loads[a.name] * a.x_m for a in v.axles) == pytest.approx(moment_masses, rel=1e-12)
    # and the trailer alone about its kingpin: tandem (less its own axles' weight) x lever = weight x lever
    tandem_sprung = 2 * loads["trailer1"] - v.trailer.unsprung_mass_kg * G_MPS2
    lhs = tandem_sprung * (v.fifth_wheel.x_m - v.trailer.axle_group_x_m)
    assert lhs == pytest.approx(v.trailer_sprung_mass_kg * G_MPS2 * v.kingpin_to_trailer_cg_m, rel=1e-12)
    # tandems share equally (walking-beam bogies)
    assert loads["drive1"] == loads["drive2"] and loads["trailer1"] == loads["trailer2"]
    w = static_wheel_loads_n(v)
    assert w.shape == (10,) and w.sum() == pytest.approx(v.weight_n)
    assert w[I["steer_l"]] == w[I["steer_r"]] == pytest.approx(loads["steer"] / 2)


def test_full_load_kingpin_share_is_the_lever_rule_of_table_2():
    # L_B,r / L_B = 6/13 of the trailer's sprung weight sits on the fifth wheel [T2]
    v = default_vehicle("full")
    assert kingpin_static_load_n(v) == pytest.approx(25365.0 * G_MPS2 * 6.0 / 13.0, rel=1e-12)


def test_monitor_records_first_lift_per_wheel_and_unit_and_rollover_once():
    v = default_vehicle("full")
    static = static_wheel_loads_n(v)
    mon = TruthMonitor(static)
    fz = static.copy()
    assert mon.update(0.0, fz, 0.0, 0.0) == []
    fz[I["trailer2_l"]] = 0.5 * LIFT_FRACTION * static[I["trailer2_l"]]   # below 1 % of static
    fz[I["steer_l"]] = 0.0
    ev = mon.update(0.5, fz, 0.05, 0.1)
    kinds = [(e.kind, e.message) for e in ev]
    assert ("wheel_lift", "trailer: first wheel lift") in kinds
    assert mon.wheel_lift_time_s["steer_l"] == 0.5 and mon.wheel_lift_time_s["trailer2_l"] == 0.5
    assert mon.unit_lift_time_s == {"tractor": None, "trailer": 0.5}   # a steer wheel is not the tractor's LLT set
    assert mon.update(0.6, fz, 0.05, 0.1) == []                       # first times only
    ev = mon.update(0.7, fz, 0.1, -(ROLLOVER_ROLL_RAD + 0.01))
    assert [e.kind for e in ev] == ["rollover"] and mon.rolled_over
    assert mon.rollover_time_s == 0.7 and mon.rollover_unit == "trailer"
    assert mon.update(0.8, fz, 0.5, 0.5) == []
    with pytest.raises(ValueError, match="static_fz_n"):
        TruthMonitor(np.ones(3))
