"""The MuJoCo pouring scene: mass conservation through the frames, the lip over the rim, no interpenetration,
the controller tracking the plan, determinism, frame timing, static scenes and the radar pose."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from sim.scenario import load_scenario
from sim.scene import PourScene
from sim.state import SceneState

pytest.importorskip("mujoco")

POURS = ("pour-basic-v1", "pour-fast-v1", "pour-slow-v1", "pour-pet-wide-v1", "pour-oil-v1")
_CACHE: dict[tuple[str, int], tuple[PourScene, list[SceneState]]] = {}


def run(sid: str, seed: int = 0) -> tuple[PourScene, list[SceneState]]:
    if (sid, seed) not in _CACHE:
        scene = PourScene(load_scenario(sid), seed=seed)
        _CACHE[(sid, seed)] = (scene, list(scene.states()))
    return _CACHE[(sid, seed)]


def rim_points(c, n: int = 180) -> np.ndarray:
    """World points [n, 3] of a container's inner rim circle."""
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    local = np.column_stack(
        [c.inner_radius_m * np.cos(phi), c.inner_radius_m * np.sin(phi), np.full(n, c.inner_height_m)]
    )
    return c.pose.to_world(local)


def source_outline(c, n: int = 48) -> np.ndarray:
    """World points on the source's outer wall (bottom, middle, rim circles)."""
    r = c.inner_radius_m + c.wall_thickness_m
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = [
        np.column_stack([r * np.cos(phi), r * np.sin(phi), np.full(n, z)])
        for z in np.linspace(-c.wall_thickness_m, c.inner_height_m, 5)
    ]
    return c.pose.to_world(np.concatenate(pts))


def box_corners(b) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return b.pose.to_world(signs * b.half_extents_m)


@pytest.mark.parametrize("sid", POURS)
def test_volume_out_of_the_source_equals_volume_into_the_target(sid: str) -> None:
    scene, states = run(sid)
    sc = scene.scenario
    first, last = states[0], states[-1]
    assert first.source_liquid_volume_ml == pytest.approx(sc.source_initial_volume_ml)
    out = first.source_liquid_volume_ml - last.source_liquid_volume_ml
    assert out > 100.0  # a real pour
    assert len(last.stream.points_m) == 0 and not last.truth.pouring  # nothing in flight at the end
    gained = last.truth.volume_ml - first.truth.volume_ml
    assert gained == pytest.approx(out, rel=1e-3)
    # the level follows from the target's cross-section
    area_cm2 = math.pi * (sc.target.inner_radius_m * 100) ** 2
    assert last.truth.level_cm == pytest.approx(last.truth.volume_ml / area_cm2, rel=1e-9)


@pytest.mark.parametrize("sid", POURS)
def test_lip_is_above_the_rim_and_nothing_enters_the_target(sid: str) -> None:
    scene, states = run(sid)
    rim_z = scene.target.pose.position_m[2] + scene.target.inner_height_m
    reach = scene.target.inner_radius_m + scene.target.wall_thickness_m
    axis = scene.target.pose.position_m[:2]
    assert scene.contacts_with_target == 0
    n_pouring = 0
    for s in states:
        pts = np.concatenate([source_outline(s.source), *[box_corners(b) for b in s.gripper]])
        over = np.hypot(pts[:, 0] - axis[0], pts[:, 1] - axis[1]) < reach
        assert np.all(pts[over, 2] > rim_z), s.time_s  # over the opening -> above the rim
        assert np.all(pts[:, 2] > 0.0)  # never through the table
        if len(s.stream.points_m):
            n_pouring += 1
            lip = rim_points(s.source)
            lip = lip[np.argmin(lip[:, 2])]
            assert lip[2] > rim_z, s.time_s
            assert math.hypot(lip[0] - axis[0], lip[1] - axis[1]) < scene.target.inner_radius_m
    assert n_pouring > 20
    assert scene.min_lip_clearance_m > 0.0


@pytest.mark.parametrize(
    "overrides",
    [{"target.inner_radius_m": 0.03}, {"target.inner_height_m": 0.12, "radar.height_m": 0.25}, {"pour.tilt_s": 8.0}],
)
def test_swept_scenarios_conserve_volume_with_spill_and_stay_clear(overrides: dict) -> None:
    scene = PourScene(load_scenario("pour-basic-v1", overrides=overrides), seed=0)
    states = list(scene.states())
    first, last = states[0], states[-1]
    out = first.source_liquid_volume_ml - last.source_liquid_volume_ml
    assert last.truth.volume_ml + last.truth.spilled_ml == pytest.approx(out, rel=1e-3)
    cap = math.pi * scene.target.inner_radius_m**2 * scene.target.inner_height_m * 1e6
    assert last.truth.volume_ml <= cap * (1 + 1e-12)
    assert last.truth.spilled_ml == 0.0
    assert last.truth.level_cm == pytest.approx(7.4, abs=0.2)  # the tilt is solved for fill_level_m
    assert scene.contacts_with_target == 0 and scene.min_lip_clearance_m > 0
    # nothing of the source or the gripper comes within 3 cm of the radar
    for s in states:
        pts = np.concatenate([source_outline(s.source), *[box_corners(b) for b in s.gripper]])
        assert np.min(np.linalg.norm(pts - s.radar.position_m, axis=1)) > 0.03


@pytest.mark.parametrize("sid", POURS)
def test_pour_ends_at_the_requested_fill_level(sid: str) -> None:
    scene, states = run(sid)
    want = scene.scenario.pour.fill_level_m
    assert want is not None
    assert states[-1].truth.level_cm == pytest.approx(want * 100, abs=0.2)
    assert scene.plan.max_tilt_deg <= scene.scenario.pour.max_tilt_deg


def test_tilt_solver_brackets_the_wanted_volume() -> None:
    from sim.scene import poured_volume_m3, solve_max_tilt_deg

    sc = load_scenario("pour-basic-v1")
    r, h, v0 = sc.source.inner_radius_m, sc.source.inner_height_m, sc.source_initial_volume_ml * 1e-6
    want = 250e-6
    tilt = solve_max_tilt_deg(r, h, v0, sc.pour, want)
    at = poured_volume_m3(r, h, v0, dataclasses.replace(sc.pour, max_tilt_deg=tilt))
    below = poured_volume_m3(r, h, v0, dataclasses.replace(sc.pour, max_tilt_deg=tilt - 0.2))
    assert below <= want < at
    assert at == pytest.approx(want, rel=0.02)
    # more than the cup can give at the bound: the bound
    assert solve_max_tilt_deg(r, h, v0, sc.pour, 1.0) == sc.pour.max_tilt_deg


def test_flow_profile_lowers_the_held_volume_linearly_after_the_onset() -> None:
    from sim.fluid import lip_volume_m3
    from sim.scene import FLOW_ONSET_FRACTION

    scene = PourScene(load_scenario("pour-basic-v1"), seed=0)
    plan, src = scene.plan, scene.scenario.source
    v0 = scene.scenario.source_initial_volume_ml * 1e-6
    onset = math.degrees(math.atan((src.inner_height_m - v0 / (math.pi * src.inner_radius_m**2)) / src.inner_radius_m))
    t_on = plan.tilt_start_s + FLOW_ONSET_FRACTION * plan.tilt_s
    assert scene.tilt_deg_at(t_on) == pytest.approx(onset, abs=0.1)
    assert scene.tilt_deg_at(plan.hold_start_s - 1e-9) == pytest.approx(plan.max_tilt_deg, abs=0.1)
    ts = np.linspace(t_on, plan.hold_start_s - 1e-6, 25)
    held = np.array(
        [lip_volume_m3(src.inner_radius_m, src.inner_height_m, math.radians(scene.tilt_deg_at(t))) for t in ts]
    )
    line = np.polyval(np.polyfit(ts, held, 1), ts)
    assert np.max(np.abs(held - line)) < 0.005 * v0  # steady quasi-static outflow
    assert np.all(np.diff([scene.tilt_deg_at(t) for t in np.linspace(0, plan.hold_start_s, 200)]) >= -1e-9)


def test_target_level_never_decreases_and_slosh_stays_small() -> None:
    _, states = run("pour-basic-v1")
    truth = np.array([s.truth.level_cm for s in states])
    assert np.all(np.diff(truth) >= 0.0)
    assert truth[-1] > 6.5  # ~7 cm of fill
    centre = np.array([s.liquid.level_m * 100 for s in states])
    assert np.max(np.abs(centre - truth)) < 0.3  # slosh on the axis under 3 mm
    rough = np.array([s.liquid.roughness_rms_m for s in states])
    pouring = np.array([s.truth.pouring for s in states])
    assert rough[pouring].max() > 3e-4  # the stream roughens the surface
    assert rough[-1] < 0.3 * rough[pouring].max()  # and it settles after the pour


def test_arm_tracks_the_planned_tilt_through_the_physics() -> None:
    scene, states = run("pour-basic-v1")
    plan = scene.plan
    tilt = np.array([math.degrees(math.acos(min(1.0, s.source.pose.rotation[2, 2]))) for s in states])
    want = np.array([scene.tilt_deg_at(s.time_s) for s in states])
    assert np.max(np.abs(tilt - want)) < 2.0
    assert tilt.max() == pytest.approx(plan.max_tilt_deg, abs=1.0)
    # stepped, not teleported: the cup's speed and acceleration stay bounded between 20 ms frames
    pos = np.array([s.source.pose.position_m for s in states])
    vel = np.diff(pos, axis=0) / 0.02
    acc = np.diff(vel, axis=0) / 0.02
    assert np.max(np.linalg.norm(vel, axis=1)) < 0.5
    assert np.max(np.linalg.norm(acc, axis=1)) < 10.0  # a jump between frames would be > 100 m/s^2
    assert np.linalg.norm(pos[-1] - pos[0]) < 0.01  # back home


def test_stream_runs_from_the_lip_to_the_surface() -> None:
    scene, states = run("pour-basic-v1")
    bottom_z = scene.target.pose.position_m[2]
    mid = [s for s in states if len(s.stream.points_m) > 10 and s.truth.level_cm > 2.0]
    assert mid
    for s in mid[::10]:
        p, r = s.stream.points_m, s.stream.radii_m
        assert np.all(np.diff(p[:, 2]) < 0)
        lip = rim_points(s.source)
        lip = lip[np.argmin(lip[:, 2])]
        assert np.linalg.norm(p[0] - lip) < 0.01
        surface_z = bottom_z + s.truth.level_cm / 100
        assert p[-1, 2] == pytest.approx(surface_z, abs=0.01)
        assert np.all((r > 0) & (r < 0.02))
        assert s.truth.pouring


def test_same_seed_gives_identical_states_and_another_seed_other_slosh() -> None:
    a = list(PourScene(load_scenario("pour-fast-v1"), seed=5).states(n_frames=300))
    b = list(PourScene(load_scenario("pour-fast-v1"), seed=5).states(n_frames=300))
    c = list(PourScene(load_scenario("pour-fast-v1"), seed=6).states(n_frames=300))
    for x, y in zip(a, b, strict=True):
        assert x.liquid.level_m == y.liquid.level_m
        assert x.liquid.roughness_rms_m == y.liquid.roughness_rms_m
        assert np.array_equal(x.liquid.surface_normal, y.liquid.surface_normal)
        assert np.array_equal(x.source.pose.position_m, y.source.pose.position_m)
        assert np.array_equal(x.stream.points_m, y.stream.points_m)
        assert x.truth == y.truth
    assert any(x.liquid.level_m != z.liquid.level_m for x, z in zip(a, c, strict=True))


def test_frame_period_and_count() -> None:
    scene = PourScene(load_scenario("pour-basic-v1"), seed=0)
    states = list(scene.states(frame_period_s=0.01, n_frames=40))
    assert len(states) == 40
    assert [s.frame for s in states] == list(range(40))
    assert np.allclose([s.time_s for s in states], np.arange(40) * 0.01)
    with pytest.raises(ValueError, match="frame_period_s"):
        next(scene.states(frame_period_s=0.0))


def test_static_fill_scene() -> None:
    sc = load_scenario("static-fill-v1", overrides={"static.level_m": 0.025})
    scene = PourScene(sc, seed=1)
    states = list(scene.states())
    assert len(states) == sc.n_frames
    for s in states:
        assert s.source is None and s.gripper == () and len(s.stream.points_m) == 0
        assert s.truth.level_cm == pytest.approx(2.5)
        assert s.liquid.level_m == pytest.approx(0.025)
        assert not s.truth.pouring
        assert np.allclose(s.liquid.surface_normal, [0, 0, 1])
    assert scene.radar_height_m == sc.radar_height_m and scene.container_radius_m == 0.04


def test_radar_pose() -> None:
    _, states = run("pour-basic-v1")
    s = states[0]
    assert s.radar_height_m == pytest.approx(0.30)
    assert np.allclose(s.radar.rotation[:, 2], [0, 0, -1])  # boresight down
    assert np.allclose(s.radar.rotation[:, 0], [1, 0, 0])  # array along world x
    assert np.allclose(s.radar.rotation.T @ s.radar.rotation, np.eye(3))
    assert np.linalg.det(s.radar.rotation) == pytest.approx(1.0)
    sc = load_scenario("static-fill-v1", overrides={"radar.tilt_deg": 10.0, "radar.offset_x_m": 0.02})
    r = PourScene(sc, seed=0).radar
    assert math.degrees(math.acos(-r.rotation[2, 2])) == pytest.approx(10.0)
    assert r.position_m[0] == pytest.approx(0.02)
    assert np.allclose(r.rotation[:, 0], [1, 0, 0])  # tilted about the array axis


def test_ik_reaches_the_path_and_an_unreachable_target_is_a_clear_error() -> None:
    from sim.scenario import ScenarioError
    from sim.scene import SceneLayout

    scene, _ = run("pour-basic-v1")
    assert scene.ik_residual_m < 1e-4 and scene.ik_residual_rad < 1e-3
    far = PourScene(load_scenario("pour-basic-v1"), seed=0, layout=SceneLayout(target_xy_m=(0.5, 0.3)))
    with pytest.raises(ScenarioError, match=r"pour-basic-v1\.toml: pour: the arm cannot follow the pour path"):
        next(far.states())
