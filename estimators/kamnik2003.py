"""The paper's estimator (Kamnik, Böttiger & Hunt 2003): slip-based LLT_A and an EKF for LLT_B.

Two estimators in series (the paper's Fig. 1; ``docs/estimators.md``):

1. the tractor estimator (``estimators.tractor_slip``, eq. 6-13) turns drive-wheel slips into LLT_A;
2. the trailer estimator, an extended Kalman filter (section 3.2.1), fuses LLT_A with the trailer IMU
   (roll rate, specific force) and the trailer roll model, and outputs LLT_B with its variance.

Signs and frames (``docs/conventions.md``): ISO 8855, positive roll φ lowers the right side; in a
left turn A_y > 0, φ > 0 and LLT > 0. The IMU reports specific force in the trailer body frame.

Trailer EKF, our reading of eq. 24-26 (estimators.md):

- state x = [φ, φ̇, A_x, Ȧ_x, A_y, Ȧ_y] (rad, rad/s, m/s², m/s³, m/s², m/s³): roll of the sprung mass by
  eq. 17, and the inertial accelerations as constant-rate random walks (Ä_x, Ä_y white noise). The
  printed 12-entry vector adds LLT_B and LLT_A as kinematic chains; they carry no physics beyond these
  six states and are not implemented.
- eq. 17: (I_x + m_s h_r²) φ̈ = m_s g h_r sin φ + m_s h_r A_y cos φ − K_φs φ − C_φs φ̇.
- measurement z = [φ̇, a_x, a_y, a_z, LLT_A] with h(x) = [φ̇, A_x, A_y cos φ + g sin φ,
  −A_y sin φ + g cos φ, LLT_A(x)] (eq. 23 and eq. 21);
- eq. 21 / 22 in their simplified form (algebraically identical to the printed forms, tested):
  LLT_A = 2 K_φs,f φ/(T F_z,front(A_x)) + 2 z_r A_y/(g T), LLT_B = 2 K_φs,r φ/(T F_z,rear(A_x)) + 2 z_r A_y/(g T),
  with F_z,front, F_z,rear of eq. 19-20 (``NominalParams.front_load_n``/``rear_load_n``).
- output LLT_B(x̂) with variance J P Jᵀ, J = ∂LLT_B/∂x.

Discretisation (not Euler: ω_n Δt ≈ 0.37 at 0.1 s): the state is propagated by RK4 over
``substeps`` equal sub-steps (4 by default, ω_n h ≈ 0.09), and F is the exact Jacobian of that RK4 map,
obtained by integrating the variational equation dΦ/dt = A(x(t)) Φ with the same RK4 stages (a
Runge-Kutta map and its derivative commute, so this is exact to rounding, not an approximation).
The discrete process noise Q_k is van Loan's exact integral ∫ e^(Aτ) Q_c e^(Aᵀτ) dτ over the step for the
continuous model linearised at the current estimate (in the filter: its Taylor series summed to rounding,
``_process_noise_entries``; ``discrete_process_noise`` is the 12×12 exponential it is tested against).

Equations 27-31 are filterpy 2.0's ``ExtendedKalmanFilter`` (Joseph-form covariance update); ``TrailerEKF``
writes filterpy's predict and update equations out, with the model on Python floats, for speed (issue 14).

(The paper's trailer estimator in one place, each function next to the equation number it implements.)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from scipy.linalg.lapack import dgesv as _dgesv

from ._sample import read_field
from .base import Estimate, Estimator
from .nominal import NominalParams
from .plausibility import SampleGate, check_time
from .tractor_slip import SLIP_SAMPLE_FIELDS, SlipValidity, TractorSlipResult, tractor_slip

__all__ = [
    "STATE_NAMES",
    "MEASUREMENT_FIELDS",
    "roll_acceleration",
    "process_rhs",
    "process_jacobian",
    "discrete_process",
    "discrete_process_noise",
    "expm_small",
    "llt_a_model",
    "llt_b_model",
    "llt_a_gradient",
    "llt_b_gradient",
    "llt_a_printed",
    "llt_b_printed",
    "measurement",
    "measurement_jacobian",
    "Kamnik2003Tuning",
    "axle_disagreement",
    "llt_a_variance",
    "TrailerEKF",
    "Kamnik2003",
]

STATE_NAMES: tuple[str, ...] = ("roll_rad", "roll_rate_radps", "ax_mps2", "ax_rate_mps3", "ay_mps2", "ay_rate_mps3")
"""The six EKF states, in order: φ, φ̇, A_x, Ȧ_x, A_y, Ȧ_y."""

MEASUREMENT_FIELDS: tuple[str, ...] = (
    "roll_rate_trailer_radps",
    "ax_trailer_imu_mps2",
    "ay_trailer_imu_mps2",
    "az_trailer_imu_mps2",
    "llt_a",
)
"""The five measurement rows, in order; the first four are sample fields, the last is the tractor estimate."""
_IMU_FIELDS = MEASUREMENT_FIELDS[:4]
_ALL_ROWS = tuple(range(len(MEASUREMENT_FIELDS)))

_NX = 6
_NZ = 5
_EYES = tuple(np.eye(m) for m in range(_NZ + 1))  # identities of the update's S⁻¹ (dgesv(S, I))


def _vec(x, n: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{what} must have shape ({n},), got {a.shape}")
    return a


# --------------------------------------------------------------------------------------------------
# Process model: eq. 17 plus constant-rate random walks
# --------------------------------------------------------------------------------------------------
def roll_acceleration(roll_rad: float, roll_rate_radps: float, ay_mps2: float, p: NominalParams) -> float:
    """Eq. 17 solved for φ̈ (rad/s²)."""
    m, hr = p.sprung_mass_kg, p.cg_to_roll_axis_m
    moment = (
        m * p.g_mps2 * hr * math.sin(roll_rad)
        + m * hr * ay_mps2 * math.cos(roll_rad)
        - p.roll_stiffness_nm_per_rad * roll_rad
        - p.roll_damping_nms_per_rad * roll_rate_radps
    )
    return moment / p.roll_inertia_about_axis_kg_m2


def process_rhs(x, p: NominalParams) -> np.ndarray:
    """Continuous dynamics ẋ = f_c(x), shape (6,): [φ̇, φ̈ (eq. 17), Ȧ_x, 0, Ȧ_y, 0]."""
    phi, dphi, _ax, dax, ay, day = _vec(x, _NX, "x")
    return np.array([dphi, roll_acceleration(phi, dphi, ay, p), dax, 0.0, day, 0.0])


def process_jacobian(x, p: NominalParams) -> np.ndarray:
    """A = ∂f_c/∂x, shape (6, 6), analytic."""
    phi, _dphi, _ax, _dax, ay, _day = _vec(x, _NX, "x")
    m, hr, j = p.sprung_mass_kg, p.cg_to_roll_axis_m, p.roll_inertia_about_axis_kg_m2
    a = np.zeros((_NX, _NX))
    a[0, 1] = 1.0
    a[1, 0] = (m * p.g_mps2 * hr * math.cos(phi) - m * hr * ay * math.sin(phi) - p.roll_stiffness_nm_per_rad) / j
    a[1, 1] = -p.roll_damping_nms_per_rad / j
    a[1, 4] = m * hr * math.cos(phi) / j
    a[2, 3] = 1.0
    a[4, 5] = 1.0
    return a


def _roll_coefficients(p: NominalParams) -> tuple[float, float, float, float]:
    """Eq. 17 divided by I_x + m_s h_r²: φ̈ = c_grav sin φ + c_ay A_y cos φ − c_k φ − c_c φ̇."""
    j = p.roll_inertia_about_axis_kg_m2
    return (
        p.sprung_mass_kg * p.g_mps2 * p.cg_to_roll_axis_m / j,
        p.sprung_mass_kg * p.cg_to_roll_axis_m / j,
        p.roll_stiffness_nm_per_rad / j,
        p.roll_damping_nms_per_rad / j,
    )


def _rk4(
    x: list[float], coef: tuple[float, float, float, float], dt_s: float, substeps: int
) -> tuple[tuple[float, float, float, float, float, float], tuple[float, ...]]:
    """``discrete_process`` on Python floats: the same RK4 stages, operation for operation (bit-identical
    to the numpy version it replaced, commit 182045e).

    Returns the next state and the entries of F that are not those of the identity. F's structure, from
    A's (``process_jacobian``): rows 3 and 5 stay unit rows, rows 2 and 4 are unit rows plus F[2,3] = F[4,5],
    and rows 0, 1 have entries in columns 0, 1, 4, 5 only: (F[0,0], F[0,1], F[0,4], F[0,5], F[1,0], F[1,1],
    F[1,4], F[1,5], F[4,5]). Per stage, the variational equation's rows are dΦ[0] = Φ[1] and
    dΦ[1] = a10 Φ[0] + a11 Φ[1] + a14 Φ[4], with Φ[4] = (0, 0, 0, 0, 1, F[4,5]) at the stage.

    The four stages are written out one after the other rather than looped over a stage function: here a
    call per stage costs about as much as the stage's arithmetic, and this function is the filter's
    hottest path (its per-sample cost is a target of issue 14).
    """
    c_grav, c_ay, c_k, c_c = coef
    phi, dphi, ax, dax, ay, day = x
    h = dt_s / substeps
    hh = 0.5 * h
    h6 = h / 6.0
    a11 = -c_c
    # F rows 0, 1 at columns 0, 1, 4, 5, and F[4,5]
    f00, f01, f04, f05 = 1.0, 0.0, 0.0, 0.0
    f10, f11, f14, f15 = 0.0, 1.0, 0.0, 0.0
    p45 = 0.0
    sum_ax = dax + 2.0 * dax + 2.0 * dax + dax
    sum_ay = day + 2.0 * day + 2.0 * day + day
    inc45 = h6 * (1.0 + 2.0 * 1.0 + 2.0 * 1.0 + 1.0)
    cos, sin = math.cos, math.sin
    for _ in range(substeps):
        q2, q4 = p45 + hh, p45 + h  # F[4,5] at stages 2-3 and 4
        # stage 1 (at the sub-step's start: the stage values are F itself)
        c, s = cos(phi), sin(phi)
        cay = c_ay * ay
        k1p = dphi
        k1d = c_grav * s + cay * c - c_k * phi - c_c * dphi
        a10 = c_grav * c - cay * s - c_k
        a14 = c_ay * c
        l1_10 = a10 * f00 + a11 * f10
        l1_11 = a10 * f01 + a11 * f11
        l1_14 = a10 * f04 + a11 * f14 + a14
        l1_15 = a10 * f05 + a11 * f15 + a14 * p45
        # stage 2
        phi2 = phi + hh * k1p
        dphi2 = dphi + hh * k1d
        ay2 = ay + hh * day
        g2_00 = f00 + hh * f10
        g2_01 = f01 + hh * f11
        g2_04 = f04 + hh * f14
        g2_05 = f05 + hh * f15
        g2_10 = f10 + hh * l1_10
        g2_11 = f11 + hh * l1_11
        g2_14 = f14 + hh * l1_14
        g2_15 = f15 + hh * l1_15
        c, s = cos(phi2), sin(phi2)
        cay = c_ay * ay2
        k2p = dphi2
        k2d = c_grav * s + cay * c - c_k * phi2 - c_c * dphi2
        a10 = c_grav * c - cay * s - c_k
        a14 = c_ay * c
        l2_10 = a10 * g2_00 + a11 * g2_10
        l2_11 = a10 * g2_01 + a11 * g2_11
        l2_14 = a10 * g2_04 + a11 * g2_14 + a14
        l2_15 = a10 * g2_05 + a11 * g2_15 + a14 * q2
        # stage 3
        phi3 = phi + hh * k2p
        dphi3 = dphi + hh * k2d
        g3_00 = f00 + hh * g2_10
        g3_01 = f01 + hh * g2_11
        g3_04 = f04 + hh * g2_14
        g3_05 = f05 + hh * g2_15
        g3_10 = f10 + hh * l2_10
        g3_11 = f11 + hh * l2_11
        g3_14 = f14 + hh * l2_14
        g3_15 = f15 + hh * l2_15
        c, s = cos(phi3), sin(phi3)
        k3p = dphi3
        k3d = c_grav * s + cay * c - c_k * phi3 - c_c * dphi3
        a10 = c_grav * c - cay * s - c_k
        a14 = c_ay * c
        l3_10 = a10 * g3_00 + a11 * g3_10
        l3_11 = a10 * g3_01 + a11 * g3_11
        l3_14 = a10 * g3_04 + a11 * g3_14 + a14
        l3_15 = a10 * g3_05 + a11 * g3_15 + a14 * q2
        # stage 4
        phi4 = phi + h * k3p
        dphi4 = dphi + h * k3d
        ay4 = ay + h * day
        g4_00 = f00 + h * g3_10
        g4_01 = f01 + h * g3_11
        g4_04 = f04 + h * g3_14
        g4_05 = f05 + h * g3_15
        g4_10 = f10 + h * l3_10
        g4_11 = f11 + h * l3_11
        g4_14 = f14 + h * l3_14
        g4_15 = f15 + h * l3_15
        c, s = cos(phi4), sin(phi4)
        cay = c_ay * ay4
        k4p = dphi4
        k4d = c_grav * s + cay * c - c_k * phi4 - c_c * dphi4
        a10 = c_grav * c - cay * s - c_k
        a14 = c_ay * c
        l4_10 = a10 * g4_00 + a11 * g4_10
        l4_11 = a10 * g4_01 + a11 * g4_11
        l4_14 = a10 * g4_04 + a11 * g4_14 + a14
        l4_15 = a10 * g4_05 + a11 * g4_15 + a14 * q4
        phi = phi + h6 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
        dphi = dphi + h6 * (k1d + 2.0 * k2d + 2.0 * k3d + k4d)
        ax = ax + h6 * sum_ax
        ay = ay + h6 * sum_ay
        f00 = f00 + h6 * (f10 + 2.0 * g2_10 + 2.0 * g3_10 + g4_10)
        f01 = f01 + h6 * (f11 + 2.0 * g2_11 + 2.0 * g3_11 + g4_11)
        f04 = f04 + h6 * (f14 + 2.0 * g2_14 + 2.0 * g3_14 + g4_14)
        f05 = f05 + h6 * (f15 + 2.0 * g2_15 + 2.0 * g3_15 + g4_15)
        f10 = f10 + h6 * (l1_10 + 2.0 * l2_10 + 2.0 * l3_10 + l4_10)
        f11 = f11 + h6 * (l1_11 + 2.0 * l2_11 + 2.0 * l3_11 + l4_11)
        f14 = f14 + h6 * (l1_14 + 2.0 * l2_14 + 2.0 * l3_14 + l4_14)
        f15 = f15 + h6 * (l1_15 + 2.0 * l2_15 + 2.0 * l3_15 + l4_15)
        p45 = p45 + inc45
    return (phi, dphi, ax, dax, ay, day), (f00, f01, f04, f05, f10, f11, f14, f15, p45)


def _f_entries(fe: tuple[float, ...]) -> tuple[float, ...]:
    """F's 36 entries, row by row, from ``_rk4``'s."""
    f00, f01, f04, f05, f10, f11, f14, f15, p45 = fe
    return (
        *(f00, f01, 0.0, 0.0, f04, f05),
        *(f10, f11, 0.0, 0.0, f14, f15),
        *(0.0, 0.0, 1.0, p45, 0.0, 0.0),
        *(0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        *(0.0, 0.0, 0.0, 0.0, 1.0, p45),
        *(0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
    )


def discrete_process(x, p: NominalParams, dt_s: float, substeps: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """x_{k+1} = f(x_k) by RK4 over ``substeps`` sub-steps, and F = ∂x_{k+1}/∂x_k (6, 6).

    F is integrated with the same RK4 stages from the variational equation dΦ/dt = A(x(t)) Φ, so it is
    the exact derivative of the discrete map (checked against finite differences in the tests). The stages
    are ``process_rhs`` / ``process_jacobian`` inlined on Python floats, using A's sparsity (``_rk4``).
    """
    xk, fe = _rk4(_vec(x, _NX, "x").tolist(), _roll_coefficients(p), float(dt_s), int(substeps))
    return np.array(xk), np.array(_f_entries(fe)).reshape(_NX, _NX)


def expm_small(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small square matrix by scaling and squaring with an 18-term Taylor series.

    Pure numpy products: ``scipy.linalg.expm`` on the 12×12 van Loan matrix runs ~14× slower when
    OpenBLAS threads compete on a loaded machine (measured: 0.19 ms vs 0.014 ms). The filter's step uses
    ``_process_noise_entries`` and this only for steps that series does not converge on. After scaling,
    ‖m/2^s‖₁ ≤ 0.5, so the truncation error is < 0.5^19/19! ≈ 2e-23
    relative, below rounding; checked against scipy in the tests.
    """
    n = m.shape[0]
    norm = float(np.max(np.sum(np.abs(m), axis=0)))
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    a = m / (2.0**s)
    term = np.eye(n)
    out = np.eye(n)
    for k in range(1, 19):
        term = term @ a / k
        out = out + term
    for _ in range(s):
        out = out @ out
    return out


def discrete_process_noise(a_c: np.ndarray, qc: np.ndarray, dt_s: float) -> np.ndarray:
    """Van Loan: Q_k = ∫₀^Δt e^(Aτ) Q_c e^(Aᵀτ) dτ for ẋ = A x + w, E[w wᵀ] = Q_c δ(t) (6, 6), symmetric.

    ``qc`` is the (6, 6) spectral density of the white noise (diagonal here).
    """
    n = a_c.shape[0]
    if a_c.shape != (n, n) or qc.shape != (n, n):
        raise ValueError(f"A and Q_c must be square and alike, got {a_c.shape} and {qc.shape}")
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a_c
    m[:n, n:] = qc
    m[n:, n:] = a_c.T
    e = expm_small(m * dt_s)
    phi = e[n:, n:].T
    q = phi @ e[:n, n:]
    return 0.5 * (q + q.T)


_SERIES_TOL = 2.0**-56  # a term below this fraction of every partial sum it adds to: the rest is below rounding
_SERIES_MAX_TERMS = 40


def _process_noise_entries(
    a10: float, a11: float, a14: float, q_roll: float, q_ax: float, q_ay: float, dt_s: float
) -> tuple[float, ...] | None:
    """``discrete_process_noise(process_jacobian(x), qc, dt_s)`` for this model's A and diagonal Q_c, by series;
    its 36 entries row by row.

    A's only state-dependent entries are a10 = ∂φ̈/∂φ, a11 = ∂φ̈/∂φ̇ and a14 = ∂φ̈/∂A_y. The (A_x, Ȧ_x) pair is
    decoupled: its block is q_ax [[Δt³/3, Δt²/2], [Δt²/2, Δt]]. For (φ, φ̇, A_y, Ȧ_y), Q_k = Σ_k Δt^(k+1)/(k+1)!
    L^k(Q_c) with L(M) = A M + M Aᵀ (the Taylor series of van Loan's integral), summed on Python floats over
    the ten entries of the symmetric 4×4 block until a term is below ``_SERIES_TOL`` of every nonzero partial
    sum (12-23 terms at Δt = 0.1 s; agrees with the 12×12 van Loan exponential to a few 1e-15, tested).
    ``None`` if it has not converged in ``_SERIES_MAX_TERMS`` terms (a long step, a stiff A): the caller then
    uses ``discrete_process_noise``.
    """
    # the first terms on the full block; T[2:, 2:] (A_y, Ȧ_y) is nilpotent: zero from k = 3 on
    t00 = t01 = t02 = t03 = t12 = t13 = t22 = t23 = 0.0
    t11, t33 = dt_s * q_roll, dt_s * q_ay
    s00, s01, s02, s03, s11, s12, s13, s22, s23 = t00, t01, t02, t03, t11, t12, t13, t22, t23
    for k in (1, 2):
        f = dt_s / (k + 1)
        # L(T) on the upper triangle (indices 0..3 = φ, φ̇, A_y, Ȧ_y), times Δt/(k+1); L(T)[3,3] = 0
        t00, t01, t02, t03, t11, t12, t13, t22, t23, t33 = (
            f * (2.0 * t01),
            f * (t11 + a10 * t00 + a11 * t01 + a14 * t02),
            f * (t12 + t03),
            f * t13,
            f * (2.0 * (a10 * t01 + a11 * t11 + a14 * t12)),
            f * (a10 * t02 + a11 * t12 + a14 * t22 + t13),
            f * (a10 * t03 + a11 * t13 + a14 * t23),
            f * (2.0 * t23),
            f * t33,
            0.0,
        )
        s00 += t00
        s01 += t01
        s02 += t02
        s03 += t03
        s11 += t11
        s12 += t12
        s13 += t13
        s22 += t22
        s23 += t23
    # k = 3: the last term to read T[2,2] (nonzero at k = 2 only; T[2,3] at k = 1 only)
    f = dt_s / 4.0
    t00, t01, t02, t03, t11, t12, t13 = (
        f * (2.0 * t01),
        f * (t11 + a10 * t00 + a11 * t01 + a14 * t02),
        f * (t12 + t03),
        f * t13,
        f * (2.0 * (a10 * t01 + a11 * t11 + a14 * t12)),
        f * (a10 * t02 + a11 * t12 + a14 * t22 + t13),
        f * (a10 * t03 + a11 * t13 + a14 * t23),
    )
    s00 += t00
    s01 += t01
    s02 += t02
    s03 += t03
    s11 += t11
    s12 += t12
    s13 += t13
    tol = _SERIES_TOL
    for k in range(4, _SERIES_MAX_TERMS):
        f = dt_s / (k + 1)
        t00, t01, t02, t03, t11, t12, t13 = (
            f * (2.0 * t01),
            f * (t11 + a10 * t00 + a11 * t01 + a14 * t02),
            f * (t12 + t03),
            f * t13,
            f * (2.0 * (a10 * t01 + a11 * t11 + a14 * t12)),
            f * (a10 * t02 + a11 * t12 + t13),
            f * (a10 * t03 + a11 * t13),
        )
        s00 += t00
        s01 += t01
        s02 += t02
        s03 += t03
        s11 += t11
        s12 += t12
        s13 += t13
        if (
            k & 1
            and abs(t00) <= tol * abs(s00)
            and abs(t01) <= tol * abs(s01)
            and abs(t02) <= tol * abs(s02)
            and abs(t03) <= tol * abs(s03)
            and abs(t11) <= tol * abs(s11)
            and abs(t12) <= tol * abs(s12)
            and abs(t13) <= tol * abs(s13)
        ):  # tested every other term
            break
    else:
        return None
    s33 = dt_s * q_ay
    dt2 = dt_s * dt_s
    x22, x23, x33 = q_ax * (dt2 * dt_s) / 3.0, q_ax * dt2 / 2.0, q_ax * dt_s
    return (
        *(s00, s01, 0.0, 0.0, s02, s03),
        *(s01, s11, 0.0, 0.0, s12, s13),
        *(0.0, 0.0, x22, x23, 0.0, 0.0),
        *(0.0, 0.0, x23, x33, 0.0, 0.0),
        *(s02, s12, 0.0, 0.0, s22, s23),
        *(s03, s13, 0.0, 0.0, s23, s33),
    )


# --------------------------------------------------------------------------------------------------
# Output and measurement model: eq. 19-23
# --------------------------------------------------------------------------------------------------
def llt_a_model(x, p: NominalParams) -> float:
    """Eq. 21 (simplified): LLT_A = 2 K_φs,f φ / (T F_z,front(A_x)) + 2 z_r A_y / (g T)."""
    phi, _, ax, _, ay, _ = _vec(x, _NX, "x")
    return 2.0 * p.roll_stiffness_front_nm_per_rad * phi / (
        p.track_m * p.front_load_n(ax)
    ) + 2.0 * p.roll_axis_height_m * ay / (p.g_mps2 * p.track_m)


def llt_b_model(x, p: NominalParams) -> float:
    """Eq. 22 (simplified): LLT_B = 2 K_φs,r φ / (T F_z,rear(A_x)) + 2 z_r A_y / (g T)."""
    phi, _, ax, _, ay, _ = _vec(x, _NX, "x")
    return 2.0 * p.roll_stiffness_rear_nm_per_rad * phi / (
        p.track_m * p.rear_load_n(ax)
    ) + 2.0 * p.roll_axis_height_m * ay / (p.g_mps2 * p.track_m)


def llt_a_gradient(x, p: NominalParams) -> np.ndarray:
    """∂LLT_A/∂x (6,), analytic."""
    phi, _, ax, _, _, _ = _vec(x, _NX, "x")
    f = p.front_load_n(ax)
    df_dax = (
        -p.sprung_mass_kg * p.cg_height_m / p.trailer_wheelbase_m
        + p.tractor_mass_kg * p.tractor_cg_height_m / p.tractor_wheelbase_m
    )
    k2t = 2.0 * p.roll_stiffness_front_nm_per_rad / p.track_m
    g = np.zeros(_NX)
    g[0] = k2t / f
    g[2] = -k2t * phi * df_dax / f**2
    g[4] = 2.0 * p.roll_axis_height_m / (p.g_mps2 * p.track_m)
    return g


def llt_b_gradient(x, p: NominalParams) -> np.ndarray:
    """J = ∂LLT_B/∂x (6,), analytic; var(LLT_B) = J P Jᵀ."""
    phi, _, ax, _, _, _ = _vec(x, _NX, "x")
    f = p.rear_load_n(ax)
    df_dax = p.sprung_mass_kg * p.cg_height_m / p.trailer_wheelbase_m
    k2t = 2.0 * p.roll_stiffness_rear_nm_per_rad / p.track_m
    g = np.zeros(_NX)
    g[0] = k2t / f
    g[2] = -k2t * phi * df_dax / f**2
    g[4] = 2.0 * p.roll_axis_height_m / (p.g_mps2 * p.track_m)
    return g


def llt_a_printed(x, p: NominalParams) -> float:
    """Eq. 21 exactly as printed (with our sign), for checking the simplified form."""
    phi, _, ax, _, ay, _ = _vec(x, _NX, "x")
    g, hcg, ha, ms, ma = p.g_mps2, p.cg_height_m, p.tractor_cg_height_m, p.sprung_mass_kg, p.tractor_mass_kg
    la, lb, lbr, laf, zr = (
        p.tractor_wheelbase_m,
        p.trailer_wheelbase_m,
        p.trailer_cg_to_axles_m,
        p.tractor_cg_to_front_axle_m,
        p.roll_axis_height_m,
    )
    num = 2.0 * (
        ax * ay * (-hcg * la * ms + ha * lb * ma) * zr
        + g * (p.roll_stiffness_front_nm_per_rad * lb * la * phi + ay * (lbr * la * ms + laf * lb * ma) * zr)
    )
    den = g * (lbr * g * la * ms - ax * hcg * la * ms + laf * g * lb * ma + ax * ha * lb * ma) * p.track_m
    return num / den


def llt_b_printed(x, p: NominalParams) -> float:
    """Eq. 22 exactly as printed (with our sign), for checking the simplified form."""
    phi, _, ax, _, ay, _ = _vec(x, _NX, "x")
    g, hcg, ms, zr, lb, lbf = (
        p.g_mps2,
        p.cg_height_m,
        p.sprung_mass_kg,
        p.roll_axis_height_m,
        p.trailer_wheelbase_m,
        p.trailer_cg_to_kingpin_m,
    )
    num = 2 * g * p.roll_stiffness_rear_nm_per_rad * lb * phi + 2 * lbf * ay * g * ms * zr + 2 * ax * ay * hcg * ms * zr
    den = lbf * g**2 * ms * p.track_m + ax * g * hcg * ms * p.track_m
    return num / den


def measurement(x, p: NominalParams) -> np.ndarray:
    """h(x) (5,) = [φ̇, A_x, A_y cos φ + g sin φ, −A_y sin φ + g cos φ (eq. 23), LLT_A (eq. 21)]."""
    xv = _vec(x, _NX, "x")
    phi, dphi, ax, ay = xv[0], xv[1], xv[2], xv[4]
    c, s, g = math.cos(phi), math.sin(phi), p.g_mps2
    return np.array([dphi, ax, ay * c + g * s, -ay * s + g * c, llt_a_model(xv, p)])


def measurement_jacobian(x, p: NominalParams) -> np.ndarray:
    """H = ∂h/∂x (5, 6), analytic."""
    xv = _vec(x, _NX, "x")
    phi, ay = xv[0], xv[4]
    c, s, g = math.cos(phi), math.sin(phi), p.g_mps2
    h = np.zeros((_NZ, _NX))
    h[0, 1] = 1.0
    h[1, 2] = 1.0
    h[2, 0], h[2, 4] = -ay * s + g * c, c
    h[3, 0], h[3, 4] = -ay * c - g * s, -s
    h[4, :] = llt_a_gradient(xv, p)
    return h


# --------------------------------------------------------------------------------------------------
# Noise and initial covariance
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Kamnik2003Tuning:
    """Q, R and P0 of the trailer EKF, with the reasons for the numbers.

    With the ``ideal`` sensor profile the sensors add no noise, so R budgets *model* error and Q the
    unmodelled dynamics. The numbers were argued physically and then checked against the residuals of
    the nominal model evaluated at the simulator's *true* trailer state (five runs: DLC full load
    40/60 km/h, DLC stretched ×2, DLC half load, spiral full load; sd of z − h(x_true) and of the eq. 17
    residual), not fitted to an estimation metric. σ_discrete = √(q/Δt) at Δt = 0.1 s.

    Process noise (continuous white-noise spectral densities, entering φ̈, Ä_x and Ä_y):

    - ``q_roll_rad2ps3`` = 0.02 (rad/s²)²/Hz, σ ≈ 0.45 rad/s² per sample: unmodelled roll moments
      (fifth-wheel lash and coupling, tyre compliance, tractor roll); the eq. 17 residual on the
      simulator has sd 0.17-0.62 rad/s². Larger q makes the filter follow the true roll more closely,
      which *raises* the LLT_B error, because eq. 22 overstates the load transfer per radian of the
      truth vehicle's roll (see the report of the on-simulator test).
    - ``q_ax_m2ps5`` = 0.5: the speed is held constant; A_x changes slowly (drag, grade, driver).
    - ``q_ay_m2ps5`` = 10, σ ≈ 10 m/s⁴: a lane change at 60-80 km/h has Ä_y ≈ A_y ω² ≈ 3 × 2² ≈ 12 m/s⁴;
      the simulator's trailer A_y has r.m.s. Ä_y of 3-10 m/s⁴ in lane changes.

    Measurement noise (standard deviations of the model error of each row; simulator residual sd):

    - ``sd_roll_rate_radps`` = 0.005 (0.3 deg/s): the gyro sees the body roll rate the model's φ̇ means
      (residual ~0); kept above zero so the filter can reconcile the gyro with an imperfect eq. 17.
    - ``sd_ax_mps2`` = 0.1 (residual 0.01-0.10): pitch and grade are not modelled.
    - ``sd_ay_mps2`` = 0.4 (residual 0.07-0.56): the IMU is not at the roll axis (lever arm × φ̈) and the
      trailer's heading frame differs from the tractor's in articulation.
    - ``sd_az_mps2`` = 0.3 (residual 0.02-0.42): bounce and pitch.
    - ``sd_llt_a`` = 0.2 (residual 0.14-0.25, bias up to −0.17 on a spiral): Table 2's friction curve is
      a fit, not the tyre (estimators.md: a 0.1 % slip error moves LLT_A by ~0.13 at 0.5 % slip), and
      eq. 21 ties the drive axles to the trailer's roll, which the fifth-wheel lash decouples.

    Initial state x̂0 = 0 (straight, settled driving, the true initial state) with a large P0 (paper
    3.2.1): standard deviations ``sd0_*`` well above what straight driving can hold.

    ``max_llt_b_sd`` = 0.2: LLT_B is flagged valid while the filter's own standard deviation √(J P Jᵀ) is
    below this (a fifth of the LLT range from 0 to 1); it only fails during the first samples after a start.

    Where the paper is silent (``docs/estimators.md``, "Deviations from the paper"). The values marked
    (tuned) were chosen on the tuning campaign only (``campaigns/tuning.toml``, 90 logs: 30 ideal, 60
    realistic; the paper campaign is held out), by replaying its logs:

    - ``sd_llt_a`` = 0.12 (tuned): the model error of the slip-based LLT_A (Table 2's friction curve,
      eq. 21). On the 30 ideal tuning logs the valid slip LLT_A has r.m.s. error 0.123, and its two axles
      agree (mean (LLT_A2 − LLT_A3)²/4 = 0.0004), so the error is the model's, not noise. Replaces the
      fixed σ = 0.2.
    - ``slip_sd`` = 3e-3: the noise-equivalent slip, the rolling-radius spread of truck tyres (0.2-0.5 %
      from wear and pressure; the ``realistic`` sensor profile's source): a truck that has not calibrated
      its radii does not know them better. Checked on the tuning logs: 3e-4 / 1.5e-3 / 3e-3 gave a
      mean LLT_B r.m.s. (valid samples) of 0.140 / 0.140 / 0.145 with ideal sensors and 0.184 / 0.181 /
      0.160 with realistic ones. The realistic loss comes from a rolling-radius bias both axles share,
      which the axle disagreement below cannot see; a smaller ``slip_sd`` with the disagreement alone
      (3e-4 / 1e-3) left the realistic figure at 0.213 / 0.192.
    - ``disagreement_tau_s`` = 2.0 (one roll period): the time constant of the running mean of the
      axles' disagreement (``llt_a_variance``), so that a radius mismatch that lasts all run keeps its
      variance when one sample's difference happens to be small. With it the realistic LLT_A r.m.s. over
      valid samples fell from 0.241 to 0.229 on the tuning logs, LLT_B unchanged (0.160 / 0.161).
    - ``max_llt_a_sd`` = 1.0: LLT_A is fused and flagged valid only while √var ≤ 1 (beyond, a reading
      cannot tell straight driving from wheel lift). 0.5 flagged only 53 % of the ideal tuning samples
      valid, with a worse r.m.s. over them (0.167 against 0.124): the slip-noise σ does not predict the
      model error.
    - ``gate_chi2`` = 10.83, the χ² (1 dof) 99.9 % point: a row is fused only if its innovation
      y_i² ≤ 10.83 S_ii (3.3 σ), so a consistent measurement is gated out 0.1 % of the time and a 10 σ
      outlier always. ``gate_reset_samples`` = 5: after 5 consecutive rejections (0.5 s) of a row the gate
      lets it through, since a discrepancy that lasts is the filter's error, not a glitch. On the tuning
      logs the gate held back 3.6 (ideal) and 3.3 (realistic) rows per run, mostly the gyro at wheel lift.
    - ``max_gap_s`` = 2.0 (one roll period of the trailer): a gap in ``time_s`` up to this is bridged by
      prediction; a longer one re-initialises the filter (the prediction has forgotten everything).
    - ``sd_llt_b_model`` = 0.145 (tuned), ``sd_llt_b_model_gain`` = 0: eq. 22's own error, added to the
      reported LLT_B variance as (``sd_llt_b_model`` + ``sd_llt_b_model_gain`` |LLT_B|)². J P Jᵀ alone
      (median σ 0.067) covered the truth 0.55 (ideal) / 0.46 (realistic) of the valid tuning samples;
      with 0.145 the ±1.645 σ band covers 0.914 / 0.876 (0.14: 0.882 / 0.860; 0.15: 0.953 / 0.885).
      Eq. 22 at the true state is off by 0.05-0.21 r.m.s. (issue 10), so 0.145 is that error, not an
      inflation. The gain stays 0: the tuning error does
      not grow with |LLT_B| (r.m.s. 0.16-0.19 from 0 to 0.8; 0.07 above 0.8, where the clip bounds it).
    """

    q_roll_rad2ps3: float = 0.02
    q_ax_m2ps5: float = 0.5
    q_ay_m2ps5: float = 10.0
    sd_roll_rate_radps: float = 0.005
    sd_ax_mps2: float = 0.1
    sd_ay_mps2: float = 0.4
    sd_az_mps2: float = 0.3
    sd_llt_a: float = 0.12
    sd0_roll_rad: float = 0.05
    sd0_roll_rate_radps: float = 0.05
    sd0_ax_mps2: float = 1.0
    sd0_ax_rate_mps3: float = 0.5
    sd0_ay_mps2: float = 2.0
    sd0_ay_rate_mps3: float = 2.0
    max_llt_b_sd: float = 0.2
    substeps: int = 4
    slip_sd: float = 3e-3
    max_llt_a_sd: float = 1.0
    gate_chi2: float = 10.83
    gate_reset_samples: int = 5
    max_gap_s: float = 2.0
    sd_llt_b_model: float = 0.145
    sd_llt_b_model_gain: float = 0.0
    disagreement_tau_s: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("substeps", "gate_reset_samples"):
                if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1000:
                    raise ValueError(f"Kamnik2003Tuning.{f.name} must be an integer in [1, 1000], got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"Kamnik2003Tuning.{f.name} must be a finite number >= 0, got {v!r}")
            if v == 0 and f.name not in ("sd_llt_b_model", "sd_llt_b_model_gain"):
                raise ValueError(f"Kamnik2003Tuning.{f.name} must be a finite number > 0, got {v!r}")

    def llt_b_model_var(self, llt_b: float) -> float:
        """Variance of eq. 22's own error at the estimate ``llt_b``."""
        return (self.sd_llt_b_model + self.sd_llt_b_model_gain * min(abs(llt_b), 1.0)) ** 2

    @property
    def qc(self) -> np.ndarray:
        """Continuous process-noise spectral density (6, 6), diagonal on φ̈, Ä_x, Ä_y."""
        return np.diag([0.0, self.q_roll_rad2ps3, 0.0, self.q_ax_m2ps5, 0.0, self.q_ay_m2ps5])

    @property
    def r(self) -> np.ndarray:
        """Measurement noise covariance R (5, 5), rows ``MEASUREMENT_FIELDS``."""
        return np.diag(
            np.square([self.sd_roll_rate_radps, self.sd_ax_mps2, self.sd_ay_mps2, self.sd_az_mps2, self.sd_llt_a])
        )

    @property
    def p0(self) -> np.ndarray:
        """Initial covariance P0 (6, 6), diagonal."""
        return np.diag(
            np.square(
                [
                    self.sd0_roll_rad,
                    self.sd0_roll_rate_radps,
                    self.sd0_ax_mps2,
                    self.sd0_ax_rate_mps3,
                    self.sd0_ay_mps2,
                    self.sd0_ay_rate_mps3,
                ]
            )
        )


def axle_disagreement(result: TractorSlipResult) -> float:
    """(LLT_A2 − LLT_A3)²/4 when both drive axles are valid, else ``nan``."""
    a, b = result.axles
    return 0.25 * (a.llt - b.llt) ** 2 if (a.valid and b.valid) else math.nan


def llt_a_variance(
    result: TractorSlipResult, p: NominalParams, tuning: Kamnik2003Tuning, disagreement_mean: float = math.nan
) -> float:
    """Variance of the slip-based LLT_A (eq. 13 over the valid axles), from the slip estimator's own state.

    Three independent parts:

    1. ``tuning.sd_llt_a``²: the friction curve's and eq. 21's model error;
    2. the wheel-speed / rolling-radius noise, propagated through eq. 6: with μ = f(s),
       var(LLT_Ai) = 4 (μ_r² f'(s_l)² + μ_l² f'(s_r)²) σ_s² / (μ_l + μ_r)⁴, σ_s = ``tuning.slip_sd``, and
       var of the mean over n valid axles = Σ var_i / n². At small slip this is ≈ σ_s² / (2 s̄²): it grows
       as the traction (the mean slip s̄) falls towards the noise-equivalent slip;
    3. with both axles valid, their disagreement (LLT_A2 − LLT_A3)²/4: both axles see the same load
       transfer, so their difference is error, and for independent errors E[(a − b)²]/4 = var((a + b)/2).
       The larger of this sample's value and ``disagreement_mean`` (its running mean, which
       ``Kamnik2003`` keeps over ``tuning.disagreement_tau_s``) is used: one sample's difference can be
       small by chance while the axles' rolling radii disagree all run long.

    ``nan`` if no axle is valid.
    """
    good = [ax for ax in result.axles if ax.valid]
    if not good:
        return math.nan
    c1, c2, c3 = p.friction_c1, p.friction_c2, p.friction_c3
    c12 = c1 * c2
    exp = math.exp
    var_noise = 0.0
    for ax in good:
        total = ax.mu_l + ax.mu_r
        # f'(|s|) = c1 c2 e^(−c2 |s|) − c3, the slope of eq. 9 (the sign of s cancels in the square)
        dmu_l = c12 * exp(-c2 * abs(ax.slip_l)) - c3
        dmu_r = c12 * exp(-c2 * abs(ax.slip_r)) - c3
        var_noise += 4.0 * (ax.mu_r**2 * dmu_l**2 + ax.mu_l**2 * dmu_r**2) / total**4
    var_noise *= tuning.slip_sd**2 / len(good) ** 2
    now = axle_disagreement(result)
    disagreement = max(0.0 if math.isnan(now) else now, 0.0 if math.isnan(disagreement_mean) else disagreement_mean)
    return float(tuning.sd_llt_a**2 + var_noise + disagreement)


# --------------------------------------------------------------------------------------------------
# The trailer EKF (filterpy 2.0)
# --------------------------------------------------------------------------------------------------
class _Innovation(NamedTuple):
    """The linearised measurement of the rows ``rows`` at one state (``TrailerEKF._innovation``)."""

    rows: tuple[int, ...]
    hx: list[float]  # h(x̂), all five rows
    h_rows: list[list[float]]  # the five rows of H
    h: np.ndarray  # H of ``rows``
    r: np.ndarray  # R of ``rows``
    pht: np.ndarray  # P Hᵀ
    s: np.ndarray  # H P Hᵀ + R


class TrailerEKF(ExtendedKalmanFilter):
    """Eq. 24-32 on filterpy's ``ExtendedKalmanFilter``: x is a (6, 1) column, P (6, 6).

    ``predict()`` propagates by ``discrete_process`` (``predict_x`` is overridden and sets ``F`` and
    ``Q`` for the step); ``update_rows(z, rows)`` fuses the measurement rows ``rows`` (indices into
    ``MEASUREMENT_FIELDS``) of a (5,) vector, so an invalid LLT_A or a dropped sensor is skipped, not
    trusted. Prior, posterior, innovation ``y``, ``S``, ``SI`` and ``K`` stay inspectable as in filterpy.

    Cost (issue 14): ``predict`` and the measurement update are filterpy's equations written out here
    rather than called, with the model evaluated on Python floats from constants computed once per filter:
    ``predict`` is filterpy's ``predict`` (``P = F P Fᵀ + Q``, the same ``dot`` calls) with ``predict_x`` on
    ``_rk4`` (bit-identical to ``discrete_process``) and Q from ``_process_noise_entries`` (van Loan's
    integral by its Taylor series, to rounding; ``discrete_process_noise`` if that does not converge);
    ``_update`` is filterpy's ``update`` (the same ``dot`` calls, Joseph form, the same attributes set)
    with h(x) and H evaluated once per sample for the innovation gate and the update, and S⁻¹ by LAPACK's
    ``dgesv`` instead of ``scipy.linalg.inv`` (equal to rounding).
    """

    def __init__(
        self, params: NominalParams, dt_s: float, tuning: Kamnik2003Tuning, x0: np.ndarray | None = None
    ) -> None:
        super().__init__(dim_x=_NX, dim_z=_NZ)
        self.params = params
        self.dt_s = float(dt_s)
        self.tuning = tuning
        self.x = np.zeros((_NX, 1)) if x0 is None else _vec(x0, _NX, "x0").reshape(_NX, 1).copy()
        self.P = tuning.p0.copy()
        self.R = tuning.r.copy()
        self.Q = np.zeros((_NX, _NX))
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        self.rows: tuple[int, ...] = ()
        self.step_s = self.dt_s  # the length of the next predict (``predict_over`` sets it)
        # constants of the model, once per filter (the expressions of the module's functions, same rounding)
        p = params
        self._coef = _roll_coefficients(p)
        j = p.roll_inertia_about_axis_kg_m2
        self._a = (
            p.sprung_mass_kg * p.g_mps2 * p.cg_to_roll_axis_m,
            p.sprung_mass_kg * p.cg_to_roll_axis_m,
            p.roll_stiffness_nm_per_rad,
            j,
            -p.roll_damping_nms_per_rad / j,
        )
        self._qc = (tuning.q_roll_rad2ps3, tuning.q_ax_m2ps5, tuning.q_ay_m2ps5)
        self._g = p.g_mps2
        self._two_kf, self._two_kr, self._track = (
            2.0 * p.roll_stiffness_front_nm_per_rad,
            2.0 * p.roll_stiffness_rear_nm_per_rad,
            p.track_m,
        )
        self._k2t_f, self._k2t_r = self._two_kf / p.track_m, self._two_kr / p.track_m
        self._two_zr, self._g_track = 2.0 * p.roll_axis_height_m, p.g_mps2 * p.track_m
        self._dllt_day = self._two_zr / self._g_track
        lb, la = p.trailer_wheelbase_m, p.tractor_wheelbase_m
        self._front = (p.sprung_mass_kg, p.g_mps2 * p.trailer_cg_to_axles_m, p.cg_height_m, lb)
        self._front_a = (p.tractor_mass_kg, p.g_mps2 * p.tractor_cg_to_front_axle_m, p.tractor_cg_height_m, la)
        self._rear = (p.sprung_mass_kg, p.g_mps2 * p.trailer_cg_to_kingpin_m, p.cg_height_m, lb)
        self._dfront_dax = -p.sprung_mass_kg * p.cg_height_m / lb + p.tractor_mass_kg * p.tractor_cg_height_m / la
        self._drear_dax = p.sprung_mass_kg * p.cg_height_m / lb

    def predict_x(self, u=0) -> None:
        """Nonlinear process (RK4) and, for the covariance step that follows, F and van Loan's Q."""
        xl = self.x[:, 0].tolist()
        assert len(xl) == _NX, self.x.shape
        dt = self.step_s
        x_next, fe = _rk4(xl, self._coef, dt, self.tuning.substeps)
        mg_hr, m_hr, k_roll, j, a11 = self._a
        c, s = math.cos(xl[0]), math.sin(xl[0])
        # process_jacobian's a10, a11, a14, same expressions
        q = _process_noise_entries((mg_hr * c - m_hr * xl[4] * s - k_roll) / j, a11, m_hr * c / j, *self._qc, dt)
        if q is not None:
            fq = np.array(_f_entries(fe) + q).reshape(2, _NX, _NX)  # one array for both
            self.F, self.Q = fq[0], fq[1]
        else:
            self.F = np.array(_f_entries(fe)).reshape(_NX, _NX)
            self.Q = discrete_process_noise(process_jacobian(xl, self.params), self.tuning.qc, dt)
        self.x = np.array(x_next).reshape(_NX, 1)

    def predict(self, u=0) -> None:
        """filterpy's ``predict`` (``predict_x``, then P = F P Fᵀ + Q, then the prior saved)."""
        self.predict_x(u)
        self.P = np.dot(self.F, self.P).dot(self.F.T) + self.Q
        self.x_prior = np.copy(self.x)
        self.P_prior = np.copy(self.P)
        assert self.x.shape == (_NX, 1) and self.P.shape == (_NX, _NX), (self.x.shape, self.P.shape)

    def predict_over(self, elapsed_s: float) -> int:
        """Predict across ``elapsed_s``: n = max(1, round(elapsed_s / dt_s)) predicts of elapsed_s / n each.

        A gap of k sample periods is therefore exactly k ordinary predicts (the missing samples predicted,
        with no update), and a jittered step (0.1 ± a few ms) one predict of its true length. Returns n.
        """
        n = max(1, int(round(elapsed_s / self.dt_s)))
        self.step_s = elapsed_s / n
        try:
            for _ in range(n):
                self.predict()
        finally:
            self.step_s = self.dt_s
        return n

    def _front_load(self, ax: float) -> float:
        m, g_l, h, lb = self._front
        ma, g_la, ha, la = self._front_a
        return m * (g_l - h * ax) / lb + ma * (g_la + ha * ax) / la

    def _linearise(self) -> tuple[list[float], list[list[float]]]:
        """h(x̂) (as ``measurement``) and the rows of H (as ``measurement_jacobian``) at the current state."""
        phi, dphi, ax, _dax, ay, _day = self.x[:, 0].tolist()
        c, s, g = math.cos(phi), math.sin(phi), self._g
        f = self._front_load(ax)
        llt_a = self._two_kf * phi / (self._track * f) + self._two_zr * ay / self._g_track
        hx = [dphi, ax, ay * c + g * s, -ay * s + g * c, llt_a]
        k2t = self._k2t_f
        h = [
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
            [-ay * s + g * c, 0.0, 0.0, 0.0, c, 0.0],
            [-ay * c - g * s, 0.0, 0.0, 0.0, -s, 0.0],
            [k2t / f, 0.0, -k2t * phi * self._dfront_dax / f**2, 0.0, self._dllt_day, 0.0],
        ]
        return hx, h

    def _innovation(self, hx: list[float], h_rows: list[list[float]], rows: tuple[int, ...]) -> _Innovation:
        """H, R, P Hᵀ and S = H P Hᵀ + R of the rows ``rows`` (filterpy's ``update``, the same ``dot`` calls)."""
        if rows == _ALL_ROWS:
            h, r = np.array(h_rows), self.R
        else:
            h, r = np.array([h_rows[i] for i in rows]), self.R.take(rows, 0).take(rows, 1)
        pht = np.dot(self.P, h.T)
        return _Innovation(rows, hx, h_rows, h, r, pht, np.dot(h, pht) + r)

    def _gate(
        self, z: list[float], rows: list[int], threshold: float
    ) -> tuple[tuple[int, ...], tuple[int, ...], _Innovation | None]:
        """``gate_rows`` on a list z, also returning the linearisation for ``_update`` (reused there when it
        fuses the same rows; ``None`` if ``rows`` is empty)."""
        hx, h_rows = self._linearise()
        if not rows:
            return (), (), None
        inn = self._innovation(hx, h_rows, tuple(rows))
        s_diag = inn.s.diagonal().tolist()
        accepted: list[int] = []
        rejected: list[int] = []
        for k, i in enumerate(rows):
            y = z[i] - hx[i]
            (accepted if y * y <= threshold * s_diag[k] else rejected).append(i)
        return tuple(accepted), tuple(rejected), inn

    def gate_rows(self, z: np.ndarray, rows, threshold: float) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Innovation gate: split ``rows`` into (accepted, rejected) by y_i² / S_ii ≤ ``threshold``, with
        y = z − h(x̂⁻) and S = H P⁻ Hᵀ + R at the current (predicted) state, one row at a time."""
        zv = _vec(z, _NZ, "z").tolist()
        accepted, rejected, _lin = self._gate(zv, [int(i) for i in rows], threshold)
        return accepted, rejected

    def healthy(self) -> bool:
        """State and covariance finite, the covariance's diagonal non-negative."""
        # a finite float sum means every term is finite; an infinite one can also be an overflow of finite
        # terms, so then the elementwise test decides
        pl = self.P.tolist()
        if math.isfinite(sum(self.x[:, 0].tolist())) and math.isfinite(sum(map(sum, pl))):
            return (
                pl[0][0] >= 0 and pl[1][1] >= 0 and pl[2][2] >= 0 and pl[3][3] >= 0 and pl[4][4] >= 0 and pl[5][5] >= 0
            )
        return bool(np.isfinite(self.x).all() and np.isfinite(self.P).all() and (np.diag(self.P) >= 0).all())

    def update_rows(self, z: np.ndarray, rows) -> None:
        """Measurement update with the rows ``rows`` of z (5,); no update if ``rows`` is empty."""
        zv = _vec(z, _NZ, "z").tolist()
        self._update(zv, [int(i) for i in rows], None)

    def _update(self, z: list[float], rows: list[int], inn: _Innovation | None) -> None:
        """filterpy's ``update`` for the rows ``rows`` of z; ``inn`` from ``_gate`` at the current state, or
        ``None``."""
        self.rows = rows_t = tuple(rows)
        m = len(rows_t)
        if m == 0:
            ExtendedKalmanFilter.update(self, None, None, None)
            return
        if inn is None:
            inn = self._innovation(*self._linearise(), rows_t)
        elif inn.rows != rows_t:
            inn = self._innovation(inn.hx, inn.h_rows, rows_t)
        hx, h, r, pht = inn.hx, inn.h, inn.r, inn.pht
        self.S = inn.s
        _lu, _piv, si, info = _dgesv(self.S, _EYES[m])
        if info != 0:
            raise np.linalg.LinAlgError(f"singular innovation covariance S (LAPACK dgesv info {info})")
        self.SI = si
        self.K = pht.dot(si)
        z_col = np.array([z[i] for i in rows]).reshape(m, 1)
        self.y = np.array([z[i] - hx[i] for i in rows]).reshape(m, 1)
        self.x = self.x + np.dot(self.K, self.y)
        i_kh = self._I - np.dot(self.K, h)
        self.P = np.dot(i_kh, self.P).dot(i_kh.T) + np.dot(self.K, r).dot(self.K.T)
        self._log_likelihood = None
        self._likelihood = None
        self._mahalanobis = None
        self.z = z_col
        self.x_post = self.x.copy()
        self.P_post = self.P.copy()
        assert self.x.shape == (_NX, 1) and self.P.shape == (_NX, _NX), (self.x.shape, self.P.shape)

    @property
    def nis(self) -> float:
        """Normalised innovation squared yᵀ S⁻¹ y of the last update (χ² with len(rows) dof)."""
        if not self.rows:
            return math.nan
        return float(self.y[:, 0] @ np.linalg.solve(self.S, self.y[:, 0]))

    def llt_b(self) -> tuple[float, float]:
        """LLT_B at the current estimate (eq. 22) and its variance J P Jᵀ."""
        return self._llt_b(self.x[:, 0].tolist(), self.P.tolist())

    def _llt_b(self, xl: list[float], pl: list[list[float]]) -> tuple[float, float]:
        phi, _dphi, ax, _dax, ay, _day = xl
        m, g_l, hcg, lb = self._rear
        f = m * (g_l + hcg * ax) / lb
        value = self._two_kr * phi / (self._track * f) + self._two_zr * ay / self._g_track
        k2t = self._k2t_r
        j0, j2, j4 = k2t / f, -k2t * phi * self._drear_dax / f**2, self._dllt_day
        p0, p2, p4 = pl[0], pl[2], pl[4]
        v0 = j0 * p0[0] + j2 * p2[0] + j4 * p4[0]
        v2 = j0 * p0[2] + j2 * p2[2] + j4 * p4[2]
        v4 = j0 * p0[4] + j2 * p2[4] + j4 * p4[4]
        return value, v0 * j0 + v2 * j2 + v4 * j4

    def _healthy_llt_b(self) -> tuple[float, float] | None:
        """``llt_b()`` if ``healthy()``, else ``None`` (one conversion of x and P for both)."""
        xl = self.x[:, 0].tolist()
        pl = self.P.tolist()
        # a finite float sum means every term is finite; an infinite one can also be an overflow of finite
        # terms, so then the elementwise test decides
        if not (math.isfinite(sum(xl)) and math.isfinite(sum(map(sum, pl)))) and not self.healthy():
            return None
        if not (
            pl[0][0] >= 0 and pl[1][1] >= 0 and pl[2][2] >= 0 and pl[3][3] >= 0 and pl[4][4] >= 0 and pl[5][5] >= 0
        ):
            return None
        return self._llt_b(xl, pl)


# --------------------------------------------------------------------------------------------------
# The estimator
# --------------------------------------------------------------------------------------------------
class Kamnik2003(Estimator):
    """The paper's system: LLT_A from drive-wheel slips, LLT_B from the trailer EKF.

    Per sample (``docs/estimators.md``; the steps the paper leaves open are marked *):

    1. * ``time_s`` must be finite and increase; the step since the last sample is bridged by prediction
       (``TrailerEKF.predict_over``: a gap of k periods is k predicts, jitter one predict of the true
       length); a gap above ``tuning.max_gap_s`` re-initialises the filter;
    2. * the plausibility gate (``estimators.plausibility.SampleGate``) replaces impossible values by
       ``nan`` (counted in ``rejected_counts``);
    3. LLT_A by ``tractor_slip``, with * its variance ``llt_a_variance`` instead of a fixed σ;
    4. EKF predict, then * the innovation gate (``tuning.gate_chi2``, counted in ``gated_counts``), then an
       update with the finite, accepted rows of z = [φ̇, a_x, a_y, a_z, LLT_A];
    5. * a non-finite state or covariance, or a linear-algebra failure, re-initialises the filter instead of
       raising (``reinit_counts``, by reason); that sample's estimate is not valid.

    Estimate: ``llt_a`` (the slip value clipped to [−1, 1]; ``last_tractor`` keeps the raw one; ``nan``
    where undefined), ``llt_a_valid`` when the tractor estimator flags it valid, √var ≤
    ``tuning.max_llt_a_sd`` and the innovation gate accepted it; ``llt_a_var`` = ``llt_a_variance``;
    ``llt_b`` (eq. 22 at the posterior), ``llt_b_var`` = J P Jᵀ + eq. 22's model variance
    (``tuning.llt_b_model_var``), ``llt_b_valid`` while √(J P Jᵀ) ≤ ``tuning.max_llt_b_sd``.

    ``clip_llt`` (default True): the reported LLT_B is eq. 22 clipped to [−1, 1]. LLT is bounded by ±1
    by definition (conventions.md), and projecting onto an interval that contains the truth can only
    shrink the error; eq. 22 is linear in φ and passes ±1 whenever a wheel lifts. The EKF state is not
    touched, ``llt_b_var`` is computed at the unclipped value, and ``ekf.llt_b()`` gives the raw value.
    """

    name = "kamnik2003"
    signals = ("llt_a", "llt_b")

    def __init__(
        self,
        params: NominalParams | None = None,
        dt_s: float = 0.1,
        tuning: Kamnik2003Tuning | None = None,
        validity: SlipValidity | None = None,
        clip_llt: bool = True,
    ) -> None:
        super().__init__(params, dt_s)
        self.tuning = tuning if tuning is not None else Kamnik2003Tuning()
        self.validity = validity if validity is not None else SlipValidity()
        self.clip_llt = bool(clip_llt)
        self.gate = SampleGate(
            self.dt_s,
            wheel_radius_m=self.params.wheel_radius_m,
            fields=(*MEASUREMENT_FIELDS[:4], *SLIP_SAMPLE_FIELDS),
            who=self.name,
        )
        self.reset()

    def reset(self) -> None:
        self.ekf = TrailerEKF(self.params, self.dt_s, self.tuning)
        self.last_tractor: TractorSlipResult | None = None
        self._t_prev: float | None = None
        self.gate.reset()
        self.gated_counts: dict[str, int] = dict.fromkeys(MEASUREMENT_FIELDS, 0)
        self.reinit_counts: dict[str, int] = {"gap": 0, "numerical": 0}
        self._gated_run = [0] * _NZ  # consecutive gate rejections per row
        self._disagreement_mean = math.nan  # running mean of (LLT_A2 − LLT_A3)²/4 (llt_a_variance)
        self._t_disagreement: float | None = None

    @property
    def rejected_counts(self) -> dict[str, int]:
        """Per sample field, the samples whose value the plausibility gate rejected since ``reset``."""
        return dict(self.gate.counts)

    def _reinitialise(self, reason: str) -> None:
        self.ekf = TrailerEKF(self.params, self.dt_s, self.tuning)
        self._gated_run = [0] * _NZ
        self.reinit_counts[reason] += 1

    def step(self, sample: Mapping[str, float]) -> Estimate:
        t = read_field(sample, "time_s", self.name)
        elapsed = check_time(self._t_prev, t, self.name)
        clean, _rejected = self.gate.check(sample)
        tractor = tractor_slip(clean, self.params, self.validity, who=self.name)
        self.last_tractor = tractor
        d_now = axle_disagreement(tractor)
        if math.isfinite(d_now):  # first-order running mean over disagreement_tau_s, exact for any step
            if self._t_disagreement is None or not math.isfinite(self._disagreement_mean):
                self._disagreement_mean = d_now
            else:
                w = 1.0 - math.exp(-(t - self._t_disagreement) / self.tuning.disagreement_tau_s)
                self._disagreement_mean += w * (d_now - self._disagreement_mean)
            self._t_disagreement = t
        var_a = (
            llt_a_variance(tractor, self.params, self.tuning, self._disagreement_mean) if tractor.valid else math.nan
        )
        use_a = tractor.valid and math.sqrt(var_a) <= self.tuning.max_llt_a_sd
        z = [clean[f] for f in _IMU_FIELDS]
        z.append(tractor.llt_a if use_a else math.nan)

        fresh = False
        if self._t_prev is not None:
            if elapsed > self.tuning.max_gap_s:
                self._reinitialise("gap")
                fresh = True
        self._t_prev = t
        accepted_a = False
        ekf = self.ekf
        try:
            if self._t_prev is not None and not fresh and elapsed > 0:
                ekf.predict_over(elapsed)
            if use_a:
                ekf.R[4, 4] = var_a
            finite = [i for i in range(_NZ) if math.isfinite(z[i])]
            accepted, gated, lin = ekf._gate(z, finite, self.tuning.gate_chi2)
            for i in gated:
                self._gated_run[i] += 1
                if self._gated_run[i] >= self.tuning.gate_reset_samples:
                    accepted = (*accepted, i)  # a lasting discrepancy: the filter's error, not a glitch
                    self._gated_run[i] = 0
                else:
                    self.gated_counts[MEASUREMENT_FIELDS[i]] += 1
            for i in accepted:
                self._gated_run[i] = 0
            rows = sorted(accepted)
            ekf._update(z, rows, lin)
            accepted_a = 4 in rows
            out = ekf._healthy_llt_b()  # healthy(), then llt_b()
            ok = out is not None
            if out is not None:
                llt_b, var_b = out
                ok = math.isfinite(llt_b) and math.isfinite(var_b)
        except (np.linalg.LinAlgError, FloatingPointError, OverflowError, ValueError, ZeroDivisionError):
            ok = False
        if not ok:
            self._reinitialise("numerical")
            return Estimate(
                llt_a=_clip(tractor.llt_a), llt_a_var=var_a, llt_b=math.nan, llt_b_var=math.nan, llt_b_valid=False
            )
        llt_b_valid = math.sqrt(max(var_b, 0.0)) <= self.tuning.max_llt_b_sd
        var_out = max(var_b, 0.0) + self.tuning.llt_b_model_var(llt_b)
        if self.clip_llt:
            llt_b = _clip(llt_b)
        return Estimate(
            llt_a=_clip(tractor.llt_a),
            llt_a_valid=bool(use_a and accepted_a),
            llt_a_var=var_a,
            llt_b=llt_b,
            llt_b_valid=bool(llt_b_valid),
            llt_b_var=var_out,
        )


def _clip(x: float) -> float:
    """LLT clipped to [−1, 1]; ``nan`` stays ``nan``."""
    return min(1.0, max(-1.0, x)) if math.isfinite(x) else x
