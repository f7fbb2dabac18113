"""SionnaSynthesizer: ray-traced paths checked against the image method, array phases, Doppler, layout.

Runs Sionna RT on the CPU (Dr.Jit LLVM); skipped with the import error when Sionna RT cannot be loaded.
One synthesizer is shared per option set so the JIT compilation (~1-2 s) is paid once.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from radareye.config import default_config
from radareye.constants import C_M_PER_S
from sim import materials
from sim.state import Box, Container, Liquid, Pose, SceneState, Stream, Truth

pytestmark = pytest.mark.slow

R_DOWN = np.diag([1.0, -1.0, -1.0])  # radar x = world x, boresight = world -z


def _sionna_or_skip():
    try:
        from sim.echo.sionna_rt import import_sionna

        return import_sionna()
    except Exception as exc:  # ImportError, or the LLVM backend failing to load
        pytest.skip(f"sionna-rt cannot be imported on this machine: {type(exc).__name__}: {exc}")


def basis_with_z(n: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector ``n``."""
    z = n / np.linalg.norm(n)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)


def make_state(
    frame: int = 0,
    radar_z_m: float = 0.5,
    target_x_m: float = 0.3,
    table_z_m: float = 0.0,
    boxes: tuple[Box, ...] = (),
    source: Container | None = None,
    level_m: float = 0.05,
) -> SceneState:
    target = Container(
        "target", Pose(np.array([target_x_m, 0.0, table_z_m + 0.002]), np.eye(3)), 0.04, 0.1, 0.002, "glass"
    )
    return SceneState(
        frame, 0.02 * frame, Pose(np.array([0.0, 0.0, radar_z_m]), R_DOWN), target, Liquid(level_m, "water"),
        table_z_m, source, 0.0, boxes, Stream.empty(), Truth(100 * level_m, 0.0, False),
    )  # fmt: skip


@pytest.fixture(scope="module")
def cfg():
    return default_config()


@pytest.fixture(scope="module")
def traced_metal_table(cfg):
    """Ray-traced paths only, the table made of aluminium (a large flat reflector under the radar)."""
    _sionna_or_skip()
    from sim.echo.sionna_rt import SionnaSynthesizer

    return SionnaSynthesizer(cfg, analytic=False, table_material="aluminium")


def image_method_amplitude(cfg, material: str, range_m: float) -> complex:
    """A flat reflector at normal incidence seen by isotropic antennas: Gamma lambda / (4 pi 2R)."""
    return materials.normal_reflection(material, cfg.center_freq_hz) * cfg.wavelength_m / (4 * np.pi * 2 * range_m)


def shortest(echoes, label: str) -> int:
    """Index of the shortest ray-traced path labelled ``rt:<label>``."""
    idx = [i for i, lbl in enumerate(echoes.label) if lbl == "rt:" + label]
    assert idx, f"no {label!r} path among {sorted(set(echoes.label))}"
    return idx[int(np.argmin(echoes.delay_s[idx]))]


@pytest.mark.parametrize("height_m", [0.3, 0.5, 0.8])
def test_flat_plate_under_the_radar_matches_the_image_method(cfg, traced_metal_table, height_m) -> None:
    e = traced_metal_table.traced_echoes(make_state(radar_z_m=height_m))
    k = shortest(e, "table")  # the specular path is the shortest path to a plane
    range_m = e.delay_s[k] * C_M_PER_S / 2
    assert abs(range_m - height_m) < 0.5e-3 and abs(range_m - height_m) < 1e-6  # float32 geometry: ~1e-7 m
    expected = image_method_amplitude(cfg, "aluminium", height_m)
    assert abs(e.amplitude[k]) == pytest.approx(abs(expected), rel=1e-4)  # measured: 4e-8 relative
    assert np.angle(e.amplitude[k] / expected) == pytest.approx(0.0, abs=1e-3)
    np.testing.assert_allclose(e.direction[k], [0.0, 0.0, 1.0], atol=1e-5)
    assert e.velocity_m_per_s[k] == 0.0


def test_wood_table_reflection_follows_its_fresnel_coefficient(cfg) -> None:
    """The ITU wood slab (2 cm): Sionna's slab model vs sim.materials' slab formula (Fabry-Perot)."""
    _sionna_or_skip()
    from sim.echo.sionna_rt import SionnaSynthesizer
    from sim.meshes import TABLE_THICKNESS_M

    synth = SionnaSynthesizer(cfg, analytic=False, table_material="wood", diffraction=False, edge_diffraction=False)
    e = synth.traced_echoes(make_state(radar_z_m=0.5))
    k = shortest(e, "table")
    refl, _ = materials.slab_reflection_transmission("wood", TABLE_THICKNESS_M, cfg.center_freq_hz)
    expected = refl * cfg.wavelength_m / (4 * np.pi * 2 * 0.5)
    assert e.amplitude[k] == pytest.approx(expected, rel=1e-4)  # measured: 1e-6 relative (complex)


def tilted_radar() -> np.ndarray:
    """R_DOWN turned 20 deg about world y and 10 deg about world x (no gimbal lock in Sionna's angles)."""
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
    rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return rx @ ry @ R_DOWN


@pytest.mark.parametrize("radar_rotation", [R_DOWN, tilted_radar()], ids=["down", "tilted"])
def test_tilted_plate_off_axis_direction_range_and_array_phase(cfg, traced_metal_table, radar_rotation) -> None:
    radar = np.array([0.0, 0.0, 0.5])
    centre = np.array([0.12, 0.03, 0.2])
    n = (radar - centre) / np.linalg.norm(radar - centre)  # the plate faces the radar
    half = np.array([0.06, 0.06, 0.005])
    plate = Box("plate", Pose(centre, basis_with_z(n)), half, "aluminium")
    state = make_state(boxes=(plate,))
    state = dataclasses.replace(state, radar=Pose(state.radar.position_m, radar_rotation))
    e = traced_metal_table.traced_echoes(state)
    k = shortest(e, "gripper")
    expected_range_m = np.linalg.norm(radar - centre) - half[2]
    assert e.delay_s[k] * C_M_PER_S / 2 == pytest.approx(expected_range_m, abs=1e-6)
    amp = image_method_amplitude(cfg, "aluminium", expected_range_m)
    assert abs(e.amplitude[k]) == pytest.approx(abs(amp), rel=1e-3)
    u_world = -n
    np.testing.assert_allclose(e.direction[k], u_world @ radar_rotation, atol=1e-5)  # into the radar frame
    # Sionna's synthetic array: a_m / a_0 = exp(+j 2 pi m d u_x / lambda) with d = lambda / 2
    a = traced_metal_table.last_paths.a
    a = (np.asarray(a[0].numpy()) + 1j * np.asarray(a[1].numpy()))[0, :, 0, 0, :]
    col = int(np.argmin(np.abs(traced_metal_table.last_paths.tau.numpy().reshape(-1) - e.delay_s[k])))
    ratio = a[:, col] / a[0, col]
    ux = e.direction[k, 0]
    assert abs(ux) > 0.3
    np.testing.assert_allclose(ratio, np.exp(1j * np.pi * np.arange(4) * ux), atol=1e-4)


def test_moving_plate_gives_the_path_length_rate(cfg, traced_metal_table) -> None:
    """Table lowered 1 mm per 20 ms frame: the path lengthens at +0.05 m/s (one way)."""
    traced_metal_table.traced_echoes(make_state(frame=10, table_z_m=0.0))
    e = traced_metal_table.traced_echoes(make_state(frame=11, table_z_m=-0.001))
    k = shortest(e, "table")
    assert e.delay_s[k] * C_M_PER_S / 2 == pytest.approx(0.501, abs=1e-6)
    assert e.velocity_m_per_s[k] == pytest.approx(0.05, rel=1e-3)
    # a jump in frame index is not motion
    e = traced_metal_table.traced_echoes(make_state(frame=20, table_z_m=0.0))
    assert e.velocity_m_per_s[shortest(e, "table")] == 0.0


def test_parked_parts_give_no_paths_and_the_scene_is_not_rebuilt(cfg, traced_metal_table) -> None:
    synth = traced_metal_table
    scene = synth._scene
    n_objects = len(scene.objects)
    radar = np.array([0.0, 0.0, 0.5])
    centre = np.array([-0.1, 0.0, 0.25])
    plate = Box("plate", Pose(centre, basis_with_z(radar - centre)), np.array([0.05, 0.05, 0.005]), "aluminium")
    with_box = synth.traced_echoes(make_state(frame=30, boxes=(plate,)))
    without = synth.traced_echoes(make_state(frame=31))
    assert "rt:gripper" in set(with_box.label)
    assert not any("gripper" in str(lbl) or "source" in str(lbl) for lbl in without.label)
    assert synth._scene is scene and len(scene.objects) == n_objects


def test_container_paths_are_left_to_the_analytic_model(cfg, traced_metal_table) -> None:
    """Radar over the target: the GO surface echo exists (include_container) but is dropped by default; its
    range is the radar-to-surface distance and its amplitude the image method of water."""
    state = make_state(target_x_m=0.0, radar_z_m=0.35, level_m=0.05)
    surface_range_m = 0.35 - (0.002 + 0.05)
    full = traced_metal_table.traced_echoes(state, include_container=True)
    k = shortest(full, "liquid")
    # the foot point is the centre vertex of the fan-triangulated disc: one path, not one per triangle
    assert (
        sum(1 for lbl, u in zip(full.label, full.direction, strict=True) if lbl == "rt:liquid" and u[2] > 1 - 1e-9) == 1
    )
    assert full.delay_s[k] * C_M_PER_S / 2 == pytest.approx(surface_range_m, abs=1e-6)
    assert abs(full.amplitude[k]) == pytest.approx(abs(image_method_amplitude(cfg, "water", surface_range_m)), rel=0.01)
    kept = traced_metal_table.traced_echoes(state)
    assert all(str(lbl).startswith("rt:") for lbl in kept.label)
    assert not any(set(str(lbl)[3:].split("+")) & {"target", "liquid"} for lbl in kept.label), set(kept.label)


def test_static_surface_echo_agrees_with_the_analytic_synthesizer(cfg) -> None:
    """The issue's cross-check. The analytic surface term (image method) and Sionna's geometric-optics
    surface path on a static, flat, smooth surface: range within 0.5 mm, amplitude within 1 % (measured:
    4e-8 m and 3e-8 relative; both use sim.materials' water). The full synthesizer uses the analytic term."""
    _sionna_or_skip()
    from sim.echo.analytic import AnalyticSynthesizer
    from sim.echo.sionna_rt import SionnaSynthesizer

    state = make_state(target_x_m=0.0, radar_z_m=0.35, level_m=0.05)
    analytic = AnalyticSynthesizer(cfg).echoes(state)
    (ka,) = np.flatnonzero(analytic.label == "surface")
    synth = SionnaSynthesizer(cfg, diffraction=False, edge_diffraction=False)
    traced = synth.traced_echoes(state, include_container=True)
    kt = shortest(traced, "liquid")
    range_a_m, range_t_m = (x * C_M_PER_S / 2 for x in (analytic.delay_s[ka], traced.delay_s[kt]))
    assert abs(range_a_m - range_t_m) < 0.5e-3
    assert abs(range_t_m - (0.35 - 0.052)) < 1e-6
    assert traced.amplitude[kt] == pytest.approx(analytic.amplitude[ka], rel=0.01)
    full = synth.echoes(state)
    (kf,) = np.flatnonzero(full.label == "surface")
    assert full.delay_s[kf] == analytic.delay_s[ka] and full.amplitude[kf] == analytic.amplitude[ka]
    assert not any("liquid" in str(lbl) for lbl in full.label)  # the GO surface path is not counted twice


def test_short_pouring_scene_on_the_cpu(cfg, pour_states) -> None:
    """A few frames of the MuJoCo pouring scene through the registry: ADC cubes, clutter from the ray
    tracer, the container terms from the analytic model, no container-only traced path."""
    _sionna_or_skip()
    from sim.echo.analytic import AnalyticSynthesizer
    from sim.echo.base import load_synthesizer

    pick = [pour_states[k] for k in (100, 101, 102, 250)]
    synth = load_synthesizer("sionna")(cfg)
    replaced = {"gripper", "source_wall", "source_bottom", "double"}
    labels: set[str] = set()
    for state in pick:
        x = synth.frame(state, np.random.default_rng(state.frame))
        assert x.shape == cfg.frame_shape and x.dtype == np.complex64 and np.isfinite(x).all()
        e = synth.last_echoes
        assert np.isfinite(e.delay_s).all() and np.isfinite(e.amplitude).all()
        np.testing.assert_allclose(np.linalg.norm(e.direction, axis=1), 1.0, atol=1e-5)
        labels |= set(map(str, e.label))
        analytic = AnalyticSynthesizer(cfg).echoes(state, np.random.default_rng(0))
        expected = {str(lbl) for lbl in analytic.label} - replaced
        assert expected <= set(map(str, e.label))
    traced = [lbl[3:].split("+") for lbl in labels if lbl.startswith("rt:")]
    assert any("source" in roles or "gripper" in roles for roles in traced), labels
    assert any("source_liquid" in roles for roles in traced), labels  # the water left in the tilted cup
    assert not labels & replaced
    # a traced path that touches the container or liquid must turn on the clutter too
    for roles in traced:
        assert not (set(roles) & {"target", "liquid"}) or set(roles) & {"source", "source_liquid", "gripper"}, roles
    assert len(synth.solve_times_s) == len(pick)


def test_source_appearing_later_gets_its_own_material(cfg, traced_metal_table) -> None:
    """A source container parked (default glass) in the first frames, then an upright PP cup under the
    radar: its bottom sheet is a 2 mm PP slab seen through the opening (slab reflection, image method)."""
    synth = traced_metal_table
    synth.traced_echoes(make_state(frame=40))
    cup = Container("cup", Pose(np.array([0.0, 0.0, 0.1]), np.eye(3)), 0.035, 0.08, 0.002, "pp")
    e = synth.traced_echoes(make_state(frame=41, source=cup))
    onaxis = [i for i, lbl in enumerate(e.label) if lbl == "rt:source" and e.direction[i, 2] > 1 - 1e-9]
    assert len(onaxis) == 1, list(zip(e.label, e.delay_s * C_M_PER_S / 2, strict=True))  # the rim diffracts off axis
    k = onaxis[0]
    range_m = 0.5 - (0.1 - 0.001)  # the bottom sheet sits at mid-thickness
    assert e.delay_s[k] * C_M_PER_S / 2 == pytest.approx(range_m, abs=1e-6)
    refl, _ = materials.slab_reflection_transmission("pp", 0.002, cfg.center_freq_hz)
    assert e.amplitude[k] == pytest.approx(refl * cfg.wavelength_m / (4 * np.pi * 2 * range_m), rel=1e-3)
    assert synth._objects["source"].radio_material.name == "rm-pp-2.000mm"


@pytest.fixture(scope="module")
def pour_states():
    pytest.importorskip("mujoco", reason="the pouring scene needs MuJoCo")
    from sim.scene import PourScene

    return list(PourScene("pour-basic-v1", seed=0).states(n_frames=260))


def _pairs(e):
    """(i, j) index pairs of multi-bounce paths that are each other's reverse (same delay within 30 um)."""
    roles = [str(lbl)[3:].split("+") for lbl in e.label]
    out = []
    for i in range(len(e)):
        for j in range(i + 1, len(e)):
            if len(roles[i]) > 1 and roles[i] == roles[j][::-1] and roles[i] != roles[j]:
                if abs(e.delay_s[i] - e.delay_s[j]) < 1e-13:
                    out.append((i, j))
    return out


def test_multi_bounce_paths_come_in_reciprocal_pairs(cfg, pour_states) -> None:
    """Reciprocity (co-located TX/RX, identical elements): the path A -> B and its reverse B -> A have the
    same delay and coefficient, with departure and arrival swapped. Where Sionna finds both, their
    coefficients mostly agree (over 34 pouring frames: median 0.74 dB, but 4 of 105 pairs 3.5-27 dB apart,
    all involving diffraction on the gripper/source); the synthesizer adds the twin the ray launch missed."""
    _sionna_or_skip()
    from sim.echo.sionna_rt import SionnaSynthesizer

    synth = SionnaSynthesizer(cfg, analytic=False, complete_reciprocal=False, antenna=None)  # bare coefficients
    mismatch_db = []
    for state in pour_states[120:141:10] + pour_states[240:251:10]:
        raw = synth.traced_echoes(state)
        for i, j in _pairs(raw):
            mismatch_db.append(abs(20 * np.log10(abs(raw.amplitude[i]) / abs(raw.amplitude[j]))))
        synth.complete_reciprocal = True
        done = synth.traced_echoes(state)
        synth.complete_reciprocal = False
        multi = [
            k
            for k, lbl in enumerate(done.label)
            if "+" in str(lbl) and str(lbl)[3:].split("+") != str(lbl)[3:].split("+")[::-1]
        ]
        paired = {k for pair in _pairs(done) for k in pair}
        assert set(multi) <= paired, [done.label[k] for k in set(multi) - paired]
    assert len(mismatch_db) >= 3 and np.median(mismatch_db) < 1.5, mismatch_db


def test_a_specular_point_on_shared_triangles_is_one_path(cfg, traced_metal_table, pour_states) -> None:
    """Frame 230 of pour-basic-v1: the surface's specular point falls on the centre vertex of the liquid's
    fan triangles and Sionna returns the path twice (directions 1e-4 apart); the synthesizer keeps one."""
    e = traced_metal_table.traced_echoes(pour_states[230], include_container=True)
    k = shortest(e, "liquid")
    raw_tau = traced_metal_table.last_paths.tau.numpy().reshape(-1)
    assert np.sum(np.abs(raw_tau - e.delay_s[k]) < 1e-14) >= 1
    same = [i for i, lbl in enumerate(e.label) if lbl == "rt:liquid" and abs(e.delay_s[i] - e.delay_s[k]) < 1e-14]
    assert same == [k]


def test_clutter_in_the_line_of_sight_shadows_the_analytic_surface(cfg) -> None:
    """A PP cup's 2 mm bottom between the radar and the target's surface: the analytic surface echo is
    multiplied by the slab's two-way transmission T^2 (sim.materials); an aluminium box there blocks it."""
    _sionna_or_skip()
    from sim.echo.analytic import AnalyticSynthesizer
    from sim.echo.sionna_rt import SionnaSynthesizer

    synth = SionnaSynthesizer(cfg, diffraction=False, edge_diffraction=False)
    clear = make_state(target_x_m=0.0, radar_z_m=0.35, level_m=0.05)
    cup = Container("cup", Pose(np.array([0.004, 0.003, 0.2]), np.eye(3)), 0.035, 0.05, 0.002, "pp")
    shaded = dataclasses.replace(clear, source=cup)
    box = Box("palm", Pose(np.array([0.0, 0.01, 0.22]), np.eye(3)), np.array([0.03, 0.03, 0.005]), "aluminium")
    blocked = dataclasses.replace(clear, gripper=(box,))
    reference = AnalyticSynthesizer(cfg).echoes(clear)
    (ka,) = np.flatnonzero(reference.label == "surface")
    _, trans = materials.slab_reflection_transmission("pp", 0.002, cfg.center_freq_hz)
    for state, factor in ((clear, 1.0), (shaded, trans**2), (blocked, 0.0)):
        e = synth.echoes(state)
        (k,) = np.flatnonzero(e.label == "surface")
        assert e.amplitude[k] == pytest.approx(
            reference.amplitude[ka] * factor, rel=1e-3, abs=1e-6 * abs(reference.amplitude[ka])
        )
    assert 0.6 < abs(trans) ** 2 < 0.95  # the PP bottom costs 0.4-4.4 dB two-way


def test_adc_frame_is_the_analytic_frame_plus_the_traced_clutter(cfg) -> None:
    """Static scene without source or gripper: the noise-free, unquantized ADC cube of the sionna
    synthesizer is the analytic synthesizer's cube plus the cube of the ray-traced paths alone (the ADC is
    linear): nothing lost, nothing counted twice."""
    _sionna_or_skip()
    from sim.echo.adc import AdcSynthesis
    from sim.echo.analytic import AnalyticSynthesizer
    from sim.echo.sionna_rt import SionnaSynthesizer

    state = make_state(target_x_m=0.0, radar_z_m=0.35, level_m=0.03)
    synth = SionnaSynthesizer(cfg, quantize=False)
    analytic = AnalyticSynthesizer(cfg, quantize=False)
    x_sionna = synth.adc(synth.echoes(state), None)
    x_analytic = analytic.adc(analytic.echoes(state), None)
    traced = synth.traced_echoes(state)
    assert len(traced) > 0  # the table's edges
    x_traced = AdcSynthesis(cfg, quantize=False, leakage=False)(traced, None)
    scale = np.abs(x_analytic).max()
    np.testing.assert_allclose(x_sionna, x_analytic + x_traced, atol=1e-5 * scale)
    assert np.abs(x_traced).max() < 0.05 * scale  # distant table edges: > 26 dB below the container terms
