"""Clutter suppression on a closed-form scene: static clutter + a surface that moves after the background
was taken. Neither the empty-scene background nor the adaptive filter may leave a ghost at the pre-pour
level; the naive first-frames mean does (which shows that the ghost metric can fail)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.dsp.beamform import Beamformer, default_grid
from radareye.dsp.clutter import CLUTTER_FILTERS, make_clutter
from radareye.dsp.types import MountGeometry
from radareye.errors import RadarEyeError

C = 299_792_458.0
GEO = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10)
R_OLD, R_NEW = 0.29, 0.22  # surface range before the pour (1 cm fill) and after (8 cm fill)
T_POUR, N_FRAMES = 100, 300


@pytest.fixture(scope="module")
def cfg():
    return default_config()


def echo(cfg, range_m, angle_rad=0.0, amp=1.0):
    d = cfg.wavelength_m / 2
    m = np.arange(cfg.num_rx)[:, None]
    f = cfg.freqs_hz[None, :]
    return amp * np.exp(2j * np.pi * f * (2 * range_m / C - m * d * math.sin(angle_rad) / C))


def scene(cfg, rim_amp=0.3):
    """Frames of r [rx, samples]: (r, surface echo alone, empty-scene background). Static: TX->RX leakage
    at 4 cm (strong), the rim at 20 cm (slightly off axis), the table outside at 45 cm."""
    static = echo(cfg, 0.04, 0.0, 5.0) + echo(cfg, 0.20, 0.15, rim_amp * 1j) + echo(cfg, 0.45, 0.3, 1.0)
    bottom = echo(cfg, 0.30, 0.0, 0.8)  # the empty container's bottom, hidden once liquid covers it
    rng = np.random.default_rng(11)
    frames = []
    for t in range(N_FRAMES):
        r_s = R_OLD if t < T_POUR else max(R_OLD - 0.001 * (t - T_POUR), R_NEW)  # 1 mm/frame = 50 mm/s
        s = echo(cfg, r_s, 0.0, 1.0 * np.exp(0.4j))
        noise = 0.05 * (rng.standard_normal(s.shape) + 1j * rng.standard_normal(s.shape))
        frames.append((static + s + noise, s))
    return frames, static + bottom


def ghost_at_old_level(cfg, r_clean, s_true):
    """|a(R_old)^H (r_clean - s_true)| relative to the surface's own peak |a(R_old)^H s_old|."""
    a = echo(cfg, R_OLD)
    return abs(np.vdot(a, r_clean - s_true)) / abs(np.vdot(a, echo(cfg, R_OLD)))


@pytest.mark.parametrize("name", ["background", "adaptive", "first-frames"])
def test_no_ghost_at_pre_pour_level(cfg, name):
    frames, empty_bg = scene(cfg)
    if name == "background":
        flt = make_clutter(name, cfg, GEO, background=empty_bg)
    else:
        flt = make_clutter(name, cfg, GEO)
    outs = [flt.update(r) for r, _ in frames]
    assert outs[-1].dtype == np.complex64 and outs[-1].shape == (4, 256)
    s_end = frames[-1][1]
    ghost = ghost_at_old_level(cfg, outs[-1], s_end)
    if name == "first-frames":
        assert ghost > 0.9  # the pre-pour surface sits in its background: a full-strength ghost
        return
    assert ghost < 0.05
    # The surface itself is kept (static before the pour and moving during it) and the clutter is gone.
    bf = Beamformer(cfg, default_grid(cfg, GEO))
    for t in (T_POUR - 1, T_POUR + 30, N_FRAMES - 1):
        s = frames[t][1]
        p_clean, p_true = bf.power(outs[t]), bf.power(s.astype(np.complex64))
        assert np.max(np.abs(p_clean - p_true)) < 0.1 * np.max(p_true), t


def test_plain_empty_background_keeps_the_bottom_as_a_ghost(cfg):
    # Without the geometry the empty container's bottom stays in r_bg: once liquid hides the bottom, its
    # negated echo sits at level 0, 1 cm below the pre-pour level (which is why the bottom is removed).
    frames, empty_bg = scene(cfg)
    flt = make_clutter("background", background=empty_bg)
    out = flt.update(frames[-1][0])
    a_b = echo(cfg, 0.30)
    assert abs(np.vdot(a_b, out - frames[-1][1])) / abs(np.vdot(a_b, a_b)) > 0.5
    assert ghost_at_old_level(cfg, out, frames[-1][1]) > 0.5


def test_adaptive_seeded_with_empty_scene_is_clean_from_the_first_frame(cfg):
    frames, empty_bg = scene(cfg)
    flt = make_clutter("adaptive", cfg, GEO, background=empty_bg)
    outs = [flt.update(r) for r, _ in frames]
    ghosts = [ghost_at_old_level(cfg, outs[t], frames[t][1]) for t in (0, T_POUR - 1, T_POUR + 30, N_FRAMES - 1)]
    assert max(ghosts) < 0.05, ghosts


def test_adaptive_with_a_rim_stronger_than_the_surface(cfg):
    # The rim outshines the surface: acquisition must not take the rim for the surface (it would put the
    # surface into the background and leave a full ghost once it moves).
    frames, _ = scene(cfg, rim_amp=2.0)
    flt = make_clutter("adaptive", cfg, GEO)
    outs = [flt.update(r) for r, _ in frames]
    assert abs(flt.surface_range_m - R_NEW) < 1e-3
    assert ghost_at_old_level(cfg, outs[-1], frames[-1][1]) < 0.05
    assert ghost_at_old_level(cfg, outs[T_POUR - 1], frames[T_POUR - 1][1]) < 0.05


def test_registry_and_errors(cfg):
    assert {"none", "background", "adaptive"} <= set(CLUTTER_FILTERS)
    r = np.ones((4, 256), np.complex64)
    np.testing.assert_array_equal(make_clutter("none").update(r), r)
    with pytest.raises(RadarEyeError, match="unknown clutter"):
        make_clutter("bogus")
    with pytest.raises(RadarEyeError, match="background"):
        make_clutter("background")
    with pytest.raises(RadarEyeError, match="shape"):
        make_clutter("background", background=r).update(r[:3])


def _fit_point_echo_reference(x, freqs_hz, range0_m, bounds_m):
    """The point-echo fit written with the plain refinement functions of radareye.dsp.refine (Hann weights,
    common ML range, per-antenna ML ranges kept within 1 cm of it, least-squares amplitudes)."""
    from radareye.dsp.refine import refine_range_ml, refine_range_ml_rows

    f = np.asarray(freqs_hz, dtype=np.float64)
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * (np.arange(f.shape[0]) + 0.5) / f.shape[0])
    xw = np.asarray(x, dtype=np.complex128) * w
    r_common = refine_range_ml(xw, f, range0_m)
    if bounds_m is not None and not bounds_m[0] <= r_common <= bounds_m[1]:
        r_common = float(range0_m)
    r_m = refine_range_ml_rows(xw, f, r_common, n_iter=2)
    r_m = np.where(np.abs(r_m - r_common) > 0.01, r_common, r_m)
    steer = np.exp(4j * np.pi * f[None, :] * r_m[:, None] / C)
    amp = (np.conj(steer) * xw).sum(axis=1) / w.sum()
    return r_common, amp[:, None] * steer


@pytest.mark.parametrize("grid", ["uniform", "jittered"])
def test_fast_point_echo_fit_matches_the_refine_functions(cfg, grid):
    from radareye.dsp.clutter import fit_point_echo

    rng = np.random.default_rng(5)
    f = np.asarray(cfg.freqs_hz, dtype=np.float64)
    if grid == "jittered":  # not a linear chirp: the fit must not rely on uniform frequencies
        f = f + rng.uniform(-0.2, 0.2, f.shape) * (f[1] - f[0])
    cases = [  # (range of the echo, angle, start, bounds)
        (0.2513, 0.0, 0.25, (0.24, 0.26)),
        (0.2137, 0.4, 0.215, None),  # off axis: per-antenna ranges differ by mm
        (0.2600, 0.0, 0.24, (0.235, 0.245)),  # the fit leaves the bounds: back to the start
    ]
    for r_true, angle, r0, bounds in cases:
        d = cfg.wavelength_m / 2
        m = np.arange(cfg.num_rx)[:, None]
        x = 0.7j * np.exp(2j * np.pi * f[None, :] * (2 * r_true / C - m * d * math.sin(angle) / C))
        x = x + np.exp(2j * np.pi * f[None, :] * 2 * 0.04 / C) * 3.0  # leakage far away
        x = x + 0.05 * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))
        r_ref, model_ref = _fit_point_echo_reference(x, f, r0, bounds)
        r_fast, model_fast = fit_point_echo(x, f, r0, bounds)
        assert abs(r_fast - r_ref) < 1e-10
        assert np.max(np.abs(model_fast - model_ref)) < 1e-8 * np.max(np.abs(model_ref))
        if bounds is not None and not bounds[0] <= r_true <= bounds[1]:
            assert r_fast == r0
        else:
            assert abs(r_fast - r_true) < 2e-3


def test_adaptive_freezes_on_a_still_surface_so_it_does_not_absorb_it(cfg):
    """A surface that stays still for seconds next to a strong static echo (a TX->RX leakage whose tail
    reaches the window): the background stops learning once the fitted surface has not moved for
    ``freeze_after_frames`` frames, so the surface stays in the output at full strength. (The drift it
    prevents is shown end to end by tests/test_acceptance_accuracy.py::test_static_after_pour_with_strong_leakage:
    2.1 cm static median without the freeze, 0.02 cm with it.)"""
    static = echo(cfg, 0.10, 0.0, 12.0) + echo(cfg, 0.20, 0.15, 0.3j)
    s = echo(cfg, 0.25, 0.0, np.exp(0.4j))
    rng = np.random.default_rng(5)
    frames = [
        static + s + 0.05 * (rng.standard_normal(s.shape) + 1j * rng.standard_normal(s.shape)) for _ in range(400)
    ]
    a = echo(cfg, 0.25)

    def kept(flt) -> float:  # surface amplitude left in the last output, relative to the truth
        out = [flt.update(r) for r in frames][-1]
        return abs(np.vdot(a, out)) / abs(np.vdot(a, s))

    frozen = make_clutter("adaptive", cfg, GEO)
    assert kept(frozen) > 0.9
    assert frozen.still_frames > frozen.freeze_after_frames
    # and it learns again as soon as the surface moves
    frozen.update(static + echo(cfg, 0.245, 0.0, np.exp(0.4j)))
    assert frozen.still_frames == 0
