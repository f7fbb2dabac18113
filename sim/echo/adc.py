"""Echoes -> the raw ADC frame an IWR6843 records: the ADC synthesis shared by every synthesizer.

Signal model (complex-baseband FMCW, the device's positive beat frequency): the TX chirp sweeps
``f(t) = f0 + S t`` from the ramp start; a path of round-trip delay ``tau`` mixes down to

    x(t) = a * exp(j 2 pi (f(t) tau - S tau^2 / 2))

sampled at ``t_k = adcStart + k / fs``, i.e. ``f(t_k) = cfg.freqs_hz[k]`` (the wideband term is exact: every
sample carries its own RF frequency). The ``- S tau^2 / 2`` term is the residual video phase (< 0.01 rad
here, kept because it is free). Per path ``p``, chirp ``c`` and receiver ``m``:

    tau_pcm(t_k) = tau_p + 2 v_p (c T_chirp + t_k) / c0 - m d u_x,p / c0

``v_p`` the one-way path-length rate (moves the path between and within chirps), ``d`` the RX spacing
(lambda/2 at the centre frequency of the sampled band unless given) and ``u_x`` the direction cosine along
the array (x, RX0 -> RX3); a wave from +x reaches RX3 first, so its delay is shorter there and the array
phase across RX is ``exp(-j 2 pi f_k m d u_x / c0)``. Then, in order:

1. antenna patterns: TX and RX element power gain ``G(u)`` (:class:`AntennaPattern`, ISK defaults),
   amplitude ``sqrt(G_tx G_rx)`` applied to each path from its arrival direction (co-located TX/RX: the
   departure direction is taken equal to the arrival direction; true for single bounces);
2. TX power and receiver noise: received power ``P_tx |a|^2``; complex white Gaussian noise of power
   ``k T0 fs F`` (input referred, noise bandwidth = the complex sample rate, noise figure ``F``);
3. the IF high-pass filter: first-order sections at the profile's HPF1 and HPF2 corners, applied to each
   path at its beat frequency ``S tau`` as the steady-state response ``H(f) = (j f/fc) / (1 + j f/fc)``
   (the filter transient at the ramp start is left out: the ADC starts ``adcStartTime`` after it);
   noise is white after the filter in this model (the HPF shapes it only below ~0.5 MHz);
4. ADC scaling: an input-referred complex tone of power ``P`` gives ``32767 sqrt(P / P_fs)`` counts with
   ``P_fs [dBm] = adc_full_scale_dbm - rx_gain_db``; I and Q are rounded to integers and clipped to int16.

Defaults: TX power 12 dBm and noise figure 12 dB (IWR6843 datasheet SWRS219: 12 dBm TX, 12-13 dB NF at
60-64 GHz); RX gain from the profile (``rxGain`` bits 5..0; 30 dB in the default cfg); ADC full scale
+10 dBm at the ADC (an assumption: it puts the thermal noise at ~9 counts rms at 30 dB gain, and the real
corner-reflector fixture's noise floor, ~78 counts rms, at 48 dB gain, a common mmWave Studio setting).

TX->RX leakage (on-chip and board coupling) is one extra path at ``leakage_range_m`` (a few cm of apparent
range) with power ``leakage_db`` relative to the TX power (-45 dB default: TI quotes 35-50 dB TX-RX
isolation for its EVMs), arriving from boresight; the IF high-pass then attenuates it strongly.

Multi-TX (TDM) configurations are synthesized as if every chirp came from TX0 (the pouring harness uses
one TX); the ADC's anti-alias low-pass and phase noise are not modelled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from radareye.config import RadarConfig
from radareye.constants import C_M_PER_S
from sim.echo.base import Echoes

#: Boltzmann constant [J/K] and the reference temperature of a noise figure [K].
K_BOLTZMANN_J_PER_K: float = 1.380649e-23
T0_K: float = 290.0

DEFAULT_TX_POWER_DBM: float = 12.0
DEFAULT_NOISE_FIGURE_DB: float = 12.0
DEFAULT_ADC_FULL_SCALE_DBM: float = 10.0
DEFAULT_LEAKAGE_DB: float = -45.0
DEFAULT_LEAKAGE_RANGE_M: float = 0.03
INT16_MAX: int = 32767


@dataclass(frozen=True)
class AntennaPattern:
    """Element power gain of a patch antenna: ``G(u) = G0 (1 - u_x^2)^(q_az/2) (1 - u_y^2)^(q_el/2)`` in
    front (u_z > 0), ``G0 * back_lobe`` behind.

    ``u`` is the unit direction in the radar frame (x along the array = azimuth plane x-z, y the elevation
    plane). ``q`` follows from the one-way half-power beamwidth: ``cos(hpbw/2)^q = 1/2``.

    ISK defaults (IWR6843ISK, TI SWRU546 / mmWaveICBoost antenna guide: ~7 dBi per element, the azimuth
    pattern wide (measured over +-60 deg), elevation narrower (+-30 deg)): G0 7 dBi, half-power beamwidth
    90 deg in azimuth, 40 deg in elevation, -20 dB behind. The beamwidths are read off TI's plots, not
    measured here.
    """

    peak_gain_dbi: float = 7.0
    hpbw_azimuth_deg: float = 90.0
    hpbw_elevation_deg: float = 40.0
    back_lobe_db: float = -20.0

    @staticmethod
    def _exponent(hpbw_deg: float) -> float:
        if hpbw_deg >= 180.0:  # no roll-off over the front half-space
            return 0.0
        return math.log(0.5) / math.log(math.cos(math.radians(hpbw_deg / 2)))

    @property
    def q_azimuth(self) -> float:
        return self._exponent(self.hpbw_azimuth_deg)

    @property
    def q_elevation(self) -> float:
        return self._exponent(self.hpbw_elevation_deg)

    @cached_property
    def _constants(self) -> tuple[float, float, float, float]:
        """(G0, q_az / 2, q_el / 2, back-lobe gain), derived once per pattern."""
        g0 = 10.0 ** (self.peak_gain_dbi / 10.0)
        return g0, self.q_azimuth / 2, self.q_elevation / 2, g0 * 10.0 ** (self.back_lobe_db / 10.0)

    def power_gain(self, direction: np.ndarray) -> np.ndarray:
        """Linear power gain for unit directions [P, 3] (radar frame) -> float64 [P]."""
        u = np.asarray(direction, dtype=np.float64).reshape(-1, 3)
        g0, qa2, qe2, back = self._constants
        ca2 = np.minimum(np.maximum(1.0 - u[:, 0] ** 2, 0.0), 1.0)
        ce2 = np.minimum(np.maximum(1.0 - u[:, 1] ** 2, 0.0), 1.0)
        front = g0 * ca2**qa2 * ce2**qe2
        return np.where(u[:, 2] > 0, np.maximum(front, back), back)


ISK_PATTERN = AntennaPattern()
#: An isotropic (0 dBi) element: for tests and for amplitudes that already hold the antenna gains.
ISOTROPIC = AntennaPattern(peak_gain_dbi=0.0, hpbw_azimuth_deg=180.0, hpbw_elevation_deg=180.0, back_lobe_db=0.0)


def hpf_response(beat_freq_hz: np.ndarray, cfg: RadarConfig) -> np.ndarray:
    """Steady-state complex gain of the IF high-pass chain (HPF1 and HPF2, first order each) at beat
    frequencies [P] Hz -> complex128 [P]."""
    return _hpf(np.asarray(beat_freq_hz, dtype=np.float64), (cfg.profile.hpf1_corner_hz, cfg.profile.hpf2_corner_hz))


def _hpf(f: np.ndarray, corners_hz: tuple[float, ...]) -> np.ndarray:
    h = np.ones(f.shape, dtype=np.complex128)
    for fc in corners_hz:
        x = 1j * f / fc
        h *= x / (1.0 + x)
    return h


def noise_power_w(cfg: RadarConfig, noise_figure_db: float = DEFAULT_NOISE_FIGURE_DB) -> float:
    """Input-referred receiver noise power per complex sample, k T0 fs F [W]."""
    return K_BOLTZMANN_J_PER_K * T0_K * cfg.sample_rate_hz * 10.0 ** (noise_figure_db / 10.0)


def counts_per_sqrt_watt(cfg: RadarConfig, rx_gain_db: float | None = None, adc_full_scale_dbm: float = 10.0) -> float:
    """ADC counts of a complex tone per sqrt(W) of input-referred power (see the module docstring)."""
    gain = cfg.profile.rx_gain_db if rx_gain_db is None else rx_gain_db
    p_fs_w = 10.0 ** ((adc_full_scale_dbm - gain - 30.0) / 10.0)
    return INT16_MAX / math.sqrt(p_fs_w)


def leakage_echo(leakage_db: float = DEFAULT_LEAKAGE_DB, leakage_range_m: float = DEFAULT_LEAKAGE_RANGE_M) -> Echoes:
    """The TX->RX leakage as one boresight path (amplitude relative to TX, antenna gains not applied)."""
    return Echoes(
        delay_s=np.array([2.0 * leakage_range_m / C_M_PER_S]),
        amplitude=np.array([10.0 ** (leakage_db / 20.0) + 0j]),
        direction=np.array([[0.0, 0.0, 1.0]]),
        velocity_m_per_s=np.zeros(1),
        label=np.array(["leakage"], dtype=object),
    )


def gaussian_float32(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal float32 samples by the Box-Muller transform of float32 uniforms (twice as fast as
    ``rng.standard_normal`` here; exact Gaussian up to the 24-bit uniform's resolution, tails cut at 5.8 sigma).
    """
    n = math.prod(shape)
    half = (n + 1) // 2
    u = rng.random((2, half), dtype=np.float32)
    r = np.negative(u[0])
    np.log1p(r, out=r)  # 1 - u in (0, 1]: no log(0)
    r *= np.float32(-2.0)
    np.sqrt(r, out=r)
    a = u[1]
    a *= np.float32(2.0 * np.pi)
    out = np.empty((2, half), dtype=np.float32)
    np.cos(a, out=out[0])
    out[0] *= r
    np.sin(a, out=out[1])
    out[1] *= r
    return out.reshape(-1)[:n].reshape(shape)


def _cis(cycles: np.ndarray) -> np.ndarray:
    """exp(j 2 pi cycles) as complex64: the integer part is removed in float64, the rest in float32."""
    x = (cycles - np.rint(cycles)).astype(np.float32)
    x *= np.float32(2.0 * np.pi)
    out = np.empty(x.shape, dtype=np.complex64)
    out.real = np.cos(x)
    out.imag = np.sin(x)
    return out


def _cis_small(fk32: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """exp(j 2 pi fk coef) for phases of at most a few cycles (RX steps), in float32 throughout."""
    x = fk32 * (coef.astype(np.float32) * np.float32(2.0 * np.pi))
    out = np.empty(x.shape, dtype=np.complex64)
    out.real = np.cos(x)
    out.imag = np.sin(x)
    return out


class AdcSynthesis:
    """Echoes -> ADC frames for one waveform and one set of receiver settings (precomputed once).

    ``AdcSynthesis(cfg, **settings)(echoes, rng)`` equals ``adc_from_echoes(echoes, cfg, rng, **settings)``;
    synthesizers keep one instance to avoid re-deriving the waveform every frame. Settings are those of
    :func:`adc_from_echoes`.
    """

    def __init__(
        self,
        cfg: RadarConfig,
        noise_figure_db: float = DEFAULT_NOISE_FIGURE_DB,
        tx_power_dbm: float = DEFAULT_TX_POWER_DBM,
        rx_gain_db: float | None = None,
        adc_full_scale_dbm: float = DEFAULT_ADC_FULL_SCALE_DBM,
        leakage: bool = True,
        leakage_db: float = DEFAULT_LEAKAGE_DB,
        leakage_range_m: float = DEFAULT_LEAKAGE_RANGE_M,
        antenna: AntennaPattern | None = ISK_PATTERN,
        hpf: bool = True,
        rx_spacing_m: float | None = None,
        quantize: bool = True,
    ) -> None:
        self.config = cfg
        p = cfg.profile
        self.shape = cfg.frame_shape
        n = p.num_adc_samples
        self.freqs_hz = np.asarray(cfg.freqs_hz, dtype=np.float64)
        self.t_k_s = p.adc_start_time_s + np.arange(n) / p.sample_rate_hz
        self.slope_hz_per_s = p.slope_hz_per_s
        self.chirp_period_s = cfg.chirp_period_s
        self.rx_spacing_m = cfg.wavelength_m / 2.0 if rx_spacing_m is None else float(rx_spacing_m)
        self.antenna = antenna
        self.hpf = hpf
        self.quantize = quantize
        self.leakage = leakage_echo(leakage_db, leakage_range_m) if leakage else None
        self.counts_per_sqrt_w = counts_per_sqrt_watt(cfg, rx_gain_db, adc_full_scale_dbm)
        self.tx_voltage = math.sqrt(10.0 ** ((tx_power_dbm - 30.0) / 10.0))
        self.noise_sigma_counts = self.counts_per_sqrt_w * math.sqrt(noise_power_w(cfg, noise_figure_db) / 2.0)
        self.fk_tk = self.freqs_hz * self.t_k_s
        self._hpf_corners_hz = (p.hpf1_corner_hz, p.hpf2_corner_hz)
        self._fk32 = self.freqs_hz.astype(np.float32)
        # leakage is a coupling, not a radiated path: no antenna pattern; computed once
        self._leakage_signal = (
            self._signal_of(self.leakage, np.asarray(self.leakage.amplitude)) if self.leakage is not None else None
        )

    def beat(self, echoes: Echoes) -> np.ndarray:
        """Noise-free beat signal of the paths as given: sum_p a_p exp(j 2 pi phase_pcmk) -> complex64
        [chirps, rx, samples] (no pattern, HPF, TX power or scaling).

        Paths with zero velocity are the same in every chirp and are summed once over RX and broadcast.
        """
        if len(echoes) == 0:
            return np.zeros(self.shape, dtype=np.complex64)
        return self._beat(
            np.asarray(echoes.delay_s, dtype=np.float64),
            np.asarray(echoes.amplitude),
            np.asarray(echoes.direction, dtype=np.float64)[:, 0],
            np.asarray(echoes.velocity_m_per_s, dtype=np.float64),
        )

    def _beat(self, tau: np.ndarray, amp: np.ndarray, ux: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`beat` on arrays: delays [P] s, amplitudes [P], direction cosines along the array [P],
        velocities [P] m/s. The static paths are put first (each group keeps its order and is summed in it):
        they are summed once over RX and broadcast over chirps, the moving ones chirp by chirp."""
        n_chirps, n_rx, _ = self.shape
        moving = v != 0.0
        n_moving = int(np.count_nonzero(moving))
        n_static = v.shape[0] - n_moving
        if n_moving and n_static:
            order = np.concatenate((np.flatnonzero(~moving), np.flatnonzero(moving)))
            tau, amp, ux, v = tau[order], amp[order], ux[order], v[order]
        tau2 = tau[:, None]  # [P, 1]
        # chirp 0, RX0: the residual video phase and the motion within the chirp
        cyc = self.freqs_hz * tau2 - (0.5 * self.slope_hz_per_s) * tau2**2
        if n_moving:
            cyc += ((2.0 / C_M_PER_S) * v)[:, None] * self.fk_tk
        base = _cis(cyc)
        base *= amp.astype(np.complex64)[:, None]  # [P, K]
        step_m = _cis_small(self._fk32, (-(self.rx_spacing_m / C_M_PER_S) * ux[:, None]))  # [P, K], < 1 cycle
        right = np.empty((n_rx,) + base.shape, dtype=np.complex64)  # [M, P, K]
        right[0] = base
        for m in range(1, n_rx):
            np.multiply(right[m - 1], step_m, out=right[m])
        out = np.empty(self.shape, dtype=np.complex64)
        if n_static:
            out[:] = right[:, :n_static].sum(axis=1)  # [M, K] broadcast over chirps
            if n_moving == 0:
                return out
        right = right[:, n_static:]  # [M, Pm, K]
        acc = out if n_static == 0 else np.empty(self.shape, dtype=np.complex64)  # [C, M, K], path order
        acc[0] = right.sum(axis=1)  # chirp 0: the chirp step to the power 0 is exactly 1
        if n_chirps > 1:
            step_c = _cis(self.freqs_hz * ((2.0 * self.chirp_period_s / C_M_PER_S) * v[n_static:])[:, None])
            left = np.empty((n_chirps - 1, 1) + step_c.shape, dtype=np.complex64)  # chirps 1.., [C-1, 1, Pm, K]
            left[0, 0] = step_c
            for c in range(1, n_chirps - 1):
                np.multiply(left[c - 1, 0], step_c, out=left[c, 0])
            np.multiply(left, right[None]).sum(axis=2, out=acc[1:])
        if n_static:
            out += acc
        return out

    def signal(self, echoes: Echoes) -> np.ndarray:
        """Noise-free, unquantized signal of ``echoes`` in ADC counts (patterns, HPF, TX power and scaling
        applied; leakage not included): complex64 [chirps, rx, samples]. Signals add, so a synthesizer
        may compute the part of a scene that does not change once and pass it to ``__call__``."""
        if len(echoes) == 0:
            return np.zeros(self.shape, dtype=np.complex64)
        amp = np.asarray(echoes.amplitude, dtype=np.complex128)
        if self.antenna is not None:
            amp = amp * self.antenna.power_gain(echoes.direction)  # sqrt(G_tx G_rx) = G, identical elements
        return self._signal_of(echoes, amp)

    def _signal_of(self, echoes: Echoes, amp: np.ndarray) -> np.ndarray:
        tau = np.asarray(echoes.delay_s, dtype=np.float64)
        if self.hpf:
            amp = amp * _hpf(self.slope_hz_per_s * tau, self._hpf_corners_hz)
        amp = amp * (self.tx_voltage * self.counts_per_sqrt_w)
        return self._beat(
            tau,
            amp,
            np.asarray(echoes.direction, dtype=np.float64)[:, 0],
            np.asarray(echoes.velocity_m_per_s, dtype=np.float64),
        )

    def __call__(
        self, echoes: Echoes, rng: np.random.Generator | None = None, static_signal: np.ndarray | None = None
    ) -> np.ndarray:
        """One ADC frame: complex64 [chirps, rx, samples] in counts (see :func:`adc_from_echoes`).

        ``static_signal`` (from :meth:`signal`) is added before noise and quantization.
        """
        x = self.signal(echoes)
        if self._leakage_signal is not None:
            x += self._leakage_signal
        if static_signal is not None:
            x += static_signal
        xf = x.view(np.float32)  # [C, M, 2K]: I, Q interleaved
        if rng is not None:
            noise = gaussian_float32(rng, xf.shape)
            noise *= np.float32(self.noise_sigma_counts)
            xf += noise
        if self.quantize:
            np.rint(xf, out=xf)
            np.clip(xf, -INT16_MAX - 1, INT16_MAX, out=xf)
        return x


def beat_signal(echoes: Echoes, cfg: RadarConfig, rx_spacing_m: float | None = None) -> np.ndarray:
    """Noise-free beat signal, unit TX power, no antenna pattern/HPF/scaling: sum_p a_p exp(j phase_pcmk).

    Args:
        echoes: paths (amplitudes taken as given).
        cfg: waveform (freqs, chirp period, shape).
        rx_spacing_m: RX element spacing [m] (default lambda/2 at the centre of the sampled band).

    Returns:
        complex64 [chirps, rx, samples].

    Vectorized by factoring the phase: ``exp(j 2 pi f_k tau_pcm) = B_pk U_pk^c R_pk^m`` with the per-chirp
    and per-RX steps raised to integer powers by repeated multiplication, then one broadcast product summed
    over paths (~C*M*P*K complex64 products; phases reduced modulo one cycle in float64 before float32).
    """
    return AdcSynthesis(cfg, rx_spacing_m=rx_spacing_m).beat(echoes)


def adc_from_echoes(
    echoes: Echoes,
    cfg: RadarConfig,
    rng: np.random.Generator | None = None,
    noise_figure_db: float = DEFAULT_NOISE_FIGURE_DB,
    tx_power_dbm: float = DEFAULT_TX_POWER_DBM,
    rx_gain_db: float | None = None,
    adc_full_scale_dbm: float = DEFAULT_ADC_FULL_SCALE_DBM,
    leakage: bool = True,
    leakage_db: float = DEFAULT_LEAKAGE_DB,
    leakage_range_m: float = DEFAULT_LEAKAGE_RANGE_M,
    antenna: AntennaPattern | None = ISK_PATTERN,
    hpf: bool = True,
    rx_spacing_m: float | None = None,
    quantize: bool = True,
) -> np.ndarray:
    """Synthesize one raw ADC frame from propagation paths.

    Args:
        echoes: paths with amplitudes relative to the TX voltage for *isotropic* antennas (the TX/RX element
            patterns are applied here from ``direction``; pass ``antenna=None`` when the amplitudes already
            hold them).
        cfg: the waveform.
        rng: noise generator; ``None`` gives a noise-free frame.
        noise_figure_db: receiver noise figure [dB].
        tx_power_dbm: TX output power [dBm].
        rx_gain_db: receiver gain [dB]; default the profile's ``rxGain``.
        adc_full_scale_dbm: complex-tone power at the ADC that reaches int16 full scale [dBm].
        leakage, leakage_db, leakage_range_m: add the TX->RX leakage path (see module docstring).
        antenna: element pattern applied to TX and RX (``None``: amplitudes used as given).
        hpf: apply the IF high-pass chain.
        rx_spacing_m: RX spacing [m] (default lambda/2 at the centre frequency).
        quantize: round to integer counts and clip to int16; otherwise float counts, unclipped.

    Returns:
        complex64 [chirps, rx, samples] in ADC counts (I + jQ).
    """
    synth = AdcSynthesis(
        cfg,
        noise_figure_db=noise_figure_db,
        tx_power_dbm=tx_power_dbm,
        rx_gain_db=rx_gain_db,
        adc_full_scale_dbm=adc_full_scale_dbm,
        leakage=leakage,
        leakage_db=leakage_db,
        leakage_range_m=leakage_range_m,
        antenna=antenna,
        hpf=hpf,
        rx_spacing_m=rx_spacing_m,
        quantize=quantize,
    )
    return synth(echoes, rng)
