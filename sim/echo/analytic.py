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


def _sinc(x: np.ndarray) -> np.ndarray:
    """sin(x) / x (unnormalised), 1 at 0."""
    x = np.asarray(x, dtype=np.float64)
    small = np.abs(x) < 1e-8
    return np.where(small, 1.0, np.sin(x) / np.where(small, 1.0, x))


def _fresnel_factor(nu1: np.ndarray, nu2: np.ndarray) -> np.ndarray:
    """Normalised 1-D Fresnel-zone integral ``[C(nu) - j S(nu)]_{nu1}^{nu2} / (1 - j)`` (1 for an infinite
    interval): the share of the mirror field an interval of the plane contributes."""
    s1, c1 = fresnel(nu1)
    s2, c2 = fresnel(nu2)
    return ((c2 - c1) - 1j * (s2 - s1)) / (1.0 - 1j)


def _airy(x: np.ndarray) -> np.ndarray:
    """2 J1(x) / x, 1 at 0."""
    x = np.asarray(x, dtype=np.float64)
    safe = np.where(np.abs(x) < 1e-6, 1.0, x)
    return np.where(np.abs(x) < 1e-6, 1.0, 2.0 * j1(safe) / safe)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two 3-vectors (cheaper than np.cross for single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


class _Paths:
    """Accumulates path chunks for one frame into preallocated buffers (world-frame arrival points)."""

    def __init__(self, capacity: int = 256) -> None:
        self.length_m = np.empty(capacity)  # round-trip path length [m]
        self.amp = np.empty(capacity, dtype=np.complex128)
        self.point = np.empty((capacity, 3))  # world point the path arrives from
        self.vel = np.empty(capacity)
        self.label: list[str] = []
        self.n = 0

    def add(self, length_m, amp, point, vel, label: str) -> None:
        length_m = np.atleast_1d(length_m)
        k = length_m.shape[0]
        if k == 0:
            return
        i, j = self.n, self.n + k
        if j > self.length_m.shape[0]:
            grow = max(j, 2 * self.length_m.shape[0])
            for name in ("length_m", "amp", "point", "vel"):
                old = getattr(self, name)
                new = np.empty((grow,) + old.shape[1:], dtype=old.dtype)
                new[: self.n] = old[: self.n]
                setattr(self, name, new)
        self.length_m[i:j] = length_m
        self.amp[i:j] = amp
        self.point[i:j] = point
        self.vel[i:j] = vel
        self.label.extend([label] * k)
        self.n = j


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
        self._radar_rot = np.eye(3)
        self._static_cache_key: tuple | None = None
        self._facet_key: tuple | None = None
        self._facet_local: tuple = ()
        self._static_cache_signal: np.ndarray | None = None

    # ---- building blocks -------------------------------------------------------------------------------
    def _mirror_amp(self, gamma: complex, h_m: float) -> complex:
        return gamma * self.wavelength_m / (_FOUR_PI * 2.0 * h_m)

    def _disc_po(
        self,
        paths: _Paths,
        r0: np.ndarray,
        centre: np.ndarray,
        normal: np.ndarray,
        radius_m: float,
        gamma: complex,
        rate_m_per_s: float,
        label: str,
    ) -> tuple[float, np.ndarray] | None:
        """Mirror + PO edge ring of a plane disc (see module docstring). Returns (h, foot point) or None."""
        h = float(normal @ (r0 - centre))
        if h <= 1e-4:
            return None
        foot = r0 - h * normal
        dvec = foot - centre
        dvec = dvec - (dvec @ normal) * normal
        delta = float(np.sqrt(dvec @ dvec))
        lam4pi = self.wavelength_m / _FOUR_PI
        if delta > 1e-9:
            e1 = dvec / delta
        else:
            a = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            e1 = a - (a @ normal) * normal
            e1 /= np.sqrt(e1 @ e1)
        e2 = _cross(normal, e1)
        if delta < radius_m:
            paths.add(2.0 * h, self._mirror_amp(gamma, h), foot, rate_m_per_s, label)
        cphi = self._ring_cos
        sphi = self._ring_sin
        disc = radius_m**2 - (delta * sphi) ** 2
        ok = disc >= 0
        root = np.sqrt(np.where(ok, disc, 0.0))
        w = cphi[:, None] * e1 + sphi[:, None] * e2  # [N, 3]
        n = self.ring_points
        crossings = [(-1.0, -delta * cphi + root)]
        if delta >= radius_m:  # foot outside the disc: the near boundary crossings count too
            crossings.append((1.0, -delta * cphi - root))
        for sign, rho in crossings:
            use = ok & (rho > 0)
            if not use.any():
                continue
            rho_u = rho[use]
            rb2 = h * h + rho_u**2
            rb = np.sqrt(rb2)
            amp = sign * gamma * lam4pi * h / (2.0 * rb2) / n
            pts = foot + rho_u[:, None] * w[use]
            paths.add(2.0 * rb, amp, pts, rate_m_per_s * h / rb, label + "_edge")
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

    def _cylinder(self, paths: _Paths, r0: np.ndarray, c_mid, s_ax, r_out: float, length: float, g_wall) -> None:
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
        f_ax = complex(_fresnel_factor(np.array((-0.5 * length - z_s) * scale), np.array((0.5 * length - z_s) * scale)))
        z_c = min(max(z_s, -0.5 * length), 0.5 * length)
        # the wall point nearest the specular line's foot, relative to c_mid
        qx = z_c * ax + r_out * px / pn
        qy = z_c * ay + r_out * py / pn
        qz = z_c * az + r_out * pz / pn
        d_near = math.sqrt((dx - qx) ** 2 + (dy - qy) ** 2 + (dz - qz) ** 2)
        field = (1.0 / h) * math.sqrt(d_conv / (d_conv + h)) * math.sqrt(0.5) * f_ax
        amp = g_wall * self.wavelength_m / _FOUR_PI * field * np.exp(2j * self.k * (d_near - h))
        if abs(amp) > self.min_amplitude:
            point = np.array([c_mid[0] + qx, c_mid[1] + qy, c_mid[2] + qz])
            paths.add(2.0 * d_near, amp, point, 0.0, "source_wall")

    def _facet_arrays(self, state: SceneState):
        """World-frame facets of this frame: the gripper boxes' six faces each, then the source's outer
        bottom (a disc). Returns (centres, normals, t1, t2, len1, len2, gammas, shape) or None; the boxes'
        local face layout is built once per gripper geometry."""
        boxes = state.gripper
        src = state.source
        nb = len(boxes)
        n = 6 * nb + (1 if src is not None else 0)
        if n == 0:
            return None
        key = (tuple((b.name, b.half_extents_m.tobytes(), b.material) for b in boxes), src is not None)
        if key != self._facet_key:
            self._facet_key = key
            loc_c = np.zeros((nb, 6, 3))
            loc_n = np.zeros((nb, 6, 3))
            loc_1 = np.zeros((nb, 6, 3))
            loc_2 = np.zeros((nb, 6, 3))
            len1 = np.zeros(n)
            len2 = np.zeros(n)
            gam = np.zeros(n, dtype=np.complex128)
            for ib, b in enumerate(boxes):
                e = np.asarray(b.half_extents_m, dtype=np.float64)
                for fi in range(6):
                    i, s = int(_FACE_I[fi]), float(_FACE_S[fi])
                    j, k = (i + 1) % 3, (i + 2) % 3
                    loc_n[ib, fi, i] = s
                    loc_c[ib, fi, i] = s * e[i]
                    loc_1[ib, fi, j] = 1.0
                    loc_2[ib, fi, k] = 1.0
                    len1[6 * ib + fi] = 2 * e[j]
                    len2[6 * ib + fi] = 2 * e[k]
                    gam[6 * ib + fi] = _gamma_thick(b.material, self.freq_hz)
            shape = np.zeros(n, dtype=int)
            if src is not None:
                shape[-1] = 1
            self._facet_local = (np.stack([loc_c, loc_n, loc_1, loc_2], axis=1), len1, len2, gam, shape)
        local, len1, len2, gam, shape = self._facet_local
        out = np.empty((4, n, 3))
        if nb:
            rots = np.stack([b.pose.rotation for b in boxes])  # [B, 3, 3]
            pos = np.stack([b.pose.position_m for b in boxes])  # [B, 3]
            world = np.matmul(local, rots.transpose(0, 2, 1)[:, None])  # [B, 4, 6, 3]
            world[:, 0] += pos[:, None, :]
            out[:, : 6 * nb] = world.transpose(1, 0, 2, 3).reshape(4, 6 * nb, 3)
        if src is not None:
            s_rot = src.pose.rotation
            s_ax = s_rot[:, 2]
            r_out = src.inner_radius_m + src.wall_thickness_m
            out[0, -1] = src.pose.position_m - src.wall_thickness_m * s_ax
            out[1, -1] = -s_ax
            out[2, -1] = s_rot[:, 0]
            out[3, -1] = s_rot[:, 1]
            len1 = len1.copy()
            len2 = len2.copy()
            gam = gam.copy()
            len1[-1] = len2[-1] = 2 * r_out
            gam[-1] = _slab(src.material, src.wall_thickness_m, self.freq_hz)[0]
        return out[0], out[1], out[2], out[3], len1, len2, gam, shape

    def _facets_mono(self, r0, centres, normals, t1, t2, len1, len2, gammas, shape):
        """Monostatic PO of flat facets (rectangles; discs as the square of equal area near the radar).

        Near specular (the foot of the perpendicular from the radar within ``0.5 h`` of the facet centre):
        the Fresnel-approximation PO integral, exact to second order in the in-plane distance from the foot,
        ``a = Gamma lambda / (4 pi 2h) F(nu_a) F(nu_b)``, ``F = [C - jS]_{nu1}^{nu2} / (1 - j)``,
        ``nu = x sqrt(2k / (pi h))`` (the mirror limit for a large facet, the far-field plate for a small one;
        the specular point leaving the facet as it turns is what makes the flash). The path is placed at
        the facet point nearest the foot, its centre-frequency phase kept. Otherwise (oblique): the far-field
        plate ``Gamma A cos / (4 pi R^2) sinc sinc`` (discs: ``2 J1(x)/x``) at the facet centre, capped by
        the mirror limit. Returns (round-trip length [F], amplitude [F], arrival points [F, 3]).
        """
        d = r0 - centres
        h = np.einsum("ij,ij->i", normals, d)  # radar's height above each facet plane (> 0: in front)
        vis = h > 1e-4
        r, u = _unit(-d)
        cos_t = np.clip(h / r, 0.0, 1.0)
        is_disc = shape == 1
        side_a = np.where(is_disc, math.sqrt(math.pi) * 0.5 * len1, len1)  # equal-area square for discs
        side_b = np.where(is_disc, math.sqrt(math.pi) * 0.5 * len1, len2)
        foot_rel = -d + h[:, None] * normals  # foot - centre, in the facet plane
        xf = np.einsum("ij,ij->i", foot_rel, t1)
        yf = np.einsum("ij,ij->i", foot_rel, t2)
        hs = np.maximum(h, 1e-4)
        near = vis & (np.hypot(xf, yf) < 0.5 * hs)
        out_len = 2.0 * r
        pts = centres.copy()
        amp = np.zeros(len(h), dtype=np.complex128)
        if near.any():
            hn = hs[near]
            scale = np.sqrt(2.0 * self.k / (math.pi * hn))
            fa = _fresnel_factor((-0.5 * side_a[near] - xf[near]) * scale, (0.5 * side_a[near] - xf[near]) * scale)
            fb = _fresnel_factor((-0.5 * side_b[near] - yf[near]) * scale, (0.5 * side_b[near] - yf[near]) * scale)
            xc = np.clip(xf[near], -0.5 * side_a[near], 0.5 * side_a[near])
            yc = np.clip(yf[near], -0.5 * side_b[near], 0.5 * side_b[near])
            p_near = centres[near] + xc[:, None] * t1[near] + yc[:, None] * t2[near]
            d_near = np.sqrt(np.einsum("ij,ij->i", p_near - r0, p_near - r0))
            mirror = gammas[near] * self.wavelength_m / (_FOUR_PI * 2.0 * hn)
            amp[near] = mirror * fa * fb * np.exp(2j * self.k * (d_near - hn))
            out_len[near] = 2.0 * d_near
            pts[near] = p_near
        far = vis & ~near
        if far.any():
            area = np.where(is_disc, math.pi * (0.5 * len1) ** 2, len1 * len2)[far]
            ua = np.einsum("ij,ij->i", u[far], t1[far])
            ub = np.einsum("ij,ij->i", u[far], t2[far])
            sin_t = np.sqrt(np.clip(1.0 - cos_t[far] ** 2, 0.0, 1.0))
            pat = np.where(
                is_disc[far],
                _airy(self.k * len1[far] * sin_t),
                _sinc(self.k * len1[far] * ua) * _sinc(self.k * len2[far] * ub),
            )
            rr = r[far]
            a_ff = gammas[far] * area * cos_t[far] * pat / (_FOUR_PI * rr * rr)
            a_m = np.abs(gammas[far]) * self.wavelength_m / (_FOUR_PI * 2.0 * rr)
            amp[far] = a_ff / np.sqrt(1.0 + (np.abs(a_ff) / np.maximum(a_m, 1e-30)) ** 2)
        return out_len, amp, pts

    # ---- the scene --------------------------------------------------------------------------------------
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
        r0 = np.asarray(state.radar.position_m, dtype=np.float64)
        tgt = state.target
        t_rot = tgt.pose.rotation
        axis = t_rot[:, 2]
        base = tgt.pose.position_m
        a_in = tgt.inner_radius_m
        liq = state.liquid
        level = max(float(liq.level_m), 0.0)
        has_liquid = level > 1e-5

        # first interface: liquid surface, or the bottom when empty
        r_bot, t_bot = _slab(tgt.material, tgt.wall_thickness_m, f)
        g_table = _gamma_thick("wood", f)
        bottom_thickness = max(float(axis @ base) - state.table_z_m, 0.0)
        g_bottom_total = r_bot + t_bot**2 * g_table * np.exp(-2j * self.k * bottom_thickness)
        rho_s = 1.0
        surf = None
        if has_liquid:
            normal = np.asarray(liq.surface_normal, dtype=np.float64)
            normal = normal / np.sqrt(normal @ normal)
            g_liq = _gamma_thick(liq.material, f)
            rho_s = float(mat.roughness_amplitude_factor(liq.roughness_rms_m, 1.0, lam))
            centre = base + level * axis
            surf = self._disc_po(
                paths, r0, centre, normal, a_in, g_liq * rho_s, -float(liq.velocity_m_per_s), "surface"
            )
            if surf is not None:
                h, foot = surf
                # incoherent share of the rough surface
                lost = (1.0 - rho_s**2) * self.diffuse_fraction
                if lost > 1e-6 and self.diffuse_points:
                    nd = self.diffuse_points
                    rf = min(math.sqrt(lam * h / 2.0), a_in)
                    ang = rng.uniform(0, 2 * math.pi, nd)
                    rad = rf * np.sqrt(rng.uniform(0, 1, nd))
                    e1 = _cross(normal, np.array([0.0, 1.0, 0.0]))
                    e1 = e1 / max(np.sqrt(e1 @ e1), 1e-12)
                    e2 = _cross(normal, e1)
                    pts = foot + rad[:, None] * (np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
                    pts = pts + rng.normal(0, liq.roughness_rms_m, nd)[:, None] * normal
                    rd, _ = _unit(pts - r0)
                    mean_pow = lost * abs(self._mirror_amp(g_liq, h)) ** 2 / nd
                    fade = (rng.standard_normal(nd) + 1j * rng.standard_normal(nd)) * math.sqrt(mean_pow / 2.0)
                    paths.add(2.0 * rd, fade, pts, -float(liq.velocity_m_per_s), "surface_diffuse")
                # the bottom through the liquid
                eps_l = _eps(liq.material, f)
                n_l = np.sqrt(eps_l)
                n_l = complex(n_l.real, -abs(n_l.imag))
                att = math.exp(-2.0 * self.k * abs(n_l.imag) * level)
                if att > 1e-4:
                    h_air = float(axis @ (r0 - base)) - level
                    hb = h_air + n_l.real * level  # optical (delay) distance
                    hs = h_air + level / n_l.real  # paraxial spreading distance (apparent depth L / n')
                    n_b = np.sqrt(_eps(tgt.material, f))
                    g_lb = (n_l - n_b) / (n_l + n_b)  # liquid / bottom interface
                    amp = self._mirror_amp(g_lb * (1.0 - g_liq**2) * att, hs)
                    re2 = hs * hs + a_in * a_in
                    edge = 1.0 - hs * hs / re2 * np.exp(-2j * self.k * (math.sqrt(re2) - hs))
                    paths.add(2.0 * hb, amp * edge, base, 0.0, "bottom")
        else:
            normal = axis
            surf = self._disc_po(paths, r0, base, axis, a_in, g_bottom_total, 0.0, "bottom")

        # facets: gripper box faces, source wall and bottom
        facets = self._facet_arrays(state)
        src = state.source
        cyl = None
        if src is not None:
            s_ax = src.pose.rotation[:, 2]
            g_wall, _ = _slab(src.material, src.wall_thickness_m, f)
            r_out = src.inner_radius_m + src.wall_thickness_m
            cyl = (src.pose.position_m + 0.5 * src.inner_height_m * s_ax, s_ax, r_out, src.inner_height_m, g_wall)
        if facets is not None:
            centres, normals, t1, t2, len1, len2, gammas, shape = facets
            lf, af, pf = self._facets_mono(r0, centres, normals, t1, t2, len1, len2, gammas, shape)
            keep = np.abs(af) > self.min_amplitude
            n_grip = 6 * len(state.gripper)
            for lab, lo, hi in (("gripper", 0, n_grip), ("source_bottom", n_grip, len(af))):
                sel = np.flatnonzero(keep[lo:hi]) + lo
                if sel.size:
                    paths.add(lf[sel], af[sel], pf[sel], 0.0, lab)
            if self.double_bounce and surf is not None:
                self._double(
                    paths,
                    r0,
                    surf,
                    normal,
                    base,
                    axis,
                    a_in,
                    g_liq if has_liquid else g_bottom_total,
                    rho_s,
                    centres,
                    normals,
                    t1,
                    t2,
                    len1,
                    len2,
                    gammas,
                    shape,
                )
        if cyl is not None:
            self._cylinder(paths, r0, *cyl)

        # stream
        sp_pts = np.asarray(state.stream.points_m, dtype=np.float64)
        if self.stream_points and sp_pts.shape[0] >= 2:
            idx = self._stream_index(sp_pts.shape[0])
            pts = sp_pts[idx]
            radii = np.asarray(state.stream.radii_m, dtype=np.float64)[idx]
            surface_z = float(base[2] + level)
            above = pts[:, 2] > surface_z
            if above.any():
                pts, radii = pts[above], radii[above]
                rs, us = _unit(pts - r0)
                g_w = abs(_gamma_thick(liq.material, f))
                mean = g_w * np.sqrt(math.pi) * radii * lam / (_FOUR_PI_15 * rs * rs)
                fade = (rng.standard_normal(len(rs)) + 1j * rng.standard_normal(len(rs))) / math.sqrt(2.0)
                v_fall = np.sqrt(2.0 * G_M_PER_S2 * np.maximum(sp_pts[0, 2] - pts[:, 2], 0.0))
                paths.add(2.0 * rs, mean * fade, pts, -us[:, 2] * v_fall, "stream")

    @lru_cache(maxsize=32)  # noqa: B019 (a handful of stream lengths per synthesizer)
    def _stream_index(self, n: int) -> np.ndarray:
        return np.unique(np.linspace(0, n - 1, self.stream_points).round().astype(int))

    def _double(
        self, paths, r0, surf, normal, base, axis, a_in, g_s, rho_s, centres, normals, t1, t2, len1, len2, gammas, shape
    ) -> None:
        """radar -> facet -> surface -> radar (and reverse): bistatic PO towards the radar's image."""
        h, foot = surf
        img = r0 - 2.0 * h * normal
        # the facet must face both the radar and its image below the surface
        sel = np.flatnonzero(
            (np.einsum("ij,ij->i", normals, r0 - centres) > 0) & (np.einsum("ij,ij->i", normals, img - centres) > 0)
        )
        if sel.size == 0:
            return
        centres, normals, t1, t2 = centres[sel], normals[sel], t1[sel], t2[sel]
        len1, len2, gammas, shape = len1[sel], len2[sel], gammas[sel], shape[sel]
        r1, u1 = _unit(centres - r0)
        r2, u2 = _unit(img - centres)
        ok = np.ones(sel.size, dtype=bool)
        # bounce point on the surface plane along facet -> image
        hf = (centres - foot) @ normal  # facet height above the surface
        ok &= hf > 0
        s = hf / np.maximum(-(u2 @ normal), 1e-9)
        bounce = centres + s[:, None] * u2
        surface_centre = base + (foot - base) @ axis * axis
        off = bounce - surface_centre
        off = off - (off @ axis)[:, None] * axis
        ok &= np.einsum("ij,ij->i", off, off) < a_in * a_in
        if not ok.any():
            return
        q = u1 - u2
        area = np.where(shape == 0, len1 * len2, math.pi * (0.5 * len1) ** 2)
        obliq = 0.5 * np.abs(np.einsum("ij,ij->i", normals, u2 - u1))
        qt = np.sqrt(np.maximum(np.einsum("ij,ij->i", q, q) - np.einsum("ij,ij->i", q, normals) ** 2, 0.0))
        pat = np.where(
            shape == 0,
            _sinc(0.5 * self.k * len1 * np.einsum("ij,ij->i", q, t1))
            * _sinc(0.5 * self.k * len2 * np.einsum("ij,ij->i", q, t2)),
            _airy(self.k * (0.5 * len1) * qt),
        )
        g = gammas * g_s * rho_s
        a_ff = g * area * obliq * pat / (_FOUR_PI * r1 * r2)
        a_m = np.abs(g) * self.wavelength_m / (_FOUR_PI * (r1 + r2))
        amp = a_ff / np.sqrt(1.0 + (np.abs(a_ff) / np.maximum(a_m, 1e-30)) ** 2)
        ok &= np.abs(amp) > self.min_amplitude
        if not ok.any():
            return
        amp, r1, r2, c, b = amp[ok], r1[ok], r2[ok], centres[ok], bounce[ok]
        corr_f = corr_b = np.ones(len(amp))
        ant = self.adc.antenna
        if ant is not None:
            rot = self._radar_rot
            gf = ant.power_gain(_unit(c - r0)[1] @ rot)
            gb = ant.power_gain(_unit(b - r0)[1] @ rot)
            corr_f = np.sqrt(gb / np.maximum(gf, 1e-30))  # arrives from the facet, left the radar to the surface
            corr_b = np.sqrt(gf / np.maximum(gb, 1e-30))
        paths.add(r1 + r2, amp * corr_f, c, 0.0, "double")
        paths.add(r1 + r2, amp * corr_b, b, 0.0, "double")

    def _finish(self, paths: _Paths, state: SceneState) -> Echoes:
        n = paths.n
        if n == 0:
            return Echoes.concat([])
        amp = paths.amp[:n]
        keep = np.abs(amp) > self.min_amplitude
        _, u = _unit(paths.point[:n][keep] - state.radar.position_m)
        return Echoes(
            delay_s=paths.length_m[:n][keep] / C_M_PER_S,
            amplitude=amp[keep],
            direction=u @ state.radar.rotation,
            velocity_m_per_s=paths.vel[:n][keep],
            label=np.array(paths.label, dtype=object)[keep],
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
