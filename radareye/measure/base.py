"""Per-frame surface measurement: the stage between beamforming and tracking, and its registry.

A measurement stage turns one frame (a :class:`radareye.dsp.types.Spectrum`, whose ``r`` holds the chirp-
combined received vector [rx, samples]) into a short list of resolved echoes, :class:`Candidate`, each with
a sub-millimetre range, an angle and a complex amplitude. Trackers then apply continuity and physics priors
to resolved echoes instead of to a smeared spectrum.

Interface (every stage):

- ``Stage(cfg, grid=None, geometry=None, **options)``: the waveform, the grid the spectra come on and the
  mounting geometry (either of the last two sets the range window the stage searches);
- ``learn_static(spectra, surface_range_m=None) -> StaticModel | None``: the static clutter (rim, table,
  bottom, leakage) from pre-pour frames; the echo nearest ``surface_range_m`` (the pre-pour surface) is left
  out of it. Stages without a clutter model return None;
- ``measure(spectrum, prior_range_m=None) -> list[Candidate]``: the echoes of one frame, strongest first,
  ``label`` "clutter" for those explained by the static model; ``prior_range_m`` (the tracked surface's
  range, e.g. the previous estimate) lets a stage search or refine near it;
- ``reset()``: forget per-stream state (learned clutter, previous phases).

:func:`surface_candidate` and :func:`surface_range_m` are the adapter for trackers: the refined range of
the echo nearest a prior; :func:`candidates_to_arrays` gives the (range, angle, amplitude) arrays that
``PhysicsTracker.update_candidates`` consumes.

Registry: :data:`STAGES` maps a name to ``"module:Class"`` plus default options, imported when used
(:func:`register_stage`, :func:`make_stage`, :func:`stage_names`), like the trackers'.
"""

from __future__ import annotations

import importlib
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from radareye.config import RadarConfig
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.errors import RadarEyeError

#: Labels a candidate can carry.
LABELS = ("echo", "clutter", "surface")


class MeasureError(RadarEyeError):
    """Bad input to a measurement stage (wrong shapes, no range window, unknown option)."""


@dataclass(frozen=True, slots=True)
class Candidate:
    """One resolved echo of one frame.

    Attributes:
        range_m: one-way range [m] from the array's reference element (RX index 0, the convention of
            :mod:`radareye.dsp.beamform`), after the stage's refinement.
        angle_rad: angle from boresight [rad] (positive towards RX3), NaN when the stage does not estimate it.
        amplitude: complex amplitude of the echo in ``Spectrum.r`` at sample 0 of the reference element,
            ADC counts per sample (so ``abs(amplitude)`` is comparable across stages of the model family;
            peak-based stages give the normalized correlation ``a^H r / (M K)`` at the peak, same units).
        score: echo power relative to the frame's noise power per sample (linear, |A|^2 / sigma^2); NaN when
            the stage has no noise estimate. Larger is more trustworthy.
        label: "echo" (unexplained), "clutter" (explained by the learned static model) or "surface" (chosen
            by :func:`surface_candidate`).
        range_std_m: the stage's estimate of its range error's standard deviation [m], NaN when unknown.
    """

    range_m: float
    angle_rad: float = math.nan
    amplitude: complex = 0j
    score: float = math.nan
    label: str = "echo"
    range_std_m: float = math.nan

    @property
    def magnitude(self) -> float:
        return abs(self.amplitude)


@dataclass(frozen=True, eq=False)
class StaticModel:
    """Static echoes learned from pre-pour frames (the surface echo excluded).

    Attributes:
        ranges_m: float64 [Q], one-way ranges of the static echoes [m].
        angles_rad: float64 [Q], their angles from boresight [rad] (NaN when unknown).
        amplitudes: complex128 [Q, rx], their mean complex amplitude on each RX (ADC counts per sample).
        amplitude_std: float64 [Q], standard deviation of the amplitude over the learning frames (counts).
        noise_var: noise power per sample of one frame's r (counts^2), estimated from the learning frames.
        n_frames: number of frames learned from.
        surface_range_m: the pre-pour surface range that was excluded (NaN when none was given or no echo
            was found near it).
        n_incomplete: frames given but not learned from because they lost bytes in transport.
    """

    ranges_m: np.ndarray
    angles_rad: np.ndarray
    amplitudes: np.ndarray
    amplitude_std: np.ndarray
    noise_var: float
    n_frames: int
    surface_range_m: float = math.nan
    n_incomplete: int = 0

    @property
    def size(self) -> int:
        return int(np.asarray(self.ranges_m).shape[0])


def default_range_window_m(
    grid: AoaTofGrid | None, geometry: MountGeometry | None, margin_m: float = 0.02
) -> tuple[float, float]:
    """The range window [m] a stage searches: the grid's range span when a grid is given, else the
    container's window from the geometry (:func:`radareye.dsp.geometry.container_range_window_m`)."""
    if grid is not None:
        r = np.asarray(grid.ranges_m, dtype=np.float64)
        if r.ndim != 1 or r.shape[0] < 1:
            raise MeasureError(f"grid.ranges_m must be a non-empty 1-D array, got shape {r.shape}")
        return (float(r.min()), float(r.max()))
    if geometry is not None:
        from radareye.dsp.geometry import container_range_window_m

        return container_range_window_m(geometry, margin_m)
    raise MeasureError("a measurement stage needs a grid, a geometry or an explicit range_window_m")


def check_r(cfg: RadarConfig, spectrum: Spectrum) -> np.ndarray:
    """The spectrum's received vector as complex [rx, samples], checked against the config."""
    r = np.asarray(spectrum.r)
    if r.shape != (cfg.num_rx, cfg.num_samples):
        raise MeasureError(
            f"Spectrum.r of frame {spectrum.frame_index} has shape {r.shape}; the config ({cfg.source}) "
            f"needs [{cfg.num_rx}, {cfg.num_samples}]"
        )
    return r


class MeasureStage(ABC):
    """Base class of every measurement stage (see the module docstring for the interface).

    Args:
        cfg: the waveform.
        grid: the AoA-ToF grid of the spectra (sets the range window when given).
        geometry: mounting geometry (sets the range window when no grid is given).
        range_window_m: explicit (start, stop) one-way range window [m], overriding both.
    """

    #: registry name, set by :func:`make_stage`.
    name: str = ""

    def __init__(
        self,
        cfg: RadarConfig,
        grid: AoaTofGrid | None = None,
        geometry: MountGeometry | None = None,
        range_window_m: tuple[float, float] | None = None,
    ) -> None:
        self.cfg = cfg
        self.grid = grid
        self.geometry = geometry
        win = range_window_m if range_window_m is not None else default_range_window_m(grid, geometry)
        lo, hi = float(win[0]), float(win[1])
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
            raise MeasureError(f"range window must satisfy 0 <= start < stop, got {win}")
        if hi > cfg.max_range_m:
            raise MeasureError(
                f"{cfg.source}: range window up to {hi:.3f} m exceeds the waveform's max range {cfg.max_range_m:.3f} m"
            )
        self.range_window = (lo, hi)

    @abstractmethod
    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        """The resolved echoes of one frame, strongest first (see the module docstring)."""

    def learn_static(self, spectra: Sequence[Spectrum], surface_range_m: float | None = None) -> StaticModel | None:
        """Learn static clutter from pre-pour frames; stages without a clutter model return None."""
        return None

    def reset(self) -> None:  # noqa: B027 - optional hook, most stages keep no state
        """Forget per-stream state."""


def surface_candidate(
    candidates: Sequence[Candidate], prior_range_m: float | None = None, max_distance_m: float | None = None
) -> Candidate | None:
    """The echo taken as the liquid surface: among the non-clutter candidates, the one nearest
    ``prior_range_m`` (within ``max_distance_m`` when given), else the strongest; None when none is left.
    The returned candidate carries ``label="surface"``."""
    pool = [c for c in candidates if c.label != "clutter" and math.isfinite(c.range_m)]
    if not pool:
        return None
    if prior_range_m is None or not math.isfinite(prior_range_m):
        best = max(pool, key=lambda c: abs(c.amplitude))
    else:
        best = min(pool, key=lambda c: abs(c.range_m - prior_range_m))
        if max_distance_m is not None and abs(best.range_m - prior_range_m) > max_distance_m:
            return None
    return Candidate(best.range_m, best.angle_rad, best.amplitude, best.score, "surface", best.range_std_m)


def surface_range_m(
    stage: MeasureStage, spectrum: Spectrum, prior_range_m: float | None = None, max_distance_m: float | None = None
) -> float:
    """Adapter for trackers: the refined range [m] of the echo nearest ``prior_range_m`` in this frame
    (NaN when there is none within ``max_distance_m``)."""
    c = surface_candidate(stage.measure(spectrum, prior_range_m), prior_range_m, max_distance_m)
    return math.nan if c is None else c.range_m


def candidates_to_arrays(
    candidates: Sequence[Candidate], include_clutter: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidates -> (ranges_m, angles_rad, amplitudes) float64 [C] arrays, the input of
    :meth:`radareye.track.physics.PhysicsTracker.update_candidates` (amplitude = ``abs(amplitude)``, linear;
    a NaN angle becomes 0, boresight). Clutter-labelled candidates are left out unless ``include_clutter``."""
    keep = [c for c in candidates if include_clutter or c.label != "clutter"]
    ranges = np.array([c.range_m for c in keep], dtype=np.float64)
    angles = np.array([0.0 if math.isnan(c.angle_rad) else c.angle_rad for c in keep], dtype=np.float64)
    amps = np.array([abs(c.amplitude) for c in keep], dtype=np.float64)
    return ranges, angles, amps


# ---------------------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StageSpec:
    """A registered stage: name, ``module:Class`` target, one-line description, default options."""

    name: str
    target: str
    help: str
    options: dict[str, Any] = field(default_factory=dict)


STAGES: dict[str, StageSpec] = {}


def register_stage(name: str, target: str, help: str, **options: Any) -> None:
    """Register a stage class by import path (``"package.module:Class"``) with default ``options``."""
    STAGES[name] = StageSpec(name, target, help, dict(options))


def stage_names() -> list[str]:
    """Registered stage names, in registration order."""
    return list(STAGES)


def load_stage_class(name: str) -> type[MeasureStage]:
    """Import and return the class registered as ``name``; unknown names raise ``KeyError``."""
    try:
        spec = STAGES[name]
    except KeyError:
        raise KeyError(f"unknown measurement stage {name!r}; known: {', '.join(STAGES)}") from None
    module, _, cls = spec.target.partition(":")
    return getattr(importlib.import_module(module), cls)


def make_stage(
    name: str,
    cfg: RadarConfig,
    grid: AoaTofGrid | None = None,
    geometry: MountGeometry | None = None,
    **options: Any,
) -> MeasureStage:
    """Build the stage registered as ``name``; ``options`` override the registered defaults."""
    cls = load_stage_class(name)
    stage = cls(cfg, grid, geometry, **{**STAGES[name].options, **options})
    stage.name = name
    return stage


register_stage("peak", "radareye.measure.peak:PeakStage", "argmax of the spectrum + parabolic interpolation")
register_stage("zoom", "radareye.measure.peak:ZoomStage", "argmax + zoom DFT around the peak")
register_stage(
    "ml", "radareye.measure.peak:ZoomStage", "argmax + zoom DFT + Newton: single-echo maximum likelihood", method="ml"
)
register_stage("phase", "radareye.measure.peak:PhaseStage", "zoom DFT + inter-frame phase refinement")
register_stage(
    "disc",
    "radareye.measure.disc:DiscStage",
    "argmax + ML start + the finite-mirror pair (specular point + PO edge ring) fitted with free amplitudes",
)
register_stage(
    "esprit",
    "radareye.measure.esprit:EspritStage",
    "ESPRIT on the band-limited samples + least squares with the learned static clutter in the model",
    n_iter=2,
)
register_stage(
    "esprit-free",
    "radareye.measure.esprit:EspritStage",
    "ESPRIT + least squares, no clutter model (every echo free)",
    use_static=False,
    n_iter=3,
)
