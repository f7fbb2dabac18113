"""SceneState: everything the echo synthesizers need to know about one radar frame of a pouring scene.

World frame: metres, z up, the table top at z = 0. Rotations are 3x3 matrices whose columns are the body's
axes in world coordinates. The radar's own frame: x along the receive array (RX0 -> RX3), z along the
boresight (pointing down into the target container for the nominal mount), y = z cross x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Pose:
    """Position [m] (3,) and rotation (3, 3) of a body in the world frame."""

    position_m: np.ndarray
    rotation: np.ndarray

    def to_world(self, points_local_m: np.ndarray) -> np.ndarray:
        """Transform points [..., 3] from the body frame to the world frame."""
        return points_local_m @ self.rotation.T + self.position_m

    def to_local(self, points_world_m: np.ndarray) -> np.ndarray:
        """Transform points [..., 3] from the world frame to the body frame."""
        return (points_world_m - self.position_m) @ self.rotation


@dataclass(frozen=True)
class Container:
    """An open cylindrical container.

    ``pose`` is at the centre of the inner bottom, its z axis along the container's axis (towards the
    opening). Dimensions are inner radius, inner height (bottom to rim) and wall thickness [m]; ``material``
    is a name of ``sim.materials`` (glass, pet, pp, aluminium, ...).
    """

    name: str
    pose: Pose
    inner_radius_m: float
    inner_height_m: float
    wall_thickness_m: float
    material: str


@dataclass(frozen=True)
class Box:
    """A box-shaped reflector (gripper finger, palm, arm link): centre pose and half extents [m] (3,)."""

    name: str
    pose: Pose
    half_extents_m: np.ndarray
    material: str


@dataclass(frozen=True)
class Liquid:
    """The liquid in the target container.

    ``level_m`` above the inner bottom; ``surface_normal`` (3,) unit vector in the world frame (tilted by
    slosh); ``roughness_rms_m`` the surface's rms height; ``velocity_m_per_s`` the level's rate of change;
    ``material`` a liquid name of ``sim.materials`` (water, milk, juice, oil).
    """

    level_m: float
    material: str
    surface_normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    roughness_rms_m: float = 0.0
    velocity_m_per_s: float = 0.0


@dataclass(frozen=True)
class Stream:
    """The falling stream: centre-line points [P, 3] (world, from the lip down to the surface) and radii [P]."""

    points_m: np.ndarray
    radii_m: np.ndarray

    @staticmethod
    def empty() -> Stream:
        return Stream(np.zeros((0, 3)), np.zeros(0))


@dataclass(frozen=True)
class Truth:
    """Ground truth of the frame: level [cm] above the inner bottom, volume [ml], pouring flag; ``spilled_ml``
    is the volume lost so far (stream landing outside the opening, overflow over the rim)."""

    level_cm: float
    volume_ml: float
    pouring: bool
    spilled_ml: float = 0.0


@dataclass(frozen=True)
class SceneState:
    """One radar frame's view of the scene (see module docstring for frames and units)."""

    frame: int
    time_s: float
    radar: Pose
    target: Container
    liquid: Liquid
    table_z_m: float
    source: Container | None
    source_liquid_volume_ml: float
    gripper: tuple[Box, ...]
    stream: Stream
    truth: Truth

    @property
    def radar_height_m(self) -> float:
        """Distance from the radar to the target's inner bottom along the world z axis [m]."""
        return float(self.radar.position_m[2] - self.target.pose.position_m[2])
