"""The one interface every LLT estimator implements, the sensor-sample schema, and the registry.

This package is what ships to a vehicle: it imports neither pybullet nor ``testbed``.

Signs and frames: ``shared/docs/conventions.md``. LLT = (F_z,right − F_z,left) / sum, positive in a
left turn. Every signal is SI; names carry the unit.

A sensor sample is a flat mapping ``name -> float`` (a ``dict``, a pandas row, a decoded log message)
with the fields of ``SAMPLE_FIELDS``. The testbed's sensor layer produces exactly these fields; an
estimator reads the ones it needs and ignores the rest.
"""

from __future__ import annotations

import abc
import importlib
import math
from dataclasses import dataclass
from typing import ClassVar, Iterable, Mapping

import numpy as np
import pandas as pd

__all__ = [
    "WHEEL_NAMES",
    "SAMPLE_FIELDS",
    "wheel_speed_field",
    "Estimate",
    "Estimator",
    "EstimatorError",
    "register",
    "registry",
    "resolve_estimator",
    "build_estimators",
    "run_estimator",
    "ESTIMATE_SIGNALS",
]

WHEEL_NAMES: tuple[str, ...] = (
    "steer_l", "steer_r", "drive1_l", "drive1_r", "drive2_l", "drive2_r",
    "trailer1_l", "trailer1_r", "trailer2_l", "trailer2_r",
)
"""Wheel (tyre-set) positions, left before right, front to rear; a dual set is one wheel."""


def wheel_speed_field(wheel: str) -> str:
    """Sample field of a wheel's ABS angular speed (rad/s, positive rolling forward)."""
    return f"omega_{wheel}_radps"


SAMPLE_FIELDS: tuple[str, ...] = (
    "time_s",
    *(wheel_speed_field(w) for w in WHEEL_NAMES),
    "v_ref_mps",                 # ABS reference speed of the tractor (forward, m/s)
    "yaw_rate_tractor_radps",    # tractor yaw rate about z (rad/s), positive turning left
    "ax_trailer_imu_mps2",       # trailer IMU specific force, trailer body frame (m/s^2)
    "ay_trailer_imu_mps2",
    "az_trailer_imu_mps2",       # +g for a level vehicle at rest
    "roll_rate_trailer_radps",   # trailer IMU roll rate about its body x (rad/s)
)
"""Every field of a sensor sample, in a fixed order (logs and tables use this order)."""

ESTIMATE_SIGNALS: tuple[str, ...] = ("llt_a", "llt_b")


@dataclass(frozen=True)
class Estimate:
    """One estimator output. ``nan`` for a signal the estimator does not estimate.

    ``*_valid`` says whether the value means anything now (e.g. LLT_A from slips needs traction);
    ``*_var`` is the estimator's own variance of the value (``nan`` if it has none).
    """

    llt_a: float = math.nan
    llt_b: float = math.nan
    llt_a_valid: bool = False
    llt_b_valid: bool = False
    llt_a_var: float = math.nan
    llt_b_var: float = math.nan


class EstimatorError(ValueError):
    """An estimator name or dotted path that cannot be resolved, or a class that is not an estimator."""


class Estimator(abc.ABC):
    """Base class of every estimator.

    Built from nominal parameters (``estimators.nominal.NominalParams``, the paper's Table 2) and the
    sample period; stepped with one sensor sample at a time, in time order.

    Subclasses set ``name`` (used for column names) and ``signals`` (which of ``llt_a``, ``llt_b``
    they estimate).
    """

    name: ClassVar[str] = "estimator"
    signals: ClassVar[tuple[str, ...]] = ESTIMATE_SIGNALS

    def __init__(self, params=None, dt_s: float = 0.1) -> None:
        from .nominal import NominalParams  # local import: nominal is a sibling module

        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
            raise EstimatorError(f"{type(self).__name__}: dt_s must be a positive number, got {dt_s!r}")
        self.params = params if params is not None else NominalParams()
        self.dt_s = float(dt_s)

    def reset(self) -> None:
        """Return to the initial state (called before the first sample of a run)."""

    @abc.abstractmethod
    def step(self, sample: Mapping[str, float]) -> Estimate:
        """Consume one sample (``SAMPLE_FIELDS``) and return the estimate at its time."""


# --------------------------------------------------------------------------------------------------
# Registry: built-in names and user plug-ins by dotted path "package.module:Class"
# --------------------------------------------------------------------------------------------------
_REGISTRY: dict[str, type[Estimator]] = {}


def register(cls: type[Estimator]) -> type[Estimator]:
    """Class decorator: make an estimator available by its ``name``."""
    if not (isinstance(cls, type) and issubclass(cls, Estimator)):
        raise EstimatorError(f"{cls!r} is not an Estimator subclass")
    _REGISTRY[cls.name] = cls
    return cls


def registry() -> dict[str, type[Estimator]]:
    """Built-in estimators by name (imports the built-in modules on first use)."""
    from . import builtin  # noqa: F401  (registers the built-ins)

    return dict(_REGISTRY)


def resolve_estimator(spec: str) -> type[Estimator]:
    """A built-in name (``kamnik2003``) or a dotted path ``package.module:Class`` to an estimator class.

    Raises ``EstimatorError`` with a one-line message when the name is unknown, the module cannot be
    imported, the attribute is missing, or the object does not implement the interface.
    """
    if not isinstance(spec, str) or not spec:
        raise EstimatorError(f"estimator must be a name or 'package.module:Class', got {spec!r}")
    if ":" not in spec:
        known = registry()
        if spec not in known:
            raise EstimatorError(f"unknown estimator {spec!r}; built-in: {', '.join(sorted(known))}; "
                                 f"or give a plug-in as 'package.module:Class'")
        return known[spec]
    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise EstimatorError(f"estimator path {spec!r} must look like 'package.module:Class'")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # an ImportError, or an error raised while importing the user's module
        raise EstimatorError(f"cannot import module {module_name!r} for estimator {spec!r}: "
                             f"{type(exc).__name__}: {exc}") from None
    obj = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise EstimatorError(f"module {module_name!r} has no attribute {attr!r} (estimator {spec!r})") from None
    if not isinstance(obj, type):
        raise EstimatorError(f"estimator {spec!r} is not a class")
    if issubclass(obj, Estimator):
        return obj
    # Duck typing: a class with a callable step() and a name is accepted too.
    if callable(getattr(obj, "step", None)) and isinstance(getattr(obj, "name", None), str):
        return obj  # type: ignore[return-value]
    raise EstimatorError(f"{spec!r} does not implement the estimator interface "
                         f"(subclass estimators.Estimator, or give it a 'name' and a step(sample) method)")


def build_estimators(specs: Iterable[str], dt_s: float) -> dict[str, Estimator]:
    """Resolve every spec (``resolve_estimator``) and build it as every run does: default nominal
    parameters (the paper's Table 2) and the sample period ``dt_s``. Keyed by the estimator's ``name``,
    in the order given; two specs whose classes share a name raise ``EstimatorError``.

    The one place estimators are constructed for a run, so that simulating and replaying a log build
    them alike (and give identical numbers)."""
    classes: dict[str, tuple[str, type[Estimator]]] = {}
    for spec in specs:
        cls = resolve_estimator(spec)
        name = getattr(cls, "name", spec)
        if name in classes:
            raise EstimatorError(f"estimators {classes[name][0]!r} and {spec!r} both call themselves {name!r}")
        classes[name] = (spec, cls)
    from .nominal import NominalParams

    return {name: cls(NominalParams(), dt_s=dt_s) for name, (_, cls) in classes.items()}


def run_estimator(estimator: Estimator, samples: pd.DataFrame | Iterable[Mapping[str, float]]) -> pd.DataFrame:
    """Run an estimator over a table of samples, in order; return one row per sample.

    Columns: ``time_s`` and, for each signal ``s`` in ``ESTIMATE_SIGNALS``, ``s``, ``s_valid`` and
    ``s_var`` (unprefixed; the caller prefixes with the estimator's name).
    """
    with _one_blas_thread():
        return _run(estimator, samples)


def _one_blas_thread():
    """Run estimators on one BLAS thread: the numbers must not depend on how many threads the host's
    BLAS happens to use (campaign workers, replay and a user's process then agree bit for bit)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency; degrade to the host's setting
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _run(estimator: Estimator, samples) -> pd.DataFrame:
    estimator.reset()
    if isinstance(samples, pd.DataFrame):
        records = samples.to_dict("records")
    else:
        records = list(samples)
    n = len(records)
    out = {"time_s": np.empty(n)}
    for s in ESTIMATE_SIGNALS:
        out[s] = np.empty(n)
        out[f"{s}_valid"] = np.zeros(n, dtype=bool)
        out[f"{s}_var"] = np.empty(n)
    for i, rec in enumerate(records):
        est = estimator.step(rec)
        out["time_s"][i] = rec["time_s"]
        for s in ESTIMATE_SIGNALS:
            out[s][i] = getattr(est, s)
            out[f"{s}_valid"][i] = bool(getattr(est, f"{s}_valid"))
            out[f"{s}_var"][i] = getattr(est, f"{s}_var")
    return pd.DataFrame(out)
