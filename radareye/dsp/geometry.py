"""Range <-> level geometry of a radar mounted above the target container.

Conventions (all lengths in metres, angles in radians):

- The radar looks down. ``MountGeometry.radar_height_m`` (H) is the vertical distance from the radar to the
  container's inner bottom, so a point at vertical depth D below the radar is at level ``H - D`` above the
  bottom.
- An echo direction is given by its angle from the radar's boresight in the array plane (``AoaTofGrid``'s
  ``angle``, positive towards the +x end of the array). The boresight is tilted by ``tilt_rad`` from the
  downward vertical in the same sense, so a direction at ``angle`` from boresight makes ``angle + tilt_rad``
  with the vertical: its vertical depth at one-way range R is ``R * cos(angle + tilt_rad)``.
- The liquid surface is a horizontal mirror: its echo (the specular path) runs straight down and back
  whatever the tilt or lateral offset, i.e. range = H - level, seen at ``angle = -tilt_rad``. This holds
  while the radar's vertical meets the opening (``|lateral_offset_m| < container_radius_m``).
- ``lateral_offset_m`` is signed here: the container axis lies ``lateral_offset_m`` from the radar along
  the array's +x direction (towards positive angles for zero tilt); it only moves the angle window.
"""

from __future__ import annotations

import math

import numpy as np

from radareye.dsp.types import MountGeometry
from radareye.estimate import LevelEstimate

#: Default extent of the TX->RX leakage / LOS region excluded from the grid [m, one-way range]: the on-chip
#: leakage and antenna coupling of the IWR6843 sit within a few centimetres.
LEAKAGE_RANGE_M: float = 0.06

#: One-way range of the TX->RX leakage echo itself [m] (a few centimetres on the IWR6843 ISK).
LEAKAGE_ECHO_RANGE_M: float = 0.03


def leakage_exclusion_m(range_resolution_m: float, radar_height_m: float | None = None) -> float:
    """Nearest range [m] the default grid may start at for a waveform with ``range_resolution_m``.

    The leakage echo at :data:`LEAKAGE_ECHO_RANGE_M` is a sinc in range whose main lobe spans one range bin
    either side: the grid starts two bins beyond it (never nearer than :data:`LEAKAGE_RANGE_M`), so a
    strong leakage cannot sit on the grid's first cells. When that would leave less than a quarter of
    ``radar_height_m``, the fixed :data:`LEAKAGE_RANGE_M` is used (a very short mount).
    """
    leak = max(LEAKAGE_RANGE_M, LEAKAGE_ECHO_RANGE_M + 2.0 * float(range_resolution_m))
    if radar_height_m is not None and leak > 0.75 * float(radar_height_m):
        return LEAKAGE_RANGE_M
    return leak


#: Widest angle from boresight the default grid ever covers [rad] (the antenna's useful field of view).
MAX_ANGLE_RAD: float = math.radians(60.0)


def level_m_from_range(
    range_m: float | np.ndarray, geometry: MountGeometry, angle_rad: float | np.ndarray | None = None
) -> float | np.ndarray:
    """Level above the inner bottom [m] of an echo at one-way ``range_m`` [m].

    ``angle_rad`` None: the echo is the surface's specular (vertical) path, level = H - range. Given: the
    echo is a point at that angle from boresight, level = H - range * cos(angle + tilt). Arrays broadcast.
    """
    r = np.asarray(range_m, dtype=np.float64)
    if angle_rad is None:
        depth = r
    else:
        depth = r * np.cos(np.asarray(angle_rad, dtype=np.float64) + geometry.tilt_rad)
    out = geometry.radar_height_m - depth
    return float(out) if np.ndim(out) == 0 else out


def level_cm_from_range(
    range_m: float | np.ndarray, geometry: MountGeometry, angle_rad: float | np.ndarray | None = None
) -> float | np.ndarray:
    """:func:`level_m_from_range` in centimetres (what ``LevelEstimate.level_cm`` carries)."""
    out = np.asarray(level_m_from_range(range_m, geometry, angle_rad)) * 100.0
    return float(out) if np.ndim(out) == 0 else out


def range_m_from_level(level_m: float | np.ndarray, geometry: MountGeometry) -> float | np.ndarray:
    """One-way range [m] of the specular surface echo for a liquid ``level_m`` [m] above the bottom."""
    out = geometry.radar_height_m - np.asarray(level_m, dtype=np.float64)
    return float(out) if np.ndim(out) == 0 else out


def level_estimate(
    range_m: float,
    geometry: MountGeometry,
    bin: tuple[int, int] = (-1, -1),
    confidence: float = 0.0,
    angle_rad: float | None = None,
) -> LevelEstimate:
    """A :class:`LevelEstimate` for a surface echo at one-way ``range_m`` [m] found at spectrum cell ``bin``
    (angle index, range index) with ``confidence`` (0..1); NaN range gives ``LevelEstimate.none()``-like
    output that still carries the bin and confidence."""
    if not math.isfinite(range_m):
        return LevelEstimate(math.nan, bin=bin, confidence=float(confidence))
    level_cm = float(level_cm_from_range(float(range_m), geometry, angle_rad))
    return LevelEstimate(level_cm, bin=(int(bin[0]), int(bin[1])), confidence=float(confidence), range_m=float(range_m))


def surface_angle_rad(geometry: MountGeometry) -> float:
    """Angle from boresight [rad] at which the specular surface echo arrives: ``-tilt_rad``."""
    return -float(geometry.tilt_rad)


def rim_depth_m(geometry: MountGeometry, leakage_range_m: float = LEAKAGE_RANGE_M) -> float:
    """Vertical depth of the rim below the radar [m]; when the container height is unknown, the opening is
    taken to be at the radar and the depth is the leakage limit (nothing nearer can be measured)."""
    if geometry.container_height_m is None:
        return float(leakage_range_m)
    return max(float(geometry.radar_height_m - geometry.container_height_m), float(leakage_range_m))


def _check(geometry: MountGeometry) -> None:
    from radareye.errors import RadarEyeError

    if not (math.isfinite(geometry.radar_height_m) and geometry.radar_height_m > 0):
        raise RadarEyeError(f"MountGeometry.radar_height_m must be > 0, got {geometry.radar_height_m!r}")
    if not (geometry.container_radius_m > 0):
        raise RadarEyeError(f"MountGeometry.container_radius_m must be > 0, got {geometry.container_radius_m!r}")
    h = geometry.container_height_m
    if h is not None and not (0 < h <= geometry.radar_height_m):
        raise RadarEyeError(
            f"MountGeometry.container_height_m must be in (0, radar_height_m={geometry.radar_height_m}], got {h!r}"
        )


def container_range_window_m(
    geometry: MountGeometry, margin_m: float = 0.0, leakage_range_m: float = LEAKAGE_RANGE_M
) -> tuple[float, float]:
    """One-way range window [m] that holds every echo from inside the container: from the nearest point of
    the rim (minus ``margin_m``) to the farthest corner of the bottom (plus ``margin_m``), never nearer than
    ``leakage_range_m`` (the TX->RX leakage / LOS region is excluded)."""
    _check(geometry)
    d_rim = rim_depth_m(geometry, leakage_range_m)
    a = geometry.container_radius_m
    x0 = geometry.lateral_offset_m
    # Horizontal distances of the opening's edges from the radar (in the array plane; the perpendicular
    # direction only adds range, so the in-plane extremes bound the window).
    x_near = 0.0 if abs(x0) <= a else abs(x0) - a
    x_far = abs(x0) + a
    r_min = math.hypot(d_rim, x_near)
    r_max = math.hypot(geometry.radar_height_m, x_far)
    return (max(r_min - margin_m, leakage_range_m), r_max + margin_m)


def opening_angle_window_rad(
    geometry: MountGeometry, leakage_range_m: float = LEAKAGE_RANGE_M, max_angle_rad: float = MAX_ANGLE_RAD
) -> tuple[float, float]:
    """Angles from boresight [rad] that the container's opening subtends at the rim's depth (the widest
    view into the container), clipped to +/- ``max_angle_rad``."""
    _check(geometry)
    d = rim_depth_m(geometry, leakage_range_m)
    a = geometry.container_radius_m
    x0 = geometry.lateral_offset_m
    lo = math.atan2(x0 - a, d) - geometry.tilt_rad
    hi = math.atan2(x0 + a, d) - geometry.tilt_rad
    return (max(lo, -max_angle_rad), min(hi, max_angle_rad))
