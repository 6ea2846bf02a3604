"""The one error base of ``uavterrain.simcheck``."""


class SimCheckError(RuntimeError):
    """A tolerance was breached, or an output that the checks need is missing."""
