"""Compiled kernels of the ESPRIT stage (numba, imported lazily): the variable-projection Gauss-Newton fit and
ESPRIT's initial poles, the same steps as :meth:`radareye.measure.esprit.EspritStage._fit` and
:func:`radareye.measure.esprit.esprit_poles` in numpy.

Why: on these tiny arrays (4 antennas x ~12 basis functions x <= 6 poles) the numpy forms spend most of their
time in Python and array-call overhead (a Gauss-Newton step is ~20 numpy / LAPACK calls, ~40 us); compiled,
a whole fit is one call. The factorizations stay LAPACK's (numba's ``np.linalg``: Cholesky, which is also the
positive-definiteness test, the real symmetric eigenproblem, ``zgeev``, inverse, least squares); compiled
are the loops over the small products and the triangular substitutions with the Cholesky factors.
Results equal the numpy forms to rounding (tests/test_measure_esprit_speed_equivalence.py); the speed is
measured side by side in ``python -m benchmarks.esprit_profile``.

Use: :func:`kernels` returns the compiled functions, or None when numba cannot be imported or the environment
sets ``RADAREYE_JIT=0``; callers then use the numpy forms. Compiled code is cached on disk (numba's
``cache=True``, in ``__pycache__``): the first process on a machine compiles for ~10-20 s, later ones load in
well under a second. :func:`kernels` compiles (or loads) every kernel at once and runs it on small inputs, so that
the first frame does not pay for it.
"""

from __future__ import annotations

import functools
import math
import os
import warnings
from collections.abc import Callable
from types import ModuleType, SimpleNamespace

import numpy as np


def _sin_phi(c: np.ndarray, sin_per_step: float) -> np.ndarray:
    """sin(angle) per echo from the amplitudes c, complex [M, P] (as ``EspritStage._sin_phi_mp``)."""
    n_m, p = c.shape
    out = np.zeros(p)
    if n_m < 2:
        return out
    for j in range(p):
        z = 0j
        for m in range(1, n_m):
            z += c[m, j] * np.conj(c[m - 1, j])
        out[j] = min(max(math.atan2(z.imag, z.real) * sin_per_step, -1.0), 1.0)
    return out


def _solve_pd(gram: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, bool]:
    """Solve gram @ x = rhs (rhs [n, k]) for a Hermitian positive-definite ``gram`` [n, n] through its Cholesky
    factor (LAPACK's, by ``np.linalg.cholesky``), then the two triangular substitutions; (rhs, False) when
    ``gram`` is not numerically positive definite (as LAPACK ?posv's info != 0)."""
    try:
        low = np.linalg.cholesky(gram)
    except Exception:  # noqa: BLE001 - numba raises LinAlgError, caught as Exception in nopython mode
        return rhs, False
    n, k = rhs.shape
    x = rhs.copy()
    for col in range(k):
        for i in range(n):  # L y = rhs
            acc = x[i, col]
            for j in range(i):
                acc -= low[i, j] * x[j, col]
            x[i, col] = acc / low[i, i]
        for i in range(n - 1, -1, -1):  # L^H x = y
            acc = x[i, col]
            for j in range(i + 1, n):
                acc -= np.conj(low[j, i]) * x[j, col]
            x[i, col] = acc / np.conj(low[i, i])
    return x, True


def fit_core(
    yb: np.ndarray,
    prior_mean: np.ndarray,
    prior_w: np.ndarray,
    n_c: np.ndarray,
    k_t: np.ndarray,
    a_q: np.ndarray,
    om0: np.ndarray,
    tab_poly: np.ndarray,
    tab_w0: float,
    tab_ih: float,
    tab_top: float,
    m_kappa: np.ndarray,
    n_iter: int,
    step_max: float,
    tol: float,
    sin_per_step: float,
    noise_var: float,
    dof: int,
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, float]:
    """The whole of ``EspritStage._fit`` after its cached fixed basis (see there for the method); the small
    products as loops (a few hundred multiply-adds each), the factorizations LAPACK's.

    Args:
        yb: complex [M, nb], the frame in the basis.
        prior_mean: complex [Q, M]; prior_w: float [Q] (Q = 0: no fixed echoes, the next three unused).
        n_c, k_t, a_q: ``EspritStage._fixed_basis``'s conj(N) [M, nb + Q, nb], (R^-1 Q_f^H)^T [M, nb + Q, Q] and
            fixed columns [M, nb, Q].
        om0: float [P], the initial free poles [rad/sample].
        tab_poly: complex [n, 4, 2 nb], the column table as cubic polynomials per node; tab_w0, tab_ih, tab_top:
            its first pole, inverse spacing and largest index coordinate.
        m_kappa: float [M], pole shift per antenna per unit sin(angle).
        n_iter, step_max, tol: Gauss-Newton steps, largest step and convergence tolerance [rad/sample].
        sin_per_step: sin(angle) per radian of phase step between neighbouring antennas.
        noise_var: noise power per sample, NaN to estimate it from the residual; dof: degrees of freedom.
    Returns:
        (status, omega [P], sin_phi [P], amps_free [M, P], amps_fix [M, Q], noise_var, omega_std [P], cost):
        status 1 when an amplitude system was not positive definite (the caller falls back to the literal
        fit; the rest is then meaningless), else 0; cost is the data misfit plus the prior penalty.
    """
    n_m, nb = yb.shape
    p = om0.shape[0]
    q = prior_w.shape[0]
    nq = nb + q
    # data, then prior rows, per antenna; beta = N^H b (the data in the complement of the fixed columns)
    b = np.zeros((n_m, nq), dtype=np.complex128)
    b[:, :nb] = yb
    for k in range(q):
        for m in range(n_m):
            b[m, nb + k] = prior_w[k] * prior_mean[k, m]
    beta = np.zeros((n_m, nb), dtype=np.complex128)
    if q > 0:
        for m in range(n_m):
            for r in range(nb):
                acc = 0j
                for i in range(nq):
                    acc += b[m, i] * n_c[m, i, r]
                beta[m, r] = acc
    else:
        beta[:] = yb
    om = om0.copy()
    sp = np.zeros(p)
    c = np.zeros((n_m, p), dtype=np.complex128)
    v = np.zeros((n_m, p, nb), dtype=np.complex128)  # the free columns of the last evaluation (rows)
    dv = np.zeros((n_m, p, nb), dtype=np.complex128)
    ut = np.zeros((n_m, p, nb), dtype=np.complex128)  # the same in the complement of the fixed columns
    dut = np.zeros((n_m, p, nb), dtype=np.complex128)
    sol = np.zeros((n_m, p, 1 + p), dtype=np.complex128)
    res = np.zeros((n_m, nb), dtype=np.complex128)
    gram = np.zeros((p, p), dtype=np.complex128)
    rhs = np.zeros((p, 1 + p), dtype=np.complex128)
    jac = np.zeros((p, n_m, nb), dtype=np.complex128)
    gram_j = np.zeros((p, p))
    grad = np.zeros((p, 1))
    have_gram = False
    have_best = False
    best_cost = math.inf
    best_om = om
    best_sp = sp
    best_step = np.zeros(p)
    sp_of_c = False
    final = p == 0
    n_loop = n_iter + 2 if p > 0 else 0
    for it in range(n_loop):
        # model columns and their derivatives by cubic Hermite interpolation of the table (_column_rows)
        for m in range(n_m):
            for j in range(p):
                t = (om[j] - m_kappa[m] * sp[j] - tab_w0) * tab_ih
                t = min(max(t, 0.0), tab_top)
                i = int(t)
                s = t - i
                s2 = s * s
                s3 = s2 * s
                for r in range(nb):
                    v[m, j, r] = (
                        tab_poly[i, 0, r] + s * tab_poly[i, 1, r] + s2 * tab_poly[i, 2, r] + s3 * tab_poly[i, 3, r]
                    )
                    rd = nb + r
                    dv[m, j, r] = (
                        tab_poly[i, 0, rd] + s * tab_poly[i, 1, rd] + s2 * tab_poly[i, 2, rd] + s3 * tab_poly[i, 3, rd]
                    )
        if q > 0:
            for m in range(n_m):
                for j in range(p):
                    for r in range(nb):
                        acc = 0j
                        acc_d = 0j
                        for i in range(nb):
                            acc += v[m, j, i] * n_c[m, i, r]
                            acc_d += dv[m, j, i] * n_c[m, i, r]
                        ut[m, j, r] = acc
                        dut[m, j, r] = acc_d
        else:
            ut[:] = v
            dut[:] = dv
        # per antenna: U^+ [beta | dU] by a positive-definite solve of U^H U
        for m in range(n_m):
            for i in range(p):
                acc = 0j
                for r in range(nb):
                    acc += np.conj(ut[m, i, r]) * beta[m, r]
                rhs[i, 0] = acc
                for j in range(p):
                    acc_g = 0j
                    acc_d = 0j
                    for r in range(nb):
                        cu = np.conj(ut[m, i, r])
                        acc_g += cu * ut[m, j, r]
                        acc_d += cu * dut[m, j, r]
                    gram[i, j] = acc_g
                    rhs[i, 1 + j] = acc_d
            x, ok = _solve_pd(gram, rhs)
            if not ok:
                return 1, om, sp, c, np.zeros((n_m, q), dtype=np.complex128), math.nan, np.zeros(p), math.nan
            sol[m] = x
            for j in range(p):
                c[m, j] = x[j, 0]
        if final:
            break
        cost = 0.0
        for m in range(n_m):
            for r in range(nb):
                acc = beta[m, r]
                for j in range(p):
                    acc -= c[m, j] * ut[m, j, r]
                res[m, r] = acc
                cost += acc.real**2 + acc.imag**2
        if have_best and cost > best_cost:
            # the step overshot (poles a fraction of a bin apart): back off half-way from the best point
            best_step = 0.5 * best_step
            om = best_om + best_step
            sp = best_sp
            final = it >= n_iter or np.max(np.abs(best_step)) < tol
            if final:
                om = best_om
            continue
        # Kaufman Jacobian J[p, (m, r)] = pdv[m, p, r] * c[m, p], pdv = P_perp dv per antenna
        for m in range(n_m):
            for j in range(p):
                for r in range(nb):
                    acc = dut[m, j, r]
                    for i in range(p):
                        acc -= sol[m, i, 1 + j] * ut[m, i, r]
                    jac[j, m, r] = acc * c[m, j]
        for i in range(p):
            acc_r = 0.0
            for m in range(n_m):
                for r in range(nb):
                    acc_r += (np.conj(jac[i, m, r]) * res[m, r]).real
            grad[i, 0] = acc_r
            for j in range(p):
                acc_r = 0.0
                for m in range(n_m):
                    for r in range(nb):
                        acc_r += (np.conj(jac[i, m, r]) * jac[j, m, r]).real
                gram_j[i, j] = acc_r
        have_gram = True
        x_r, ok = _solve_pd(gram_j, grad)
        delta = x_r[:, 0].copy() if ok else np.linalg.lstsq(gram_j, grad[:, 0])[0]
        if not np.all(np.isfinite(delta)):
            break
        d_max = np.max(np.abs(delta))
        scale = min(1.0, step_max / max(d_max, 1e-300))
        best_step = delta * scale
        best_cost = cost
        best_om = om
        best_sp = sp
        have_best = True
        om = om + best_step
        sp = _sin_phi(c, sin_per_step)
        if d_max * scale < tol:
            sp_of_c = True  # the angles of these amplitudes: the returned ones
            break  # converged: the amplitudes of this evaluation stand
        final = it >= n_iter - 1
    # the full residual at the last evaluation: fixed amplitudes from R c_q = Q_f^H (b - [V; 0] c_p)
    c_q = np.zeros((n_m, q), dtype=np.complex128)
    rss = 0.0
    cost = 0.0
    bm = np.zeros(nq, dtype=np.complex128)
    for m in range(n_m):
        for r in range(nq):
            bm[r] = b[m, r]
        for r in range(nb):
            for j in range(p):
                bm[r] -= c[m, j] * v[m, j, r]
        if q > 0:
            for k in range(q):
                acc = 0j
                for r in range(nq):
                    acc += bm[r] * k_t[m, r, k]
                c_q[m, k] = acc
                e = prior_w[k] * (prior_mean[k, m] - acc)
                cost += e.real**2 + e.imag**2
            for r in range(nb):
                acc = bm[r]
                for k in range(q):
                    acc -= a_q[m, r, k] * c_q[m, k]
                rss += acc.real**2 + acc.imag**2
        else:
            for r in range(nb):
                rss += bm[r].real ** 2 + bm[r].imag ** 2
    cost += rss
    nv = rss / dof if math.isnan(noise_var) else noise_var
    om_std = np.full(p, math.nan)
    if p > 0 and have_gram:
        try:
            inv = np.linalg.inv(gram_j)
            for j in range(p):
                om_std[j] = math.sqrt(max(inv[j, j], 0.0) * (nv / 2.0))
        except Exception:  # noqa: BLE001 - singular: the deviations stay NaN
            pass
    if p > 0 and not sp_of_c:
        sp = _sin_phi(c, sin_per_step)
    return 0, om, sp, c, c_q, nv, om_std, cost


def _mdl_ascending(lam_asc: np.ndarray, n_snapshots: int, max_order: int) -> int:
    """``esprit._mdl_order_ascending``: MDL order from ascending eigenvalues (prefix sums, first minimum)."""
    n_l = lam_asc.shape[0]
    cum = np.zeros(n_l)
    cum_log = np.zeros(n_l)
    acc = 0.0
    acc_log = 0.0
    for i in range(n_l):
        x = lam_asc[i] if lam_asc[i] > 1e-300 else 1e-300
        acc += x
        acc_log += math.log(x)
        cum[i] = acc
        cum_log[i] = acc_log
    log_n = math.log(n_snapshots)
    best_p = 0
    best = math.inf
    for p in range(min(max_order, n_l - 1) + 1):
        n_tail = n_l - p
        log_ratio = cum_log[n_tail - 1] / n_tail - math.log(cum[n_tail - 1] / n_tail)
        cost = -n_snapshots * n_tail * log_ratio + 0.5 * p * (2 * n_l - p) * log_n
        if cost < best:
            best_p = p
            best = cost
    return best_p


def _unitary_real(n: int) -> np.ndarray:
    """The sparse unitary T [n, n] with T^H R T real for every centro-Hermitian R (J conj(R) J = R):
    [[I, jI], [J, -jJ]] / sqrt(2) for even n, with a middle row and column (0 .. sqrt(2) .. 0) / sqrt(2) for
    odd n (Lee 1980; Haardt & Nossek 1995, unitary ESPRIT)."""
    h = n // 2
    t = np.zeros((n, n), dtype=np.complex128)
    a = 1.0 / math.sqrt(2.0)
    for i in range(h):
        t[i, i] = a
        t[i, n - h + i] = 1j * a
        t[n - 1 - i, i] = a
        t[n - 1 - i, n - h + i] = -1j * a
    if n % 2:
        t[h, h] = 1.0
    return t


def esprit_core(y: np.ndarray, order: int, max_order: int, n_rows: int) -> np.ndarray:
    """``esprit.esprit_poles`` (see there): complex y [channels, N], ``order`` < 0 for MDL; complex128 [P]."""
    n_ch, n = y.shape
    n_cols = n - n_rows + 1
    h = np.zeros((n_rows, n_ch * n_cols), dtype=np.complex128)  # channels as snapshots
    for c in range(n_ch):
        for i in range(n_rows):
            for j in range(n_cols):
                h[i, c * n_cols + j] = y[c, i + j]
    cov = h @ np.conj(h).T
    fb = cov + np.conj(cov[::-1, ::-1])  # forward-backward average: centro-Hermitian (J conj(fb) J = fb)
    # so T^H fb T is real symmetric for the sparse unitary T below (as in unitary ESPRIT): the same eigenvalues
    # and, mapped back by T, the same eigenvectors, from a real eigenproblem (LAPACK dsyevd, ~1.5x faster than
    # zheevd at this size)
    t = _unitary_real(n_rows)
    lam, vec_r = np.linalg.eigh((np.conj(t).T @ (fb @ t)).real.copy())  # ascending
    cap = min(max_order, n_rows - 1)
    p = _mdl_ascending(lam, 2 * h.shape[1], cap) if order < 0 else min(order, cap)
    if p == 0:
        return np.zeros(0, dtype=np.complex128)
    top = np.zeros((n_rows, p), dtype=np.complex128)
    for k in range(p):
        top[:, k] = vec_r[:, n_rows - 1 - k]
    us = t @ top  # the signal subspace's eigenvectors of fb
    u1 = np.ascontiguousarray(us[:-1])
    u1h = np.conj(u1).T.copy()
    gram = u1h @ u1
    rhs = u1h @ np.ascontiguousarray(us[1:])
    phi, ok = _solve_pd(gram, rhs)
    if not ok:
        phi = np.linalg.lstsq(gram, rhs)[0]
    if p == 1:
        return phi[0].copy()
    return np.linalg.eigvals(phi)


def initial_core(
    y: np.ndarray,
    max_order: int,
    n_rows: int,
    omega_c: float,
    decimation: int,
    beta: float,
    r_lo: float,
    r_hi: float,
    gap: float,
) -> np.ndarray:
    """``EspritStage._initial_poles``: ESPRIT (MDL order) on the decimated samples y [M, n_dec], poles -> float
    array-centre poles omega_c + arg(z) / D, those with omega / beta in (r_lo, r_hi) kept, sorted, neighbours
    closer than ``gap`` merged into their mean."""
    z = esprit_core(y, -1, max_order, n_rows)
    kept = np.zeros(z.shape[0])
    n = 0
    for i in range(z.shape[0]):
        w = omega_c + math.atan2(z[i].imag, z[i].real) / decimation
        r = w / beta
        if r > r_lo and r < r_hi:
            kept[n] = w
            n += 1
    omega = np.sort(kept[:n])
    if n < 2:
        return omega
    out = np.zeros(n)
    n_out = 0
    acc = omega[0]
    count = 1
    for i in range(1, n):
        if omega[i] - omega[i - 1] > gap:
            out[n_out] = acc / count
            n_out += 1
            acc = omega[i]
            count = 1
        else:
            acc += omega[i]
            count += 1
    out[n_out] = acc / count
    return out[: n_out + 1].copy()


#: why ``jit=True`` failed (the message of the callers' error)
REQUIRED = (
    "jit=True needs the compiled kernels: numba installed (pip install numba), RADAREYE_JIT not 0, and numba able "
    "to compile them (a RuntimeWarning says why not)"
)


@functools.cache
def kernels() -> SimpleNamespace | None:
    """The compiled kernels (``fit``, ``esprit``, ``initial``), compiled (or loaded from numba's disk cache) and
    run once on small inputs of the types the stage passes, once per process; None without numba, with
    ``RADAREYE_JIT=0``, or when numba fails to compile them (a warning says why; the numpy forms are used)."""
    if os.environ.get("RADAREYE_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    try:
        import numba
    except ImportError:
        return None
    try:
        k = _compile(numba)
        _warm_up(k)
    except Exception as exc:  # noqa: BLE001 - any numba / LLVM failure: the numpy forms still work
        warnings.warn(
            f"radareye.measure: the compiled kernels are unavailable ({type(exc).__name__}: {exc}); the ESPRIT "
            "stage uses its numpy forms (same results, slower)",
            RuntimeWarning,
            stacklevel=2,
        )
        return None
    return k


def _compile(numba: ModuleType) -> SimpleNamespace:
    def jit(fn: Callable) -> Callable:
        try:
            return numba.njit(cache=True, nogil=True)(fn)
        except RuntimeError:  # no writable cache location for this file: compiled per process instead
            return numba.njit(nogil=True)(fn)

    glob = globals()
    # the helpers are called from compiled code: compiled first and bound in this module's namespace, which
    # numba reads when it compiles the callers
    for name in ("_sin_phi", "_solve_pd", "_mdl_ascending", "_unitary_real", "esprit_core"):
        glob[name] = jit(_PY[name])
    return SimpleNamespace(fit=jit(fit_core), esprit=glob["esprit_core"], initial=jit(initial_core))


def _warm_up(k: SimpleNamespace) -> None:
    """Compile (or load) every kernel with the argument types the stage passes, so that the first frame does
    not pay for it."""
    rng = np.random.default_rng(0)
    y = rng.standard_normal((4, 16)) + 1j * rng.standard_normal((4, 16))
    k.esprit(y, -1, 4, 8)
    k.initial(y, 4, 8, 0.0, 1, 1.0, -10.0, 10.0, 0.01)
    m, nb, q = 2, 4, 1
    tab = np.zeros((8, 4, 2 * nb), dtype=np.complex128)
    tab[:, 0, :nb] = 1.0
    n_c = np.zeros((m, nb + q, nb), dtype=np.complex128)
    n_c[:, :nb] = np.eye(nb)
    k.fit(
        y[:m, :nb].copy(),
        np.ones((q, m), dtype=np.complex128),
        np.ones(q),
        n_c,
        np.zeros((m, nb + q, q), dtype=np.complex128),
        np.zeros((m, nb, q), dtype=np.complex128),
        np.array([0.1]),
        tab,
        0.0,
        1.0,
        6.0,
        np.zeros(m),
        1,
        0.1,
        1e-3,
        1.0,
        math.nan,
        1,
    )


#: the pure-Python helpers, kept for recompiling (``kernels`` binds their compiled forms to the module names)
_PY = {name: globals()[name] for name in ("_sin_phi", "_solve_pd", "_mdl_ascending", "_unitary_real", "esprit_core")}
