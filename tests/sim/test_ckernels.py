"""The C kernels (``testbed.sim._kernels``, the default backend) are the scalar reference maths bit for
bit, over the states of real runs (both contact models, tyre model on and off, an airborne wheel), and a
bad call raises TypeError or ValueError instead of crashing."""

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from testbed.sim import kernel_arrays as ka
from testbed.sim.client import (
    JS_POS,
    JS_VEL,
    LINK_ANG_VEL,
    LINK_LIN_VEL,
    LINK_WORLD_ORN,
    LINK_WORLD_POS,
    contact_sums,
    p,
)
from testbed.sim.kernel import TAN_ALPHA_MAX, _tyre_forces_scalar, carrier_slips, spring_contact
from testbed.sim.simulator import Simulator
from testbed.vehicle.params import default_vehicle
from testbed.vehicle.suspension import roll_spring_torque_nm

ck = pytest.importorskip("testbed.sim._kernels", reason="the C extension is not built")

DT = 0.001
SMOOTH = 0.5  # simulator._SPIN_SIGN_SMOOTHING_RADPS


def test_the_extension_was_built_with_the_python_sides_constants(monkeypatch):
    """The C source's slip regularising speed and output layout are those of ``testbed.sim.kernel`` and
    ``kernel_arrays``; a build that differs (a stale extension) is refused in one line, naming the fix."""
    from testbed.sim import kernel
    from testbed.sim.client import SimulationError

    assert (ck.SLIP_V_MIN_MPS, ck.OUT_ROWS, ck.SC_N) == (kernel.SLIP_V_MIN_MPS, ka.OUT_ROWS, ka.SC_N)
    monkeypatch.setattr(ka, "OUT_ROWS", ka.OUT_ROWS + 1)
    with pytest.raises(SimulationError, match="built from another source.*pip install -e"):
        Simulator(default_vehicle("full"), DT)


def test_py_hypot_is_cpythons_hypot_bit_for_bit():
    """The kernels' hypot against ``math.hypot`` over magnitudes from 1e-290 to 1e300 and ratios from
    1e-16 to 1e6 (normal numbers), zeros, infinities and nans."""
    rng = np.random.default_rng(3)
    n = 20000
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-290, 300, n)
    y = x * rng.normal(size=n) * 10.0 ** rng.uniform(-16, 6, n)
    pairs = [*zip(x.tolist(), y.tolist()), (0.0, 0.0), (-0.0, 3.0), (3.0, 4.0), (1e308, 1e308)]
    pairs += [(math.inf, math.nan), (math.nan, 1.0), (-math.inf, 2.0)]
    for a, b in pairs:
        got, want = ck.py_hypot(a, b), math.hypot(a, b)
        assert got == want or (math.isnan(got) and math.isnan(want)), (a, b, got, want)


# --------------------------------------------------------------------------------------------------
# States of real runs
# --------------------------------------------------------------------------------------------------
def _readings(sim):
    """The wheel kernel's PyBullet inputs now: (js, ls, Bullet's contact sums)."""
    b, c = sim.body, sim.client
    js = p.getJointStates(b, sim._query_joints, c)
    ls = p.getLinkStates(b, sim._query_links, 1, 1, c)
    fz_b, mx, my = (np.array(a) for a in contact_sums(c, b, sim.ground, sim._slot_of_link, sim._n_wheels))
    return js, ls, fz_b, mx, my


def _airborne(ls, fz_b, slot):
    """The same readings with wheel ``slot`` lifted 1 m (no spring contact) and no Bullet contact."""
    s = ls[slot]
    pos = s[LINK_WORLD_POS]
    lifted = (*s[:LINK_WORLD_POS], (pos[0], pos[1], pos[2] + 1.0), *s[LINK_WORLD_POS + 1 :])
    fz = fz_b.copy()
    fz[slot] = 0.0
    return (*ls[:slot], lifted, *ls[slot + 1 :]), fz


def _run_states(contact, static_friction=None):
    """(sim, [(js, ls, fz_b, mx, my), ...]) over a steered and driven run (or at rest with
    ``static_friction``), snapshot against the scalar one at each collected step."""
    veh = default_vehicle("full")
    if static_friction is None:
        sim = Simulator(veh, DT, initial_speed_mps=20.0, contact=contact)
    else:
        sim = Simulator(veh, DT, static_friction=static_friction)
    assert sim.jit  # the C kernels
    states = []
    for k in range(601):
        if k in (0, 1, 60, 250, 430, 600):
            states.append(_readings(sim))
            _assert_same_state(sim.state(), sim.state_reference())
        steer = 0.06 * math.sin(2.0 * math.pi * k * DT / 0.6)
        sim.step(steer if static_friction is None else 0.0, 6000.0 if static_friction is None else 0.0)
    return sim, states


def _assert_same_state(got, want):
    """Every field of two ``SimState``s bit for bit (arrays: the same bytes; floats: the same bits)."""
    names = [f.name for f in dataclasses.fields(want)]
    assert sorted(got.__dict__) == sorted(names)
    for n in names:
        a, b = getattr(got, n), getattr(want, n)
        if isinstance(b, np.ndarray):
            assert a.shape == b.shape and a.dtype == b.dtype and not a.flags.writeable, n
            assert a.tobytes() == b.tobytes(), n
        elif isinstance(b, float):
            assert type(a) is float and np.float64(a).tobytes() == np.float64(b).tobytes(), (n, a, b)
        else:
            assert a == b and type(a) is type(b), n


def _reference_wheels(sim, ls, js, spring, tyre_on, fz_b, mx, my, q_drive):
    """What ``wheel_kernel`` writes, from the scalar functions of ``testbed.sim.kernel`` and
    ``testbed.vehicle.suspension`` and the torque formula of ``Simulator._wheel_forces``; NaN where the
    kernel writes nothing (its buffers start as NaN)."""
    n, m = sim._n_wheels, sim._model
    out = np.full((ka.OUT_ROWS, n), np.nan)
    tq = np.full(n + m.n_axles, np.nan)
    react = [[0.0] * 3 for _ in range(3)]
    for w in sim._wheels:
        i = w.slot
        s = ls[i]
        (px, py, pz), (qx, qy, qz, qw) = s[LINK_WORLD_POS], s[LINK_WORLD_ORN]
        (vx0, vy0, vz0), (ox, oy, oz) = s[LINK_LIN_VEL], s[LINK_ANG_VEL]
        spin = js[i][JS_VEL]
        yx, yy, yz = 2.0 * (qx * qy - qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz + qw * qx)
        if spring:
            f, cx, cy = spring_contact(w.spheres, px, py, pz, yx, yy, yz, vz0, ox * yy - oy * yx)
        else:
            f = float(fz_b[i])
            cx, cy = (mx[i] / f + vx0 * DT, my[i] / f + vy0 * DT) if f > 0.0 else (px, py)
        out[ka.OUT_FZ, i], out[ka.OUT_APPLY, i] = f, 0.0
        if not tyre_on:
            out[ka.OUT_FX, i] = out[ka.OUT_FY, i] = 0.0
            continue
        r_e = w.rolling_radius_m
        hx, hy, kap, ta = carrier_slips(px, py, pz, cx, cy, vx0, vy0, ox, oy, oz, yx, yy, yz, spin, r_e)
        fzs = f if f > 0.0 else 0.0
        fx, fy = _tyre_forces_scalar(fzs, kap, ta, w.tyre_consts)
        out[ka.OUT_FX, i], out[ka.OUT_FY, i] = fx, fy
        if f > 0.0:
            world = (fx * hx - fy * hy, fx * hy + fy * hx, f if spring else 0.0, cx, cy, 1.0)
            for r, v in zip((ka.OUT_FX_W, ka.OUT_FY_W, ka.OUT_FZ_W, ka.OUT_CX, ka.OUT_CY, ka.OUT_APPLY), world):
                out[r, i] = v
        t = -w.rolling_resistance * fzs * r_e * math.tanh(spin / SMOOTH)
        if w.driven:
            t += q_drive
            for j, y in enumerate((yx, yy, yz)):
                react[0][j] -= q_drive * y
        t -= (r_e - pz) * fx
        tq[i] = t
        for j, y in enumerate((yx, yy, yz)):
            react[w.reaction_row][j] += t * y
    for a, (kk, cc) in enumerate(zip(m.roll_stiffness_nm_per_rad, m.roll_damping_nms_per_rad)):
        s = js[n + a]
        tq[n + a] = roll_spring_torque_nm(s[JS_POS], s[JS_VEL], kk, cc)
    return out, tq, np.array(react)


def _wheel_args(sim, js, ls, spring, tyre_on, fz_b, mx, my, q_drive):
    """The 23 arguments of ``wheel_kernel`` and its (NaN-filled) output buffers."""
    k = sim._kernel_consts
    n, na = sim._n_wheels, sim._model.n_axles
    out, tq, react = np.full((ka.OUT_ROWS, n), np.nan), np.full(n + na, np.nan), np.full((3, 3), np.nan)
    args = [
        ls, js, spring, tyre_on, fz_b, mx, my, DT, q_drive, SMOOTH, TAN_ALPHA_MAX,
        k["sph"], k["n_sph"], k["r_e_a"], k["f_r_a"], k["kc"], k["driven"], k["row_a"], k["roll_k"],
        k["roll_c"], out, tq, react,
    ]  # fmt: skip
    return args, out, tq, react


def _check_wheels(sim, js, ls, fz_b, mx, my, spring, tyre_on, kernel=None):
    kernel = kernel or ck.wheel_kernel
    q_drive = 6000.0 * sim._model.drive_share
    args, out, tq, react = _wheel_args(sim, js, ls, spring, tyre_on, fz_b, mx, my, q_drive)
    chk = kernel(*args)
    assert math.isfinite(chk)
    ref_out, ref_tq, ref_react = _reference_wheels(sim, ls, js, spring, tyre_on, fz_b, mx, my, q_drive)
    for w in sim._wheels:
        assert out[:, w.slot].tobytes() == ref_out[:, w.slot].tobytes(), (w.name, out[:, w.slot], ref_out[:, w.slot])
    assert tq.tobytes() == ref_tq.tobytes(), (tq, ref_tq)
    assert react.tobytes() == ref_react.tobytes(), (react, ref_react)
    return out


@pytest.fixture(scope="module", params=["spring", "bullet", "static"])
def run(request):
    """A real run's states: steered and driven with either contact model, or at rest with the tyre
    model off (``static_friction``, Bullet's contacts); the snapshot is checked field by field against
    the scalar one at each of them (``_run_states``)."""
    if request.param == "static":
        sim, states = _run_states("bullet", static_friction=0.9)
        spring = False
    else:
        sim, states = _run_states(request.param)
        spring = request.param == "spring"
    yield sim, states, spring
    sim.close()


@pytest.mark.parametrize("tyre_on", [True, False])
def test_the_c_wheel_kernel_is_the_scalar_reference_wheel_by_wheel(run, tyre_on):
    """``wheel_kernel`` against the scalar maths, every output of every wheel bit for bit (including
    what it leaves unwritten), at six states of a run, and with one wheel airborne."""
    sim, states, spring = run
    loaded = 0
    for js, ls, fz_b, mx, my in states:
        out = _check_wheels(sim, js, ls, fz_b, mx, my, spring, tyre_on)
        loaded += int(np.sum(out[ka.OUT_FZ] > 0.0))
        ls2, fz2 = _airborne(ls, fz_b, 3)
        out = _check_wheels(sim, js, ls2, fz2, mx, my, spring, tyre_on)
        assert out[ka.OUT_FZ, 3] <= 0.0 and out[ka.OUT_APPLY, 3] == 0.0
    assert loaded >= 5 * sim._n_wheels  # the states carry load (not only the airborne branch)


def test_the_c_snapshot_before_the_first_step_and_steered_and_driven_is_the_scalar_one():
    """``Simulator.state()`` on the C snapshot against ``state_reference()``, every field bit for bit,
    before the first step (no one-step accelerations) and in a left turn (every term non-zero)."""
    with Simulator(default_vehicle("full"), DT, initial_speed_mps=20.0) as sim:
        _assert_same_state(sim.state(), sim.state_reference())
        for _ in range(400):
            sim.step(0.06, 6000.0)
        st = sim.state()
        _assert_same_state(st, sim.state_reference())
        assert st.tip_side_trailer == "right" and abs(st.ay_trailer_mps2) > 0.5 and st.llt_b > 0.05


def test_a_default_simulator_runs_the_c_kernels_and_imports_no_numba():
    code = (
        "import sys; from testbed.sim.simulator import Simulator; from testbed.vehicle.params import default_vehicle\n"
        "s = Simulator(default_vehicle('full'), 0.001, initial_speed_mps=10.0); s.step(0.0, 0.0); s.state()\n"
        "print(s.jit, 'numba' in sys.modules, type(s._wheel_step).__name__)"
    )
    env = {k: v for k, v in os.environ.items() if k != "LLT_TESTBED_JIT"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["True", "False", "builtin_function_or_method"]


def test_without_the_extension_the_simulator_warns_and_runs_the_scalar_python(monkeypatch):
    import testbed.sim

    monkeypatch.delattr(testbed.sim, "_kernels", raising=False)
    monkeypatch.setitem(sys.modules, "testbed.sim._kernels", None)  # import fails
    with pytest.warns(RuntimeWarning, match="_kernels unavailable"):
        sim = Simulator(default_vehicle("full"), DT, initial_speed_mps=10.0)
    with sim:
        assert sim.jit is False
        sim.step(0.0, 0.0)
        assert sim.state().speed_mps > 9.0


# --------------------------------------------------------------------------------------------------
# Argument checks: an exception, never a crash, and nothing written
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sim():
    with Simulator(default_vehicle("full"), DT, initial_speed_mps=20.0) as s:
        for _ in range(3):
            s.step(0.02, 1000.0)
        yield s


def _bad_wheel_cases(args):
    """(index of the argument, replacement, exception) for ``wheel_kernel``."""
    ls, js = args[0], args[1]
    sph, kc, out = args[11], args[15], args[20]
    seven = (ls[0][:7], *ls[1:])
    short_pos = ((ls[0][0][:2], *ls[0][1:]), *ls[1:])
    none_in = (((None, 0.0, 0.0), *ls[0][1:]), *ls[1:])
    ro = out.copy()
    ro.setflags(write=False)
    return [
        (0, ls[:-1], ValueError),  # one link state missing
        (0, (*ls, ls[0]), ValueError),  # one too many
        (0, seven, ValueError),  # a link state without its velocities
        (0, short_pos, ValueError),  # a 2-vector position
        (0, none_in, TypeError),  # None for a float
        (0, np.zeros((11, 8)), TypeError),  # not a tuple
        (0, None, TypeError),
        (1, js[:-1], ValueError),
        (1, (*js[:-1], (0.0,)), ValueError),  # a joint state without its velocity
        (1, (*js[:-1], ("a", 0.0)), TypeError),
        (2, object(), None),  # truthiness: any object is accepted as a bool
        (4, np.zeros(9), ValueError),  # wrong length
        (4, [0.0] * 10, TypeError),  # a list, not an array
        (4, np.zeros(10, dtype=np.float32), TypeError),
        (5, np.zeros(20)[::2], ValueError),  # not contiguous
        (7, "0.001", TypeError),
        (7, None, TypeError),
        (11, np.ascontiguousarray(sph[:, :, :3]), ValueError),  # wrong shape
        (11, sph.reshape(10, -1), ValueError),  # wrong rank
        (12, np.full(10, sph.shape[1] + 1, dtype=np.int64), ValueError),  # more spheres than rows
        (12, np.full(10, -1, dtype=np.int64), ValueError),
        (12, np.ones(10), TypeError),  # float for int64
        (12, np.ones(10, dtype=np.int32), TypeError),
        (13, np.zeros((10, 1)), ValueError),
        (15, np.asfortranarray(np.zeros((10, 16))), ValueError),  # Fortran order
        (15, kc.astype(np.float32), TypeError),
        (16, np.ones(10, dtype=np.int64), TypeError),  # int64 for bool
        (17, np.full(10, 3, dtype=np.int64), ValueError),  # a reaction row past the three bodies
        (18, np.zeros(4), ValueError),  # 4 axles: js, torques and roll_c no longer match
        (20, ro, ValueError),  # read-only output
        (20, np.zeros((9, 20))[:, ::2], ValueError),
        (20, np.zeros((8, 10)), ValueError),
        (21, np.zeros(14), ValueError),
        (22, np.zeros(9), ValueError),
        (22, bytearray(72), TypeError),  # a writable buffer of bytes, not float64
    ]


def _each_bad_argument_raises(fn, good, cases):
    """``fn(*good)`` with one argument replaced per case, ``(index, bad value, exception)``, raises that
    exception with a message."""
    for k, bad, exc in cases:
        a = list(good)
        a[k] = bad
        with pytest.raises(exc) as e:
            fn(*a)
        assert str(e.value), k


def test_wheel_kernel_rejects_bad_arguments_without_writing(sim):
    js, ls, fz_b, mx, my = _readings(sim)
    args, out, tq, react = _wheel_args(sim, js, ls, True, True, fz_b, mx, my, 100.0)
    for k, bad, exc in _bad_wheel_cases(args):
        a = list(args)
        a[k] = bad
        if exc is None:
            ck.wheel_kernel(*a)
            out[:], tq[:], react[:] = np.nan, np.nan, np.nan
            continue
        with pytest.raises(exc) as e:
            ck.wheel_kernel(*a)
        assert str(e.value), k
        # the checks come before any write (the outputs still hold their NaN fill)
        assert np.isnan(out).all() and np.isnan(tq).all() and np.isnan(react).all(), (k, str(e.value))
    with pytest.raises(TypeError, match="23 positional"):
        ck.wheel_kernel(*args[:-1])
    with pytest.raises(TypeError):
        ck.wheel_kernel(*args[:-1], react=args[-1])
    assert math.isfinite(ck.wheel_kernel(*args))  # the good call still works


def _snapshot_args(sim):
    c, b = sim.client, sim.body
    pb, qb = p.getBasePositionAndOrientation(b, c)
    vb, wb = p.getBaseVelocity(b, c)
    tl = p.getLinkState(b, sim._model.trailer_link, 1, 1, c)
    js = p.getJointStates(b, sim._state_joints, c)
    ws = p.getLinkStates(b, sim._wheel_links, 0, 1, c)
    k = sim._snap_consts
    m = sim._model
    prev = sim._trailer_prev
    return [
        pb, qb, vb, wb, tl, prev, True, js, ws, sim._k_fz.copy(), sim._k_fx.copy(), sim._k_fy.copy(), sim._n_buf,
        DT, sim._kingpin_load_n, k["points"], m.tractor_sprung_weight_n, k["outer_off"], k["tip_slots"],
        k["tip_n"], k["llt_slots"], m.n_axles, sim._steer_rows[0], sim._steer_rows[1],
    ]  # fmt: skip


def test_snapshot_kernel_rejects_bad_arguments(sim):
    args = _snapshot_args(sim)
    buf, sc = ck.snapshot_kernel(*args)
    assert buf.shape == (sim._n_buf,) and sc.shape == (ka.SC_N,) and buf.flags.writeable
    pb, tl, js, ws = args[0], args[4], args[7], args[8]
    tip_n = args[19].copy()
    tip_n[2] = 0
    llt = args[20].copy()
    llt[1, 1] = 10
    cases = [
        (0, pb[:2], ValueError),
        (0, np.zeros(3), TypeError),  # an array where PyBullet gives a tuple
        (1, (0.0, 0.0, 0.0, "1"), TypeError),
        (4, tl[:6], ValueError),  # without velocities
        (5, None, TypeError),  # has_prev with no previous state
        (7, js[:14], ValueError),  # too few joints for 10 wheels, 5 axles and the fifth wheel
        (8, ws[:-1], ValueError),
        (8, (*ws[:-1], ws[0][:1]), ValueError),
        (9, np.zeros(1), ValueError),  # fewer than 2 wheels
        (10, np.zeros(9), ValueError),
        (11, np.zeros(20)[::2], ValueError),
        (12, sim._n_buf + 1, ValueError),
        (12, float(sim._n_buf), TypeError),
        (14, None, TypeError),
        (15, np.zeros((5, 3)), ValueError),
        (17, np.zeros(10, dtype=np.int64), TypeError),
        (19, tip_n, ValueError),  # an empty row of wheels: its mean would divide by zero
        (20, llt, ValueError),
        (21, -1, ValueError),
        (21, 6, ValueError),  # n_buf no longer matches
        (22, len(js), ValueError),
        (23, -1, ValueError),
        (23, 1.0, TypeError),
    ]
    _each_bad_argument_raises(ck.snapshot_kernel, args, cases)
    with pytest.raises(TypeError, match="24 positional"):
        ck.snapshot_kernel(*args[:-1])
    a = list(args)
    a[5], a[6] = None, False  # without has_prev, prev is not read
    ck.snapshot_kernel(*a)
    b2, s2 = ck.snapshot_kernel(*args)
    assert b2.tobytes() == buf.tobytes() and s2.tobytes() == sc.tobytes()


# --- WheelStep: wheel_kernel with its constants bound, making the PyBullet calls itself ---------------------


class _Recorder:
    """A stand-in for applyExternalForce / applyExternalTorque: records (name, args), optionally raises."""

    def __init__(self, calls, name, exc=None):
        self.calls, self.name, self.exc = calls, name, exc

    def __call__(self, *args, **kw):
        assert not kw
        self.calls.append((self.name, args))
        if self.exc is not None:
            raise self.exc
        return None


def _wheel_step_args(sim, spring, out, tq, react, force, torque):
    """The 23 arguments of ``wheel_step``."""
    k = sim._kernel_consts
    return [
        k["sph"], k["n_sph"], k["r_e_a"], k["f_r_a"], k["kc"], k["driven"], k["row_a"], k["roll_k"], k["roll_c"],
        out, tq, react, spring, DT, SMOOTH, TAN_ALPHA_MAX, force, torque, sim.body, sim._wheel_links,
        sim._model.reaction_links, p.WORLD_FRAME, sim.client,
    ]  # fmt: skip


def _expected_calls(sim, out, react, tyre_on):
    """The calls Simulator._forces_compiled made in Python before WheelStep (from wheel_kernel's outputs)."""
    if not tyre_on:
        return []
    b, c, w = sim.body, sim.client, p.WORLD_FRAME
    fxw, fyw, fzw, cxs, cys, apply = out.tolist()[:6]
    calls = [
        ("force", (b, lk, (fxw[i], fyw[i], fzw[i]), (cxs[i], cys[i], 0.0), w, c))
        for i, lk in enumerate(sim._wheel_links)
        if apply[i]
    ]
    calls += [("torque", (b, lk, tuple(t3), w, c)) for lk, t3 in zip(sim._model.reaction_links, react.tolist())]
    return calls


def _same(a, b):
    """Equal to the bit (floats by their bytes, through tuples), and of the same types."""
    if isinstance(a, tuple):
        return isinstance(b, tuple) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float):
        return type(b) is float and np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("tyre_on", [True, False])
def test_wheel_step_is_wheel_kernel_then_the_pybullet_calls_bit_for_bit(run, tyre_on):
    """``WheelStep.step``: the outputs of ``wheel_kernel`` bit for bit, the returned lists its rows, and the
    applyExternalForce / applyExternalTorque calls of the former Python loop (same arguments to the bit, same
    order), at the states of a run and with one wheel airborne."""
    sim, states, spring = run
    n, na = sim._n_wheels, sim._model.n_axles
    q_drive = 6000.0 * sim._model.drive_share
    cases = [*states, (states[3][0], *_airborne(states[3][1], states[3][2], 4), *states[3][3:])]
    for js, ls, fz_b, mx, my in cases:
        args, out_r, tq_r, react_r = _wheel_args(sim, js, ls, spring, tyre_on, fz_b, mx, my, q_drive)
        chk_r = ck.wheel_kernel(*args)
        calls = []
        out, tq, react = np.full((ka.OUT_ROWS, n), np.nan), np.full(n + na, np.nan), np.full((3, 3), np.nan)
        ws = ck.wheel_step(
            *_wheel_step_args(sim, spring, out, tq, react, _Recorder(calls, "force"), _Recorder(calls, "torque"))
        )
        contacts = (None, None, None) if spring else (fz_b.tolist(), mx.tolist(), tuple(my.tolist()))
        chk, torques, fz, fx, fy = ws.step(ls, js, tyre_on, q_drive, *contacts)
        assert _same(chk, chk_r)
        assert out.tobytes() == out_r.tobytes() and tq.tobytes() == tq_r.tobytes()
        assert react.tobytes() == react_r.tobytes()
        assert _same(tuple(torques), tuple(tq_r.tolist())) and type(torques) is list
        for got, row in ((fz, ka.OUT_FZ), (fx, ka.OUT_FX), (fy, ka.OUT_FY)):
            assert type(got) is list and _same(tuple(got), tuple(out_r[row].tolist()))
        want = _expected_calls(sim, out_r, react_r, tyre_on)
        assert len(calls) == len(want) and all(_same(a, b) for a, b in zip(calls, want)), (calls, want)


def test_wheel_step_with_a_non_finite_state_makes_no_call(sim):
    js, ls, fz_b, mx, my = _readings(sim)
    s = ls[2]
    nan_ls = (*ls[:2], (*s[:LINK_WORLD_POS], (math.nan, 0.0, 0.0), *s[LINK_WORLD_POS + 1 :]), *ls[3:])
    calls = []
    out, tq, react = np.zeros((ka.OUT_ROWS, 10)), np.zeros(15), np.zeros((3, 3))
    ws = ck.wheel_step(*_wheel_step_args(sim, True, out, tq, react, _Recorder(calls, "f"), _Recorder(calls, "t")))
    chk = ws.step(nan_ls, js, True, 100.0, None, None, None)[0]
    assert math.isnan(chk) and calls == []


def test_wheel_step_propagates_the_pybullet_exceptions(sim):
    """An exception of apply_force / apply_torque comes out of step as it is (no later call is made);
    PyBullet's own error (a client that is not connected) too."""
    js, ls, *_ = _readings(sim)
    out, tq, react = np.zeros((ka.OUT_ROWS, 10)), np.zeros(15), np.zeros((3, 3))
    for which in ("force", "torque"):
        calls = []
        err = ValueError("from " + which)
        f = _Recorder(calls, "force", err if which == "force" else None)
        t = _Recorder(calls, "torque", err if which == "torque" else None)
        ws = ck.wheel_step(*_wheel_step_args(sim, True, out, tq, react, f, t))
        with pytest.raises(ValueError, match="from " + which) as e:
            ws.step(ls, js, True, 100.0, None, None, None)
        assert e.value is err and calls[-1][0] == which
        assert sum(name == which for name, _ in calls) == 1  # stopped at the first failing call
    a = _wheel_step_args(sim, True, out, tq, react, p.applyExternalForce, p.applyExternalTorque)
    a[-1] = sim.client + 1000  # not connected
    with pytest.raises(p.error):
        ck.wheel_step(*a).step(ls, js, True, 100.0, None, None, None)
    a[-1] = sim.client
    a[-5] = "body"  # the int arguments are checked when bound
    with pytest.raises(TypeError, match="body"):
        ck.wheel_step(*a)


def test_wheel_step_rejects_bad_arguments(sim):
    js, ls, fz_b, mx, my = _readings(sim)
    out, tq, react = np.zeros((ka.OUT_ROWS, 10)), np.zeros(15), np.zeros((3, 3))
    good = _wheel_step_args(sim, True, out, tq, react, p.applyExternalForce, p.applyExternalTorque)
    sph, kc = good[0], good[4]
    ro = out.copy()
    ro.setflags(write=False)
    cases = [
        (0, np.ascontiguousarray(sph[:, :, :3]), ValueError),
        (1, np.full(10, -1, dtype=np.int64), ValueError),
        (1, np.ones(10), TypeError),
        (2, np.zeros((10, 1)), ValueError),
        (4, kc.astype(np.float32), TypeError),
        (5, np.ones(10, dtype=np.int64), TypeError),
        (6, np.full(10, 3, dtype=np.int64), ValueError),
        (7, np.zeros(4), ValueError),  # 4 axles: torques and roll_c no longer match
        (9, ro, ValueError),
        (10, np.zeros(14), ValueError),
        (11, [0.0] * 9, TypeError),
        (13, "0.001", TypeError),
        (15, None, TypeError),
        (16, None, TypeError),  # not callable
        (17, 1, TypeError),
        (18, 1.0, TypeError),
        (19, sim._wheel_links[:-1], ValueError),
        (19, [float(x) for x in sim._wheel_links], TypeError),
        (19, 3, TypeError),
        (20, (1, 2), ValueError),
        (21, None, TypeError),
        (22, "0", TypeError),
    ]
    _each_bad_argument_raises(ck.wheel_step, good, cases)
    with pytest.raises(TypeError, match="23 positional"):
        ck.wheel_step(*good[:-1])
    with pytest.raises(TypeError):
        ck.WheelStep()  # made by wheel_step only
    ws = ck.wheel_step(*good)
    bullet = list(good)
    bullet[12] = False
    wb = ck.wheel_step(*bullet)
    fz, mxl, myl = fz_b.tolist(), mx.tolist(), my.tolist()
    step_cases = [
        (ws, (ls[:-1], js, True, 1.0, None, None, None), ValueError),
        (ws, (ls, js[:-1], True, 1.0, None, None, None), ValueError),
        (ws, (None, js, True, 1.0, None, None, None), TypeError),
        (ws, (ls, js, True, "1", None, None, None), TypeError),
        (ws, (ls, js, True, 1.0, fz, mxl, myl), TypeError),  # the spring contact takes no contact sums
        (wb, (ls, js, True, 1.0, None, None, None), TypeError),
        (wb, (ls, js, True, 1.0, fz[:-1], mxl, myl), ValueError),
        (wb, (ls, js, True, 1.0, fz, mxl, np.zeros(10)), TypeError),  # tuples or lists
        (wb, (ls, js, True, 1.0, fz, [*mxl[:-1], "0"], myl), TypeError),
    ]
    for obj, a, exc in step_cases:
        with pytest.raises(exc) as e:
            obj.step(*a)
        assert str(e.value)
    with pytest.raises(TypeError, match="7 positional"):
        ws.step(ls, js, True, 1.0, None, None)
    assert math.isfinite(ws.step(ls, js, True, 1.0, None, None, None)[0])  # the good calls still work
    assert math.isfinite(wb.step(ls, js, False, 1.0, fz, mxl, myl)[0])
