"""The compiled kernels' constant arrays and output layout.

``pack_wheels`` and ``pack_snapshot`` build the per-wheel and per-vehicle constant arrays of
``wheel_kernel`` and ``snapshot_kernel`` (the C extension ``testbed.sim._kernels``); ``OUT_*`` are the rows
of ``wheel_kernel``'s output, ``SC_*`` the entries of ``snapshot_kernel``'s scalar result.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["pack_wheels", "pack_snapshot", "OUT_ROWS", "SC_N", "TIP_SIDES", "TIP_ROWS"]

# Rows of the kernel's output ``out`` (shape (OUT_ROWS, n_wheels)), one quantity per row so that one
# ``out.tolist()`` gives a list per quantity
OUT_FX_W, OUT_FY_W, OUT_FZ_W, OUT_CX, OUT_CY, OUT_APPLY, OUT_FZ, OUT_FX, OUT_FY = range(9)
OUT_ROWS = 9

# Entries of ``snapshot_kernel``'s second result, the scalar fields of a SimState
(
    SC_LLT_A,
    SC_LLT_B,
    SC_ROLL_A,
    SC_PITCH_A,
    SC_YAW_A,
    SC_ROLL_B,
    SC_PITCH_B,
    SC_YAW_B,
    SC_ARTICULATION,
    SC_SPEED,
    SC_AX_TRAILER,
    SC_AY_TRAILER,
    SC_STEER_L,
    SC_STEER_R,
    SC_FIFTH_WHEEL,
    SC_TIP_TRAILER,
    SC_TIP_SIDE_TRAILER,
    SC_TIP_TRACTOR,
    SC_TIP_SIDE_TRACTOR,
    SC_CHK,
) = range(20)
SC_N = 20
TIP_SIDES = ("", "left", "right")  # SC_TIP_SIDE_* codes; -1: a support line with coincident points
# rows of ``snapshot_kernel``'s ``tip_slots``
TIP_ROWS = ("trailer_l", "trailer_r", "drive_l", "drive_r", "steer_l", "steer_r")


def pack_wheels(wheels: Sequence[Any], roll_k: Sequence[float], roll_c: Sequence[float]) -> dict[str, np.ndarray]:
    """The kernel's per-wheel and per-axle constant arrays from ``SimModel.wheels`` (``WheelSpec``) and
    the axles' roll constants."""
    n = len(wheels)
    m = max(len(w.spheres) for w in wheels)
    sph = np.zeros((n, m, 4))
    for i, w in enumerate(wheels):
        for k, s in enumerate(w.spheres):
            sph[i, k] = s
    return {
        "sph": sph,
        "n_sph": np.array([len(w.spheres) for w in wheels], dtype=np.int64),
        "r_e_a": np.array([w.rolling_radius_m for w in wheels], dtype=float),
        "f_r_a": np.array([w.rolling_resistance for w in wheels], dtype=float),
        "kc": np.array([w.tyre_consts for w in wheels], dtype=float),
        "driven": np.array([w.driven for w in wheels], dtype=np.bool_),
        "row_a": np.array([w.reaction_row for w in wheels], dtype=np.int64),
        "roll_k": np.array(roll_k, dtype=float),
        "roll_c": np.array(roll_c, dtype=float),
    }


def pack_snapshot(model: Any) -> dict[str, np.ndarray]:
    """``snapshot_kernel``'s constant arrays from a ``SimModel``."""
    from testbed.sim.state import _A_L, _A_R, _B_L, _B_R

    fw = model.r_B_fifth_wheel
    tip = [model.tip_slots[k] for k in TIP_ROWS]
    tip_slots = np.zeros((len(tip), max(len(t) for t in tip)), dtype=np.int64)
    for r, t in enumerate(tip):
        tip_slots[r, : len(t)] = t
    return {
        "points": np.array(
            [model.r_B_tractor_cg, model.r_B_front_axle, model.r_B_imu, fw["centre"], fw["left"], fw["right"]],
            dtype=float,
        ),
        "outer_off": np.array([w.outer_offset_m for w in model.wheels], dtype=float),
        "tip_slots": tip_slots,
        "tip_n": np.array([len(t) for t in tip], dtype=np.int64),
        "llt_slots": np.array([_A_R, _A_L, _B_R, _B_L], dtype=np.int64),
    }
