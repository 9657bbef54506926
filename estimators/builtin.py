"""Imports the built-in estimators so that they ``@register`` (``estimators.base.registry``)."""

from . import kamnik2003, roll_plane_kf, static_ay  # noqa: F401  (imported for their @register)

__all__: list[str] = []
