"""LLT estimators: the paper's system (``kamnik2003``) and baselines, behind one small interface.

Imports neither pybullet nor ``testbed``: this is the part that would ship to a vehicle.
"""

from .base import (ESTIMATE_SIGNALS, build_estimators, SAMPLE_FIELDS, WHEEL_NAMES, Estimate, Estimator, EstimatorError,
                   register, registry, resolve_estimator, run_estimator, wheel_speed_field)

__all__ = [
    "ESTIMATE_SIGNALS", "SAMPLE_FIELDS", "WHEEL_NAMES", "Estimate", "Estimator", "EstimatorError",
    "register", "registry", "resolve_estimator", "build_estimators", "run_estimator", "wheel_speed_field",
]
