"""The numba kernels (``testbed.sim.jit``, the previous backend) are the scalar reference maths bit for
bit, and their on-disk cache never writes into a read-only install; the default ``Simulator`` (the C
kernels of ``testbed.sim._kernels``, pinned in ``tests/sim/test_ckernels.py``) gives the same run as the
scalar Python (``jit=False``) to the bit, and ``LLT_TESTBED_JIT=0`` imports no numba."""

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from testbed.sim import jit
from testbed.sim.client import JS_VEL, LINK_ANG_VEL, LINK_LIN_VEL, LINK_WORLD_ORN, LINK_WORLD_POS, p
from testbed.sim.kernel import TAN_ALPHA_MAX, _tyre_forces_scalar, carrier_slips, spring_contact
from testbed.sim.simulator import Simulator
from testbed.vehicle.params import default_vehicle


def test_py_hypot_is_cpythons_hypot_bit_for_bit():
    """numba's own hypot differs from CPython's in the last bit for ~0.5 % of arguments; ``py_hypot``
    must not differ at all, over magnitudes from 1e-290 to 1e300 and ratios from 1e-16 to 1e6 (normal
    numbers; subnormal arguments, which the vehicle maths never meets, are not pinned)."""
    rng = np.random.default_rng(3)
    n = 20000
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-290, 300, n)
    y = x * rng.normal(size=n) * 10.0 ** rng.uniform(-16, 6, n)
    pairs = [*zip(x.tolist(), y.tolist()), (0.0, 0.0), (-0.0, 3.0), (3.0, 4.0), (1e308, 1e308)]
    pairs += [(math.inf, math.nan), (math.nan, 1.0), (-math.inf, 2.0)]
    for a, b in pairs:
        got, want = jit.py_hypot(a, b), math.hypot(a, b)
        assert got == want or (math.isnan(got) and math.isnan(want)), (a, b, got, want)


@pytest.mark.parametrize("contact", ["spring", "bullet"])
def test_the_kernel_is_the_scalar_reference_wheel_by_wheel(contact):
    """One step's kernel outputs against ``kernel.spring_contact``/``carrier_slips``/``_tyre_forces_scalar``
    and the torque formula of the scalar hot path it replaced, wheel by wheel, exactly (==), in a
    steered, driven state (every wheel loaded and slipping)."""
    veh = default_vehicle("full")
    with Simulator(veh, 0.001, initial_speed_mps=20.0, contact=contact) as sim:
        for _ in range(300):
            sim.step(0.05, 4000.0)
        b, c = sim.body, sim.client
        js = p.getJointStates(b, sim._query_joints, c)
        ls = p.getLinkStates(b, sim._query_links, 1, 1, c)
        k = sim._kernel_consts
        out, tq, react = np.zeros((jit.OUT_ROWS, 10)), np.zeros(10 + 5), np.zeros((3, 3))
        if contact == "bullet":
            from testbed.sim.client import contact_sums

            fz_b, mx, my = (np.array(a) for a in contact_sums(c, b, sim.ground, sim._slot_of_link, 10))
        else:
            fz_b = mx = my = np.zeros(10)
        q_drive, smooth = 4000.0 * sim._model.drive_share, 0.5
        chk = jit.wheel_kernel(
            ls, js, contact == "spring", True, fz_b, mx, my, 0.001, q_drive, smooth, TAN_ALPHA_MAX,
            k["sph"], k["n_sph"], k["r_e_a"], k["f_r_a"], k["kc"], k["driven"], k["row_a"], k["roll_k"],
            k["roll_c"], out, tq, react,
        )  # fmt: skip
        assert math.isfinite(chk)
        ref_react = [[0.0] * 3 for _ in range(3)]
        for w in sim._wheels:
            i = w.slot
            s = ls[i]
            (px, py, pz), (qx, qy, qz, qw) = s[LINK_WORLD_POS], s[LINK_WORLD_ORN]
            (vx0, vy0, vz0), (ox, oy, oz) = s[LINK_LIN_VEL], s[LINK_ANG_VEL]
            spin = js[i][JS_VEL]
            yx, yy, yz = 2.0 * (qx * qy - qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz + qw * qx)
            if contact == "spring":
                f, cx, cy = spring_contact(w.spheres, px, py, pz, yx, yy, yz, vz0, ox * yy - oy * yx)
            else:
                f = fz_b[i]
                cx, cy = (mx[i] / f + vx0 * 0.001, my[i] / f + vy0 * 0.001) if f > 0.0 else (px, py)
            assert f > 0.0
            r_e = w.rolling_radius_m
            hx, hy, kap, ta = carrier_slips(px, py, pz, cx, cy, vx0, vy0, ox, oy, oz, yx, yy, yz, spin, r_e)
            fx, fy = _tyre_forces_scalar(f, kap, ta, w.tyre_consts)
            assert abs(kap) > 1e-6 and abs(ta) > 1e-6  # slipping: the full tyre law acts
            want = (fx * hx - fy * hy, fx * hy + fy * hx, f if contact == "spring" else 0.0, cx, cy, 1.0, f, fx, fy)
            assert tuple(out[:, i].tolist()) == want, w.name
            t = -w.rolling_resistance * f * r_e * math.tanh(spin / smooth)
            if w.driven:
                t += q_drive
                for j, y in enumerate((yx, yy, yz)):
                    ref_react[0][j] -= q_drive * y
            t -= (r_e - pz) * fx
            assert tq[i] == t, w.name
            for j, y in enumerate((yx, yy, yz)):
                ref_react[w.reaction_row][j] += t * y
        assert react.tolist() == ref_react
        m = sim._model
        for a, (kk, cc) in enumerate(zip(m.roll_stiffness_nm_per_rad, m.roll_damping_nms_per_rad)):
            s = js[10 + a]
            assert tq[10 + a] == -kk * s[0] - cc * s[1]


def test_cache_dir_is_the_package_folder_when_writable_else_the_user_cache(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    assert jit.cache_dir_for(pkg) is None
    blocked = tmp_path / "blocked"
    blocked.mkdir()
    (blocked / "__pycache__").write_text("a file where the cache folder would go")  # cannot be created
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_dir_for(blocked) == str(tmp_path / "xdg" / "llt-testbed" / "numba")


def _can_mount_read_only(path: Path) -> bool:
    """Root with mount namespaces (``unshare --mount``): a read-only bind mount can be made."""
    if os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    r = subprocess.run(
        ["unshare", "--mount", "sh", "-c", f"mount --bind {path} {path} && mount -o remount,bind,ro {path}"],
        capture_output=True,
        timeout=30,
    )
    return r.returncode == 0


def test_a_read_only_install_loads_the_kernel_without_writing_into_the_package(tmp_path):
    """A copy of the package on a read-only bind mount (its own mount namespace): a call compiles a numba
    kernel (``jit.py_hypot``; the ``Simulator`` itself no longer uses numba), whose cache must go to
    $XDG_CACHE_HOME; the package folder stays as it was. A writable install caches beside the package
    (numba's default), checked on the same copy."""
    import testbed

    src = Path(testbed.__file__).resolve().parent
    site = tmp_path / "site"
    shutil.copytree(src, site / "testbed", ignore=shutil.ignore_patterns("__pycache__"))
    if not _can_mount_read_only(site):
        pytest.skip("needs root and unshare --mount for a read-only bind mount")
    xdg = tmp_path / "xdg"
    before = sorted(str(q.relative_to(site)) for q in site.rglob("*"))
    code = (
        "import testbed, os; from testbed.sim import jit\n"
        f"assert testbed.__file__.startswith({str(site)!r}), testbed.__file__\n"
        "assert jit.py_hypot(3.0, 4.0) == 5.0\n"
        "print(os.environ.get('NUMBA_CACHE_DIR', '-'))"
    )
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA", "PYTHON"))}
    env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(xdg), PYTHONDONTWRITEBYTECODE="1")
    script = f'mount --bind {site} {site} && mount -o remount,bind,ro {site} && exec {sys.executable} -c "$0"'
    r = subprocess.run(
        ["unshare", "--mount", "sh", "-c", script, code],
        env=env,
        cwd=tmp_path,  # not the checkout: python -c puts the working folder first on sys.path
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == str(xdg / "llt-testbed" / "numba")
    assert sorted(str(q.relative_to(site)) for q in site.rglob("*")) == before  # nothing written
    assert any(q.suffix == ".nbi" for q in xdg.rglob("*"))  # the kernel's cache index went here
    # the same copy, writable: numba caches in testbed/sim/__pycache__, no NUMBA_CACHE_DIR set
    r = subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().splitlines()[-1] == "-"
    assert any(q.suffix == ".nbi" for q in (site / "testbed" / "sim" / "__pycache__").iterdir())


def _assert_same_state(got, want):
    import dataclasses

    names = [f.name for f in dataclasses.fields(want)]
    assert sorted(got.__dict__) == sorted(names)  # every field set, nothing else
    for n in names:
        a, b = getattr(got, n), getattr(want, n)
        if isinstance(b, np.ndarray):
            assert a.shape == b.shape and not a.flags.writeable, n
            assert np.array_equal(a, b, equal_nan=True), n
        elif isinstance(b, float) and math.isnan(b):
            assert math.isnan(a), n
        else:
            assert a == b and type(a) is type(b), n


@pytest.mark.parametrize("contact", ["spring", "bullet"])
def test_the_compiled_snapshot_is_the_scalar_snapshot(contact):
    """``Simulator.state()`` (the C ``snapshot_kernel``) against ``state_reference()`` (``state.snapshot``),
    every field exactly: before the first step (no one-step accelerations), and steered and driven
    (every term non-zero), and the frozen instance refuses assignment like a built one."""
    import dataclasses

    with Simulator(default_vehicle("full"), 0.001, initial_speed_mps=20.0, contact=contact) as sim:
        _assert_same_state(sim.state(), sim.state_reference())
        for _ in range(400):
            sim.step(0.06, 6000.0)
        st = sim.state()
        _assert_same_state(st, sim.state_reference())
        assert st.tip_side_trailer == "right" and st.tip_margin_trailer_m > 0.5  # a left turn
        assert abs(st.ay_trailer_mps2) > 0.5 and st.llt_b > 0.05
        with pytest.raises(dataclasses.FrozenInstanceError):
            st.llt_a = 0.0


@pytest.mark.parametrize("contact", ["spring", "bullet"])
def test_jit_off_runs_the_scalar_path_to_the_same_bits(contact, monkeypatch):
    """``Simulator(jit=False)`` (the scalar Python the kernels replaced) and the compiled default (C) give the
    same run, every column bit for bit: a 1 s lane change after 0.5 s of settling."""
    from testbed.experiment.config import RunConfig
    from testbed.experiment.run import simulate
    from testbed.sim import simulator as sim_mod

    cfg = RunConfig("dlc", "full", 80, duration_s=1.0, settle_s=0.5, estimators=())
    runs = {}
    for on in (True, False):
        monkeypatch.setattr(sim_mod, "JIT_DEFAULT", on)
        runs[on] = simulate(cfg, contact=contact)
    a, b = runs[True].timeseries, runs[False].timeseries
    assert list(a.columns) == list(b.columns)
    assert np.array_equal(a.to_numpy(dtype=float), b.to_numpy(dtype=float), equal_nan=True)


def test_llt_testbed_jit_0_imports_no_numba():
    code = (
        "import sys; from testbed.sim.simulator import Simulator; from testbed.vehicle.params import default_vehicle\n"
        "s = Simulator(default_vehicle('full'), 0.001, initial_speed_mps=10.0); s.step(0.0, 0.0); s.state()\n"
        "print(s.jit, 'numba' in sys.modules)"
    )
    env = {**os.environ, "LLT_TESTBED_JIT": "0"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["False", "False"]
