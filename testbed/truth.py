"""Ground truth from the simulator's tyre normal forces: LLT, wheel lift, rollover; reference statics.

Pure numpy, no pybullet. Signs follow ``shared/docs/conventions.md``:

- LLT = (ΣF_z,right − ΣF_z,left) / (ΣF_z,right + ΣF_z,left), summed over the axles of a unit, positive
  in a LEFT turn (the right, outer wheels carry more), ±1 when one side carries nothing.
  LLT_A: the two tractor drive axles; LLT_B: the two trailer axles; the steer axle never counts
  (paper, section 2).
- Truth comes from the contact normal forces only, never from anything an estimator sees.

Events (documented thresholds, see ``TruthMonitor``):

- *wheel lift*: a wheel's normal force below ``LIFT_FRACTION`` (1 %) of its static load. A unit
  (``"tractor"`` = its drive axles, the wheels of LLT_A; ``"trailer"`` = the trailer axles, LLT_B) has
  lifted when its first such wheel lifts. Steer-wheel lifts are reported per wheel only.
- *rollover*: |roll| of the tractor's or the trailer's sprung body with respect to the road beyond
  ``ROLLOVER_ROLL_RAD`` = 0.35 rad (20.1°). Far past any truck's static threshold (a loaded trailer lifts
  its wheels at 4–7° of body roll): beyond it the unit is falling, and the simulation (which has
  colliders on the tyres only) stops.

Reference statics (``static_axle_loads_n``): the lever rule on level ground, with the walking-beam
bogies making each tandem's two axles share its load equally, so every axle load is determinate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import numpy as np

from .config import Event
from .params import G_MPS2, WHEEL_NAMES, VehicleParams

__all__ = [
    "LIFT_FRACTION",
    "ROLLOVER_ROLL_RAD",
    "UNIT_WHEELS",
    "llt",
    "llt_units",
    "static_axle_loads_n",
    "kingpin_static_load_n",
    "static_wheel_loads_n",
    "lifted",
    "TruthMonitor",
]

LIFT_FRACTION = 0.01
"""A wheel has lifted when its normal force is below this fraction of its static load."""
ROLLOVER_ROLL_RAD = 0.35
"""|Sprung-body roll w.r.t. the road| (rad) beyond which a unit has rolled over (about 20°)."""

_IDX = {w: i for i, w in enumerate(WHEEL_NAMES)}
UNIT_WHEELS: Mapping[str, tuple[str, ...]] = MappingProxyType({
    "tractor": ("drive1_l", "drive1_r", "drive2_l", "drive2_r"),
    "trailer": ("trailer1_l", "trailer1_r", "trailer2_l", "trailer2_r"),
})
"""The wheels of each unit's LLT (and of its wheel-lift event): drive axles for A, trailer axles for B."""

_A_RIGHT = np.array([_IDX["drive1_r"], _IDX["drive2_r"]])
_A_LEFT = np.array([_IDX["drive1_l"], _IDX["drive2_l"]])
_B_RIGHT = np.array([_IDX["trailer1_r"], _IDX["trailer2_r"]])
_B_LEFT = np.array([_IDX["trailer1_l"], _IDX["trailer2_l"]])


def llt(fz_right_n, fz_left_n):
    """LLT = (ΣF_z,right − ΣF_z,left) / (ΣF_z,right + ΣF_z,left) over the last axis (conventions.md).

    ``fz_right_n``, ``fz_left_n``: arrays (..., n_axles) of normal forces (N), or scalars. Returns a
    float (or an array of the leading shape); ``nan`` where the sum is not positive (unit airborne).
    """
    r = np.sum(np.asarray(fz_right_n, dtype=float), axis=-1) if np.ndim(fz_right_n) else float(fz_right_n)
    lft = np.sum(np.asarray(fz_left_n, dtype=float), axis=-1) if np.ndim(fz_left_n) else float(fz_left_n)
    tot = np.asarray(r + lft, dtype=float)
    out = np.where(tot > 0, (np.asarray(r) - np.asarray(lft)) / np.where(tot > 0, tot, 1.0), np.nan)
    return float(out) if out.ndim == 0 else out


def llt_units(fz_n):
    """(LLT_A, LLT_B) from the normal forces of the ten wheels (``WHEEL_NAMES`` order, last axis)."""
    fz = np.asarray(fz_n, dtype=float)
    if fz.shape[-1] != len(WHEEL_NAMES):
        raise ValueError(f"fz_n must have {len(WHEEL_NAMES)} wheels on its last axis, got shape {fz.shape}")
    return (llt(fz[..., _A_RIGHT], fz[..., _A_LEFT]), llt(fz[..., _B_RIGHT], fz[..., _B_LEFT]))


# --------------------------------------------------------------------------------------------------
# Reference statics
# --------------------------------------------------------------------------------------------------
def kingpin_static_load_n(vehicle: VehicleParams) -> float:
    """Vertical load of the trailer on the fifth wheel at rest on level ground (N).

    Lever rule about the trailer-tandem pivot: the trailer's sprung weight at its c.g., supported at
    the kingpin and at the tandem centre (the bogie pivot); the trailer axles' own weight goes to the
    road directly.
    """
    x_k = vehicle.fifth_wheel.x_m
    x_t = vehicle.trailer.axle_group_x_m
    return vehicle.trailer_sprung_mass_kg * G_MPS2 * (vehicle.trailer_cg_x_m - x_t) / (x_k - x_t)


def static_axle_loads_n(vehicle: VehicleParams) -> dict[str, float]:
    """Static load of each axle (both sides, tyres and unsprung mass included) on level ground (N).

    Tractor: its sprung weight at ``sprung_cg_x_m``, the kingpin load at the fifth wheel and the
    unsprung weights, supported by the steer axle and the drive-tandem pivot (lever rule about the
    pivot); each drive axle carries half the tandem's load. Trailer: the tandem carries the trailer's
    sprung weight less the kingpin load, plus its axles' weight, half per axle. Keys: axle names, front
    to rear (``VehicleParams.axles``). The loads sum to the vehicle's weight.
    """
    t = vehicle.tractor
    f_k = kingpin_static_load_n(vehicle)
    x_p = t.tandem_x_m
    w_sprung = t.sprung_mass_kg * G_MPS2
    # moments about the drive-tandem pivot; the drive axles sit symmetrically about it
    steer = (w_sprung * (t.sprung_cg_x_m - x_p) + f_k * (vehicle.fifth_wheel.x_m - x_p)) / (t.steer.x_m - x_p) \
        + t.steer.unsprung_mass_kg * G_MPS2
    drive_group = t.total_mass_kg * G_MPS2 + f_k - steer
    trailer_group = vehicle.trailer_sprung_mass_kg * G_MPS2 - f_k + vehicle.trailer.unsprung_mass_kg * G_MPS2
    out = {t.steer.name: steer, t.drive1.name: 0.5 * drive_group, t.drive2.name: 0.5 * drive_group}
    for a in vehicle.trailer.axles:
        out[a.name] = 0.5 * trailer_group
    return out


def static_wheel_loads_n(vehicle: VehicleParams) -> np.ndarray:
    """(10,) static load per wheel (tyre set), ``WHEEL_NAMES`` order: half its axle's load.

    (A lateral load offset makes the left/right split depend on the roll stiffness distribution; the
    symmetric half is the reference used for the wheel-lift threshold.)
    """
    axle = static_axle_loads_n(vehicle)
    return np.array([0.5 * axle[w.rsplit("_", 1)[0]] for w in WHEEL_NAMES])


def lifted(fz_n, static_fz_n, fraction: float = LIFT_FRACTION) -> np.ndarray:
    """Boolean array: which wheels carry less than ``fraction`` of their static load."""
    return np.asarray(fz_n, dtype=float) < fraction * np.asarray(static_fz_n, dtype=float)


# --------------------------------------------------------------------------------------------------
# Event monitor (an observer of the run; it changes nothing in the simulation)
# --------------------------------------------------------------------------------------------------
@dataclass
class TruthMonitor:
    """Records first wheel-lift times (per wheel and per unit) and the rollover time.

    Call ``update`` at each output sample with the normal forces and the sprung roll angles; it returns
    the new ``Event``s. ``static_fz_n``: (10,) static wheel loads (``static_wheel_loads_n``).
    """

    static_fz_n: np.ndarray
    fraction: float = LIFT_FRACTION
    rollover_roll_rad: float = ROLLOVER_ROLL_RAD

    def __post_init__(self) -> None:
        s = np.asarray(self.static_fz_n, dtype=float)
        if s.shape != (len(WHEEL_NAMES),) or not np.all(s > 0):
            raise ValueError(f"static_fz_n must be {len(WHEEL_NAMES)} positive loads, got {self.static_fz_n!r}")
        self.static_fz_n = s
        self.wheel_lift_time_s: dict[str, float | None] = {w: None for w in WHEEL_NAMES}
        self.unit_lift_time_s: dict[str, float | None] = {u: None for u in UNIT_WHEELS}
        self.rollover_time_s: float | None = None
        self.rollover_unit: str | None = None

    @property
    def rolled_over(self) -> bool:
        return self.rollover_time_s is not None

    def update(self, time_s: float, fz_n, roll_tractor_rad: float, roll_trailer_rad: float) -> list[Event]:
        events: list[Event] = []
        up = lifted(fz_n, self.static_fz_n, self.fraction)
        for i, w in enumerate(WHEEL_NAMES):
            if up[i] and self.wheel_lift_time_s[w] is None:
                self.wheel_lift_time_s[w] = float(time_s)
                events.append(Event(float(time_s), "wheel_lift", f"wheel {w} lifted (F_z below "
                                    f"{self.fraction:.0%} of its static load)", "warning"))
        for unit, wheels in UNIT_WHEELS.items():
            if self.unit_lift_time_s[unit] is None and any(self.wheel_lift_time_s[w] == time_s for w in wheels):
                self.unit_lift_time_s[unit] = float(time_s)
                events.append(Event(float(time_s), "wheel_lift", f"{unit}: first wheel lift", "warning"))
        if self.rollover_time_s is None:
            for unit, roll in (("tractor", roll_tractor_rad), ("trailer", roll_trailer_rad)):
                if math.isfinite(roll) and abs(roll) > self.rollover_roll_rad:
                    self.rollover_time_s, self.rollover_unit = float(time_s), unit
                    events.append(Event(float(time_s), "rollover",
                                        f"{unit} rolled over (|roll| {abs(roll):.3f} rad > "
                                        f"{self.rollover_roll_rad} rad)", "error"))
                    break
        return events
