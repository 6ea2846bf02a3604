"""The one error base of ``uavterrain.dataset``."""


class DatasetError(Exception):
    """Base of the errors of POIs, patches and labels."""
