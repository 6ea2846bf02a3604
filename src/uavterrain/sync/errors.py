"""The one error base of ``uavterrain.sync``."""


class SyncError(RuntimeError):
    """A drone video cannot be synchronised (missing files, bad parameters, a failed check)."""
