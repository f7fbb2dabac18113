"""sim.materials against textbook values and independent calculations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import materials as mat


def test_water_permittivity_and_reflection_at_62ghz():
    eps = mat.permittivity("water", 62e9)
    assert eps.real == pytest.approx(10.6, abs=0.3)
    assert -eps.imag == pytest.approx(19.2, abs=0.5)
    g = mat.normal_reflection("water", 62e9)
    # independent: |(1 - sqrt(eps)) / (1 + sqrt(eps))| with the physics.md value 10.6 - j19.2
    n = np.sqrt(10.6 - 19.2j)
    assert abs(g) == pytest.approx(abs((1 - n) / (1 + n)), abs=0.005)
    assert abs(g) == pytest.approx(0.69, abs=0.01)


def test_metals_reflect_almost_fully_and_oil_weakly():
    assert abs(mat.normal_reflection("aluminium")) > 0.999
    assert abs(mat.normal_reflection("steel")) > 0.997  # stainless, 1.45 MS/m
    assert 0.17 < abs(mat.normal_reflection("oil")) < 0.3


@pytest.mark.parametrize(
    "name,thickness_m,want_db", [("glass", 3e-3, -10.0), ("pet", 0.5e-3, -7.0), ("pp", 1e-3, -9.0)]
)
def test_thin_walls_match_physics_doc(name, thickness_m, want_db):
    f = np.linspace(60e9, 64e9, 81)
    r, t = mat.slab_reflection_transmission(name, thickness_m, f)
    db = 20 * np.log10(np.abs(r))
    assert np.median(db) == pytest.approx(want_db, abs=2.5)
    # lossless-ish slab conserves power
    assert np.all(np.abs(r) ** 2 + np.abs(t) ** 2 <= 1.0 + 1e-9)


def test_slab_against_transfer_matrix():
    """Independent reference: characteristic-matrix (ABCD) of a layer, normal incidence."""
    eps = 6.3 - 0.3j
    d = 3e-3
    f = np.linspace(60e9, 64e9, 9)
    r, t = mat.slab_reflection_transmission(eps, d, f)
    n = np.sqrt(eps)
    if n.imag > 0:
        n = np.conj(n)
    for i, fi in enumerate(f):
        k0 = 2 * math.pi * fi / 299_792_458.0
        dl = k0 * n * d
        m = np.array([[np.cos(dl), 1j * np.sin(dl) / n], [1j * n * np.sin(dl), np.cos(dl)]])
        b, c = m @ np.array([1.0, 1.0])
        rr = (b - c) / (b + c)
        tt = 2 / (b + c) * np.exp(1j * k0 * d)
        assert r[i] == pytest.approx(rr, abs=1e-9)
        assert t[i] == pytest.approx(tt, abs=1e-9)


def test_fabry_perot_ripple_over_the_sweep():
    f = np.linspace(60e9, 64e9, 201)
    r, _ = mat.slab_reflection_transmission("glass", 3e-3, f)
    db = 20 * np.log10(np.abs(r))
    assert db.max() - db.min() > 3.0  # a 3 mm glass wall is near half-wave resonance across the band


def test_roughness_matches_gaussian_phase_average():
    lam = 299_792_458.0 / 62e9
    rng = np.random.default_rng(1)
    for sigma in (0.3e-3, 0.8e-3):
        for cos_t in (1.0, 0.8):
            h = rng.normal(0, sigma, 400_000)
            mc = abs(np.mean(np.exp(1j * 2 * (2 * math.pi / lam) * h * cos_t)))
            assert mat.roughness_amplitude_factor(sigma, cos_t, lam) == pytest.approx(mc, abs=0.005)


def test_unknown_material_is_a_clear_error():
    with pytest.raises(KeyError, match="unknown material 'unobtainium'"):
        mat.permittivity("unobtainium")
