"""The distance and blur ablations (paper Sec. IV-B, Figs. 3 and 4)."""

from uavterrain.ablation.errors import AblationError
from uavterrain.ablation.experiments import (
    SCORE_COLUMNS,
    AblationConfig,
    FoldContext,
    GroundCameraModel,
    ViewRows,
    checkpoint_path,
    distance_bins,
    fine_tune,
    fold_contexts,
    monotonicity,
    read_ground_camera,
    rmse_by,
    run_blur,
    run_distance,
    sample_views,
    table_folds,
    useful_range_m,
)
from uavterrain.ablation.kernels import (
    KernelError,
    aerial_blur_sigma_px,
    blur_patches,
    gaussian_kernel_1d,
)

__all__ = [
    "SCORE_COLUMNS",
    "AblationConfig",
    "AblationError",
    "FoldContext",
    "GroundCameraModel",
    "KernelError",
    "ViewRows",
    "aerial_blur_sigma_px",
    "blur_patches",
    "checkpoint_path",
    "distance_bins",
    "fine_tune",
    "fold_contexts",
    "gaussian_kernel_1d",
    "monotonicity",
    "read_ground_camera",
    "rmse_by",
    "run_blur",
    "run_distance",
    "sample_views",
    "table_folds",
    "useful_range_m",
]
