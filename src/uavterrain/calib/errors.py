"""The one error of ``uavterrain.calib``."""


class CalibrationError(ValueError):
    """A calibration capture folder, intrinsics file or parameter is unreadable or malformed, or
    no capture yields a board."""
