"""The MuJoCo pouring scene: a 7-DoF arm pours from a source cup into the target; per radar frame a SceneState.

``PourScene(scenario, seed).states()`` builds the MJCF (``scenes/pour_scene.xml`` with the scenario's
container geometry) and plans the source's path as a function of its tilt: the lip moves from beside the
rim (upright) to ``lip_offset_m`` inside the opening before the liquid reaches it, at the least height that
keeps the cup, fingers and palm ``body_clearance_m`` above the rim wherever they are over the target (a
keep-out computed from their geometry, smoothed); with ``fill_level_m`` the tilt is first solved so that the
fluid model pours that level. The cup-frame poses along the plan go through damped-least-squares IK (6-D,
50 Hz, null-space pull to a rest posture) into a clamped cubic joint spline; the physics steps at ~2 ms with
a computed-torque controller (``M(q) (qdd_ref + Kp e + Kd de) + bias``) on the seven motor actuators; the
analytic fluid (:mod:`sim.fluid`) is stepped with the source's *simulated* tilt and lip; one
:class:`sim.state.SceneState` is yielded per radar frame. MuJoCo is imported lazily; a static scenario needs
no MuJoCo.

Simplifications (stated, not hidden): the cup is rigidly attached to the hand (the fingers are actuated and
closed on it, but the grasp is not held by friction, and finger-cup contacts are off); the arm does not
collide with itself and has no joint limits; the liquid's mass is not added to the cup (the arm's gravity is
compensated anyway); the radar bracket has no collision geometry (the tests check the distance instead).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from string import Template

import numpy as np

from sim.fluid import PourFluid, SourceFlow, TargetLiquid, lip_volume_m3, liquid_props, onset_angle_rad
from sim.scenario import PourPlan, Scenario, ScenarioError, load_scenario
from sim.state import Box, Container, Liquid, Pose, SceneState, Stream, Truth

SCENE_XML = Path(__file__).resolve().parents[1] / "scenes" / "pour_scene.xml"

PHYSICS_STEP_S = 0.002
IK_RATE_HZ = 50.0
IK_TOLERANCE_M = 2e-3
IK_TOLERANCE_RAD = math.radians(1.0)
N_WALL_SEGMENTS = 16
ARM_JOINTS = (
    "shoulder_pitch",
    "shoulder_roll",
    "arm_yaw",
    "elbow_pitch",
    "forearm_yaw",
    "wrist_pitch",
    "wrist_roll",
)
GRIPPER_GEOMS = ("palm", "finger_left_geom", "finger_right_geom")
KEEP_OUT_SLOPE = 2.0  # allowed drop [m] per metre outside the target's footprint (planning only)
PALM_TO_CUP_M = 0.06  # from the hand frame to the palm's cup-side face along the approach axis
TABLE_MATERIAL = "wood"
GRIPPER_MATERIAL = "aluminium"


def _rot_y(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_x(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def radar_rotation(tilt_deg: float) -> np.ndarray:
    """Radar rotation (3, 3), columns = radar x (array), y, z (boresight) in world coordinates.

    Nominal: x along world x, boresight straight down; tilted by ``tilt_deg`` about the radar's x axis.
    """
    nominal = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    return nominal @ _rot_x(math.radians(tilt_deg))


FLOW_ONSET_FRACTION = 0.25  # "flow" profile: share of tilt_s spent reaching the onset angle


@functools.lru_cache(maxsize=32)
def _lip_volume_table(radius_m: float, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Tilts [deg] 0..89.95 and the held volumes V_lip [m^3] (strictly decreasing) of a source cup."""
    deg = np.arange(0.0, 90.0, 0.05)
    vol = np.array([lip_volume_m3(radius_m, height_m, math.radians(d)) for d in deg])
    return deg, vol


class TiltProfile:
    """Commanded source tilt [deg] against scenario time [s] for a plan and a source cup.

    ``linear`` and ``smooth`` are :meth:`sim.scenario.PourPlan.tilt_deg_at`. ``flow`` (a constant-flow pour,
    what a pouring controller does): a cosine ramp to the angle where the liquid reaches the lip in the first
    ``FLOW_ONSET_FRACTION`` of ``tilt_s``, then the tilt at which the held volume ``V_lip`` falls linearly in
    time to ``V_lip(max_tilt)``, i.e. a steady quasi-static outflow; hold, return and retreat as the plan.
    """

    def __init__(self, plan: PourPlan, radius_m: float, height_m: float, volume_m3: float) -> None:
        self.plan = plan
        self._flow = plan.tilt_profile == "flow"
        if self._flow:
            deg, vol = _lip_volume_table(radius_m, height_m)
            self._deg_rev, self._vol_rev = deg[::-1], vol[::-1]  # increasing volumes for np.interp
            self.onset_deg = math.degrees(onset_angle_rad(radius_m, height_m, volume_m3))
            self._v_on = min(volume_m3, float(vol[0]))
            self._v_end = lip_volume_m3(radius_m, height_m, math.radians(plan.max_tilt_deg))

    def __call__(self, t_s: float) -> float:
        plan = self.plan
        if not self._flow or not (plan.tilt_start_s <= t_s < plan.hold_start_s):
            return plan.tilt_deg_at(t_s)
        u = (t_s - plan.tilt_start_s) / plan.tilt_s
        if self.onset_deg >= plan.max_tilt_deg:  # never pours: a plain smooth ramp
            return plan.max_tilt_deg * (0.5 - 0.5 * math.cos(math.pi * u))
        if u < FLOW_ONSET_FRACTION:
            return self.onset_deg * (0.5 - 0.5 * math.cos(math.pi * u / FLOW_ONSET_FRACTION))
        f = (u - FLOW_ONSET_FRACTION) / (1.0 - FLOW_ONSET_FRACTION)
        v = self._v_on - (self._v_on - self._v_end) * f
        return float(np.interp(v, self._vol_rev, self._deg_rev))


@functools.lru_cache(maxsize=128)
def poured_volume_m3(radius_m: float, height_m: float, volume_m3: float, plan: PourPlan, dt_s: float = 0.01) -> float:
    """Volume [m^3] the fluid model pours when the source follows ``plan``'s tilt exactly (through the return)."""
    src = SourceFlow(radius_m, height_m, volume_m3)
    tilt = TiltProfile(plan, radius_m, height_m, volume_m3)
    n = int(math.ceil(plan.retreat_start_s / dt_s)) + 1
    for j in range(n):
        src.step(dt_s, math.radians(tilt(j * dt_s)))
    return volume_m3 - src.volume_m3


def solve_max_tilt_deg(radius_m: float, height_m: float, volume_m3: float, plan: PourPlan, want_m3: float) -> float:
    """Largest tilt [deg] of ``plan`` (at most its ``max_tilt_deg``) that pours ``want_m3`` (bisection, 0.1 deg).

    Returns ``plan.max_tilt_deg`` when even that pours less than asked.
    """
    hi = plan.max_tilt_deg
    if poured_volume_m3(radius_m, height_m, volume_m3, plan) <= want_m3:
        return hi
    lo = 1.0
    while hi - lo > 0.1:
        mid = round(0.5 * (lo + hi), 3)
        if poured_volume_m3(radius_m, height_m, volume_m3, dataclasses.replace(plan, max_tilt_deg=mid)) > want_m3:
            hi = mid
        else:
            lo = mid
    return hi


def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


def _container_geoms(prefix: str, radius_m: float, height_m: float, wall_m: float, bottom_m: float, cls: str) -> str:
    """MJCF geoms of an open cylinder in its body frame (inner bottom centre at the origin, axis +z)."""
    lines = [
        f'      <geom name="{prefix}_bottom" class="{cls}" type="cylinder" '
        f'pos="0 0 {-bottom_m / 2:.6f}" size="{radius_m + wall_m:.6f} {bottom_m / 2:.6f}"/>'
    ]
    n = N_WALL_SEGMENTS
    half_w = (radius_m + wall_m) * math.tan(math.pi / n) + 1e-4
    rc = radius_m + wall_m / 2
    for i in range(n):
        phi = 2 * math.pi * i / n
        x, y = rc * math.cos(phi), rc * math.sin(phi)
        lines.append(
            f'      <geom name="{prefix}_wall{i}" class="{cls}" type="box" pos="{x:.6f} {y:.6f} {height_m / 2:.6f}" '
            f'euler="0 0 {phi:.6f}" size="{wall_m / 2:.6f} {half_w:.6f} {height_m / 2:.6f}"/>'
        )
    return "\n".join(lines)


@dataclass(frozen=True)
class SceneLayout:
    """Fixed placement of the scene's parts [m, world]."""

    target_xy_m: tuple[float, float] = (0.0, 0.0)
    shoulder_m: tuple[float, float, float] = (-0.13, -0.36, 0.36)
    home_offset_m: tuple[float, float, float] = (-0.10, -0.06, 0.03)  # home cup position from the pre-pour one


class PourScene:
    """A scenario made concrete: MuJoCo physics + analytic fluid, one :class:`SceneState` per radar frame.

    Attributes: ``scenario``, ``seed``, ``radar_height_m`` (radar above the target's inner bottom),
    ``container_radius_m`` (target inner radius), ``radar`` (Pose), ``target`` (Container), ``plan`` (the pour
    plan followed, tilt solved for ``fill_level_m``). After a pour has been iterated: ``min_lip_clearance_m``
    (lowest lip height above the rim while liquid was leaving) and ``contacts_with_target`` (physics steps x
    penetrating contacts between any body and the target; 0 expected).
    """

    def __init__(self, scenario: Scenario | str, seed: int, layout: SceneLayout | None = None) -> None:
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.seed = int(seed)
        self.layout = layout or SceneLayout()
        sc = self.scenario
        tgt = sc.target
        self.radar_height_m = sc.radar_height_m
        self.container_radius_m = tgt.inner_radius_m
        self.target_bottom_z_m = tgt.bottom_thickness_m
        tx, ty = self.layout.target_xy_m
        self.target = Container(
            "target",
            Pose(np.array([tx, ty, self.target_bottom_z_m]), np.eye(3)),
            tgt.inner_radius_m,
            tgt.inner_height_m,
            tgt.wall_thickness_m,
            tgt.material,
        )
        self.rim_z_m = self.target_bottom_z_m + tgt.inner_height_m
        self.radar = Pose(
            np.array([tx + sc.radar.offset_x_m, ty + sc.radar.offset_y_m, self.target_bottom_z_m + sc.radar.height_m]),
            radar_rotation(sc.radar.tilt_deg),
        )
        self.liquid = liquid_props(sc.liquid)
        self._tilt_in_rad: float | None = None
        self.min_lip_clearance_m = math.inf
        self.contacts_with_target = 0
        self.ik_residual_m = 0.0
        self.ik_residual_rad = 0.0
        #: the pour plan the arm follows: the scenario's, with the tilt solved for ``fill_level_m`` if given
        self.plan = sc.pour
        if sc.source is not None and sc.pour.fill_level_m is not None:
            want = tgt.cross_section_m2 * max(sc.pour.fill_level_m - sc.target_initial_level_m, 0.0)
            tilt = solve_max_tilt_deg(
                sc.source.inner_radius_m, sc.source.inner_height_m, sc.source_initial_volume_ml * 1e-6, sc.pour, want
            )
            self.plan = dataclasses.replace(sc.pour, max_tilt_deg=tilt)
        if sc.source is not None:
            self.tilt_deg_at = TiltProfile(
                self.plan, sc.source.inner_radius_m, sc.source.inner_height_m, sc.source_initial_volume_ml * 1e-6
            )
        else:
            self.tilt_deg_at = self.plan.tilt_deg_at

    # ------------------------------------------------------------------------------------------------------
    # Model
    # ------------------------------------------------------------------------------------------------------

    def mjcf(self) -> str:
        """The scene's MJCF text (the template filled with this scenario's geometry)."""
        sc = self.scenario
        tgt, src = sc.target, sc.source
        assert src is not None
        r_out = src.inner_radius_m + src.wall_thickness_m
        finger_top = -(PALM_TO_CUP_M - 0.003)
        finger_bottom = -(PALM_TO_CUP_M + r_out + 0.015)
        rx = self.radar.rotation
        subs = {
            "timestep": f"{PHYSICS_STEP_S}",
            "target_x": f"{self.layout.target_xy_m[0]}",
            "target_y": f"{self.layout.target_xy_m[1]}",
            "target_z": f"{self.target_bottom_z_m:.6f}",
            "target_geoms": _container_geoms(
                "target", tgt.inner_radius_m, tgt.inner_height_m, tgt.wall_thickness_m, tgt.bottom_thickness_m, "glass"
            ),
            "radar_pos": " ".join(f"{v:.6f}" for v in self.radar.position_m),
            "radar_xyaxes": " ".join(f"{v:.6f}" for v in (*rx[:, 0], *rx[:, 1])),
            "shoulder_pos": " ".join(f"{v:.6f}" for v in self.layout.shoulder_m),
            "palm_half_y": f"{r_out + 0.02:.6f}",
            "finger_y": f"{r_out:.6f}",
            "finger_z": f"{0.5 * (finger_top + finger_bottom):.6f}",
            "finger_half_z": f"{0.5 * (finger_top - finger_bottom):.6f}",
            "cup_pos": f"{-src.inner_height_m / 2:.6f} 0 {-(PALM_TO_CUP_M + r_out):.6f}",
            "source_r": f"{src.inner_radius_m:.6f}",
            "source_h": f"{src.inner_height_m:.6f}",
            "source_geoms": _container_geoms(
                "source", src.inner_radius_m, src.inner_height_m, src.wall_thickness_m, src.bottom_thickness_m, "cup"
            ),
        }
        return Template(SCENE_XML.read_text()).substitute(subs)

    # ------------------------------------------------------------------------------------------------------
    # Planning
    # ------------------------------------------------------------------------------------------------------

    def _source_points_local(self) -> np.ndarray:
        """Points [N, 3] on the source cup, the fingers and the palm, in the cup frame (for the clearance)."""
        src = self.scenario.source
        assert src is not None
        r_out = src.inner_radius_m + src.wall_thickness_m
        phi = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        ring = np.stack([r_out * np.cos(phi), r_out * np.sin(phi)], axis=1)
        zs = (-src.bottom_thickness_m, src.inner_height_m / 2, src.inner_height_m)
        pts = [np.column_stack([ring, np.full(24, z)]) for z in zs]
        # gripper boxes (hand frame) -> cup frame: x_c = -y_h, y_c = -(z_h + P + r_out), z_c = x_h + H / 2
        hand_pts = []
        ft, fb = -(PALM_TO_CUP_M - 0.003), -(PALM_TO_CUP_M + r_out + 0.015)
        for sy in (1.0, -1.0):
            for xh in (-0.012, 0.012):
                for yh in (r_out, r_out + 0.012):
                    for zh in (ft, fb):
                        hand_pts.append((xh, sy * yh, zh))
        for xh in (-0.03, 0.03):
            for yh in (-(r_out + 0.02), r_out + 0.02):
                for zh in (-0.057, -0.033):
                    hand_pts.append((xh, yh, zh))
        h = np.array(hand_pts)
        cup = np.column_stack([-h[:, 1], -(h[:, 2] + PALM_TO_CUP_M + r_out), h[:, 0] + src.inner_height_m / 2])
        return np.concatenate([*pts, cup], axis=0)

    def lip_x_m(self, tilt_rad: float) -> float:
        """Planned world x of the lip at a tilt: beside the rim while upright (so the upright cup need not pass
        over the target under the radar), over the opening (``lip_offset_m`` from the axis) from a few degrees
        before the liquid reaches the lip; a smoothstep in the tilt between the two."""
        sc = self.scenario
        src = sc.source
        assert src is not None
        tx = self.layout.target_xy_m[0]
        pour_x = tx - self.plan.lip_offset_m
        out_x = tx - (sc.target.inner_radius_m + sc.target.wall_thickness_m + 0.01)
        if self._tilt_in_rad is None:
            onset = onset_angle_rad(src.inner_radius_m, src.inner_height_m, sc.source_initial_volume_ml * 1e-6)
            self._tilt_in_rad = max(onset - math.radians(8.0), math.radians(5.0))
        u = min(max(tilt_rad / self._tilt_in_rad, 0.0), 1.0)
        u = u * u * (3.0 - 2.0 * u)
        return out_x + (pour_x - out_x) * u

    def lip_height_profile(self, tilts_rad: np.ndarray) -> np.ndarray:
        """Least lip height [m, world z] for each tilt so that the cup and fingers stay ``body_clearance_m``
        above the rim wherever they are over the target (and the lip ``lip_clearance_m`` above it)."""
        sc = self.scenario
        src = sc.source
        assert src is not None
        plan = self.plan
        lip_local = np.array([src.inner_radius_m, 0.0, src.inner_height_m])
        pts = self._source_points_local() - lip_local
        reach = sc.target.inner_radius_m + sc.target.wall_thickness_m + 0.01
        need = np.empty(len(tilts_rad))
        for i, th in enumerate(tilts_rad):
            rel = pts @ _rot_y(float(th)).T
            lip_x = self.lip_x_m(float(th))
            outside = np.maximum(np.hypot(lip_x + rel[:, 0] - self.layout.target_xy_m[0], rel[:, 1]) - reach, 0.0)
            # keep-out: over the opening at least body_clearance above the rim; outside it the allowed height
            # falls off with a slope KEEP_OUT_SLOPE per metre of horizontal distance (continuous in the tilt)
            floor = self.rim_z_m + plan.body_clearance_m - KEEP_OUT_SLOPE * outside
            need[i] = max(self.rim_z_m + plan.lip_clearance_m, float(np.max(floor - rel[:, 2])))
        return need

    def _plan(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Desired source poses on the IK grid: times [T], positions [T, 3] of the cup frame, tilts [T]."""
        sc = self.scenario
        src = sc.source
        assert src is not None
        plan = self.plan
        grid = np.deg2rad(np.arange(0.0, max(plan.max_tilt_deg, 1.0) + 0.5, 0.5))
        need = self.lip_height_profile(grid)
        w = 8  # +/-4 deg: max filter then moving average (never below the need)
        padded = np.pad(need, w, mode="edge")
        maxf = np.array([padded[i : i + 2 * w + 1].max() for i in range(len(need))])
        padded = np.pad(maxf, w, mode="edge")
        smooth = np.convolve(padded, np.ones(2 * w + 1) / (2 * w + 1), mode="valid")
        lip_local = np.array([src.inner_radius_m, 0.0, src.inner_height_m])
        ty = self.layout.target_xy_m[1]

        def cup_pos(tilt: float) -> np.ndarray:
            z = float(np.interp(tilt, grid, smooth))
            return np.array([self.lip_x_m(tilt), ty, z]) - _rot_y(tilt) @ lip_local

        pre = cup_pos(0.0)
        home = pre + np.array(self.layout.home_offset_m)
        times = np.arange(0.0, sc.duration_s + 1e-9, 1.0 / IK_RATE_HZ)
        pos = np.empty((len(times), 3))
        tilt = np.empty(len(times))
        for i, t in enumerate(times):
            th = math.radians(self.tilt_deg_at(float(t)))
            tilt[i] = th
            if t < plan.start_s:
                pos[i] = home
            elif t < plan.tilt_start_s:
                pos[i] = home + (pre - home) * _min_jerk((t - plan.start_s) / plan.approach_s)
            elif t < plan.retreat_start_s:
                pos[i] = cup_pos(th)
            else:
                pos[i] = pre + (home - pre) * _min_jerk((t - plan.retreat_start_s) / plan.retreat_s)
        return times, pos, tilt

    def _solve_ik(self, mujoco, model, times: np.ndarray, pos: np.ndarray, tilt: np.ndarray) -> np.ndarray:
        """Joint targets [T, 7] by damped least squares on the cup frame's 6-D pose, warm-started."""
        data = mujoco.MjData(model)
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "source_frame")
        qadr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        dadr = np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        q_rest = np.array([-0.9, 0.0, 0.0, 1.4, 0.0, 1.0, 0.0])
        q = q_rest.copy()
        jacp = np.zeros((3, model.nv))
        jacr = np.zeros((3, model.nv))
        quat_t = np.zeros(4)
        quat_c = np.zeros(4)
        err_r = np.zeros(3)
        out = np.empty((len(times), 7))
        lam2 = 1e-6
        eye6, eye7 = np.eye(6), np.eye(7)
        worst_p = worst_r = 0.0
        err_p = np.zeros(3)
        for i in range(len(times)):
            rot_t = _rot_y(float(tilt[i]))
            mujoco.mju_mat2Quat(quat_t, rot_t.ravel())
            iters = 200 if i == 0 else 12
            for _ in range(iters):
                data.qpos[qadr] = q
                mujoco.mj_kinematics(model, data)
                mujoco.mj_comPos(model, data)
                err_p = pos[i] - data.site_xpos[sid]
                mujoco.mju_mat2Quat(quat_c, data.site_xmat[sid])
                mujoco.mju_subQuat(err_r, quat_t, quat_c)  # in the current frame -> world
                err = np.concatenate([err_p, (data.site_xmat[sid].reshape(3, 3) @ err_r) * 0.1])
                if float(err @ err) < 1e-10:
                    break
                mujoco.mj_jacSite(model, data, jacp, jacr, sid)
                jac = np.vstack([jacp[:, dadr], jacr[:, dadr] * 0.1])
                pinv = jac.T @ np.linalg.inv(jac @ jac.T + lam2 * eye6)
                # damped least squares plus a null-space pull towards the rest posture
                dq = pinv @ err + (eye7 - pinv @ jac) @ (0.05 * (q_rest - q))
                norm = float(np.linalg.norm(dq))
                if norm > 0.2:
                    dq *= 0.2 / norm
                q = q + dq
            out[i] = q
            worst_p = max(worst_p, float(np.linalg.norm(err_p)))
            worst_r = max(worst_r, float(np.linalg.norm(err_r)))
        self.ik_residual_m, self.ik_residual_rad = worst_p, worst_r
        return out

    # ------------------------------------------------------------------------------------------------------
    # Running
    # ------------------------------------------------------------------------------------------------------

    def states(self, frame_period_s: float | None = None, n_frames: int | None = None) -> Iterator[SceneState]:
        """One SceneState per radar frame, frame k at ``k * frame_period_s`` (default: the scenario's rate)."""
        sc = self.scenario
        period = float(frame_period_s) if frame_period_s is not None else sc.frame_period_s
        if period <= 0:
            raise ValueError(f"frame_period_s must be > 0, got {period}")
        count = int(n_frames) if n_frames is not None else int(round(sc.duration_s / period))
        if sc.is_static:
            yield from self._static_states(period, count)
        else:
            yield from self._pour_states(period, count)

    def _target_liquid(self, rng: np.random.Generator) -> TargetLiquid:
        tgt = self.scenario.target
        v0 = math.pi * tgt.inner_radius_m**2 * self.scenario.target_initial_level_m
        return TargetLiquid(tgt.inner_radius_m, tgt.inner_height_m, v0, self.liquid, rng)

    def _liquid_state(self, tl: TargetLiquid, prev_level: float | None, dt: float) -> Liquid:
        level = tl.centre_level_m()
        vel = 0.0 if prev_level is None else (level - prev_level) / dt
        return Liquid(
            level_m=level,
            material=self.scenario.liquid,
            surface_normal=tl.surface_normal(),
            roughness_rms_m=tl.roughness_m,
            velocity_m_per_s=vel,
        )

    def _static_states(self, period: float, count: int) -> Iterator[SceneState]:
        rng = np.random.default_rng(self.seed)
        tl = self._target_liquid(rng)
        steps = max(1, int(math.ceil(period / PHYSICS_STEP_S - 1e-9)))
        dt = period / steps
        prev = None
        for k in range(count):
            if k > 0:
                for _ in range(steps):
                    tl.step(dt, 0.0, (0.0, 0.0), 0.0)
            liquid = self._liquid_state(tl, prev, period)
            prev = liquid.level_m
            yield SceneState(
                frame=k,
                time_s=k * period,
                radar=self.radar,
                target=self.target,
                liquid=liquid,
                table_z_m=0.0,
                source=None,
                source_liquid_volume_ml=0.0,
                gripper=(),
                stream=Stream.empty(),
                truth=Truth(level_cm=tl.mean_level_m * 100.0, volume_ml=tl.volume_m3 * 1e6, pouring=False),
            )

    def _pour_states(self, period: float, count: int) -> Iterator[SceneState]:
        import mujoco

        sc = self.scenario
        src = sc.source
        assert src is not None
        rng = np.random.default_rng(self.seed)
        model = mujoco.MjModel.from_xml_string(self.mjcf())
        steps = max(1, int(math.ceil(period / PHYSICS_STEP_S - 1e-9)))
        dt = period / steps
        model.opt.timestep = dt
        data = mujoco.MjData(model)

        times, pos, tilt = self._plan()
        q_ik = self._solve_ik(mujoco, model, times, pos, tilt)
        if self.ik_residual_m > IK_TOLERANCE_M or self.ik_residual_rad > IK_TOLERANCE_RAD:
            raise ScenarioError(
                sc.path,
                "pour",
                f"the arm cannot follow the pour path (IK residual {self.ik_residual_m * 1e3:.1f} mm, "
                f"{math.degrees(self.ik_residual_rad):.2f} deg): move the target or change the plan",
            )
        from scipy.interpolate import CubicSpline

        spline = CubicSpline(times, q_ik, axis=0, bc_type="clamped")
        d_spline = spline.derivative(1)
        dd_spline = spline.derivative(2)

        qadr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        dadr = np.array([model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        data.qpos[qadr] = q_ik[0]
        mujoco.mj_forward(model, data)
        body_src = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "source")
        lip_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "source_lip")
        gripper_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in GRIPPER_GEOMS]
        kp, kd = 900.0, 60.0
        qacc_full = np.zeros(model.nv)
        tau_full = np.zeros(model.nv)
        n_arm = len(ARM_JOINTS)

        tl = self._target_liquid(rng)
        source_flow = SourceFlow(src.inner_radius_m, src.inner_height_m, sc.source_initial_volume_ml * 1e-6)
        fluid = PourFluid(source_flow, tl, self.layout.target_xy_m, self.target_bottom_z_m)
        n_steps = max(count - 1, 0) * steps
        t_steps = np.minimum(np.arange(n_steps) * dt, float(times[-1]))
        q_ref = spline(t_steps)
        qd_ref = d_spline(t_steps)
        qdd_ref = dd_spline(t_steps)
        prev_level = None
        self.min_lip_clearance_m = math.inf
        self.contacts_with_target = 0
        target_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "target")
        xmat_src = data.xmat[body_src]
        lip = data.site_xpos[lip_site]
        j = 0
        for k in range(count):
            if k > 0:
                for _ in range(steps):
                    qacc_full[dadr] = (
                        qdd_ref[j] + kp * (q_ref[j] - data.qpos[qadr]) + kd * (qd_ref[j] - data.qvel[dadr])
                    )
                    mujoco.mj_mulM(model, data, tau_full, qacc_full)
                    data.ctrl[:n_arm] = tau_full[dadr] + data.qfrc_bias[dadr] - data.qfrc_passive[dadr]
                    mujoco.mj_step(model, data)
                    # the fluid follows the simulated pose of the source
                    ax, ay, az = float(xmat_src[2]), float(xmat_src[5]), float(xmat_src[8])
                    tilt_now = math.acos(max(-1.0, min(1.0, az)))
                    nh = math.hypot(ax, ay)
                    direction = (ax / nh, ay / nh) if nh > 1e-9 else (1.0, 0.0)
                    lip_xyz = (float(lip[0]), float(lip[1]), float(lip[2]))
                    fluid.step(j * dt, dt, tilt_now, lip_xyz, direction)
                    j += 1
                    if source_flow.flow_m3_per_s > 0:
                        self.min_lip_clearance_m = min(self.min_lip_clearance_m, lip_xyz[2] - self.rim_z_m)
                    for c in range(data.ncon):
                        con = data.contact[c]
                        if con.dist < 0 and target_body in (model.geom_bodyid[con.geom1], model.geom_bodyid[con.geom2]):
                            self.contacts_with_target += 1
            yield self._frame_state(k, period, data, model, body_src, gripper_ids, fluid, tl, prev_level)
            prev_level = tl.centre_level_m()

    def _frame_state(self, k, period, data, model, body_src, gripper_ids, fluid, tl, prev_level) -> SceneState:
        sc = self.scenario
        src = sc.source
        assert src is not None
        rot = data.xmat[body_src].reshape(3, 3).copy()
        source = Container(
            "source",
            Pose(data.xpos[body_src].copy(), rot),
            src.inner_radius_m,
            src.inner_height_m,
            src.wall_thickness_m,
            src.material,
        )
        boxes = tuple(
            Box(
                name,
                Pose(data.geom_xpos[g].copy(), data.geom_xmat[g].reshape(3, 3).copy()),
                model.geom_size[g].copy(),
                GRIPPER_MATERIAL,
            )
            for name, g in zip(("palm", "finger_left", "finger_right"), gripper_ids, strict=True)
        )
        t = k * period
        pts, radii = fluid.stream(k * period)
        liquid = self._liquid_state(tl, prev_level, period)
        pouring = bool(fluid.source.flow_m3_per_s > 0.0 or fluid.parcels)
        return SceneState(
            frame=k,
            time_s=t,
            radar=self.radar,
            target=self.target,
            liquid=liquid,
            table_z_m=0.0,
            source=source,
            source_liquid_volume_ml=fluid.source.volume_m3 * 1e6,
            gripper=boxes,
            stream=Stream(pts, radii),
            truth=Truth(
                level_cm=tl.mean_level_m * 100.0,
                volume_ml=tl.volume_m3 * 1e6,
                pouring=pouring,
                spilled_ml=tl.spilled_m3 * 1e6,
            ),
        )
