"""Ray-traced clutter with Sionna RT (2.x, CPU via Dr.Jit LLVM) + the analytic container terms.

What is ray-traced and what is analytic
---------------------------------------
A radar on the axis of a small round container sees an edge-diffraction caustic: geometric optics (GO)
gets the on-axis liquid-surface echo wrong (Sionna's water echo came out ~16 dB too strong with edge
diffraction on, ``../shared/docs/physics.md``). So this synthesizer

- **ray-traces the clutter**: the source container, the liquid left in it (its horizontal free surface,
  seen through the cup's wall or opening), the gripper boxes and the table (specular reflection,
  refraction through the thin walls, wedge and free-edge diffraction, up to ``max_depth`` interactions),
  including the double bounces radar -> source/gripper -> liquid -> radar. These replace the analytic
  model's ``gripper``, ``source_wall``, ``source_bottom`` and ``double`` terms;
- keeps **every other term of** :class:`sim.echo.analytic.AnalyticSynthesizer`: ``surface`` (image
  method), ``surface_edge`` (physical-optics opening ring), ``surface_diffuse``, ``bottom``/``bottom_edge``,
  ``table_below`` (through an empty container), ``rim``, ``table`` (the PO ring of the container's shadow
  on the table, which GO cannot produce: a shadow boundary is no mesh edge) and ``stream`` (a mm-thin
  column is no ray-optics object), plus the ADC's leakage. A ray-traced path that touches the target
  container or the liquid without turning (reflecting/diffracting) on the source or the gripper is the
  GO/UTD version of one of these terms and is dropped (also when it passes *through* a clutter wall).
  Instead the analytic terms are **shadowed**: each is multiplied by the two-way slab transmission of the
  clutter sheets its straight line of sight crosses (:meth:`SionnaSynthesizer.clutter_transmission`; a PP
  2 mm sheet 0.92 two-way, source water or the metal gripper ~0). Shadow edges are hard (no diffraction into the
  shadow), a first-order model.

The scene is built once from the first frame (meshes from :mod:`sim.meshes`, written as PLY and loaded as
Sionna ``SceneObject`` s with radio materials from :mod:`sim.materials` at the band's centre frequency,
``conductivity = eps'' eps0 omega``, each sheet a slab of the part's thickness); later frames move the
vertex buffers in place through the Mitsuba scene parameters (one ``update()`` per frame, ~1.5 ms), with
the object count constant (absent parts are parked far away), so the path solver does not recompile. The
radar is a transmitter at the radar pose (plus ``tx_offset_m`` in the radar frame) and a receiver whose
reference point is RX0, with a 4-element array along the radar x axis at the shared ADC model's spacing
(:class:`sim.echo.adc.AdcSynthesis`, lambda/2 at the centre frequency), paths solved with
``synthetic_array=True`` and ``los=False`` (co-located TX/RX). Isotropic, vertically polarized elements.

Conversion of a Sionna path to an :class:`~sim.echo.base.Echoes` row:

- ``delay_s`` = Sionna's absolute path delay ``Paths.tau`` (never normalized), TX -> ... -> RX0;
- ``amplitude`` = Sionna's path coefficient ``Paths.a`` of element 0 (= RX0, no synthetic-array phase):
  spreading and Fresnel/slab coefficients, without the delay phase, in the ``exp(+j w t)`` convention of
  :mod:`sim.materials` (a flat plate gives ``Gamma lambda / (4 pi 2R)`` to 1e-7, tested); the ADC applies
  the element patterns from the arrival direction, so a path that leaves in another direction (double
  bounces) carries ``sqrt(G(u_departure) / G(u_arrival))``;
- ``direction`` = the arrival direction (``theta_r, phi_r``) rotated into the radar frame; Sionna's array
  phases ``a_m / a_0 = exp(+j k m d u_x)`` are the ADC model's ``exp(-j 2 pi f m d u_x / c)`` in its
  conjugate beat convention (tested);
- ``velocity_m_per_s`` = ``-f_D lambda / 2`` from Sionna's Doppler, with object velocities from the
  displacement of each part's bounding-box centre between consecutive frames (translation only; a jump in
  the frame index gives 0);
- ``label`` = ``rt:`` + the roles touched, in order, joined by ``+`` (``rt:gripper``, ``rt:source``,
  ``rt:source+liquid``, ``rt:table``, ...).

Path bookkeeping: a path Sionna returns twice (a specular point on a vertex shared by several triangles)
is kept once; a multi-bounce path whose reciprocal twin the ray launch missed gets it added
(``complete_reciprocal``). The set of paths found is not converged in the ray count with diffraction
on: over 17 pouring frames (60-380, every 20th) the traced clutter's total power (ISK gains) with 1e5
rays was within 1 dB of 1e6 rays on 11 frames, 2.3-8 dB low on 5 and 30 dB low on one (a missed
gripper+source path); 3e6 rays lost a path that 1e6 found. Raise ``samples_per_src`` (cost ~linear)
where single frames matter.

Cost (2-core CPU shared with other jobs, load 3-7): first solve of a new scene 1-3.3 s with a cold kernel
cache (``~/.drjit``), 0.1-1 s warm; later solves of the pouring scene ~35 ms specular-only and 75-105 ms
with diffraction (the default) at load ~3, 150-220 ms at load ~6.5; 1e6 rays ~3.7x the 1e5 time. The
vertex/velocity update is ~1.5 ms (6-16 ms under load). ``python -m sim.echo.sionna_rt`` measures it.

Dr.Jit's LLVM backend needs Debian's libLLVM 19: ``DRJIT_LIBLLVM_PATH`` is set to it before the first import
(only when unset and the file exists), and the ``llvm_ad_mono_polarized`` variant is selected before
``sionna.rt`` is imported. Sionna, Mitsuba and Dr.Jit are imported when a synthesizer is built, never when
``sim.echo`` is imported.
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
from radareye.constants import C_M_PER_S
from sim.echo.base import Echoes
from sim.state import SceneState

#: Debian libllvm19's shared library (Dr.Jit's default LLVM aborts on this machine).
LIBLLVM_PATH = "/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1"
#: The Mitsuba variant Sionna RT needs on the CPU.
MITSUBA_VARIANT = "llvm_ad_mono_polarized"
#: Prefix of the ray-traced paths' labels (``rt:gripper``, ``rt:source+liquid``, ``rt:table``).
TRACED_PREFIX = "rt:"
#: Roles of the target container and its liquid (the analytic model's territory).
CONTAINER_ROLES = frozenset({"target", "liquid"})
#: Roles of the clutter the ray tracer owns.
CLUTTER_ROLES = frozenset({"source", "source_liquid", "gripper"})
#: Analytic echo labels replaced by ray-traced paths; every other analytic term (surface, surface_edge,
#: surface_diffuse, bottom, bottom_edge, table_below, rim, table, stream) is kept.
REPLACED_ANALYTIC_LABELS = frozenset({"gripper", "source_wall", "source_bottom", "double"})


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
    path is then solved exactly by the image method, so the ray count only decides which paths are
    found); ``refraction`` through thin walls; ``diffraction`` on wedges and ``edge_diffraction`` on free
    edges (thin-sheet rims, plate edges); ``seed`` of the ray launch.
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
        max_depth, samples_per_src, max_num_paths_per_src, refraction, diffraction, edge_diffraction,
            solver_seed: :class:`SolverOptions`.
        segments, num_gripper_slots, table_half_size_m, table_material: :class:`sim.meshes.MeshLayout`.
        tx_offset_m: TX position relative to RX0 in the radar frame [m] (3,), default co-located.
        analytic: include the analytic container/stream terms (``False``: ray-traced paths only, for
            validating the ray tracer).
        complete_reciprocal: add the missing reciprocal twin of multi-bounce paths (:func:`_complete_reciprocal`).
        shadowing: multiply the analytic terms by the two-way transmission through the clutter in their
            line of sight (:meth:`clutter_transmission`).
        **options: passed on to :class:`sim.echo.analytic.AnalyticSynthesizer` (its term options and the
            ADC options of :class:`sim.echo.adc.AdcSynthesis`; its ``double_bounce`` is forced off); with
            ``analytic=False`` to :class:`~sim.echo.adc.AdcSynthesis` only.

    ``echoes(state, rng=None)`` -> Echoes; ``frame(state, rng)`` -> complex64 [chirps, rx, samples] ADC
    counts; ``traced_echoes(state, include_container=False)`` -> the ray-traced paths alone.

    Attributes:
        solve_times_s: wall time of every path solve + conversion [s] (the first includes the JIT).
        update_times_s: wall time of every vertex-buffer/velocity/device update [s].
        last_paths: the last ``sionna.rt.Paths``; last_echoes: the last ``echoes()`` result.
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
        complete_reciprocal: bool = True,
        shadowing: bool = True,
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
        self.complete_reciprocal = bool(complete_reciprocal)
        self.shadowing = bool(shadowing)
        self._analytic: Any = None
        if analytic:
            from sim.echo.analytic import AnalyticSynthesizer

            # the ray tracer computes the double bounces; the analytic ones are dropped anyway
            self._analytic = AnalyticSynthesizer(config, **{**options, "double_bounce": False})
            self.adc = self._analytic.adc
        else:
            from sim.echo.adc import AdcSynthesis

            self.adc = AdcSynthesis(config, **options)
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
        self.last_echoes: Echoes | None = None
        self._last_parts: tuple[SceneState, list[Any]] | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="radareye-sionna-")

    # ---------------------------------------------------------------------------------------------------
    # Scene construction and update
    # ---------------------------------------------------------------------------------------------------

    @staticmethod
    def _material_name(name: str, thickness_m: float) -> str:
        return f"rm-{name}-{thickness_m * 1e3:.3f}mm"  # Sionna strips a "mat-" prefix

    def _material(self, name: str, thickness_m: float) -> Any:
        """One Sionna RadioMaterial per (material, thickness) pair (names share the objects' namespace)."""
        key = self._material_name(name, thickness_m)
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
        self._vp_keys = {p.name: o.mi_mesh.id() + ".vertex_positions" for p, o in zip(parts, objects, strict=True)}
        for o in objects:
            o.velocity = mi.Vector3f(0.0, 0.0, 0.0)
        self._velocities: dict[str, np.ndarray] = {p.name: np.zeros(3) for p in parts}
        self._prev_centres = {}

        lam = self.wavelength_m
        d_m = self.adc.rx_spacing_m  # the shared ADC model's spacing (lambda/2 at the centre by default)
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
        if state.source is not None:
            self._source_material = state.source.material  # a parked source keeps its last material
        parts = scene_parts(state, self._layout, self._source_material)
        self._last_parts = (state, parts)
        params = self._scene.mi_scene_params
        dt = None
        if self._prev is not None and state.frame == self._prev[0] + 1 and state.time_s > self._prev[1]:
            dt = state.time_s - self._prev[1]
        for part in parts:
            obj = self._objects[part.name]
            if obj.radio_material.name != self._material_name(part.material, part.thickness_m):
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
            if not np.array_equal(vel, self._velocities.get(part.name)):
                obj.velocity = mi.Vector3f(*map(float, vel))
                self._velocities[part.name] = vel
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
        echoes = self._to_echoes(state, paths, a_re, a_im, tau, include_container)
        self.solve_times_s.append(time.perf_counter() - t0)
        return echoes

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
        objects = np.asarray(paths.objects.numpy())
        objects = objects.reshape(objects.shape[0], tau.shape[0])  # [depth, P]
        interactions = np.asarray(paths.interactions.numpy())
        interactions = interactions.reshape(interactions.shape[0], tau.shape[0])
        labels = []
        chains: list[tuple[int, ...]] = []
        keep = valid & (np.abs(amp) > 0)
        refraction = int(self.srt.InteractionType.REFRACTION)
        for p in range(tau.shape[0]):
            hits = [
                (self._roles_by_id.get(int(obj), "?"), int(it))
                for obj, it in zip(objects[:, p], interactions[:, p], strict=True)
                if it
            ]
            chains.append(tuple(int(obj) for obj, it in zip(objects[:, p], interactions[:, p], strict=True) if it))
            labels.append(TRACED_PREFIX + "+".join(role for role, _ in hits))
            # a path that touches the target container or the liquid without turning (reflecting or
            # diffracting) on the source or the gripper is a GO/UTD version of an analytic container term
            # (surface, bottom, rim, table through the bottom, also when seen through a clutter wall)
            touches_container = any(role in CONTAINER_ROLES for role, _ in hits)
            turns_on_clutter = any(role in CLUTTER_ROLES and it != refraction for role, it in hits)
            if not keep_all and touches_container and not turns_on_clutter:
                keep[p] = False
        idx = np.flatnonzero(keep)
        r = np.asarray(state.radar.rotation, dtype=np.float64)
        u_arr = _unit(theta_r, phi_r)[idx] @ r  # world -> radar frame
        u_dep = _unit(theta_t, phi_t)[idx] @ r
        tau, amp, vel = tau[idx], amp[idx], -doppler[idx] * self.wavelength_m / 2.0
        labels = [labels[i] for i in idx]
        chains = [chains[i] for i in idx]
        uniq = _unique_paths(tau, u_arr, u_dep, chains)
        tau, amp, vel, u_arr, u_dep = tau[uniq], amp[uniq], vel[uniq], u_arr[uniq], u_dep[uniq]
        labels, chains = [labels[i] for i in uniq], [chains[i] for i in uniq]
        if self.complete_reciprocal:
            tau, amp, vel, u_arr, u_dep, labels = _complete_reciprocal(tau, amp, vel, u_arr, u_dep, labels, chains)
        pat = self.adc.antenna
        if pat is not None:
            g_arr = pat.power_gain(u_arr)
            g_dep = pat.power_gain(u_dep)
            with np.errstate(divide="ignore", invalid="ignore"):
                amp = amp * np.where(g_arr > 0, np.sqrt(g_dep / g_arr), 0.0)
        return Echoes(
            delay_s=tau,
            amplitude=amp,
            direction=u_arr,
            velocity_m_per_s=vel,
            label=np.array(labels, dtype=object),
        )

    # ---------------------------------------------------------------------------------------------------
    # Public API
    # ---------------------------------------------------------------------------------------------------

    def echoes(self, state: SceneState, rng: np.random.Generator | None = None) -> Echoes:
        """All paths of ``state``: the analytic container terms + the ray-traced clutter (module docstring).

        ``rng`` draws the analytic model's fading terms (default: seeded with ``state.frame``).
        """
        traced = self.traced_echoes(state)
        if self._analytic is None:
            self.last_echoes = traced
            return traced
        analytic = self._analytic.echoes(state, rng)
        mask = np.array([str(lbl) not in REPLACED_ANALYTIC_LABELS for lbl in analytic.label], dtype=bool)
        amplitude = analytic.amplitude[mask]
        if self.shadowing:
            amplitude = amplitude * self.clutter_transmission(state, analytic.direction[mask], analytic.delay_s[mask])
        kept = Echoes(
            analytic.delay_s[mask],
            amplitude,
            analytic.direction[mask],
            analytic.velocity_m_per_s[mask],
            analytic.label[mask],
        )
        self.last_echoes = Echoes.concat([kept, traced])
        return self.last_echoes

    def clutter_transmission(self, state: SceneState, direction: np.ndarray, delay_s: np.ndarray) -> np.ndarray:
        """Two-way field transmission through the clutter between the radar and each analytic path's point.

        For unit directions [P, 3] (radar frame) and round-trip delays [P] [s], the segment from the radar to
        the reflection point (at ``c delay / 2``, stopped 1 mm short) is intersected with the source
        container's, the source liquid's and the gripper's triangles (:func:`sim.meshes.ray_crossings`);
        every crossing multiplies the path by ``T^2``, ``T`` the slab transmission of
        :func:`sim.materials.slab_reflection_transmission` (TE, at the crossing's incidence angle): PP 2 mm
        ~0.96 each way, water or metal ~0 (blocked). A closed box is crossed twice (its two faces). The
        target container, its liquid and the table belong to the analytic terms themselves and are skipped.
        Returns complex128 [P].
        """
        from sim.materials import slab_reflection_transmission
        from sim.meshes import ray_crossings, scene_parts

        u = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
        factor = np.ones(u.shape[0], dtype=np.complex128)
        if u.shape[0] == 0:
            return factor
        if self._layout is None:
            from sim.meshes import MeshLayout

            self._layout = MeshLayout.for_state(state, **dict(self._layout_options))
        d = u @ np.asarray(state.radar.rotation, dtype=np.float64).T  # radar frame -> world
        origin = np.repeat(np.asarray(state.radar.position_m, dtype=np.float64)[None, :], u.shape[0], axis=0)
        max_t = np.asarray(delay_s, dtype=np.float64) * (C_M_PER_S / 2.0) - 1e-3
        last = self._last_parts
        parts = (
            last[1]
            if last is not None and last[0] is state
            else scene_parts(state, self._layout, self._source_material)
        )
        for part in parts:
            if part.parked or part.role not in CLUTTER_ROLES:
                continue
            rays, cos = ray_crossings(origin, d, max_t, part)
            for ray, c in zip(rays, cos, strict=True):
                _, trans = slab_reflection_transmission(part.material, part.thickness_m, self.freq_hz, float(c))
                factor[ray] *= complex(trans) ** 2
        return factor

    def frame(self, state: SceneState, rng: np.random.Generator) -> np.ndarray:
        """The raw ADC frame of ``state``: complex64 [chirps, rx, samples] in ADC counts (fading and noise
        from ``rng``), through the same :class:`sim.echo.adc.AdcSynthesis` as the analytic synthesizer."""
        return self.adc(self.echoes(state, rng), rng)


def _unique_paths(
    tau: np.ndarray, u_arr: np.ndarray, u_dep: np.ndarray, chains: list[tuple[int, ...]], tol_s: float = 1e-14
) -> np.ndarray:
    """Indices of the paths to keep when the same path was found twice (a specular point on an edge or a
    vertex shared by several triangles, e.g. the centre of a fan-triangulated disc validates once per
    triangle; the float32 image-method solutions then differ by up to ~1e-4 in direction): same object
    chain, delay within ``tol_s`` (3 um of path) and directions within 1e-3 (0.06 deg)."""
    keep: list[int] = []
    for p in range(len(tau)):
        duplicate = any(
            chains[q] == chains[p]
            and abs(tau[q] - tau[p]) < tol_s
            and np.abs(u_arr[q] - u_arr[p]).max() < 1e-3
            and np.abs(u_dep[q] - u_dep[p]).max() < 1e-3
            for q in keep
        )
        if not duplicate:
            keep.append(p)
    return np.array(keep, dtype=int)


def _complete_reciprocal(
    tau: np.ndarray,
    amp: np.ndarray,
    vel: np.ndarray,
    u_arr: np.ndarray,
    u_dep: np.ndarray,
    labels: list[str],
    chains: list[tuple[int, ...]],
    tol_s: float = 1e-13,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Add the reverse of every multi-interaction path whose reverse the ray launch missed.

    With co-located TX/RX and identical (isotropic, co-polarized) elements, reciprocity gives the path
    A -> B its twin B -> A: same delay, coefficient and path-length rate, departure and arrival directions
    swapped. The shooting-and-bouncing search finds each of the two only when some ray follows it, so a
    found path is completed with its missing twin (within ``tol_s`` in delay, 30 um).
    """
    extra = []
    for p, chain in enumerate(chains):
        if len(chain) < 2 or chain == chain[::-1]:
            continue
        rev = chain[::-1]
        if not any(c == rev and abs(tau[q] - tau[p]) < tol_s for q, c in enumerate(chains)):
            extra.append(p)
    if not extra:
        return tau, amp, vel, u_arr, u_dep, labels
    e = np.array(extra)
    prefix_len = len(TRACED_PREFIX)
    rev_labels = [TRACED_PREFIX + "+".join(labels[p][prefix_len:].split("+")[::-1]) for p in extra]
    return (
        np.concatenate([tau, tau[e]]),
        np.concatenate([amp, amp[e]]),
        np.concatenate([vel, vel[e]]),
        np.concatenate([u_arr, u_dep[e]]),
        np.concatenate([u_dep, u_arr[e]]),
        labels + rev_labels,
    )


def _unit(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """Unit vectors [P, 3] from zenith ``theta`` and azimuth ``phi`` [rad]."""
    st = np.sin(theta)
    return np.stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)], axis=1).astype(np.float64)


__all__ = ["SionnaSynthesizer", "SolverOptions", "import_sionna", "euler_zyx", "radio_material_parameters"]


def main(argv: list[str] | None = None) -> int:
    """Time the synthesizer on a scenario: ``python -m sim.echo.sionna_rt --scenario pour-basic-v1``.

    Prints the first solve (JIT compilation included) and the median / 90th percentile of the later ones,
    the vertex-update time and the labels of the traced paths. Measurements, not assertions.
    """
    import argparse
    from collections import Counter

    from radareye.config import default_config
    from sim.scene import PourScene

    ap = argparse.ArgumentParser(prog="python -m sim.echo.sionna_rt", description=main.__doc__)
    ap.add_argument("--scenario", default="pour-basic-v1")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=400, help="scene frames to generate")
    ap.add_argument("--stride", type=int, default=10, help="synthesize every N-th frame")
    ap.add_argument("--samples-per-src", type=int, default=100_000)
    ap.add_argument("--max-depth", type=int, default=3)
    ap.add_argument("--no-diffraction", action="store_true")
    ap.add_argument("--traced-only", action="store_true", help="skip the analytic terms")
    args = ap.parse_args(argv)
    cfg = default_config()
    states = list(PourScene(args.scenario, seed=args.seed).states(n_frames=args.frames))[:: args.stride]
    synth = SionnaSynthesizer(
        cfg,
        samples_per_src=args.samples_per_src,
        max_depth=args.max_depth,
        diffraction=not args.no_diffraction,
        edge_diffraction=not args.no_diffraction,
        analytic=not args.traced_only,
    )
    labels: Counter[str] = Counter()
    rng = np.random.default_rng(args.seed)
    frame_s = []
    for state in states:
        t0 = time.perf_counter()
        synth.frame(state, rng)
        frame_s.append(time.perf_counter() - t0)
        labels.update(str(lbl) for lbl in synth.last_echoes.label)
    solve = np.array(synth.solve_times_s)
    upd = np.array(synth.update_times_s)
    print(f"{len(states)} frames of {args.scenario} (every {args.stride}th), depth {args.max_depth}, "
          f"{args.samples_per_src} rays, diffraction {'off' if args.no_diffraction else 'on'}")  # fmt: skip
    print(f"first solve (JIT): {solve[0]:.3f} s; later solves: median {1e3 * np.median(solve[1:]):.1f} ms, "
          f"p90 {1e3 * np.percentile(solve[1:], 90):.1f} ms")  # fmt: skip
    print(f"vertex/velocity update: median {1e3 * np.median(upd[1:]):.2f} ms; whole frame() median "
          f"{1e3 * np.median(frame_s[1:]):.1f} ms")  # fmt: skip
    print("paths by label:", dict(labels.most_common()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
