"""The finite-mirror ("disc") range estimator against closed-form pairs and the analytic synthesizer.

The reference signals are written here from the physics, independently of :mod:`radareye.dsp.refine`:
specular point at R and the physical-optics edge ring at sqrt(R^2 + a^2), the ring's weight on RX m the
Bessel function J0(2 pi f m d a / (c R_edge)) (scipy), device sign convention exp(+j 4 pi f R / c).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import j0

from radareye.config import default_config
from radareye.dsp.refine import crb_range_std_exact_m, disc_ring_factor, refine_range, refine_range_disc
from radareye.errors import RadarEyeError

C = 299_792_458.0
CFG = default_config()
F = np.asarray(CFG.freqs_hz, dtype=np.float64)
M = CFG.num_rx
D = C / float(F.mean()) / 2.0  # lambda / 2 at the mean sampled frequency
A_M = 0.04  # container radius


def steer(r_m: float) -> np.ndarray:
    return np.exp(4j * np.pi * F * r_m / C)[None, :]


def pair(r_m: float, ratio: complex) -> np.ndarray:
    """x[m, k] = s(R) + ratio * (R^2 / R_e^2) * J0(2 pi f_k m d a / (c R_e)) s(R_e), complex [M, K]."""
    re = math.hypot(r_m, A_M)
    ring = j0(2 * np.pi * F[None, :] * np.arange(M)[:, None] * D * A_M / (C * re))
    return steer(r_m) + ratio * (r_m / re) ** 2 * ring * steer(re)


def noisy(x: np.ndarray, snr_db: float, rng: np.random.Generator) -> np.ndarray:
    """Complex white noise at integrated SNR ``snr_db`` (sum |x|^2 over the frame / noise power per sample)."""
    sigma = math.sqrt(float(np.sum(np.abs(x) ** 2)) / 10 ** (snr_db / 10))
    ph = np.exp(2j * np.pi * rng.uniform())
    return ph * x + sigma / math.sqrt(2) * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))


def errors_mm(r_m: float, ratio: complex, snr_db: float, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Range errors [mm] of the single-echo ML and of the disc fit (started from the ML range)."""
    rng = np.random.default_rng(seed)
    xc = pair(r_m, ratio)
    e_ml, e_disc = np.empty(n), np.empty(n)
    for t in range(n):
        x = noisy(xc, snr_db, rng)
        r_ml = refine_range(x, F, r_m + rng.uniform(-0.005, 0.005), method="ml")
        r_d, _ = refine_range_disc(x, F, r_ml, A_M, spacing_m=D)
        e_ml[t], e_disc[t] = (r_ml - r_m) * 1e3, (r_d - r_m) * 1e3
    return e_ml, e_disc


def test_ring_factor_on_axis_is_the_bessel_function():
    for r_m in (0.1, 0.23, 0.3):
        re = math.hypot(r_m, A_M)
        ref = j0(2 * np.pi * F[None, :] * np.arange(M)[:, None] * D * A_M / (C * re))
        got = disc_ring_factor(F, M, D, r_m, A_M)
        np.testing.assert_allclose(got, ref, atol=1e-9)


@pytest.mark.parametrize("ratio", [-1.0, -0.7, -1.3 * np.exp(0.5j)], ids=["-1", "-0.7", "-1.3phase"])
def test_disc_removes_the_centroid_bias_of_the_pair(ratio):
    rows = []
    for r_m in (0.23, 0.26, 0.29):
        e_ml, e_disc = errors_mm(r_m, ratio, 30.0, 600, seed=int(r_m * 1000))
        rows.append((r_m, np.median(e_ml), np.median(e_disc), e_disc.std()))
    print(f"\nB/A = {ratio}: R [m] | ML median err [mm] | disc median err [mm] | disc std [mm]")
    for row in rows:
        print("  {:.2f} | {:+.3f} | {:+.3f} | {:.3f}".format(*row))
    for r_m, _med_ml, med_disc, std_disc in rows:
        assert abs(med_disc) <= 0.1, (r_m, med_disc)
        assert std_disc < 1.0, (r_m, std_disc)  # bound here: ~0.5-0.7 mm at 30 dB (the ring's J0 weights)
    # the single-echo ML is biased by about a millimetre for the physical ratio (its centroid)
    if ratio == -1.0 or abs(ratio) > 1.0:
        assert min(abs(r[1]) for r in rows) >= 0.5, rows


def test_single_echo_is_still_unbiased():
    rng = np.random.default_rng(7)
    for r_m in (0.23, 0.27):
        errs = []
        for _ in range(240):
            x = noisy(steer(r_m) * np.ones((M, 1)), 30.0, rng)
            r_d, info = refine_range_disc(x, F, r_m + rng.uniform(-0.003, 0.003), A_M, spacing_m=D)
            errs.append((r_d - r_m) * 1e3)
        errs = np.array(errs)
        crb_mm = float(crb_range_std_exact_m(1000.0, F)) * 1e3
        med = float(np.median(errs))
        print(f"\nsingle echo at {r_m} m: disc median {med:+.3f} mm, std {errs.std():.3f} (CRB {crb_mm:.3f})")
        assert abs(np.median(errs)) <= 0.1
        assert errs.std() < 1.5 * crb_mm  # the free ring column costs some variance, not bias


def test_clutter_columns_take_static_echoes_out_of_the_model():
    # pair + a static echo 2.2 cm nearer (the rim at full fill), different amplitude/phase on every RX
    r_m, r_rim = 0.226, 0.2043
    rim = 0.6 * np.exp(1j * np.array([0.0, 0.9, 1.7, 2.2]))[:, None] * steer(r_rim)
    x = pair(r_m, -1.0) + rim
    r0 = refine_range(x, F, r_m, method="ml")
    r_plain, _ = refine_range_disc(x, F, r0, A_M, spacing_m=D)
    r_col, info = refine_range_disc(x, F, r0, A_M, spacing_m=D, clutter_ranges_m=[r_rim])
    print(f"\nrim in the lobe: ML {1e3 * (r0 - r_m):+.3f} mm, disc {1e3 * (r_plain - r_m):+.3f}, +rim column "
          f"{1e3 * (r_col - r_m):+.3f}")  # fmt: skip
    assert abs(r_col - r_m) < 1e-5
    assert abs(r_plain - r_m) > 5e-4
    assert abs(info["ratio"] + (r_m / math.hypot(r_m, A_M)) ** 2) < 1e-3  # the physical-optics ratio back


def test_bad_input_is_reported():
    x = pair(0.25, -1.0)
    with pytest.raises(RadarEyeError, match="radius_m"):
        refine_range_disc(x, F, 0.25, 0.0)
    with pytest.raises(RadarEyeError, match="samples"):
        refine_range_disc(x[:, :100], F, 0.25, A_M)
    with pytest.raises(RadarEyeError, match="coarse_range_m"):
        refine_range_disc(x, F, float("nan"), A_M)


# ---------------------------------------------------------------------------------------------------------
# Through the analytic synthesizer (sim.echo.analytic: labels surface / surface_edge)
# ---------------------------------------------------------------------------------------------------------


def _static_state(level_m: float):
    from sim.scenario import load_scenario
    from sim.scene import PourScene

    scene = PourScene(load_scenario("static-fill-v1", overrides={"static.level_m": level_m}), 0)
    return scene, next(iter(scene.states(n_frames=1)))


@pytest.mark.parametrize("level_m", [0.02, 0.045, 0.07])
def test_synthesizer_surface_pair_is_fitted_exactly(level_m):
    """Noise-free frame of only the synthesizer's surface + surface_edge paths (antenna patterns, HPF and
    the 8-point PO ring included): the disc fit finds the true range, the single-echo ML the centroid."""
    from sim.echo.adc import adc_from_echoes
    from sim.echo.analytic import AnalyticSynthesizer
    from sim.echo.base import Echoes

    scene, st = _static_state(level_m)
    e = AnalyticSynthesizer(CFG).echoes(st, np.random.default_rng(0))
    sel = np.isin(e.label, ["surface", "surface_edge"])
    e = Echoes(e.delay_s[sel], e.amplitude[sel], e.direction[sel], e.velocity_m_per_s[sel], e.label[sel])
    x = adc_from_echoes(e, CFG, None, leakage=False, quantize=False).mean(axis=0)
    r_true = scene.radar_height_m - level_m
    r_ml = refine_range(x, F, r_true, method="ml")
    r_d, _ = refine_range_disc(x, F, r_ml, scene.container_radius_m)
    print(f"\nlevel {level_m} m: ML {1e3 * (r_ml - r_true):+.3f} mm, disc {1e3 * (r_d - r_true):+.3f} mm")
    assert abs(r_d - r_true) < 1e-4
    assert abs(r_ml - r_true) > 8e-4


def test_static_scene_level_error_disc_vs_parabolic():
    """The whole static scene (rim, table, diffuse surface, noise) through the beamformer and the trackers'
    RangeRefiner: median level error over frames at 3 levels, refine='parabolic' vs 'disc' (rim column
    from the geometry, one extra static echo - the table - from the residual)."""
    from radareye.dsp.beamform import Beamformer, make_grid
    from radareye.dsp.types import MountGeometry
    from radareye.track.refine import RangeRefiner
    from sim.echo.analytic import AnalyticSynthesizer

    synth = AnalyticSynthesizer(CFG)
    rows = []
    for level_m in (0.03, 0.05, 0.07):
        scene, st = _static_state(level_m)
        geo = MountGeometry(scene.radar_height_m, scene.container_radius_m, st.target.inner_height_m)
        grid = make_grid((-0.3, 0.3), (0.15, 0.34), 7, 96)
        bf = Beamformer(CFG, grid)
        refiners = {m: RangeRefiner(m, grid, geo) for m in ("parabolic", "disc")}
        for rf in refiners.values():
            rf.set_waveform(F, CFG.wavelength_m / 2.0)
        r_true = scene.radar_height_m - level_m
        errs = {m: [] for m in refiners}
        rng = np.random.default_rng(11)
        i0 = int(np.argmin(np.abs(np.asarray(grid.angles_rad))))
        for k in range(8):
            sp = bf(synth.frame(st, rng), k)
            j = int(np.argmin(np.abs(np.asarray(grid.ranges_m) - r_true)))
            for m, rf in refiners.items():
                errs[m].append(abs(rf.refine(sp, i0, j) - r_true) * 100.0)
        rows.append((level_m, float(np.median(errs["parabolic"])), float(np.median(errs["disc"]))))
    print("\nlevel [m] | parabolic median |err| [cm] | disc [cm]")
    for row in rows:
        print("  {:.3f} | {:.3f} | {:.3f}".format(*row))
    for level_m, par, disc in rows:
        assert disc < 0.7 * par, (level_m, par, disc)
    assert max(r[2] for r in rows[1:]) < 0.05  # at 3 cm the table, a bin behind, still costs ~1 mm
