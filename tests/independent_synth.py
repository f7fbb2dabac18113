"""An independent closed-form FMCW capture writer for the acceptance tests.

Deliberately shares nothing with the code under test: it imports nothing from ``radareye`` or ``sim``,
parses the few .cfg commands it needs itself, and writes the DCA1000 2-lane layout itself from
``../shared/docs/iwr6843.md``:

- Per chirp, per enabled RX in channelCfg order, complex samples in pairs ``X0(n) X0(n+1) X1(n) X1(n+1)``
  ("IIQQ"), int16 little-endian, with (X0, X1) = (I, Q) for ``adcbufCfg`` sampleSwap 0 and (Q, I) for 1.
- File order: frames, loops, chirps of the loop (TDM: one TX each), RX, samples.

Signal model (device sign convention: positive beat frequency, a target at one-way range R peaks at FFT bin
+R * 2 * slope * N / (c * fs)): for chirp c, RX m, sample k,

    x[c, m, k] = sum_p A_p exp(j (phi_p + 2 pi (f_k tau_pcm - slope tau_pcm^2 / 2)))
    f_k = startFreq + slope * (adcStart + k / fs)
    tau_pcm = 2 R_p(t_c) / c - (m d + x_tx(c)) sin(theta_p) / c,   d = lambda / 2 at the band centre

(the second phase term is the residual video phase, ~1e-3 rad here). Start frequency, slope and times are
quantized as the device does (startFreq LSB 2.7e9 / 2**26 Hz, slope LSB 2.7e9 * 900 / 2**26 Hz/us, 10 ns).
Chirp c of a frame starts at t_c = c * (idle + rampEnd) after the frame start, so moving scatterers move
between chirps. Complex white Gaussian noise is added, then rounding to int16 with clipping.

Scene (all lengths in metres; level above the container's inner bottom): a mirror surface straight below
the radar (specular path, range H - level, angle 0 while the radar's vertical meets the opening), amplitude
|Gamma| lambda / (4 pi 2R) times a system gain in ADC counts; the bottom (when empty); two rim points and two
table points (the ring's stationary points in the array plane); TX->RX leakage at ~3 cm; and while pouring a
strong moving interferer whose range crosses the surface's range, plus weak flickering stream points.
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

C_LIGHT_M_PER_S = 299_792_458.0
FREQ_SCALE_HZ = 2.7e9
START_LSB_HZ = FREQ_SCALE_HZ / 2**26
SLOPE_LSB_HZ_PER_S = FREQ_SCALE_HZ * 900.0 / 2**26 * 1e6  # Hz/us -> Hz/s
TIME_LSB_S = 10e-9


# ---------------------------------------------------------------------------------------------------------
# .cfg (only what the synthesizer needs), parsed here on purpose
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Waveform:
    """The waveform of a .cfg as the synthesizer needs it (SI units)."""

    start_freq_hz: float
    slope_hz_per_s: float
    idle_s: float
    adc_start_s: float
    ramp_end_s: float
    num_samples: int
    sample_rate_hz: float
    rx_channels: tuple[int, ...]
    tx_per_chirp: tuple[int, ...]  # TX index of each chirp of one loop
    num_loops: int
    period_s: float
    sample_swap: int

    @property
    def chirps_per_frame(self) -> int:
        return len(self.tx_per_chirp) * self.num_loops

    @property
    def freqs_hz(self) -> np.ndarray:
        k = np.arange(self.num_samples, dtype=np.float64)
        return self.start_freq_hz + self.slope_hz_per_s * (self.adc_start_s + k / self.sample_rate_hz)

    @property
    def wavelength_m(self) -> float:
        f = self.freqs_hz
        return C_LIGHT_M_PER_S / (0.5 * (f[0] + f[-1]))

    @property
    def bandwidth_hz(self) -> float:
        return self.slope_hz_per_s * self.num_samples / self.sample_rate_hz

    @property
    def range_bin_m(self) -> float:
        return C_LIGHT_M_PER_S / (2.0 * self.bandwidth_hz)

    @property
    def frame_bytes(self) -> int:
        return self.chirps_per_frame * len(self.rx_channels) * self.num_samples * 4


def _q(value: float, lsb: float) -> float:
    return round(value / lsb) * lsb


def parse_waveform(text: str) -> Waveform:
    """Waveform of a single-profile .cfg text (``%`` comments, tabs, trailing blanks allowed)."""
    cmds: dict[str, list[list[str]]] = {}
    for raw in text.splitlines():
        tok = raw.split()
        if not tok or tok[0].startswith("%"):
            continue
        cmds.setdefault(tok[0], []).append(tok[1:])
    ch = cmds["channelCfg"][0]
    rx_mask = int(ch[0])
    p = [float(v) for v in cmds["profileCfg"][0]]
    fr = cmds["frameCfg"][0]
    start, end, loops = int(fr[0]), int(fr[1]), int(fr[2])
    tx_of_idx = {}
    for c in cmds["chirpCfg"]:
        for idx in range(int(c[0]), int(c[1]) + 1):
            mask = int(c[7])
            tx_of_idx[idx] = min(t for t in range(3) if mask >> t & 1)
    swap = int(cmds["adcbufCfg"][0][2]) if "adcbufCfg" in cmds else 0
    return Waveform(
        start_freq_hz=_q(p[1] * 1e9, START_LSB_HZ),
        slope_hz_per_s=_q(p[7] * 1e12, SLOPE_LSB_HZ_PER_S),
        idle_s=_q(p[2] * 1e-6, TIME_LSB_S),
        adc_start_s=_q(p[3] * 1e-6, TIME_LSB_S),
        ramp_end_s=_q(p[4] * 1e-6, TIME_LSB_S),
        num_samples=int(p[9]),
        sample_rate_hz=p[10] * 1e3,
        rx_channels=tuple(r for r in range(4) if rx_mask >> r & 1),
        tx_per_chirp=tuple(tx_of_idx[i] for i in range(start, end + 1)),
        num_loops=loops,
        period_s=float(fr[4]) * 1e-3,
        sample_swap=swap,
    )


# ---------------------------------------------------------------------------------------------------------
# Scatterers and the beat signal
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scatterer:
    """A point echo: one-way range [m] at the frame start, range rate [m/s], angle from boresight in the
    array plane [rad] (positive towards higher RX index), complex amplitude [ADC counts]."""

    range_m: float
    amplitude: complex
    angle_rad: float = 0.0
    range_rate_m_per_s: float = 0.0


def beat_frame(wf: Waveform, scatterers: list[Scatterer], tx_spacing_m: float | None = None) -> np.ndarray:
    """Noise-free beat signal of one frame: complex128 [chirps, rx, samples] in ADC counts.

    TX t of a TDM loop sits ``t * tx_spacing_m`` along the array (default 2 lambda: the ISK's TX0/TX2
    azimuth offset, an assumption; the pipeline under test uses only the first TX's chirps)."""
    d = wf.wavelength_m / 2.0
    tx_d = 2.0 * wf.wavelength_m if tx_spacing_m is None else tx_spacing_m
    f = wf.freqs_hz  # [K]
    n_c = wf.chirps_per_frame
    n_tx = len(wf.tx_per_chirp)
    t_c = np.arange(n_c) * (wf.idle_s + wf.ramp_end_s)  # [C]
    x_tx = np.array([wf.tx_per_chirp[c % n_tx] for c in range(n_c)], dtype=np.float64) * tx_d  # [C]
    m = np.arange(len(wf.rx_channels), dtype=np.float64) * d  # [M]
    out = np.zeros((n_c, m.size, f.size), dtype=np.complex128)
    for s in scatterers:
        r = s.range_m + s.range_rate_m_per_s * t_c  # [C]
        path_diff_m = (m[None, :] + x_tx[:, None]) * math.sin(s.angle_rad)  # [C, M]
        tau = (2.0 * r[:, None] - path_diff_m) / C_LIGHT_M_PER_S
        ph = 2.0 * np.pi * (f[None, None, :] * tau[:, :, None] - 0.5 * wf.slope_hz_per_s * tau[:, :, None] ** 2)
        out += s.amplitude * np.exp(1j * ph)
    return out


def to_int16(x: np.ndarray, noise_std: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Add complex white noise (``noise_std`` per real component [counts]), round and clip to int16.
    Returns (I, Q) int16 arrays of the shape of ``x``."""
    x = x + noise_std * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))
    i = np.clip(np.rint(x.real), -32768, 32767).astype(np.int16)
    q = np.clip(np.rint(x.imag), -32768, 32767).astype(np.int16)
    return i, q


def dca1000_bytes(i: np.ndarray, q: np.ndarray, sample_swap: int) -> bytes:
    """One frame [chirps, rx, samples] of int16 I and Q -> DCA1000 2-lane IIQQ bytes (sampleSwap 0: I first)."""
    n_c, n_m, n_k = i.shape
    if n_k % 2:
        raise ValueError("IIQQ needs an even number of samples")
    x0, x1 = (i, q) if sample_swap == 0 else (q, i)
    out = np.empty((n_c, n_m, n_k // 2, 4), dtype="<i2")
    out[..., 0] = x0[..., 0::2]
    out[..., 1] = x0[..., 1::2]
    out[..., 2] = x1[..., 0::2]
    out[..., 3] = x1[..., 1::2]
    return out.tobytes()


# ---------------------------------------------------------------------------------------------------------
# The pouring scene
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Scene:
    """Mount, container and clutter strengths (lengths in metres, amplitudes relative to the surface echo
    at the empty-container range unless stated)."""

    radar_height_m: float = 0.30  # radar to the container's inner bottom
    container_radius_m: float = 0.04
    container_height_m: float = 0.10
    lateral_offset_m: float = 0.0  # container axis from the radar, along +x (the array axis)
    system_gain: float = 4.0e6  # ADC counts per unit of lambda/(4 pi 2R) reflection
    gamma_liquid: float = 0.69  # water at 62 GHz
    gamma_bottom: float = 0.4  # empty PP bottom over the table
    rim_rel: float = 0.15  # each rim stationary point (edge diffraction, -16.5 dB)
    table_rel: float = 0.2
    table_radius_m: float = 0.10
    leakage_counts: float = 1300.0  # the real fixture frame's bin-1 leakage amplitude
    leakage_range_m: float = 0.03
    interferer_db: float | None = 6.0  # gripper/cup above the surface echo during the pour (None: none)
    interferer_angle_rad: float = math.radians(14.0)
    stream_rel: float = 0.08
    noise_std: float = 25.0
    roughness_loss_db: float = 1.3  # while pouring
    #: low-loss liquid (oil): relative permittivity; the bottom then shows through at the apparent range
    #: (H - level) + sqrt(eps) * level with amplitude gamma_bottom * (1 - gamma_liquid^2). None: opaque (water)
    liquid_eps_r: float | None = None
    dc_offset_counts: complex = 0j  # receiver DC offset added to every sample
    iq_gain_ratio: float = 1.0  # Q-branch gain relative to I (IQ imbalance)
    iq_phase_error_deg: float = 0.0  # Q-branch phase error


@dataclass
class Truth:
    frame: list[int] = field(default_factory=list)
    time_s: list[float] = field(default_factory=list)
    level_cm: list[float] = field(default_factory=list)
    pouring: list[int] = field(default_factory=list)
    #: mean |x|^2 per RX over the whole frames written [counts^2], from the int16 values themselves
    rx_power: np.ndarray | None = None

    def write(self, path: Path) -> None:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(["frame", "time_s", "level_cm", "pouring"])
            for row in zip(self.frame, self.time_s, self.level_cm, self.pouring, strict=True):
                w.writerow([row[0], f"{row[1]:.6f}", f"{row[2]:.5f}", row[3]])


def static_then_fill(
    n_static: int, n_fill: int, n_after: int, start_cm: float, end_cm: float
) -> tuple[np.ndarray, np.ndarray]:
    """Level [cm] and pouring flag per frame: static, linear fill, static."""
    lvl = np.concatenate(
        [
            np.full(n_static, start_cm),
            start_cm + (end_cm - start_cm) * (np.arange(1, n_fill + 1) / n_fill),
            np.full(n_after, end_cm),
        ]
    )
    pour = np.concatenate([np.zeros(n_static), np.ones(n_fill), np.zeros(n_after)]).astype(int)
    return lvl, pour


def incremental_fill(levels_cm: list[float], n_static: int, n_fill: int) -> tuple[np.ndarray, np.ndarray]:
    """Static incremental filling: ``n_static`` frames at each level, linear pours of ``n_fill`` frames
    between consecutive levels. Returns (level_cm [frames], pouring flag [frames])."""
    lvl: list[np.ndarray] = []
    pour: list[np.ndarray] = []
    for n, v in enumerate(levels_cm):
        if n:
            prev = levels_cm[n - 1]
            lvl.append(prev + (v - prev) * np.arange(1, n_fill + 1) / n_fill)
            pour.append(np.ones(n_fill, dtype=int))
        lvl.append(np.full(n_static, float(v)))
        pour.append(np.zeros(n_static, dtype=int))
    return np.concatenate(lvl), np.concatenate(pour)


def scene_scatterers(
    wf: Waveform, scene: Scene, level_m: float, rate_m_per_s: float, pouring: bool, pour_frac: float, rng
) -> list[Scatterer]:
    """The point echoes of one frame (see the module docstring)."""
    lam = wf.wavelength_m
    h = scene.radar_height_m

    def mirror(gamma: float, r: float) -> float:
        return scene.system_gain * gamma * lam / (4.0 * math.pi * 2.0 * r)

    def ph() -> complex:
        return complex(np.exp(1j * rng.uniform(0, 2 * np.pi)))

    out: list[Scatterer] = []
    r_s = h - level_m
    if level_m <= 1e-4:
        out.append(Scatterer(h, mirror(scene.gamma_bottom, h)))
    elif scene.liquid_eps_r is not None:
        r_b = r_s + math.sqrt(scene.liquid_eps_r) * level_m
        a_b = mirror(scene.gamma_bottom, h) * (1.0 - scene.gamma_liquid**2)
        out.append(Scatterer(r_b, a_b, 0.0, (math.sqrt(scene.liquid_eps_r) - 1.0) * rate_m_per_s))
    if level_m > 1e-4:
        loss = 10 ** (-scene.roughness_loss_db / 20) if pouring else 1.0
        jitter = rng.normal(1.0, 0.05) if pouring else 1.0
        # the surface's range falls as the level rises (range rate = -level rate)
        out.append(Scatterer(r_s, mirror(scene.gamma_liquid, r_s) * loss * jitter, 0.0, -rate_m_per_s))
    a_ref = mirror(0.69, h)  # water's surface echo at the empty-container range: the clutter reference
    d_rim = h - scene.container_height_m
    x0 = scene.lateral_offset_m
    for x in (x0 - scene.container_radius_m, x0 + scene.container_radius_m):
        out.append(Scatterer(math.hypot(d_rim, x), scene.rim_rel * a_ref * 1j, math.atan2(x, d_rim)))
    d_tab = h + 0.005
    for x in (x0 - scene.table_radius_m, x0 + scene.table_radius_m):
        out.append(Scatterer(math.hypot(d_tab, x), scene.table_rel * a_ref * -1, math.atan2(x, d_tab)))
    out.append(Scatterer(scene.leakage_range_m, complex(scene.leakage_counts)))
    if pouring and scene.interferer_db is not None:
        # gripper/cup (or its double bounce): range sweeps from 10 cm nearer than the empty bottom to 6 cm
        # beyond it over the pour, crossing the rising surface's range at ~43 % of the pour
        a_int = a_ref * 10 ** (scene.interferer_db / 20)
        r0 = h - 0.08 - 0.02
        r_int = r0 + 0.16 * pour_frac
        out.append(Scatterer(r_int, a_int * np.exp(1j * 40.0 * pour_frac), scene.interferer_angle_rad))
    if pouring:
        for k in range(3):  # stream points just above the surface, flickering
            r = r_s - 0.01 - 0.015 * k
            out.append(Scatterer(r, scene.stream_rel * a_ref * ph() * rng.uniform(0.3, 1.0), math.radians(4.0)))
    return out


def write_capture(
    out_dir: Path,
    cfg_text: str,
    levels_cm: np.ndarray,
    pouring: np.ndarray,
    scene: Scene,
    seed: int,
    truncate_tail_bytes: int = 0,
) -> Truth:
    """Write ``capture.cfg``, ``capture.bin`` and ``truth.csv`` (frame,time_s,level_cm,pouring) into
    ``out_dir``; ``truncate_tail_bytes`` > 0 appends that many bytes of a further, partial frame."""
    out_dir.mkdir(parents=True, exist_ok=True)
    wf = parse_waveform(cfg_text)
    (out_dir / "capture.cfg").write_text(cfg_text)
    rng = np.random.default_rng(seed)
    truth = Truth()
    n = len(levels_cm)
    pour_idx = np.flatnonzero(pouring)
    n_frames = n + (1 if truncate_tail_bytes else 0)
    power_sum: np.ndarray | None = None
    with open(out_dir / "capture.bin", "wb") as fh:
        for k in range(n_frames):
            kk = min(k, n - 1)
            lvl_m = float(levels_cm[kk]) / 100.0
            nxt = float(levels_cm[min(kk + 1, n - 1)]) / 100.0
            rate = (nxt - lvl_m) / wf.period_s if pouring[kk] else 0.0
            frac = 0.0
            if pouring[kk] and pour_idx.size > 1:
                frac = (kk - pour_idx[0]) / (pour_idx[-1] - pour_idx[0])
            sc = scene_scatterers(wf, scene, lvl_m, rate, bool(pouring[kk]), frac, rng)
            x = beat_frame(wf, sc) + scene.dc_offset_counts
            if scene.iq_gain_ratio != 1.0 or scene.iq_phase_error_deg:
                phi = math.radians(scene.iq_phase_error_deg)
                x = x.real + 1j * scene.iq_gain_ratio * (x.imag * math.cos(phi) + x.real * math.sin(phi))
            i, q = to_int16(x, scene.noise_std, rng)
            data = dca1000_bytes(i, q, wf.sample_swap)
            if k < n:
                p = np.mean(i.astype(np.float64) ** 2 + q.astype(np.float64) ** 2, axis=(0, 2))
                power_sum = p if power_sum is None else power_sum + p
                fh.write(data)
                truth.frame.append(k)
                truth.time_s.append(k * wf.period_s)
                truth.level_cm.append(float(levels_cm[k]))
                truth.pouring.append(int(pouring[k]))
            else:
                fh.write(data[:truncate_tail_bytes])
    truth.rx_power = None if power_sum is None else power_sum / n
    truth.write(out_dir / "truth.csv")
    return truth


# ---------------------------------------------------------------------------------------------------------
# cfg variants
# ---------------------------------------------------------------------------------------------------------


def replace_command(cfg_text: str, command: str, args: str, occurrence: int | None = None) -> str:
    """``cfg_text`` with the arguments of ``command`` replaced (every occurrence, or only the given one);
    raises KeyError when the command is absent."""
    lines = cfg_text.splitlines()
    seen = 0
    hit = False
    for n, line in enumerate(lines):
        tok = line.split()
        if tok and tok[0] == command:
            if occurrence is None or seen == occurrence:
                lines[n] = f"{command} {args}"
                hit = True
            seen += 1
    if not hit:
        raise KeyError(command)
    return "\n".join(lines) + "\n"


def set_frame_count(cfg_text: str, num_frames: int) -> str:
    """``frameCfg`` with numFrames set (the other fields kept)."""
    for line in cfg_text.splitlines():
        tok = line.split()
        if tok and tok[0] == "frameCfg":
            tok[4] = str(num_frames)
            return replace_command(cfg_text, "frameCfg", " ".join(tok[1:]))
    raise KeyError("frameCfg")


# ---------------------------------------------------------------------------------------------------------
# Running the CLI and scoring its CSV
# ---------------------------------------------------------------------------------------------------------


def run_cli(*args: str, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    """``python -m radareye.cli.main ARGS`` in a subprocess (text output captured)."""
    return subprocess.run(
        [sys.executable, "-m", "radareye.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        env={**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"},
    )


def read_truth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """truth.csv -> (level_cm [frames], pouring flag [frames])."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return np.array([float(r["level_cm"]) for r in rows]), np.array([int(float(r["pouring"])) for r in rows])


def parse_levels_csv(text: str) -> tuple[list[str], np.ndarray, np.ndarray, np.ndarray]:
    """A ``frame,time_s,level_cm`` CSV text -> (header, frame [n] int, time_s [n], level_cm [n], NaN where
    empty). Raises ValueError on a malformed row."""
    rows = list(csv.reader(text.splitlines()))
    header, body = rows[0], rows[1:]
    for n, r in enumerate(body):
        if len(r) != 3:
            raise ValueError(f"row {n + 2} has {len(r)} fields: {r!r}")
    frame = np.array([int(r[0]) for r in body], dtype=np.int64)
    time_s = np.array([float(r[1]) for r in body])
    level = np.array([float(r[2]) if r[2] != "" else np.nan for r in body])
    return header, frame, time_s, level


def settled_static(pouring: np.ndarray, settle_frames: int = 10) -> np.ndarray:
    """Mask of static frames at least ``settle_frames`` after the end of a pour (bool [frames])."""
    out = np.zeros(pouring.shape, dtype=bool)
    for k in range(pouring.size):
        out[k] = pouring[k] == 0 and not pouring[max(0, k - settle_frames) : k].any()
    return out


def error_stats(level_cm: np.ndarray, truth_cm: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """Median, p95 and max of |level - truth| [cm] over ``mask``; empty estimates counted separately."""
    e = np.abs(level_cm[mask] - truth_cm[mask])
    ok = np.isfinite(e)
    if not ok.any():
        return {"median": math.inf, "p95": math.inf, "max": math.inf, "empty": int((~ok).sum())}
    return {
        "median": float(np.median(e[ok])),
        "p95": float(np.percentile(e[ok], 95)),
        "max": float(np.max(e[ok])),
        "empty": int((~ok).sum()),
    }
