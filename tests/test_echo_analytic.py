"""The analytic synthesizer against the image method, a numerical Kirchhoff integral and plate formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from sim.echo.adc import AdcSynthesis
from sim.echo.analytic import AnalyticSynthesizer
from sim.state import Box, Container, Liquid, Pose, SceneState, Stream, Truth

C = 299_792_458.0
DOWN = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # radar x = world x, boresight -z


def _state(level_m=0.03, material="water", normal=(0, 0, 1.0), rough=0.0, gripper=(), radar_xy=(0.0, 0.0),
           radar_z=0.305, velocity=0.0) -> SceneState:  # fmt: skip
    target = Container("target", Pose(np.array([0, 0, 0.005]), np.eye(3)), 0.04, 0.10, 0.003, "glass")
    n = np.asarray(normal, float)
    return SceneState(
        frame=0,
        time_s=0.0,
        radar=Pose(np.array([radar_xy[0], radar_xy[1], radar_z]), DOWN),
        target=target,
        liquid=Liquid(level_m, material, n / np.linalg.norm(n), rough, velocity),
        table_z_m=0.0,
        source=None,
        source_liquid_volume_ml=0.0,
        gripper=tuple(gripper),
        stream=Stream.empty(),
        truth=Truth(level_m * 100, 0.0, False),
    )


def _by_label(e, label):
    sel = e.label == label
    return e.delay_s[sel], e.amplitude[sel]


def test_surface_echo_follows_the_image_method():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg)
    lam = C / cfg.center_freq_hz
    n = np.sqrt(10.6 - 19.2j)  # physics.md water permittivity at 62 GHz
    gamma = abs((1 - n) / (1 + n))
    for level in (0.01, 0.04, 0.07):
        e = syn.echoes(_state(level))
        d, a = _by_label(e, "surface")
        h = 0.305 - 0.005 - level
        assert d == pytest.approx([2 * h / C], rel=1e-12)
        assert abs(a[0]) == pytest.approx(gamma * lam / (4 * math.pi * 2 * h), rel=0.005)
        np.testing.assert_allclose(e.direction[e.label == "surface"], [[0, 0, 1.0]], atol=1e-12)


def _kirchhoff_disc(r0, centre, normal, radius, gamma, k, n_r=600, n_phi=720):
    """Brute-force PO integral (jk gamma / 2 pi) * integral exp(-2jkR) cos / R^2 dA, times lambda / (4 pi)."""
    e1 = np.cross(normal, [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rho = (np.arange(n_r) + 0.5) / n_r * radius
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2 * math.pi
    rr, pp = np.meshgrid(rho, phi, indexing="ij")
    pts = centre + rr[..., None] * (np.cos(pp)[..., None] * e1 + np.sin(pp)[..., None] * e2)
    v = pts - r0
    dist = np.linalg.norm(v, axis=-1)
    cos = np.abs(v @ normal) / dist
    da = rr * (radius / n_r) * (2 * math.pi / n_phi)
    field = (1j * k * gamma / (2 * math.pi)) * np.sum(np.exp(-2j * k * dist) * cos / dist**2 * da)
    return field * (2 * math.pi / k) / (4 * math.pi)


@pytest.mark.parametrize("offset_m,tilt", [(0.0, 0.0), (0.008, 0.0), (0.0, 0.02)])
def test_finite_opening_matches_a_numerical_kirchhoff_integral(offset_m, tilt):
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg)  # default ring_points
    k = 2 * math.pi * cfg.center_freq_hz / C
    level = 0.03
    normal = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    st = _state(level, normal=normal, radar_xy=(offset_m, 0.0))
    e = syn.echoes(st)
    sel = (e.label == "surface") | (e.label == "surface_edge")
    model = np.sum(e.amplitude[sel] * np.exp(-1j * k * C * e.delay_s[sel]))
    gamma = (
        complex(e.amplitude[e.label == "surface"][0]) * 4 * math.pi * 2 * (e.delay_s[e.label == "surface"][0] * C / 2)
    )
    gamma /= C / cfg.center_freq_hz
    ref = _kirchhoff_disc(st.radar.position_m, np.array([0, 0, 0.005 + level]), normal, 0.04, gamma, k)
    mirror = abs(e.amplitude[e.label == "surface"][0])
    assert abs(model - ref) < 0.03 * mirror, (model, ref)
    # the edge ring is not a small correction here: it changes the echo by more than 3 dB
    assert abs(20 * np.log10(abs(ref) / mirror)) > 3.0 or abs(model - mirror) > 0.3 * mirror


def test_water_hides_the_bottom_and_oil_shows_it_at_the_optical_depth():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg)
    assert "bottom" not in set(syn.echoes(_state(0.005, "water")).label)
    level = 0.02
    d, a = _by_label(syn.echoes(_state(level, "oil")), "bottom")
    assert len(d) == 1
    n_oil = np.sqrt(2.5 - 0.08j).real
    h_bottom = 0.305 - 0.005
    assert d[0] * C / 2 == pytest.approx(h_bottom + (n_oil - 1) * level, abs=1e-6)
    surf = abs(_by_label(syn.echoes(_state(level, "oil")), "surface")[1][0])
    assert 0.1 * surf < abs(a[0])  # the bottom shows through oil, comparable to its weak surface echo


def test_roughness_moves_power_from_the_coherent_echo_to_fading_scatterers():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg)
    lam = C / cfg.center_freq_hz
    smooth = abs(_by_label(syn.echoes(_state(0.03)), "surface")[1][0])
    rough_e = syn.echoes(_state(0.03, rough=0.5e-3))
    rough = abs(_by_label(rough_e, "surface")[1][0])
    assert rough / smooth == pytest.approx(math.exp(-8 * (math.pi * 0.5e-3 / lam) ** 2), rel=1e-9)
    assert (rough_e.label == "surface_diffuse").sum() == syn.diffuse_points


def test_level_rate_moves_the_surface_path():
    syn = AnalyticSynthesizer(default_config())
    e = syn.echoes(_state(0.03, velocity=0.02))
    assert e.velocity_m_per_s[e.label == "surface"][0] == pytest.approx(-0.02)


def _palm(angle_deg: float, z: float = 0.155) -> Box:
    a = math.radians(angle_deg)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1.0, 0], [-math.sin(a), 0, math.cos(a)]])  # about y
    return Box("palm", Pose(np.array([0.0, 0.0, z]), rot), np.array([0.03, 0.03, 0.006]), "aluminium")


def _kirchhoff_plate(r0, box: Box, k, n=240):
    """Brute-force PO over the box's -z face (the one facing the radar above): exact distances."""
    rot = box.pose.rotation
    e = box.half_extents_m
    normal = rot[:, 2]
    centre = box.pose.position_m + e[2] * normal
    u = (np.arange(n) + 0.5) / n * 2 - 1
    uu, vv = np.meshgrid(u * e[0], u * e[1], indexing="ij")
    pts = centre + uu[..., None] * rot[:, 0] + vv[..., None] * rot[:, 1]
    v = pts - r0
    dist = np.linalg.norm(v, axis=-1)
    cos = np.abs(v @ normal) / dist
    da = (2 * e[0] / n) * (2 * e[1] / n)
    field = (1j * k / (2 * math.pi)) * np.sum(np.exp(-2j * k * dist) * cos / dist**2 * da)
    return field * (2 * math.pi / k) / (4 * math.pi)


def test_gripper_facet_flashes_with_orientation_and_can_exceed_the_surface():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg, double_bounce=False)
    k = 2 * math.pi * cfg.center_freq_hz / C
    surf = abs(_by_label(syn.echoes(_state(0.03)), "surface")[1][0])
    n_al = np.sqrt(1 - 1j * 3.77e7 / (8.8541878128e-12 * 2 * math.pi * cfg.center_freq_hz))
    n_al = n_al.conjugate() if n_al.imag > 0 else n_al
    g_al = (1 - n_al) / (1 + n_al)  # aluminium, 3.77e7 S/m: -0.9996
    amps = {}
    for angle in (0.0, 10.0, 25.0):
        st = _state(0.03, gripper=[_palm(angle)])
        e = syn.echoes(st)
        sel = e.label == "gripper"
        model = np.sum(e.amplitude[sel] * np.exp(-1j * k * C * e.delay_s[sel]))
        ref = g_al * _kirchhoff_plate(st.radar.position_m, _palm(angle), k)
        amps[angle] = abs(ref)
        # Fresnel approximation: within 10 % near specular; within 3 dB 20 dB down the flash at 25 deg
        assert abs(model - ref) < 0.1 * abs(ref) + 0.03 * amps[0.0], (angle, abs(model), abs(ref))
        assert abs(20 * np.log10(abs(model) / abs(ref))) < 3.0
        if angle == 0.0:
            d = e.delay_s[sel]
            assert np.min(d) * C / 2 == pytest.approx(0.305 - (0.155 + 0.006), abs=1e-9)
    assert amps[0.0] > 2.0 * surf  # the paper's observation: the gripper can outshine the surface
    assert amps[25.0] < 0.2 * amps[0.0]  # a specular flash: gone once the specular point leaves the face


def test_frame_with_cached_static_terms_equals_adc_of_all_echoes():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg, noise_figure_db=-200.0)
    st = _state(0.03, rough=0.3e-3, gripper=[_palm(5.0)])
    a = syn.frame(st, np.random.default_rng(1))
    b = syn.frame(st, np.random.default_rng(1))  # second call uses the cache
    ref = AdcSynthesis(cfg)(syn.echoes(st, np.random.default_rng(1)), None)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - ref)) <= 1.0  # at most one count of rounding from the summation order
    assert a.dtype == np.complex64 and a.shape == cfg.frame_shape


def _kirchhoff_cylinder(r0, c_mid, axis, r, length, gamma, k, n_phi=1440, n_z=1000):
    """Brute-force PO over the lit part of a cylinder's side wall: exact distances and obliquity."""
    axis = axis / np.linalg.norm(axis)
    e1 = np.cross(axis, [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2 * math.pi
    z = ((np.arange(n_z) + 0.5) / n_z - 0.5) * length
    pp, zz = np.meshgrid(phi, z, indexing="ij")
    nrm = np.cos(pp)[..., None] * e1 + np.sin(pp)[..., None] * e2
    pts = c_mid + zz[..., None] * axis + r * nrm
    v = pts - r0
    d = np.linalg.norm(v, axis=-1)
    cos = -(v * nrm).sum(-1) / d
    da = r * (2 * math.pi / n_phi) * (length / n_z)
    field = (1j * k * gamma / (2 * math.pi)) * np.sum(np.where(cos > 0, np.exp(-2j * k * d) * cos / d**2, 0.0)) * da
    return field * (2 * math.pi / k) / (4 * math.pi)


@pytest.mark.parametrize("tilt_deg", [90.0, 75.0, 55.0])
def test_source_wall_matches_a_numerical_kirchhoff_integral(tilt_deg):
    from sim.echo.analytic import _Paths

    cfg = default_config()
    syn = AnalyticSynthesizer(cfg)
    k = 2 * math.pi * cfg.center_freq_hz / C
    r0 = np.array([0.0, 0.0, 0.305])
    t = math.radians(tilt_deg)
    axis = np.array([math.sin(t), 0.0, math.cos(t)])
    c_mid = np.array([0.01, 0.0, 0.15])
    paths = _Paths()
    syn._cylinder(paths, r0, c_mid, axis, 0.042, 0.12, 0.3 + 0j)
    model = np.sum(paths.amp[: paths.n] * np.exp(-1j * k * paths.length_m[: paths.n]))
    ref = _kirchhoff_cylinder(r0, c_mid, axis, 0.042, 0.12, 0.3, k)
    broadside = abs(_kirchhoff_cylinder(r0, c_mid, np.array([1.0, 0, 0]), 0.042, 0.12, 0.3, k))
    assert abs(model - ref) < 0.1 * abs(ref) + 0.03 * broadside, (abs(model), abs(ref))


@pytest.mark.parametrize("offset_m", [0.0, 0.002, 0.005, 0.02])
def test_rim_matches_a_numerical_po_integral_over_the_torus(offset_m):
    from sim.echo.analytic import _Paths

    cfg = default_config()
    k = 2 * math.pi * cfg.center_freq_hz / C
    syn = AnalyticSynthesizer(cfg, rim_irregularity_m=0.0, table=False)
    st = _state(0.0, radar_xy=(offset_m, 0.0))
    paths = _Paths()
    syn._static(paths, st)
    model = np.sum(paths.amp[: paths.n] * np.exp(-1j * k * paths.length_m[: paths.n]))
    # torus: major radius 4 cm + half the 3 mm wall, minor radius 1.5 mm, top at the rim height 0.105 m
    a_r, rho = 0.0415, 0.0015
    nu, nv = 4000, 120
    u = (np.arange(nu) + 0.5) / nu * 2 * math.pi
    v = (np.arange(nv) + 0.5) / nv * math.pi
    uu, vv = np.meshgrid(u, v, indexing="ij")
    nrm = np.stack([np.cos(vv) * np.cos(uu), np.cos(vv) * np.sin(uu), np.sin(vv)], -1)
    ring = a_r + rho * np.cos(vv)
    pts = np.stack([ring * np.cos(uu), ring * np.sin(uu), 0.105 - rho + rho * np.sin(vv)], -1)
    da = ring * rho * (2 * math.pi / nu) * (math.pi / nv)
    w = pts - st.radar.position_m
    d = np.linalg.norm(w, axis=-1)
    cos = -(w * nrm).sum(-1) / d
    n = np.sqrt(6.31 - 0.26j)  # glass, ITU-R P.2040 at 62 GHz
    n = n.conjugate() if n.imag > 0 else n
    gamma = (1 - n) / (1 + n)
    field = (1j * k * gamma / (2 * math.pi)) * np.sum(np.where(cos > 0, np.exp(-2j * k * d) * cos / d**2 * da, 0))
    ref = field * (2 * math.pi / k) / (4 * math.pi)
    assert abs(20 * np.log10(abs(model) / abs(ref))) < (1.5 if offset_m < 0.004 else 3.5), (abs(model), abs(ref))


def test_double_bounce_via_the_surface_follows_the_image_geometry():
    cfg = default_config()
    syn = AnalyticSynthesizer(cfg)
    # a vertical metal plate (a finger) above the opening, its face towards the axis: with the liquid
    # surface it forms a dihedral, radar -> plate -> surface -> radar and the reverse
    rot = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])  # body z = world -x
    finger = Box("finger", Pose(np.array([0.03, 0.0, 0.15]), rot), np.array([0.02, 0.01, 0.002]), "aluminium")
    level = 0.03
    e = syn.echoes(_state(level, gripper=[finger]))
    d, a = _by_label(e, "double")
    assert len(d) == 2 and d[0] == d[1]
    face = np.array([0.03 - 0.002, 0.0, 0.15])
    radar = np.array([0.0, 0.0, 0.305])
    image = radar.copy()
    image[2] = 2 * (0.005 + level) - radar[2]  # the radar mirrored in the surface plane
    assert d[0] * C == pytest.approx(np.linalg.norm(face - radar) + np.linalg.norm(image - face), abs=1e-9)
    assert np.all(np.abs(a) < (C / cfg.center_freq_hz) / (4 * math.pi * d[0] * C))  # below the mirror limit
    # moved outside the opening, the bounce point misses the liquid: no double bounce
    far = Box("finger", Pose(np.array([0.12, 0.0, 0.15]), rot), np.array([0.02, 0.01, 0.002]), "aluminium")
    assert "double" not in set(syn.echoes(_state(level, gripper=[far])).label)
