"""The per-step kernels of ``Simulator`` compiled by numba: the previous backend, kept for comparison.

``Simulator`` runs the C extension ``testbed.sim._kernels`` (the same two functions, the same arguments
and outputs, no numba in the process); this module is no longer imported by it. Its constant arrays and
output layout live in ``testbed.sim.kernel_arrays`` (re-exported here).

``wheel_kernel`` does steps 2-6 of the step (``testbed.sim.simulator``'s docstring) on PyBullet's result
tuples as they come (numba unboxes them: ~7 µs for the 11 link states, less than any conversion to an
array in Python): the tyre springs (``kernel.spring_contact``) or Bullet's centre of pressure, the slips
of the wheel carrier (``kernel.carrier_slips``), the combined-slip forces (``kernel._tyre_forces_scalar``),
the spin torques and their housing reactions and the axles' roll springs
(``testbed.vehicle.suspension.roll_spring_torque_nm``). The same equations, constants and order of
operations as those scalar functions (``tests/sim/test_jit.py`` pins them wheel by wheel); numba compiles
without fast-math, so IEEE arithmetic is the same; tan, atan, sin and tanh are libm's as in Python, and
``math.hypot`` is CPython's own algorithm (``py_hypot``): the results are bit for bit those of the
scalar Python (``README.md``, "Performance").

The compiled code is cached on disk (``cache=True``). numba writes its cache beside this file
(``__pycache__``); on a read-only install (the package folder not writable) ``NUMBA_CACHE_DIR`` is set,
before numba is imported, to ``$XDG_CACHE_HOME/llt-testbed/numba`` (default ``~/.cache``), unless the
user set it already: loading the kernel never writes into the installed package.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = [
    "cache_dir_for",
    "wheel_kernel",
    "pack_wheels",
    "py_hypot",
    "snapshot_kernel",
    "OUT_ROWS",
    "SC_N",
    "TIP_SIDES",
]


def cache_dir_for(package_dir: Path) -> str | None:
    """None if numba may cache beside the package (its ``__pycache__`` can be created and written),
    else the user cache folder to use instead (``$XDG_CACHE_HOME/llt-testbed/numba``)."""
    try:
        cache = package_dir / "__pycache__"
        cache.mkdir(exist_ok=True)
        with tempfile.TemporaryFile(dir=cache):
            pass
        return None
    except OSError:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return os.path.join(base, "llt-testbed", "numba")


if "NUMBA_CACHE_DIR" not in os.environ:
    _user_cache = cache_dir_for(Path(__file__).resolve().parent)
    if _user_cache is not None:
        os.environ["NUMBA_CACHE_DIR"] = _user_cache

import math  # noqa: E402  (after the cache folder is chosen: numba reads it on import)
from typing import Any  # noqa: E402

import numba  # noqa: E402
import numpy as np  # noqa: E402

from testbed.sim.kernel_arrays import (  # noqa: E402, F401  (re-exported: the layout shared with the C kernels)
    OUT_APPLY,
    OUT_CX,
    OUT_CY,
    OUT_FX,
    OUT_FX_W,
    OUT_FY,
    OUT_FY_W,
    OUT_FZ,
    OUT_FZ_W,
    OUT_ROWS,
    SC_ARTICULATION,
    SC_AX_TRAILER,
    SC_AY_TRAILER,
    SC_CHK,
    SC_FIFTH_WHEEL,
    SC_LLT_A,
    SC_LLT_B,
    SC_N,
    SC_PITCH_A,
    SC_PITCH_B,
    SC_ROLL_A,
    SC_ROLL_B,
    SC_SPEED,
    SC_STEER_L,
    SC_STEER_R,
    SC_TIP_SIDE_TRACTOR,
    SC_TIP_SIDE_TRAILER,
    SC_TIP_TRACTOR,
    SC_TIP_TRAILER,
    SC_YAW_A,
    SC_YAW_B,
    TIP_ROWS,
    TIP_SIDES,
    pack_snapshot,
    pack_wheels,
)
from testbed.sim.kernel_arrays import SLIP_V_MIN_MPS as _SLIP_V_MIN_MPS  # noqa: E402

_DBL_MIN = 2.2250738585072014e-308


@numba.njit(cache=True, nogil=True, inline="always")
def _dl_mul(x: float, y: float) -> tuple[float, float]:
    """x y as an unevaluated sum hi + lo, exactly (Dekker's mul12, as CPython's ``dl_mul``)."""
    c = 134217729.0 * x  # 2^27 + 1: Veltkamp's split
    xh = c - (c - x)
    xl = x - xh
    c = 134217729.0 * y
    yh = c - (c - y)
    yl = y - yh
    p = xh * yh
    q = xh * yl + xl * yh
    z = p + q
    return z, p - z + q + xl * yl


@numba.njit(cache=True, nogil=True)
def py_hypot(x: float, y: float) -> float:
    """``math.hypot`` of CPython 3.11 for two arguments, bit for bit for normal numbers: its
    ``vector_norm`` (scaling by a power of two, exact squares, a compensated sum and one differential
    correction). numba's own ``math.hypot`` differs from CPython's in the last bit for ~0.5 % of
    arguments, which would change the floating-point results of the scalar hot path it replaces."""
    ax = -x if x < 0.0 else x
    ay = -y if y < 0.0 else y
    if math.isinf(ax) or math.isinf(ay):
        return math.inf
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    mx = ax if ax > ay else ay
    if mx == 0.0:
        return mx
    post = 1.0
    _m, e = math.frexp(mx)
    if e < -1023:  # subnormal: 2^-e would overflow; CPython divides by DBL_MIN first
        ax /= _DBL_MIN
        ay /= _DBL_MIN
        post = _DBL_MIN
        _m, e = math.frexp(mx / _DBL_MIN)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (ax, ay):
        v *= scale
        hi, lo = _dl_mul(v, v)
        s = csum + hi
        frac2 += hi - (s - csum)
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    s = csum + hi
    frac2 += hi - (s - csum)
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return post * (h / scale)


@numba.njit(cache=True, nogil=True)
def wheel_kernel(  # noqa: PLR0913, PLR0915
    ls: Any,
    js: Any,
    spring: bool,
    tyre_on: bool,
    fz_b: np.ndarray,
    mx: np.ndarray,
    my: np.ndarray,
    dt: float,
    q_drive: float,
    spin_smooth: float,
    tan_alpha_max: float,
    sph: np.ndarray,
    n_sph: np.ndarray,
    r_e_a: np.ndarray,
    f_r_a: np.ndarray,
    kc: np.ndarray,
    driven: np.ndarray,
    row_a: np.ndarray,
    roll_k: np.ndarray,
    roll_c: np.ndarray,
    out: np.ndarray,
    torques: np.ndarray,
    react: np.ndarray,
) -> float:
    """Steps 2-6 for every wheel (module docstring). ``ls``: ``getLinkStates`` of the wheels then the
    trailer (velocities on); ``js``: ``getJointStates`` of the spin, roll and fifth-wheel roll joints;
    ``fz_b``, ``mx``, ``my``: Bullet's contact sums (``contact="bullet"``; unused for springs). Per wheel:
    ``sph`` (n, 2, 4) its collider spheres (``kernel.Sphere``), ``n_sph`` how many, ``r_e_a`` rolling
    radius, ``f_r_a`` rolling resistance, ``kc`` (n, 16) ``TyreConsts``, ``driven``, ``row_a`` its
    ``REACTION_*`` row; ``roll_k``, ``roll_c`` per axle.

    Writes ``out`` (``OUT_*`` rows: the world force to apply, its point, whether to apply it, F_z, F_x,
    F_y), ``torques`` (spin torques of the wheels, then the axles' roll-spring torques) and ``react``
    (3, 3). Returns the sum of every state value read (non-finite if any is)."""
    n = r_e_a.shape[0]
    na = roll_k.shape[0]
    tl = ls[n]
    chk = 0.0
    for v in tl[0]:
        chk += v
    for v in tl[1]:
        chk += v
    for v in tl[6]:
        chk += v
    for v in tl[7]:
        chk += v
    for j in range(n + na + 1):
        chk += js[j][1]
    for r in range(3):
        for k in range(3):
            react[r, k] = 0.0
    for i in range(n):
        s = ls[i]
        px, py, pz = s[0]
        qx, qy, qz, qw = s[1]
        vx0, vy0, vz0 = s[6]
        ox, oy, oz = s[7]
        chk += px + py + pz + qx + qy + qz + qw + vx0 + vy0 + vz0 + ox + oy + oz
        spin = js[i][1]
        yx = 2.0 * (qx * qy - qw * qz)
        yy = 1.0 - 2.0 * (qx * qx + qz * qz)
        yz = 2.0 * (qy * qz + qw * qx)
        # 2. normal force and contact point
        if spring:  # kernel.spring_contact
            vrot = ox * yy - oy * yx
            f = 0.0
            m_off = 0.0
            for k in range(n_sph[i]):
                off = sph[i, k, 0]
                delta = sph[i, k, 1] - (pz + off * yz)
                if delta > 0.0:
                    fs = sph[i, k, 2] * delta - sph[i, k, 3] * (vz0 + off * vrot)
                    if fs > 0.0:
                        f += fs
                        m_off += fs * off
            if f > 0.0:
                cx = px + m_off / f * yx
                cy = py + m_off / f * yy
            else:
                cx = px
                cy = py
        else:
            f = fz_b[i]
            if f > 0.0:
                cx = mx[i] / f + vx0 * dt
                cy = my[i] / f + vy0 * dt
            else:
                cx = px
                cy = py
        out[OUT_FZ, i] = f
        out[OUT_APPLY, i] = 0.0
        if not tyre_on:
            out[OUT_FX, i] = 0.0
            out[OUT_FY, i] = 0.0
            continue
        # 3. kernel.carrier_slips
        r_e = r_e_a[i]
        nrm = py_hypot(yx, yy)
        hx = yy / nrm
        hy = -yx / nrm
        rx = cx - px
        ry = cy - py
        rz = -pz
        wx = ox - spin * yx
        wy = oy - spin * yy
        wz = oz - spin * yz
        vcx = vx0 + wy * rz - wz * ry
        vcy = vy0 + wz * rx - wx * rz
        vx = vcx * hx + vcy * hy
        vy = vcy * hx - vcx * hy
        den = -vx if vx < 0.0 else vx
        if den < _SLIP_V_MIN_MPS:
            den = _SLIP_V_MIN_MPS
        kappa = (spin * r_e - vx) / den
        ta = -vy / den
        if ta > tan_alpha_max or ta < -tan_alpha_max:
            ta = tan_alpha_max if ta > 0.0 else -tan_alpha_max
        # 4. kernel._tyre_forces_scalar
        fzs = f if f > 0.0 else 0.0
        iv, mu_a, mu_b, mu_min = kc[i, 0], kc[i, 1], kc[i, 2], kc[i, 3]
        kx_a, kx_b, kx_min, ky_a, ky_b, ky_min = kc[i, 4], kc[i, 5], kc[i, 6], kc[i, 7], kc[i, 8], kc[i, 9]
        xpx, xpy, Cx, Cy, Ex, Ey = kc[i, 10], kc[i, 11], kc[i, 12], kc[i, 13], kc[i, 14], kc[i, 15]
        rr = fzs * iv
        mu = mu_a - mu_b * rr
        if mu < mu_min:
            mu = mu_min
        kx = kx_a - kx_b * rr
        ky = ky_a - ky_b * rr
        bx = (kx if kx > kx_min else kx_min) / (Cx * mu)
        by = (ky if ky > ky_min else ky_min) / (Cy * mu)
        d = mu * fzs
        tap = math.tan(xpy / by)
        rho = py_hypot(kappa * (bx / xpx), ta / tap)
        xs = rho * xpx
        if xs > 1e-8:
            sx = math.sin(Cx * math.atan(xs if Ex == 0.0 else xs - Ex * (xs - math.atan(xs)))) / xs
        else:
            sx = Cx
        fx = kappa * d * bx * sx
        qq = rho * tap
        aeq = math.atan(qq)
        sec = aeq / qq if qq > 1e-8 else 1.0
        xa = by * aeq
        if xa > 1e-8:
            sy = math.sin(Cy * math.atan(xa if Ey == 0.0 else xa - Ey * (xa - math.atan(xa)))) / xa
        else:
            sy = Cy
        fy = ta * d * by * sy * sec
        out[OUT_FX, i] = fx
        out[OUT_FY, i] = fy
        if f > 0.0:
            out[OUT_FX_W, i] = fx * hx - fy * hy
            out[OUT_FY_W, i] = fx * hy + fy * hx
            out[OUT_FZ_W, i] = f if spring else 0.0
            out[OUT_CX, i] = cx
            out[OUT_CY, i] = cy
            out[OUT_APPLY, i] = 1.0
        # 5. rolling resistance, drive torque, −(r_e − r_loaded) F_x; the housing reactions
        t = -f_r_a[i] * fzs * r_e * math.tanh(spin / spin_smooth)
        if driven[i]:
            t += q_drive
            react[0, 0] -= q_drive * yx
            react[0, 1] -= q_drive * yy
            react[0, 2] -= q_drive * yz
        t -= (r_e - pz) * fx
        torques[i] = t
        row = row_a[i]
        react[row, 0] += t * yx
        react[row, 1] += t * yy
        react[row, 2] += t * yz
    # 6. roll springs: −K φ − C φ̇ (testbed.vehicle.suspension.roll_spring_torque_nm)
    for a in range(na):
        s2 = js[n + a]
        torques[n + a] = -roll_k[a] * s2[0] - roll_c[a] * s2[1]
    return chk


# --------------------------------------------------------------------------------------------------
# The snapshot (testbed.sim.state.snapshot) compiled
# --------------------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, inline="always")
def _rows3(q: Any) -> tuple[float, ...]:
    """``state._rows3`` flattened: R (body → world) of the quaternion (x, y, z, w), row by row."""
    x, y, z, w = q
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _mv(R: Any, v0: float, v1: float, v2: float) -> tuple[float, float, float]:
    """``state._mv``: R v."""
    return (
        R[0] * v0 + R[1] * v1 + R[2] * v2,
        R[3] * v0 + R[4] * v1 + R[5] * v2,
        R[6] * v0 + R[7] * v1 + R[8] * v2,
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _mtv(R: Any, v: Any) -> tuple[float, float, float]:
    """``state._mtv``: Rᵀ v."""
    return (
        R[0] * v[0] + R[3] * v[1] + R[6] * v[2],
        R[1] * v[0] + R[4] * v[1] + R[7] * v[2],
        R[2] * v[0] + R[5] * v[1] + R[8] * v[2],
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _add_cross(u: Any, w: Any, r: Any) -> tuple[float, float, float]:
    """``state._add_cross``: u + w × r."""
    return (
        u[0] + (w[1] * r[2] - w[2] * r[1]),
        u[1] + (w[2] * r[0] - w[0] * r[2]),
        u[2] + (w[0] * r[1] - w[1] * r[0]),
    )


@numba.njit(cache=True, nogil=True, inline="always")
def _euler_zyx(q: Any) -> tuple[float, float, float]:
    """``state.euler_zyx``."""
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@numba.njit(cache=True, nogil=True, inline="always")
def _tip_margin(gx: float, gy: float, lines: Any) -> tuple[float, float]:
    """``testbed.vehicle.truth.tip_margin_m`` with the lines (left A, left B, right A, right B) as (x, y)
    pairs: (margin, side code of ``TIP_SIDES``; -1 for coincident points)."""
    best, side = math.inf, 0.0
    for k in range(2):
        a, b = lines[2 * k], lines[2 * k + 1]
        dx, dy = b[0] - a[0], b[1] - a[1]
        n = py_hypot(dx, dy)
        if not n > 0:
            return math.nan, -1.0
        cross = (dx * (gy - a[1]) - dy * (gx - a[0])) / n
        m = cross if k == 1 else -cross
        if m < best:
            best, side = m, float(k + 1)
    return best, side


@numba.njit(cache=True, nogil=True, inline="always")
def _mean_xy(contact: np.ndarray, slots: np.ndarray, n_slots: np.ndarray, row: int) -> tuple[float, float]:
    """``state.tip_margins``'s ``mean``: the mean contact point of one row of wheels."""
    sx = 0.0
    sy = 0.0
    n = n_slots[row]
    for k in range(n):
        sx += contact[slots[row, k], 0]
        sy += contact[slots[row, k], 1]
    return sx / n, sy / n


@numba.njit(cache=True, nogil=True)
def snapshot_kernel(  # noqa: PLR0913, PLR0915
    pb: Any,
    qb: Any,
    vb: Any,
    wb: Any,
    tl: Any,
    prev: Any,
    has_prev: bool,
    js: Any,
    ws: Any,
    fz: np.ndarray,
    fx: np.ndarray,
    fy: np.ndarray,
    n_buf: int,
    dt: float,
    kingpin_load_n: float,
    points: np.ndarray,
    tractor_weight_n: float,
    outer_off: np.ndarray,
    tip_slots: np.ndarray,
    tip_n: np.ndarray,
    llt_slots: np.ndarray,
    n_axles: int,
    steer_l_row: int,
    steer_r_row: int,
) -> tuple[np.ndarray, np.ndarray]:
    """``testbed.sim.state.snapshot`` compiled, the same operations in the same order: (the buffer of
    every array field of a ``SimState`` in ``state.state_slices`` order, the scalar fields by ``SC_*``).

    ``tl``/``prev``: the trailer's link state now and before the last step (``has_prev``); ``js``: the
    joint states of ``SimModel.state_joints``; ``ws``: the wheels' link states (forward kinematics);
    ``points`` (6, 3): ``r_B_tractor_cg``, ``r_B_front_axle``, ``r_B_imu``, the fifth wheel's centre,
    left and right edge; ``outer_off``: each wheel's outer-tyre offset; ``tip_slots``/``tip_n``: the
    wheels of ``TIP_ROWS``; ``llt_slots`` (4, 2): the right and left wheels of the tractor's and the
    trailer's LLT."""
    nw = fz.shape[0]
    R_tr = _rows3(qb)
    R_tl = _rows3(tl[1])
    r_cg = _mv(R_tr, points[0, 0], points[0, 1], points[0, 2])
    w0, w1, w2 = wb
    v_cg = (
        vb[0] + (w1 * r_cg[2] - w2 * r_cg[1]),
        vb[1] + (w2 * r_cg[0] - w0 * r_cg[2]),
        vb[2] + (w0 * r_cg[1] - w1 * r_cg[0]),
    )
    speed = v_cg[0] * R_tr[0] + v_cg[1] * R_tr[3] + v_cg[2] * R_tr[6]
    r_fa = _mv(R_tr, points[1, 0], points[1, 1], points[1, 2])
    # state._trailer_imu
    p_tl, v_tl, w_tl = tl[0], tl[6], tl[7]
    r_imu = _mv(R_tl, points[2, 0], points[2, 1], points[2, 2])
    p_imu = (p_tl[0] + r_imu[0], p_tl[1] + r_imu[1], p_tl[2] + r_imu[2])
    v_imu = _add_cross(v_tl, w_tl, r_imu)
    if has_prev:
        pv = prev[6]
        a_tl = ((v_tl[0] - pv[0]) / dt, (v_tl[1] - pv[1]) / dt, (v_tl[2] - pv[2]) / dt)
        v_imu_prev = _add_cross(pv, prev[7], _mv(_rows3(prev[1]), points[2, 0], points[2, 1], points[2, 2]))
        a_imu = ((v_imu[0] - v_imu_prev[0]) / dt, (v_imu[1] - v_imu_prev[1]) / dt, (v_imu[2] - v_imu_prev[2]) / dt)
    else:
        a_tl = (0.0, 0.0, 0.0)
        a_imu = (0.0, 0.0, 0.0)
    roll_a, pitch_a, yaw_a = _euler_zyx(qb)
    roll_b, pitch_b, yaw_b = _euler_zyx(tl[1])
    ch, sh = math.cos(yaw_b), math.sin(yaw_b)
    ax, ay = a_tl[0], a_tl[1]
    sc = np.empty(SC_N)
    for u in range(2):  # state._llt_ab
        r = fz[llt_slots[2 * u, 0]] + fz[llt_slots[2 * u, 1]]
        lft = fz[llt_slots[2 * u + 1, 0]] + fz[llt_slots[2 * u + 1, 1]]
        tot = r + lft
        sc[SC_LLT_A + u] = (r - lft) / tot if tot > 0 else math.nan
    # the buffer, in state.state_slices order
    buf = np.empty(n_buf)
    i = 0
    for src in (fz, fx, fy):
        for k in range(nw):
            buf[i] = src[k]
            i += 1
    for v in pb:
        buf[i] = v
        i += 1
    for v in qb:
        buf[i] = v
        i += 1
    for v in vb:
        buf[i] = v
        i += 1
    for v in wb:
        buf[i] = v
        i += 1
    for v in tl[0]:
        buf[i] = v
        i += 1
    for v in tl[1]:
        buf[i] = v
        i += 1
    for v in tl[6]:
        buf[i] = v
        i += 1
    for v in tl[7]:
        buf[i] = v
        i += 1
    for k in range(nw):
        buf[i] = js[k][1]
        i += 1
    for v in a_tl:
        buf[i] = v
        i += 1
    for v in _mtv(R_tr, wb):
        buf[i] = v
        i += 1
    for v in _mtv(R_tl, w_tl):
        buf[i] = v
        i += 1
    for v in R_tl:
        buf[i] = v
        i += 1
    for v in p_imu:
        buf[i] = v
        i += 1
    for v in v_imu:
        buf[i] = v
        i += 1
    for v in a_imu:
        buf[i] = v
        i += 1
    buf[i] = pb[0] + r_fa[0]
    buf[i + 1] = pb[1] + r_fa[1]
    buf[i + 2] = 0.0
    i += 3
    for a in range(n_axles):
        buf[i] = js[nw + a][0]
        i += 1
    for a in range(n_axles):
        buf[i] = js[nw + a][1]
        i += 1
    # state.tip_margins
    contact = np.empty((nw, 2))
    for k in range(nw):
        (px, py, _pz), (qx, qy, qz, qw) = ws[k][0], ws[k][1]
        off = outer_off[k]
        contact[k, 0] = px + off * 2.0 * (qx * qy - qw * qz)
        contact[k, 1] = py + off * (1.0 - 2.0 * (qx * qx + qz * qz))
    d = _mv(R_tr, points[4, 0], points[4, 1], points[4, 2])
    fw_l = (pb[0] + d[0], pb[1] + d[1])
    d = _mv(R_tr, points[5, 0], points[5, 1], points[5, 2])
    fw_r = (pb[0] + d[0], pb[1] + d[1])
    m_tl, s_tl = _tip_margin(
        tl[0][0],
        tl[0][1],
        (_mean_xy(contact, tip_slots, tip_n, 0), fw_l, _mean_xy(contact, tip_slots, tip_n, 1), fw_r),
    )
    fk = kingpin_load_n if kingpin_load_n > 0.0 else 0.0
    wt = tractor_weight_n
    d = _mv(R_tr, points[3, 0], points[3, 1], points[3, 2])
    kp = (pb[0] + d[0], pb[1] + d[1])
    gx, gy = (wt * pb[0] + fk * kp[0]) / (wt + fk), (wt * pb[1] + fk * kp[1]) / (wt + fk)
    m_tr, s_tr = _tip_margin(
        gx,
        gy,
        (
            _mean_xy(contact, tip_slots, tip_n, 2),
            _mean_xy(contact, tip_slots, tip_n, 4),
            _mean_xy(contact, tip_slots, tip_n, 3),
            _mean_xy(contact, tip_slots, tip_n, 5),
        ),
    )
    sc[SC_ROLL_A], sc[SC_PITCH_A], sc[SC_YAW_A] = roll_a, pitch_a, yaw_a
    sc[SC_ROLL_B], sc[SC_PITCH_B], sc[SC_YAW_B] = roll_b, pitch_b, yaw_b
    sc[SC_ARTICULATION] = (yaw_a - yaw_b + math.pi) % (2.0 * math.pi) - math.pi
    sc[SC_SPEED] = speed
    sc[SC_AX_TRAILER] = ax * ch + ay * sh
    sc[SC_AY_TRAILER] = -ax * sh + ay * ch
    sc[SC_STEER_L] = js[steer_l_row][0]
    sc[SC_STEER_R] = js[steer_r_row][0]
    sc[SC_FIFTH_WHEEL] = js[nw + n_axles][0]
    sc[SC_TIP_TRAILER], sc[SC_TIP_SIDE_TRAILER] = m_tl, s_tl
    sc[SC_TIP_TRACTOR], sc[SC_TIP_SIDE_TRACTOR] = m_tr, s_tr
    # the sum of the two bodies' states (non-finite if any value is), as Simulator.state checked it
    chk = 0.0
    for k in range(3 * nw, 3 * nw + 28):
        chk += buf[k]
    sc[SC_CHK] = chk
    return buf, sc
