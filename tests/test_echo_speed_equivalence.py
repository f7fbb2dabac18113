"""The fast analytic frame path (scalar geometry, cached static signal, split static/moving beat, in-place
noise) against a literal synthesis of the same paths, and its random-draw order.

``AnalyticSynthesizer.frame`` is what the benchmarks and captures use; ``echoes`` is what the physics tests in
``test_echo_analytic.py`` check against Kirchhoff integrals and closed forms. Here every frame of a scenario's
pour phases (and off-axis, tilted, empty and gripper-less variants) must equal the literal complex128
``sum_p a_p G(u_p) H(S tau_p) exp(j 2 pi f_k tau_pcmk)`` of its own echoes plus the TX->RX leakage, written
out below from the ADC model's formulas (not from ``sim.echo.adc``), and ``frame`` must consume the random
generator exactly as ``echoes`` followed by one block of noise uniforms (``benchmarks.runner`` relies on it).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from radareye.config import default_config
from sim.echo.analytic import AnalyticSynthesizer
from sim.scenario import load_scenario
from sim.scene import PourScene
from sim.state import Box, Pose

C = 299_792_458.0  # independent of the code under test


def _gain(u: np.ndarray) -> np.ndarray:
    """ISK element power gain (7 dBi, 90 deg / 40 deg half-power beamwidths, -20 dB behind)."""
    qa = math.log(0.5) / math.log(math.cos(math.radians(45.0)))
    qe = math.log(0.5) / math.log(math.cos(math.radians(20.0)))
    g0 = 10**0.7
    front = g0 * np.clip(1 - u[:, 0] ** 2, 0, 1) ** (qa / 2) * np.clip(1 - u[:, 1] ** 2, 0, 1) ** (qe / 2)
    return np.where(u[:, 2] > 0, np.maximum(front, g0 * 0.01), g0 * 0.01)


def _literal_frame(cfg, delay_s, amp, direction, vel, pattern) -> np.ndarray:
    """Noise-free ADC counts, complex128 [C, M, K], one exponential per (path, chirp, rx, sample)."""
    p = cfg.profile
    n_c, n_m, n_k = cfg.frame_shape
    t_k = p.adc_start_time_s + np.arange(n_k) / p.sample_rate_hz
    f_k = p.start_freq_hz + p.slope_hz_per_s * t_k
    t = np.arange(n_c)[:, None] * (p.idle_time_s + p.ramp_end_time_s) + t_k  # [C, K]
    d = C / cfg.center_freq_hz / 2
    g = _gain(direction) if pattern else np.ones(len(delay_s))
    fb = p.slope_hz_per_s * delay_s
    hpf = np.ones(len(delay_s), complex)
    for fc in (p.hpf1_corner_hz, p.hpf2_corner_hz):
        hpf *= (1j * fb / fc) / (1 + 1j * fb / fc)
    tx_v = math.sqrt(10 ** ((12.0 - 30.0) / 10))  # 12 dBm
    counts = 32767 / math.sqrt(10 ** ((10.0 - p.rx_gain_db - 30.0) / 10))  # +10 dBm full scale at the ADC
    a = amp * g * hpf * tx_v * counts
    tau = (
        delay_s[:, None, None, None]
        + 2 * vel[:, None, None, None] * t[None, :, None, :] / C
        - np.arange(n_m)[None, None, :, None] * d * direction[:, 0, None, None, None] / C
    )
    ph = f_k * tau - 0.5 * p.slope_hz_per_s * delay_s[:, None, None, None] ** 2
    return np.einsum("p,pcmk->cmk", a, np.exp(2j * np.pi * ph))


def _expected(cfg, e) -> np.ndarray:
    paths = _literal_frame(cfg, e.delay_s, e.amplitude, e.direction, e.velocity_m_per_s, True)
    leak_amp = np.array([10 ** (-45.0 / 20) + 0j])  # TX->RX coupling at 3 cm, no antenna pattern
    leak = _literal_frame(cfg, np.array([0.06 / C]), leak_amp, np.array([[0, 0, 1.0]]), np.zeros(1), False)
    return paths + leak


def _states(seed: int) -> list:
    states = list(PourScene(load_scenario("pour-basic-v1"), seed).states(n_frames=400))
    picked = [states[i] for i in (0, 1, 120, 200, 230, 250, 260, 300, 399)]  # before, during, after the pour
    s = states[250]
    r = s.radar.position_m
    variants = [
        dataclasses.replace(s, radar=dataclasses.replace(s.radar, position_m=r + np.array([0.03, -0.01, 0.0]))),
        dataclasses.replace(s, liquid=dataclasses.replace(s.liquid, surface_normal=np.array([0.48, 0, 0.88]))),
        dataclasses.replace(s, liquid=dataclasses.replace(s.liquid, level_m=0.0)),
        dataclasses.replace(s, gripper=(), source=None),
    ]
    return picked + variants


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_frames_equal_a_literal_synthesis_of_their_echoes_and_draw_in_order(seed):
    cfg = default_config()
    fast = AnalyticSynthesizer(cfg, noise_figure_db=-200.0, quantize=False)  # the noise draws still happen
    labels = set()
    for i, st in enumerate(_states(seed)):
        rng_a = np.random.default_rng([seed, i])
        rng_b = np.random.default_rng([seed, i])
        x = fast.frame(st, rng_a)
        e = fast.echoes(st, rng_b)  # the same fading draws
        labels |= set(e.label)
        ref = _expected(cfg, e)
        assert x.dtype == np.complex64 and x.shape == cfg.frame_shape
        np.testing.assert_allclose(x, ref, rtol=0, atol=3e-5 * np.abs(ref).max() + 1e-3, err_msg=f"state {i}")
        n = 2 * math.prod(cfg.frame_shape)
        rng_b.random((2, n // 2), dtype=np.float32)  # the receiver noise: one block of uniforms
        assert rng_a.bit_generator.state == rng_b.bit_generator.state, f"state {i}: draws differ"
    # the frames above exercised every kind of path the scenario has
    assert {"surface", "surface_edge", "surface_diffuse", "stream", "gripper", "source_wall", "rim"} <= labels
    assert {"table", "double", "bottom", "bottom_edge"} <= labels


def test_quantized_frame_is_the_rounded_clipped_float_frame():
    cfg = default_config()
    st = _states(0)[5]
    q = AnalyticSynthesizer(cfg).frame(st, np.random.default_rng(9))
    f = AnalyticSynthesizer(cfg, quantize=False).frame(st, np.random.default_rng(9))
    np.testing.assert_array_equal(q.real, np.clip(np.rint(f.real), -32768, 32767))
    np.testing.assert_array_equal(q.imag, np.clip(np.rint(f.imag), -32768, 32767))
    # what rounding left is the receiver noise: k T0 fs F at NF 12 dB, per rail, in counts
    p = cfg.profile
    sigma = 32767 / math.sqrt(10 ** ((10.0 - p.rx_gain_db - 30.0) / 10))
    sigma *= math.sqrt(1.380649e-23 * 290.0 * p.sample_rate_hz * 10**1.2 / 2)
    noise = f - _expected(cfg, AnalyticSynthesizer(cfg).echoes(st, np.random.default_rng(9)))
    assert np.std(noise.real) == pytest.approx(sigma, rel=0.06)
    assert np.std(noise.imag) == pytest.approx(sigma, rel=0.06)


def test_near_specular_facet_path_arrives_from_the_foot_of_the_perpendicular():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg, double_bounce=False)
    st = _states(0)[-1]  # no gripper, no source
    radar_z = float(st.radar.position_m[2])
    # a 6 x 6 cm aluminium plate 2 cm off the radar's axis, facing it: the specular point (the foot of the
    # perpendicular from the radar) lies on the plate, so the echo comes from range h
    palm = Box(
        "palm", Pose(st.radar.position_m + np.array([0.02, 0.0, -0.15]), np.eye(3)), np.full(3, 0.03), "aluminium"
    )
    e = syn.echoes(dataclasses.replace(st, gripper=(palm,)))
    d = e.delay_s[e.label == "gripper"]
    h = radar_z - (radar_z - 0.15 + 0.03)
    assert np.min(d) * C / 2 == pytest.approx(h, abs=1e-6)
