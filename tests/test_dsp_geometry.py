"""Range <-> level geometry, checked against hand-computed triangles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.dsp.geometry import (
    container_range_window_m,
    level_cm_from_range,
    level_estimate,
    level_m_from_range,
    opening_angle_window_rad,
    range_m_from_level,
    surface_angle_rad,
)
from radareye.dsp.types import MountGeometry
from radareye.errors import RadarEyeError


def test_on_axis_level_is_height_minus_range():
    g = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10)
    assert level_m_from_range(0.25, g) == pytest.approx(0.05)
    assert level_cm_from_range(0.2626, g) == pytest.approx(3.74)
    assert range_m_from_level(0.074, g) == pytest.approx(0.226)
    np.testing.assert_allclose(level_m_from_range(np.array([0.3, 0.2]), g), [0.0, 0.1])


def test_tilt_and_angle():
    tilt = math.radians(10)
    g = MountGeometry(radar_height_m=0.30, tilt_rad=tilt, lateral_offset_m=0.01)
    # The specular path stays vertical: it arrives at -tilt and level = H - R whatever the tilt/offset.
    assert surface_angle_rad(g) == pytest.approx(-tilt)
    assert level_m_from_range(0.25, g) == pytest.approx(0.05)
    assert level_m_from_range(0.25, g, angle_rad=-tilt) == pytest.approx(0.05)
    # A point seen 20 deg off boresight is 30 deg off vertical: depth R cos(30 deg).
    assert level_m_from_range(0.2, g, angle_rad=math.radians(20)) == pytest.approx(0.30 - 0.2 * math.sqrt(3) / 2)


def test_windows_by_hand():
    g = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10, lateral_offset_m=0.06)
    lo, hi = container_range_window_m(g, margin_m=0.01)
    assert lo == pytest.approx(math.hypot(0.20, 0.02) - 0.01)  # nearest rim point is 2 cm aside
    assert hi == pytest.approx(math.hypot(0.30, 0.10) + 0.01)
    a0, a1 = opening_angle_window_rad(g)
    assert a0 == pytest.approx(math.atan2(0.02, 0.20)) and a1 == pytest.approx(math.atan2(0.10, 0.20))


def test_bad_geometry_is_reported():
    with pytest.raises(RadarEyeError, match="radar_height_m"):
        container_range_window_m(MountGeometry(radar_height_m=-1.0))
    with pytest.raises(RadarEyeError, match="container_height_m"):
        opening_angle_window_rad(MountGeometry(radar_height_m=0.2, container_height_m=0.3))


def test_level_estimate_carries_bin_and_confidence():
    g = MountGeometry(radar_height_m=0.30)
    est = level_estimate(0.2626, g, bin=(3, 17), confidence=0.8)
    assert est.level_cm == pytest.approx(3.74) and est.bin == (3, 17) and est.confidence == 0.8
    assert est.range_m == pytest.approx(0.2626) and est.valid
    assert not level_estimate(math.nan, g, bin=(1, 2)).valid
