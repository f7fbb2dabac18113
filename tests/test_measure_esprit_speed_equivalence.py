"""The fast paths of the ESPRIT stage against their slow literal forms (no timing here: see
benchmarks/esprit_profile.py for the speed, measured side by side).

- ``EspritStage._fit`` (fixed columns eliminated once, reduced [M, n_basis, P] steps), both its forms (the
  compiled kernel of :mod:`radareye.measure._jit` and ``_fit_numpy``), against ``EspritStage._fit_reference``
  (the whole [M, n_basis + Q, Q + P] system every step), on random poles with and without fixed clutter
  columns and priors;
- ``EspritStage._column_rows`` against ``_columns`` (same values, rows instead of columns);
- ``esprit_poles`` (prefix-sum MDL on LAPACK's ascending eigenvalues, ``zgeev``), compiled and in numpy,
  against a literal copy of the textbook steps (sorted MDL, ``numpy.linalg.eigvals``);
- a whole stage (``measure`` over a pour with a static model, H0 / H1 / warm starts), compiled and in numpy,
  against the same stage running the literal fit and the literal ESPRIT.
- the sticky hypothesis (fewer fits) against the truth of a scene whose static echo vanishes and returns,
  and against the stage that fits both hypotheses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.dsp.beamform import Beamformer, make_grid
from radareye.dsp.types import Spectrum
from radareye.measure import _jit
from radareye.measure import esprit as esprit_mod
from radareye.measure.esprit import EspritStage, _mdl_order_ascending, esprit_poles, mdl_order
from tests.signals import add_noise, echo_sum

C = 299_792_458.0
#: both forms of the fast paths: the compiled kernels (skipped only where numba is missing or RADAREYE_JIT=0)
#: and numpy
JIT = [
    pytest.param(True, marks=pytest.mark.skipif(_jit.kernels() is None, reason="numba kernels unavailable")),
    False,
]
CFG = default_config()
GRID = make_grid((-0.4, 0.4), (0.20, 0.42), 16, 64)
BF = Beamformer(CFG, GRID)


def _signal(echoes: list[tuple[float, complex, float]], sigma: float, rng: np.random.Generator) -> np.ndarray:
    """r[m, k] = sum A exp(j 2 pi f_k (2 R - m d sin(phi)) / c) + complex white noise of std ``sigma``."""
    return add_noise(echo_sum(CFG, echoes), sigma, rng)


def _spectrum(x: np.ndarray, index: int) -> Spectrum:
    r = x.astype(np.complex64)
    return Spectrum(power=BF.power(r), grid=GRID, r=r, frame_index=index)


def _esprit_poles_literal(y: np.ndarray, max_order: int) -> np.ndarray:
    """The textbook steps, as the stage first had them: Hankel of every channel side by side, forward-backward
    covariance, ``numpy.linalg.eigh``, sorted MDL (:func:`mdl_order`), LS rotational invariance, eigvals."""
    n_ch, n = y.shape
    n_rows = n // 2
    n_cols = n - n_rows + 1
    h = np.concatenate([np.array([y[c, i : i + n_cols] for i in range(n_rows)]) for c in range(n_ch)], axis=1)
    cov = h @ h.conj().T
    cov = cov + np.conj(cov[::-1, ::-1])
    lam, vec = np.linalg.eigh(cov)
    p = mdl_order(lam, 2 * h.shape[1], min(max_order, n_rows - 1))
    if p == 0:
        return np.zeros(0, dtype=complex)
    us = vec[:, ::-1][:, :p]
    phi = np.linalg.lstsq(us[:-1], us[1:], rcond=None)[0]
    return np.linalg.eigvals(phi)


def test_mdl_prefix_sums_equal_the_sorted_form() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        n_l = int(rng.integers(4, 20))
        n_sig = int(rng.integers(0, n_l))
        lam = np.sort(np.concatenate([rng.uniform(50, 5000, n_sig), rng.uniform(0.5, 1.5, n_l - n_sig)]))
        n_snap = int(rng.integers(8, 200))
        cap = int(rng.integers(1, n_l))
        assert _mdl_order_ascending(lam, n_snap, cap) == mdl_order(lam[rng.permutation(n_l)], n_snap, cap)


@pytest.mark.parametrize("jit", JIT)
def test_esprit_poles_equal_the_literal_steps(jit: bool) -> None:
    """Random multi-channel exponentials: same order, same poles (to 1e-9) as the literal form."""
    rng = np.random.default_rng(4)
    for _ in range(60):
        n_p = int(rng.integers(1, 4))
        n = int(rng.integers(16, 40))
        z = np.exp(1j * np.sort(rng.uniform(-1.5, 1.5, n_p)))
        # well separated poles (the literal and the fast LS solves may differ by rounding only)
        if n_p > 1 and np.min(np.diff(np.angle(z))) < 0.3:
            continue
        amps = rng.standard_normal((4, n_p)) + 1j * rng.standard_normal((4, n_p))
        y = amps @ (z[:, None] ** np.arange(n)) + 0.02 * (
            rng.standard_normal((4, n)) + 1j * rng.standard_normal((4, n))
        )
        fast = np.sort_complex(esprit_poles(y, None, 5, jit=jit))
        if n_p == 2:  # a given order too (not MDL's)
            np.testing.assert_allclose(
                np.sort_complex(esprit_poles(y, 2, 5, jit=jit)),
                np.sort_complex(esprit_poles(y, 2, 5, jit=False)),
                rtol=0,
                atol=1e-9,
            )
        slow = np.sort_complex(_esprit_poles_literal(y, 5))
        assert fast.shape == slow.shape and fast.size >= n_p
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)


def _stage(jit: bool | None = None) -> EspritStage:
    return EspritStage(CFG, GRID, jit=jit)


@pytest.mark.skipif(_jit.kernels() is None, reason="numba kernels unavailable")
def test_compiled_initial_poles_equal_the_numpy_ones() -> None:
    """``_initial_poles`` (ESPRIT, poles to the band, in-band selection, sorting, merging of neighbours): the
    compiled kernel returns the numpy form's poles, on random echoes inside and outside the band and with
    close pairs that the merge joins."""
    fast, slow = _stage(True), _stage(False)
    rng = np.random.default_rng(21)
    lo, hi = fast.range_window
    n_merged = 0
    for _ in range(40):
        n_e = int(rng.integers(1, 5))
        r = rng.uniform(lo - 2 * fast.bin_m, hi + 2 * fast.bin_m, n_e)
        if rng.uniform() < 0.5:  # a pair closer than min_sep_bins: merged by both
            r = np.append(r, r[0] + 0.04 * fast.bin_m)
        echoes = [(float(x), complex(rng.uniform(0.5, 2.0)), float(rng.uniform(-0.3, 0.3))) for x in r]
        x = _signal(echoes, 0.02 * math.sqrt(CFG.num_samples), rng).astype(np.complex64)
        y = (x @ fast._proj64).astype(np.complex128)[:, : fast.n_dec]
        for sep in (None, 0.3):
            a = fast._initial_poles(y, 4, sep_bins=sep)
            b = slow._initial_poles(y, 4, sep_bins=sep)
            assert a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
            n_merged += int(esprit_poles(y, None, 4, jit=False).size > b.size)
    assert n_merged > 0  # merging (or the band's selection) happened: both paths covered


def test_column_rows_are_the_columns_as_rows() -> None:
    st = _stage()
    rng = np.random.default_rng(5)
    lo, hi = st.range_window
    om = st.beta * rng.uniform(lo, hi, 5)
    sp = rng.uniform(-0.5, 0.5, 5)
    v, dv = st._columns(om, sp, True)  # [M, nb, P] each
    rows = st._column_rows(om, sp)  # [M, 2P, nb]
    np.testing.assert_allclose(rows[:, ::2], v.transpose(0, 2, 1), rtol=1e-12, atol=1e-12 * np.abs(v).max())
    np.testing.assert_allclose(rows[:, 1::2], dv.transpose(0, 2, 1), rtol=1e-12, atol=1e-12 * np.abs(dv).max())


@pytest.mark.parametrize("jit", JIT)
@pytest.mark.parametrize("n_fixed", [0, 1, 3, 5])
@pytest.mark.parametrize("prior", ["held", "released", "mixed"])
def test_fast_fit_equals_the_literal_fit(n_fixed: int, prior: str, jit: bool) -> None:
    """Random echoes (at least 0.6 bin from each other), random starts
    within 0.3 bin: the reduced fit returns the literal fit's poles, angles, amplitudes, noise and misfit."""
    st = _stage(jit)
    assert (st._kern is not None) == jit
    rng = np.random.default_rng(10 + n_fixed + 100 * len(prior))
    lo, hi = st.range_window
    n_checked = 0
    for _ in range(25):
        n_free = int(rng.integers(0, min(3, 7 - n_fixed) + 1))
        slots = lo + st.bin_m * (0.3 + 0.7 * np.arange(7))  # 0.7 bin apart, inside the window
        r_all = slots[rng.permutation(7)[: n_free + n_fixed]] + rng.uniform(-0.05, 0.05, n_free + n_fixed) * st.bin_m
        idx = rng.permutation(r_all.size)
        r_free, r_fix = r_all[idx[:n_free]], r_all[idx[n_free:]]
        ang = rng.uniform(-0.4, 0.4, r_all.size)
        amp = rng.uniform(1.0, 5.0, r_all.size) * np.exp(2j * np.pi * rng.uniform(size=r_all.size))
        echoes = list(zip(np.concatenate([r_free, r_fix]), amp, ang, strict=True))
        x = _signal(echoes, 0.05 * math.sqrt(CFG.num_samples), rng)
        yb = x.astype(np.complex64).astype(np.complex128) @ st._basis_c
        sin_fix = np.sin(ang[n_free:])
        om_fix = st.beta * r_fix - 0.25 * (st.n_rx - 1) * st.spacing_m * sin_fix * st.beta  # array-centre poles
        # prior means near the true per-antenna amplitudes (fitted once with the poles known)
        mean = st._fit_reference(
            yb, np.zeros(0), om_fix, sin_fix, np.zeros((n_fixed, st.n_rx)), np.zeros(n_fixed), None
        )[3]
        w = {
            "held": np.full(n_fixed, 3.0),
            "released": np.zeros(n_fixed),
            "mixed": rng.choice([0.0, 0.5, 20.0], n_fixed),
        }[prior]
        om0 = st.beta * r_free + rng.uniform(-0.3, 0.3, n_free) * st.bin_omega
        for noise_var in (None, 0.01):
            fast = st._fit(yb, om0, om_fix, sin_fix, mean, w, noise_var)
            cost_fast = st._last_cost
            slow = st._fit_reference(yb, om0, om_fix, sin_fix, mean, w, noise_var)
            cost_slow = st._last_cost
            om, sp, a_free, a_fix, nv, om_std = fast
            assert om.shape == slow[0].shape and a_fix.shape == slow[3].shape
            np.testing.assert_allclose(om, slow[0], rtol=0, atol=1e-7 * st.bin_omega)
            np.testing.assert_allclose(sp, slow[1], rtol=0, atol=1e-7)
            scale = max(np.abs(slow[2]).max(initial=0), np.abs(slow[3]).max(initial=0), 1e-30)
            np.testing.assert_allclose(a_free, slow[2], rtol=0, atol=1e-7 * scale)
            np.testing.assert_allclose(a_fix, slow[3], rtol=0, atol=1e-7 * scale)
            assert nv == pytest.approx(slow[4], rel=1e-7)
            assert cost_fast == pytest.approx(cost_slow, rel=1e-7)
            np.testing.assert_allclose(om_std, slow[5], rtol=1e-5)
            n_checked += 1
    assert n_checked == 50


def _pour_frames(rng: np.random.Generator) -> tuple[list[Spectrum], list[Spectrum], list[float]]:
    """Pre-pour frames (surface 0.30 m, rim 0.21 m, a strong table echo at 0.36 m) and a pour: the surface
    rises 0.30 -> 0.26 m over 60 frames, the table echo fades out half-way (covered: H1's case)."""
    sigma = 0.03 * math.sqrt(CFG.num_samples)
    rim, table = (0.212, 0.8, -0.05), (0.362, 1.5, 0.1)
    pre = [_spectrum(_signal([(0.30, 1.0, 0.02), rim, table], sigma, rng), i) for i in range(10)]
    frames, priors = [], []
    for k in range(60):
        r_s = 0.30 - 0.04 * k / 59
        tab = (table[0], table[1] * max(0.0, 1.0 - k / 30), table[2])
        frames.append(_spectrum(_signal([(r_s, 1.0, 0.02), rim, tab], sigma, rng), 10 + k))
        priors.append(r_s + 0.001)
    return pre, frames, priors


def _run(stage: EspritStage, pre: list[Spectrum], frames: list[Spectrum], priors: list[float]) -> list[list]:
    stage.learn_static(pre, surface_range_m=0.30)
    return [stage.measure(s, p) for s, p in zip(frames, priors, strict=True)]


@pytest.mark.parametrize("jit", JIT)
@pytest.mark.parametrize("warm_needs_fit", [False, True])
def test_stage_equals_the_stage_with_the_literal_fit(
    monkeypatch: pytest.MonkeyPatch, warm_needs_fit: bool, jit: bool
) -> None:
    """A pour over learned clutter, frame by frame: the same candidates (ranges to 1e-7 m, labels, amplitudes
    to 1e-6) from the fast stage as from the same stage with the literal fit and the literal ESPRIT."""
    pre, frames, priors = _pour_frames(np.random.default_rng(7))
    fast_stage = EspritStage(CFG, GRID, warm_needs_fit=warm_needs_fit, jit=jit)
    released = []
    inner = fast_stage._fit_h1

    def counting_h1(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        released.append(True)
        return inner(*args, **kwargs)

    fast_stage._fit_h1 = counting_h1  # type: ignore[method-assign]
    fast = _run(fast_stage, pre, frames, priors)
    assert any(released)  # H1 (the static amplitudes released) was fitted
    slow_stage = EspritStage(CFG, GRID, warm_needs_fit=warm_needs_fit, jit=False)
    slow_stage._fit = slow_stage._fit_reference  # type: ignore[method-assign]
    monkeypatch.setattr(
        esprit_mod, "esprit_poles", lambda y, order, max_order, **_: _esprit_poles_literal(y, max_order)
    )
    slow = _run(slow_stage, pre, frames, priors)
    labels = set()
    for a, b in zip(fast, slow, strict=True):
        assert [c.label for c in a] == [c.label for c in b]
        labels.update(c.label for c in a)
        np.testing.assert_allclose([c.range_m for c in a], [c.range_m for c in b], rtol=0, atol=1e-7)
        np.testing.assert_allclose([abs(c.amplitude) for c in a], [abs(c.amplitude) for c in b], rtol=1e-6)
    assert {"echo", "clutter"} <= labels  # both kinds occur: the comparison covers both


def _vanish_frames(rng: np.random.Generator) -> tuple[list[Spectrum], list[Spectrum], list[float], np.ndarray]:
    """Pre-pour frames (surface 0.30 m, a table echo at 0.36 m), then 60 frames of a slow rise 0.30 -> 0.28 m:
    the table echo as learned (frames 0-19), gone (20-39: covered, H1's case), back (40-59: static again).
    Returns (pre, frames, priors, table present bool [60])."""
    sigma = 0.03 * math.sqrt(CFG.num_samples)
    table = (0.362, 1.5, 0.1)
    pre = [_spectrum(_signal([(0.30, 1.0, 0.02), table], sigma, rng), i) for i in range(10)]
    present = np.ones(60, dtype=bool)
    present[20:40] = False
    frames, priors = [], []
    for k in range(60):
        r_s = 0.30 - 0.02 * k / 59
        frames.append(_spectrum(_signal([(r_s, 1.0, 0.02)] + ([table] if present[k] else []), sigma, rng), 10 + k))
        priors.append(r_s + 0.001)
    return pre, frames, priors, present


@pytest.mark.parametrize("seed", [11, 12])
def test_sticky_hypothesis_switches_with_the_scene(seed: int) -> None:
    """The sticky hypothesis (``sticky_ratio``) and the stage that tries both hypotheses whenever H0 looks
    wrong, on a scene whose truth is known: the table echo is reported (as "clutter", at its learned range
    and amplitude) exactly while it is there, and left out (H1: vanished) while it is gone, on every frame;
    the surface to 1 mm of the truth; the sticky stage fitted H1 alone (no H0) on some frames of the gap
    and so needed fewer fits."""
    pre, frames, priors, present = _vanish_frames(np.random.default_rng(seed))
    n_fits, h1_alone = {}, {}
    for ratio in (0.0, 0.9):
        stage = EspritStage(CFG, GRID, sticky_ratio=ratio, sticky_frames=3)
        calls: list[bool] = []  # True: H0 (static amplitudes held by their learned prior), False: H1
        inner0, inner1 = stage._fit_h0, stage._fit_h1

        def counting_h0(*args, inner=inner0, calls=calls, **kwargs):  # noqa: ANN002, ANN003, ANN202
            calls.append(True)
            return inner(*args, **kwargs)

        def counting_h1(*args, inner=inner1, calls=calls, **kwargs):  # noqa: ANN002, ANN003, ANN202
            calls.append(False)
            return inner(*args, **kwargs)

        stage._fit_h0 = counting_h0  # type: ignore[method-assign]
        stage._fit_h1 = counting_h1  # type: ignore[method-assign]
        stage.learn_static(pre, surface_range_m=0.30)
        calls.clear()
        h1_alone[ratio] = 0
        for k, (spec, prior) in enumerate(zip(frames, priors, strict=True)):
            n0 = len(calls)
            cands = stage.measure(spec, prior)
            h1_alone[ratio] += bool(calls[n0:]) and not any(calls[n0:])
            at_table = [c for c in cands if abs(c.range_m - 0.362) < 0.005]
            if present[k]:
                assert [c.label for c in at_table] == ["clutter"], (ratio, k)
                assert abs(at_table[0].amplitude) == pytest.approx(1.5, rel=0.1)
            else:
                assert at_table == [], (ratio, k, [(c.range_m, c.label) for c in cands])
            err = min((abs(c.range_m - (prior - 0.001)) for c in cands if c.label == "echo"), default=1.0)
            assert err < 1e-3, (ratio, k)
        n_fits[ratio] = len(calls)
    assert h1_alone[0.0] == 0 and h1_alone[0.9] > 0
    assert n_fits[0.9] < n_fits[0.0]


def test_numba_is_imported_only_by_a_stage_that_uses_it_and_radareye_jit_0_turns_it_off() -> None:
    """numba (heavy, optional in spirit) loads lazily: not by importing the pipeline, nor by a stage built with
    ``jit=False``; ``RADAREYE_JIT=0`` makes the default stage use the numpy forms; ``jit=True`` without the
    kernels is a clear error naming the cause."""
    import os
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import radareye.pipeline, radareye.measure.esprit as e\n"
        "from radareye.config import default_config\n"
        "assert 'numba' not in sys.modules, 'imported by the pipeline'\n"
        "st = e.EspritStage(default_config(), range_window_m=(0.2, 0.4), jit=False)\n"
        "assert st._kern is None and 'numba' not in sys.modules, 'imported by a jit=False stage'\n"
        "st = e.EspritStage(default_config(), range_window_m=(0.2, 0.4))\n"
        "print(st._kern is None, 'numba' in sys.modules)\n"
        "try:\n"
        "    e.EspritStage(default_config(), range_window_m=(0.2, 0.4), jit=True)\n"
        "except e.MeasureError as err:\n"
        "    print('error:', err)\n"
    )
    env = dict(os.environ, RADAREYE_JIT="0")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "True False"  # RADAREYE_JIT=0: the numpy forms, numba never imported
    assert lines[1].startswith("error:") and "numba" in lines[1] and "RADAREYE_JIT" in lines[1]


def test_a_kernel_compile_failure_warns_and_leaves_the_numpy_forms(monkeypatch: pytest.MonkeyPatch) -> None:
    """numba present but unable to compile (another LLVM, a numba bug): a RuntimeWarning naming the cause, and
    the stage runs its numpy forms (the same candidates as an explicit ``jit=False`` stage)."""

    def broken(numba: object) -> None:
        raise TypeError("no implementation for this signature")

    monkeypatch.setattr(_jit, "_compile", broken)
    monkeypatch.setenv("RADAREYE_JIT", "1")  # also where the suite runs with the kernels off
    _jit.kernels.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="no implementation for this signature"):
            assert _jit.kernels() is None
        st = EspritStage(CFG, GRID)
        assert st._kern is None
        pre, frames, priors = _pour_frames(np.random.default_rng(3))
        got = _run(st, pre, frames[:10], priors[:10])
        want = _run(EspritStage(CFG, GRID, jit=False), pre, frames[:10], priors[:10])
        assert [[c.range_m for c in a] for a in got] == [[c.range_m for c in b] for b in want]
    finally:
        monkeypatch.undo()
        _jit.kernels.cache_clear()
