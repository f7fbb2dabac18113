"""SceneState -> triangle meshes, for the ray-tracing synthesizer (:mod:`sim.echo.sionna_rt`).

Every reflector of a :class:`sim.state.SceneState` becomes one :class:`MeshPart`: world-frame vertices [m],
triangles, a ``sim.materials`` name and a slab thickness [m]. The layout (which parts exist and how many
vertices each has) is fixed by a :class:`MeshLayout`, so that a sequence of frames keeps the same objects
with the same vertex counts: only vertex positions change. A part that a frame does not have (no source
container, fewer gripper boxes than slots, an empty container's liquid) is *parked*: the same mesh moved
:data:`PARK_OFFSET_M` away, where no ray reaches it. This is what lets the ray tracer update vertex buffers
in place instead of rebuilding (and recompiling) its scene.

Geometry (all thin sheets; the ray tracer models each sheet as a slab of ``thickness_m``):

- containers (target and source): an open cylinder at the mid-wall radius ``inner_radius + wall/2`` from
  the outer bottom to the rim, plus the bottom disc at ``z = -wall/2`` (container frame), ``segments``
  facets around;
- the liquid: a disc filling the container's inner cross-section at ``level_m``, tilted to
  ``surface_normal`` (the disc's rim lies exactly on the inner wall: the intersection ellipse of the tilted
  plane with the cylinder); parked when the level is below :data:`MIN_LEVEL_M`;
- the liquid left in the source container: its horizontal free surface for ``source_liquid_volume_ml``
  in the tilted cup (:func:`source_liquid_local_mesh`), of the target's liquid material;
- gripper boxes: closed boxes (8 vertices, 12 triangles);
- the table: a square of half size ``table_half_size_m`` at ``table_z_m`` centred under the target.

The falling stream is not meshed (a few-mm water column is far below the ray-optics scale at 5 mm
wavelength; the synthesizers model it analytically).

Meshes are built with ``trimesh`` (imported lazily); :func:`write_ply` writes a part as a binary PLY file.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.state import Box, Container, Liquid, Pose, SceneState

#: Where parked parts go [m]: far below the table, outside every ray's reach.
PARK_OFFSET_M: np.ndarray = np.array([0.0, 0.0, -1000.0])
#: A liquid below this level [m] is parked (it would coincide with the bottom sheet).
MIN_LEVEL_M: float = 1e-3
#: Slab thickness given to the liquid [m]: lossy water is opaque well within 1 cm (0.16 mm power depth).
LIQUID_THICKNESS_M: float = 0.02
#: Thickness of the table top [m] (wood).
TABLE_THICKNESS_M: float = 0.02


@dataclass(frozen=True)
class MeshPart:
    """One reflector as a triangle mesh.

    Attributes:
        name: unique object name (``target``, ``liquid``, ``source``, ``gripper0``.., ``table``).
        role: what it is (``target``, ``liquid``, ``source``, ``gripper``, ``table``).
        vertices_m: float64 [V, 3] world-frame vertex positions [m].
        faces: int64 [F, 3] vertex indices of each triangle.
        material: a ``sim.materials`` name (``water``, ``glass``, ``aluminium``, ``wood``, ...).
        thickness_m: slab thickness the ray tracer gives the sheet [m].
        parked: True when the part is not in this frame and was moved :data:`PARK_OFFSET_M` away.
    """

    name: str
    role: str
    vertices_m: np.ndarray
    faces: np.ndarray
    material: str
    thickness_m: float
    parked: bool = False


@dataclass(frozen=True)
class MeshLayout:
    """The fixed set of parts a sequence of frames uses (see module docstring).

    ``segments`` facets around each cylinder; ``num_gripper_slots`` boxes (extra slots are parked);
    ``table_half_size_m`` half the table square's side [m]; ``table_material`` its ``sim.materials`` name.
    """

    segments: int = 48
    num_gripper_slots: int = 3
    table_half_size_m: float = 0.4
    table_material: str = "wood"

    def __post_init__(self) -> None:
        if self.segments < 8:
            raise ValueError(f"MeshLayout.segments must be >= 8, got {self.segments}")
        if self.num_gripper_slots < 0:
            raise ValueError(f"MeshLayout.num_gripper_slots must be >= 0, got {self.num_gripper_slots}")
        if not self.table_half_size_m > 0:
            raise ValueError(f"MeshLayout.table_half_size_m must be > 0, got {self.table_half_size_m}")

    @staticmethod
    def for_state(state: SceneState, **options: object) -> MeshLayout:
        """A layout with at least as many gripper slots as ``state`` has boxes."""
        slots = max(int(options.pop("num_gripper_slots", 3)), len(state.gripper))  # type: ignore[call-overload]
        return MeshLayout(num_gripper_slots=slots, **options)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------------------
# Local-frame meshes
# ---------------------------------------------------------------------------------------------------------


def _disc(radius_m: float, z_m: float, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """A flat disc in the z = z_m plane: a centre vertex and ``segments`` rim vertices (fan triangles)."""
    phi = np.arange(segments) * (2 * np.pi / segments)
    rim = np.stack([radius_m * np.cos(phi), radius_m * np.sin(phi), np.full(segments, z_m)], axis=1)
    vertices = np.vstack([[0.0, 0.0, z_m], rim])
    i = np.arange(segments)
    faces = np.stack([np.zeros(segments, int), 1 + i, 1 + (i + 1) % segments], axis=1)
    return vertices, faces


def container_local_mesh(container: Container, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Open cylinder + bottom disc in the container's frame: vertices [2 + 3*segments, 3] [m], faces [F, 3].

    The wall sheet sits at the mid-wall radius from the mid-bottom (``z = -wall/2``) to the rim
    (``z = inner_height``); the origin is the centre of the inner bottom (``sim.state.Container``).
    """
    if container.inner_radius_m <= 0 or container.inner_height_m <= 0 or container.wall_thickness_m < 0:
        raise ValueError(
            f"container {container.name!r}: inner_radius_m, inner_height_m must be > 0 and wall_thickness_m >= 0"
        )
    r_m = container.inner_radius_m + 0.5 * container.wall_thickness_m
    z0_m = -0.5 * container.wall_thickness_m
    bottom_v, bottom_f = _disc(r_m, z0_m, segments)
    phi = np.arange(segments) * (2 * np.pi / segments)
    top = np.stack([r_m * np.cos(phi), r_m * np.sin(phi), np.full(segments, container.inner_height_m)], axis=1)
    vertices = np.vstack([bottom_v, top])
    i = np.arange(segments)
    lo, lo_next = 1 + i, 1 + (i + 1) % segments
    hi, hi_next = lo + segments, lo_next + segments
    wall = np.concatenate([np.stack([lo, lo_next, hi_next], 1), np.stack([lo, hi_next, hi], 1)])
    return vertices, np.concatenate([bottom_f, wall])


def liquid_local_mesh(container: Container, liquid: Liquid, segments: int) -> tuple[np.ndarray, np.ndarray]:
    """The liquid surface disc in the container's frame: vertices [1 + segments, 3] [m], faces [segments, 3].

    The plane passes through the axis at ``level_m`` with the (world) ``surface_normal`` expressed in the
    container frame; rim vertices lie on the inner wall (radius ``inner_radius_m``).
    """
    n = np.asarray(liquid.surface_normal, float) @ container.pose.rotation  # world -> container frame
    norm = float(np.linalg.norm(n))
    if not norm > 0 or n[2] / norm < 0.2:
        raise ValueError(f"liquid surface_normal {liquid.surface_normal} is tilted more than ~78 deg from the axis")
    n = n / norm
    vertices, faces = _disc(container.inner_radius_m, 0.0, segments)
    vertices[:, 2] = liquid.level_m - (n[0] * vertices[:, 0] + n[1] * vertices[:, 1]) / n[2]
    return vertices, faces


def source_liquid_local_mesh(
    container: Container, volume_m3: float, segments: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The horizontal free surface of ``volume_m3`` of liquid in a (tilted) container, in its frame.

    The surface is the world-horizontal plane that leaves ``volume_m3`` below it inside the cylinder
    (volume from :func:`sim.fluid.column_volume_m3`, the fluid model's closed form, inverted by bisection),
    clipped by the bottom and the rim planes, its boundary resampled to ``segments`` points by arc length
    (constant vertex count) and fanned from its centroid: vertices [1 + segments, 3] [m], faces
    [segments, 3]. ``None`` when there is no surface to draw (no liquid, or the container turned more than
    ~87 deg from upright).
    """
    from sim.fluid import column_volume_m3

    r_m, h_m = container.inner_radius_m, container.inner_height_m
    up = container.pose.rotation.T @ np.array([0.0, 0.0, 1.0])  # world up in the container frame
    if volume_m3 <= 1e-9 or up[2] < 0.05:
        return None
    s = float(np.hypot(up[0], up[1]))
    psi = math.atan2(up[1], up[0]) if s > 1e-12 else 0.0
    tan_tilt = s / float(up[2])
    # plane z = offset + x' tan_tilt, x' = -(x cos psi + y sin psi): the side away from "up" rises
    lo, hi = -r_m * tan_tilt, h_m + r_m * tan_tilt
    capacity = column_volume_m3(r_m, h_m, tan_tilt, hi)
    target_m3 = min(volume_m3, capacity)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if column_volume_m3(r_m, h_m, tan_tilt, mid) < target_m3:
            lo = mid
        else:
            hi = mid
    offset = 0.5 * (lo + hi)
    phi = np.arange(4 * segments) * (2 * np.pi / (4 * segments))
    x, y = r_m * np.cos(phi), r_m * np.sin(phi)
    xp = -(x * math.cos(psi) + y * math.sin(psi))
    poly = np.stack([x, y, offset + tan_tilt * xp], axis=1)
    poly = _clip_z(_clip_z(poly, 0.0, +1.0), h_m, -1.0)
    if len(poly) < 3:
        return None
    ring = _resample_closed(poly, segments)
    vertices = np.vstack([ring.mean(axis=0), ring])
    i = np.arange(segments)
    faces = np.stack([np.zeros(segments, int), 1 + i, 1 + (i + 1) % segments], axis=1)
    return vertices, faces


def _clip_z(poly: np.ndarray, z0: float, sign: float) -> np.ndarray:
    """Sutherland-Hodgman: keep the part of the closed polygon [N, 3] with ``sign * (z - z0) >= 0``."""
    out = []
    n = len(poly)
    for k in range(n):
        a, b = poly[k], poly[(k + 1) % n]
        da, db = sign * (a[2] - z0), sign * (b[2] - z0)
        if da >= 0:
            out.append(a)
        if (da >= 0) != (db >= 0):
            out.append(a + (b - a) * (da / (da - db)))
    return np.array(out).reshape(-1, 3)


def _resample_closed(poly: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced by arc length along the closed polygon [M, 3]."""
    closed = np.vstack([poly, poly[:1]])
    seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(n) * (cum[-1] / n)
    return np.stack([np.interp(t, cum, closed[:, j]) for j in range(3)], axis=1)


def box_local_mesh(box: Box) -> tuple[np.ndarray, np.ndarray]:
    """A closed box centred at the origin of its frame: vertices [8, 3] [m], faces [12, 3] (outward)."""
    half = np.asarray(box.half_extents_m, float)
    if half.shape != (3,) or not np.all(half > 0):
        raise ValueError(f"box {box.name!r}: half_extents_m must be 3 positive values, got {box.half_extents_m}")
    vertices, faces = _unit_box()
    return vertices * half, faces


@functools.cache
def _unit_box() -> tuple[np.ndarray, np.ndarray]:
    """trimesh's box of half extents 1 (vertices [8, 3], faces [12, 3]); scaled per box (read-only copies)."""
    import trimesh

    mesh = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    vertices, faces = np.asarray(mesh.vertices, float).copy(), np.asarray(mesh.faces, np.int64).copy()
    vertices.flags.writeable = False
    faces.flags.writeable = False
    return vertices, faces


def table_world_mesh(state: SceneState, half_size_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The table top: a square [4, 3] at ``table_z_m`` centred under the target, faces [2, 3]."""
    cx, cy = state.target.pose.position_m[:2]
    s = half_size_m
    z = state.table_z_m
    vertices = np.array([[cx - s, cy - s, z], [cx + s, cy - s, z], [cx + s, cy + s, z], [cx - s, cy + s, z]])
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])


# ---------------------------------------------------------------------------------------------------------
# Scene -> parts
# ---------------------------------------------------------------------------------------------------------

_PARKED_CONTAINER = Container(
    name="parked",
    pose=Pose(np.zeros(3), np.eye(3)),
    inner_radius_m=0.04,
    inner_height_m=0.1,
    wall_thickness_m=0.002,
    material="glass",
)


def _placed(pose: Pose, local_m: np.ndarray, parked: bool) -> np.ndarray:
    world = pose.to_world(local_m)
    return world + PARK_OFFSET_M if parked else world


def scene_parts(state: SceneState, layout: MeshLayout, source_material: str | None = None) -> list[MeshPart]:
    """All parts of ``state`` in the fixed order and vertex counts of ``layout``.

    Order: ``table``, ``target``, ``liquid``, ``source``, ``source_liquid``, ``gripper0`` ..
    ``gripper{N-1}``. A missing source container is parked with a default shape and ``source_material``
    (default: ``glass``). Raises ``ValueError`` when the state has more gripper boxes than the layout has
    slots.
    """
    if len(state.gripper) > layout.num_gripper_slots:
        raise ValueError(
            f"frame {state.frame}: {len(state.gripper)} gripper boxes but the mesh layout has "
            f"{layout.num_gripper_slots} slots (build the layout with MeshLayout.for_state)"
        )
    seg = layout.segments
    parts: list[MeshPart] = []

    tv, tf = table_world_mesh(state, layout.table_half_size_m)
    parts.append(MeshPart("table", "table", tv, tf, layout.table_material, TABLE_THICKNESS_M))

    target = state.target
    cv, cf = container_local_mesh(target, seg)
    parts.append(
        MeshPart("target", "target", _placed(target.pose, cv, False), cf, target.material, target.wall_thickness_m)
    )

    liquid = state.liquid
    empty = liquid.level_m < MIN_LEVEL_M
    level = Liquid(max(liquid.level_m, MIN_LEVEL_M), liquid.material, liquid.surface_normal)
    lv, lf = liquid_local_mesh(target, level, seg)
    parts.append(
        MeshPart("liquid", "liquid", _placed(target.pose, lv, empty), lf, liquid.material, LIQUID_THICKNESS_M, empty)
    )

    source = state.source
    parked = source is None
    shape = _PARKED_CONTAINER if source is None else source
    material = shape.material if source is not None else (source_material or _PARKED_CONTAINER.material)
    sv, sf = container_local_mesh(shape, seg)
    parts.append(
        MeshPart("source", "source", _placed(shape.pose, sv, parked), sf, material, shape.wall_thickness_m, parked)
    )

    surface = None
    if source is not None:
        surface = source_liquid_local_mesh(source, state.source_liquid_volume_ml * 1e-6, seg)
    parked = surface is None
    if surface is None:  # a parked stand-in with the same vertex count
        surface = liquid_local_mesh(_PARKED_CONTAINER, Liquid(0.05, "water"), seg)
    pose = _PARKED_CONTAINER.pose if source is None else source.pose
    parts.append(
        MeshPart(
            "source_liquid",
            "source_liquid",
            _placed(pose, surface[0], parked),
            surface[1],
            liquid.material,  # the scene state has one liquid: the source holds what the target receives
            LIQUID_THICKNESS_M,
            parked,
        )
    )

    for k in range(layout.num_gripper_slots):
        parked = k >= len(state.gripper)
        box = state.gripper[k] if not parked else Box("parked", Pose(np.zeros(3), np.eye(3)), np.full(3, 0.01), "")
        bv, bf = box_local_mesh(box)
        mat = box.material if not parked else "aluminium"
        parts.append(MeshPart(f"gripper{k}", "gripper", _placed(box.pose, bv, parked), bf, mat, 0.005, parked))
    return parts


def ray_crossings(
    origins_m: np.ndarray, directions: np.ndarray, max_t_m: np.ndarray, part: MeshPart
) -> tuple[np.ndarray, np.ndarray]:
    """Every crossing of rays with a part's triangles (Moller-Trumbore, all pairs at once).

    Args:
        origins_m: float64 [R, 3] ray origins [m]; directions: [R, 3] unit vectors; max_t_m: [R] length [m].
        part: the mesh.

    Returns:
        ``(ray_index [H], cos_incidence [H])``: one entry per triangle crossed at ``0 < t < max_t`` (a ray
        through a shared edge or vertex counts once per ray and part), ``|cos|`` of the angle to the face.
    """
    tri = part.vertices_m[part.faces]  # [F, 3, 3]
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = np.asarray(directions, dtype=np.float64)
    o = np.asarray(origins_m, dtype=np.float64)
    pvec = np.cross(d[:, None, :], e2[None])  # [R, F, 3]
    det = np.einsum("rfk,fk->rf", pvec, e1)
    ok = np.abs(det) > 1e-15
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = o[:, None, :] - tri[None, :, 0]
    u = np.einsum("rfk,rfk->rf", tvec, pvec) * inv
    qvec = np.cross(tvec, e1[None])
    v = np.einsum("rk,rfk->rf", d, qvec) * inv
    t = np.einsum("fk,rfk->rf", e2, qvec) * inv
    eps = 1e-9
    hit = ok & (u >= -eps) & (v >= -eps) & (u + v <= 1 + eps) & (t > 0) & (t < np.asarray(max_t_m)[:, None])
    rays, faces = np.nonzero(hit)
    if rays.size == 0:
        return rays, np.zeros(0)
    normal = np.cross(e1[faces], e2[faces])
    cos = np.abs(np.einsum("hk,hk->h", d[rays], normal)) / np.linalg.norm(normal, axis=1)
    # one crossing per distinct hit distance (a shared edge/vertex is found by several triangles)
    key = np.round(t[rays, faces] * 1e7).astype(np.int64)
    _, first = np.unique(np.stack([rays, key], axis=1), axis=0, return_index=True)
    return rays[first], cos[first]


def write_ply(part: MeshPart, path: str | Path) -> Path:
    """Write ``part`` as a binary PLY triangle mesh (vertices in metres, world frame); returns the path."""
    import trimesh

    mesh = trimesh.Trimesh(vertices=part.vertices_m, faces=part.faces, process=False)
    path = Path(path)
    path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="binary"))
    return path
