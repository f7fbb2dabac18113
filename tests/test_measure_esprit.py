"""The model-based measurement stage (ESPRIT + least squares with the static clutter in the model).

Signals come from a closed-form generator written here (point echoes on a uniform line, device sign
convention of docs/iwr6843.md), independent of the stage's own model code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.dsp.types import Spectrum
from radareye.measure import MeasureError, make_stage, surface_candidate
from radareye.measure.esprit import esprit_poles, mdl_order
from tests.signals import add_noise, echo_sum

C = 299_792_458.0
CFG = default_config()
BIN_M = CFG.range_resolution_m
WINDOW = (0.20, 0.42)


def synth(echoes: list[tuple[float, complex, float]], sigma: float, rng: np.random.Generator) -> Spectrum:
    """r[m, k] = sum A exp(j 2 pi f_k (2 R - m d sin(phi)) / c) + complex white noise (sigma^2 per sample)."""
    x = add_noise(echo_sum(CFG, echoes), sigma, rng)
    return Spectrum(power=np.zeros((1, 1), np.float32), grid=None, r=x.astype(np.complex64))


def sigma_for(snr_db: float, amp: float = 1.0) -> float:
    """Noise std per sample for an integrated SNR |A|^2 M K / sigma^2."""
    return math.sqrt(abs(amp) ** 2 * CFG.num_rx * CFG.num_samples / 10 ** (snr_db / 10))


def test_mdl_order_counts_strong_eigenvalues() -> None:
    lam = np.array([50.0, 20.0, 8.0, 1.02, 0.98, 1.01, 0.99, 1.0, 1.03, 0.97])
    assert mdl_order(lam, n_snapshots=200, max_order=6) == 3
    assert mdl_order(lam, n_snapshots=200, max_order=2) == 2
    assert mdl_order(np.ones(10), n_snapshots=200, max_order=6) == 0


def test_esprit_poles_exact_on_noise_free_exponentials() -> None:
    rng = np.random.default_rng(3)
    poles = np.exp(1j * np.array([0.3, 0.45, -1.1]))
    n = np.arange(30)
    amps = rng.standard_normal((4, 3)) + 1j * rng.standard_normal((4, 3))
    y = amps @ (poles[:, None] ** n[None, :])
    est = esprit_poles(y, order=3, max_order=5)
    assert np.allclose(np.sort(np.angle(est)), np.sort(np.angle(poles)), atol=1e-9)
    assert np.allclose(np.abs(est), 1.0, atol=1e-9)
    est_mdl = esprit_poles(y + 1e-6 * rng.standard_normal(y.shape), order=None, max_order=5)
    assert est_mdl.shape == (3,)


@pytest.mark.parametrize("angles", [(0.0, 0.0), (0.2, -0.1), (0.4, 0.3)])
def test_noise_free_two_echoes_in_one_bin_resolved(angles: tuple[float, float]) -> None:
    """Two echoes 0.2 bin (8 mm) apart, different angles (the wideband array term differs per antenna):
    ranges of element 0 within 10 um, angles within 1 mrad."""
    stage = make_stage("esprit-free", CFG, range_window_m=WINDOW)
    truth = [(0.300, 1.0, angles[0]), (0.300 + 0.2 * BIN_M, 0.6j, angles[1])]
    cands = sorted(stage.measure(synth(truth, 0.0, np.random.default_rng(0)), 0.3), key=lambda c: c.range_m)
    assert len(cands) == 2
    for c, (r_m, amp, ang) in zip(cands, truth, strict=True):
        assert abs(c.range_m - r_m) < 10e-6
        assert abs(c.angle_rad - ang) < 1e-3
        assert abs(abs(c.amplitude) - abs(amp)) < 5e-3  # amplitudes of the last Gauss-Newton evaluation


def _two_echo_errors(stage_name: str, seps: list[float], rels_db: list[float], trials: int, seed: int) -> np.ndarray:
    """|range error| of the surface candidate: static interferer learned from 16 pre-pour frames (surface
    1.5 bins further away then), one measured frame at 30 dB; prior = truth + U(-3, 3) mm."""
    from radareye.dsp.beamform import Beamformer, make_grid

    grid = make_grid((-0.4, 0.4), WINDOW, 16, 64)
    bf = Beamformer(CFG, grid)
    stage = make_stage(stage_name, CFG, grid)
    rng = np.random.default_rng(seed)
    sigma = sigma_for(30.0)
    empty = np.zeros(grid.shape, np.float32)  # pre-pour frames: the spectrum is not used for learning
    errs = []
    for sep in seps:
        for rel in rels_db:
            for _ in range(trials):
                side = rng.choice([-1.0, 1.0])
                r_c = 0.31 + rng.uniform(-0.5, 0.5) * BIN_M
                r_s = r_c + side * sep * BIN_M
                r_pre = r_s + side * 1.5 * BIN_M
                a_c = 10 ** (rel / 20) * np.exp(2j * np.pi * rng.uniform())
                a_s = np.exp(2j * np.pi * rng.uniform())

                def frame(
                    r_surf: float, power: bool, _a_c: complex = a_c, _a_s: complex = a_s, _r_c: float = r_c
                ) -> Spectrum:
                    s = synth([(r_surf, _a_s, 0.0), (_r_c, _a_c, 0.0)], sigma, rng)
                    return Spectrum(power=bf.power(s.r) if power else empty, grid=grid, r=s.r)

                stage.reset()
                stage.learn_static([frame(r_pre, False) for _ in range(16)], surface_range_m=r_pre)
                prior = r_s + rng.uniform(-0.003, 0.003)
                best = surface_candidate(stage.measure(frame(r_s, True), prior), prior)
                errs.append(math.inf if best is None else abs(best.range_m - r_s))
    return np.asarray(errs)


def test_two_echoes_in_one_bin_target_met_where_peak_fails() -> None:
    """The issue's target: separation 0.2..1.0 bin, -6..+6 dB, 30 dB: median error <= 0.5 mm with the
    learned static model, while peak picking on the same frames is off by millimetres."""
    seps, rels = [0.2, 0.5, 1.0], [-6.0, 0.0, 6.0]
    e_model = _two_echo_errors("esprit", seps, rels, trials=6, seed=11)
    e_peak = _two_echo_errors("peak", seps, rels, trials=6, seed=11)
    assert np.median(e_model) <= 0.5e-3
    assert np.percentile(e_model, 90) < 2e-3
    assert np.median(e_peak) > 2e-3


def test_single_echo_reaches_the_cramer_rao_bound() -> None:
    """One echo at 30 dB: the error std within 1.25x of the frequency-only bound c/(4 pi B) sqrt(6/rho)."""
    stage = make_stage("esprit-free", CFG, range_window_m=WINDOW)
    rng = np.random.default_rng(5)
    rho = 10 ** (30 / 10)
    bound = C / (4 * math.pi * CFG.sampled_bandwidth_hz) * math.sqrt(6 / rho)
    errs = []
    for _ in range(150):
        r_s = 0.31 + rng.uniform(-0.5, 0.5) * BIN_M
        s = synth([(r_s, np.exp(2j * np.pi * rng.uniform()), rng.uniform(-0.3, 0.3))], sigma_for(30.0), rng)
        best = surface_candidate(stage.measure(s, r_s), r_s)
        errs.append(best.range_m - r_s)
    errs = np.asarray(errs)
    assert errs.std() < 1.25 * bound
    assert abs(errs.mean()) < 4 * bound / math.sqrt(len(errs))


def test_learned_static_model_excludes_the_surface() -> None:
    rng = np.random.default_rng(2)
    stage = make_stage("esprit", CFG, range_window_m=WINDOW)
    pre = [synth([(0.25, 0.5, 0.0), (0.33, 1.0, 0.0), (0.40, 0.3j, 0.1)], sigma_for(30.0), rng) for _ in range(16)]
    model = stage.learn_static(pre, surface_range_m=0.33)
    assert model.size == 2
    # within 4x the frequency-only bound of each echo averaged over the 16 frames
    rho = np.array([0.5**2, 0.3**2]) * 10 ** (30 / 10) * 16
    bound = C / (4 * math.pi * CFG.sampled_bandwidth_hz) * np.sqrt(6 / rho)
    assert np.all(np.abs(np.sort(model.ranges_m) - [0.25, 0.40]) < 4 * bound)
    assert model.n_frames == 16
    # noise power per sample of one frame, estimated from the frames' spread
    assert model.noise_var == pytest.approx(sigma_for(30.0) ** 2, rel=0.25)


def test_learn_static_keeps_far_echoes_and_skips_incomplete_frames() -> None:
    """A given surface range with no echo near it excludes nothing; frames that lost bytes are counted,
    not learned from (a zero-filled frame would bias the mean)."""
    from dataclasses import replace

    rng = np.random.default_rng(8)
    stage = make_stage("esprit", CFG, range_window_m=WINDOW)
    pre = [synth([(0.25, 0.5, 0.0), (0.40, 0.5, 0.0)], sigma_for(30.0), rng) for _ in range(10)]
    broken = replace(pre[0], r=np.zeros_like(pre[0].r), complete=False)
    model = stage.learn_static([*pre, broken], surface_range_m=0.33)
    assert model.size == 2
    assert math.isnan(model.surface_range_m)
    assert model.n_frames == 10 and model.n_incomplete == 1
    with pytest.raises(MeasureError, match="complete"):
        stage.learn_static([broken, broken, pre[0]])


def test_vanished_static_echo_leaves_no_ghost() -> None:
    """A static echo present before the pour (e.g. the bottom, later covered by the liquid) disappears: the
    model releases it instead of subtracting it, so no strong echo is reported where it was, and the surface
    0.5 bin away is still measured; subtracting the pre-pour background would leave a ghost there."""
    rng = np.random.default_rng(4)
    stage = make_stage("esprit", CFG, range_window_m=WINDOW)
    r_b, r_s = 0.36, 0.36 - 0.5 * BIN_M
    sigma = sigma_for(30.0)
    pre = [synth([(r_b, 1.0, 0.0)], sigma, rng) for _ in range(16)]
    stage.learn_static(pre, surface_range_m=None)  # the bottom is clutter, no surface yet
    errs, ghost = [], []
    for _ in range(20):
        s = synth([(r_s, 0.8 * np.exp(2j * np.pi * rng.uniform()), 0.0)], sigma, rng)
        cands = stage.measure(s, r_s + 0.002)
        best = surface_candidate(cands, r_s + 0.002)
        errs.append(abs(best.range_m - r_s))
        near_b = [c for c in cands if abs(c.range_m - r_b) < 0.25 * BIN_M]
        ghost.append(max((abs(c.amplitude) for c in near_b), default=0.0))
    assert np.median(errs) < 1.0e-3
    assert np.median(ghost) < 0.2  # the bottom's echo was 1.0
    # the naive alternative: background subtraction puts an echo of amplitude 1 at the bottom's range
    bg = np.mean([p.r for p in pre], axis=0)
    s = synth([(r_s, 0.8, 0.0)], sigma, rng)
    naive = make_stage("esprit-free", CFG, range_window_m=WINDOW).measure(
        Spectrum(power=s.power, grid=None, r=(s.r - bg).astype(np.complex64)), r_s
    )
    assert any(abs(c.range_m - r_b) < 0.1 * BIN_M and abs(c.amplitude) > 0.8 for c in naive)


def test_surface_on_top_of_a_static_echo() -> None:
    """The surface at exactly the range of a learned static echo (the two add into one exponential): no
    numerical failure, and the changed echo is reported as a non-clutter candidate at that range."""
    rng = np.random.default_rng(12)
    stage = make_stage("esprit", CFG, range_window_m=WINDOW)
    sigma = sigma_for(30.0)
    stage.learn_static([synth([(0.34, 1.0, 0.0), (0.30, 0.9j, 0.05)], sigma, rng) for _ in range(12)], 0.34)
    errs = []
    for _ in range(10):
        s = synth([(0.30, 1.0, 0.0), (0.30, 0.9j, 0.05)], sigma, rng)
        for prior in (0.30, 0.302, 0.31):
            best = surface_candidate(stage.measure(s, prior), prior)
            assert best is not None
            errs.append(abs(best.range_m - 0.30))
    assert np.median(errs) < 1.5e-3


def test_warm_start_still_sees_a_new_echo_at_once() -> None:
    """Frames after the first start from the previous frame's echoes; an echo that appears (the stream, the
    source container) leaves a misfit the learned noise cannot explain, so ESPRIT runs on that very frame."""
    rng = np.random.default_rng(13)
    stage = make_stage("esprit", CFG, range_window_m=WINDOW)
    assert stage.warm_frames > 0
    sigma = sigma_for(30.0)
    stage.learn_static([synth([(0.34, 1.0, 0.0), (0.25, 0.7, 0.0)], sigma, rng) for _ in range(12)], 0.34)
    for i in range(12):
        echoes = [(0.33, 1.0, 0.0), (0.25, 0.7, 0.0)] + ([(0.37, 1.5, 0.1)] if i >= 6 else [])
        cands = stage.measure(synth(echoes, sigma, rng), 0.33)
        found = [c for c in cands if abs(c.range_m - 0.37) < 2e-3 and c.label == "echo"]
        assert bool(found) == (i >= 6)
        assert abs(surface_candidate(cands, 0.33).range_m - 0.33) < 2e-3


def test_bad_input_is_reported() -> None:
    stage = make_stage("esprit", CFG, range_window_m=WINDOW)
    with pytest.raises(MeasureError, match="shape"):
        stage.measure(Spectrum(power=np.zeros((1, 1)), grid=None, r=np.zeros((3, 256), np.complex64)))
    with pytest.raises(MeasureError, match="at least 2 complete"):
        stage.learn_static([synth([(0.3, 1.0, 0.0)], 0.1, np.random.default_rng(0))])
    with pytest.raises(MeasureError, match="range window"):
        make_stage("esprit", CFG, range_window_m=(0.5, 0.2))
    with pytest.raises(MeasureError, match="max range"):
        make_stage("esprit", CFG, range_window_m=(0.5, 20.0))
    with pytest.raises(MeasureError, match="needs a grid"):
        make_stage("esprit", CFG)


@pytest.mark.parametrize("mode", ["first", "replace"])
def test_targeted_h1_releases_only_the_vanished_echo(mode: str) -> None:
    """H1t (``h1_targeted``): the table's static echo vanishes (shadowed) while the rim and the bottom stay.
    Only the table is released (and dropped: no echo is reported at its range), the rim and the bottom stay
    "clutter" at their learned amplitudes, and the surface is measured within 1 mm."""
    rng = np.random.default_rng(21)
    stage = make_stage("esprit", CFG, range_window_m=WINDOW, h1_targeted=mode)
    sigma = sigma_for(30.0)
    r_rim, r_bot, r_tab, r_s = 0.24, 0.36, 0.40, 0.30
    a_rim, a_bot, a_tab = 0.7 * np.exp(0.4j), 0.6 * np.exp(-1.1j), 0.9 * np.exp(2.0j)
    static = [(r_rim, a_rim, 0.1), (r_bot, a_bot, 0.0), (r_tab, a_tab, -0.05)]
    model = stage.learn_static([synth(static + [(r_s, 1.0, 0.0)], sigma, rng) for _ in range(16)], r_s)
    assert model.size == 3
    i_tab = int(np.argmin(np.abs(model.ranges_m - r_tab)))
    releases: list[np.ndarray | None] = []
    fit_h1 = stage._fit_h1

    def spy(*a: object) -> object:
        releases.append(None if len(a) < 4 or a[3] is None else np.asarray(a[3]).copy())
        return fit_h1(*a)

    stage._fit_h1 = spy
    errs = []
    for _ in range(12):
        s = synth(static[:2] + [(r_s, 1.0 * np.exp(2j * np.pi * rng.uniform()), 0.0)], sigma, rng)
        cands = stage.measure(s, r_s + 0.002)
        errs.append(abs(surface_candidate(cands, r_s + 0.002).range_m - r_s))
        assert not [c for c in cands if abs(c.range_m - r_tab) < 0.25 * BIN_M and abs(c.amplitude) > 0.2]
        for r, a in ((r_rim, a_rim), (r_bot, a_bot)):
            near = [c for c in cands if abs(c.range_m - r) < 0.1 * BIN_M]
            assert len(near) == 1 and near[0].label == "clutter"
            assert abs(abs(near[0].amplitude) - abs(a)) < 0.05 * abs(a)
    assert np.median(errs) < 1.0e-3
    targeted = [r for r in releases if r is not None]
    assert targeted, "H1t was never fitted"
    expected = np.zeros(3, dtype=bool)
    expected[i_tab] = True
    assert all(np.array_equal(r, expected) for r in targeted)
    if mode == "replace":
        assert all(r is not None for r in releases)  # the full H1 is never fitted
