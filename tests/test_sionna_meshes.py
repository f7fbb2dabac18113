"""sim.meshes: SceneState -> triangle meshes with a fixed layout (no Sionna needed)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from sim.meshes import (
    PARK_OFFSET_M,
    MeshLayout,
    container_local_mesh,
    liquid_local_mesh,
    scene_parts,
    source_liquid_local_mesh,
    write_ply,
)
from sim.state import Box, Container, Liquid, Pose, SceneState, Stream, Truth

R_DOWN = np.diag([1.0, -1.0, -1.0])  # radar x = world x, boresight = world -z


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def make_state(
    level_m: float = 0.05, source: bool = True, n_boxes: int = 2, normal: np.ndarray | None = None
) -> SceneState:
    target = Container("target", Pose(np.array([0.01, -0.02, 0.003]), rot_y(0.05)), 0.04, 0.1, 0.002, "glass")
    src = Container("source", Pose(np.array([0.09, 0.0, 0.16]), rot_y(-1.0)), 0.035, 0.1, 0.0005, "pet")
    boxes = tuple(
        Box(f"b{k}", Pose(np.array([0.15, 0.03 * k, 0.22]), rot_y(-1.0)), np.array([0.03, 0.01, 0.02]), "aluminium")
        for k in range(n_boxes)
    )
    liquid = Liquid(level_m, "water", np.array([0.0, 0.0, 1.0]) if normal is None else normal)
    return SceneState(
        3, 0.06, Pose(np.array([0.0, 0.0, 0.35]), R_DOWN), target, liquid, 0.0, src if source else None, 100.0,
        boxes, Stream.empty(), Truth(level_m * 100, 0.0, True),
    )  # fmt: skip


def test_liquid_disc_lies_on_the_tilted_plane_and_the_inner_wall() -> None:
    state = make_state()
    normal = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    liquid = Liquid(0.04, "water", normal)
    v, f = liquid_local_mesh(state.target, liquid, 32)
    world = state.target.pose.to_world(v)
    centre_world = state.target.pose.to_world(np.array([0.0, 0.0, 0.04]))
    # every vertex on the plane through the axis point at level_m with the world normal
    np.testing.assert_allclose((world - centre_world) @ normal, 0.0, atol=1e-12)
    # rim vertices on the inner wall (radius in the container frame), centre on the axis
    np.testing.assert_allclose(np.hypot(v[1:, 0], v[1:, 1]), state.target.inner_radius_m, rtol=1e-12)
    np.testing.assert_allclose(v[0], [0.0, 0.0, 0.04], atol=1e-15)
    assert f.shape == (32, 3) and f.max() == 32


def test_container_mesh_spans_bottom_to_rim_at_mid_wall() -> None:
    c = make_state().target
    v, f = container_local_mesh(c, 24)
    r = np.hypot(v[:, 0], v[:, 1])
    np.testing.assert_allclose(r[1:], c.inner_radius_m + c.wall_thickness_m / 2, rtol=1e-12)
    assert v[:, 2].min() == pytest.approx(-c.wall_thickness_m / 2)
    assert v[:, 2].max() == pytest.approx(c.inner_height_m)
    assert v.shape == (1 + 2 * 24, 3)
    assert f.shape == (24 + 2 * 24, 3)


def test_layout_keeps_parts_and_vertex_counts_and_parks_missing_ones() -> None:
    layout = MeshLayout(segments=16, num_gripper_slots=3)
    full = scene_parts(make_state(), layout)
    sparse = scene_parts(make_state(level_m=0.0, source=False, n_boxes=1), layout)
    assert [p.name for p in full] == [p.name for p in sparse]
    names = ["table", "target", "liquid", "source", "source_liquid", "gripper0", "gripper1", "gripper2"]
    assert [p.name for p in full] == names
    for a, b in zip(full, sparse, strict=True):
        assert a.vertices_m.shape == b.vertices_m.shape and np.array_equal(a.faces, b.faces)
    by_name = {p.name: p for p in sparse}
    for name in ("liquid", "source", "source_liquid", "gripper1", "gripper2"):
        assert by_name[name].vertices_m[:, 2].max() < PARK_OFFSET_M[2] / 2, name
    assert all(by_name[n].parked for n in ("liquid", "source", "source_liquid", "gripper1", "gripper2"))
    assert not any(p.parked for p in full[:7]) and not by_name["gripper0"].parked
    # the present parts stay in the room (within 1 m of the origin)
    for name in ("table", "target", "gripper0"):
        assert np.abs(by_name[name].vertices_m).max() < 1.0, name


def test_too_many_boxes_for_the_layout_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="3 gripper boxes but the mesh layout has 2 slots"):
        scene_parts(make_state(n_boxes=3), MeshLayout(num_gripper_slots=2))
    assert MeshLayout.for_state(make_state(n_boxes=5)).num_gripper_slots == 5


def test_ply_round_trip_through_trimesh(tmp_path) -> None:
    import trimesh

    part = scene_parts(make_state(), MeshLayout(segments=12))[4]
    path = write_ply(part, tmp_path / "source.ply")
    mesh = trimesh.load(path, process=False)
    np.testing.assert_allclose(mesh.vertices, part.vertices_m, atol=1e-12)
    np.testing.assert_array_equal(mesh.faces, part.faces)


def test_importing_the_sionna_module_loads_no_simulator() -> None:
    code = (
        "import sys, sim.echo, sim.echo.base, sim.echo.sionna_rt, sim.meshes;"
        "bad = [m for m in ('sionna', 'sionna.rt', 'mitsuba', 'drjit', 'trimesh') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.mark.parametrize("seed", range(5))
def test_euler_angles_rebuild_the_rotation(seed: int) -> None:
    """Sionna's orientation (alpha, beta, gamma) means Rz(alpha) Ry(beta) Rx(gamma) (rotation_matrix in
    sionna.rt.utils); composing the three elementary rotations must give the device rotation back."""
    from sim.echo.sionna_rt import device_rotation, euler_zyx

    rng = np.random.default_rng(seed)
    q = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    q *= np.sign(np.linalg.det(q))
    for r in (q, device_rotation(R_DOWN), device_rotation(rot_y(0.3) @ R_DOWN)):
        a, b, g = euler_zyx(r)
        np.testing.assert_allclose(_rz(a) @ rot_y(b) @ _rx(g), r, atol=1e-12)
    # the device looks along the radar boresight with its array axis (y) along the radar x axis
    d = device_rotation(R_DOWN)
    np.testing.assert_allclose(d[:, 0], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(d[:, 1], [1.0, 0.0, 0.0])


def test_radio_material_parameters_of_water_match_physics_md() -> None:
    """physics.md: water at ~62 GHz in Sionna is relative_permittivity 10.6, conductivity ~66 S/m."""
    from sim.echo.sionna_rt import radio_material_parameters

    eps_r, sigma = radio_material_parameters("water", 61.8e9)
    assert eps_r == pytest.approx(10.6, abs=0.15)
    assert sigma == pytest.approx(66.0, rel=0.03)
    eps_r, sigma = radio_material_parameters("aluminium", 61.8e9)
    assert eps_r == 1.0 and sigma == pytest.approx(3.77e7, rel=1e-9)


@pytest.mark.parametrize(("tilt_deg", "volume_ml"), [(0.0, 300.0), (35.0, 300.0), (60.0, 150.0), (75.0, 40.0)])
def test_source_liquid_surface_is_horizontal_and_holds_the_volume(tilt_deg: float, volume_ml: float) -> None:
    """The free surface in a tilted cup: world-horizontal, inside the cup, and the volume below it (counted
    on a grid in the cup frame, independent of the closed form used to place it) equals the volume."""
    rot = rot_y(np.radians(tilt_deg)) @ rot_x_small()
    cup = Container("cup", Pose(np.array([-0.1, 0.02, 0.12]), rot), 0.04, 0.12, 0.002, "pp")
    v, f = source_liquid_local_mesh(cup, volume_ml * 1e-6, 32)
    assert v.shape == (33, 3) and f.shape == (32, 3)
    world = cup.pose.to_world(v)
    z_surface = world[:, 2].mean()
    np.testing.assert_allclose(world[:, 2], z_surface, atol=1e-9)  # horizontal
    assert np.all(np.hypot(v[:, 0], v[:, 1]) <= 0.04 + 1e-9)
    assert np.all((v[:, 2] >= -1e-9) & (v[:, 2] <= 0.12 + 1e-9))
    n = 160
    g = (np.arange(n) + 0.5) / n
    x, y, z = np.meshgrid(0.08 * g - 0.04, 0.08 * g - 0.04, 0.12 * g, indexing="ij")
    inside = x**2 + y**2 <= 0.04**2
    pts = np.stack([x[inside], y[inside], z[inside]], axis=1)
    below = cup.pose.to_world(pts)[:, 2] < z_surface
    volume_m3 = below.sum() * (0.08 / n) * (0.08 / n) * (0.12 / n)
    assert volume_m3 == pytest.approx(volume_ml * 1e-6, rel=0.01)


def rot_x_small() -> np.ndarray:
    c, s = np.cos(0.1), np.sin(0.1)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_no_source_liquid_surface_when_empty_or_upside_down() -> None:
    cup = Container("cup", Pose(np.zeros(3), rot_y(np.radians(120))), 0.04, 0.12, 0.002, "pp")
    assert source_liquid_local_mesh(cup, 1e-4, 16) is None
    assert source_liquid_local_mesh(make_state().source, 0.0, 16) is None


def test_ray_crossings_of_a_box_and_a_fan_disc() -> None:
    """A ray through a closed box crosses two faces (normal incidence: cos 1); a tilted ray gives the
    cosine of its angle to the faces; the centre vertex shared by a disc's fan triangles counts once; a ray
    that stops short or misses crosses nothing."""
    from sim.meshes import MeshPart, box_local_mesh, ray_crossings

    box = Box("b", Pose(np.array([0.0, 0.0, 0.1]), np.eye(3)), np.array([0.02, 0.02, 0.005]), "aluminium")
    v, f = box_local_mesh(box)
    part = MeshPart("b", "gripper", box.pose.to_world(v), f, "aluminium", 0.005)
    down = np.array([[0.0, 0.0, -1.0]])
    tilt = np.array([[np.sin(0.3), 0.0, -np.cos(0.3)]])
    origins = np.array([[0.003, 0.004, 0.3], [-0.195 * np.tan(0.3), 0.0, 0.3], [0.003, 0.004, 0.3], [0.5, 0.0, 0.3]])
    dirs = np.vstack([down, tilt, down, down])
    rays, cos = ray_crossings(origins, dirs, np.array([1.0, 1.0, 0.19, 1.0]), part)
    assert list(rays) == [0, 0, 1, 1]
    np.testing.assert_allclose(cos, [1.0, 1.0, np.cos(0.3), np.cos(0.3)], atol=1e-12)
    target = make_state().target
    dv, df = liquid_local_mesh(target, Liquid(0.05, "water"), 16)
    disc = MeshPart("liquid", "liquid", target.pose.to_world(dv), df, "water", 0.02)
    centre = disc.vertices_m[0]  # the vertex all 16 fan triangles share; the surface is world-horizontal
    rays, cos = ray_crossings(centre[None, :] + [0.0, 0.0, 0.2], down, np.array([1.0]), disc)
    assert list(rays) == [0] and cos[0] == pytest.approx(1.0)
