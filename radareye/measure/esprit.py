"""Model-based surface measurement: ESPRIT on the band-limited ADC samples, then least squares with the
learned static clutter inside the model.

Signal model
------------
After chirp combination the received vector of the frame is (device sign convention, see
:mod:`radareye.dsp.beamform`)

    r[m, k] = sum_p A_p exp(+j 2 pi f_k (2 R_p - m d sin(phi_p)) / c) + noise,    f_k = f_0 + S k / fs,

so over the K samples of one antenna every echo is a complex exponential z_p^k with
omega_p = arg z_p = beta (R_p - m d sin(phi_p) / 2), beta = 4 pi S / (c fs) [rad per sample per metre].
Echoes closer than one range bin (c / 2B = 4.16 cm) cannot be told apart by a spectrum peak; a model of
P exponentials can.

Processing of one frame (all linear algebra in numpy / scipy)
-------------------------------------------------------------
1. **Band selection.** Only the container's range window matters. Two precomputed [K, .] matrices map r
   into that band (one matrix product each):

   - ``_fdec``: mix down to the window centre, FIR low-pass (``scipy.signal.firwin``), keep every D-th
     output of the *valid* part. Exponentials stay exponentials (poles z^D): the shift structure ESPRIT
     needs, with about K / D samples per antenna;
   - ``_basis``: the first ``n_basis`` discrete prolate spheroidal (Slepian) sequences of the band,
     modulated to the window centre: an orthonormal basis of the signals best concentrated in the band.
     Noise stays white in it; an echo in the band keeps >= -0.5 dB of its energy, echoes well outside are
     suppressed by 28-41 dB (numbers in ``__init__``; static echoes inside the band are learned as clutter).
     The least-squares fit runs here, with the exact model e(omega) @ conj(basis) (tabulated, see
     ``_columns``).

2. **ESPRIT** (initial poles) on the decimated samples: Hankel matrices of the 4 antennas stacked side by
   side (the antennas as extra snapshots: spatial smoothing) and forward-backward averaged, the
   eigenvectors of their covariance (LAPACK ``zheevd``), the model order by MDL (capped by ``max_order``),
   the rotational invariance solved by least squares, eigenvalues -> poles; poles closer than
   ``min_sep_bins`` are merged.

3. **Variable-projection Gauss-Newton** on the poles (amplitudes per antenna eliminated by linear least
   squares, Kaufman's Jacobian), a few steps with step halving: the maximum-likelihood ranges in white
   noise, starting from ESPRIT. Per-antenna complex amplitudes are free, so RX gain/phase mismatch does not
   bias the range. The model includes the wideband array term: antenna m sees the pole
   omega_p - (m - (M-1)/2) beta d sin(phi_p) / 2, with the angle re-estimated after every step from the
   phase progression of the amplitudes across the antennas; the reported range is that of element 0,
   R = omega_centre / beta + (M-1)/2 * d sin(phi) / 2.

Static clutter in the model, not out of the data
------------------------------------------------
:meth:`EspritStage.learn_static` averages the pre-pour frames coherently (noise down by the frame count),
finds their echoes with the same estimator at a higher order anywhere in the band, and keeps every echo
except the one nearest the given pre-pour surface range: rim, table, bottom, leakage leftovers, each with
its range, angle, mean per-antenna amplitude and the amplitude's spread over the frames.

In :meth:`EspritStage.measure` the learned poles are *fixed columns of the model* and their per-antenna
amplitudes are held by a Gaussian prior (width: the learned spread plus ``clutter_drift`` of the amplitude);
the free poles (the surface, anything new) start from ESPRIT on the frame minus the mean clutter (a start
only: nothing is subtracted from the data that is fitted) and are fitted around them (H0). When H0 looks
wrong - a free pole sits on a static echo (``merge_bins``), the misfit exceeds what the noise explains, or no
free echo is near the prior - a second hypothesis is fitted (H1: the static scene changed; free poles from
ESPRIT on the raw frame, every static amplitude released, a static echo that has vanished (integrated SNR
below ``drop_snr``) left out), and the data decide by penalized misfit (AIC). So an echo that disappears
(the bottom covered by the liquid) leaves no ghost, where subtracting the pre-pour background would. A
static echo that changed (released, or its amplitude away from its prior by > ``release_sigma``) is
reported as an ordinary "echo" candidate only within ``seed_bins`` of the prior (the surface crossing it);
elsewhere it stays "clutter", so that a tracker cannot lock onto a fixed range.

Targeted H1 (``h1_targeted``, off by default): H1 releases every static amplitude (2 M real parameters each),
while H0 can explain a vanished or changed static echo with one extra free pole on it (1 + 2 M), so H0 wins the
AIC comparison on most frames that try H1. H1t releases (and may drop) only the static echoes that a free pole
of H0 sits on or whose amplitude left the prior by > ``release_sigma``, holds the others by their prior, starts
from H0's fitted free poles less those on a released echo (no ESPRIT) and is charged only for the released
echoes; "first" fits the full H1 when H1t does not beat H0, "replace" only when H1t releases nothing. On the
simulator's pour (sim/pour2000) "replace" cuts the ESPRIT starts from 1.45 to 0.65 per frame but raises the
fits from 1.98 to 2.11, the stage latency barely changes, and a capture that starts mid-pour loses accuracy
in its static phase (a static echo 1 cm from the settled surface released, reported at its fixed range).

Sticky hypothesis (``sticky_ratio``): after a frame decided with both hypotheses fitted, the winner is fitted
first on the next frame (H1 from the previous frame's free echoes, without ESPRIT or H0) and the other one is
skipped when the winner's penalized cost has not grown beyond ``sticky_ratio`` times the previous frame's (and
an echo is near the prior); at most ``sticky_frames`` frames in a row, then both are fitted again. A rejected
sticky H1 stands in for the second H1 fit when ESPRIT on the raw frame starts where it did
(``sticky_same_bins``).

With a static model, consecutive frames start from the previous frame's free echoes instead of ESPRIT
(``warm_frames``) while those still explain the frame (misfit within the learned noise, an echo near the
prior; tried only after a frame that H0 explained, ``warm_needs_fit``); otherwise, and at least every
``warm_frames + 1`` frames, ESPRIT runs. Free echoes with an
integrated SNR below ``min_snr`` are pruned; a free pole is seeded at the prior when
ESPRIT found none within ``seed_bins`` (one frame's ESPRIT can merge two echoes a fraction of a bin apart).

Cost per frame: one [M, K] x [K, ~40] product; per ESPRIT start (H0 unless warm, H1 whenever tried) one Hankel
covariance and a [14, 14] Hermitian eigenproblem (solved in real form by the compiled kernel); per fit 2-3
Gauss-Newton steps on the reduced [M, n_basis, P] system (the fixed clutter columns and their prior rows
eliminated once per static model: a QR whose complement is cached, :meth:`EspritStage._fixed_basis`), with
tabulated model columns and one small Cholesky solve per antenna per step. On these tiny arrays the numpy
forms spend most of their time in call overhead (a step is ~20 numpy / LAPACK calls, ~40 us on one core), so
by default the fit and ESPRIT's start run as compiled kernels (:mod:`radareye.measure._jit`, numba; the same
steps, LAPACK's factorizations, results equal to rounding; ``jit=False`` or ``RADAREYE_JIT=0`` for the numpy
forms). On the simulator's pours H0 often looks wrong (a start pole near the static echo just behind the
bottom, a misfit above what the learned noise explains), so H1 is tried on most frames: ~1.35 ESPRIT starts
and ~1.85 fits per frame with the sticky hypothesis. Measured on one core (``python -m
benchmarks.esprit_profile CAPTURE``, which prints the three forms side by side): a fit 20 us compiled, 150 us
in numpy, 230 us literal; the stage 0.26 ms per frame compiled, 0.64 ms in numpy; the whole pipeline ~0.44 ms
(0.82 ms with the numpy forms). An ESPRIT start costs ~23 us compiled, most of it the eigenproblem in LAPACK.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.measure import _jit
from radareye.measure.base import Candidate, MeasureError, MeasureStage, StaticModel, check_r


@functools.cache
def _lapack():  # noqa: ANN202 - scipy.linalg.lapack, imported on first use
    from scipy.linalg import lapack

    return lapack


def _solve_pd_real(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """:func:`_solve_pd` for a real ``gram`` and ``rhs`` (no type dispatch)."""
    _, x, info = _lapack().dposv(gram, rhs)
    if info != 0:
        return np.linalg.lstsq(gram, rhs, rcond=None)[0]
    return x


def _solve_pd(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve gram @ x = rhs for a Hermitian positive-definite ``gram`` (LAPACK ?posv, Cholesky; far less
    call overhead than ``numpy.linalg.solve`` on these tiny systems). Falls back to a least-squares solve
    when ``gram`` is numerically singular (coincident poles)."""
    from scipy.linalg import lapack

    fn = lapack.zposv if np.iscomplexobj(gram) or np.iscomplexobj(rhs) else lapack.dposv
    _, x, info = fn(gram, rhs)
    if info != 0:
        return np.linalg.lstsq(gram, rhs, rcond=None)[0]
    return x


def mdl_order(eigvals: np.ndarray, n_snapshots: int, max_order: int) -> int:
    """Model order by Rissanen's minimum description length (Wax & Kailath 1985).

    Args:
        eigvals: eigenvalues of the sample covariance, float [L], any order (non-negative).
        n_snapshots: number of snapshots the covariance was averaged over.
        max_order: largest order considered (< L).
    Returns:
        the order p in 0..max_order minimizing -N (L-p) log(geometric / arithmetic mean of the L-p smallest)
        + p (2L - p) log(N) / 2.
    """
    lam = np.sort(np.maximum(np.asarray(eigvals, dtype=np.float64), 1e-300))[::-1]
    n_l = lam.shape[0]
    p = np.arange(min(max_order, n_l - 1) + 1)
    # mean and mean-log of the tails lam[p:], for every p at once
    rev_sum = np.cumsum(lam[::-1])[::-1][p]
    rev_log = np.cumsum(np.log(lam)[::-1])[::-1][p]
    n_tail = n_l - p
    log_ratio = rev_log / n_tail - np.log(rev_sum / n_tail)
    cost = -n_snapshots * n_tail * log_ratio + 0.5 * p * (2 * n_l - p) * math.log(n_snapshots)
    return int(p[int(np.argmin(cost))])


def _mdl_order_ascending(lam_asc: np.ndarray, n_snapshots: int, max_order: int) -> int:
    """:func:`mdl_order` for eigenvalues already in ascending order (LAPACK's ``?heevd``), in plain floats (a
    dozen values: no array overhead): the tails' sums are the prefix sums of the ascending values, added in
    the same order as :func:`mdl_order`'s cumulative sums; the first minimum wins, as ``argmin``."""
    lam = [x if x > 1e-300 else 1e-300 for x in lam_asc.tolist()]
    n_l = len(lam)
    cum, cum_log = [], []
    acc = acc_log = 0.0
    for x in lam:
        acc += x
        acc_log += math.log(x)
        cum.append(acc)
        cum_log.append(acc_log)
    log_n = math.log(n_snapshots)
    best_p, best = 0, math.inf
    for p in range(min(max_order, n_l - 1) + 1):
        n_tail = n_l - p
        log_ratio = cum_log[n_tail - 1] / n_tail - math.log(cum[n_tail - 1] / n_tail)
        cost = -n_snapshots * n_tail * log_ratio + 0.5 * p * (2 * n_l - p) * log_n
        if cost < best:
            best_p, best = p, cost
    return best_p


@functools.lru_cache(maxsize=64)
def _block_diag_index(n_blocks: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) int [n_blocks * size * size] of the entries of ``n_blocks`` diagonal blocks [size, size] of
    an [n_blocks * size, n_blocks * size] matrix, in the C order of a [n_blocks, size, size] array."""
    b, i, j = np.meshgrid(np.arange(n_blocks), np.arange(size), np.arange(size), indexing="ij")
    return (b * size + i).ravel(), (b * size + j).ravel()


@functools.lru_cache(maxsize=64)
def _hankel_index(n_rows: int, n_cols: int) -> np.ndarray:
    """int [n_rows, n_cols] index i + j of the Hankel matrix of one channel."""
    return np.arange(n_rows)[:, None] + np.arange(n_cols)[None, :]


def esprit_poles(
    y: np.ndarray, order: int | None, max_order: int, rows: int | None = None, jit: bool | None = None
) -> np.ndarray:
    """Poles of a sum of exponentials observed on several channels, by least-squares ESPRIT.

    Args:
        y: complex [channels, N], each row sum_p a_{p,c} z_p^n + noise (common poles, any amplitudes).
        order: number of poles, or None to choose it by :func:`mdl_order` (at most ``max_order``).
        max_order: cap on the order.
        rows: Hankel rows L (default N // 2).
        jit: the compiled kernel (:mod:`radareye.measure._jit`, the same steps) when True, the numpy steps
            below when False; None: the kernel when numba is available.
    Returns:
        complex128 [P] poles (not forced onto the unit circle).
    """
    y = np.ascontiguousarray(y, dtype=np.complex128)
    if y.ndim != 2:
        raise MeasureError(f"esprit_poles: y must be [channels, samples], got shape {y.shape}")
    n_ch, n = y.shape
    n_rows = n // 2 if rows is None else int(rows)
    n_cols = n - n_rows + 1
    if n_rows < 2 or n_cols < 1:
        raise MeasureError(f"esprit_poles: {n} samples are too few for a Hankel matrix of {n_rows} rows")
    kern = _jit.kernels() if jit is not False else None
    if jit and kern is None:
        raise MeasureError(f"esprit_poles: {_jit.REQUIRED}")
    if kern is not None:
        return kern.esprit(y, -1 if order is None else int(order), int(max_order), n_rows)
    # [L, channels * cols]: channels as snapshots
    h = y[:, _hankel_index(n_rows, n_cols)].transpose(1, 0, 2).reshape(n_rows, -1)
    cov = h @ h.conj().T
    cov = cov + np.conj(cov[::-1, ::-1])  # forward-backward average (poles on the unit circle)
    n_snap = 2 * h.shape[1]
    lapack = _lapack()
    lam, vec, info = lapack.zheevd(cov)  # ascending eigenvalues
    if info != 0:
        lam, vec = np.linalg.eigh(cov)
    cap = min(max_order, n_rows - 1)
    p = _mdl_order_ascending(lam, n_snap, cap) if order is None else min(int(order), cap)
    if p == 0:
        return np.zeros(0, dtype=np.complex128)
    u = vec[:, ::-1]
    us = u[:, :p]
    u1 = us[:-1]
    u1h = u1.conj().T
    _, phi, info = lapack.zposv(u1h @ u1, u1h @ us[1:])  # least-squares rotational invariance (as _solve_pd)
    if info != 0:
        phi = _solve_pd(u1h @ u1, u1h @ us[1:])
    if p == 1:
        return phi[0].astype(np.complex128)
    z, _, _, info = lapack.zgeev(phi, compute_vl=0, compute_vr=0)  # numpy's eigvals, less call overhead
    return z if info == 0 else np.linalg.eigvals(phi)


class EspritStage(MeasureStage):
    """ESPRIT + variable-projection least squares, with the learned static clutter in the model.

    Args (besides those of :class:`MeasureStage`):
        max_order: most free echoes per frame (ESPRIT's MDL order is capped by it).
        static_max_order: most echoes learned by :meth:`learn_static`.
        decimation: D of the ESPRIT branch (samples per antenna ~ K / D); None picks the largest D whose
            band holds the range window plus ``guard_bins`` on each side, at most 8.
        guard_bins: band margin beyond the range window [range bins].
        n_iter: Gauss-Newton steps.
        use_static: use the learned clutter model (False: every echo is free; ``learn_static`` still learns).
        clutter_drift: relative amplitude change of a static echo allowed by the prior (1 sigma).
        merge_bins: a free pole closer than this to a clutter pole [bins] may be that clutter echo changing:
            both hypotheses are fitted and the data decide (AIC).
        min_sep_bins: free poles closer than this [bins] are merged (no two echoes are resolved closer).
        drop_snr: a released clutter echo whose fitted integrated SNR (K * sum_m |a_m|^2 / sigma^2, linear)
            is below this is left out of the model for the frame (it has vanished).
        min_snr: free echoes with a fitted integrated SNR below this (linear) are not reported.
        seed_bins: a free pole is added at the prior when no initial pole is this close to it [bins].
        release_sigma: a clutter echo whose amplitude leaves the prior by more than this many sigma is
            reported with label "echo".
        exclude_bins: how near [bins] a learned echo must be to the given pre-pour surface range to be taken
            as the surface (and left out of the static model).
        warm_frames: with a static model, up to this many consecutive frames start from the previous
            frame's free echoes instead of ESPRIT, as long as they explain the frame (misfit within what the
            learned noise allows, an echo near the prior); 0 runs ESPRIT on every frame. Stateful: ``reset``.
        warm_needs_fit: a warm start is tried only after a frame whose final H0 explained it (misfit within
            the learned noise, an echo near the prior); after a frame that H0 did not explain, the previous
            echoes would not explain the next one either, and the frame starts from ESPRIT at once.
        sticky_ratio: sticky hypothesis (0 turns it off): after a frame whose H0 / H1 decision was made with
            both fitted, the winner is fitted first on the next frames and the other hypothesis is skipped while
            the winner's penalized cost is at most ``sticky_ratio`` times the previous frame's (and an echo is
            near the prior); otherwise both are fitted as without it. Stateful: ``reset``. 1 (the winner kept while
            its cost does not grow; 0.9 before): pour suite p95 0.302 -> 0.295 cm, the independent sweep's mean
            pouring p95 0.296 -> 0.282 cm, 5 % less time per frame on the simulated pours (1.2: 0.304 / 0.345,
            1.5: 0.316 / 0.314 cm; the decisions are chaotic, so neighbouring values scatter).
        sticky_frames: at most this many consecutive frames are decided by the sticky hypothesis alone; then
            both hypotheses are fitted again.
        sticky_same_bins: when the sticky H1 was rejected and ESPRIT on the raw frame starts H1 from the same
            number of poles, each within this many bins of the sticky start, the sticky H1 fit stands for it (the
            same fit from nearly the same start) instead of a second one.
        h1_release_rel: in H1 each static echo's amplitude is held by a Gaussian prior of width this fraction of
            its learned magnitude instead of being free (0, the default: free). Measured over 41 captures
            (simulator and independent synthesizer; issue #10 note): with 2, static error after the pour, mean
            of the medians 0.054 -> 0.042 cm (a 2-TX capture 0.66 -> 0.44 cm: a noise-level static echo 7 mm
            from the settled surface takes its energy when released), pouring medians unchanged (0.088 ->
            0.089); with 1: 0.033 cm (2-TX 0.27 cm); with 0.25 the 2-TX capture 0.03 cm but a vanished echo
            leaves a ghost (tests/test_measure_esprit.py). Off by default because on the simulated pours the
            effect is erratic: the worst frame of tests/test_track_sim.py 1.51 cm with 0 and 1, 2.09 with 2;
            of the pour suite (10 seeds) 1.37 cm with 0, 2.97 with 1, 1.66 with 2.
        h1_targeted: the targeted H1 ("H1t"): only the static echoes that a free pole of H0 sits on (its start
            or its fit, within ``merge_bins``) or whose amplitude left the prior by > ``release_sigma`` are
            released (and may be dropped), the others stay held by their prior; the free poles are H0's fitted
            ones less those on a released echo (no ESPRIT); AIC charges only the released echoes. "off": full H1
            only; "first": H1t first, the full H1 (ESPRIT on the raw frame) only when H1t does not beat H0 or
            releases nothing; "replace": the full H1 only when H1t releases nothing.
        static_min_sep_bins: ``min_sep_bins`` of :meth:`learn_static` (None: the same). Finer (0.04) resolves a
            liquid surface and its own edge ring sqrt(R^2 + a^2), 2.7-3.5 mm behind it, in the coherent mean of
            the pre-pour frames: the simulator's static-fill suite 0.042 -> 0.017 cm median, but on the
            independent synthesizer's 5.9 cm-bin waveform (slope-100) the empty bottom and the table 1.6 cm
            behind it split into a pair with the bottom 6 mm beyond the radar height, and the start went to the
            rim (pouring max 2.2 cm). Off by default.
        pair_bins: :meth:`learn_static` tries to replace the closest two learned echoes by one while they lie
            within this many bins, and keeps whichever the data prefer (AIC; 0: off).
        ring_tol_m: a learned echo within this distance [m] of the pre-pour surface's edge ring sqrt(R^2 + a^2)
            (physical optics of a finite mirror of the opening's radius a: 2.7-3.5 mm behind it, nearly as strong,
            in antiphase) is that ring (0: none is).
        ring_hold_m: while the prior lies within this distance [m] of the pre-pour surface, H1 holds that
            surface's ring by its prior instead of releasing it: the ring stays where the surface is, and
            released, its column (2.7 mm from the surface's, nearly the same) took the surface's energy and the
            surface's echo vanished from the candidates (the simulator's empty containers while the gripper
            moves in). Once the surface has moved farther, the ring leaves the static model for good.
        bottom_bins: the bottom hypothesis of :meth:`learn_static` (0: off): the free echoes learned within this
            many bins of the radar height H are replaced by fixed echoes at H (the container's bottom seen
            straight down) and at its edge ring sqrt(H^2 + a^2) when the opening's radius a is known, and the
            data decide by penalized misfit (AIC). An empty container's bottom is a finite mirror plus its
            ring 2-3 mm behind, in antiphase, and the table below; free poles split that cluster into a pair
            several millimetres off (the simulator's empty pre-pour frames: level +0.1 to +0.75 cm). Only the
            free echo nearest H and not beyond it is replaced, only when no free echo between the rim (the
            window's start without the container height) and the bottom is as strong as it (liquid is opaque:
            such an echo is a surface hiding the bottom), and only when no free echo of the result ends within
            half of ``bottom_bins`` of H.
        bottom_chi2: the bottom hypothesis is tried only when the free echoes leave a misfit above this many
            times the noise (per complex value of the frames' mean): a pair of fixed echoes 3 mm apart can
            stand for any echo within a few millimetres (large antiphase amplitudes), so it must mend a fit
            that fails, not refine one that works. Measured on the simulator's static fills (10 frames): the
            free fit of an empty container leaves 70-200 times the noise, that of a 1.5 cm fill (its surface
            1.4 cm from the bottom, which the pair took with a threshold of 3) about 3 times.
        spacing_m: element spacing d [m] (default lambda/2 at the centre frequency, as the beamformer).
        jit: the compiled fit and ESPRIT (:mod:`radareye.measure._jit`: the same steps as the numpy forms,
            results equal to rounding, several times faster per frame) when True (an error without numba),
            the numpy forms when False; None (default): compiled when numba can be imported and the
            environment does not set ``RADAREYE_JIT=0`` (and numba compiles them). The kernels are compiled (or
            loaded from numba's disk cache) when the first stage is built, not on its first frame.
    """

    def __init__(
        self,
        cfg: RadarConfig,
        grid: AoaTofGrid | None = None,
        geometry: MountGeometry | None = None,
        range_window_m: tuple[float, float] | None = None,
        max_order: int = 4,
        static_max_order: int = 6,
        decimation: int | None = None,
        guard_bins: float = 3.0,
        n_iter: int = 4,
        use_static: bool = True,
        clutter_drift: float = 0.05,
        merge_bins: float = 0.15,
        min_sep_bins: float = 0.08,
        drop_snr: float = 25.0,
        min_snr: float = 10.0,
        seed_bins: float = 0.25,
        release_sigma: float = 5.0,
        exclude_bins: float = 0.5,
        warm_frames: int = 8,
        warm_needs_fit: bool = True,
        sticky_ratio: float = 1.0,
        sticky_frames: int = 3,
        sticky_same_bins: float = 0.1,
        h1_targeted: str = "off",
        h1_release_rel: float = 0.0,
        static_min_sep_bins: float | None = None,
        pair_bins: float = 0.25,
        ring_tol_m: float = 1e-3,
        ring_hold_m: float = 0.01,
        bottom_bins: float = 0.35,
        bottom_chi2: float = 10.0,
        spacing_m: float | None = None,
        jit: bool | None = None,
    ) -> None:
        super().__init__(cfg, grid, geometry, range_window_m)
        from scipy.signal import firwin
        from scipy.signal.windows import dpss

        self.max_order = int(max_order)
        self.guard_bins = float(guard_bins)
        self.static_max_order = int(static_max_order)
        self.n_iter = int(n_iter)
        self.use_static = bool(use_static)
        self.clutter_drift = float(clutter_drift)
        self.merge_bins = float(merge_bins)
        self.min_sep_bins = float(min_sep_bins)
        self.drop_snr = float(drop_snr)
        self.min_snr = float(min_snr)
        self.seed_bins = float(seed_bins)
        self.release_sigma = float(release_sigma)
        self.exclude_bins = float(exclude_bins)
        self.warm_frames = int(warm_frames)
        self.warm_needs_fit = bool(warm_needs_fit)
        self.sticky_ratio = float(sticky_ratio)
        self.sticky_frames = int(sticky_frames)
        self.sticky_same_bins = float(sticky_same_bins)
        if h1_targeted not in ("off", "first", "replace"):
            raise MeasureError(f"EspritStage: h1_targeted must be 'off', 'first' or 'replace', got {h1_targeted!r}")
        self.h1_targeted = str(h1_targeted)
        self.h1_release_rel = float(h1_release_rel)
        self.static_min_sep_bins = None if static_min_sep_bins is None else float(static_min_sep_bins)
        self.pair_bins = float(pair_bins)
        self.ring_tol_m = float(ring_tol_m)
        self.ring_hold_m = float(ring_hold_m)
        self.bottom_bins = float(bottom_bins)
        self.bottom_chi2 = float(bottom_chi2)
        self.spacing_m = cfg.wavelength_m / 2.0 if spacing_m is None else float(spacing_m)
        self._kern = _jit.kernels() if jit is not False else None
        if jit and self._kern is None:
            raise MeasureError(f"EspritStage: {_jit.REQUIRED}")
        self._m_c = np.arange(cfg.num_rx) - 0.5 * (cfg.num_rx - 1)  # antenna index from the array centre
        self._steer_phase = 2.0 * math.pi * float(cfg.freqs_hz[0]) * np.arange(cfg.num_rx) * self.spacing_m / C_M_PER_S
        if self.max_order < 1:
            raise MeasureError(f"EspritStage: max_order must be >= 1, got {max_order}")

        n_k = cfg.num_samples
        self.n_rx = cfg.num_rx
        self.n_k = n_k
        self.f0_hz = float(cfg.freqs_hz[0])
        #: rad per sample per metre of one-way range
        self.beta = 4.0 * math.pi * cfg.slope_hz_per_s / (C_M_PER_S * cfg.sample_rate_hz)
        self.bin_m = cfg.range_resolution_m
        self.bin_omega = 2.0 * math.pi / n_k
        self._kappa = self.beta * self.spacing_m / 2.0  # pole shift per antenna per unit sin(angle)
        self._m_kappa = (self._m_c * self._kappa)[:, None]  # [M, 1]
        self._m_kappa_flat = np.ascontiguousarray(self._m_kappa[:, 0])
        lo, hi = self.range_window
        self.omega_c = self.beta * 0.5 * (lo + hi)
        half_bins = 0.5 * (hi - lo) / self.bin_m + float(guard_bins)
        if decimation is None:
            decimation = max(1, min(8, int(n_k / (2.0 * half_bins * 1.6))))
        self.decimation = int(decimation)
        k = np.arange(n_k, dtype=np.float64)
        self._k = k
        mix = np.exp(-1j * self.omega_c * k)

        # ESPRIT branch: mix, low-pass (cut-off at the band edge), decimate (valid part only).
        d = self.decimation
        if d > 1:
            taps = 4 * d + 1
            # pass band over the whole decimated band so that the noise stays white for MDL; the transition
            # band aliases in, which only affects ESPRIT's start (a spurious start is pruned by the fit)
            cutoff = min(0.95, max(half_bins / (n_k / 2.0), 1.2 / d))
            h = firwin(taps, cutoff)
        else:
            taps, h = 1, np.ones(1)
        n_dec = (n_k - taps) // d + 1
        if n_dec < 6:
            raise MeasureError(f"EspritStage: decimation {d} leaves {n_dec} samples per antenna (need >= 6)")
        fdec = np.zeros((n_k, n_dec), dtype=np.complex128)
        for n in range(n_dec):
            fdec[n * d : n * d + taps, n] = h[::-1] if d > 1 else h
        self._fdec = (fdec * mix[:, None]).astype(np.complex128)
        self.n_dec = n_dec

        # Least-squares branch: modulated Slepian basis of the band (orthonormal, white noise).
        # time-bandwidth NW one bin wider than the band, 2 NW - 1 tapers (all but the last > 99 % concentrated):
        # for a 0.20-0.42 m window an echo in the window keeps >= -0.2 dB of its energy, in the guard >= -0.5 dB,
        # while one 7 bins from the centre (the TX->RX leakage at 2 cm) keeps -28 dB and 17 bins -41 dB
        nw = half_bins + 1.0
        n_basis = max(4, int(math.floor(2.0 * nw)) - 1)
        tapers = dpss(n_k, nw, n_basis)  # [n_basis, K], orthonormal rows
        self._basis_c = np.ascontiguousarray((tapers * np.conj(mix)[None, :]).conj().T)  # [K, n_basis]
        self.n_basis = n_basis
        # the compiled fit's fixed-basis arguments without fixed echoes (unused there: Q = 0)
        self._no_fixed = (
            np.zeros((self.n_rx, n_basis, 0), dtype=np.complex128),
            np.zeros((self.n_rx, n_basis, n_basis), dtype=np.complex128),
            np.zeros((self.n_rx, n_basis, 0), dtype=np.complex128),
        )
        # one product gives both branches
        self._proj = np.ascontiguousarray(np.concatenate([self._fdec, self._basis_c], axis=1))
        self._proj64 = self._proj.astype(np.complex64)
        # tables of the model column and its derivatives over the band (see _columns)
        self._tab_h = self.bin_omega / 128.0
        self._tab_ih = 1.0 / self._tab_h
        span = (half_bins + 2.0) * self.bin_omega
        self._tab_w0 = self.omega_c - span
        self._tab_n = int(math.ceil(2.0 * span / self._tab_h)) + 1
        grid_w = self._tab_w0 + self._tab_h * np.arange(self._tab_n)
        e = np.exp(1j * np.outer(grid_w, k))
        t0, t1, t2 = e @ self._basis_c, (e * (1j * k)) @ self._basis_c, (e * (-(k**2))) @ self._basis_c
        h = self._tab_h
        # per node: [f(n), h f'(n), f(n+1), h f'(n+1)] for the value (f = t0) and the derivative (f = t1)
        nxt = np.arange(1, self._tab_n + 1).clip(max=self._tab_n - 1)
        tv = np.stack([t0, h * t1, t0[nxt], h * t1[nxt]], axis=1)  # [n, 4, n_basis]
        td = np.stack([t1, h * t2, t1[nxt], h * t2[nxt]], axis=1)
        self._tab_v = np.ascontiguousarray(tv)
        self._tab_vd = np.ascontiguousarray(np.concatenate([tv, td], axis=2))  # [n, 4, 2 n_basis]
        self._pow = np.arange(4.0)
        self._sin_per_step = -C_M_PER_S / (2.0 * math.pi * self.f0_hz * self.spacing_m)
        self._ridge = 1e-12
        self._eye = np.eye(2 * (self.max_order + self.static_max_order + 2))
        # [1, s, s^2, s^3] @ H = Hermite weights (h00, h10, h01, h11)
        self._hermite = np.array(
            [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [-3.0, -2.0, 3.0, -1.0], [2.0, 1.0, -2.0, 1.0]]
        )
        # the same table as cubic polynomials in s per node: [1, s, s^2, s^3] @ (H @ node) (see _column_rows)
        self._tab_vd_poly = np.ascontiguousarray(np.einsum("ij,njk->nik", self._hermite, self._tab_vd))
        self.static: StaticModel | None = None
        self._static_omega = np.zeros(0)
        self._static_sin = np.zeros(0)
        self._static_dec = np.zeros((self.n_rx, 0, n_dec), dtype=np.complex128)
        self._static_cols = np.zeros((self.n_rx, n_basis, 0), dtype=np.complex128)
        self._prev_win: int | None = None
        self._prev_release: np.ndarray | None = None  # the released static echoes of a winning H1 (None: all)
        self._prev_cost = math.inf
        self._sticky_run = 0
        self._forget()
        self._fixed_cache: dict[tuple[bytes, bytes, bytes], tuple] = {}
        self._fixed_same: tuple | None = None
        self._ring_idx = -1  # index of the pre-pour surface's edge ring among the static echoes (-1: none)

    # ---- helpers --------------------------------------------------------------------------------------
    def _omega_to_range(self, omega: np.ndarray, sin_phi: np.ndarray) -> np.ndarray:
        """Fitted common pole -> range of element 0: R = omega / beta + (M-1)/2 * d sin(phi) / 2."""
        return omega / self.beta + 0.25 * (self.n_rx - 1) * self.spacing_m * sin_phi

    def _columns(self, omega: np.ndarray, sin_phi: np.ndarray, deriv: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Model columns in the basis for echoes with array-centre poles ``omega`` [P] and ``sin_phi`` [P]:
        antenna m sees the pole omega - (m - (M-1)/2) * beta * d * sin(phi) / 2 (the wideband array term).

        Evaluated by cubic Hermite interpolation of tables of e(omega) @ conj(basis) and its first two
        derivatives on a grid of 1/128 range bin over the band (relative error < 1e-7, far below noise),
        which avoids K-point exponentials and products in the Gauss-Newton loop.

        Returns:
            v: complex [M, n_basis, P], v[m, :, p] = e(omega_{p,m}) @ conj(basis); and its derivative
            w.r.t. omega_p (same shape) when ``deriv``.
        """
        w = (omega[None, :] - self._m_c[:, None] * (self._kappa * sin_phi)[None, :]).ravel()  # [M*P]
        t = ((w - self._tab_w0) * (1.0 / self._tab_h)).clip(0.0, self._tab_n - 1.000001)
        i = t.astype(np.int64)
        powers = (t - i)[:, None] ** self._pow  # [M*P, 4]: 1, s, s^2, s^3
        weights = (powers @ self._hermite)[:, None, :]  # [M*P, 1, 4] cubic Hermite weights
        n_p = omega.shape[0]
        if not deriv:
            v = (weights @ self._tab_v[i])[:, 0]  # [M*P, n_basis]
            return v.reshape(self.n_rx, n_p, self.n_basis).transpose(0, 2, 1), None
        vd = (weights @ self._tab_vd[i])[:, 0].reshape(self.n_rx, n_p, 2 * self.n_basis).transpose(0, 2, 1)
        return vd[:, : self.n_basis], vd[:, self.n_basis :]

    def _column_rows(self, omega: np.ndarray, sin_phi: np.ndarray) -> np.ndarray:
        """The model columns and their derivatives as rows (see :meth:`_columns`): complex [M, 2P, n_basis],
        row 2p = v[m, :, p], row 2p + 1 = its derivative w.r.t. omega_p."""
        w = (omega - self._m_kappa * sin_phi).ravel()  # [M*P]
        t = np.minimum(np.maximum((w - self._tab_w0) * self._tab_ih, 0.0), self._tab_n - 1.000001)
        i = t.astype(np.int64)
        powers = ((t - i)[:, None] ** self._pow)[:, None, :]  # [M*P, 1, 4]: 1, s, s^2, s^3
        return (powers @ self._tab_vd_poly[i]).reshape(self.n_rx, 2 * omega.shape[0], self.n_basis)

    def _sin_phi(self, amps: np.ndarray) -> np.ndarray:
        """sin(angle) of each echo from its per-antenna amplitudes [P, M]: the phase step between
        neighbouring antennas is -2 pi f_0 d sin(phi) / c."""
        if self.n_rx < 2:
            return np.zeros(amps.shape[0])
        step = np.angle((amps[:, 1:] * amps[:, :-1].conj()).sum(axis=1))
        return (step * self._sin_per_step).clip(-1.0, 1.0)

    def _sin_phi_mp(self, coef: np.ndarray) -> np.ndarray:
        """:meth:`_sin_phi` of the amplitudes given as complex [M, P] (the same products and sums)."""
        if self.n_rx < 2:
            return np.zeros(coef.shape[1])
        z = (coef[1:] * coef[:-1].conj()).sum(axis=0)
        return np.minimum(np.maximum(np.arctan2(z.imag, z.real) * self._sin_per_step, -1.0), 1.0)

    def _fit_reference(
        self,
        yb: np.ndarray,
        omega_free: np.ndarray,
        omega_fix: np.ndarray,
        sin_fix: np.ndarray,
        prior_mean: np.ndarray,
        prior_w: np.ndarray,
        noise_var: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        """Variable-projection Gauss-Newton on the free poles with fixed poles (regularized amplitudes): the
        literal form, the whole [M, n_basis + Q, Q + P] system solved at every step. :meth:`_fit` computes the
        same with the fixed columns eliminated once; this one is its reference (tests) and its fallback when
        a reduced system is exactly singular.

        The free echoes' angles are re-estimated from their amplitudes after every step (they enter the
        model only through the small per-antenna pole shift).

        Args:
            yb: complex [M, n_basis], the frame in the basis.
            omega_free: float [P] initial free array-centre poles [rad/sample].
            omega_fix: float [Q] fixed (clutter) poles; sin_fix: float [Q] their sin(angle).
            prior_mean: complex [Q, M] prior means of the fixed echoes' amplitudes.
            prior_w: float [Q], sqrt of the prior precision relative to the noise (sigma / sigma_prior);
                0 leaves an amplitude free.
            noise_var: noise power per sample, or None to estimate it from the residual.
        Returns:
            (omega_free [P], sin_phi_free [P], amps_free [P, M], amps_fix [Q, M], noise_var, omega_std [P]).
        """
        q = omega_fix.shape[0]
        p = omega_free.shape[0]
        nb = self.n_basis
        n_m = self.n_rx
        b = np.zeros((n_m, nb + q, 1), dtype=np.complex128)  # per antenna: data, then prior rows
        b[:, :nb, 0] = yb
        b[:, nb:, 0] = (prior_w[:, None] * prior_mean).T
        a = np.zeros((n_m, nb + q, q + p), dtype=np.complex128)  # model matrices, fixed columns first
        if q:
            cached = self._static_cols
            same = cached.shape[2] == q and np.array_equal(omega_fix, self._static_omega)
            a[:, :nb, :q] = cached if same else self._columns(omega_fix, sin_fix, False)[0]
            a[:, nb + np.arange(q), np.arange(q)] = prior_w
        om = omega_free.astype(np.float64).copy()
        sp = np.zeros(p)
        step_max = 0.5 * self.bin_omega
        tol = 1e-3 * self.bin_omega  # 0.04 mm of range
        gram_j = None
        rhs = np.zeros((n_m, nb + q, 1 + p), dtype=np.complex128)  # [data | d(model)/d(omega)] per antenna
        rhs[:, :, :1] = b
        dvt = rhs[:, :, 1:]
        best: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None  # cost, poles, sin, step
        final = p == 0
        for it in range(self.n_iter + 2):
            if p:
                v_free, dv = self._columns(om, sp, True)
                a[:, :nb, q:] = v_free
                dvt[:, :nb] = dv
            ah = a.conj().transpose(0, 2, 1)
            gram = ah @ a
            try:
                sol = np.linalg.solve(gram, ah @ rhs)  # [M, Q+P, 1+P]
            except np.linalg.LinAlgError:
                # coincident columns (a free pole on a released static echo): a tiny ridge keeps it solvable
                diag = np.trace(gram, axis1=1, axis2=2).real[:, None, None]
                gram = gram + self._ridge * diag * self._eye[: q + p, : q + p]
                sol = np.linalg.solve(gram, ah @ rhs)
            coef = sol[:, :, 0]
            res = b[:, :, 0] - (a @ coef[:, :, None])[:, :, 0]
            if final:
                break
            cost = float((res.real**2 + res.imag**2).sum())
            if best is not None and cost > best[0]:
                # the step overshot (poles a fraction of a bin apart): back off half-way from the best point
                step = 0.5 * best[3]
                best = (best[0], best[1], best[2], step)
                om, sp = best[1] + step, best[2]
                final = it >= self.n_iter or np.max(np.abs(step)) < tol
                if final:
                    om = best[1]
                continue
            # Kaufman Jacobian J[(m, r), p] = pdv[m, r, p] * c[m, p], pdv = P_perp dv per antenna
            pdv = dvt - a @ sol[:, :, 1:]
            c = coef[:, q:]  # [M, P]
            pdv_h = pdv.conj().transpose(0, 2, 1)
            cc = c.conj()
            gram_j = ((pdv_h @ pdv) * (cc[:, :, None] * c[:, None, :])).sum(axis=0).real
            grad = ((pdv_h @ res[:, :, None])[:, :, 0] * cc).sum(axis=0).real
            delta = _solve_pd(gram_j, grad)
            if not np.all(np.isfinite(delta)):
                break
            step = delta * min(1.0, step_max / max(float(np.max(np.abs(delta))), 1e-300))
            best = (cost, om.copy(), sp.copy(), step)
            om = om + step
            sp = self._sin_phi(c.T)
            if np.max(np.abs(step)) < tol:
                break  # converged: the amplitudes of this evaluation stand (the pole moved < tol)
            final = it >= self.n_iter - 1
        res_all = b[:, :, 0] - (a @ coef[:, :, None])[:, :, 0]
        res = res_all[:, :nb]
        self._last_cost = float(np.sum(np.abs(res_all) ** 2))  # data misfit + prior penalty (times sigma^2)
        dof = max(yb.size - (q + p) * n_m - p, 1)
        rss = float(np.sum(np.abs(res) ** 2))
        nv = rss / dof if noise_var is None else float(noise_var)
        om_std = np.full(p, math.nan)
        if p and gram_j is not None:
            try:
                om_std = np.sqrt(np.maximum(np.diag(np.linalg.inv(gram_j)), 0.0) * nv / 2.0)
            except np.linalg.LinAlgError:
                pass
        amps = coef.T  # [Q+P, M]
        if p:
            sp = self._sin_phi(amps[q:])
        return om, sp, amps[q:], amps[:q], nv, om_std

    def _fixed_basis(self, omega_fix: np.ndarray, sin_fix: np.ndarray, prior_w: np.ndarray) -> tuple:
        """Orthogonal decomposition of the fixed part of the model, per antenna (cached per fixed model).

        The fixed columns with their prior rows, F = [[A_q], [diag(prior_w)]] (complex [M, n_basis + Q, Q]),
        are factored F = Q_f R (complete QR: Q = [Q_f | N], N an orthonormal basis of the complement, [M,
        n_basis + Q, n_basis]). The free problem min ||b - F c_q - [V; 0] c_p|| over c_q is then
        min ||N^H b - N_d^H V c_p|| (N_d: the data rows of N): an [M, n_basis, P] problem.

        Returns:
            (a_q [M, n_basis, Q] the fixed columns, conj(N_d) [M, n_basis, n_basis], conj(N) [M, n_basis + Q,
            n_basis], (R^-1 Q_f^H)^T [M, n_basis + Q, Q]).
        """
        same = self._fixed_same  # the same three arrays as the last call (every frame's H0 and H1): no hashing
        if same is not None and same[0] is omega_fix and same[1] is sin_fix and same[2] is prior_w:
            return same[3]
        key = (omega_fix.tobytes(), sin_fix.tobytes(), np.asarray(prior_w, dtype=np.float64).tobytes())
        hit = self._fixed_cache.get(key)
        if hit is not None:
            self._fixed_same = (omega_fix, sin_fix, prior_w, hit)
            return hit
        q, nb, n_m = omega_fix.shape[0], self.n_basis, self.n_rx
        same = self._static_cols.shape[2] == q and np.array_equal(omega_fix, self._static_omega)
        a_q = self._static_cols if same else self._columns(omega_fix, sin_fix, False)[0]
        f = np.zeros((n_m, nb + q, q), dtype=np.complex128)
        f[:, :nb] = a_q
        f[:, nb + np.arange(q), np.arange(q)] = prior_w
        qmat, r = np.linalg.qr(f, mode="complete")
        n_c = np.ascontiguousarray(qmat[:, :, q:].conj())
        # c_q = R^-1 Q_f^H (b - [V; 0] c_p): the rows of (R^-1 Q_f^H)^T, [M, n_basis + Q, Q]
        k_t = np.ascontiguousarray(
            (np.linalg.inv(r[:, :q]) @ qmat[:, :, :q].conj().transpose(0, 2, 1)).transpose(0, 2, 1)
        )
        out = (np.ascontiguousarray(a_q), np.ascontiguousarray(n_c[:, :nb]), n_c, k_t)
        if len(self._fixed_cache) >= 8:
            self._fixed_cache.clear()
        self._fixed_cache[key] = out
        self._fixed_same = (omega_fix, sin_fix, prior_w, out)
        return out

    def _fit(
        self,
        yb: np.ndarray,
        omega_free: np.ndarray,
        omega_fix: np.ndarray,
        sin_fix: np.ndarray,
        prior_mean: np.ndarray,
        prior_w: np.ndarray,
        noise_var: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        """Variable-projection Gauss-Newton on the free poles with fixed poles (regularized amplitudes): the
        compiled kernel (:func:`radareye.measure._jit.fit_core`) when the stage has it, else
        :meth:`_fit_numpy`; the same steps, results equal to rounding. Args / Returns: as
        :meth:`_fit_reference`; also sets ``self._last_cost``."""
        kern = self._kern
        if kern is None:
            return self._fit_numpy(yb, omega_free, omega_fix, sin_fix, prior_mean, prior_w, noise_var)
        q = omega_fix.shape[0]
        p = omega_free.shape[0]
        n_m = self.n_rx
        if q:
            a_q, _, n_c, k_t = self._fixed_basis(omega_fix, sin_fix, prior_w)
        else:
            a_q, n_c, k_t = self._no_fixed
        status, om, sp, c, c_q, nv, om_std, cost = kern.fit(
            np.ascontiguousarray(yb, dtype=np.complex128),
            np.ascontiguousarray(prior_mean, dtype=np.complex128).reshape(q, n_m),
            np.ascontiguousarray(prior_w, dtype=np.float64).reshape(q),
            n_c,
            k_t,
            a_q,
            np.ascontiguousarray(omega_free, dtype=np.float64),
            self._tab_vd_poly,
            self._tab_w0,
            self._tab_ih,
            self._tab_n - 1.000001,
            self._m_kappa_flat,
            self.n_iter,
            0.5 * self.bin_omega,
            1e-3 * self.bin_omega,
            self._sin_per_step,
            math.nan if noise_var is None else float(noise_var),
            max(yb.size - (q + p) * n_m - p, 1),
        )
        if status:  # an amplitude system not numerically positive definite: the literal form decides
            return self._fit_reference(yb, omega_free, omega_fix, sin_fix, prior_mean, prior_w, noise_var)
        self._last_cost = cost
        return om, sp, c.T, c_q.T, nv, om_std

    def _fit_numpy(
        self,
        yb: np.ndarray,
        omega_free: np.ndarray,
        omega_fix: np.ndarray,
        sin_fix: np.ndarray,
        prior_mean: np.ndarray,
        prior_w: np.ndarray,
        noise_var: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        """Variable-projection Gauss-Newton on the free poles with fixed poles (regularized amplitudes), numpy.

        The same iteration as :meth:`_fit_reference` (same steps, step halving, stopping rules, results to
        rounding), computed in the complement of the fixed columns (:meth:`_fixed_basis`): per step only
        [M, n_basis, P] products and a [P, P] solve per antenna. Inner products are preserved by the
        orthonormal N, so the amplitudes, the misfit and Kaufman's Jacobian are those of the full system.

        Args / Returns: as :meth:`_fit_reference`; also sets ``self._last_cost`` (data misfit + prior penalty,
        times sigma^2).
        """
        q = omega_fix.shape[0]
        p = omega_free.shape[0]
        nb = self.n_basis
        n_m = self.n_rx
        if q:
            a_q, nd_c, n_c, k_t = self._fixed_basis(omega_fix, sin_fix, prior_w)
            b = np.empty((n_m, nb + q), dtype=np.complex128)  # per antenna: data, then prior rows
            b[:, :nb] = yb
            b[:, nb:] = (prior_w[:, None] * prior_mean).T
            beta = (b[:, None, :] @ n_c)[:, 0]  # [M, nb]: N^H b
        else:
            beta = yb
        om = omega_free.astype(np.float64).copy()
        sp = np.zeros(p)
        step_max = 0.5 * self.bin_omega
        tol = 1e-3 * self.bin_omega  # 0.04 mm of range
        gram_j = None
        best: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None  # cost, poles, sin, step
        c = np.zeros((n_m, 0), dtype=np.complex128)
        y_rows = np.zeros((n_m, 0, nb), dtype=np.complex128)
        final = p == 0
        lapack = _lapack()
        bd_rows, bd_cols = _block_diag_index(n_m, p)
        sp_of_c: np.ndarray | None = None
        for it in range(self.n_iter + 2) if p else ():
            y_rows = self._column_rows(om, sp)  # [M, 2P, nb]: rows v_0, dv_0, v_1, dv_1, ...
            yr = y_rows @ nd_c if q else y_rows
            ut, dut = yr[:, ::2], yr[:, 1::2]  # [M, P, nb] (rows: the reduced columns and derivatives)
            # one product for U^H [beta | U | dU]: column 0 beta, 1 + 2p u_p, 2 + 2p du_p
            g = ut.conj() @ np.concatenate([beta[:, None, :], yr], axis=1).transpose(0, 2, 1)  # [M, P, 1 + 2P]
            # U^+ [beta | dU] for every antenna at once: one Cholesky solve of the block-diagonal system (the
            # blocks' factors are those of each antenna's [P, P] system: the zeros between them stay zero)
            bd = np.zeros((n_m * p, n_m * p), dtype=np.complex128)
            bd[bd_rows, bd_cols] = g[:, :, 1::2].reshape(-1)
            _, sol, info = lapack.zposv(bd, g[:, :, ::2].reshape(n_m * p, 1 + p))
            if info != 0:  # not numerically positive definite (coincident columns): the literal form decides
                return self._fit_reference(yb, omega_free, omega_fix, sin_fix, prior_mean, prior_w, noise_var)
            sol = sol.reshape(n_m, p, 1 + p)  # [M, P, 1+P]
            c = sol[:, :, 0]  # [M, P]
            if final:
                break
            res = beta - (c[:, None, :] @ ut)[:, 0]  # [M, nb]
            cost = float(np.vdot(res, res).real)
            if best is not None and cost > best[0]:
                # the step overshot (poles a fraction of a bin apart): back off half-way from the best point
                step = 0.5 * best[3]
                best = (best[0], best[1], best[2], step)
                om, sp = best[1] + step, best[2]
                final = it >= self.n_iter or np.max(np.abs(step)) < tol
                if final:
                    om = best[1]
                continue
            # Kaufman Jacobian J[(m, r), p] = pdv[m, r, p] * c[m, p], pdv = P_perp dv per antenna
            pdv = dut - sol[:, :, 1:].transpose(0, 2, 1) @ ut  # [M, P, nb] rows
            jac = (pdv * c[:, :, None]).transpose(1, 0, 2).reshape(p, n_m * nb)  # [P, M nb]
            jac_c = jac.conj()
            gram_j = (jac_c @ jac.T).real
            grad = (jac_c @ res.ravel()).real
            delta = _solve_pd_real(gram_j, grad)
            d_max = float(np.abs(delta).max())  # NaN or inf unless every entry is finite
            if not math.isfinite(d_max):
                break
            scale = min(1.0, step_max / max(d_max, 1e-300))
            step = delta * scale
            best = (cost, om, sp, step)  # om, sp are rebound below, never changed in place
            om = om + step
            sp = self._sin_phi_mp(c)
            if d_max * scale < tol:  # = max |step| (scaling by a positive number keeps the order)
                sp_of_c = sp  # the angles of these amplitudes: the returned ones
                break  # converged: the amplitudes of this evaluation stand (the pole moved < tol)
            final = it >= self.n_iter - 1
        # the full residual at the last evaluation: fixed amplitudes from R c_q = Q_f^H (b - [V; 0] c_p)
        model_free = (c[:, None, :] @ y_rows[:, ::2])[:, 0]  # [M, nb]: V c_p
        if q:
            b[:, :nb] -= model_free
            c_q = (b[:, None, :] @ k_t)[:, 0]  # [M, Q]
            res = b[:, :nb] - (a_q @ c_q[:, :, None])[:, :, 0]
            res_prior = prior_w[None, :] * (prior_mean.T - c_q)
            rss = float(np.vdot(res, res).real)
            self._last_cost = rss + float(np.vdot(res_prior, res_prior).real)
        else:
            c_q = np.zeros((n_m, 0), dtype=np.complex128)
            res = yb - model_free
            rss = self._last_cost = float(np.vdot(res, res).real)
        dof = max(yb.size - (q + p) * n_m - p, 1)
        nv = rss / dof if noise_var is None else float(noise_var)
        om_std = np.full(p, math.nan)
        if p and gram_j is not None:
            chol, info = _lapack().dpotrf(gram_j)
            if info == 0:
                inv, info = _lapack().dpotri(chol)
            if info == 0:  # dpotri fills the upper triangle: its diagonal is that of inv(gram_j)
                om_std = np.sqrt(np.maximum(inv.diagonal(), 0.0) * (nv / 2.0))
            else:
                try:
                    om_std = np.sqrt(np.maximum(np.diag(np.linalg.inv(gram_j)), 0.0) * nv / 2.0)
                except np.linalg.LinAlgError:
                    pass
        if p:
            sp = sp_of_c if sp_of_c is not None else self._sin_phi_mp(c)
        return om, sp, c.T, c_q.T, nv, om_std

    def _band_m(self, guard_bins: float) -> tuple[float, float]:
        """The range window widened by ``guard_bins`` on each side [m] (open interval)."""
        lo, hi = self.range_window
        g = guard_bins * self.bin_m
        return lo - g, hi + g

    def _merge_gap(self, sep_bins: float | None) -> float:
        """Pole separation [rad/sample] below which neighbours merge (``sep_bins``, default ``min_sep_bins``)."""
        return (self.min_sep_bins if sep_bins is None else sep_bins) * self.bin_omega

    def _in_band(self, omega: np.ndarray, guard_bins: float = 0.5) -> np.ndarray:
        """Poles whose range lies in the range window widened by ``guard_bins`` on each side."""
        r_lo, r_hi = self._band_m(guard_bins)
        r = omega / self.beta
        return (r > r_lo) & (r < r_hi)

    def _initial_poles(
        self, y: np.ndarray, max_order: int, guard_bins: float = 0.5, sep_bins: float | None = None
    ) -> np.ndarray:
        """ESPRIT poles [rad/sample] within ``guard_bins`` of the window from the decimated samples y [M, n_dec],
        neighbours closer than ``sep_bins`` (default ``min_sep_bins``) merged."""
        if self._kern is not None:  # the same steps compiled (_jit.initial_core)
            y = np.ascontiguousarray(y, dtype=np.complex128)
            r_lo, r_hi = self._band_m(guard_bins)
            return self._kern.initial(
                y, int(max_order), y.shape[1] // 2, self.omega_c, self.decimation, self.beta, r_lo, r_hi,
                self._merge_gap(sep_bins),
            )  # fmt: skip
        z = esprit_poles(y, None, max_order, jit=False)
        omega = self.omega_c + np.angle(z) / self.decimation
        return self._merge(np.sort(omega[self._in_band(omega, guard_bins)]), sep_bins)

    def _seed(self, omega: np.ndarray, prior_range_m: float | None) -> np.ndarray:
        """Add a free pole at the prior when no initial pole lies within ``seed_bins`` of it (ESPRIT on one
        frame can merge two echoes a fraction of a bin apart); a seed that finds no echo is pruned later."""
        if prior_range_m is None or not math.isfinite(prior_range_m):
            return omega
        w_p = self.beta * float(prior_range_m)
        if omega.shape[0] and np.abs(omega - w_p).min() <= self.seed_bins * self.bin_omega:
            return omega
        return np.sort(np.append(omega, w_p))

    def _prune(
        self, fit: tuple, yb: np.ndarray, om_c: np.ndarray, sin_c: np.ndarray, mean_c: np.ndarray, w_c: np.ndarray
    ) -> tuple:
        """Drop free echoes whose integrated SNR (K * sum_m |a_m|^2 / sigma^2) is below ``min_snr`` and refit."""
        om, _, amps, _, nv, _ = fit
        if om.shape[0] == 0:
            return fit
        snr = self.n_k * (np.abs(amps) ** 2).sum(axis=1) / max(nv, 1e-300)
        weak = snr < self.min_snr
        if not weak.any():
            return fit
        return self._fit(yb, om[~weak], om_c, sin_c, mean_c, w_c, None)

    def _merge(self, omega: np.ndarray, sep_bins: float | None = None) -> np.ndarray:
        """Sorted poles with neighbours closer than ``sep_bins`` (default ``min_sep_bins``) merged into their
        mean: an echo seen from an angle has slightly different poles on the antennas (the wideband array
        term), which ESPRIT's common-pole model can split into a close pair."""
        if omega.shape[0] < 2:
            return omega
        gap = self._merge_gap(sep_bins)
        apart = np.diff(omega) > gap
        if apart.all():  # no neighbours to merge (the usual case)
            return omega
        groups = np.concatenate([[0], np.cumsum(apart)])
        return np.array([omega[groups == g].mean() for g in range(groups[-1] + 1)])

    def _candidates(
        self,
        omega: np.ndarray,
        sin_phi: np.ndarray,
        amps: np.ndarray,
        om_std: np.ndarray,
        noise_var: float,
        labels: list[str],
    ) -> list[Candidate]:
        if omega.shape[0] == 0:
            return []
        rng_m = self._omega_to_range(omega, sin_phi).tolist()
        steer = np.exp(1j * self._steer_phase * sin_phi[:, None])  # removes the array phase of each echo
        a_mean = (amps * steer).sum(axis=1) / amps.shape[1]  # = np.mean (the same sum, then the division)
        score = (np.abs(a_mean) ** 2 / noise_var if noise_var > 0 else np.full(omega.shape[0], math.nan)).tolist()
        ang = np.arcsin(sin_phi).tolist()
        std = (om_std / self.beta).tolist()
        a_list = a_mean.tolist()
        out = [Candidate(rng_m[i], ang[i], a_list[i], score[i], labels[i], std[i]) for i in range(omega.shape[0])]
        out.sort(key=lambda c: -abs(c.amplitude))
        return out

    def _off_static(self, omega: np.ndarray, among: np.ndarray | None = None) -> np.ndarray:
        """bool [P]: poles farther than ``merge_bins`` from every static echo (those on one are that echo);
        given ``among`` (bool [Q]), from every static echo it selects."""
        om_c = self._static_omega if among is None else self._static_omega[among]
        if omega.shape[0] == 0 or om_c.shape[0] == 0:
            return np.ones(omega.shape[0], dtype=bool)
        d = np.abs(omega[:, None] - om_c[None, :]).min(axis=1)
        return d >= self.merge_bins * self.bin_omega

    def _lost(self, om_free: np.ndarray, prior_range_m: float | None, keep_c: np.ndarray | None = None) -> bool:
        """No free echo within ``seed_bins`` of the prior (nor, given ``keep_c``, a kept static echo)."""
        if prior_range_m is None:
            return False
        w_p = self.beta * float(prior_range_m)
        tol = self.seed_bins * self.bin_omega
        if om_free.shape[0] and not np.abs(om_free - w_p).min() > tol:  # (a NaN prior: not lost, as H0 had it)
            return False
        om_k = self._static_omega if keep_c is None else self._static_omega[keep_c]
        return keep_c is None or om_k.shape[0] == 0 or np.abs(om_k - w_p).min() > tol

    def _forget(self) -> None:
        """Clear the state carried from frame to frame (warm starts, the sticky hypothesis)."""
        self._prev_free = None
        self._since_esprit = 0
        self._prev_explained = True
        self._win(None, math.inf, sticky=False)

    def _win(self, hypothesis: int | None, cost: float, sticky: bool) -> None:
        """Record the frame's decision for the sticky hypothesis: which won (None: H1 not tried), its cost."""
        self._prev_win = hypothesis
        self._prev_cost = cost
        self._sticky_run = self._sticky_run + 1 if sticky else 0

    def _fit_h0(
        self, y: np.ndarray, yb: np.ndarray, prior_range_m: float | None, chi2_max: float
    ) -> tuple[tuple, float, float, bool, np.ndarray]:
        """H0: every static echo as learned (amplitudes held by the prior), the free poles from a warm start
        or ESPRIT on the frame minus the mean clutter. Returns (fit, penalized cost, misfit, lost, start
        poles); updates the warm-start state."""
        st = self.static
        om_c, sin_c, w_prior = self._static_omega, self._static_sin, self._static_w
        warm = self.warm_frames > 0 and self._prev_free is not None and self._since_esprit < self.warm_frames
        warm = warm and (self._prev_explained or not self.warm_needs_fit)
        while True:
            if warm:  # the previous frame's free echoes as the start
                omega0 = self._seed(self._prev_free, prior_range_m)
            else:  # ESPRIT on the frame minus the mean clutter (a start only: the fit sees the data)
                y0 = y - self._static_dec_mean
                omega0 = self._seed(self._initial_poles(y0, self.max_order), prior_range_m)
            fit = self._prune(
                self._fit(yb, omega0, om_c, sin_c, st.amplitudes, w_prior, None),
                yb,
                om_c,
                sin_c,
                st.amplitudes,
                w_prior,
            )
            misfit = self._last_cost / st.noise_var
            lost = self._lost(fit[0], prior_range_m)
            if warm and (lost or misfit > chi2_max):
                warm = False  # the previous echoes no longer explain the frame: start from ESPRIT
                continue
            break
        self._since_esprit = self._since_esprit + 1 if warm else 0
        self._prev_explained = not lost and misfit <= chi2_max
        cost = misfit + 2.0 * fit[0].shape[0] * (1 + 2 * self.n_rx)
        return fit, cost, misfit, lost, omega0

    def _fit_h1(
        self, yb: np.ndarray, om1: np.ndarray, prior_range_m: float | None, release: np.ndarray | None = None
    ) -> tuple[tuple, np.ndarray, float]:
        """H1: the free poles ``om1`` (none on a released static echo) and the static amplitudes selected by
        ``release`` (bool [Q]; None: every one; H1t otherwise) released, the others held by their prior; a
        released static echo whose integrated SNR is below ``drop_snr`` leaves the model. Returns (fit, kept
        static echoes bool [Q], penalized cost: misfit + prior penalty + 2 per real parameter, the released
        amplitudes counted, the held ones not)."""
        st = self.static
        om_c, sin_c = self._static_omega, self._static_sin
        gap = self.merge_bins * self.bin_omega
        if prior_range_m is None or np.abs(om_c - self.beta * float(prior_range_m)).min() >= gap:
            om1 = self._seed(om1, prior_range_m)  # not on a static echo: that column is there already
        if release is None:
            w1 = self._static_w_free  # zeros: every static amplitude released
        else:
            w1 = np.where(release, 0.0, self._static_w)
        held = self._holds_ring(prior_range_m)
        if held:
            w1 = w1.copy()
            w1[self._ring_idx] = self._static_w[self._ring_idx]
        fit1 = self._prune(self._fit(yb, om1, om_c, sin_c, st.amplitudes, w1, None), yb, om_c, sin_c, st.amplitudes, w1)
        snr_c = self.n_k * (np.abs(fit1[3]) ** 2).sum(axis=1) / st.noise_var
        keep1 = snr_c >= self.drop_snr
        if release is not None:
            keep1 |= ~release  # a held echo stays
        if held:
            keep1[self._ring_idx] = True
        if not keep1.all():
            fit1 = self._fit(yb, fit1[0], om_c[keep1], sin_c[keep1], st.amplitudes[keep1], w1[keep1], None)
        n_rel = int(keep1.sum()) if release is None else int((keep1 & release).sum())
        if held and (release is None or release[self._ring_idx]):
            n_rel -= 1
        cost1 = self._last_cost / st.noise_var + 2.0 * (fit1[0].shape[0] * (1 + 2 * self.n_rx) + n_rel * 2 * self.n_rx)
        return fit1, keep1, cost1

    def _holds_ring(self, prior_range_m: float | None) -> bool:
        """Whether H1 holds the pre-pour surface's edge ring (see ``ring_hold_m``): while the ring is still in the
        static model and a prior is given. :meth:`measure` has already dropped the ring
        (:meth:`_drop_surface_ring`) when this frame's prior lies farther than ``ring_hold_m`` from the
        learned surface."""
        return self._ring_idx >= 0 and prior_range_m is not None and math.isfinite(prior_range_m)

    def _release_set(self, fit: tuple, omega0: np.ndarray) -> np.ndarray:
        """bool [Q]: the static echoes H1t releases: those within ``merge_bins`` of a free pole of H0 (its
        start ``omega0`` or its fit) and those whose H0 amplitude left the prior by > ``release_sigma``."""
        om_c = self._static_omega
        poles = np.concatenate([fit[0], omega0])
        if poles.shape[0]:
            rel = np.abs(poles[:, None] - om_c[None, :]).min(axis=0) < self.merge_bins * self.bin_omega
        else:
            rel = np.zeros(om_c.shape[0], dtype=bool)
        dev = np.sqrt((np.abs(fit[3] - self.static.amplitudes) ** 2).mean(axis=1)) / np.maximum(self._static_sig, 1e-30)
        return rel | (dev > self.release_sigma)

    # ---- the interface --------------------------------------------------------------------------------
    def reset(self) -> None:
        self.static = None
        self._ring_idx = -1
        self._static_omega = np.zeros(0)
        self._static_sin = np.zeros(0)
        self._static_dec = np.zeros((self.n_rx, 0, self.n_dec), dtype=np.complex128)
        self._static_cols = np.zeros((self.n_rx, self.n_basis, 0), dtype=np.complex128)
        self._fixed_cache.clear()
        self._fixed_same = None
        self._forget()

    def _merge_close_pairs(
        self,
        yb: np.ndarray,
        om: np.ndarray,
        sin_phi: np.ndarray,
        amps: np.ndarray,
        nv: float,
        var: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Model order by AIC for close pairs of a static fit: while the closest two free echoes lie within
        ``pair_bins``, the fit with the pair replaced by one echo (at their magnitude-weighted mean) is tried and
        kept when its penalized misfit is not larger. Two echoes a small fraction of a bin apart that the data
        do not resolve come out of the Gauss-Newton fit as an ill-conditioned pair (large antiphase amplitudes,
        ranges several millimetres either side): a liquid surface and its edge ring at low SNR gave such
        pairs, 1 cm apart, whose far member started the surface's path.

        Args / Returns: the fit (poles [P], sin [P], amplitudes [P, M], noise variance) of ``yb`` (complex [M,
        n_basis]); ``var`` the known noise variance of ``yb`` (None: the fit's residual estimate ``nv``)."""
        if self.pair_bins <= 0:
            return om, sin_phi, amps, nv
        k_real = 1 + 2 * self.n_rx
        none = np.zeros(0)
        empty = np.zeros((0, self.n_rx), dtype=np.complex128)
        cost = self._last_cost
        while om.shape[0] >= 2:
            v = var if var is not None else nv
            if not v > 0.0:
                break
            order = np.argsort(om)
            gaps = np.diff(om[order])
            i = int(np.argmin(gaps))
            if gaps[i] > self.pair_bins * self.bin_omega:
                break
            a, b = order[i], order[i + 1]
            ma, mb = np.abs(amps[a]).mean(), np.abs(amps[b]).mean()
            start = np.append(np.delete(om, [a, b]), (ma * om[a] + mb * om[b]) / max(ma + mb, 1e-300))
            fit = self._fit(yb, np.sort(start), none, none, empty, none, var)
            if self._last_cost / v + 2.0 * fit[0].shape[0] * k_real > cost / v + 2.0 * om.shape[0] * k_real:
                self._last_cost = cost
                break
            om, sin_phi, amps, nv, cost = fit[0], fit[1], fit[2], fit[4], self._last_cost
        return om, sin_phi, amps, nv

    def _bottom_hypothesis(
        self,
        yb: np.ndarray,
        om: np.ndarray,
        sin_phi: np.ndarray,
        amps: np.ndarray,
        ranges: np.ndarray,
        cost_free: float,
        var: float,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The static fit with the bottom at its known range (see ``bottom_bins``), if the data prefer it.

        Args: the mean pre-pour frame in the basis ``yb`` (complex [M, n_basis]), the free fit (poles [P], sin
        [P], amplitudes [P, M], ranges [P] [m]), its misfit ``cost_free`` (times sigma^2) and the noise
        variance ``var`` of ``yb``. Returns (poles, sin, amplitudes, ranges) of the chosen model: the fixed
        bottom echoes first.
        """
        geo = self.geometry
        h = float(geo.radar_height_m)
        # the echo the bottom may replace: the free echo nearest H that is not beyond it (those beyond are the
        # table and the floor seen through the bottom)
        dist = np.where(ranges <= h + 1e-3, np.abs(ranges - h), np.inf)
        if not dist.min() <= self.bottom_bins * self.bin_m or not var > 0.0:
            return om, sin_phi, amps, ranges
        if cost_free / var <= self.bottom_chi2 * yb.size:
            return om, sin_phi, amps, ranges  # the free echoes explain the frames: nothing to replace
        # the bottom is seen only through an empty container: liquid is opaque, so an echo between the rim (the
        # window's start when the container height is unknown) and the bottom as strong as the one the bottom
        # would replace is a surface or an object above the bottom
        mag = np.abs(amps).mean(axis=1)
        i_rep = int(np.argmin(dist))
        lo = self.range_window[0]
        h_c = getattr(geo, "container_height_m", None)
        if h_c is not None and geo.container_radius_m is not None:
            lo = math.hypot(h - float(h_c), float(geo.container_radius_m)) + 0.01
        inside = (ranges >= lo) & (ranges < h - self.bottom_bins * self.bin_m)
        if (mag[inside] >= mag[i_rep]).any():
            return om, sin_phi, amps, ranges
        near = np.arange(om.shape[0]) == i_rep  # the others are started where they were
        a = geo.container_radius_m
        r_fix = np.array([h, math.hypot(h, float(a))] if a else [h])
        s_fix = np.full(r_fix.shape[0], math.sin(-float(geo.tilt_rad)))
        om_fix = self.beta * (r_fix - 0.25 * (self.n_rx - 1) * self.spacing_m * s_fix)
        n_fix = r_fix.shape[0]
        om_b, sin_b, amps_b, amps_fix, _, _ = self._fit(
            yb,
            om[~near],
            om_fix,
            s_fix,
            np.zeros((n_fix, self.n_rx), dtype=np.complex128),
            np.zeros(n_fix),
            var,
        )
        k_real = 1 + 2 * self.n_rx  # real parameters of a free echo: its pole and M complex amplitudes
        aic_free = cost_free / var + 2.0 * om.shape[0] * k_real
        aic_b = self._last_cost / var + 2.0 * (om_b.shape[0] * k_real + n_fix * 2 * self.n_rx)
        if aic_b > aic_free:
            return om, sin_phi, amps, ranges
        # the bottom pair must stand for the echo it replaced, not mop up a residual beside a free echo that
        # moved onto the bottom: no free echo may end within half of ``bottom_bins`` of H
        r_b = self._omega_to_range(om_b, sin_b)
        if r_b.shape[0] and np.abs(r_b - h).min() <= 0.5 * self.bottom_bins * self.bin_m:
            return om, sin_phi, amps, ranges
        om = np.concatenate([om_fix, om_b])
        sin_phi = np.concatenate([s_fix, sin_b])
        return om, sin_phi, np.concatenate([amps_fix, amps_b]), self._omega_to_range(om, sin_phi)

    def learn_static(self, spectra: Sequence[Spectrum], surface_range_m: float | None = None) -> StaticModel:
        """Learn the static echoes from pre-pour frames (the echo nearest ``surface_range_m`` left out).

        Args:
            spectra: at least 2 complete pre-pour frames (the surface does not move); frames that lost bytes
                are not learned from (counted in ``StaticModel.n_incomplete``).
            surface_range_m: range of the pre-pour surface echo [m]: the learned echo nearest it (within
                ``exclude_bins``) is left out; None keeps every echo as clutter.
        Returns:
            the :class:`StaticModel`, also kept for :meth:`measure`.
        """
        complete = [s for s in spectra if s.complete]
        if len(complete) < 2:
            raise MeasureError(
                f"learn_static needs at least 2 complete pre-pour frames, got {len(complete)} "
                f"({len(spectra) - len(complete)} with lost bytes)"
            )
        xs = np.stack([check_r(self.cfg, s) for s in complete]).astype(np.complex128)  # [T, M, K]
        n_t = xs.shape[0]
        mean = xs.mean(axis=0)
        yb_all = (xs.reshape(-1, self.n_k) @ self._basis_c).reshape(n_t, self.n_rx, self.n_basis)
        yb_mean = yb_all.mean(axis=0)
        noise_var = float(np.mean(np.abs(yb_all - yb_mean) ** 2) * n_t / (n_t - 1))
        # static echoes anywhere in the band (the window plus its guard) are learned: an echo just outside
        # the window still reaches the basis and must be in the model
        omega0 = self._initial_poles(
            mean @ self._fdec, self.static_max_order, self.guard_bins + 1.0, self.static_min_sep_bins
        )
        none = np.zeros(0)
        empty = np.zeros((0, self.n_rx), dtype=np.complex128)
        # (identical frames, e.g. one frame given twice: no spread to learn the noise from, the residual tells)
        fit_var = noise_var / n_t if noise_var > 0.0 else None
        om, sin_phi, amps, _, nv, _ = self._fit(yb_mean, omega0, none, none, empty, none, fit_var)
        om, sin_phi, amps, nv = self._merge_close_pairs(yb_mean, om, sin_phi, amps, nv, fit_var)
        ranges = self._omega_to_range(om, sin_phi)
        if self.bottom_bins > 0 and self.geometry is not None and om.shape[0]:
            cost_free = self._last_cost
            om, sin_phi, amps, ranges = self._bottom_hypothesis(
                yb_mean, om, sin_phi, amps, ranges, cost_free, fit_var if fit_var is not None else nv
            )
        keep = np.ones(om.shape[0], dtype=bool)
        excluded = math.nan
        ring_at = math.nan  # the range of the pre-pour surface's edge ring, when learned
        if surface_range_m is not None and om.shape[0]:
            j = int(np.argmin(np.abs(ranges - surface_range_m)))
            if abs(ranges[j] - surface_range_m) <= self.exclude_bins * self.bin_m:
                keep[j] = False
                excluded = float(surface_range_m)
                a = None if self.geometry is None else self.geometry.container_radius_m
                if a is not None and self.ring_tol_m > 0:
                    d_ring = np.abs(ranges - math.hypot(float(ranges[j]), float(a)))
                    d_ring[j] = np.inf
                    if d_ring.min() <= self.ring_tol_m:
                        ring_at = float(ranges[int(np.argmin(d_ring))])
        om, amps, sin_phi, ranges = om[keep], amps[keep], sin_phi[keep], ranges[keep]
        self._ring_idx = int(np.flatnonzero(ranges == ring_at)[0]) if np.isfinite(ring_at) else -1
        # amplitude spread over the frames, the poles held fixed
        if om.shape[0]:
            v = self._columns(om, sin_phi, False)[0]  # [M, n_basis, Q]
            coef = np.stack(
                [np.linalg.lstsq(v[m], yb_all[:, m, :].T, rcond=None)[0] for m in range(self.n_rx)], axis=2
            )  # [Q, T, M]
            amp_std = np.sqrt(np.mean(np.abs(coef - coef.mean(axis=1, keepdims=True)) ** 2, axis=(1, 2)))
        else:
            amp_std = np.zeros(0)
        self._install_static(
            StaticModel(
                ranges_m=ranges,
                angles_rad=np.arcsin(sin_phi),
                amplitudes=amps,
                amplitude_std=amp_std,
                noise_var=noise_var,
                n_frames=n_t,
                surface_range_m=excluded,
                n_incomplete=len(spectra) - n_t,
            ),
            om,
            sin_phi,
        )
        self._forget()
        return self.static

    def _install_static(self, model: StaticModel, om: np.ndarray, sin_phi: np.ndarray) -> None:
        """Make ``model`` (with its poles ``om`` [Q] and sin(angle) ``sin_phi`` [Q]) the static model of
        :meth:`measure`: its fixed columns, mean clutter and amplitude priors."""
        amps, amp_std, noise_var = model.amplitudes, model.amplitude_std, model.noise_var
        self.static = model
        self._static_omega = om
        self._static_sin = sin_phi
        w = om[None, :] - self._m_c[:, None] * self._kappa * sin_phi[None, :]  # [M, Q]
        self._static_dec = np.exp(1j * w[:, :, None] * self._k) @ self._fdec  # [M, Q, n_dec]
        self._static_dec_mean = np.einsum("qm,mqn->mn", amps, self._static_dec)  # the mean clutter [M, n_dec]
        self._static_cols = self._columns(om, sin_phi, False)[0]  # [M, n_basis, Q]
        self._fixed_cache.clear()
        self._fixed_same = None
        # amplitude prior: width = the learned spread plus clutter_drift of the amplitude; weight = sigma / width
        self._static_sig = np.sqrt(amp_std**2 + (self.clutter_drift * np.abs(amps).mean(axis=1)) ** 2)
        self._static_w = math.sqrt(noise_var) / np.maximum(self._static_sig, 1e-30)
        # H1's release: each static amplitude free within h1_release_rel of its learned magnitude (1 sigma), so
        # that a vanished echo can go to zero but a noise-level one (a ghost of the rim pair's wideband array
        # term, ~2 cm from the rim) cannot take the energy of a surface settling next to it; 0: fully free
        rel = self.h1_release_rel
        if rel > 0:
            self._static_w_free = math.sqrt(noise_var) / np.maximum(rel * np.abs(amps).mean(axis=1), 1e-30)
        else:
            self._static_w_free = np.zeros(om.shape[0])

    def _drop_surface_ring(self, prior_range_m: float | None) -> None:
        """Once the surface has moved more than ``ring_hold_m`` from where it was learned, its edge ring (a static
        echo of the model so far) is gone with it: it leaves the static model for good. Kept, its column (the
        bottom's ring under the liquid) went on pulling every later fit and made H1 run on most frames."""
        if self._ring_idx < 0 or prior_range_m is None or not math.isfinite(prior_range_m) or self.static is None:
            return
        st = self.static
        if abs(float(prior_range_m) - float(st.surface_range_m)) <= self.ring_hold_m:
            return
        keep = np.arange(st.size) != self._ring_idx
        self._ring_idx = -1
        self._install_static(
            replace(
                st,
                ranges_m=st.ranges_m[keep],
                angles_rad=st.angles_rad[keep],
                amplitudes=st.amplitudes[keep],
                amplitude_std=st.amplitude_std[keep],
            ),
            self._static_omega[keep],
            self._static_sin[keep],
        )
        self._forget()

    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        """The echoes of one frame inside the range window, strongest first (see the module docstring).

        ``prior_range_m`` seeds a free pole when ESPRIT found none near it (e.g. the surface within
        ``merge_bins`` of nothing but noise-level evidence)."""
        x = check_r(self.cfg, spectrum)
        self._drop_surface_ring(prior_range_m)
        # the one K-length product in single precision (r is complex64 ADC data; its rounding, ~1e-7 of the
        # signal, is far below any noise), everything after it in double precision
        both = (x.astype(np.complex64, copy=False) @ self._proj64).astype(np.complex128)
        y = both[:, : self.n_dec]  # decimated samples [M, n_dec] (ESPRIT)
        yb = both[:, self.n_dec :]  # the frame in the band basis [M, n_basis] (least squares)
        st = self.static if self.use_static else None
        if st is None or st.size == 0:
            omega0 = self._seed(self._initial_poles(y, self.max_order), prior_range_m)
            none = np.zeros(0)
            empty = np.zeros((0, self.n_rx), dtype=complex)
            fit = self._fit(yb, omega0, none, none, empty, none, None)
            om, sp, amps, _, nv, om_std = self._prune(fit, yb, none, none, empty, none)
            return self._candidates(om, sp, amps, om_std, nv, ["echo"] * om.shape[0])

        om_c = self._static_omega
        gap = self.merge_bins * self.bin_omega
        sig_prior = self._static_sig
        n_q = om_c.shape[0]
        dof = yb.size
        chi2_max = dof + 4.0 * math.sqrt(2.0 * dof)  # what white noise of the learned power can explain
        sticky = self.sticky_ratio > 0.0 and self._prev_win is not None and self._sticky_run < self.sticky_frames
        fit = None
        h1_tried = None
        if sticky and self._prev_win == 1:
            # H1 won the previous frame: H1 alone from the previous frame's free echoes, kept when its cost
            # has not grown by more than sticky_ratio and an echo (free or a static one) is near the prior
            rel_w = self._prev_release  # the same echoes released as on the previous frame (None: all)
            start_w = self._prev_free[self._off_static(self._prev_free, rel_w)]
            h1 = self._fit_h1(yb, start_w, prior_range_m, rel_w)
            if h1[2] <= self.sticky_ratio * self._prev_cost and not self._lost(h1[0][0], prior_range_m, h1[1]):
                fit, keep_c = h1[0], h1[1]
                released = np.ones(n_q, dtype=bool) if rel_w is None else rel_w
                self._win(1, h1[2], sticky=True)
                self._since_esprit, self._prev_explained = 0, False  # H0 not tried: the next H0 starts from ESPRIT
            elif rel_w is None:
                h1_tried = (start_w, h1)
        if fit is None:
            fit, cost, misfit, lost, omega0 = self._fit_h0(y, yb, prior_range_m, chi2_max)
            keep_c = np.ones(n_q, dtype=bool)
            released = np.zeros(n_q, dtype=bool)
            # H1: the static scene changed (the bottom covered by the liquid, the rim wetted, something moved):
            # the free poles come from ESPRIT on the raw frame, those on a static echo are that echo, every
            # static echo's amplitude is released and an echo that has vanished leaves the model. Tried when
            # H0 looks wrong: a free pole sits on a static echo, the misfit is too large for noise, or no free
            # echo is near the prior. The data decide: penalized misfit + 2 per real parameter (AIC).
            near = (
                np.abs(omega0[:, None] - om_c[None, :]).min(axis=1) < gap
                if omega0.shape[0]
                else np.zeros(0, dtype=bool)
            )
            kept = sticky and self._prev_win == 0 and not lost and cost <= self.sticky_ratio * self._prev_cost
            if kept:  # H0 won the previous frame and explains this one about as well: H1 not tried
                self._win(0, cost, sticky=True)
            elif near.any() or lost or misfit > chi2_max:
                best, win = cost, 0
                full = True
                if self.h1_targeted != "off":
                    # H1t: release only the static echoes H0 got wrong; its free poles are H0's, less those on a
                    # released echo (that echo's column explains them)
                    rel = self._release_set(fit, omega0)
                    if rel.any():
                        fit_t, keep_t, cost_t = self._fit_h1(
                            yb, fit[0][self._off_static(fit[0], rel)], prior_range_m, rel
                        )
                        if cost_t < best:
                            fit, keep_c, released, best, win = fit_t, keep_t, rel, cost_t, 1
                            self._prev_release = rel
                        full = self.h1_targeted == "first" and win == 0
                if full:
                    raw = self._initial_poles(y, self.max_order)
                    start1 = raw[self._off_static(raw)]
                    same = h1_tried is not None and h1_tried[0].shape == start1.shape
                    if same and np.all(np.abs(h1_tried[0] - start1) < self.sticky_same_bins * self.bin_omega):
                        fit1, keep1, cost1 = h1_tried[1]  # ESPRIT starts where the sticky H1 did: the same fit
                    else:
                        fit1, keep1, cost1 = self._fit_h1(yb, start1, prior_range_m)
                    if cost1 < best:
                        fit, keep_c, released, best, win = fit1, keep1, np.ones(n_q, dtype=bool), cost1, 1
                        self._prev_release = None
                self._win(win, best, sticky=False)
            else:
                self._win(None, cost, sticky=False)
        om_k, sin_k, mean_k = om_c[keep_c], self._static_sin[keep_c], st.amplitudes[keep_c]
        om, sp, amps, amps_c, nv, om_std = fit
        self._prev_free = om.copy()
        dev = np.sqrt((np.abs(amps_c - mean_k) ** 2).mean(axis=1)) / np.maximum(sig_prior[keep_c], 1e-30)
        changed = released[keep_c] | (dev > self.release_sigma)
        if prior_range_m is not None and math.isfinite(prior_range_m):
            # a static echo is offered as a surface candidate only where the surface is expected (the
            # surface crossing it); elsewhere a changed static echo (the table shadowed by the stream, the
            # rim wetted) stays clutter, so that a tracker cannot lock onto a fixed range
            changed &= np.abs(om_k - self.beta * float(prior_range_m)) < self.seed_bins * self.bin_omega
        labels = ["echo"] * om.shape[0] + ["echo" if c else "clutter" for c in changed]
        all_om = np.concatenate([om, om_k])
        all_sp = np.concatenate([sp, sin_k])
        all_amp = np.concatenate([amps, amps_c], axis=0)
        all_std = np.concatenate([om_std, np.full(om_k.shape[0], math.nan)])
        return self._candidates(all_om, all_sp, all_amp, all_std, nv, labels)
