"""Everything that compares the pipeline's outputs with the simulator's truth (the ``sim_check``
stage). The one package besides the tests that reads ``data/sim_truth``; it says "not applicable"
when the recordings are not the simulator's.
"""

from uavterrain.simcheck.checks import (
    NOT_APPLICABLE,
    Check,
    appearance_rows,
    check_attitude,
    check_calibration,
    check_sync,
    findings,
    learned_against_oracle,
    raise_on_failure,
    recordings_are_simulated,
    run_checks,
    write_results,
)
from uavterrain.simcheck.control import (
    CONTROL_COLUMNS,
    ControlError,
    control_comparison,
    control_verdict,
)
from uavterrain.simcheck.errors import (
    SimCheckError,
)
from uavterrain.simcheck.oracle import (
    OBJECT_KINDS,
    RIDGE_ALPHAS,
    WHEEL_CONTACT_M,
    OracleError,
    RidgeModel,
    assign_block_folds,
    compute_oracle_floor,
    cross_validated_rmse,
    extract_patch_features,
    fit_ridge,
    read_patch_features,
)
from uavterrain.simcheck.patch_geometry import (
    DISTANCE_BINS_M,
    STEP_M,
    cast_to_ground,
    patch_geometry_report,
    recorded_scale,
    session_patch_errors,
)
from uavterrain.simcheck.places import (
    PlacesError,
    cross_run_pairs,
    lag_autocorrelation,
    lag_pairs,
    place_agreement,
    places_summary,
)
from uavterrain.simcheck.relief import (
    RELIEF_FEATURE,
    UGV_BINS_M,
    VIEWS_PER_POI,
    explained_share,
    relief_visibility,
)
from uavterrain.simcheck.visibility import (
    VisibilityError,
    rock_top_visibility,
    sessions_rock_visibility,
)

__all__ = [
    "CONTROL_COLUMNS",
    "Check",
    "ControlError",
    "DISTANCE_BINS_M",
    "NOT_APPLICABLE",
    "OBJECT_KINDS",
    "OracleError",
    "PlacesError",
    "RELIEF_FEATURE",
    "RIDGE_ALPHAS",
    "RidgeModel",
    "STEP_M",
    "SimCheckError",
    "UGV_BINS_M",
    "VIEWS_PER_POI",
    "VisibilityError",
    "WHEEL_CONTACT_M",
    "appearance_rows",
    "assign_block_folds",
    "cast_to_ground",
    "check_attitude",
    "check_calibration",
    "check_sync",
    "control_comparison",
    "control_verdict",
    "compute_oracle_floor",
    "cross_run_pairs",
    "cross_validated_rmse",
    "explained_share",
    "extract_patch_features",
    "findings",
    "fit_ridge",
    "lag_autocorrelation",
    "lag_pairs",
    "learned_against_oracle",
    "patch_geometry_report",
    "place_agreement",
    "places_summary",
    "raise_on_failure",
    "read_patch_features",
    "recorded_scale",
    "recordings_are_simulated",
    "relief_visibility",
    "rock_top_visibility",
    "run_checks",
    "session_patch_errors",
    "sessions_rock_visibility",
    "write_results",
]
