"""Static-clutter suppression on the received vector r [rx, samples] (before beamforming).

The trap (``docs/physics.md``): a background that already holds the liquid surface leaves a *ghost* at the
old level once the surface moves: r - r_bg = s_new - s_old. With a level that moves by less than a range bin
over the whole fill, that ghost is not even separable in range from the true echo. So every filter here
keeps the liquid surface out of its background:

- ``"none"`` (:class:`NoClutter`): r unchanged.
- ``"background"`` (:class:`BackgroundSubtraction`): r - r_bg with r_bg captured in the *empty* scene
  (empty target container, no source container, no liquid): it holds no surface, hence no pre-pour ghost.
  The empty container's bottom echo is fitted and removed from r_bg (given the geometry), otherwise it
  would turn into a negated bottom echo at level 0 once liquid covers the opaque bottom.
- ``"adaptive"`` (:class:`SurfaceExcludingBackground`): needs no background. A slow exponential average
  of r *minus the current surface echo*: each frame the strongest echo inside the container's range window
  (gated around the previous one) is fitted as a point reflector (per-antenna range and complex amplitude,
  the matched filter + ML refinement of :mod:`radareye.dsp.refine`) and removed before the average is
  updated. The background thus learns the rim, the table, the leakage, but never the surface, static or
  moving; a fit error left in it decays with the average's time constant.
- ``"first-frames"`` (:class:`FirstFramesSubtraction`): the naive mean of the first frames subtracted. It
  *does* leave the pre-pour ghost (kept as the reference the tests show the problem with).

All filters: ``update(r) -> r_clean`` (complex64 [rx, samples]), ``reset()``; built by name with
:func:`make_clutter`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S
from radareye.dsp.geometry import LEAKAGE_RANGE_M, container_range_window_m
from radareye.dsp.refine import refine_range_ml, refine_range_ml_rows
from radareye.dsp.types import MountGeometry
from radareye.errors import RadarEyeError


class ClutterFilter(ABC):
    """Base class: one received vector in, the clutter-suppressed one out."""

    name: str = ""

    @abstractmethod
    def update(self, r: np.ndarray) -> np.ndarray:
        """r: complex [rx, samples] of one frame -> complex64 [rx, samples]."""

    def reset(self) -> None:
        """Forget the state learnt from earlier frames (the captured background of
        :class:`BackgroundSubtraction` is kept). Stateless filters have nothing to forget."""
        return None


def _check_r(r: np.ndarray, shape: tuple[int, ...] | None, who: str) -> np.ndarray:
    r = np.asarray(r)
    if r.ndim != 2:
        raise RadarEyeError(f"{who}: r must be [rx, samples], got shape {r.shape}")
    if shape is not None and r.shape != shape:
        raise RadarEyeError(f"{who}: r has shape {r.shape}, the filter was set up for {shape}")
    return r.astype(np.complex64, copy=False)


def hann_weights(n: int) -> np.ndarray:
    """Hann weights over n samples (no zero end points), float64 [n]."""
    return 0.5 - 0.5 * np.cos(2.0 * np.pi * (np.arange(n) + 0.5) / n)


def fit_point_echo(
    x: np.ndarray, freqs_hz: np.ndarray, range0_m: float, bounds_m: tuple[float, float] | None = None
) -> tuple[float, np.ndarray]:
    """Fit one point reflector near ``range0_m`` to x [rx, samples] (Hann-weighted, so that the sidelobes
    of strong echoes elsewhere, e.g. the TX->RX leakage, barely bias it).

    The common range is the maximum of the weighted matched filter sum_m |X_m(R)|^2 (Newton from
    ``range0_m``, kept within ``bounds_m``); each antenna then gets its own range (the array term of an
    off-axis echo shifts it by up to 3 d sin(angle) / 2, a few mm) and a weighted least-squares complex
    amplitude. Returns (common range [m], model complex128 [rx, samples] = A_m exp(j 2 pi f_k 2 R_m / c)).
    """
    r_common, model, _ = _fit_point_echo(x, freqs_hz, range0_m, bounds_m)
    return r_common, model


def _fit_point_echo(
    x: np.ndarray, freqs_hz: np.ndarray, range0_m: float, bounds_m: tuple[float, float] | None
) -> tuple[float, np.ndarray, np.ndarray]:
    """:func:`fit_point_echo` plus the unit-modulus steering exp(j 2 pi f_k 2 R_m / c) [rx, samples]."""
    x = np.asarray(x, dtype=np.complex128)
    f = np.asarray(freqs_hz, dtype=np.float64)
    w = hann_weights(f.shape[0])
    xw = x * w[None, :]
    r_common = refine_range_ml(xw, f, range0_m)
    if bounds_m is not None and not bounds_m[0] <= r_common <= bounds_m[1]:
        r_common = float(range0_m)
    r_m = refine_range_ml_rows(xw, f, r_common, n_iter=2)
    r_m = np.where(np.abs(r_m - r_common) > 0.01, r_common, r_m)  # per antenna only the array term (mm)
    steer = np.exp(4j * np.pi * f[None, :] * r_m[:, None] / C_M_PER_S)
    amp = (np.conj(steer) * xw).sum(axis=1) / w.sum()
    model = amp[:, None] * steer
    return r_common, model, steer


class NoClutter(ClutterFilter):
    """No suppression: r passes unchanged."""

    name = "none"

    def update(self, r: np.ndarray) -> np.ndarray:
        return _check_r(r, None, "NoClutter")


class BackgroundSubtraction(ClutterFilter):
    """r - r_bg with an empty-scene background (empty target container, no source, no liquid).

    The empty container's bottom echo must not stay in r_bg: once liquid covers the (opaque) bottom it
    would leave its negated echo at level 0, right beside the lowest levels, and an empty container would
    look like no echo at all. Given ``freqs_hz`` and ``bottom_range_m`` (the radar's height above the
    inner bottom: the bottom's specular range), the strongest echo within ``bottom_gate_m`` of it is fitted
    as a point reflector (:func:`fit_point_echo`) and removed from r_bg first.

    Args:
        background: complex [rx, samples], the combined received vector of the empty scene (e.g. the mean
            of a few frames: :meth:`from_frames`).
        freqs_hz: float [samples], the sampled RF frequencies (needed with ``bottom_range_m``).
        bottom_range_m: one-way range of the container's bottom [m]; None keeps r_bg as captured.
        bottom_gate_m: search half-width around ``bottom_range_m`` [m].
    """

    name = "background"

    def __init__(
        self,
        background: np.ndarray,
        freqs_hz: np.ndarray | None = None,
        bottom_range_m: float | None = None,
        bottom_gate_m: float = 0.02,
    ) -> None:
        bg = np.asarray(background)
        if bg.ndim != 2:
            raise RadarEyeError(f"BackgroundSubtraction: background must be [rx, samples], got shape {bg.shape}")
        #: the empty-scene r as captured, complex64 [rx, samples].
        self.captured = bg.astype(np.complex64)
        #: the bottom echo removed from it (zeros when none), complex64 [rx, samples].
        self.bottom_model = np.zeros_like(self.captured)
        if bottom_range_m is not None:
            if freqs_hz is None or np.asarray(freqs_hz).shape[0] != bg.shape[1]:
                raise RadarEyeError("BackgroundSubtraction: bottom_range_m needs freqs_hz [samples] of the background")
            f = np.asarray(freqs_hz, dtype=np.float64)
            grid = np.linspace(bottom_range_m - bottom_gate_m, bottom_range_m + bottom_gate_m, 33)
            w = hann_weights(f.shape[0])
            e = np.exp(-4j * np.pi * f[:, None] * grid[None, :] / C_M_PER_S)
            prof = (np.abs((bg * w[None, :]) @ e) ** 2).sum(axis=0)
            r0 = float(grid[int(np.argmax(prof))])
            _, model = fit_point_echo(bg, f, r0, (grid[0], grid[-1]))
            self.bottom_model = model.astype(np.complex64)
        #: what is subtracted, complex64 [rx, samples].
        self.background = (self.captured - self.bottom_model).astype(np.complex64)

    @classmethod
    def from_frames(cls, rs: np.ndarray | list[np.ndarray], **kwargs: object) -> BackgroundSubtraction:
        """Background = mean of empty-scene received vectors ``rs`` [n, rx, samples]; ``kwargs`` as for
        the constructor."""
        arr = np.asarray(rs)
        if arr.ndim != 3 or arr.shape[0] == 0:
            raise RadarEyeError(f"BackgroundSubtraction.from_frames: need [n >= 1, rx, samples], got {arr.shape}")
        return cls(arr.mean(axis=0), **kwargs)  # type: ignore[arg-type]

    def update(self, r: np.ndarray) -> np.ndarray:
        return _check_r(r, self.background.shape, "BackgroundSubtraction") - self.background


class FirstFramesSubtraction(ClutterFilter):
    """Naive: subtract the mean of the first ``n_frames`` frames (output zeros while it is learnt).

    Leaves a ghost at the level the liquid had then: use it only as the counter-example."""

    name = "first-frames"

    def __init__(self, n_frames: int = 10) -> None:
        if n_frames < 1:
            raise RadarEyeError(f"FirstFramesSubtraction: n_frames must be >= 1, got {n_frames}")
        self.n_frames = int(n_frames)
        self.reset()

    def reset(self) -> None:
        self._sum: np.ndarray | None = None
        self._n = 0

    def update(self, r: np.ndarray) -> np.ndarray:
        r = _check_r(r, None if self._sum is None else self._sum.shape, "FirstFramesSubtraction")
        if self._n < self.n_frames:
            self._sum = r.astype(np.complex128) if self._sum is None else self._sum + r
            self._n += 1
        return (r - self._sum / self._n).astype(np.complex64)


class SurfaceExcludingBackground(ClutterFilter):
    """Background learnt without an empty scene, the surface echo kept out of it (see module docstring).

    Per frame: e = r - b; the surface is the strongest echo of the Hann-windowed matched-filter profile
    sum_m |E_m(R)|^2 inside ``search_window_m``: within ``gate_m`` of the last surface once one was found
    (the surface moves a few mm per frame at most, so a strong transient echo elsewhere, e.g. the gripper
    passing through the container's range window, cannot capture the fit); on acquisition (first frame)
    ranges within ``rim_guard_m`` of ``rim_range_m`` are left out, as the rim can outshine a low surface
    (a level within ``rim_guard_m`` of the rim at start-up is therefore not acquired; it is tracked once it
    gets there);
    each antenna's range is refined by ML and its complex amplitude fitted by least squares, giving the
    point-echo model s_hat[m, k] = A_m exp(j 2 pi f_k 2 R_m / c). Then b <- b + alpha (r - s_hat - b) and
    the output is r - b (which holds the surface, whether static or moving).

    Known limit: the split r = b + s_hat of a static scene is ambiguous, so a surface that entered b (the
    fit followed another echo for longer than ~1/alpha frames, e.g. a strong gripper crossing the surface's
    range) stays there until it moves. Removing b's component along the surface steering would prevent
    that but also strips the rim from b as the level nears it (within a range bin): tried, rejected.

    Args:
        freqs_hz: float [samples], the sampled RF frequencies (``cfg.freqs_hz``).
        search_window_m: one-way range window [m] where the surface can be (the container's).
        alpha: update gain of the background (time constant 1/alpha frames; 0.05 = 0.4 s at 50 Hz).
        gate_m: once a surface is found, search only within this distance of it [m] (default 8 mm: 0.4 m/s
            at 50 Hz).
        rim_range_m: range of the rim [m] (None: no rim exclusion at acquisition).
        rim_guard_m: half-width of the rim exclusion [m].
        n_interferer_passes: rounds of "fit the strongest other echo within ``interferer_span_m`` of the
            surface (when above ``interferer_ratio`` of the surface's power), refit the surface without it"
            (0: single-echo fit). The interferer is only modelled for the fit; it still enters the
            background like any other echo.
        reacquire_ratio, reacquire_frames: when another peak of the window is ``reacquire_ratio`` times
            stronger (power) than the tracked surface for ``reacquire_frames`` frames in a row, the
            surface is searched anew (acquisition) in the next frame.
        initial: optional starting background [rx, samples] (e.g. an empty-scene capture); zeros otherwise.
        n_search: points of the coarse search grid over the window.
    """

    name = "adaptive"

    def __init__(
        self,
        freqs_hz: np.ndarray,
        search_window_m: tuple[float, float],
        alpha: float = 0.05,
        gate_m: float = 0.008,
        initial: np.ndarray | None = None,
        n_search: int = 64,
        rim_range_m: float | None = None,
        rim_guard_m: float = 0.025,
        n_interferer_passes: int = 2,
        interferer_ratio: float = 0.1,
        interferer_span_m: float = 0.12,
        reacquire_ratio: float = 4.0,
        reacquire_frames: int = 3,
    ) -> None:
        if not 0.0 < alpha <= 1.0:
            raise RadarEyeError(f"SurfaceExcludingBackground: alpha must be in (0, 1], got {alpha}")
        r0, r1 = search_window_m
        if not r1 > r0 >= 0.0:
            raise RadarEyeError(f"SurfaceExcludingBackground: bad search window {search_window_m}")
        self.freqs_hz = np.asarray(freqs_hz, dtype=np.float64)
        self.search_window_m = (float(r0), float(r1))
        self.alpha = float(alpha)
        self.gate_m = float(gate_m)
        self.rim_range_m = None if rim_range_m is None else float(rim_range_m)
        self.rim_guard_m = float(rim_guard_m)
        self.n_interferer_passes = int(n_interferer_passes)
        self.interferer_ratio = float(interferer_ratio)
        self.interferer_span_m = float(interferer_span_m)
        self.reacquire_ratio = float(reacquire_ratio)
        self.reacquire_frames = int(reacquire_frames)
        self.initial = None if initial is None else np.asarray(initial, dtype=np.complex128)
        k = self.freqs_hz.shape[0]
        self._ranges = np.linspace(r0, r1, int(n_search))
        hann = hann_weights(k)
        self._w = hann
        self._e = (
            hann[:, None] * np.exp(-4j * np.pi * self.freqs_hz[:, None] * self._ranges[None, :] / C_M_PER_S)
        ).astype(np.complex64)
        self.reset()

    def reset(self) -> None:
        self._b: np.ndarray | None = None if self.initial is None else self.initial.copy()
        #: range [m] of the surface found in the last frame (NaN before the first).
        self.surface_range_m = math.nan
        #: the last surface model s_hat, complex128 [rx, samples] (None before the first frame).
        self.surface_model: np.ndarray | None = None
        #: how often the surface was searched anew after losing it.
        self.n_reacquired = 0
        self._n_weaker = 0
        self._steer: np.ndarray | None = None

    def _peak_power(self, model: np.ndarray, steer: np.ndarray) -> float:
        """Peak of the weighted profile sum_m |X_m|^2 of a fitted point echo: sum_m |A_m|^2 (sum w)^2."""
        amp = model[:, 0] / steer[:, 0]
        return float(np.sum(np.abs(amp) ** 2)) * float(self._w.sum()) ** 2

    def _fit_surface(self, e: np.ndarray) -> np.ndarray:
        e_prof = e.astype(np.complex64) @ self._e
        prof = (np.abs(e_prof) ** 2).sum(axis=0)
        rg = self._ranges
        step = float(rg[1] - rg[0]) if rg.shape[0] > 1 else self.gate_m
        # local maxima of the profile (end points count when not below their neighbour)
        peak = np.ones(rg.shape[0], dtype=bool)
        peak[1:] &= prof[1:] >= prof[:-1]
        peak[:-1] &= prof[:-1] >= prof[1:]
        prev = self.surface_range_m
        if math.isfinite(prev):
            # tracking: the strongest peak within the gate; none there: start from the last range
            cand = peak & (np.abs(rg - prev) <= self.gate_m)
            start = float(rg[int(np.argmax(np.where(cand, prof, -1.0)))]) if cand.any() else prev
            bounds = (prev - self.gate_m - step, prev + self.gate_m + step)
        else:
            # acquisition: the strongest peak in the window, the rim's left out
            cand = peak.copy()
            if self.rim_range_m is not None:
                cand &= np.abs(rg - self.rim_range_m) > self.rim_guard_m
            i = int(np.argmax(np.where(cand, prof, -1.0))) if cand.any() else int(np.argmax(prof))
            start = float(rg[i])
            bounds = (start - 1.5 * step, start + 1.5 * step)
        r_fit, model, steer = _fit_point_echo(e, self.freqs_hz, start, bounds)
        # A strong echo within a few bins (gripper, source container) pulls the single-echo fit: fit it too
        # and refit the surface without it (alternating, ``n_interferer_passes`` times).
        p_surf = self._peak_power(model, steer)
        for _ in range(self.n_interferer_passes):
            rest = e - model
            prof_r = (np.abs(e_prof - model.astype(np.complex64) @ self._e) ** 2).sum(axis=0)
            pk = np.ones(rg.shape[0], dtype=bool)
            pk[1:] &= prof_r[1:] >= prof_r[:-1]
            pk[:-1] &= prof_r[:-1] >= prof_r[1:]
            pk &= (np.abs(rg - r_fit) > 2.0 * step) & (np.abs(rg - r_fit) <= self.interferer_span_m)
            if not pk.any():
                break
            k = int(np.argmax(np.where(pk, prof_r, -1.0)))
            if prof_r[k] < self.interferer_ratio * p_surf:
                break
            g0 = float(rg[k])
            _, g_model = fit_point_echo(rest, self.freqs_hz, g0, (g0 - 1.5 * step, g0 + 1.5 * step))
            r_fit, model, steer = _fit_point_echo(e - g_model, self.freqs_hz, r_fit, bounds)
        self.surface_range_m = r_fit
        self._steer = steer
        # Re-acquisition: another peak in the window much stronger than the tracked one for a few frames
        # means the fit lost the surface (e.g. swapped to an echo crossing it): search anew next frame.
        pk_all = peak & (np.abs(rg - r_fit) > 2.0 * step)
        if self.rim_range_m is not None:
            pk_all &= np.abs(rg - self.rim_range_m) > self.rim_guard_m
        p_other = float(np.max(np.where(pk_all, prof, -1.0))) if pk_all.any() else -1.0
        p_here = self._peak_power(model, steer)
        self._n_weaker = self._n_weaker + 1 if p_other > self.reacquire_ratio * p_here else 0
        if self._n_weaker >= self.reacquire_frames:
            self.surface_range_m = math.nan
            self._n_weaker = 0
            self.n_reacquired += 1
        return model

    def update(self, r: np.ndarray) -> np.ndarray:
        r = _check_r(r, None if self._b is None else self._b.shape, "SurfaceExcludingBackground").astype(np.complex128)
        if r.shape[1] != self.freqs_hz.shape[0]:
            raise RadarEyeError(
                f"SurfaceExcludingBackground: r has {r.shape[1]} samples, freqs_hz {self.freqs_hz.shape[0]}"
            )
        if self._b is None:
            self._b = np.zeros_like(r)
        s_hat = self._fit_surface(r - self._b)
        self.surface_model = s_hat
        self._b += self.alpha * (r - s_hat - self._b)
        return (r - self._b).astype(np.complex64)


# ---------------------------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------------------------


def _make_none(cfg: RadarConfig | None, geometry: MountGeometry | None, **kw: object) -> ClutterFilter:
    return NoClutter()


def _make_background(cfg: RadarConfig | None, geometry: MountGeometry | None, **kw: object) -> ClutterFilter:
    bg = kw.get("background")
    if bg is None:
        raise RadarEyeError("clutter 'background' needs an empty-scene background (background=[rx, samples])")
    if cfg is None or geometry is None:
        return BackgroundSubtraction(np.asarray(bg))
    gate = float(kw.get("bottom_gate_m", 0.02))  # type: ignore[arg-type]
    return BackgroundSubtraction(np.asarray(bg), cfg.freqs_hz, float(geometry.radar_height_m), gate)


def _make_adaptive(cfg: RadarConfig | None, geometry: MountGeometry | None, **kw: object) -> ClutterFilter:
    if cfg is None or geometry is None:
        raise RadarEyeError("clutter 'adaptive' needs the radar config and the mount geometry")
    margin = float(kw.pop("range_margin_m", 0.02))  # type: ignore[arg-type]
    leak = float(kw.pop("leakage_range_m", LEAKAGE_RANGE_M))  # type: ignore[arg-type]
    window = container_range_window_m(geometry, margin, leak)
    if geometry.container_height_m is not None and "rim_range_m" not in kw:
        kw["rim_range_m"] = container_range_window_m(geometry, 0.0, leak)[0]
    bg = kw.pop("background", None)
    if bg is not None:  # an empty-scene seed, its bottom echo removed as for "background"
        gate = float(kw.pop("bottom_gate_m", 0.02))  # type: ignore[arg-type]
        bg = BackgroundSubtraction(np.asarray(bg), cfg.freqs_hz, float(geometry.radar_height_m), gate).background
    return SurfaceExcludingBackground(cfg.freqs_hz, window, initial=bg, **kw)  # type: ignore[arg-type]


def _make_first(cfg: RadarConfig | None, geometry: MountGeometry | None, **kw: object) -> ClutterFilter:
    return FirstFramesSubtraction(int(kw.get("n_frames", 10)))  # type: ignore[arg-type]


#: name -> factory(cfg, geometry, **options) -> ClutterFilter
CLUTTER_FILTERS: dict[str, Callable[..., ClutterFilter]] = {
    "none": _make_none,
    "background": _make_background,
    "adaptive": _make_adaptive,
    "first-frames": _make_first,
}


def make_clutter(
    name: str, cfg: RadarConfig | None = None, geometry: MountGeometry | None = None, **options: object
) -> ClutterFilter:
    """Build the clutter filter registered as ``name``.

    ``"none"``: no arguments. ``"background"``: ``background=`` [rx, samples] empty-scene r (with ``cfg`` and
    ``geometry`` the bottom echo is removed from it, option ``bottom_gate_m``). ``"adaptive"``:
    ``cfg`` and ``geometry`` (search window = the container's range window, rim range from the geometry),
    options ``alpha``, ``gate_m``, ``rim_guard_m``,
    ``range_margin_m``, ``leakage_range_m``, ``background`` (an empty-scene seed: its bottom echo is removed
    as for ``"background"``, then the filter starts converged instead of from zeros). ``"first-frames"``: ``n_frames``.
    """
    try:
        factory = CLUTTER_FILTERS[name]
    except KeyError:
        raise RadarEyeError(f"unknown clutter filter {name!r}; choose one of {', '.join(CLUTTER_FILTERS)}") from None
    return factory(cfg, geometry, **options)
