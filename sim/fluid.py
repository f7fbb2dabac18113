"""Analytic, mass-conserving pouring model (no MuJoCo needed).

Source (a tilted open cylinder, inner radius R, inner height H, tilt theta of its axis from the vertical):

* The liquid in the container frame (axis z', bottom at z' = 0, x' towards the pouring side) fills every
  vertical column up to the tilted plane ``z' = a + x' tan(theta)``; the held volume is
  ``V(a, theta) = integral_{-R}^{R} 2 sqrt(R^2 - x^2) clip(a + x tan(theta), 0, H) dx``, in closed form.
* The most the container holds at a tilt is ``V_lip(theta)`` with the plane through the lowest rim point (the
  lip), ``a = H - R tan(theta)``. While ``tan(theta) <= H / (2R)`` this is ``pi R^2 (H - R tan(theta))``,
  so in the slow-tilt limit the outflow is ``q = pi R^3 sec^2(theta) dtheta/dt``; pouring starts where
  ``V_lip(theta)`` equals the initial volume (``tan(theta) = (H - h0) / R`` for a fill h0 >= H/2).
* Liquid above ``V_lip`` stands above the lip by a head ``d = (V - V_lip) / A_s`` (A_s the free-surface
  area) and leaves as a weir: ``q = C_d integral_0^d W(z) sqrt(2 g (d - z)) dz`` with ``W(z)`` the width
  of the elliptical rim opening at height z above the lip, ``C_d ~ 0.6``.

Stream: every emitted parcel leaves the lip horizontally along the pouring direction with the weir-crest
speed ``sqrt(2 g d / 3)`` and falls ballistically; its radius follows from continuity,
``r = sqrt(q / (pi |v|))``. Its volume enters the target when it reaches the target's surface (free-fall
delay), so ``volume out of source = in flight + in target (+ spilled)`` holds exactly at every step.

Target: the mean level is the volume over the cross-section. Two sloshing modes of a cylinder (the first
axisymmetric J0 mode, which moves the surface on the axis, and the first antisymmetric J1 mode, which tilts
it) are linear oscillators with the potential-flow frequencies ``omega^2 = g k tanh(k h)`` and a boundary-
layer damping ratio ``zeta ~ sqrt(nu) / (R^(3/4) g^(1/4))``, forced by the fluctuating part of the stream's
momentum flux at its impact point. The surface roughness (rms height) relaxes towards a value driven by the
stream's impact power and decays after the pour. The slosh forcing and roughness gains are phenomenological
(chosen to give sub-millimetre slosh and 0.3-1 mm ripple during a typical pour), not derived.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

G_M_PER_S2 = 9.80665
DISCHARGE_COEFF = 0.6

# zeros used by the sloshing modes: J1'(x) = 0 first root (antisymmetric mode), J1(x) = 0 first root
# (axisymmetric J0 mode, J0'(x) = -J1(x))
_J1P_ROOT = 1.8411837813
_J1_ROOT = 3.8317059702
_J0_AT_J1_ROOT = -0.4027593957  # J0(3.8317...)
_J1_AT_J1P_ROOT = 0.5818652242  # J1(1.8411...)


@dataclass(frozen=True)
class LiquidProps:
    """Bulk properties of a liquid: density [kg/m^3], kinematic viscosity [m^2/s], and the phenomenological
    slosh-forcing and roughness gains (dimensionless, 1 for water)."""

    name: str
    density_kg_m3: float
    kinematic_viscosity_m2_s: float
    slosh_gain: float = 1.0
    roughness_gain: float = 1.0


LIQUIDS: dict[str, LiquidProps] = {
    "water": LiquidProps("water", 998.0, 1.0e-6),
    "milk": LiquidProps("milk", 1030.0, 2.0e-6, 0.9, 0.8),
    "juice": LiquidProps("juice", 1045.0, 1.5e-6, 0.95, 0.9),
    "oil": LiquidProps("oil", 918.0, 6.0e-5, 0.6, 0.4),
}


def liquid_props(name: str) -> LiquidProps:
    try:
        return LIQUIDS[name]
    except KeyError:
        raise KeyError(f"unknown liquid {name!r}; known: {', '.join(LIQUIDS)}") from None


# ---------------------------------------------------------------------------------------------------------
# Geometry of the tilted cylinder
# ---------------------------------------------------------------------------------------------------------


def _chord_integrals(r: float, x: float) -> tuple[float, float]:
    """S(x) = int sqrt(r^2-x^2) dx and T(x) = int x sqrt(r^2-x^2) dx (antiderivatives), x in [-r, r]."""
    x = min(max(x, -r), r)
    s = math.sqrt(max(r * r - x * x, 0.0))
    return 0.5 * (x * s + r * r * math.asin(x / r)), -(s**3) / 3.0


def column_volume_m3(radius_m: float, height_m: float, tan_tilt: float, offset_m: float) -> float:
    """Volume [m^3] below the plane ``z' = offset + x' tan_tilt`` inside an upright cylinder (container frame).

    Closed form of ``int_{-R}^{R} 2 sqrt(R^2 - x^2) clip(offset + x tan_tilt, 0, H) dx``.
    """
    r, h, m, a = radius_m, height_m, tan_tilt, offset_m
    if m <= 1e-12:
        return math.pi * r * r * min(max(a, 0.0), h)
    x0 = -a / m  # plane meets the bottom
    x1 = (h - a) / m  # plane meets the top
    total = 0.0
    lo, hi = max(x0, -r), min(x1, r)
    if hi > lo:
        s_hi, t_hi = _chord_integrals(r, hi)
        s_lo, t_lo = _chord_integrals(r, lo)
        total += 2.0 * (a * (s_hi - s_lo) + m * (t_hi - t_lo))
    lo = max(x1, -r)
    if r > lo:
        s_hi, _ = _chord_integrals(r, r)
        s_lo, _ = _chord_integrals(r, lo)
        total += 2.0 * h * (s_hi - s_lo)
    return total


def lip_volume_m3(radius_m: float, height_m: float, tilt_rad: float) -> float:
    """Largest volume [m^3] a cylinder tilted by ``tilt_rad`` from the vertical holds (plane through the lip)."""
    if tilt_rad <= 0.0:
        return math.pi * radius_m**2 * height_m
    if tilt_rad >= math.pi / 2:
        return 0.0
    m = math.tan(tilt_rad)
    return column_volume_m3(radius_m, height_m, m, height_m - radius_m * m)


def surface_area_m2(radius_m: float, height_m: float, tilt_rad: float) -> float:
    """Area [m^2] of the horizontal free surface through the lip of the tilted cylinder.

    The projection on the container's bottom disc is the part with ``a + x tan > 0`` (a disc segment); the
    true (tilted-plane) area is that over ``cos(theta)``.
    """
    r = radius_m
    if tilt_rad <= 0.0:
        return math.pi * r * r
    if tilt_rad >= math.pi / 2:
        tilt_rad = math.pi / 2 - 1e-6
    m = math.tan(tilt_rad)
    a = height_m - r * m
    x0 = max(-a / m, -r)  # plane enters the bottom at x0; no top crossing for x < r
    s_hi, _ = _chord_integrals(r, r)
    s_lo, _ = _chord_integrals(r, x0)
    return 2.0 * (s_hi - s_lo) / math.cos(tilt_rad)


def onset_angle_rad(radius_m: float, height_m: float, volume_m3: float) -> float:
    """Tilt [rad] at which a held ``volume_m3`` first reaches the lip (bisection on ``lip_volume_m3``)."""
    full = math.pi * radius_m**2 * height_m
    if volume_m3 >= full:
        return 0.0
    if volume_m3 <= 0.0:
        return math.pi / 2
    lo, hi = 0.0, math.pi / 2
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if lip_volume_m3(radius_m, height_m, mid) > volume_m3:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


# Gauss-Jacobi nodes on [0, 1] for the weight sqrt(u (1 - u)), via Gauss-Chebyshev of the second kind.
_N_WEIR = 12
_k = np.arange(1, _N_WEIR + 1)
_WEIR_U = 0.5 * (1.0 + np.cos(_k * np.pi / (_N_WEIR + 1)))
_WEIR_W = 0.25 * np.pi / (_N_WEIR + 1) * np.sin(_k * np.pi / (_N_WEIR + 1)) ** 2
_WEIR_U_LIST = [float(u) for u in _WEIR_U]
_WEIR_W_LIST = [float(w) for w in _WEIR_W]


def weir_flow_m3_per_s(
    radius_m: float, tilt_rad: float, head_m: float, discharge_coeff: float = DISCHARGE_COEFF
) -> float:
    """Outflow [m^3/s] over the lip of a cylinder tilted by ``tilt_rad`` with the surface ``head_m`` above the lip.

    ``q = C_d int_0^d W(z) sqrt(2 g (d - z)) dz``, ``W(z) = 2 R sin(phi)``, ``cos(phi) = 1 - z / (R sin theta)``
    (the rim is a circle; its points at angle phi from the lip are ``R sin(theta) (1 - cos phi)`` above it).
    Substituting z = d u leaves ``2 sqrt(R / s) sqrt(2 - d u / (R s))`` times the weight sqrt(u (1-u)), which
    12-point Gauss quadrature integrates to well below 0.1 %.
    """
    if head_m <= 0.0:
        return 0.0
    s = math.sin(min(max(tilt_rad, 1e-6), math.pi / 2))
    rs = radius_m * s
    acc = 0.0
    for u, w in zip(_WEIR_U_LIST, _WEIR_W_LIST, strict=True):
        acc += w * math.sqrt(max(2.0 - head_m * u / rs, 0.0))
    return discharge_coeff * math.sqrt(2.0 * G_M_PER_S2) * head_m * head_m * 2.0 * math.sqrt(radius_m / s) * acc


# ---------------------------------------------------------------------------------------------------------
# Source: held volume and outflow
# ---------------------------------------------------------------------------------------------------------


class SourceFlow:
    """The source container's liquid: ``step(dt, tilt)`` returns the volume [m^3] that left over the lip."""

    def __init__(self, radius_m: float, height_m: float, volume_m3: float, discharge_coeff: float = DISCHARGE_COEFF):
        self.radius_m = radius_m
        self.height_m = height_m
        self.volume_m3 = float(volume_m3)
        self.discharge_coeff = discharge_coeff
        self.head_m = 0.0
        self.flow_m3_per_s = 0.0

    def step(self, dt_s: float, tilt_rad: float) -> float:
        """Advance by ``dt_s`` at tilt ``tilt_rad``; returns the volume that left [m^3] (>= 0)."""
        hold = lip_volume_m3(self.radius_m, self.height_m, tilt_rad)
        excess = self.volume_m3 - hold
        if excess <= 0.0:
            self.head_m = 0.0
            self.flow_m3_per_s = 0.0
            return 0.0
        area = surface_area_m2(self.radius_m, self.height_m, tilt_rad)
        self.head_m = excess / area
        q = weir_flow_m3_per_s(self.radius_m, tilt_rad, self.head_m, self.discharge_coeff)
        out = min(q * dt_s, excess) if tilt_rad < math.pi / 2 else min(q * dt_s, self.volume_m3)
        out = min(out, self.volume_m3)
        self.volume_m3 -= out
        self.flow_m3_per_s = out / dt_s
        return out


# ---------------------------------------------------------------------------------------------------------
# Stream
# ---------------------------------------------------------------------------------------------------------


@dataclass
class Parcel:
    """One time step's worth of outflow in free fall."""

    t_emit_s: float
    origin_m: tuple[float, float, float]
    velocity_m_per_s: tuple[float, float, float]
    flow_m3_per_s: float
    volume_m3: float
    t_arrive_s: float
    landing_m: tuple[float, float, float]


def fall_time_s(drop_m: float, vz0_m_per_s: float = 0.0) -> float:
    """Time [s] to fall ``drop_m`` (>0 downwards) starting with vertical velocity ``vz0`` (up positive)."""
    if drop_m <= 0.0:
        return 0.0
    return (vz0_m_per_s + math.sqrt(vz0_m_per_s**2 + 2.0 * G_M_PER_S2 * drop_m)) / G_M_PER_S2


def crest_speed_m_per_s(head_m: float) -> float:
    """Horizontal speed [m/s] of the liquid leaving a weir with head ``head_m`` (critical flow, depth 2d/3)."""
    return math.sqrt(2.0 * G_M_PER_S2 * max(head_m, 0.0) / 3.0)


def ballistic_stream(
    origin_m: np.ndarray, velocity_m_per_s: np.ndarray, flow_m3_per_s: float, surface_z_m: float, n_points: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Steady stream from the lip to the plane ``z = surface_z_m``: centre-line points [n, 3] (world, m) and
    radii [n] (m) from continuity ``r = sqrt(q / (pi |v|))``."""
    origin_m = np.asarray(origin_m, float)
    v0 = np.asarray(velocity_m_per_s, float)
    t_end = fall_time_s(origin_m[2] - surface_z_m, v0[2])
    t = np.linspace(0.0, t_end, n_points)
    pts = origin_m + v0 * t[:, None]
    pts[:, 2] -= 0.5 * G_M_PER_S2 * t**2
    speed = np.hypot(np.hypot(v0[0], v0[1]), v0[2] - G_M_PER_S2 * t)
    radii = np.sqrt(flow_m3_per_s / (np.pi * np.maximum(speed, 1e-3)))
    return pts, radii


# ---------------------------------------------------------------------------------------------------------
# Target: level, slosh, roughness
# ---------------------------------------------------------------------------------------------------------


def slosh_frequency_rad_s(radius_m: float, depth_m: float, mode_root: float) -> float:
    """``omega = sqrt(g k tanh(k h))`` for the mode with wavenumber ``k = root / R`` [rad/s]."""
    k = mode_root / radius_m
    return math.sqrt(G_M_PER_S2 * k * math.tanh(k * max(depth_m, 1e-4)))


def slosh_damping_ratio(radius_m: float, kinematic_viscosity_m2_s: float) -> float:
    """Boundary-layer damping ratio of the first modes in a clean cylinder (order-of-magnitude, ~0.005 water)."""
    return 0.8 * math.sqrt(kinematic_viscosity_m2_s) / (radius_m**0.75 * G_M_PER_S2**0.25)


class TargetLiquid:
    """Liquid in the target: volume, the two sloshing modes, surface roughness.

    ``slosh0_m`` is the axisymmetric mode's displacement of the surface on the axis [m] (volume-neutral),
    ``slosh1_m`` / ``slosh1_phase_rad`` the antisymmetric mode's wall amplitude and the azimuth of its rise,
    ``roughness_m`` the rms ripple height [m].
    """

    ROUGHNESS_FLOOR_M = 2e-5
    ROUGHNESS_MAX_M = 1.5e-3
    ROUGHNESS_GAIN_M_PER_SQRT_W = 2.4e-3  # 0.6 mm rms for the ~0.06 W impact of a 60 ml/s stream falling 10 cm
    ROUGHNESS_RISE_S = 0.08
    ROUGHNESS_DECAY_S = 0.6
    FORCE_FLUCTUATION = 0.02  # rms fluctuating share of the impact momentum flux that drives slosh
    FORCE_BANDWIDTH_HZ = 8.0

    def __init__(
        self, radius_m: float, height_m: float, volume_m3: float, liquid: LiquidProps, rng: np.random.Generator
    ):
        self.radius_m = radius_m
        self.height_m = height_m
        self.area_m2 = math.pi * radius_m**2
        self.volume_m3 = float(volume_m3)
        self.liquid = liquid
        self.rng = rng
        self.zeta = slosh_damping_ratio(radius_m, liquid.kinematic_viscosity_m2_s)
        self.slosh0_m = 0.0
        self.slosh0_v = 0.0
        self.slosh1_x = 0.0  # antisymmetric mode as two components (cos, sin of azimuth)
        self.slosh1_y = 0.0
        self.slosh1_vx = 0.0
        self.slosh1_vy = 0.0
        self.roughness_m = self.ROUGHNESS_FLOOR_M
        self.noise = 0.0
        self.spilled_m3 = 0.0
        self._depth_cached = -1.0
        self._dt_cached = -1.0
        self._ou = (0.0, 1.0)
        self._rough_k = (1.0, 1.0)
        self._noise_block: list[float] = []
        self._noise_i = 0
        self._modes = (0.0, 1.0, 0.0, 1.0)

    def _update_modes(self, depth_m: float) -> None:
        """Frequencies [rad/s] and modal masses [kg] of the two modes at ``depth_m``.

        Axisymmetric: psi = J0(k0 r), int psi^2 dS = pi R^2 J0(k0 R)^2. Antisymmetric (wall amplitude):
        psi = J1(k1 r) / J1(k1 R) cos(phi), int psi^2 dS = pi R^2 (1 - 1 / (k1 R)^2) / 2. Modal mass
        ``rho int psi^2 dS / (k tanh(k h))`` (potential flow).
        """
        rho, r = self.liquid.density_kg_m3, self.radius_m
        k0, k1 = _J1_ROOT / r, _J1P_ROOT / r
        w0 = slosh_frequency_rad_s(r, depth_m, _J1_ROOT)
        w1 = slosh_frequency_rad_s(r, depth_m, _J1P_ROOT)
        m0 = rho * self.area_m2 * _J0_AT_J1_ROOT**2 / (k0 * math.tanh(k0 * depth_m))
        m1 = rho * self.area_m2 * 0.5 * (1.0 - 1.0 / _J1P_ROOT**2) / (k1 * math.tanh(k1 * depth_m))
        self._depth_cached = depth_m
        self._modes = (w0, m0, w1, m1)

    @property
    def mean_level_m(self) -> float:
        return self.volume_m3 / self.area_m2

    @property
    def slosh1_m(self) -> float:
        return math.hypot(self.slosh1_x, self.slosh1_y)

    def centre_level_m(self) -> float:
        """Surface height on the axis [m] above the inner bottom (mean level plus the axisymmetric mode)."""
        return self.mean_level_m + self.slosh0_m

    def surface_normal(self) -> np.ndarray:
        """Unit normal (3,) of the surface at the axis, tilted by the antisymmetric mode (world frame)."""
        k1 = _J1P_ROOT / self.radius_m
        # J1(k r) / J1(k R) has slope k * 0.5 / J1(kR) at r = 0
        g = k1 * 0.5 / _J1_AT_J1P_ROOT
        n = np.array([-g * self.slosh1_x, -g * self.slosh1_y, 1.0])
        return n / np.linalg.norm(n)

    def step(
        self, dt_s: float, inflow_m3: float, impact_xy_m: tuple[float, float], impact_speed_m_per_s: float
    ) -> None:
        """Advance by ``dt_s`` with ``inflow_m3`` arriving at ``impact_xy_m`` (relative to the axis, world x, y)
        with vertical speed ``impact_speed_m_per_s``."""
        rho = self.liquid.density_kg_m3
        self.volume_m3 += inflow_m3
        capacity = self.area_m2 * self.height_m
        if self.volume_m3 > capacity:  # overflow over the rim
            self.spilled_m3 += self.volume_m3 - capacity
            self.volume_m3 = capacity
        depth = self.mean_level_m
        q = inflow_m3 / dt_s
        force = rho * q * impact_speed_m_per_s  # momentum flux [N]
        power = 0.5 * rho * q * impact_speed_m_per_s**2  # impact power [W]
        # band-limited unit-variance noise (Ornstein-Uhlenbeck) for the force fluctuation
        if dt_s != self._dt_cached:
            self._dt_cached = dt_s
            a = math.exp(-2.0 * math.pi * self.FORCE_BANDWIDTH_HZ * dt_s)
            self._ou = (a, math.sqrt(1.0 - a * a))
            self._rough_k = (
                1.0 - math.exp(-dt_s / self.ROUGHNESS_RISE_S),
                1.0 - math.exp(-dt_s / self.ROUGHNESS_DECAY_S),
            )
        if self._noise_i >= len(self._noise_block):
            self._noise_block = self.rng.standard_normal(1024).tolist()
            self._noise_i = 0
        self.noise = self._ou[0] * self.noise + self._ou[1] * self._noise_block[self._noise_i]
        self._noise_i += 1
        f = self.FORCE_FLUCTUATION * self.liquid.slosh_gain * force * self.noise
        ix, iy = impact_xy_m
        if depth > 1e-3:
            if depth != self._depth_cached:
                self._update_modes(depth)
            w0, m0, w1, m1 = self._modes
            if f != 0.0:
                r_imp = min(math.hypot(ix, iy), self.radius_m)
                psi0 = _bessel_j0(_J1_ROOT * r_imp / self.radius_m)
                psi1 = _bessel_j1(_J1P_ROOT * r_imp / self.radius_m) / _J1_AT_J1P_ROOT
                cx, cy = (ix / r_imp, iy / r_imp) if r_imp > 1e-9 else (0.0, 0.0)
                f0, f1x, f1y = -f * psi0 / m0, -f * psi1 * cx / m1, -f * psi1 * cy / m1
            else:
                f0 = f1x = f1y = 0.0
            z = self.zeta
            # semi-implicit Euler (symplectic): velocity first, then position
            self.slosh0_v += (f0 - 2 * z * w0 * self.slosh0_v - w0 * w0 * self.slosh0_m) * dt_s
            self.slosh0_m += self.slosh0_v * dt_s
            self.slosh1_vx += (f1x - 2 * z * w1 * self.slosh1_vx - w1 * w1 * self.slosh1_x) * dt_s
            self.slosh1_x += self.slosh1_vx * dt_s
            self.slosh1_vy += (f1y - 2 * z * w1 * self.slosh1_vy - w1 * w1 * self.slosh1_y) * dt_s
            self.slosh1_y += self.slosh1_vy * dt_s
        # roughness relaxes towards the impact-driven value (rise fast, decay slow)
        target = self.liquid.roughness_gain * self.ROUGHNESS_GAIN_M_PER_SQRT_W * math.sqrt(max(power, 0.0))
        target = min(max(target, self.ROUGHNESS_FLOOR_M), self.ROUGHNESS_MAX_M)
        k = self._rough_k[0] if target > self.roughness_m else self._rough_k[1]
        self.roughness_m += (target - self.roughness_m) * k


def _bessel_j0(x: float) -> float:
    """J0(x) for 0 <= x <= 4 (power series, error < 1e-9)."""
    term, total, k = 1.0, 1.0, 0
    q = -0.25 * x * x
    while abs(term) > 1e-12 and k < 40:
        k += 1
        term *= q / (k * k)
        total += term
    return total


def _bessel_j1(x: float) -> float:
    """J1(x) for 0 <= x <= 4 (power series, error < 1e-9)."""
    term = 0.5 * x
    total, k = term, 0
    q = -0.25 * x * x
    while abs(term) > 1e-12 and k < 40:
        k += 1
        term *= q / (k * (k + 1))
        total += term
    return total


# ---------------------------------------------------------------------------------------------------------
# The whole pour
# ---------------------------------------------------------------------------------------------------------


class PourFluid:
    """Source outflow -> falling parcels -> target, stepped with the physics.

    ``step(t, dt, tilt, lip, direction)`` takes the source's actual tilt [rad], its lip point (3,) [m, world]
    and the horizontal unit pouring direction (3,); ``target_axis_xy_m`` and ``target_bottom_z_m`` place the
    target. Volumes: ``source.volume_m3``, ``in_flight_m3``, ``target.volume_m3``, ``target.spilled_m3``
    (parcels landing outside the target's opening) always sum to the initial total.
    """

    def __init__(
        self,
        source: SourceFlow | None,
        target: TargetLiquid,
        target_axis_xy_m: tuple[float, float],
        target_bottom_z_m: float,
    ) -> None:
        self.source = source
        self.target = target
        self.axis_xy = target_axis_xy_m
        self.bottom_z = target_bottom_z_m
        self.parcels: deque[Parcel] = deque()
        self.emitted_m3 = 0.0
        self.arrived_m3 = 0.0

    @property
    def in_flight_m3(self) -> float:
        return sum(p.volume_m3 for p in self.parcels)

    @property
    def surface_z_m(self) -> float:
        return self.bottom_z + self.target.mean_level_m

    def step(self, t_s: float, dt_s: float, tilt_rad: float, lip_m, direction) -> None:
        """Advance from ``t_s`` to ``t_s + dt_s``; ``lip_m`` (x, y, z) world [m], ``direction`` (dx, dy) unit."""
        t_end = t_s + dt_s
        if self.source is not None:
            out = self.source.step(dt_s, tilt_rad)
            if out > 0.0:
                v = crest_speed_m_per_s(self.source.head_m)
                vel = (float(direction[0]) * v, float(direction[1]) * v, 0.0)
                origin = (float(lip_m[0]), float(lip_m[1]), float(lip_m[2]))
                t_fall = fall_time_s(origin[2] - self.surface_z_m, 0.0)
                t_emit = t_s + 0.5 * dt_s
                landing = (origin[0] + vel[0] * t_fall, origin[1] + vel[1] * t_fall, self.surface_z_m)
                self.parcels.append(
                    Parcel(t_emit, origin, vel, self.source.flow_m3_per_s, out, t_emit + t_fall, landing)
                )
                self.emitted_m3 += out
        arrived = 0.0
        spilled = 0.0
        impact_xy = (0.0, 0.0)
        impact_v = 0.0
        while self.parcels and self.parcels[0].t_arrive_s <= t_end:
            p = self.parcels.popleft()
            dx, dy = p.landing_m[0] - self.axis_xy[0], p.landing_m[1] - self.axis_xy[1]
            if math.hypot(dx, dy) > self.target.radius_m:
                spilled += p.volume_m3
                continue
            arrived += p.volume_m3
            impact_xy = (dx, dy)
            impact_v = G_M_PER_S2 * (p.t_arrive_s - p.t_emit_s)
        self.arrived_m3 += arrived
        self.target.spilled_m3 += spilled
        self.target.step(dt_s, arrived, impact_xy, impact_v)

    def stream(self, t_s: float, max_points: int = 24) -> tuple[np.ndarray, np.ndarray]:
        """Parcels in flight at ``t_s`` as stream points [P, 3] (lip first, world m) and radii [P] (m)."""
        n = len(self.parcels)
        if n == 0:
            return np.zeros((0, 3)), np.zeros(0)
        idx = np.unique(np.linspace(n - 1, 0, min(n, max_points)).round().astype(int))[::-1]
        pts = np.empty((idx.size, 3))
        radii = np.empty(idx.size)
        for j, i in enumerate(idx):
            p = self.parcels[int(i)]
            tau = min(max(t_s - p.t_emit_s, 0.0), p.t_arrive_s - p.t_emit_s)
            pts[j, 0] = p.origin_m[0] + p.velocity_m_per_s[0] * tau
            pts[j, 1] = p.origin_m[1] + p.velocity_m_per_s[1] * tau
            pts[j, 2] = p.origin_m[2] - 0.5 * G_M_PER_S2 * tau * tau
            speed = math.hypot(math.hypot(p.velocity_m_per_s[0], p.velocity_m_per_s[1]), G_M_PER_S2 * tau)
            radii[j] = math.sqrt(p.flow_m3_per_s / (math.pi * max(speed, 1e-3)))
        return pts, radii
