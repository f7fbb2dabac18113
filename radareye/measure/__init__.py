"""Per-frame surface measurement stages (between beamforming and tracking): see :mod:`radareye.measure.base`."""

from radareye.measure.base import (
    STAGES,
    Candidate,
    MeasureError,
    MeasureStage,
    StaticModel,
    candidates_to_arrays,
    make_stage,
    register_stage,
    stage_names,
    surface_candidate,
    surface_range_m,
)
from radareye.measure.driver import MeasuredTracker

__all__ = [
    "STAGES",
    "Candidate",
    "MeasureError",
    "MeasureStage",
    "MeasuredTracker",
    "StaticModel",
    "candidates_to_arrays",
    "make_stage",
    "register_stage",
    "stage_names",
    "surface_candidate",
    "surface_range_m",
]
