"""The analytic multipath synthesizer (the default): SceneState -> Echoes -> ADC, every term physical.

All amplitudes are voltage ratios received/transmitted for *isotropic* antennas at the centre wavelength
``lambda`` (the ISK patterns, TX power, IF filter, noise and quantization are applied by
:class:`sim.echo.adc.AdcSynthesis`). Friis/radar-equation normalisation: a point of radar cross-section
``sigma`` at range ``R`` gives ``sqrt(sigma) lambda / ((4 pi)^1.5 R^2)``; an infinite mirror at normal
distance ``h`` gives ``Gamma lambda / (4 pi 2h)`` (the image method: the radar's image is ``2h`` away).

Terms (``label``) and their sources:

- ``surface``: the liquid surface as a mirror (image method) with the liquid's normal-incidence
  reflection coefficient (:mod:`sim.materials`), the slosh tilt through the surface normal (the echo comes
  from the foot of the perpendicular, at distance ``h = n . (radar - surface point)``), and the coherent
  roughness factor ``exp(-8 (pi sigma_h / lambda)^2)`` (Ament 1953).
- ``surface_edge``: the finite opening. Physical optics (Kirchhoff) for a monostatic point source over a
  plane region, ``E = (jk Gamma / 2 pi) h * integral exp(-2jkR) / R^3 dA``, integrated by parts in polar
  coordinates about the foot point, is exactly ``Gamma [exp(-2jkh) / 2h - mean_phi h exp(-2jkR_b) / 2R_b^2]``
  to first order in ``1/(kR)``, ``R_b(phi)`` the distance to the boundary along azimuth ``phi``: the mirror
  term minus a ring of edge paths. The ring is sampled at ``ring_points`` azimuths (exact on axis, where
  all ``R_b`` are equal; a periodic trapezoid rule off axis). Mirror and ring sit ~2.7 mm apart in range
  here (within one 4.2 cm bin), so their beat across the sweep is the 3-9 dB Fresnel-zone ripple of
  ``physics.md``. The wall/surface corner return arrives at the same delay as this ring and is not
  modelled separately. With the foot point outside the opening (strong tilt) the mirror term is absent
  and near and far boundary crossings both contribute.
- ``surface_diffuse``: the power the rough surface removes from the coherent echo,
  ``(1 - rho_s^2) |a_mirror|^2``, of which a fraction ``diffuse_fraction`` (0.3 default: an assumed
  Kirchhoff/geometric-optics backscatter share for the mm-scale slopes of impact ripple) returns as
  ``diffuse_points`` Rayleigh-fading scatterers inside the first Fresnel zone ``sqrt(lambda h / 2)``.
- ``bottom``: the container bottom. When empty it is the first interface (mirror + edge ring, reflection
  of the bottom as a slab, :func:`sim.materials.slab_reflection_transmission`). Under liquid it is seen
  through the surface: ``Gamma_liquid/bottom (1 - Gamma_liquid^2) exp(-2 k0 n'' L)``, delayed by the optical
  depth ``n' L``, spread over the apparent depth ``L / n'``: water hides it beyond ~1.5 mm (0.16 mm power
  penetration), oil (``eps ~ 2.5``) shows it through.
  The edge factor of the on-axis disc is applied as a scalar at the centre frequency (one path).
- ``table_below``: the table seen through an empty container's bottom (slab transmission squared).
- ``rim``: the rounded top of the target's wall, a torus of minor radius ``t/2``: per unit length a
  high-frequency cylinder of echo width ``pi rho``, coherent around the ring on axis, i.e.
  ``sigma = 2 pi rho L^2 / lambda |Gamma|^2`` for ring length ``L`` (finite-cylinder PO, Knott,
  "Radar Cross Section", ch. 6); off axis the ring integral is ``J0(2 k a delta / R)`` (``delta`` the
  radar's distance from the axis): one path, or beyond J0's first zero the ring's two stationary points
  (within 15 % on axis, 3 dB off axis of a brute-force PO integral over the torus, tested). The rim's
  height irregularity (``rim_irregularity_m``) reduces it by the Ament factor.
- ``table``: the table top outside the container's shadow on it: physical optics of a plane with a hole,
  i.e. the edge ring at the shadow radius with a positive sign (same integration by parts as above).
- ``gripper``, ``source_wall``, ``source_bottom``: faceted reflectors whose strength follows their
  orientation. Flat faces near specular use the Fresnel-approximation PO integral about the foot of the
  perpendicular from the radar (``a = Gamma lambda / (4 pi 2h) F(nu_a) F(nu_b)``, Fresnel integrals over the
  face's extent; tested against a brute-force Kirchhoff integral: within 10 % near specular, 3 dB at 25 deg
  tilt): a face near the radar is a mirror while the specular point lies on it, and its echo collapses
  once that point leaves the face -- the specular flash. Oblique faces use the far-field plate
  ``Gamma A cos(theta) / (4 pi R^2) sinc(k a u_a) sinc(k b u_b)`` (discs ``2 J1(x)/x``) capped smoothly by the
  mirror limit ``Gamma lambda / (4 pi 2R)``. The source cup's cylindrical wall: geometric optics around
  the circumference (convex-mirror divergence) times the Fresnel integral along its length at the specular
  line (within 2 % of a brute-force Kirchhoff integral from broadside to 35 deg off, tested).
  Sizes: a metal palm face (6 x 6 cm or larger) facing the radar at 12-16 cm returns ``~lambda / (8 pi R)
  ~ 1e-3`` to ``2e-3`` (Fresnel ripple), 6-10 dB above a smooth water surface at 25-30 cm (``~5e-4`` with
  ``|Gamma| = 0.69``) and 15-30 dB above it while the pour roughens the surface; turned 25 deg away it is
  20 dB down. The PP source cup (a 2 mm slab, ``|Gamma| ~ 0.3``) flashes to about the surface echo when its
  bottom or wall faces the radar. That is the regime the paper reports (gripper/source returns exceeding
  the surface during the pour). In a given scenario the ISK pattern decides how much of it shows: 55-65 deg
  off boresight (pour-basic-v1's gripper) costs 12-20 dB two-way.
- ``stream``: the falling column, ``stream_points`` scatterers along it, each with mean cross-section
  ``|Gamma_w|^2 pi r^2`` (the disturbed column seen end-on; an order-of-magnitude assumption, ~30 dB below
  the surface) and Rayleigh fading redrawn every frame (the column's shape decorrelates in 20 ms at
  ~1 m/s); they move away from the radar at the free-fall speed ``sqrt(2 g dz)``.
- ``double``: radar -> facet -> liquid surface -> radar and the reverse order (same length, reciprocity):
  bistatic PO of the facet towards the radar's image in the surface (far-field plate, mirror-capped: an
  approximation not validated against a full integral), times ``Gamma_surface rho_s``; kept when the bounce
  point lies inside the opening. The antenna gains are corrected for the different departure and arrival
  directions. The cup's wall is not double-bounced (its bottom and the gripper faces are).

Motion: the surface paths carry the level rate (``-dh/dt``) and the stream its fall speed; other bodies are
treated as static within a frame (at < 0.1 m/s they move < 60 um during the 4 chirps).
Paths weaker than ``min_amplitude`` (1e-9, ~20 dB below the thermal noise after the 4096-sample FFT
gain) are dropped.
"""

from __future__ import annotations

import cmath
import math
from functools import lru_cache

import numpy as np
from scipy.special import fresnel, j0, j1

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S, G_M_PER_S2
from sim import materials as mat
from sim.echo.adc import AdcSynthesis
from sim.echo.base import Echoes
from sim.state import SceneState

_FOUR_PI = 4.0 * math.pi
_FOUR_PI_15 = _FOUR_PI**1.5
#: The six faces of a box: face axis index and sign (+x, -x, +y, -y, +z, -z).
_J0_FIRST_ZERO = 2.404825557695773
_FACE_I = np.array([0, 0, 1, 1, 2, 2])
_FACE_S = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])


@lru_cache(maxsize=64)
def _gamma_thick(material: str, freq_hz: float) -> complex:
    return complex(mat.normal_reflection(material, freq_hz))


@lru_cache(maxsize=64)
def _slab(material: str, thickness_m: float, freq_hz: float) -> tuple[complex, complex]:
    r, t = mat.slab_reflection_transmission(material, thickness_m, freq_hz)
    return complex(r), complex(t)


@lru_cache(maxsize=64)
def _eps(material: str, freq_hz: float) -> complex:
    return complex(mat.permittivity(material, freq_hz))


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row-wise norms [N] and unit vectors [N, 3]."""
    n = np.sqrt(np.einsum("ij,ij->i", v, v))
    return n, v / np.maximum(n, 1e-12)[:, None]


def _sinc(x: float) -> float:
    """sin(x) / x (unnormalised), 1 at 0."""
    return 1.0 if abs(x) < 1e-8 else math.sin(x) / x


def _fresnel_factor(nu1: float, nu2: float) -> complex:
    """Normalised 1-D Fresnel-zone integral ``[C(nu) - j S(nu)]_{nu1}^{nu2} / (1 - j)`` (1 for an infinite
    interval): the share of the mirror field an interval of the plane contributes."""
    s, c = fresnel(np.array((nu1, nu2)))
    return complex(float(c[1] - c[0]), -float(s[1] - s[0])) / (1.0 - 1j)


def _fresnel_factors(nu: list[float]) -> list[complex]:
    """:func:`_fresnel_factor` of consecutive pairs ``(nu[0], nu[1]), (nu[2], nu[3]), ...`` in one call."""
    s, c = fresnel(np.array(nu))
    s, c = s.tolist(), c.tolist()
    return [complex(c[i + 1] - c[i], -(s[i + 1] - s[i])) / (1.0 - 1j) for i in range(0, len(nu), 2)]


def _airy(x: float) -> float:
    """2 J1(x) / x, 1 at 0."""
    return 1.0 if abs(x) < 1e-6 else 2.0 * float(j1(x)) / x


def _cross(a, b) -> tuple[float, float, float]:
    """Cross product of two 3-vectors given as sequences of floats."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b) -> tuple[float, float, float]:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


class _Paths:
    """Accumulates the paths of one frame in Python lists (world-frame arrival points); the arrays are
    built once, by :meth:`AnalyticSynthesizer._finish` or the ``length_m``/``amp``/``point``/``vel``
    properties."""

    __slots__ = ("_len", "_amp", "_pt", "_vel", "label")

    def __init__(self) -> None:
        self._len: list[float] = []  # round-trip path length [m]
        self._amp: list[complex] = []
        self._pt: list[float] = []  # world points the paths arrive from, x, y, z flattened
        self._vel: list[float] = []
        self.label: list[str] = []

    @property
    def n(self) -> int:
        return len(self._len)

    def add1(self, length_m: float, amp: complex, point, vel: float, label: str) -> None:
        """One path (scalars; ``point`` three floats)."""
        self._len.append(length_m)
        self._amp.append(amp)
        self._pt.extend(point)
        self._vel.append(vel)
        self.label.append(label)

    def add(self, length_m, amp, point, vel, label: str) -> None:
        """Paths from arrays (or scalars broadcast to them): lengths [k], amplitudes [k], points [k, 3]."""
        length_m = np.atleast_1d(np.asarray(length_m, dtype=np.float64))
        k = length_m.shape[0]
        if k == 0:
            return
        self._len.extend(length_m.tolist())
        self._amp.extend(np.broadcast_to(np.asarray(amp, dtype=np.complex128), (k,)).tolist())
        self._pt.extend(np.broadcast_to(np.asarray(point, dtype=np.float64), (k, 3)).ravel().tolist())
        self._vel.extend(np.broadcast_to(np.asarray(vel, dtype=np.float64), (k,)).tolist())
        self.label.extend([label] * k)

    @property
    def length_m(self) -> np.ndarray:
        return np.array(self._len, dtype=np.float64)

    @property
    def amp(self) -> np.ndarray:
        return np.array(self._amp, dtype=np.complex128)

    @property
    def point(self) -> np.ndarray:
        return np.array(self._pt, dtype=np.float64).reshape(-1, 3)

    @property
    def vel(self) -> np.ndarray:
        return np.array(self._vel, dtype=np.float64)


class AnalyticSynthesizer:
    """Analytic multipath echo synthesizer (see the module docstring for every term and its source).

    Args:
        cfg: the radar waveform.
        ring_points: azimuth samples of each physical-optics edge ring (surface/bottom opening).
        rim, table: include the rim torus and the table's shadow-edge ring.
        stream_points: scatterers along the stream; ``diffuse_points``: fading scatterers of the rough
            surface's incoherent return; ``diffuse_fraction`` the share of the lost coherent power returned.
        rim_radius_m: rounding radius of the target's rim (default half the wall thickness).
        rim_irregularity_m: rms height variation of the rim around the circumference (0.2 mm assumed for a
            fire-polished glass): reduces the ring's coherence by the Ament factor.
        double_bounce: include radar -> facet -> surface -> radar paths.
        min_amplitude: drop paths weaker than this voltage ratio.
        **adc_options: passed to :class:`sim.echo.adc.AdcSynthesis` (noise figure, TX power, leakage, ...).

    ``echoes(state, rng=None)`` returns the paths; the fading terms draw from ``rng`` (default: a generator
    seeded with ``state.frame``, so ``echoes`` alone is reproducible). ``frame(state, rng)`` returns the
    complex64 ADC cube [chirps, rx, samples] in counts, drawing fading and noise from ``rng``.

    The per-frame geometry is scalar Python float math over the few bodies of the scene (cheaper than numpy
    on 3-vectors); the box faces' layout, the materials' coefficients and the static paths' signal are
    computed once per geometry.
    """

    name = "analytic"

    def __init__(
        self,
        cfg: RadarConfig,
        ring_points: int = 8,
        rim: bool = True,
        table: bool = True,
        stream_points: int = 6,
        diffuse_points: int = 3,
        diffuse_fraction: float = 0.3,
        rim_radius_m: float | None = None,
        rim_irregularity_m: float = 0.2e-3,
        double_bounce: bool = True,
        min_amplitude: float = 1e-9,
        **adc_options,
    ) -> None:
        self.config = cfg
        self.adc = AdcSynthesis(cfg, **adc_options)
        self.freq_hz = float(cfg.center_freq_hz)
        self.wavelength_m = C_M_PER_S / self.freq_hz
        self.k = 2.0 * math.pi / self.wavelength_m
        self.ring_points = int(ring_points)
        self.rim = bool(rim)
        self.table = bool(table)
        self.stream_points = int(stream_points)
        self.diffuse_points = int(diffuse_points)
        self.diffuse_fraction = float(diffuse_fraction)
        self.rim_radius_m = rim_radius_m
        self.double_bounce = bool(double_bounce)
        self.min_amplitude = float(min_amplitude)
        self.rim_irregularity_m = float(rim_irregularity_m)
        self._ring_phi = 2.0 * math.pi * np.arange(self.ring_points) / self.ring_points
        self._ring_cos = np.cos(self._ring_phi)
        self._ring_sin = np.sin(self._ring_phi)
        self._ring_cs = list(zip(self._ring_cos.tolist(), self._ring_sin.tolist(), strict=True))
        self._radar_rot = np.eye(3)
        self._static_cache_key: tuple | None = None
        self._facet_key: tuple | None = None
        self._facet_local: list = []
        self._static_cache_signal: np.ndarray | None = None

    # ---- building blocks -------------------------------------------------------------------------------
    def _mirror_amp(self, gamma: complex, h_m: float) -> complex:
        return gamma * self.wavelength_m / (_FOUR_PI * 2.0 * h_m)

    def _disc_po(
        self,
        paths: _Paths,
        r0,
        centre,
        normal,
        radius_m: float,
        gamma: complex,
        rate_m_per_s: float,
        label: str,
    ) -> tuple[float, tuple[float, float, float]] | None:
        """Mirror + PO edge ring of a plane disc (see module docstring); 3-vectors as float sequences.
        Returns (h, foot point) or None."""
        nx, ny, nz = normal
        h = nx * (r0[0] - centre[0]) + ny * (r0[1] - centre[1]) + nz * (r0[2] - centre[2])
        if h <= 1e-4:
            return None
        foot = (r0[0] - h * nx, r0[1] - h * ny, r0[2] - h * nz)
        dx, dy, dz = foot[0] - centre[0], foot[1] - centre[1], foot[2] - centre[2]
        dn = dx * nx + dy * ny + dz * nz
        dx, dy, dz = dx - dn * nx, dy - dn * ny, dz - dn * nz
        delta = math.sqrt(dx * dx + dy * dy + dz * dz)
        lam4pi = self.wavelength_m / _FOUR_PI
        if delta > 1e-9:
            e1 = (dx / delta, dy / delta, dz / delta)
        else:
            a = (1.0, 0.0, 0.0) if abs(nx) < 0.9 else (0.0, 1.0, 0.0)
            an = a[0] * nx + a[1] * ny + a[2] * nz
            e1 = (a[0] - an * nx, a[1] - an * ny, a[2] - an * nz)
            en = math.sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2])
            e1 = (e1[0] / en, e1[1] / en, e1[2] / en)
        e2 = _cross(normal, e1)
        if delta < radius_m:
            paths.add1(2.0 * h, self._mirror_amp(gamma, h), foot, rate_m_per_s, label)
        n = self.ring_points
        r2 = radius_m * radius_m
        hh = h * h
        coef = gamma * lam4pi * h
        edge = label + "_edge"
        outside = delta >= radius_m  # foot outside the disc: the near boundary crossings count too
        rings = ((-1.0, 1.0), (1.0, -1.0)) if outside else ((-1.0, 1.0),)
        for sign, root_sign in rings:
            c_sign = coef if sign > 0 else -coef
            for cphi, sphi in self._ring_cs:
                ds = delta * sphi
                disc = r2 - ds * ds
                if disc < 0:
                    continue
                rho = -delta * cphi + root_sign * math.sqrt(disc)
                if not rho > 0:
                    continue
                rb2 = hh + rho * rho
                rb = math.sqrt(rb2)
                wx = cphi * e1[0] + sphi * e2[0]
                wy = cphi * e1[1] + sphi * e2[1]
                wz = cphi * e1[2] + sphi * e2[2]
                paths.add1(
                    2.0 * rb,
                    c_sign / (2.0 * rb2) / n,
                    (foot[0] + rho * wx, foot[1] + rho * wy, foot[2] + rho * wz),
                    rate_m_per_s * h / rb,
                    edge,
                )
        return h, foot

    def _ring(
        self,
        paths: _Paths,
        r0: np.ndarray,
        centre: np.ndarray,
        axis: np.ndarray,
        radius_m: float,
        ring_amp_r2: complex,
        label: str,
    ) -> None:
        """A coherent ring of scatterers around ``axis`` (rim torus, table shadow edge).

        ``ring_amp_r2``: the whole ring's on-axis amplitude times R^2. Off axis (radar at lateral distance
        ``delta`` from the axis) the ring integral ``mean_phi exp(-2jk R(phi))`` with
        ``R = R0 - (a delta / R0) cos(phi)`` is ``exp(-2jk R0) J0(x)``, ``x = 2k a delta / R0``: one path at
        ``R0`` weighted ``J0(x)`` up to its first zero, beyond it the two stationary points of the ring (its
        nearest and farthest points, ``R0 -+ a delta / R0``) weighted ``sqrt(1 / (2 pi x)) exp(-+j pi/4)``
        (the asymptotic J0), each arriving from its own direction.
        """
        d = r0 - centre
        h = float(d @ axis)
        lat = d - h * axis
        delta = float(np.sqrt(lat @ lat))
        r0_dist = math.sqrt(h * h + radius_m * radius_m + delta * delta)
        amp = ring_amp_r2 / (r0_dist * r0_dist)
        shift = radius_m * delta / r0_dist
        x = 2.0 * self.k * shift
        if x < _J0_FIRST_ZERO:
            paths.add(2.0 * r0_dist, amp * float(j0(x)), centre, 0.0, label)
            return
        u = lat / delta
        w = math.sqrt(1.0 / (2.0 * math.pi * x))
        pts = np.stack([centre + radius_m * u, centre - radius_m * u])
        lengths = np.array([2.0 * (r0_dist - shift), 2.0 * (r0_dist + shift)])
        weights = np.array([w * np.exp(-0.25j * math.pi), w * np.exp(0.25j * math.pi)])
        paths.add(lengths, amp * weights, pts, 0.0, label)

    def _cylinder(self, paths: _Paths, r0, c_mid, s_ax, r_out: float, length: float, g_wall) -> None:
        """The source cup's outer wall, near-field PO of a finite cylinder (scalar math).

        Geometric optics around the circumference (the convex mirror's divergence: the reflected wave seems
        to come from ``d = h r / (r + 2h)`` behind the surface, so ``E = (1/h) sqrt(d / (d + h))`` per
        curved direction) times the Fresnel-zone integral along the axis over the wall's length (the
        flat direction; ``sqrt(1/2) F(nu1, nu2)``, 1/2 for an infinite line), at the specular line where the
        wall's normal points at the radar. Tested against a brute-force Kirchhoff integral over the wall.
        """
        dx, dy, dz = (float(r0[0] - c_mid[0]), float(r0[1] - c_mid[1]), float(r0[2] - c_mid[2]))
        ax, ay, az = float(s_ax[0]), float(s_ax[1]), float(s_ax[2])
        z_s = dx * ax + dy * ay + dz * az  # the radar's foot on the axis, from mid-height
        px, py, pz = dx - z_s * ax, dy - z_s * ay, dz - z_s * az  # axis -> radar, perpendicular
        pn = math.sqrt(px * px + py * py + pz * pz)
        if pn <= r_out:
            return
        h = pn - r_out
        d_conv = h * r_out / (r_out + 2.0 * h)
        scale = math.sqrt(2.0 * self.k / (math.pi * h))
        f_ax = _fresnel_factor((-0.5 * length - z_s) * scale, (0.5 * length - z_s) * scale)
        z_c = min(max(z_s, -0.5 * length), 0.5 * length)
        # the wall point nearest the specular line's foot, relative to c_mid
        qx = z_c * ax + r_out * px / pn
        qy = z_c * ay + r_out * py / pn
        qz = z_c * az + r_out * pz / pn
        d_near = math.sqrt((dx - qx) ** 2 + (dy - qy) ** 2 + (dz - qz) ** 2)
        field = (1.0 / h) * math.sqrt(d_conv / (d_conv + h)) * math.sqrt(0.5) * f_ax
        amp = g_wall * self.wavelength_m / _FOUR_PI * field * cmath.exp(2j * self.k * (d_near - h))
        if abs(amp) > self.min_amplitude:
            point = (float(c_mid[0] + qx), float(c_mid[1] + qy), float(c_mid[2] + qz))
            paths.add1(2.0 * d_near, complex(amp), point, 0.0, "source_wall")

    def _facets(self, state: SceneState, r0) -> list[tuple]:
        """World-frame facets of this frame that face the radar: the gripper boxes' six faces each (label
        ``gripper``), then the source's outer bottom (a disc, ``source_bottom``). Each is (centre, normal, t1,
        t2, len1, len2, gamma, is_disc, label, h) with 3-vectors as float tuples and ``h > 0`` the radar's
        height above the facet's plane (faces turned away return neither a single nor a double bounce); the
        boxes' local face layout is built once per gripper geometry."""
        boxes = state.gripper
        src = state.source
        key = tuple((b.name, b.half_extents_m.tobytes(), b.material) for b in boxes)
        if key != self._facet_key:
            self._facet_key = key
            layout = []
            for b in boxes:
                e = [float(x) for x in b.half_extents_m]
                g = _gamma_thick(b.material, self.freq_hz)
                faces = []
                for fi in range(6):
                    i, s = int(_FACE_I[fi]), float(_FACE_S[fi])
                    j, k = (i + 1) % 3, (i + 2) % 3
                    faces.append((i, s, s * e[i], j, k, 2 * e[j], 2 * e[k], g))
                layout.append(faces)
            self._facet_local = layout
        rx, ry, rz = r0
        out = []
        for b, faces in zip(boxes, self._facet_local, strict=True):
            rt = b.pose.rotation.T.tolist()  # rows: the box's axes in world coordinates
            px, py, pz = b.pose.position_m.tolist()
            for i, s, off, j, k, l1, l2, g in faces:
                ci = rt[i]
                c = (off * ci[0] + px, off * ci[1] + py, off * ci[2] + pz)
                n = (s * ci[0], s * ci[1], s * ci[2])
                h = n[0] * (rx - c[0]) + n[1] * (ry - c[1]) + n[2] * (rz - c[2])
                if h > 0:
                    out.append((c, n, tuple(rt[j]), tuple(rt[k]), l1, l2, g, False, "gripper", h))
        if src is not None:
            sr = src.pose.rotation.T.tolist()
            ax = sr[2]
            t = src.wall_thickness_m
            spx, spy, spz = src.pose.position_m.tolist()
            d = 2 * (src.inner_radius_m + t)
            c = (spx - t * ax[0], spy - t * ax[1], spz - t * ax[2])
            n = (-ax[0], -ax[1], -ax[2])
            h = n[0] * (rx - c[0]) + n[1] * (ry - c[1]) + n[2] * (rz - c[2])
            if h > 0:
                g = _slab(src.material, t, self.freq_hz)[0]
                out.append((c, n, tuple(sr[0]), tuple(sr[1]), d, d, g, True, "source_bottom", h))
        return out

    def _facet_mono(self, r0, facet) -> tuple[float, complex, tuple] | None:
        """Monostatic PO of one flat facet (a rectangle; a disc as the square of equal area near the radar).

        Near specular (the foot of the perpendicular from the radar within ``0.5 h`` of the facet centre):
        the Fresnel-approximation PO integral, exact to second order in the in-plane distance from the foot,
        ``a = Gamma lambda / (4 pi 2h) F(nu_a) F(nu_b)``, ``F = [C - jS]_{nu1}^{nu2} / (1 - j)``,
        ``nu = x sqrt(2k / (pi h))`` (the mirror limit for a large facet, the far-field plate for a small one;
        the specular point leaving the facet as it turns is what makes the flash). The path is placed at
        the facet point nearest the foot, its centre-frequency phase kept. Otherwise (oblique): the far-field
        plate ``Gamma A cos / (4 pi R^2) sinc sinc`` (discs: ``2 J1(x)/x``) at the facet centre, capped by
        the mirror limit. Returns (round-trip length, amplitude, arrival point), or None when the radar is
        not in front of the facet (``h <= 0.1 mm``).
        """
        c, nrm, t1, t2, len1, len2, gamma, is_disc, _, h = facet  # h: radar's height above the facet plane
        if not h > 1e-4:
            return None
        dx, dy, dz = r0[0] - c[0], r0[1] - c[1], r0[2] - c[2]
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        cos_t = min(max(h / r, 0.0), 1.0)
        # foot of the perpendicular from the radar, relative to the centre: (r0 - h n) - c, in the facet plane
        fx, fy, fz = dx - h * nrm[0], dy - h * nrm[1], dz - h * nrm[2]
        xf = fx * t1[0] + fy * t1[1] + fz * t1[2]
        yf = fx * t2[0] + fy * t2[1] + fz * t2[2]
        if math.hypot(xf, yf) < 0.5 * h:
            if is_disc:  # the square of equal area
                side_a = side_b = math.sqrt(math.pi) * 0.5 * len1
            else:
                side_a, side_b = len1, len2
            scale = math.sqrt(2.0 * self.k / (math.pi * h))
            fa, fb = _fresnel_factors(
                [
                    (-0.5 * side_a - xf) * scale,
                    (0.5 * side_a - xf) * scale,
                    (-0.5 * side_b - yf) * scale,
                    (0.5 * side_b - yf) * scale,
                ]
            )
            xc = min(max(xf, -0.5 * side_a), 0.5 * side_a)
            yc = min(max(yf, -0.5 * side_b), 0.5 * side_b)
            p = (c[0] + xc * t1[0] + yc * t2[0], c[1] + xc * t1[1] + yc * t2[1], c[2] + xc * t1[2] + yc * t2[2])
            qx, qy, qz = p[0] - r0[0], p[1] - r0[1], p[2] - r0[2]
            d_near = math.sqrt(qx * qx + qy * qy + qz * qz)
            mirror = gamma * self.wavelength_m / (_FOUR_PI * 2.0 * h)
            return 2.0 * d_near, mirror * fa * fb * cmath.exp(2j * self.k * (d_near - h)), p
        if is_disc:
            area = math.pi * (0.5 * len1) ** 2
            sin_t = math.sqrt(min(max(1.0 - cos_t**2, 0.0), 1.0))
            pat = _airy(self.k * len1 * sin_t)
        else:
            area = len1 * len2
            ux, uy, uz = -dx / r, -dy / r, -dz / r
            ua = ux * t1[0] + uy * t1[1] + uz * t1[2]
            ub = ux * t2[0] + uy * t2[1] + uz * t2[2]
            pat = _sinc(self.k * len1 * ua) * _sinc(self.k * len2 * ub)
        a_ff = gamma * area * cos_t * pat / (_FOUR_PI * r * r)
        a_m = abs(gamma) * self.wavelength_m / (_FOUR_PI * 2.0 * r)
        return 2.0 * r, a_ff / math.sqrt(1.0 + (abs(a_ff) / max(a_m, 1e-30)) ** 2), c

    def _static(self, paths: _Paths, state: SceneState) -> None:
        """Paths that depend only on the radar, target and table geometry: the rim and the table ring."""
        lam = self.wavelength_m
        f = self.freq_hz
        r0 = np.asarray(state.radar.position_m, dtype=np.float64)
        tgt = state.target
        t_rot = tgt.pose.rotation
        axis = t_rot[:, 2]
        base = tgt.pose.position_m
        a_in = tgt.inner_radius_m
        g_table = _gamma_thick("wood", f)
        # rim: torus of the wall's rounded top
        t_wall = tgt.wall_thickness_m
        rho_r = self.rim_radius_m if self.rim_radius_m is not None else t_wall / 2.0
        if self.rim and rho_r > 0:
            a_r = a_in + t_wall / 2.0
            g_rim = abs(_gamma_thick(tgt.material, f))
            length = 2.0 * math.pi * a_r
            sqrt_sigma = g_rim * math.sqrt(2.0 * math.pi * rho_r / lam) * length
            irregular = float(mat.roughness_amplitude_factor(self.rim_irregularity_m, 1.0, lam))
            unit = irregular * sqrt_sigma * lam / _FOUR_PI_15
            rim_c = base + tgt.inner_height_m * axis  # top of the torus
            self._ring(paths, r0, rim_c, axis, a_r, unit, "rim")

        # table outside the container's shadow
        if self.table:
            a_o = a_in + t_wall
            h_t = float(r0[2] - state.table_z_m)
            top = float(base[2] + tgt.inner_height_m - state.table_z_m)
            if h_t > top + 1e-3:
                rho_sh = a_o * h_t / (h_t - top)
                unit = g_table * (lam / _FOUR_PI) * h_t / 2.0
                centre_t = np.array([base[0], base[1], state.table_z_m])
                self._ring(paths, r0, centre_t, np.array([0.0, 0.0, 1.0]), rho_sh, unit, "table")

    def _static_key(self, state: SceneState) -> tuple:
        t = state.target
        return (
            state.radar.position_m.tobytes(),
            state.radar.rotation.tobytes(),
            t.pose.position_m.tobytes(),
            t.pose.rotation.tobytes(),
            t.inner_radius_m,
            t.inner_height_m,
            t.wall_thickness_m,
            t.material,
            state.table_z_m,
        )

    def echoes(self, state: SceneState, rng: np.random.Generator | None = None) -> Echoes:
        """Propagation paths of one frame (directions in the radar frame). See the class docstring."""
        if rng is None:
            rng = np.random.default_rng(state.frame)
        paths = _Paths()
        self._dynamic(paths, state, rng)
        self._static(paths, state)
        return self._finish(paths, state)

    def _dynamic(self, paths: _Paths, state: SceneState, rng: np.random.Generator) -> None:
        """Paths that change from frame to frame (surface, bottom, facets, stream, double bounces)."""
        self._radar_rot = state.radar.rotation
        lam = self.wavelength_m
        f = self.freq_hz
        r0 = tuple(np.asarray(state.radar.position_m, dtype=np.float64).tolist())
        tgt = state.target
        axis = tuple(tgt.pose.rotation[:, 2].tolist())
        base = tuple(tgt.pose.position_m.tolist())
        a_in = tgt.inner_radius_m
        liq = state.liquid
        level = max(float(liq.level_m), 0.0)
        has_liquid = level > 1e-5

        # first interface: liquid surface, or the bottom when empty
        r_bot, t_bot = _slab(tgt.material, tgt.wall_thickness_m, f)
        g_table = _gamma_thick("wood", f)
        bottom_thickness = max(_dot(axis, base) - state.table_z_m, 0.0)
        g_bottom_total = r_bot + t_bot**2 * g_table * cmath.exp(-2j * self.k * bottom_thickness)
        rho_s = 1.0
        g_liq = 0j
        surf = None
        if has_liquid:
            nx, ny, nz = np.asarray(liq.surface_normal, dtype=np.float64).tolist()
            nn = math.sqrt(nx * nx + ny * ny + nz * nz)
            normal = (nx / nn, ny / nn, nz / nn)
            g_liq = _gamma_thick(liq.material, f)
            x = math.pi * float(liq.roughness_rms_m) * 1.0 / lam
            rho_s = math.exp(-8.0 * (x * x))  # sim.materials.roughness_amplitude_factor at normal incidence
            centre = (base[0] + level * axis[0], base[1] + level * axis[1], base[2] + level * axis[2])
            vel_s = -float(liq.velocity_m_per_s)
            surf = self._disc_po(paths, r0, centre, normal, a_in, g_liq * rho_s, vel_s, "surface")
            if surf is not None:
                h, foot = surf
                # incoherent share of the rough surface
                lost = (1.0 - rho_s**2) * self.diffuse_fraction
                if lost > 1e-6 and self.diffuse_points:
                    self._diffuse(paths, r0, h, foot, normal, a_in, g_liq, lost, liq, vel_s, rng)
                # the bottom through the liquid
                eps_l = _eps(liq.material, f)
                n_l = cmath.sqrt(eps_l)
                n_l = complex(n_l.real, -abs(n_l.imag))
                att = math.exp(-2.0 * self.k * abs(n_l.imag) * level)
                if att > 1e-4:
                    h_air = _dot(axis, _sub(r0, base)) - level
                    hb = h_air + n_l.real * level  # optical (delay) distance
                    hs = h_air + level / n_l.real  # paraxial spreading distance (apparent depth L / n')
                    n_b = cmath.sqrt(_eps(tgt.material, f))
                    g_lb = (n_l - n_b) / (n_l + n_b)  # liquid / bottom interface
                    amp = self._mirror_amp(g_lb * (1.0 - g_liq**2) * att, hs)
                    re2 = hs * hs + a_in * a_in
                    edge = 1.0 - hs * hs / re2 * cmath.exp(-2j * self.k * (math.sqrt(re2) - hs))
                    paths.add1(2.0 * hb, amp * edge, base, 0.0, "bottom")
        else:
            normal = axis
            surf = self._disc_po(paths, r0, base, axis, a_in, g_bottom_total, 0.0, "bottom")

        # facets: gripper box faces, source wall and bottom
        src = state.source
        if state.gripper or src is not None:
            facets = self._facets(state, r0)
            for fc in facets:
                mono = self._facet_mono(r0, fc)
                if mono is not None and abs(mono[1]) > self.min_amplitude:
                    paths.add1(mono[0], mono[1], mono[2], 0.0, fc[8])
            if self.double_bounce and surf is not None:
                g_s = g_liq if has_liquid else g_bottom_total
                self._double(paths, r0, surf, normal, base, axis, a_in, g_s, rho_s, facets)
        if src is not None:
            s_ax = src.pose.rotation[:, 2]
            g_wall, _ = _slab(src.material, src.wall_thickness_m, f)
            r_out = src.inner_radius_m + src.wall_thickness_m
            c_mid = src.pose.position_m + 0.5 * src.inner_height_m * s_ax
            self._cylinder(paths, r0, c_mid.tolist(), s_ax.tolist(), r_out, src.inner_height_m, g_wall)

        # stream
        sp_pts = np.asarray(state.stream.points_m, dtype=np.float64)
        if self.stream_points and sp_pts.shape[0] >= 2:
            self._stream(paths, r0, sp_pts, state.stream.radii_m, float(base[2] + level), liq.material, rng)

    def _diffuse(self, paths, r0, h, foot, normal, a_in, g_liq, lost, liq, vel_s, rng) -> None:
        """``diffuse_points`` Rayleigh-fading scatterers in the first Fresnel zone about the foot point."""
        lam = self.wavelength_m
        nd = self.diffuse_points
        rf = min(math.sqrt(lam * h / 2.0), a_in)
        ang = rng.uniform(0, 2 * math.pi, nd).tolist()
        rad = (rf * np.sqrt(rng.uniform(0, 1, nd))).tolist()
        e1 = _cross(normal, (0.0, 1.0, 0.0))
        en = max(math.sqrt(_dot(e1, e1)), 1e-12)
        e1 = (e1[0] / en, e1[1] / en, e1[2] / en)
        e2 = _cross(normal, e1)
        dz = rng.normal(0, liq.roughness_rms_m, nd).tolist()
        mean_pow = lost * abs(self._mirror_amp(g_liq, h)) ** 2 / nd
        re = rng.standard_normal(nd).tolist()
        im = rng.standard_normal(nd).tolist()
        s = math.sqrt(mean_pow / 2.0)
        for i in range(nd):
            ca, sa = math.cos(ang[i]), math.sin(ang[i])
            ri, zi = rad[i], dz[i]
            p = (
                foot[0] + ri * (ca * e1[0] + sa * e2[0]) + zi * normal[0],
                foot[1] + ri * (ca * e1[1] + sa * e2[1]) + zi * normal[1],
                foot[2] + ri * (ca * e1[2] + sa * e2[2]) + zi * normal[2],
            )
            qx, qy, qz = p[0] - r0[0], p[1] - r0[1], p[2] - r0[2]
            rd = math.sqrt(qx * qx + qy * qy + qz * qz)
            paths.add1(2.0 * rd, complex(re[i], im[i]) * s, p, vel_s, "surface_diffuse")

    def _stream(self, paths, r0, sp_pts, radii_m, surface_z: float, liquid: str, rng) -> None:
        """The falling column: ``stream_points`` Rayleigh-fading scatterers along it, above the surface."""
        lam = self.wavelength_m
        idx = self._stream_index(sp_pts.shape[0])
        pts = sp_pts[idx].tolist()
        radii = np.asarray(radii_m, dtype=np.float64)[idx].tolist()
        above = [i for i, p in enumerate(pts) if p[2] > surface_z]
        if not above:
            return
        g_w = abs(_gamma_thick(liquid, self.freq_hz))
        re = rng.standard_normal(len(above)).tolist()
        im = rng.standard_normal(len(above)).tolist()
        top_z = float(sp_pts[0, 2])
        s2 = math.sqrt(2.0)
        for n, i in enumerate(above):
            p = pts[i]
            qx, qy, qz = p[0] - r0[0], p[1] - r0[1], p[2] - r0[2]
            rs = math.sqrt(qx * qx + qy * qy + qz * qz)
            mean = g_w * math.sqrt(math.pi) * radii[i] * lam / (_FOUR_PI_15 * rs * rs)
            v_fall = math.sqrt(2.0 * G_M_PER_S2 * max(top_z - p[2], 0.0))
            uz = qz / max(rs, 1e-12)
            paths.add1(2.0 * rs, mean * (complex(re[n], im[n]) / s2), tuple(p), -uz * v_fall, "stream")

    @lru_cache(maxsize=32)  # noqa: B019 (a handful of stream lengths per synthesizer)
    def _stream_index(self, n: int) -> np.ndarray:
        return np.unique(np.linspace(0, n - 1, self.stream_points).round().astype(int))

    def _double(self, paths, r0, surf, normal, base, axis, a_in, g_s, rho_s, facets) -> None:
        """radar -> facet -> surface -> radar (and reverse): bistatic PO towards the radar's image."""
        h, foot = surf
        rx, ry, rz = r0
        nx, ny, nz = normal
        ix, iy, iz = rx - 2.0 * h * nx, ry - 2.0 * h * ny, rz - 2.0 * h * nz  # the radar's image
        ax, ay, az = axis
        fa = (foot[0] - base[0]) * ax + (foot[1] - base[1]) * ay + (foot[2] - base[2]) * az
        scx, scy, scz = base[0] + fa * ax, base[1] + fa * ay, base[2] + fa * az  # the surface's centre
        a2 = a_in * a_in
        k = self.k
        found = []  # (length, amplitude, facet centre, bounce point)
        for c, nrm, t1, t2, len1, len2, gamma, is_disc, _, _ in facets:  # all face the radar
            cx, cy, cz = c
            # the facet must also face the radar's image below the surface
            if not nrm[0] * (ix - cx) + nrm[1] * (iy - cy) + nrm[2] * (iz - cz) > 0:
                continue
            hf = (cx - foot[0]) * nx + (cy - foot[1]) * ny + (cz - foot[2]) * nz  # facet height above the surface
            if not hf > 0:
                continue
            v1x, v1y, v1z = cx - rx, cy - ry, cz - rz
            r1 = math.sqrt(v1x * v1x + v1y * v1y + v1z * v1z)
            m1 = max(r1, 1e-12)
            u1x, u1y, u1z = v1x / m1, v1y / m1, v1z / m1
            v2x, v2y, v2z = ix - cx, iy - cy, iz - cz
            r2 = math.sqrt(v2x * v2x + v2y * v2y + v2z * v2z)
            m2 = max(r2, 1e-12)
            u2x, u2y, u2z = v2x / m2, v2y / m2, v2z / m2
            # bounce point on the surface plane along facet -> image, inside the opening
            s = hf / max(-(u2x * nx + u2y * ny + u2z * nz), 1e-9)
            bounce = (cx + s * u2x, cy + s * u2y, cz + s * u2z)
            ox, oy, oz = bounce[0] - scx, bounce[1] - scy, bounce[2] - scz
            oa = ox * ax + oy * ay + oz * az
            ox, oy, oz = ox - oa * ax, oy - oa * ay, oz - oa * az
            if not ox * ox + oy * oy + oz * oz < a2:
                continue
            qx, qy, qz = u1x - u2x, u1y - u2y, u1z - u2z
            obliq = 0.5 * abs(nrm[0] * (u2x - u1x) + nrm[1] * (u2y - u1y) + nrm[2] * (u2z - u1z))
            if is_disc:
                area = math.pi * (0.5 * len1) ** 2
                qn = qx * nrm[0] + qy * nrm[1] + qz * nrm[2]
                qt = math.sqrt(max(qx * qx + qy * qy + qz * qz - qn**2, 0.0))
                pat = _airy(k * (0.5 * len1) * qt)
            else:
                area = len1 * len2
                q1 = qx * t1[0] + qy * t1[1] + qz * t1[2]
                q2 = qx * t2[0] + qy * t2[1] + qz * t2[2]
                pat = _sinc(0.5 * k * len1 * q1) * _sinc(0.5 * k * len2 * q2)
            g = gamma * g_s * rho_s
            a_ff = g * area * obliq * pat / (_FOUR_PI * r1 * r2)
            a_m = abs(g) * self.wavelength_m / (_FOUR_PI * (r1 + r2))
            amp = a_ff / math.sqrt(1.0 + (abs(a_ff) / max(a_m, 1e-30)) ** 2)
            if abs(amp) > self.min_amplitude:
                found.append((r1 + r2, amp, c, bounce))
        if not found:
            return
        corr_f = corr_b = [1.0] * len(found)
        ant = self.adc.antenna
        if ant is not None:
            rot = self._radar_rot
            pts = np.array([x[2] for x in found] + [x[3] for x in found])
            g_all = ant.power_gain(_unit(pts - np.array(r0))[1] @ rot)
            gf, gb = g_all[: len(found)], g_all[len(found) :]
            corr_f = np.sqrt(gb / np.maximum(gf, 1e-30)).tolist()  # arrives from the facet, left to the surface
            corr_b = np.sqrt(gf / np.maximum(gb, 1e-30)).tolist()
        for (length, amp, c, _), cf in zip(found, corr_f, strict=True):
            paths.add1(length, amp * cf, c, 0.0, "double")
        for (length, amp, _, b), cb in zip(found, corr_b, strict=True):
            paths.add1(length, amp * cb, b, 0.0, "double")

    def _finish(self, paths: _Paths, state: SceneState) -> Echoes:
        n = paths.n
        if n == 0:
            return Echoes.concat([])
        amp = np.array(paths._amp, dtype=np.complex128)
        length = np.array(paths._len, dtype=np.float64)
        point = np.array(paths._pt, dtype=np.float64).reshape(-1, 3)
        vel = np.array(paths._vel, dtype=np.float64)
        label = np.array(paths.label, dtype=object)
        keep = np.abs(amp) > self.min_amplitude
        if not keep.all():
            amp, length, point, vel, label = amp[keep], length[keep], point[keep], vel[keep], label[keep]
        _, u = _unit(point - state.radar.position_m)
        return Echoes(
            delay_s=length / C_M_PER_S,
            amplitude=amp,
            direction=u @ state.radar.rotation,
            velocity_m_per_s=vel,
            label=label,
        )

    def frame(self, state: SceneState, rng: np.random.Generator) -> np.ndarray:
        """ADC cube of one frame: complex64 [chirps, rx, samples] in counts (fading and noise from ``rng``)."""
        key = self._static_key(state)
        if key != self._static_cache_key:
            sp = _Paths()
            self._static(sp, state)
            self._static_cache_signal = self.adc.signal(self._finish(sp, state))
            self._static_cache_key = key
        paths = _Paths()
        self._dynamic(paths, state, rng)
        return self.adc(self._finish(paths, state), rng, static_signal=self._static_cache_signal)
