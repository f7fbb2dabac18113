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
    The same numbers as :func:`radareye.dsp.refine.refine_range_ml` (6 Newton steps) followed by
    :func:`radareye.dsp.refine.refine_range_ml_rows` (2 steps) on the weighted x, computed faster
    (:class:`_PointEchoFitter`).
    """
    r_common, model, _, _ = _PointEchoFitter(freqs_hz).fit(x, range0_m, bounds_m)
    return r_common, model


class _PointEchoFitter:
    """:func:`fit_point_echo` for one set of sampled frequencies, its constants computed once.

    The same iterations as ``refine_range_ml`` (6 Newton steps on J(R) = sum_m |X_m(R)|^2) followed by
    ``refine_range_ml_rows`` (2 steps on each |X_m(R)|^2) on xw = x * hann, with X_m(R) = sum_k xw[m, k]
    exp(j a_k R), a_k = -4 pi fc_k / c (fc: the centred frequencies), computed with fewer and cheaper
    array operations: the derivative kernels are folded into xw once per fit (X, dX/dR, d2X/dR2 of all
    antennas are one [rx * 3, K] x [K] product per step), the step arithmetic over the few antennas is done
    in Python scalars, and on a uniform frequency grid (a linear chirp) the per-antenna kernels
    exp(j a_k R_m) are built as the outer product of two sqrt(K)-long exponentials (block start x offset in
    the block) instead of K complex exponentials per antenna.
    """

    def __init__(self, freqs_hz: np.ndarray) -> None:
        f = np.asarray(freqs_hz, dtype=np.float64)
        k = f.shape[0]
        self.freqs_hz = f
        self.k = k
        self.w = hann_weights(k)
        self.w_sum = float(self.w.sum())
        self.f_mean = float(f.mean())
        wr = -4.0 * np.pi * (f - self.f_mean) / C_M_PER_S  # d(phase)/dR of the centred kernel [rad/m]
        self._ja = 1j * wr  # kernel = exp(ja * R)
        # [3, K]: the kernels of X, dX/dR, d2X/dR2 (times exp(j a_k R))
        self.v_t = np.stack([np.ones_like(wr), 1j * wr, -(wr**2)], axis=0)
        self.step_max = C_M_PER_S / (2.0 * (f[-1] - f[0])) / 2.0 if k > 1 else math.inf
        self._k_mean = 4.0 * np.pi * self.f_mean / C_M_PER_S  # exp(+j k_mean R): the uncentred phase
        df = np.diff(f)
        self._uniform = k >= 4 and bool(np.all(np.abs(df - df.mean()) <= 1e-12 * abs(df.mean())))
        if self._uniform:
            bs = int(math.ceil(math.sqrt(k)))
            nb = int(math.ceil(k / bs))
            da = float(wr[1] - wr[0])
            a_block = wr[0] + da * bs * np.arange(nb)  # [nb] phase slope at each block start
            a_off = da * np.arange(bs)  # [bs] offset within a block
            self._nb, self._bs = nb, bs
            # j x slopes: kernel exp(j a_k R) and steering exp(j (k_mean - a_k) R) of sample k = i * bs + l
            self._ja_block, self._ja_off = 1j * a_block, 1j * a_off
            self._js_block, self._js_off = 1j * (self._k_mean - a_block), -1j * a_off

    def _outer_exp(self, r: np.ndarray, ja_block: np.ndarray, ja_off: np.ndarray) -> np.ndarray:
        """exp((ja_block[i] + ja_off[l]) r_n) for r [n] as [n, K] (uniform grid: sample k = i * bs + l)."""
        p = np.exp(np.multiply.outer(r, ja_block))  # [n, nb]
        q = np.exp(np.multiply.outer(r, ja_off))  # [n, bs]
        e = (p[:, :, None] * q[:, None, :]).reshape(r.shape[0], self._nb * self._bs)
        return e[:, : self.k] if e.shape[1] != self.k else e

    def kernel1(self, r: float) -> np.ndarray:
        """exp(-j 4 pi fc_k R / c) for one range R [m]: complex128 [K]."""
        if not self._uniform:
            return np.exp(self._ja * r)
        e = (np.exp(self._ja_block * r)[:, None] * np.exp(self._ja_off * r)).ravel()
        return e[: self.k] if e.shape[0] != self.k else e

    def kernel(self, r_m: np.ndarray) -> np.ndarray:
        """exp(-j 4 pi fc_k R_n / c) for ranges r_m [n]: complex128 [n, K]."""
        r = np.asarray(r_m, dtype=np.float64)
        if not self._uniform:
            return np.exp(self._ja[None, :] * r[:, None])
        return self._outer_exp(r, self._ja_block, self._ja_off)

    def steering(self, r_m: np.ndarray) -> np.ndarray:
        """exp(+j 4 pi f_k R_n / c) (uncentred frequencies) for ranges r_m [n]: complex128 [n, K]."""
        r = np.asarray(r_m, dtype=np.float64)
        if not self._uniform:
            return np.exp(-self._ja[None, :] * r[:, None]) * np.exp(1j * self._k_mean * r)[:, None]
        return self._outer_exp(r, self._js_block, self._js_off)

    def fit(
        self, x: np.ndarray, range0_m: float, bounds_m: tuple[float, float] | None
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """x complex [rx, samples] -> (common range [m], model complex128 [rx, samples], unit-modulus steering
        exp(j 2 pi f_k 2 R_m / c) complex128 [rx, samples], amplitudes A_m complex128 [rx])."""
        xw = np.asarray(x, dtype=np.complex128) * self.w[None, :]
        n_rx = xw.shape[0]
        xv = (xw[:, None, :] * self.v_t[None, :, :]).reshape(3 * n_rx, self.k)  # [rx * 3, K]
        step_max = self.step_max
        q_step = step_max / 4.0
        # common range: Newton on J(R) (refine_range_ml, 6 steps)
        r = float(range0_m)
        for _ in range(6):
            s = xv @ self.kernel1(r)  # [rx * 3]: X, dX/dR, d2X/dR2 of each antenna at r
            sl = s.tolist()
            g = h = 0.0  # dJ/dR = 2 Re sum_m conj(X) X', d2J/dR2 = 2 Re sum_m (|X'|^2 + conj(X) X'')
            for i in range(0, 3 * n_rx, 3):
                s0, s1, s2 = sl[i], sl[i + 1], sl[i + 2]
                g += (s0.conjugate() * s1).real
                h += s1.real * s1.real + s1.imag * s1.imag + (s0.conjugate() * s2).real
            g *= 2.0
            h *= 2.0
            if h >= 0.0:  # not in a peak's concave region: gradient step of bounded size
                step = math.copysign(q_step, g) if g != 0.0 else 0.0
            else:
                step = -g / h
            step = min(max(step, -step_max), step_max)
            r += step
            if abs(step) < 1e-9:
                break
        r_common = r
        if bounds_m is not None and not bounds_m[0] <= r_common <= bounds_m[1]:
            r_common = float(range0_m)
        # per antenna: Newton on |X_m(R)|^2 from the common range (refine_range_ml_rows, 2 steps); the first
        # step has one kernel for all antennas
        r_m = [r_common] * n_rx
        for it in range(2):
            if it == 0:
                sl = (xv @ self.kernel1(r_common)).tolist()
            else:
                kern = self.kernel(np.array(r_m))  # [rx, K]
                sl = np.matmul(xv.reshape(n_rx, 3, self.k), kern[:, :, None]).ravel().tolist()
            worst = 0.0
            for i in range(n_rx):
                s0, s1, s2 = sl[3 * i], sl[3 * i + 1], sl[3 * i + 2]
                g = 2.0 * (s0.conjugate() * s1).real
                h = 2.0 * (s1.real * s1.real + s1.imag * s1.imag + (s0.conjugate() * s2).real)
                st = -g / h if h < 0.0 else (q_step if g > 0.0 else -q_step if g < 0.0 else 0.0)
                st = min(max(st, -step_max), step_max)
                r_m[i] += st
                worst = max(worst, abs(st))
            if worst < 1e-9:
                break
        # per antenna only the array term (mm)
        r_arr = np.array([ri if abs(ri - r_common) <= 0.01 else r_common for ri in r_m])
        steer = self.steering(r_arr)  # [rx, K]
        # weighted least-squares amplitude: sum_k conj(steer) xw / sum_k w
        amp = np.einsum("mk,mk->m", steer.conj(), xw) / self.w_sum
        model = amp[:, None] * steer
        return r_common, model, steer, amp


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

    Still surface: once the fitted surface has stayed within ``still_tol_m`` for ``freeze_after_frames``
    frames (and the background has learnt at least as many), the background is frozen until the surface
    moves again: a surface that stands still for seconds next to a strong static echo (a TX->RX leakage whose
    tail reaches the window) would otherwise leak into b bit by bit (measured on an independent capture with
    the leakage 11 dB above the surface: static median 2.1 cm without the freeze, 0.02 cm with it).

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
        freeze_after_frames: frames of a still surface after which the background stops learning (None:
            never); ``still_tol_m`` [m] the surface-range change per frame that counts as still.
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
        freeze_after_frames: int | None = 40,
        still_tol_m: float = 5e-4,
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
        self.freeze_after_frames = None if freeze_after_frames is None else int(freeze_after_frames)
        self.still_tol_m = float(still_tol_m)
        self.initial = None if initial is None else np.asarray(initial, dtype=np.complex128)
        self._ranges = np.linspace(r0, r1, int(n_search))
        self._fitter = _PointEchoFitter(self.freqs_hz)
        hann = self._fitter.w
        self._w = hann
        self._peak_scale = float(hann.sum()) ** 2
        self._e = (
            hann[:, None] * np.exp(-4j * np.pi * self.freqs_hz[:, None] * self._ranges[None, :] / C_M_PER_S)
        ).astype(np.complex64)
        rg = self._ranges
        self._step_m = float(rg[1] - rg[0]) if rg.shape[0] > 1 else self.gate_m
        #: search ranges outside the rim's guard (all when no rim is given), bool [n_search]
        self._off_rim = np.ones(rg.shape[0], dtype=bool)
        if self.rim_range_m is not None:
            self._off_rim = np.abs(rg - self.rim_range_m) > self.rim_guard_m
        self.reset()

    def reset(self) -> None:
        self._b: np.ndarray | None = None if self.initial is None else self.initial.copy()
        #: range [m] of the surface found in the last frame (NaN before the first).
        self.surface_range_m = math.nan
        #: the last surface model s_hat, complex128 [rx, samples] (None before the first frame).
        self.surface_model: np.ndarray | None = None
        #: how often the surface was searched anew after losing it.
        self.n_reacquired = 0
        #: frames the fitted surface has stayed within ``still_tol_m`` (the background is frozen past
        #: ``freeze_after_frames`` of them), and frames the background has learnt from.
        self.still_frames = 0
        self.n_learned = 0
        self._last_range = math.nan
        self._n_weaker = 0
        self._steer: np.ndarray | None = None

    def _peak_power(self, amp: np.ndarray) -> float:
        """Peak of the weighted profile sum_m |X_m|^2 of a fitted point echo of amplitudes ``amp`` [rx]:
        sum_m |A_m|^2 (sum w)^2."""
        return float(amp.real @ amp.real + amp.imag @ amp.imag) * self._peak_scale

    @staticmethod
    def _local_max(prof: np.ndarray) -> np.ndarray:
        """Local maxima of a profile [n] (end points count when not below their neighbour): bool [n]."""
        peak = np.ones(prof.shape[0], dtype=bool)
        peak[1:] = prof[1:] >= prof[:-1]
        peak[:-1] &= prof[:-1] >= prof[1:]
        return peak

    def _fit_surface(self, e: np.ndarray) -> np.ndarray:
        e_prof = e.astype(np.complex64) @ self._e
        prof = (np.abs(e_prof) ** 2).sum(axis=0)
        rg = self._ranges
        step = self._step_m
        peak = self._local_max(prof)
        prev = self.surface_range_m
        if math.isfinite(prev):
            # tracking: the strongest peak within the gate; none there: start from the last range
            cand = peak & (np.abs(rg - prev) <= self.gate_m)
            start = float(rg[int(np.argmax(np.where(cand, prof, -1.0)))]) if cand.any() else prev
            bounds = (prev - self.gate_m - step, prev + self.gate_m + step)
        else:
            # acquisition: the strongest peak in the window, the rim's left out
            cand = peak & self._off_rim
            i = int(np.argmax(np.where(cand, prof, -1.0))) if cand.any() else int(np.argmax(prof))
            start = float(rg[i])
            bounds = (start - 1.5 * step, start + 1.5 * step)
        fit = self._fitter.fit
        r_fit, model, steer, amp = fit(e, start, bounds)
        # A strong echo within a few bins (gripper, source container) pulls the single-echo fit: fit it too
        # and refit the surface without it (alternating, ``n_interferer_passes`` times).
        p_surf = p_here = self._peak_power(amp)
        for _ in range(self.n_interferer_passes):
            prof_r = (np.abs(e_prof - model.astype(np.complex64) @ self._e) ** 2).sum(axis=0)
            dist = np.abs(rg - r_fit)
            pk = self._local_max(prof_r) & (dist > 2.0 * step) & (dist <= self.interferer_span_m)
            vals = np.where(pk, prof_r, -1.0)
            k = int(np.argmax(vals))
            if not pk[k]:  # no candidate peak
                break
            if prof_r[k] < self.interferer_ratio * p_surf:
                break
            g0 = float(rg[k])
            _, g_model, _, _ = fit(e - model, g0, (g0 - 1.5 * step, g0 + 1.5 * step))
            r_fit, model, steer, amp = fit(e - g_model, r_fit, bounds)
            p_here = self._peak_power(amp)
        self.surface_range_m = r_fit
        self._steer = steer
        # Re-acquisition: another peak in the window much stronger than the tracked one for a few frames
        # means the fit lost the surface (e.g. swapped to an echo crossing it): search anew next frame.
        pk_all = peak & (np.abs(rg - r_fit) > 2.0 * step) & self._off_rim
        p_other = float(np.max(np.where(pk_all, prof, -1.0)))  # -1 when there is no other peak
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
        rng_now = self.surface_range_m
        still = (
            math.isfinite(rng_now)
            and math.isfinite(self._last_range)
            and abs(rng_now - self._last_range) < self.still_tol_m
        )
        self.still_frames = self.still_frames + 1 if still else 0
        self._last_range = rng_now
        frozen = (
            self.freeze_after_frames is not None
            and self.still_frames > self.freeze_after_frames
            and self.n_learned > self.freeze_after_frames
        )
        if not frozen:
            d = r - s_hat  # b <- b + alpha (r - s_hat - b), in place
            d -= self._b
            d *= self.alpha
            self._b += d
            self.n_learned += 1
        out = r - self._b
        return out.astype(np.complex64)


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
