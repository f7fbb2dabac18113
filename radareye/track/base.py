"""The tracker interface and the name -> tracker registry.

A tracker turns a stream of AoA-ToF spectra (:class:`radareye.dsp.types.Spectrum`) into per-frame level
estimates (:class:`radareye.estimate.LevelEstimate`). Every tracker is built from the grid its spectra come
on and the mounting geometry (``Tracker(grid, geometry, **options)``) and provides:

- ``reset(initial)``: forget the past; ``initial`` (a :class:`LevelEstimate`, e.g. the static pre-pour level)
  is a reliable start where the tracker can use one, ``None`` lets the tracker find its own start;
- ``update(spectrum) -> LevelEstimate``: one frame; ``level_cm`` is NaN when no estimate can be made (an
  all-zero or non-finite spectrum), never a made-up number;
- ``path()``: the (angle index, range index) cells behind the estimates so far, int [T, 2] (-1 where a
  frame gave no estimate); for the physics tracker this is the current optimal path, which can revise the
  past.

The registry maps a name to ``"module:Class"`` plus default options, imported only when used, so adding a
tracker is one module and one :func:`register_tracker` line. The CLI (``--tracker``), the benchmarks and the
tests enumerate :data:`TRACKERS`.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from radareye.dsp import geometry as _geo
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate


def level_cm_from_range(range_m: float, geometry: MountGeometry) -> float:
    """Liquid level [cm] of the specular surface echo at one-way ``range_m`` [m]
    (:func:`radareye.dsp.geometry.level_cm_from_range`: ``radar_height_m - range_m``, whatever the tilt or
    lateral offset, because the surface is a horizontal mirror). NaN stays NaN."""
    return (geometry.radar_height_m - float(range_m)) * 100.0  # = _geo.level_cm_from_range, without array overhead


def range_m_from_level(level_cm: float, geometry: MountGeometry) -> float:
    """One-way range [m] of the surface echo for ``level_cm``; inverse of :func:`level_cm_from_range`."""
    return float(_geo.range_m_from_level(float(level_cm) / 100.0, geometry))


def opening_mask(grid: AoaTofGrid, geometry: MountGeometry, margin_m: float = 0.0) -> np.ndarray:
    """Cells of ``grid`` whose direction, at their range, lands inside the container's opening.

    Conventions of :mod:`radareye.dsp.geometry`: a ray at angle ``a`` from the boresight makes
    ``a + tilt_rad`` with the downward vertical, and the container axis lies ``lateral_offset_m`` from the
    radar along +x. At one-way range ``r`` the ray is ``r * sin(a + tilt_rad) - lateral_offset_m`` from
    the axis in the array plane. The radar's vertical meets the opening, so that distance grows
    monotonically with depth along the ray and a ray that reaches the surface inside the opening also passed
    the rim inside it. Cells with ``|r sin(a + tilt) - lateral_offset_m| <= container_radius_m + margin_m``
    are kept; at every range at least the cell closest to the axis is kept, so no range is masked out.

    Returns:
        bool [n_angle, n_range].
    """
    a = np.asarray(grid.angles_rad, dtype=np.float64)[:, None] + geometry.tilt_rad
    r = np.asarray(grid.ranges_m, dtype=np.float64)[None, :]
    x = np.abs(r * np.sin(a) - geometry.lateral_offset_m)
    mask = x <= geometry.container_radius_m + margin_m
    closest = np.argmin(x, axis=0)
    mask[closest, np.arange(mask.shape[1])] = True
    return mask


def container_range_mask(grid: AoaTofGrid, geometry: MountGeometry, margin_m: float = 0.01) -> np.ndarray:
    """Cells whose range a liquid surface inside the container can have: the specular surface echo's range is
    ``radar_height_m - level`` (:mod:`radareye.dsp.geometry`), so it lies between the bottom (level 0) and
    the rim (level = ``container_height_m``; the radar when the height is unknown), give or take
    ``margin_m`` for the refinement. Echoes beyond the bottom (the table around the container) or above the
    rim (gripper, source container, leakage) are never the surface. All cells are kept when no grid range
    qualifies.

    Returns:
        bool [n_angle, n_range] (constant along angle).
    """
    r = np.asarray(grid.ranges_m, dtype=np.float64)
    far = geometry.radar_height_m + margin_m
    height = geometry.container_height_m
    near = (geometry.radar_height_m - height - margin_m) if height is not None else -np.inf
    keep = (r >= near) & (r <= far)
    if not keep.any():
        keep[:] = True
    return np.broadcast_to(keep[None, :], grid.shape).copy()


def spectrum_usable(power: np.ndarray) -> bool:
    """True when a spectrum can support an estimate: finite everywhere and not all zero."""
    return bool(np.isfinite(power).all() and power.max() > 0.0)


class Tracker(ABC):
    """Base class of every tracker.

    Args:
        grid: the AoA-ToF grid of the spectra this tracker will see (``ranges_m`` ascending).
        geometry: mounting geometry (range -> level).

    Subclasses take their own keyword options (documented in each class) and keep ``self.grid`` and
    ``self.geometry``. ``update`` must accept a spectrum on ``self.grid`` only; a different shape is a
    :class:`ValueError`.
    """

    #: registry name, set by :func:`make_tracker`.
    name: str = ""

    def __init__(self, grid: AoaTofGrid, geometry: MountGeometry) -> None:
        ranges = np.asarray(grid.ranges_m)
        if ranges.ndim != 1 or ranges.shape[0] < 1 or np.asarray(grid.angles_rad).shape[0] < 1:
            raise ValueError(f"tracker grid must have at least one angle and one range, got {grid.shape}")
        if ranges.shape[0] > 1 and not np.all(np.diff(ranges) > 0):
            raise ValueError("tracker grid ranges_m must be strictly ascending")
        self.grid = grid
        self.geometry = geometry
        self._bins: list[tuple[int, int]] = []

    # ---- the interface --------------------------------------------------------------------------------
    @abstractmethod
    def reset(self, initial: LevelEstimate | None = None) -> None:
        """Forget every past frame; start from ``initial`` where the tracker can use it."""

    @abstractmethod
    def update(self, spectrum: Spectrum) -> LevelEstimate:
        """Consume one frame's spectrum and return the level estimate at that frame."""

    def path(self) -> np.ndarray:
        """int64 [T, 2]: (angle index, range index) of the estimate of each update so far, (-1, -1) where
        none. Trackers whose past estimates can be revised (physics) override this."""
        return np.asarray(self._bins, dtype=np.int64).reshape(-1, 2)

    def set_waveform(self, freqs_hz: np.ndarray, spacing_m: float) -> None:
        """Tell the tracker the waveform its spectra come from: sampled RF frequencies float [K] [Hz]
        (``cfg.freqs_hz``) and the RX element spacing [m]. Needed by the refinements on ``spectrum.r``
        (``refine="zoom" | "ml" | "phase"``); the pipeline calls it. Trackers without such needs ignore it."""
        refiner = getattr(self, "refiner", None)
        if refiner is not None:
            refiner.set_waveform(freqs_hz, spacing_m)

    # ---- helpers shared by the trackers ---------------------------------------------------------------
    def _check(self, spectrum: Spectrum) -> np.ndarray:
        power = np.asarray(spectrum.power)
        if power.shape != self.grid.shape:
            raise ValueError(f"spectrum of shape {power.shape} given to a tracker built for grid {self.grid.shape}")
        return power

    def _estimate(self, angle_idx: int, range_idx: int, range_m: float, confidence: float) -> LevelEstimate:
        return LevelEstimate(
            level_cm=level_cm_from_range(range_m, self.geometry),
            bin=(int(angle_idx), int(range_idx)),
            confidence=float(min(max(confidence, 0.0), 1.0)),
            range_m=float(range_m),
        )

    def _initial_cell(self, initial: LevelEstimate | None) -> tuple[int, int] | None:
        """The grid cell of a starting estimate: its ``bin`` when valid, else the range cell nearest its
        level at the angle cell nearest the echo direction ``-tilt_rad``; ``None`` without a usable one."""
        if initial is None:
            return None
        n_a, n_r = self.grid.shape
        i, j = initial.bin
        if 0 <= i < n_a and 0 <= j < n_r:
            return int(i), int(j)
        if not initial.valid:
            return None
        r = range_m_from_level(initial.level_cm, self.geometry)
        j = int(np.argmin(np.abs(np.asarray(self.grid.ranges_m) - r)))
        i = int(np.argmin(np.abs(np.asarray(self.grid.angles_rad) - _geo.surface_angle_rad(self.geometry))))
        return i, j


# ---------------------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackerSpec:
    """A registered tracker: name, ``module:Class`` target, default options and a one-line description."""

    name: str
    target: str
    help: str
    options: dict[str, Any] = field(default_factory=dict)


TRACKERS: dict[str, TrackerSpec] = {}


def register_tracker(name: str, target: str, help: str, **options: Any) -> None:
    """Register a tracker class by import path (``"package.module:Class"``) with default ``options``."""
    TRACKERS[name] = TrackerSpec(name, target, help, dict(options))


def tracker_names() -> list[str]:
    """Registered tracker names, in registration order."""
    return list(TRACKERS)


def load_tracker_class(name: str) -> type[Tracker]:
    """Import and return the class registered as ``name``; unknown names raise ``KeyError``."""
    try:
        spec = TRACKERS[name]
    except KeyError:
        raise KeyError(f"unknown tracker {name!r}; known: {', '.join(TRACKERS)}") from None
    module, _, cls = spec.target.partition(":")
    return getattr(importlib.import_module(module), cls)


def make_tracker(name: str, grid: AoaTofGrid, geometry: MountGeometry, **options: Any) -> Tracker:
    """Build the tracker registered as ``name`` on ``grid``; ``options`` override the registered defaults."""
    cls = load_tracker_class(name)
    tracker = cls(grid, geometry, **{**TRACKERS[name].options, **options})
    tracker.name = name
    return tracker


register_tracker(
    "physics",
    "radareye.track.physics:PhysicsTracker",
    "min-cost AoA-ToF path with physics priors",
    monotone="auto",
)
register_tracker(
    "physics-paper",
    "radareye.track.physics:PhysicsTracker",
    "the paper's min-cost path only (no rate bound, opening window or sub-bin refinement)",
    max_flow_ml_per_s=None,
    monotone=False,
    opening_window=False,
    inside_container=False,
    refine=None,
    level_filter=False,
    edge_tails=False,
)
register_tracker(
    "physics-disc",
    "radareye.track.physics:PhysicsTracker",
    "physics, the surface refined as a finite mirror (specular point + edge ring fitted): static accuracy, ~2-4 ms",
    refine="disc",
)
register_tracker("peak", "radareye.track.peak:PeakTracker", "argmax of each spectrum (paper's peak detection)")
register_tracker("smooth", "radareye.track.smooth:SmoothTracker", "average of the top-5 peaks over 5 frames")
register_tracker("kalman", "radareye.track.kalman:KalmanTracker", "constant-velocity Kalman filter on the peak")
register_tracker(
    "learned", "radareye.track.learned:LearnedTracker", "compact CNN over spectrum histories (needs a trained model)"
)

__all__ = [
    "TRACKERS",
    "Tracker",
    "TrackerSpec",
    "level_cm_from_range",
    "load_tracker_class",
    "make_tracker",
    "opening_mask",
    "container_range_mask",
    "range_m_from_level",
    "register_tracker",
    "spectrum_usable",
    "tracker_names",
]
