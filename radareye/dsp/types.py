"""Data types shared by the dsp layer, the measurement stages and the trackers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class AoaTofGrid:
    """The AoA-ToF grid a spectrum is computed on.

    Attributes:
        angles_rad: float64 [n_angle], angle from the radar's boresight in the array plane (0 = broadside,
            positive towards the +x end of the array, RX3). The paper's theta, measured from the array axis,
            is pi/2 - angle: cos(theta) = sin(angle).
        ranges_m: float64 [n_range], one-way range; the paper's ToF is tau = 2 * range / c.
    """

    angles_rad: np.ndarray
    ranges_m: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(n_angle, n_range)."""
        return (int(self.angles_rad.shape[0]), int(self.ranges_m.shape[0]))

    @property
    def range_step_m(self) -> float:
        return float(self.ranges_m[1] - self.ranges_m[0]) if self.ranges_m.shape[0] > 1 else math.nan


class _LazyArray:
    """Data descriptor of a dataclass field that may be given as a zero-argument callable: the callable is
    called on first read and its array kept (a frozen dataclass's ``__init__`` sets fields through
    ``object.__setattr__``, which a data descriptor intercepts; reading the field from the class raises
    AttributeError, so the field has no default)."""

    def __set_name__(self, owner: type, name: str) -> None:
        self._slot = "_lazy_" + name

    def __get__(self, obj: object, owner: type | None = None) -> np.ndarray:
        if obj is None:
            raise AttributeError(self._slot)
        v = obj.__dict__[self._slot]
        if callable(v):
            v = v()
            obj.__dict__[self._slot] = v
        return v

    def __set__(self, obj: object, value: object) -> None:
        obj.__dict__[self._slot] = value


@dataclass(frozen=True, eq=False)
class Spectrum:
    """One frame's AoA-ToF spectrum and the data it came from.

    Attributes:
        power: float32 [n_angle, n_range], the paper's P(i, j) = |a_ij^H r| (magnitude, not squared). May be
            given as a zero-argument callable that returns it: it is then computed on first read (the
            beamformer does so; the model-based path reads ``r`` and seldom the spectrum).
        grid: the grid of ``power``.
        r: complex64 [rx, samples], the received vector the spectrum was formed from: chirps of the
            frame combined coherently, clutter suppression applied (ADC counts).
        frame_index: index of the frame.
        time_s: time of the frame [s].
        complete: False when the frame lost bytes in transport (zero-filled).
        r_raw: complex64 [rx, samples], the received vector before clutter suppression (None when no filter
            was applied: then it equals ``r``). Model-based refinements that carry their own clutter model
            (``refine="disc"``) fit this rather than the filtered ``r``.
    """

    power: np.ndarray = _LazyArray()  # type: ignore[assignment]
    grid: AoaTofGrid
    r: np.ndarray
    frame_index: int = 0
    time_s: float = 0.0
    complete: bool = True
    r_raw: np.ndarray | None = None


@dataclass(frozen=True)
class MountGeometry:
    """Where the radar sits relative to the target container.

    Attributes:
        radar_height_m: distance from the radar to the container's inner bottom, along the container axis.
        container_radius_m: inner radius of the container's opening.
        container_height_m: inner height from bottom to rim (None: unknown, the opening is taken to be at
            the radar).
        lateral_offset_m: horizontal distance of the radar from the container axis.
        tilt_rad: tilt of the radar's boresight from the vertical, in the array plane.
    """

    radar_height_m: float
    container_radius_m: float = 0.04
    container_height_m: float | None = None
    lateral_offset_m: float = 0.0
    tilt_rad: float = 0.0
