"""The one error base of ``uavterrain.core``."""


class CoreError(Exception):
    """Base of the errors of :mod:`uavterrain.core` (paths, params, profiles, runner, geometry)."""
