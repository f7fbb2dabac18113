"""Ray-traced clutter with Sionna RT (2.x, CPU via Dr.Jit LLVM) + the analytic container terms.

What is ray-traced and what is analytic
---------------------------------------
A radar on the axis of a small round container sees an edge-diffraction caustic: geometric optics (GO)
gets the on-axis liquid-surface echo wrong (Sionna's water echo came out ~16 dB too strong with edge
diffraction on, ``../shared/docs/physics.md``). So this synthesizer

- **ray-traces the clutter**: every path that touches the table, the source container or a gripper box,
  including the double bounces radar -> source -> liquid -> radar (specular reflection and refraction
  through the thin walls, up to ``max_depth`` interactions);
- takes the **liquid surface, bottom, rim, wall/corner, stream and leakage terms from**
  :class:`sim.echo.analytic.AnalyticSynthesizer` (image method / physical optics), and drops every
  ray-traced path whose interactions all lie on the target container or the liquid (those are the GO
  versions of the analytic terms).

The scene is built once from the first frame (meshes from :mod:`sim.meshes`, written as PLY and loaded as
Sionna ``SceneObject`` s with radio materials from :mod:`sim.materials` at the band's centre frequency);
later frames move the vertex buffers in place through the Mitsuba scene parameters (one ``update()`` per
frame), with the object count constant (absent parts are parked far away), so the path solver does not
recompile. The radar is a transmitter at the radar pose (plus ``tx_offset_m`` in the radar frame) and a
receiver whose reference point is RX0, with a 4-element array along the radar x axis at the spacing of
:func:`sim.echo.adc.beat_signal` (lambda/2 at the centre frequency), paths solved with
``synthetic_array=True`` and ``los=False`` (co-located TX/RX).

Conversion of a Sionna path to an :class:`~sim.echo.base.Echoes` row:

- ``delay_s`` = Sionna ``tau`` (absolute: ``normalize_delays=False``), TX -> ... -> RX0;
- ``amplitude`` = Sionna's path coefficient ``a`` at RX0 for isotropic, vertically polarized antennas
  (spreading, Fresnel/slab coefficients; same ``exp(+j w t)`` convention as :mod:`sim.materials`); the
  ADC applies the element patterns from the arrival direction, so for paths that leave in another
  direction (double bounces) the amplitude carries ``sqrt(G(u_departure) / G(u_arrival))``;
- ``direction`` = the arrival direction (zenith/azimuth ``theta_r, phi_r``) rotated into the radar frame;
- ``velocity_m_per_s`` = ``-f_D lambda / 2`` from Sionna's Doppler, with object velocities taken from the
  displacement of each part's bounding-box centre between consecutive frames (translation only);
- ``label`` = the roles touched, in order, joined by ``+`` (``gripper``, ``source``, ``source+liquid``,
  ``table``, ...).

Dr.Jit's LLVM backend needs Debian's libLLVM 19: ``DRJIT_LIBLLVM_PATH`` is set to it before the first import
(only when unset and the file exists). Sionna, Mitsuba and Dr.Jit are imported when a synthesizer is built,
never when ``sim.echo`` is imported.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from radareye.config import RadarConfig
from sim.echo.base import Echoes
from sim.state import SceneState

#: Debian libllvm19's shared library (Dr.Jit's default LLVM aborts on this machine).
LIBLLVM_PATH = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
#: The Mitsuba variant Sionna RT needs on the CPU.
MITSUBA_VARIANT = "llvm_ad_mono_polarized"
#: Roles whose GO paths are replaced by the analytic terms.
ANALYTIC_ROLES = frozenset({"target", "liquid"})
#: Analytic echo labels that replace the ray-traced container/liquid paths (everything else from the
#: analytic model is clutter that the ray tracer computes instead).
ANALYTIC_LABELS = frozenset({"surface", "bottom", "rim", "wall", "corner", "stream", "leakage"})


def import_sionna() -> Any:
    """Import ``sionna.rt`` on the CPU: set ``DRJIT_LIBLLVM_PATH`` and the Mitsuba variant first.

    Raises ``ImportError`` with the reason when Sionna RT, Mitsuba or the LLVM backend is unavailable.
    """
    if "DRJIT_LIBLLVM_PATH" not in os.environ and os.path.exists(LIBLLVM_PATH):
        os.environ["DRJIT_LIBLLVM_PATH"] = LIBLLVM_PATH
    import mitsuba as mi

    if mi.variant() != MITSUBA_VARIANT:
        mi.set_variant(MITSUBA_VARIANT)
    import sionna.rt as srt

    return srt


@dataclass(frozen=True)
class SolverOptions:
    """Options of the Sionna path solver (``sionna.rt.PathSolver.__call__``).

    ``max_depth`` interactions per path; ``samples_per_src`` rays launched from the TX (candidates; every
    path is then solved exactly by the image method, so the ray count only decides which small objects are
    found); ``refraction`` through thin walls; ``seed`` of the ray launch.
    """

    max_depth: int = 3
    samples_per_src: int = 100_000
    max_num_paths_per_src: int = 100_000
    refraction: bool = True
    diffraction: bool = True
    edge_diffraction: bool = True
    seed: int = 1

    def __post_init__(self) -> None:
        if self.max_depth < 1:
            raise ValueError(f"max_depth must be >= 1, got {self.max_depth}")
        if self.samples_per_src < 1 or self.max_num_paths_per_src < 1:
            raise ValueError("samples_per_src and max_num_paths_per_src must be >= 1")


def euler_zyx(rotation: np.ndarray) -> tuple[float, float, float]:
    """Sionna's orientation angles (alpha, beta, gamma) [rad] of a rotation R = Rz(alpha) Ry(beta) Rx(gamma).

    At the gimbal lock (beta = +-90 deg, e.g. a device looking straight down) gamma is set to 0.
    """
    r = np.asarray(rotation, dtype=np.float64)
    sb = float(np.clip(-r[2, 0], -1.0, 1.0))
    beta = math.asin(sb)
    if math.hypot(r[0, 0], r[1, 0]) > 1e-9:
        alpha = math.atan2(r[1, 0], r[0, 0])
        gamma = math.atan2(r[2, 1], r[2, 2])
    else:
        gamma = 0.0
        alpha = math.atan2(-r[0, 1], r[1, 1])
    return alpha, beta, gamma


def device_rotation(radar_rotation: np.ndarray) -> np.ndarray:
    """World rotation of the Sionna radio devices from the radar's: device x (boresight) = radar z,
    device y (array axis) = radar x, device z = radar y."""
    r = np.asarray(radar_rotation, dtype=np.float64)
    return np.stack([r[:, 2], r[:, 0], r[:, 1]], axis=1)


def radio_material_parameters(material: str, freq_hz: float) -> tuple[float, float]:
    """Sionna's ``(relative_permittivity, conductivity [S/m])`` of a ``sim.materials`` material at ``freq_hz``.

    From ``eps = eps' - j eps''``: ``conductivity = eps'' eps0 2 pi f`` (water at 61.8 GHz: 10.6, ~66 S/m).
    """
    from sim.materials import EPS0_F_PER_M, permittivity

    eps = complex(permittivity(material, freq_hz))
    return float(eps.real), float(-eps.imag * EPS0_F_PER_M * 2.0 * math.pi * freq_hz)


class SionnaSynthesizer:
    """Scene -> ADC with ray-traced clutter (Sionna RT) and the analytic container terms (module docstring).

    Args:
        config: the waveform.
        max_depth, samples_per_src, max_num_paths_per_src, refraction, solver_seed: :class:`SolverOptions`.
        segments, num_gripper_slots, table_half_size_m, table_material: :class:`sim.meshes.MeshLayout`.
        tx_offset_m: TX position relative to RX0 in the radar frame [m] (3,), default co-located.
        analytic: include the analytic surface/bottom/rim/wall/stream/leakage terms (``False``: ray-traced
            paths only, for validating the ray tracer).
        **options: passed on to :class:`sim.echo.analytic.AnalyticSynthesizer` (its ADC and scene options).

    Attributes:
        solve_times_s: wall time of every path solve [s] (the first includes the JIT compilation).
        update_times_s: wall time of every vertex-buffer update [s].
    """

    def __init__(
        self,
        config: RadarConfig,
        *,
        max_depth: int = 3,
        samples_per_src: int = 100_000,
        max_num_paths_per_src: int = 100_000,
        refraction: bool = True,
        diffraction: bool = True,
        edge_diffraction: bool = True,
        solver_seed: int = 1,
        segments: int = 48,
        num_gripper_slots: int = 3,
        table_half_size_m: float = 0.4,
        table_material: str = "wood",
        tx_offset_m: np.ndarray | None = None,
        analytic: bool = True,
        **options: Any,
    ) -> None:
        from sim.meshes import MeshLayout

        self.config = config
        self.solver_options = SolverOptions(
            max_depth, samples_per_src, max_num_paths_per_src, refraction, diffraction, edge_diffraction, solver_seed
        )
        self._layout_options = dict(
            segments=segments,
            num_gripper_slots=num_gripper_slots,
            table_half_size_m=table_half_size_m,
            table_material=table_material,
        )
        MeshLayout(**self._layout_options)  # validate early
        self.tx_offset_m = np.zeros(3) if tx_offset_m is None else np.asarray(tx_offset_m, dtype=np.float64)
        if self.tx_offset_m.shape != (3,):
            raise ValueError(f"tx_offset_m must have 3 values, got shape {self.tx_offset_m.shape}")
        self.freq_hz = float(config.center_freq_hz)
        self.wavelength_m = float(config.wavelength_m)
        self._options = dict(options)
        self._analytic = None
        if analytic:
            from sim.echo.analytic import AnalyticSynthesizer

            self._analytic = AnalyticSynthesizer(config, **options)
        self.srt = import_sionna()
        self.solve_times_s: list[float] = []
        self.update_times_s: list[float] = []
        self._scene: Any = None
        self._objects: dict[str, Any] = {}
        self._roles_by_id: dict[int, str] = {}
        self._vp_keys: dict[str, str] = {}
        self._prev_centres: dict[str, np.ndarray] = {}
        self._prev: tuple[int, float] | None = None
        self._layout: Any = None
        self.last_paths: Any = None
        self._tmp = tempfile.TemporaryDirectory(prefix="radareye-sionna-")

    # ---------------------------------------------------------------------------------------------------
    # Scene construction and update
    # ---------------------------------------------------------------------------------------------------

    def _material(self, name: str, thickness_m: float) -> Any:
        """One Sionna RadioMaterial per (material, thickness) pair (names share the objects' namespace)."""
        key = f"mat-{name}-{thickness_m * 1e3:.3f}mm"
        existing = self._scene.radio_materials.get(key) if self._scene is not None else None
        if existing is not None:
            return existing
        eps_r, sigma = radio_material_parameters(name, self.freq_hz)
        return self.srt.RadioMaterial(
            key, thickness=float(thickness_m), relative_permittivity=eps_r, conductivity=sigma
        )

    def _build(self, state: SceneState) -> None:
        import mitsuba as mi

        from sim.meshes import MeshLayout, scene_parts, write_ply

        srt = self.srt
        self._layout = MeshLayout.for_state(state, **dict(self._layout_options))
        parts = scene_parts(state, self._layout)
        scene = srt.load_scene()
        scene.frequency = self.freq_hz
        self._scene = scene
        materials: dict[str, Any] = {}
        objects = []
        for part in parts:
            key = (part.material, part.thickness_m)
            if key not in materials:
                materials[key] = self._material(*key)
            path = write_ply(part, Path(self._tmp.name) / f"{part.name}.ply")
            objects.append(srt.SceneObject(fname=str(path), name=f"obj-{part.name}", radio_material=materials[key]))
        scene.add(objects)
        self._objects = {p.name: o for p, o in zip(parts, objects, strict=True)}
        self._roles_by_id = {int(o.object_id): p.role for p, o in zip(parts, objects, strict=True)}
        self._part_role = {p.name: p.role for p in parts}
        self._vp_keys = {p.name: o.mi_mesh.id() + ".vertex_positions" for p, o in zip(parts, objects, strict=True)}
        for o in objects:
            o.velocity = mi.Vector3f(0.0, 0.0, 0.0)

        lam = self.wavelength_m
        d_m = lam / 2.0  # the ADC model's default spacing (sim.echo.adc.beat_signal)
        n_rx = self.config.num_rx
        pattern = srt.antenna_pattern.antenna_pattern_registry.get("iso")(polarization="V")
        offsets = np.arange(n_rx) * d_m / lam  # in wavelengths, RX0 at the device position
        scene.rx_array = srt.AntennaArray(pattern, mi.Point3f(np.zeros(n_rx), offsets, np.zeros(n_rx)))
        scene.tx_array = srt.PlanarArray(num_rows=1, num_cols=1, pattern="iso", polarization="V")
        pos_rx, pos_tx, angles = self._device_placement(state)
        scene.add(
            srt.Transmitter(
                "radar-tx", position=mi.Point3f(*map(float, pos_tx)), orientation=mi.Point3f(*map(float, angles))
            )
        )
        scene.add(
            srt.Receiver(
                "radar-rx", position=mi.Point3f(*map(float, pos_rx)), orientation=mi.Point3f(*map(float, angles))
            )
        )
        self._solver = srt.PathSolver()
        self._source_material = state.source.material if state.source is not None else None

    def _device_placement(self, state: SceneState) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
        r = np.asarray(state.radar.rotation, dtype=np.float64)
        pos_rx = np.asarray(state.radar.position_m, dtype=np.float64)
        return pos_rx, pos_rx + r @ self.tx_offset_m, euler_zyx(device_rotation(r))

    def _update(self, state: SceneState) -> None:
        import drjit as dr
        import mitsuba as mi

        from sim.meshes import scene_parts

        t0 = time.perf_counter()
        if len(state.gripper) > self._layout.num_gripper_slots:
            self._build(state)  # more boxes than slots: rebuild (the next solve recompiles)
        parts = scene_parts(state, self._layout, self._source_material)
        params = self._scene.mi_scene_params
        dt = None
        if self._prev is not None and state.frame == self._prev[0] + 1 and state.time_s > self._prev[1]:
            dt = state.time_s - self._prev[1]
        for part in parts:
            obj = self._objects[part.name]
            if obj.radio_material.name != self._material(part.material, part.thickness_m).name:
                mat = self._material(part.material, part.thickness_m)
                if self._scene.radio_materials.get(mat.name) is None:
                    self._scene.add(mat)
                obj.radio_material = mat
            params[self._vp_keys[part.name]] = mi.Float(part.vertices_m.astype(np.float32).ravel())
            centre = 0.5 * (part.vertices_m.min(axis=0) + part.vertices_m.max(axis=0))
            prev = self._prev_centres.get(part.name)
            vel = np.zeros(3) if (dt is None or prev is None or part.parked) else (centre - prev) / dt
            if np.linalg.norm(vel) > 50.0:  # parked <-> placed jump, not motion
                vel = np.zeros(3)
            obj.velocity = mi.Vector3f(*map(float, vel))
            self._prev_centres[part.name] = centre
        params.update()
        pos_rx, pos_tx, angles = self._device_placement(state)
        tx, rx = self._scene.get("radar-tx"), self._scene.get("radar-rx")
        tx.position, rx.position = mi.Point3f(*map(float, pos_tx)), mi.Point3f(*map(float, pos_rx))
        tx.orientation = rx.orientation = mi.Point3f(*map(float, angles))
        dr.eval()
        self._prev = (state.frame, state.time_s)
        self.update_times_s.append(time.perf_counter() - t0)

    # ---------------------------------------------------------------------------------------------------
    # Paths -> Echoes
    # ---------------------------------------------------------------------------------------------------

    def traced_echoes(self, state: SceneState, include_container: bool = False) -> Echoes:
        """The ray-traced paths of ``state`` as Echoes (isotropic-antenna amplitudes, module docstring).

        ``include_container`` keeps the GO paths that touch only the target container and the liquid (for
        validation; the synthesizer replaces them by the analytic terms).
        """
        if self._scene is None:
            self._build(state)
        self._update(state)
        o = self.solver_options
        t0 = time.perf_counter()
        paths = self._solver(
            self._scene,
            max_depth=o.max_depth,
            max_num_paths_per_src=o.max_num_paths_per_src,
            samples_per_src=o.samples_per_src,
            synthetic_array=True,
            los=False,
            specular_reflection=True,
            diffuse_reflection=False,
            refraction=o.refraction,
            diffraction=o.diffraction,
            edge_diffraction=o.edge_diffraction,
            seed=o.seed,
        )
        a_re, a_im = (np.asarray(x.numpy()) for x in paths.a)
        tau = paths.tau.numpy()
        self.last_paths = paths
        self.solve_times_s.append(time.perf_counter() - t0)
        return self._to_echoes(state, paths, a_re, a_im, tau, include_container)

    def _to_echoes(
        self, state: SceneState, paths: Any, a_re: np.ndarray, a_im: np.ndarray, tau: np.ndarray, keep_all: bool
    ) -> Echoes:
        # a: [rx=1, rx_ant, tx=1, tx_ant=1, P], the path coefficient without the delay phase; RX0 is the
        # device's reference point, so element 0 carries no synthetic-array phase
        amp = (a_re + 1j * a_im)[0, 0, 0, 0, :].astype(np.complex128)
        tau = np.asarray(tau, dtype=np.float64).reshape(-1)
        valid = np.asarray(paths.valid.numpy()).reshape(-1).astype(bool)
        theta_r, phi_r = paths.theta_r.numpy().reshape(-1), paths.phi_r.numpy().reshape(-1)
        theta_t, phi_t = paths.theta_t.numpy().reshape(-1), paths.phi_t.numpy().reshape(-1)
        doppler = paths.doppler.numpy().reshape(-1)
        objects = np.asarray(paths.objects.numpy()).reshape(-1, tau.shape[0])  # [depth, P]
        interactions = np.asarray(paths.interactions.numpy()).reshape(-1, tau.shape[0])
        labels = []
        keep = valid & (np.abs(amp) > 0)
        refraction = int(self.srt.InteractionType.REFRACTION)
        for p in range(tau.shape[0]):
            hits = [
                (self._roles_by_id.get(int(obj), "?"), int(it))
                for obj, it in zip(objects[:, p], interactions[:, p], strict=True)
                if it
            ]
            labels.append("+".join(role for role, _ in hits))
            # a path that only transmits through clutter but reflects/diffracts on the container or liquid is
            # a (GO) container term: the analytic model owns it
            turning = {role for role, it in hits if it != refraction}
            if not keep_all and turning and turning <= ANALYTIC_ROLES:
                keep[p] = False
        world_arr = _unit(theta_r, phi_r)
        world_dep = _unit(theta_t, phi_t)
        r = np.asarray(state.radar.rotation, dtype=np.float64)
        u_arr = world_arr @ r  # world -> radar frame
        u_dep = world_dep @ r
        if self._analytic_pattern() is not None:
            pat = self._analytic_pattern()
            g_arr = pat.power_gain(u_arr)
            g_dep = pat.power_gain(u_dep)
            with np.errstate(divide="ignore", invalid="ignore"):
                corr = np.where(g_arr > 0, np.sqrt(g_dep / g_arr), 0.0)
            amp = amp * corr
        idx = np.flatnonzero(keep)
        return Echoes(
            delay_s=tau[idx],
            amplitude=amp[idx],
            direction=u_arr[idx],
            velocity_m_per_s=-doppler[idx] * self.wavelength_m / 2.0,
            label=np.array([labels[i] for i in idx], dtype=object),
        )

    def _analytic_pattern(self) -> Any:
        """The element pattern the ADC applies (``antenna`` option, default the ISK pattern), or None."""
        from sim.echo.adc import ISK_PATTERN

        return self._options.get("antenna", ISK_PATTERN)

    # ---------------------------------------------------------------------------------------------------
    # Public API
    # ---------------------------------------------------------------------------------------------------

    def echoes(self, state: SceneState) -> Echoes:
        """All paths of ``state``: ray-traced clutter + the analytic container terms (module docstring)."""
        traced = self.traced_echoes(state)
        if self._analytic is None:
            return traced
        analytic = self._analytic.echoes(state)
        mask = np.array([str(lbl) in ANALYTIC_LABELS for lbl in analytic.label], dtype=bool)
        kept = Echoes(
            analytic.delay_s[mask],
            analytic.amplitude[mask],
            analytic.direction[mask],
            analytic.velocity_m_per_s[mask],
            analytic.label[mask],
        )
        return Echoes.concat([kept, traced])

    def frame(self, state: SceneState, rng: np.random.Generator) -> np.ndarray:
        """The raw ADC frame of ``state``: complex64 [chirps, rx, samples] in ADC counts."""
        from sim.echo.adc import adc_from_echoes

        return adc_from_echoes(self.echoes(state), self.config, rng)


def _unit(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vectors [P, 3] from zenith ``theta`` and azimuth ``phi`` [rad]."""
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=1).astype(np.float64)


__all__ = ["SionnaSynthesizer", "SolverOptions", "import_sionna", "euler_zyx", "radio_material_parameters"]
