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
     Noise stays white in it and an out-of-band echo (the TX->RX leakage) is suppressed by > 60 dB. The
     least-squares fit runs here, with the exact model e(omega) @ conj(basis) (no approximation).

2. **ESPRIT** (initial poles) on the decimated samples: Hankel matrices of the 4 antennas stacked side by
   side (the antennas as extra snapshots: spatial smoothing) plus their forward-backward copies, one SVD,
   the model order by MDL (capped by ``max_order``), the rotational invariance solved by least squares,
   eigenvalues -> poles.

3. **Variable-projection Gauss-Newton** on the poles (amplitudes per antenna eliminated by linear least
   squares, Kaufman's Jacobian), a few steps: the maximum-likelihood ranges in white noise, starting from
   ESPRIT. Per-antenna complex amplitudes are free, so RX gain/phase mismatch does not bias the range. The
   angle comes from the phase progression of those amplitudes across the antennas; the range of element 0
   follows from the fitted common pole by adding the mean array delay (M-1)/2 * d sin(phi) / 2.

Static clutter in the model, not out of the data
------------------------------------------------
:meth:`EspritStage.learn_static` averages the pre-pour frames coherently (noise down by the frame count),
finds their echoes with the same estimator at a higher order, and keeps every echo except the one nearest
the given pre-pour surface range: rim, table, bottom, leakage leftovers. In :meth:`EspritStage.measure` the
learned poles are *fixed columns of the model*, their per-antenna amplitudes are regularized towards the
learned means (a Gaussian prior whose width is the learned spread plus ``clutter_drift`` of the amplitude)
and the free poles (the surface and anything new) are fitted around them. Nothing is subtracted from the
data, so an echo that changes (the bottom covered by liquid) does not leave a ghost: a free pole that lands
on a clutter pole (within ``merge_bins``) is taken as a change of that clutter echo, whose amplitude is then
released (fitted freely), and a clutter echo whose fitted amplitude left its prior by more than
``release_sigma`` standard deviations is reported as an ordinary "echo" candidate (it may be the surface).

Complexity per frame: two [M, K] x [K, ~20-30] products, one SVD of ~[14, 240], one [P, P] eigenproblem,
and per Gauss-Newton step one [P, K] complex exponential, one product with the basis and one small least
squares problem.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.measure.base import Candidate, MeasureError, MeasureStage, StaticModel, check_r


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


def esprit_poles(y: np.ndarray, order: int | None, max_order: int, rows: int | None = None) -> np.ndarray:
    """Poles of a sum of exponentials observed on several channels, by least-squares ESPRIT.

    Args:
        y: complex [channels, N], each row sum_p a_{p,c} z_p^n + noise (common poles, any amplitudes).
        order: number of poles, or None to choose it by :func:`mdl_order` (at most ``max_order``).
        max_order: cap on the order.
        rows: Hankel rows L (default N // 2).
    Returns:
        complex128 [P] poles (not forced onto the unit circle).
    """
    y = np.asarray(y, dtype=np.complex128)
    n_ch, n = y.shape
    n_rows = n // 2 if rows is None else int(rows)
    n_cols = n - n_rows + 1
    if n_rows < 2 or n_cols < 1:
        raise MeasureError(f"esprit_poles: {n} samples are too few for a Hankel matrix of {n_rows} rows")
    idx = np.arange(n_rows)[:, None] + np.arange(n_cols)[None, :]
    h = y[:, idx].transpose(1, 0, 2).reshape(n_rows, -1)  # [L, channels * cols]: channels as snapshots
    cov = h @ h.conj().T
    cov = cov + np.conj(cov[::-1, ::-1])  # forward-backward average (poles on the unit circle)
    n_snap = 2 * h.shape[1]
    from scipy.linalg import lapack

    lam, vec, info = lapack.zheevd(cov)  # ascending eigenvalues
    if info != 0:
        lam, vec = np.linalg.eigh(cov)
    cap = min(max_order, n_rows - 1)
    p = mdl_order(lam, n_snap, cap) if order is None else min(int(order), cap)
    if p == 0:
        return np.zeros(0, dtype=np.complex128)
    u = vec[:, ::-1]
    us = u[:, :p]
    u1 = us[:-1]
    phi = _solve_pd(u1.conj().T @ u1, u1.conj().T @ us[1:])  # least-squares rotational invariance
    if p == 1:
        return phi[0].astype(np.complex128)
    return np.linalg.eigvals(phi)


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
        merge_bins: a free pole closer than this to a clutter pole [bins] is taken as that clutter changing.
        release_sigma: a clutter echo whose amplitude leaves the prior by more than this many sigma is
            reported with label "echo".
        spacing_m: element spacing d [m] (default lambda/2 at the centre frequency, as the beamformer).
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
        merge_bins: float = 0.12,
        release_sigma: float = 5.0,
        spacing_m: float | None = None,
    ) -> None:
        super().__init__(cfg, grid, geometry, range_window_m)
        from scipy.signal import firwin
        from scipy.signal.windows import dpss

        self.max_order = int(max_order)
        self.static_max_order = int(static_max_order)
        self.n_iter = int(n_iter)
        self.use_static = bool(use_static)
        self.clutter_drift = float(clutter_drift)
        self.merge_bins = float(merge_bins)
        self.release_sigma = float(release_sigma)
        self.spacing_m = cfg.wavelength_m / 2.0 if spacing_m is None else float(spacing_m)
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
        nw = half_bins
        n_basis = max(4, int(math.floor(2.0 * nw)))
        tapers = dpss(n_k, nw, n_basis)  # [n_basis, K], orthonormal rows
        self._basis_c = np.ascontiguousarray((tapers * np.conj(mix)[None, :]).conj().T)  # [K, n_basis]
        self.n_basis = n_basis
        # one product gives both branches; value and derivative columns of the model in one product
        self._proj = np.ascontiguousarray(np.concatenate([self._fdec, self._basis_c], axis=1))
        self._basis2 = np.ascontiguousarray(np.concatenate([self._basis_c, (1j * k)[:, None] * self._basis_c], axis=1))
        self.static: StaticModel | None = None
        self._static_omega = np.zeros(0)
        self._static_dec = np.zeros((0, n_dec), dtype=np.complex128)

    # ---- helpers --------------------------------------------------------------------------------------
    def _omega_to_range(self, omega: np.ndarray, sin_phi: np.ndarray) -> np.ndarray:
        """Fitted common pole -> range of element 0: R = omega / beta + (M-1)/2 * d sin(phi) / 2."""
        return omega / self.beta + 0.25 * (self.n_rx - 1) * self.spacing_m * sin_phi

    def _range_to_omega(self, range_m: np.ndarray, sin_phi: np.ndarray) -> np.ndarray:
        return self.beta * (range_m - 0.25 * (self.n_rx - 1) * self.spacing_m * sin_phi)

    def _columns(self, omega: np.ndarray, deriv: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """Model columns in the basis: v_p = e(omega_p) @ conj(basis), complex [P, n_basis] (and d/domega)."""
        e = np.exp(1j * np.outer(omega, self._k))
        if not deriv:
            return e @ self._basis_c, None
        vv = e @ self._basis2
        return vv[:, : self.n_basis], vv[:, self.n_basis :]

    def _sin_phi(self, amps: np.ndarray) -> np.ndarray:
        """sin(angle) of each echo from its per-antenna amplitudes [P, M]: the phase step between
        neighbouring antennas is -2 pi f_0 d sin(phi) / c."""
        if self.n_rx < 2:
            return np.zeros(amps.shape[0])
        step = np.angle(np.sum(amps[:, 1:] * np.conj(amps[:, :-1]), axis=1))
        return np.clip(-step * C_M_PER_S / (2.0 * math.pi * self.f0_hz * self.spacing_m), -1.0, 1.0)

    def _fit(
        self,
        yb: np.ndarray,
        omega_free: np.ndarray,
        omega_fix: np.ndarray,
        prior_mean: np.ndarray,
        prior_w: np.ndarray,
        noise_var: float | None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
        """Variable-projection Gauss-Newton on the free poles with fixed poles (regularized amplitudes).

        Args:
            yb: complex [M, n_basis], the frame in the basis.
            omega_free: float [P] initial free poles [rad/sample].
            omega_fix: float [Q] fixed (clutter) poles.
            prior_mean: complex [Q, M] prior means of the fixed echoes' amplitudes.
            prior_w: float [Q], sqrt of the prior precision relative to the noise (sigma / sigma_prior);
                0 leaves an amplitude free.
            noise_var: noise power per sample, or None to estimate it from the residual.
        Returns:
            (omega_free [P], amps_free [P, M], amps_fix [Q, M], noise_var, omega_std [P]).
        """
        q = omega_fix.shape[0]
        p = omega_free.shape[0]
        nb = self.n_basis
        b = np.concatenate([yb.T, prior_w[:, None] * prior_mean], axis=0)  # [n_basis + Q, M]
        a = np.zeros((nb + q, q + p), dtype=np.complex128)  # model matrix, fixed columns first
        if q:
            a[:nb, :q] = self._columns(omega_fix, False)[0].T
            a[nb + np.arange(q), np.arange(q)] = prior_w
        om = omega_free.astype(np.float64).copy()
        step_max = 0.5 * self.bin_omega
        tol = 1e-4 * self.bin_omega
        gram_j = None
        for it in range(self.n_iter + 1):
            if p:
                v_free, dv = self._columns(om, True)
                a[:nb, q:] = v_free.T
            ah = a.conj().T
            if p == 0 or it == self.n_iter:
                coef = _solve_pd(ah @ a, ah @ b)  # [Q+P, M]
                res = b - a @ coef
                break
            # Kaufman Jacobian of the residual w.r.t. the free poles: P_perp (dv_p coef_p,m), [rows, M, P];
            # the amplitudes and the projection come from one solve with the normal matrix
            dvt = np.zeros((nb + q, p), dtype=np.complex128)
            dvt[:nb] = dv.T
            sol = _solve_pd(ah @ a, ah @ np.concatenate([b, dvt], axis=1))
            coef = sol[:, : self.n_rx]
            res = b - a @ coef
            # J[(r, m), p] = pdv[r, p] * c[p, m] with pdv = P_perp dv: its normal matrix and gradient factor
            pdv = dvt - a @ sol[:, self.n_rx :]  # [rows, P]
            c = coef[q:]  # [P, M]
            gram_j = np.real((pdv.conj().T @ pdv) * (c.conj() @ c.T))
            grad = np.real(np.sum(c.conj() * (pdv.conj().T @ res), axis=1))
            delta = _solve_pd(gram_j, grad)
            if not np.all(np.isfinite(delta)):
                break
            delta = np.clip(delta, -step_max, step_max)
            om = om + delta
            if np.max(np.abs(delta)) < tol:
                # converged: one more pass updates the amplitudes at the final poles
                v_free, _ = self._columns(om, False)
                a[:nb, q:] = v_free.T
                ah = a.conj().T
                coef = _solve_pd(ah @ a, ah @ b)
                res = b - a @ coef
                break
        dof = max(yb.size - (q + p) * self.n_rx - p, 1)
        rss = float(np.sum(np.abs(res[:nb]) ** 2))
        nv = rss / dof if noise_var is None else float(noise_var)
        om_std = np.full(p, math.nan)
        if p and gram_j is not None:
            try:
                om_std = np.sqrt(np.maximum(np.diag(np.linalg.inv(gram_j)), 0.0) * nv / 2.0)
            except np.linalg.LinAlgError:
                pass
        return om, coef[q:], coef[:q], nv, om_std

    def _in_band(self, omega: np.ndarray) -> np.ndarray:
        lo, hi = self.range_window
        r = omega / self.beta
        g = 0.5 * self.bin_m
        return (r > lo - g) & (r < hi + g)

    def _initial_poles(self, y: np.ndarray, max_order: int) -> np.ndarray:
        """ESPRIT poles [rad/sample] inside the window from the decimated samples y [M, n_dec]."""
        z = esprit_poles(y, None, max_order)
        omega = self.omega_c + np.angle(z) / self.decimation
        return np.sort(omega[self._in_band(omega)])

    def _candidates(
        self, omega: np.ndarray, amps: np.ndarray, om_std: np.ndarray, noise_var: float, labels: list[str]
    ) -> list[Candidate]:
        if omega.shape[0] == 0:
            return []
        sin_phi = self._sin_phi(amps)
        rng_m = self._omega_to_range(omega, sin_phi).tolist()
        steer = np.exp(1j * self._steer_phase * sin_phi[:, None])  # removes the array phase of each echo
        a_mean = np.mean(amps * steer, axis=1)
        score = (np.abs(a_mean) ** 2 / noise_var if noise_var > 0 else np.full(omega.shape[0], math.nan)).tolist()
        ang = np.arcsin(sin_phi).tolist()
        std = (om_std / self.beta).tolist()
        a_list = a_mean.tolist()
        out = [Candidate(rng_m[i], ang[i], a_list[i], score[i], labels[i], std[i]) for i in range(omega.shape[0])]
        out.sort(key=lambda c: -abs(c.amplitude))
        return out

    # ---- the interface --------------------------------------------------------------------------------
    def reset(self) -> None:
        self.static = None
        self._static_omega = np.zeros(0)
        self._static_dec = np.zeros((0, self.n_dec), dtype=np.complex128)

    def learn_static(self, spectra: Sequence[Spectrum], surface_range_m: float | None = None) -> StaticModel:
        """Learn the static echoes from pre-pour frames (the echo nearest ``surface_range_m`` left out).

        Args:
            spectra: at least 2 pre-pour frames (the surface does not move).
            surface_range_m: range of the pre-pour surface echo [m]; None keeps every echo as clutter.
        Returns:
            the :class:`StaticModel`, also kept for :meth:`measure`.
        """
        if len(spectra) < 2:
            raise MeasureError(f"learn_static needs at least 2 pre-pour frames, got {len(spectra)}")
        xs = np.stack([check_r(self.cfg, s) for s in spectra]).astype(np.complex128)  # [T, M, K]
        n_t = xs.shape[0]
        mean = xs.mean(axis=0)
        yb_all = xs @ self._basis_c  # [T, M, n_basis]
        yb_mean = yb_all.mean(axis=0)
        noise_var = float(np.mean(np.abs(yb_all - yb_mean) ** 2) * n_t / (n_t - 1))
        omega0 = self._initial_poles(mean @ self._fdec, self.static_max_order)
        none = np.zeros(0)
        empty = np.zeros((0, self.n_rx), dtype=np.complex128)
        om, amps, _, _, _ = self._fit(yb_mean, omega0, none, empty, none, noise_var / n_t)
        sin_phi = self._sin_phi(amps) if amps.shape[0] else np.zeros(0)
        ranges = self._omega_to_range(om, sin_phi)
        keep = np.ones(om.shape[0], dtype=bool)
        if surface_range_m is not None and om.shape[0]:
            keep[int(np.argmin(np.abs(ranges - surface_range_m)))] = False
        om, amps, sin_phi, ranges = om[keep], amps[keep], sin_phi[keep], ranges[keep]
        # amplitude spread over the frames, the poles held fixed
        if om.shape[0]:
            v = self._columns(om, False)[0]  # [Q, n_basis]
            coef = np.linalg.lstsq(v.T, yb_all.transpose(2, 0, 1).reshape(self.n_basis, -1), rcond=None)[0]
            coef = coef.reshape(om.shape[0], n_t, self.n_rx)
            amp_std = np.sqrt(np.mean(np.abs(coef - coef.mean(axis=1, keepdims=True)) ** 2, axis=(1, 2)))
        else:
            amp_std = np.zeros(0)
        self.static = StaticModel(
            ranges_m=ranges,
            angles_rad=np.arcsin(sin_phi),
            amplitudes=amps,
            amplitude_std=amp_std,
            noise_var=noise_var,
            n_frames=n_t,
            surface_range_m=math.nan if surface_range_m is None else float(surface_range_m),
        )
        self._static_omega = om
        self._static_dec = np.exp(1j * np.outer(om, self._k)) @ self._fdec  # [Q, n_dec]
        return self.static

    def measure(self, spectrum: Spectrum, prior_range_m: float | None = None) -> list[Candidate]:
        """The echoes of one frame inside the range window, strongest first (see the module docstring).

        ``prior_range_m`` seeds a free pole when ESPRIT found none near it (e.g. the surface within
        ``merge_bins`` of nothing but noise-level evidence)."""
        x = check_r(self.cfg, spectrum).astype(np.complex128)
        both = x @ self._proj
        y = both[:, : self.n_dec]  # decimated samples [M, n_dec] (ESPRIT)
        yb = both[:, self.n_dec :]  # the frame in the band basis [M, n_basis] (least squares)
        st = self.static if self.use_static else None
        if st is None or st.size == 0:
            omega0 = self._initial_poles(y, self.max_order)
            if omega0.shape[0] == 0 and prior_range_m is not None:
                omega0 = np.array([self.beta * prior_range_m])
            none = np.zeros(0)
            om, amps, _, nv, om_std = self._fit(yb, omega0, none, np.zeros((0, self.n_rx), dtype=complex), none, None)
            return self._candidates(om, amps, om_std, nv, ["echo"] * om.shape[0])

        om_c = self._static_omega
        # initial free poles: ESPRIT on the frame minus the mean clutter (used for the start only)
        omega0 = self._initial_poles(y - st.amplitudes.T @ self._static_dec, self.max_order)
        gap = self.merge_bins * self.bin_omega
        released = np.zeros(om_c.shape[0], dtype=bool)
        kept = []
        for w in omega0:
            dist = np.abs(om_c - w)
            j = int(np.argmin(dist))
            if dist[j] < gap:
                released[j] = True
            else:
                kept.append(w)
        omega0 = np.asarray(kept, dtype=np.float64)
        if prior_range_m is not None:
            w_p = self.beta * float(prior_range_m)
            if omega0.shape[0] == 0 or np.min(np.abs(omega0 - w_p)) > 0.5 * self.bin_omega:
                if np.min(np.abs(om_c - w_p)) >= gap:
                    omega0 = np.sort(np.append(omega0, w_p))[: self.max_order + 1]
        nv0 = st.noise_var
        sig_prior = np.sqrt(st.amplitude_std**2 + (self.clutter_drift * np.abs(st.amplitudes).mean(axis=1)) ** 2)
        prior_w = np.where(released, 0.0, math.sqrt(nv0) / np.maximum(sig_prior, 1e-30))
        om, amps, amps_c, nv, om_std = self._fit(yb, omega0, om_c, st.amplitudes, prior_w, None)
        dev = np.sqrt(np.mean(np.abs(amps_c - st.amplitudes) ** 2, axis=1)) / np.maximum(sig_prior, 1e-30)
        changed = released | (dev > self.release_sigma)
        labels = ["echo"] * om.shape[0] + ["echo" if c else "clutter" for c in changed]
        all_om = np.concatenate([om, om_c])
        all_amp = np.concatenate([amps, amps_c], axis=0)
        all_std = np.concatenate([om_std, np.full(om_c.shape[0], math.nan)])
        return self._candidates(all_om, all_amp, all_std, nv, labels)
