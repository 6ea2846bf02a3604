"""The ``calibration`` stage: the ground camera's pose on the robot from chessboard captures.

:mod:`~uavterrain.calib.corners` finds the board, :mod:`~uavterrain.calib.intrinsics` reads or
calibrates the camera, :mod:`~uavterrain.calib.captures` reads the capture folder,
:mod:`~uavterrain.calib.extrinsics` solves the mount, :mod:`~uavterrain.calib.report` writes it.
"""

from uavterrain.calib.captures import (
    CAPTURE_FILE,
    Capture,
    CaptureSet,
    read_capture_image,
    read_capture_set,
)
from uavterrain.calib.corners import (
    Board,
    canonical_order,
    corner_spacing_px,
    corner_windows_px,
    detect_corners,
    refine_corners,
)
from uavterrain.calib.errors import CalibrationError
from uavterrain.calib.extrinsics import (
    INTRINSICS_MODES,
    MOUNT_KEYS,
    BoardView,
    CalibrationResult,
    Settings,
    board_transform,
    calibrate,
    mount_angles,
    solve_extrinsics,
)
from uavterrain.calib.intrinsics import (
    IntrinsicFit,
    Intrinsics,
    calibrate_intrinsics,
    project,
    read_bag_camera_info,
    read_camera_info,
    read_intrinsics,
    read_opencv_intrinsics,
    reprojection_rms,
    solve_board_pose,
    write_opencv_intrinsics,
)
from uavterrain.calib.report import calibration_document, spread, write_calibration

__all__ = [
    "Board",
    "BoardView",
    "CAPTURE_FILE",
    "CalibrationError",
    "CalibrationResult",
    "Capture",
    "CaptureSet",
    "INTRINSICS_MODES",
    "IntrinsicFit",
    "Intrinsics",
    "MOUNT_KEYS",
    "Settings",
    "board_transform",
    "calibrate",
    "calibrate_intrinsics",
    "calibration_document",
    "canonical_order",
    "corner_spacing_px",
    "corner_windows_px",
    "detect_corners",
    "mount_angles",
    "project",
    "read_camera_info",
    "read_capture_image",
    "read_capture_set",
    "read_bag_camera_info",
    "read_intrinsics",
    "read_opencv_intrinsics",
    "refine_corners",
    "reprojection_rms",
    "solve_board_pose",
    "solve_extrinsics",
    "spread",
    "write_calibration",
    "write_opencv_intrinsics",
]
