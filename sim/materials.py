"""Radio materials of a pouring scene at 60-64 GHz: permittivities, reflection, thin-wall slabs, roughness.

Convention: time dependence ``exp(+j w t)``, complex relative permittivity ``eps = eps' - j eps''``
(``eps'' > 0`` is loss). Reflection coefficients are for the electric field, incidence from air.

Sources of the numbers (``../shared/docs/physics.md`` summarises them):

- water: Liebe, Hufford & Manabe (1991), "A model for the complex permittivity of water at frequencies below
  1 THz", Int. J. Infrared Millim. Waves 12(7), double-Debye fit; at 62 GHz and 20 C it gives
  10.56 - j19.18 (Ellison's 2007 fit gives 11.6 - j19.1), |Gamma| = 0.69 at normal incidence.
- milk, juice: modelled as water (both are > 85 % water; their static permittivity is a few percent lower,
  which changes |Gamma| by < 0.01): an assumption, not a measurement.
- oil (vegetable / mineral): eps' 2.2-3, loss tangent ~0.02-0.05 at mm-waves; 2.5 - j0.08 is used.
- glass, wood: ITU-R P.2040-1 Table 3 (eps' = a f^b, sigma = c f^d, f in GHz): glass a=6.31, b=0, c=0.0036,
  d=1.3394; wood a=1.99, b=0, c=0.0047, d=1.0718.
- PET 2.9 - j0.03 (loss tangent ~0.01), PP 2.25 - j0.0023 (loss tangent ~0.001): published mm-wave values
  of the plastics (e.g. Lamb 1996, "Miscellaneous data on materials for millimetre and submillimetre optics").
- aluminium 3.77e7 S/m, steel (stainless) 1.45e6 S/m: eps = 1 - j sigma / (eps0 w) (good conductors;
  |Gamma| 0.9995 and 0.998).

With these, the thin walls of ``physics.md`` follow from :func:`slab_reflection_transmission` (tested):
glass 3 mm about -10 dB reflection, PET 0.5 mm -7 dB, PP 1 mm -9 dB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from radareye.constants import C_M_PER_S

#: Vacuum permittivity [F/m].
EPS0_F_PER_M: float = 8.8541878128e-12

#: Centre of the IWR6843 band used when a frequency is not given [Hz].
DEFAULT_FREQ_HZ: float = 62e9


@dataclass(frozen=True)
class Material:
    """A radio material.

    ``kind`` is ``"debye_water"`` (Liebe's model at ``temperature_c``), ``"itu"`` (ITU-R P.2040 law with
    ``itu_abcd``), ``"constant"`` (``eps`` at every frequency) or ``"conductor"`` (``conductivity_s_per_m``).
    ``liquid`` marks the materials a container may hold.
    """

    name: str
    kind: str
    eps: complex = 1.0 + 0.0j
    itu_abcd: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    conductivity_s_per_m: float = 0.0
    temperature_c: float = 20.0
    liquid: bool = False


MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material("water", "debye_water", liquid=True),
        Material("milk", "debye_water", liquid=True),
        Material("juice", "debye_water", liquid=True),
        Material("oil", "constant", eps=2.5 - 0.08j, liquid=True),
        Material("glass", "itu", itu_abcd=(6.31, 0.0, 0.0036, 1.3394)),
        Material("wood", "itu", itu_abcd=(1.99, 0.0, 0.0047, 1.0718)),
        Material("pet", "constant", eps=2.9 - 0.03j),
        Material("pp", "constant", eps=2.25 - 0.0023j),
        Material("aluminium", "conductor", conductivity_s_per_m=3.77e7),
        Material("steel", "conductor", conductivity_s_per_m=1.45e6),
    )
}

#: Accepted alternative spellings.
ALIASES: dict[str, str] = {"aluminum": "aluminium", "plastic": "pp", "polypropylene": "pp", "metal": "aluminium"}


def get_material(name: str) -> Material:
    """Look a material up by name (case-insensitive, aliases allowed); unknown names raise ``KeyError``."""
    key = name.lower()
    key = ALIASES.get(key, key)
    try:
        return MATERIALS[key]
    except KeyError:
        raise KeyError(f"unknown material {name!r}; known: {', '.join(MATERIALS)}") from None


def water_permittivity_liebe(freq_hz: float | np.ndarray, temperature_c: float = 20.0) -> complex | np.ndarray:
    """Liebe et al. (1991) double-Debye permittivity of pure water, returned as ``eps' - j eps''``.

    Args:
        freq_hz: frequency [Hz], scalar or array.
        temperature_c: water temperature [C].
    """
    theta = 300.0 / (temperature_c + 273.15)
    e0 = 77.66 + 103.3 * (theta - 1.0)
    e1 = 0.0671 * e0
    e2 = 3.52
    f1 = 20.20 - 146.0 * (theta - 1.0) + 316.0 * (theta - 1.0) ** 2
    f2 = 39.8 * f1
    f = np.asarray(freq_hz, dtype=np.float64) / 1e9
    eps = e0 - f * ((e0 - e1) / (f + 1j * f1) + (e1 - e2) / (f + 1j * f2))
    out = np.conj(eps)  # Liebe writes eps' + j eps''; this module uses eps' - j eps''
    out = np.asarray(out)
    return complex(out) if out.ndim == 0 else out


def permittivity(material: str | Material, freq_hz: float | np.ndarray = DEFAULT_FREQ_HZ) -> complex | np.ndarray:
    """Complex relative permittivity ``eps' - j eps''`` of ``material`` at ``freq_hz`` [Hz] (scalar or array)."""
    m = material if isinstance(material, Material) else get_material(material)
    f = np.asarray(freq_hz, dtype=np.float64)
    if m.kind == "debye_water":
        out = np.asarray(water_permittivity_liebe(f, m.temperature_c))
    elif m.kind == "itu":
        a, b, c, d = m.itu_abcd
        fg = f / 1e9
        sigma = c * fg**d
        out = a * fg**b - 1j * sigma / (EPS0_F_PER_M * 2 * math.pi * f)
    elif m.kind == "conductor":
        out = 1.0 - 1j * m.conductivity_s_per_m / (EPS0_F_PER_M * 2 * math.pi * f)
    elif m.kind == "constant":
        out = np.full(f.shape, m.eps, dtype=np.complex128)
    else:
        raise ValueError(f"material {m.name!r}: unknown kind {m.kind!r}")
    out = np.asarray(out)
    return complex(out) if out.ndim == 0 else out


def _sqrt_eps(eps: complex | np.ndarray) -> np.ndarray:
    """Refractive index with a non-negative imaginary loss part: n = n' - j n'' (n'' >= 0)."""
    n = np.sqrt(np.asarray(eps, dtype=np.complex128))
    return np.where(n.imag > 0, np.conj(n), n)


def fresnel_reflection(
    eps: complex | np.ndarray, cos_theta: float | np.ndarray = 1.0, polarization: str = "te"
) -> complex | np.ndarray:
    """Fresnel E-field reflection coefficient of a half-space of permittivity ``eps`` seen from air.

    ``cos_theta`` is the cosine of the incidence angle from the normal; ``polarization`` ``"te"`` (E
    perpendicular to the plane of incidence) or ``"tm"``. At normal incidence both equal
    ``(1 - sqrt(eps)) / (1 + sqrt(eps))`` (TE sign convention).
    """
    eps = np.asarray(eps, dtype=np.complex128)
    c = np.asarray(cos_theta, dtype=np.float64)
    s2 = 1.0 - c**2
    root = _sqrt_eps(eps - s2)
    if polarization == "te":
        r = (c - root) / (c + root)
    elif polarization == "tm":
        r = -(eps * c - root) / (eps * c + root)  # sign chosen so that TE and TM agree at normal incidence
    else:
        raise ValueError(f"polarization must be 'te' or 'tm', got {polarization!r}")
    return complex(r) if r.ndim == 0 else r


def normal_reflection(material: str | Material, freq_hz: float | np.ndarray = DEFAULT_FREQ_HZ) -> complex | np.ndarray:
    """Normal-incidence E-field reflection coefficient (1 - n) / (1 + n) of a thick layer of ``material``."""
    n = _sqrt_eps(permittivity(material, freq_hz))
    r = (1.0 - n) / (1.0 + n)
    return complex(r) if r.ndim == 0 else r


def slab_reflection_transmission(
    material: str | Material | complex,
    thickness_m: float,
    freq_hz: float | np.ndarray = DEFAULT_FREQ_HZ,
    cos_theta: float = 1.0,
    polarization: str = "te",
) -> tuple[np.ndarray, np.ndarray]:
    """Reflection and transmission (E-field, complex) of a homogeneous slab in air, with its Fabry-Perot
    multiple reflections (Orfanidis, "Electromagnetic Waves and Antennas", ch. 6, single dielectric slab).

    Args:
        material: a material name/object or a complex permittivity.
        thickness_m: slab thickness [m].
        freq_hz: frequencies [Hz], scalar or array [K].
        cos_theta: cosine of the incidence angle in air.
        polarization: ``"te"`` or ``"tm"``.

    Returns:
        ``(R, T)`` complex128 arrays shaped like ``freq_hz``. ``T`` is referenced to the slab's two faces
        (the extra phase of the slab over the same thickness of air is included).
    """
    f = np.asarray(freq_hz, dtype=np.float64)
    eps = np.asarray(
        material if isinstance(material, complex | float | int) else permittivity(material, f), dtype=np.complex128
    )
    eps = np.broadcast_to(eps, f.shape)
    r1 = np.asarray(fresnel_reflection(eps, cos_theta, polarization))
    s2 = 1.0 - cos_theta**2
    n_cos = _sqrt_eps(eps - s2)  # n * cos(theta_t)
    k0 = 2 * np.pi * f / C_M_PER_S
    delta = k0 * n_cos * thickness_m  # one-way phase thickness (complex: includes absorption)
    e = np.exp(-2j * delta)
    denom = 1.0 - r1**2 * e
    refl = r1 * (1.0 - e) / denom
    trans = (1.0 - r1**2) * np.exp(-1j * delta) / denom * np.exp(1j * k0 * cos_theta * thickness_m)
    return refl, trans


def roughness_amplitude_factor(
    rms_height_m: float | np.ndarray, cos_theta: float | np.ndarray, wavelength_m: float
) -> float | np.ndarray:
    """Coherent (specular) field reduction of a rough surface with Gaussian heights (Ament 1953):
    ``<exp(j 2 k h cos(theta))> = exp(-8 (pi sigma_h cos(theta) / lambda)^2)``.

    This is the factor on the echo's *amplitude*; the specular *power* drops by its square: sigma_h = 0.3 mm
    at 62 GHz costs 2.6 dB of power, 0.8 mm costs 18.7 dB. (``physics.md`` quotes 1.3 dB / 9 dB, i.e. it
    applies the same expression to power; the Gaussian phase average gives the field factor written here.)
    """
    x = np.pi * np.asarray(rms_height_m, dtype=np.float64) * np.asarray(cos_theta) / wavelength_m
    out = np.exp(-8.0 * x**2)
    return float(out) if out.ndim == 0 else out
