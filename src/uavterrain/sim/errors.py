"""The one error base of ``uavterrain.sim``."""


class SimError(Exception):
    """Base of the simulator's errors: a bad configuration, world, camera, drive or recording."""
