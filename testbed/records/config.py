"""Configuration of one simulation run, and the value object a run returns.

A ``RunConfig`` is frozen and validated at construction; every error names the field. Units at this
edge are the user's (``speed_kmh``); ``speed_mps`` is derived. ``to_dict``/``from_dict`` round-trip
through JSON (summary files, MCAP metadata, campaign files, baselines).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np
import pandas as pd

from testbed.errors import ConfigError, TestbedError, did_you_mean
from testbed.scenario.manoeuvres import MANOEUVRES as _MANOEUVRE_REGISTRY
from testbed.scenario.manoeuvres import run_duration_s
from testbed.scenario.sensors import SENSOR_PROFILES as _SENSOR_REGISTRY
from testbed.scenario.sensors import SensorModel, SensorProfile
from testbed.vehicle.params import WHEEL_NAMES, Loading, VehicleParams
from testbed.vehicle.truth import Event

__all__ = [
    "ConfigError",
    "RunConfig",
    "Event",
    "RunResult",
    "SENSOR_PROFILES",
    "MANOEUVRES",
    "DEFAULT_ESTIMATORS",
    "jsonable",
    "AUTO_DURATION",
    "SETTLE_S",
    "auto_duration_s",
    "LOADING_KEYS",
    "VEHICLE_PARAM_KEYS",
    "TRUTH_FIELDS",
]

SENSOR_PROFILES: tuple[str, ...] = tuple(_SENSOR_REGISTRY)
"""Names of the sensor profiles (``testbed.scenario.sensors.SENSOR_PROFILES``, the one registry)."""
MANOEUVRES: tuple[str, ...] = tuple(_MANOEUVRE_REGISTRY)
"""Names of the registered manoeuvres (``testbed.scenario.manoeuvres.MANOEUVRES``, the one registry)."""
DEFAULT_ESTIMATORS = ("kamnik2003", "static_ay", "roll_plane_kf")
LOADING_KEYS = ("mass_kg", "roll_inertia_kg_m2", "r_x_m", "r_y_m", "r_z_m")
"""The numbers of a custom loading (``RunConfig.loading_params``), as ``testbed.vehicle.params.Loading``'s fields."""
_SWEEP_FIELDS = ("loading_params", "sensor_params", "vehicle_params", "estimator_options", "controller_options", "tag")
OPEN_LOOP = "none"
"""The controller of an open-loop run (``testbed.control``): left out of the configuration's dict and id."""
VEHICLE_PARAM_KEYS = ("fifth_wheel_lash_deg", "coupler_unlatched")
"""The truth-model settings a run may change (``RunConfig.vehicle_params``)."""
_TAG = re.compile(r"([A-Za-z0-9][A-Za-z0-9._+-]*)?")


def _num(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    if value < lo or value > hi or (lo_open and value == lo):
        raise ConfigError(f"{name} must be in {'(' if lo_open else '['}{lo}, {hi}], got {value!r}")
    return float(value)


DT_S_MIN = 1e-5
"""The smallest physics step (s) a run accepts: 10 us, 100 times finer than the default; a smaller one
(1e-12) is a typo that would simulate for days."""

AUTO_DURATION = "auto"

SETTLE_S = 8.0
"""The default unrecorded straight at speed before t = 0 (s): long enough that every loading of Table 1 and of the
tuning set has settled into its static roll when the recording starts. Measured at 40 km/h, where an offset
load settles slowest (the tyres' lateral damping falls with speed): after 2 s the ``leftward`` trailer still
rolls at 1.64 °/s at t = 0 and its mean roll rate over the first recorded second is 14.7 mrad/s, after 4 s
1.8 mrad/s, after 6 s 0.12 mrad/s, after 8 s 0.06 mrad/s, below the realistic roll gyro's white noise on a
one-second mean (0.17 mrad/s). An estimator calibrates on that first second's straight, as a truck does on the
road's straights: a trailer still swinging into its static roll is not the straight driving it calibrates on
(``docs/conventions.md``). The first versions used 2 s."""
"""``duration_s = "auto"``: each run lasts ``testbed.scenario.manoeuvres.run_duration_s`` (the whole manoeuvre plus
2 s, at least the paper's 15 s)."""


def auto_duration_s(manoeuvre: str, speed_kmh: float, params: Mapping[str, float] | None = None) -> float:
    """The recorded duration of ``duration_s = "auto"`` for one run (s)."""
    return run_duration_s(manoeuvre, float(speed_kmh) / 3.6, params)


@dataclass(frozen=True)
class RunConfig:
    """One run: a manoeuvre at a constant speed under one loading, with sensors and estimators.

    ``manoeuvre_params`` overrides the manoeuvre's free parameters (``testbed.scenario.manoeuvres``), e.g.
    ``{"yaw_rate_dps": 3.0}`` for the spiral or ``{"start_s": 2.0}`` for the lane change.
    ``settle_s`` of straight driving at speed precede t = 0 and are not recorded.

    Sweep fields (all empty by default, and then left out of ``to_dict`` and of the random stream, so that
    a run without them keeps its configuration, its noise and its id):

    - ``loading_params``: a custom loading named ``loading`` (not one of ``ALL_LOADINGS``' names), its five
      numbers ``mass_kg``, ``roll_inertia_kg_m2``, ``r_x_m``, ``r_y_m``, ``r_z_m`` as in
      ``testbed.vehicle.params.Loading``; the run (and its log's configuration) carries them, so it is
      reproducible from its configuration alone.
    - ``sensor_params``: fields of ``testbed.scenario.sensors.SensorProfile`` that replace the named
      profile's, e.g. ``{"radius_mismatch_sigma": 0.005}`` (``sensor_profile()``).
    - ``vehicle_params``: truth-model settings of the run's vehicle (``vehicle()``):
      ``fifth_wheel_lash_deg`` (a number in [0, 10], the fifth wheel's roll lash ± in degrees) and
      ``coupler_unlatched`` (true: the opt-in fault whose plate separates at F_k b/2,
      ``testbed.vehicle.params.FifthWheelParams``).
    - ``estimator_options``: estimator (as listed in ``estimators``) -> keyword arguments of its constructor
      (``estimators.registry.build_estimators``); a table for a dataclass argument (``tuning``) gives its
      fields. Like the estimator list, not part of the random stream.
    - ``tag``: appended to the run id (``dlc-full-080-period_s8``); a label only, not in the stream.
    - ``controller``: the roll-stability controller closing the loop (``testbed.control``; ``docs/closed_loop.md``),
      ``"none"`` (the default, open loop: left out of ``to_dict`` and the id) or a built-in name or plug-in path;
      appended to the run id (``dlc-full-080-llt_brake``). ``controller_options``: its keyword options. Neither
      is part of the random stream: a closed-loop run's sensors see the noise its open-loop twin saw.

    ``duration_s`` (s) defaults to ``"auto"``, as ``llt-testbed simulate`` and campaign files do: the whole
    manoeuvre (with its ``manoeuvre_params``) plus 2 s, at least the paper's 15 s (``auto_duration_s``),
    resolved at construction, so ``config.duration_s`` is always a number and a run id means one length.
    """

    manoeuvre: str
    loading: str
    speed_kmh: float
    duration_s: float = AUTO_DURATION  # type: ignore[assignment]  # "auto" becomes its float at construction
    dt_s: float = 0.001
    settle_s: float = SETTLE_S
    sensors: str = "ideal"
    estimators: tuple[str, ...] = DEFAULT_ESTIMATORS
    seed: int = 0
    output_rate_hz: float = 100.0
    estimator_rate_hz: float = 10.0
    manoeuvre_params: Mapping[str, float] = field(default_factory=dict)
    loading_params: Mapping[str, float] = field(default_factory=dict)
    sensor_params: Mapping[str, Any] = field(default_factory=dict)
    vehicle_params: Mapping[str, Any] = field(default_factory=dict)
    estimator_options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    tag: str = ""
    controller: str = OPEN_LOOP
    controller_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.manoeuvre not in MANOEUVRES:
            raise ConfigError(
                f"manoeuvre must be one of {', '.join(MANOEUVRES)}, got {self.manoeuvre!r}"
                + did_you_mean(self.manoeuvre, MANOEUVRES)
            )
        self._check_loading()
        _num("speed_kmh", self.speed_kmh, 5.0, 150.0)
        if isinstance(self.duration_s, str) and self.duration_s == AUTO_DURATION:
            # the CLI's default and a campaign's "auto": the whole manoeuvre plus 2 s, at least 15 s, so one
            # run id means one length wherever the run is configured
            params = self.manoeuvre_params if isinstance(self.manoeuvre_params, Mapping) else {}
            try:
                object.__setattr__(self, "duration_s", auto_duration_s(self.manoeuvre, self.speed_kmh, params))
            except TestbedError as exc:
                raise ConfigError(f"duration_s 'auto': {exc}") from None
        _num("duration_s", self.duration_s, 0.0, 600.0)
        _num("dt_s", self.dt_s, DT_S_MIN, 0.01, lo_open=False)
        _num("settle_s", self.settle_s, 0.0, 60.0, lo_open=False)
        if self.sensors not in SENSOR_PROFILES:
            raise ConfigError(
                f"sensors must be one of {', '.join(SENSOR_PROFILES)}, got {self.sensors!r}"
                + did_you_mean(self.sensors, SENSOR_PROFILES)
            )
        est = self.estimators
        if isinstance(est, str) or not all(isinstance(e, str) and e for e in est):
            raise ConfigError(f"estimators must be a list of names, got {est!r}")
        object.__setattr__(self, "estimators", tuple(est))
        if len(set(self.estimators)) != len(self.estimators):
            raise ConfigError(f"estimators must not repeat a name, got {list(self.estimators)!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be a non-negative integer, got {self.seed!r}")
        _num("output_rate_hz", self.output_rate_hz, 0.0, 1000.0)
        _num("estimator_rate_hz", self.estimator_rate_hz, 0.0, 1000.0)
        if not isinstance(self.manoeuvre_params, Mapping):
            raise ConfigError(f"manoeuvre_params must be a table of numbers, got {self.manoeuvre_params!r}")
        mp = {}
        for k, v in self.manoeuvre_params.items():
            mp[str(k)] = _num(f"manoeuvre_params.{k}", v, -1e9, 1e9, lo_open=False)
        object.__setattr__(self, "manoeuvre_params", dict(sorted(mp.items())))
        self._check_sensor_params()
        self._check_vehicle_params()
        self._check_estimator_options()
        self._check_controller()
        if not isinstance(self.tag, str) or not _TAG.fullmatch(self.tag):
            raise ConfigError(f"tag must be empty or letters, digits and . _ + - (a file name), got {self.tag!r}")
        # Every rate must divide the physics step (style.md: fail loudly).
        for name in ("output_rate_hz", "estimator_rate_hz"):
            self._stride(name)
        if self.estimator_stride % self.output_stride != 0:
            raise ConfigError(
                f"estimator_rate_hz ({self.estimator_rate_hz}) must divide output_rate_hz ({self.output_rate_hz})"
            )

    def _check_loading(self) -> None:
        from testbed.vehicle.params import ALL_LOADINGS  # local: params is a sibling with no dependency on this module

        if not isinstance(self.loading_params, Mapping):
            raise ConfigError(f"loading_params must be a table of numbers, got {self.loading_params!r}")
        if not self.loading_params:
            if self.loading not in ALL_LOADINGS:
                raise ConfigError(
                    f"loading must be one of {', '.join(ALL_LOADINGS)} (or a custom loading with loading_params), "
                    f"got {self.loading!r}{did_you_mean(self.loading, ALL_LOADINGS)}"
                )
            return
        if not isinstance(self.loading, str) or not _TAG.fullmatch(self.loading) or not self.loading:
            raise ConfigError(
                f"loading: a custom loading's name must be letters, digits and . _ + -, got {self.loading!r}"
            )
        if self.loading in ALL_LOADINGS:
            raise ConfigError(
                f"loading {self.loading!r} names a built-in loading; a custom loading (loading_params) needs a name "
                f"of its own"
            )
        for k in LOADING_KEYS:
            if k not in self.loading_params:
                raise ConfigError(f"loading_params.{k} missing (a custom loading needs {', '.join(LOADING_KEYS)})")
        for k in self.loading_params:
            if k not in LOADING_KEYS:
                raise ConfigError(f"loading_params.{k}: unknown key (known: {', '.join(LOADING_KEYS)})")
        lp = {k: _num(f"loading_params.{k}", self.loading_params[k], -1e9, 1e9, lo_open=False) for k in LOADING_KEYS}
        object.__setattr__(self, "loading_params", lp)
        from testbed.vehicle.params import ParameterError, default_vehicle

        try:
            default_vehicle(self.vehicle_loading())  # the Loading's ranges and the truth model's checks
        except ParameterError as exc:
            raise ConfigError(f"loading_params: {exc}") from None

    def _check_sensor_params(self) -> None:
        from dataclasses import replace

        sp = self.sensor_params
        if not isinstance(sp, Mapping):
            raise ConfigError(f"sensor_params must be a table, got {sp!r}")
        known = tuple(f.name for f in fields(SensorProfile) if f.name != "name")
        for k, v in sp.items():
            if k not in known:
                raise ConfigError(f"sensor_params.{k}: unknown key (known: {', '.join(known)})")
            if isinstance(v, str) or not isinstance(v, (int, float, bool)):
                raise ConfigError(f"sensor_params.{k} must be a number, got {v!r}")
        object.__setattr__(self, "sensor_params", dict(sorted(sp.items())))
        if sp and self.sensors in _SENSOR_REGISTRY:
            try:
                replace(_SENSOR_REGISTRY[self.sensors], **sp)
            except ValueError as exc:
                raise ConfigError(f"sensor_params: {exc}") from None

    def _check_vehicle_params(self) -> None:
        vp = self.vehicle_params
        if not isinstance(vp, Mapping):
            raise ConfigError(f"vehicle_params must be a table, got {vp!r}")
        out: dict[str, Any] = {}
        for k, v in vp.items():
            if k not in VEHICLE_PARAM_KEYS:
                raise ConfigError(f"vehicle_params.{k}: unknown key (known: {', '.join(VEHICLE_PARAM_KEYS)})")
            if k == "coupler_unlatched":
                if not isinstance(v, bool):
                    raise ConfigError(f"vehicle_params.{k} must be true or false, got {v!r}")
                out[k] = v
            else:
                out[k] = _num(f"vehicle_params.{k}", v, 0.0, 10.0, lo_open=False)
        object.__setattr__(self, "vehicle_params", dict(sorted(out.items())))

    def vehicle(self) -> VehicleParams:
        """The run's truth model: ``default_vehicle`` of its loading, with ``vehicle_params`` applied."""
        from dataclasses import replace

        from testbed.vehicle.params import default_vehicle

        veh = default_vehicle(self.vehicle_loading())
        vp = self.vehicle_params
        if not vp:
            return veh
        fw = veh.fifth_wheel
        if "fifth_wheel_lash_deg" in vp:
            fw = replace(fw, roll_lash_rad=math.radians(vp["fifth_wheel_lash_deg"]))
        if "coupler_unlatched" in vp:
            fw = replace(fw, coupler_unlatched=vp["coupler_unlatched"])
        return replace(veh, fifth_wheel=fw)

    def _check_estimator_options(self) -> None:
        eo = self.estimator_options
        if not isinstance(eo, Mapping):
            raise ConfigError(f"estimator_options must be a table of tables, got {eo!r}")
        out: dict[str, dict[str, Any]] = {}
        for name, opts in eo.items():
            if name not in self.estimators:
                raise ConfigError(
                    f"estimator_options.{name}: not one of the run's estimators ({', '.join(self.estimators)})"
                )
            if not isinstance(opts, Mapping):
                raise ConfigError(f"estimator_options.{name} must be a table of options, got {opts!r}")
            try:
                json.dumps(opts, allow_nan=False)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"estimator_options.{name} must hold finite numbers, strings, booleans, tables"
                ) from None
            if opts:
                out[str(name)] = json.loads(json.dumps(opts, sort_keys=True))  # a plain, sorted copy
        object.__setattr__(self, "estimator_options", out)

    def _check_controller(self) -> None:
        from testbed.control.base import ControllerError
        from testbed.control.registry import resolve_controller

        c, co = self.controller, self.controller_options
        if not isinstance(c, str) or not c:
            raise ConfigError(f"controller must be a name or 'package.module:Class', got {c!r}")
        try:
            resolve_controller(c)
        except ControllerError as exc:
            raise ConfigError(f"controller: {exc}") from None
        if not isinstance(co, Mapping):
            raise ConfigError(f"controller_options must be a table of options, got {co!r}")
        if co and c == OPEN_LOOP:
            raise ConfigError("controller_options given for the controller 'none'")
        try:
            object.__setattr__(
                self, "controller_options", json.loads(json.dumps(dict(co), sort_keys=True, allow_nan=False))
            )
        except (TypeError, ValueError):
            raise ConfigError("controller_options must hold finite numbers, strings, booleans, lists, tables") from None

    def vehicle_loading(self) -> Loading:
        """The run's ``Loading``: the named one, or the custom one of ``loading_params``."""
        from testbed.vehicle.params import Loading, get_loading

        if self.loading_params:
            return Loading(self.loading, **{k: float(self.loading_params[k]) for k in LOADING_KEYS})
        return get_loading(self.loading)

    def sensor_profile(self) -> SensorProfile:
        """The run's ``SensorProfile``: the named profile with ``sensor_params`` in place of its values."""
        from dataclasses import replace

        base = _SENSOR_REGISTRY[self.sensors]
        return replace(base, **self.sensor_params) if self.sensor_params else base

    def sensor_model(self, rolling_radius_m: float = 0.51) -> SensorModel:
        """The run's ``SensorModel`` as ``simulate`` builds it: its profile, a fresh ``rng()`` and the output
        period. Its per-run draws (biases, radius mismatch, steering offset, axle-load error) are the run's own, so
        an analysis can rebuild what the sensors got wrong from the configuration alone; ``rolling_radius_m`` (the
        ABS's nominal r_0, the vehicle's in ``simulate``) enters no draw."""
        return SensorModel(
            self.sensor_profile(), self.rng(), self.output_stride * self.dt_s, rolling_radius_m=rolling_radius_m
        )

    def _stride(self, name: str) -> int:
        rate = getattr(self, name)
        steps = 1.0 / (rate * self.dt_s)
        n = round(steps)
        if n < 1 or abs(steps - n) > 1e-9 * max(1.0, steps):
            raise ConfigError(f"{name} ({rate}) must divide the physics rate 1/dt_s ({1.0 / self.dt_s:g} Hz)")
        return int(n)

    # --- derived ----------------------------------------------------------------------------------
    @property
    def speed_mps(self) -> float:
        return self.speed_kmh / 3.6

    @property
    def n_steps(self) -> int:
        """Recorded physics steps (after settling)."""
        return int(round(self.duration_s / self.dt_s))

    @property
    def n_settle_steps(self) -> int:
        return int(round(self.settle_s / self.dt_s))

    @property
    def output_stride(self) -> int:
        """Physics steps per output (log / sensor) sample."""
        return self._stride("output_rate_hz")

    @property
    def estimator_stride(self) -> int:
        """Physics steps per estimator sample."""
        return self._stride("estimator_rate_hz")

    @property
    def run_id(self) -> str:
        """Readable id, e.g. ``dlc-full-080``; non-default sensors and seeds are appended.

        A fractional speed keeps every decimal of its shortest exact form (at least two): 80.5 km/h is
        ``080p50``, 60.001 km/h ``060p001``, so distinct speeds always give distinct ids."""
        whole, _, frac = repr(float(self.speed_kmh)).partition(".")  # shortest round-trip form, e.g. '60.001'
        frac = frac.rstrip("0")
        rid = f"{self.manoeuvre}-{self.loading}-{int(whole):03d}"
        if frac:
            rid += f"p{frac.ljust(2, '0')}"
        if self.sensors != "ideal":
            rid += f"-{self.sensors}"
        if self.seed:
            rid += f"-s{self.seed}"
        if self.controller != OPEN_LOOP:
            rid += "-" + re.sub(r"[^A-Za-z0-9_+-]", "_", self.controller)
        if self.tag:
            rid += f"-{self.tag}"
        return rid

    def differences(self, other: RunConfig) -> str:
        """The fields in which ``other`` differs from this config, e.g. ``duration_s 3.0 vs 2.0`` (empty
        if none), for messages that must say which two configurations collide."""
        a, b = self.to_dict(), other.to_dict()
        return ", ".join(f"{k} {a[k]!r} vs {b[k]!r}" for k in a if a[k] != b[k])

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["estimators"] = list(self.estimators)
        d["manoeuvre_params"] = dict(self.manoeuvre_params)
        for k in _SWEEP_FIELDS:  # left out when empty: a run without them keeps its dict, stream and id
            if not d[k]:
                del d[k]
        if d["controller"] == OPEN_LOOP:
            del d["controller"]
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunConfig:
        if not isinstance(data, Mapping):
            raise ConfigError(f"a run configuration must be a table, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(
                f"unknown key {unknown[0]!r} in run configuration; known keys: {', '.join(sorted(known))}"
            )
        for req in ("manoeuvre", "loading", "speed_kmh"):
            if req not in data:
                raise ConfigError(f"missing key {req!r} in run configuration")
        kw = dict(data)
        if "estimators" in kw and not isinstance(kw["estimators"], str):
            kw["estimators"] = tuple(kw["estimators"])
        return cls(**kw)

    def canonical_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def rng(self) -> np.random.Generator:
        """The run's one random generator, seeded from its configuration (conventions.md).

        The same configuration gives the same stream, bit for bit; any change of the run itself
        (manoeuvre, loading and its ``loading_params``, speed, sensors and ``sensor_params``, rates, ``seed``
        ...) gives another. The estimator list (and ``estimator_options``, and the ``tag``) is left out on
        purpose: which estimators watch a run must not change what their sensors saw, so that estimators
        compared on a run (or replayed later) see the same noise.
        """
        left_out = ("estimators", "estimator_options", "tag", "controller", "controller_options")
        run = {k: v for k, v in self.to_dict().items() if k not in left_out}
        material = json.dumps(run, sort_keys=True, separators=(",", ":"))
        digest = hashlib.sha256(material.encode()).digest()
        return np.random.default_rng(int.from_bytes(digest[:16], "little"))


TRUTH_FIELDS: tuple[tuple[str, str], ...] = (
    ("time_s", "time_s"),
    ("llt_a_true", "llt_a"),
    ("llt_b_true", "llt_b"),
    ("roll_trailer_rad", "roll_trailer_rad"),
    ("articulation_rad", "articulation_rad"),
    ("ay_trailer_mps2", "ay_trailer_mps2"),
    ("speed_mps", "speed_mps"),
    *((f"fz_{w}_n", f"fz_{w}_n") for w in WHEEL_NAMES),
    ("rollover_margin_m", "rollover_margin_m"),
)
"""The ground truth of a run as its log's ``/truth`` topic holds it: (column of ``RunResult.timeseries``,
field of the topic). Field names are those of the estimate and error topics (``llt_a``, ``llt_b``), so
that a Plot panel overlays them."""


@dataclass
class RunResult:
    """Everything one run produced, as data; only the campaign / CLI layer writes files.

    - ``timeseries``: one row per output sample (``config.output_rate_hz``), columns documented in
      ``testbed.experiment.run.TIMESERIES_COLUMNS``: truth, vehicle state, driver commands, per-wheel normal
      forces ``fz_<wheel>_n`` and the sensor signals (``estimators.SAMPLE_FIELDS``).
    - ``poses``: world poses of the drawn links at the output rate: ``time_s`` and
      ``<link>_{x,y,z,qx,qy,qz,qw}`` (quaternion x, y, z, w).
    - ``samples``: the sensor samples the estimators consumed (estimator rate), ``SAMPLE_FIELDS`` plus
      ``llt_a_true`` and ``llt_b_true`` at the same instants.
    - ``estimates``: estimator name -> ``estimators.run_estimator`` table (estimator rate).
    - ``events``: wheel lift, rollover, manoeuvre phases.
    - ``summary``: JSON-ready dict (``rolled_over``, ``rollover_time_s``, ``max_abs_llt_*_true``,
      ``rms``, ``config`` ...).
    """

    config: RunConfig
    timeseries: pd.DataFrame
    poses: pd.DataFrame
    samples: pd.DataFrame
    estimates: dict[str, pd.DataFrame]
    events: list[Event]
    summary: dict[str, Any]

    @property
    def truth(self) -> pd.DataFrame:
        """The 100 Hz ground truth as a run log's ``/truth`` topic has it (``LoggedRun.truth``: the same
        columns and names, ``llt_a``, ``llt_b``, ``roll_trailer_rad`` ...), taken from ``timeseries``."""
        cols = [(c, f) for c, f in TRUTH_FIELDS if c in self.timeseries.columns]
        return self.timeseries[[c for c, _ in cols]].rename(columns=dict(cols))


def jsonable(obj: Any) -> Any:
    """A JSON-ready copy: numpy scalars and arrays to Python, tuples to lists, non-finite floats to
    ``None`` (JSON has no NaN), objects by their ``__dict__``; anything else by ``str``. Used by every
    file writer (summaries, run records, validation reports)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    if hasattr(obj, "__dict__"):
        return jsonable(vars(obj))
    return str(obj)
