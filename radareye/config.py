"""RadarConfig: an mmWave SDK .cfg parsed once into a frozen dataclass, the single truth of the waveform.

The parser keeps every line of the file in order: the waveform commands (``channelCfg``, ``adcCfg``,
``adcbufCfg``, ``profileCfg``, ``chirpCfg``, ``frameCfg``, ``lvdsStreamCfg``) become typed dataclasses with
units in their names, quantized as the device quantizes them; every other command (``guiMonitor``,
``cfarCfg``, ``sensorStart``, comments, ...) is kept verbatim so that :meth:`RadarConfig.to_cfg` writes back
a file a device accepts. ``parse -> to_cfg -> parse`` gives an equal config.

Errors name the file, the line number and the field (:class:`radareye.errors.ConfigError`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from radareye.constants import (
    BYTES_PER_COMPLEX_SAMPLE,
    C_M_PER_S,
    TIME_LSB_S,
    slope_lsb_hz_per_s,
    start_freq_lsb_hz,
)
from radareye.devices import DeviceSpec, get_device, infer_device
from radareye.errors import ConfigError, UnsupportedConfigError

# ---------------------------------------------------------------------------------------------------------
# Typed commands
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelCfg:
    """``channelCfg rxEn txEn cascading``: bit masks of enabled receivers (b0..b3) and transmitters (b0..b2)."""

    rx_enable_mask: int
    tx_enable_mask: int
    cascading: int

    @property
    def rx_channels(self) -> tuple[int, ...]:
        """Enabled RX indices in the order their data is stored."""
        return tuple(i for i in range(4) if self.rx_enable_mask >> i & 1)

    @property
    def tx_channels(self) -> tuple[int, ...]:
        """Enabled TX indices."""
        return tuple(i for i in range(3) if self.tx_enable_mask >> i & 1)


@dataclass(frozen=True)
class AdcCfg:
    """``adcCfg numADCBits adcOutputFmt``: bits code (0/1/2 = 12/14/16 bit), format (0 real, 1 complex 1x,
    2 complex 2x)."""

    bits_code: int
    output_format: int

    @property
    def bits(self) -> int:
        """ADC resolution [bit]."""
        return (12, 14, 16)[self.bits_code]

    @property
    def is_complex(self) -> bool:
        return self.output_format in (1, 2)


@dataclass(frozen=True)
class AdcBufCfg:
    """``adcbufCfg subFrameIdx adcOutputFmt sampleSwap chanInterleave chirpThreshold``.

    ``sample_swap`` 0 puts I in the LSB (I first in the stream), 1 puts Q in the LSB (Q first).
    """

    subframe: int
    output_format: int
    sample_swap: int
    chan_interleave: int
    chirp_threshold: int


@dataclass(frozen=True)
class ProfileCfg:
    """``profileCfg`` (14 arguments), quantized to the device's register LSBs.

    Times in seconds (10 ns LSB), frequency in Hz (scale/2**26 LSB), slope in Hz/s (scale*900/2**26 Hz/us
    LSB), sample rate in samples/s (ksps as written). ``tx_out_power_code``, ``tx_phase_shifter``,
    ``hpf1_code``, ``hpf2_code`` and ``rx_gain_code`` are device codes, kept as written.
    """

    profile_id: int
    start_freq_hz: float
    idle_time_s: float
    adc_start_time_s: float
    ramp_end_time_s: float
    tx_out_power_code: int
    tx_phase_shifter: int
    slope_hz_per_s: float
    tx_start_time_s: float
    num_adc_samples: int
    sample_rate_hz: float
    hpf1_code: int
    hpf2_code: int
    rx_gain_code: int

    @property
    def adc_window_s(self) -> float:
        """Duration of the ADC sampling window [s]."""
        return self.num_adc_samples / self.sample_rate_hz

    @property
    def rx_gain_db(self) -> int:
        """Receiver gain [dB]: bits 5..0 of the gain code."""
        return self.rx_gain_code & 0x3F

    @property
    def hpf1_corner_hz(self) -> float:
        """First IF high-pass corner [Hz] (codes 0..3 = 175, 235, 350, 700 kHz)."""
        return (175e3, 235e3, 350e3, 700e3)[self.hpf1_code]

    @property
    def hpf2_corner_hz(self) -> float:
        """Second IF high-pass corner [Hz] (codes 0..3 = 350, 700, 1400, 2800 kHz)."""
        return (350e3, 700e3, 1400e3, 2800e3)[self.hpf2_code]


@dataclass(frozen=True)
class ChirpCfg:
    """``chirpCfg startIdx endIdx profileId startFreqVar slopeVar idleVar adcStartVar txEnable``."""

    start_idx: int
    end_idx: int
    profile_id: int
    start_freq_var_hz: float
    slope_var_hz_per_s: float
    idle_var_s: float
    adc_start_var_s: float
    tx_enable_mask: int


@dataclass(frozen=True)
class FrameCfg:
    """``frameCfg chirpStart chirpEnd numLoops numFrames framePeriodicity triggerSelect triggerDelay``.

    ``num_frames`` 0 means infinite. Period and trigger delay in seconds (written in ms).
    """

    chirp_start_idx: int
    chirp_end_idx: int
    num_loops: int
    num_frames: int
    period_s: float
    trigger_select: int
    trigger_delay_s: float


@dataclass(frozen=True)
class LvdsStreamCfg:
    """``lvdsStreamCfg subFrameIdx enableHeader dataFmt enableSW``; ``-1 0 1 0`` streams raw ADC without
    the per-chirp HSI header."""

    subframe: int
    enable_header: int
    data_format: int
    enable_sw: int


@dataclass(frozen=True)
class CfgLine:
    """One line of the file as kept: a command with its arguments as written, or a comment.

    ``line_no`` is informational (not part of equality): a written-back file numbers lines anew.
    """

    command: str
    args: tuple[str, ...]
    line_no: int = field(default=0, compare=False)

    @property
    def is_comment(self) -> bool:
        return self.command.startswith("%")

    def text(self) -> str:
        return " ".join((self.command, *self.args)) if self.args else self.command


WAVEFORM_COMMANDS = (
    "channelCfg",
    "adcCfg",
    "adcbufCfg",
    "profileCfg",
    "chirpCfg",
    "frameCfg",
    "lvdsStreamCfg",
)


# ---------------------------------------------------------------------------------------------------------
# RadarConfig
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RadarConfig:
    """A parsed mmWave SDK configuration and the waveform quantities derived from it.

    ``lines`` holds every line in file order (waveform commands included, their typed values in the other
    fields); ``source`` and ``device`` are not part of equality beyond the device name.
    """

    device_name: str
    dfe_output_mode: int
    channel: ChannelCfg
    adc: AdcCfg
    adcbuf: tuple[AdcBufCfg, ...]
    profiles: tuple[ProfileCfg, ...]
    chirps: tuple[ChirpCfg, ...]
    frame: FrameCfg | None
    lvds: tuple[LvdsStreamCfg, ...]
    lines: tuple[CfgLine, ...]
    source: str = field(default="<string>", compare=False)

    # ---- device and support -------------------------------------------------------------------------
    @property
    def device(self) -> DeviceSpec:
        return get_device(self.device_name)

    @property
    def unsupported_features(self) -> tuple[str, ...]:
        """Features present in the file that the processing pipeline does not support (yet)."""
        out = []
        if self.dfe_output_mode == 3:
            out.append("advanced frame mode (dfeDataOutputMode 3, advFrameCfg/subFrameCfg)")
        if self.dfe_output_mode == 2:
            out.append("continuous-wave mode (dfeDataOutputMode 2)")
        if not self.adc.is_complex:
            out.append("real-only ADC output (adcCfg format 0)")
        elif self.adc.output_format == 2:
            out.append("complex 2x ADC output (adcCfg format 2)")
        if any(lv.enable_header for lv in self.lvds):
            out.append("LVDS HSI header enabled (lvdsStreamCfg enableHeader 1)")
        if len({c.profile_id for c in self._frame_chirps()}) > 1:
            out.append("chirps of several profiles in one frame")
        if any(c.start_freq_var_hz or c.slope_var_hz_per_s or c.adc_start_var_s for c in self._frame_chirps()):
            out.append("per-chirp frequency/slope/ADC-start variations (chirpCfg)")
        if any(line.command == "bpmCfg" and len(line.args) > 1 and line.args[1] == "1" for line in self.lines):
            out.append("BPM-MIMO (bpmCfg enabled)")
        return tuple(out)

    def require_supported(self, what: str = "this command") -> None:
        """Raise :class:`UnsupportedConfigError` naming the file and the features ``what`` cannot handle."""
        feats = self.unsupported_features
        if feats:
            raise UnsupportedConfigError(f"{self.source}: {what} does not support " + "; ".join(feats))

    # ---- the profile and chirps of the (single) frame ------------------------------------------------
    def _frame_chirps(self) -> list[ChirpCfg]:
        if self.frame is None:
            return []
        out = []
        for idx in range(self.frame.chirp_start_idx, self.frame.chirp_end_idx + 1):
            for c in self.chirps:
                if c.start_idx <= idx <= c.end_idx:
                    out.append(c)
                    break
        return out

    @property
    def profile(self) -> ProfileCfg:
        """The profile used by the frame's chirps (the first profile when there is no frameCfg)."""
        chirps = self._frame_chirps()
        pid = chirps[0].profile_id if chirps else self.profiles[0].profile_id
        for p in self.profiles:
            if p.profile_id == pid:
                return p
        return self.profiles[0]

    # ---- derived waveform ----------------------------------------------------------------------------
    @property
    def num_samples(self) -> int:
        """ADC samples per chirp."""
        return self.profile.num_adc_samples

    @property
    def sample_rate_hz(self) -> float:
        return self.profile.sample_rate_hz

    @property
    def slope_hz_per_s(self) -> float:
        return self.profile.slope_hz_per_s

    @property
    def start_freq_hz(self) -> float:
        return self.profile.start_freq_hz

    @cached_property
    def freqs_hz(self) -> np.ndarray:
        """Sampled RF frequencies f_k = startFreq + slope * (adcStart + k / fs), shape [samples], float64 Hz."""
        p = self.profile
        k = np.arange(p.num_adc_samples, dtype=np.float64)
        return p.start_freq_hz + p.slope_hz_per_s * (p.adc_start_time_s + k / p.sample_rate_hz)

    @property
    def sampled_bandwidth_hz(self) -> float:
        """Bandwidth swept during the ADC window, slope * N / fs [Hz] (what sets the range bin)."""
        return self.profile.slope_hz_per_s * self.profile.adc_window_s

    @property
    def ramp_bandwidth_hz(self) -> float:
        """Bandwidth of the whole ramp, slope * rampEnd [Hz]."""
        return self.profile.slope_hz_per_s * self.profile.ramp_end_time_s

    @property
    def center_freq_hz(self) -> float:
        """Centre of the sampled band [Hz]."""
        return float(self.freqs_hz[0] + self.freqs_hz[-1]) / 2.0

    @property
    def wavelength_m(self) -> float:
        """Wavelength at the centre of the sampled band [m]."""
        return C_M_PER_S / self.center_freq_hz

    @property
    def range_resolution_m(self) -> float:
        """Range bin of an N-point range FFT, c / (2 * sampled bandwidth) [m]."""
        return C_M_PER_S / (2.0 * self.sampled_bandwidth_hz)

    @property
    def max_range_m(self) -> float:
        """Largest unambiguous range of complex sampling, fs * c / (2 * slope) [m]."""
        return self.profile.sample_rate_hz * C_M_PER_S / (2.0 * self.profile.slope_hz_per_s)

    def beat_freq_hz(self, range_m: float | np.ndarray) -> float | np.ndarray:
        """Beat (IF) frequency of a target at ``range_m`` [Hz]: 2 * slope * R / c (positive on the device)."""
        return 2.0 * self.profile.slope_hz_per_s * np.asarray(range_m) / C_M_PER_S

    def range_bin_of(self, range_m: float) -> float:
        """Fractional range-FFT bin of ``range_m`` for an N-point FFT: R * 2 * slope * N / (c * fs)."""
        return float(range_m) / self.range_resolution_m

    @property
    def tx_order(self) -> tuple[int, ...]:
        """TX index of each chirp in one loop (TDM order); several for a chirp enabling several TX."""
        out = []
        for c in self._frame_chirps():
            txs = [i for i in range(3) if c.tx_enable_mask >> i & 1]
            out.append(txs[0] if len(txs) == 1 else -1)
        return tuple(out)

    @property
    def chirps_per_loop(self) -> int:
        if self.frame is None:
            return 0
        return self.frame.chirp_end_idx - self.frame.chirp_start_idx + 1

    @property
    def num_loops(self) -> int:
        return self.frame.num_loops if self.frame else 0

    @property
    def chirps_per_frame(self) -> int:
        """Chirps per frame = (chirpEnd - chirpStart + 1) * numLoops."""
        return self.chirps_per_loop * self.num_loops

    @property
    def rx_channels(self) -> tuple[int, ...]:
        return self.channel.rx_channels

    @property
    def num_rx(self) -> int:
        return len(self.channel.rx_channels)

    @property
    def frame_period_s(self) -> float:
        return self.frame.period_s if self.frame else float("nan")

    @property
    def frame_rate_hz(self) -> float:
        return 1.0 / self.frame_period_s if self.frame else float("nan")

    @property
    def chirp_period_s(self) -> float:
        """Idle plus ramp time of one chirp [s]."""
        return self.profile.idle_time_s + self.profile.ramp_end_time_s

    @property
    def iq_order(self) -> str:
        """``"IQ"`` (I first, sampleSwap 0) or ``"QI"`` (Q first, sampleSwap 1) of the streamed samples."""
        if not self.adcbuf:
            return "IQ"
        return "QI" if self.adcbuf[0].sample_swap == 1 else "IQ"

    @property
    def frame_shape(self) -> tuple[int, int, int]:
        """Shape of one frame's ADC cube [chirps, rx, samples]."""
        return (self.chirps_per_frame, self.num_rx, self.num_samples)

    @property
    def bytes_per_frame(self) -> int:
        """Raw bytes of one frame: samples * rx * chirps * 4 (complex int16)."""
        return self.num_samples * self.num_rx * self.chirps_per_frame * BYTES_PER_COMPLEX_SAMPLE

    def summary(self) -> dict[str, object]:
        """The derived waveform in JSON-ready form (what ``radareye info --json`` prints)."""
        p = self.profile
        return {
            "source": self.source,
            "device": self.device_name,
            "dfe_output_mode": self.dfe_output_mode,
            "start_freq_hz": p.start_freq_hz,
            "slope_hz_per_s": p.slope_hz_per_s,
            "sample_rate_hz": p.sample_rate_hz,
            "num_adc_samples": p.num_adc_samples,
            "adc_start_time_s": p.adc_start_time_s,
            "ramp_end_time_s": p.ramp_end_time_s,
            "idle_time_s": p.idle_time_s,
            "sampled_freq_first_hz": float(self.freqs_hz[0]),
            "sampled_freq_last_hz": float(self.freqs_hz[-1]),
            "sampled_bandwidth_hz": self.sampled_bandwidth_hz,
            "ramp_bandwidth_hz": self.ramp_bandwidth_hz,
            "range_resolution_m": self.range_resolution_m,
            "max_range_m": self.max_range_m,
            "frame_period_s": self.frame_period_s,
            "frame_rate_hz": self.frame_rate_hz,
            "num_frames": self.frame.num_frames if self.frame else None,
            "chirps_per_loop": self.chirps_per_loop,
            "num_loops": self.num_loops,
            "chirps_per_frame": self.chirps_per_frame,
            "tx_order": list(self.tx_order),
            "tx_channels": list(self.channel.tx_channels),
            "rx_channels": list(self.rx_channels),
            "adc_bits": self.adc.bits,
            "adc_format": ("real", "complex1x", "complex2x")[self.adc.output_format],
            "iq_order": self.iq_order,
            "frame_shape": list(self.frame_shape),
            "bytes_per_frame": self.bytes_per_frame,
            "unsupported": list(self.unsupported_features),
        }

    # ---- writing back --------------------------------------------------------------------------------
    def to_cfg(self) -> str:
        """The configuration as .cfg text, every line in file order. Waveform commands carry their
        quantized values (see :func:`parse_cfg_text`), so parsing the text gives an equal config."""
        return "\n".join(line.text() for line in self.lines) + "\n"

    def commands(self) -> list[str]:
        """The lines to send to a device's CLI, comments and blank lines left out."""
        return [ln for ln in self.to_cfg().splitlines() if ln.strip() and not ln.lstrip().startswith("%")]


# ---------------------------------------------------------------------------------------------------------
# Formatting helpers (exact enough that re-quantizing gives the same register value)
# ---------------------------------------------------------------------------------------------------------


def _g(x: float) -> str:
    return f"{x:.12g}"


def _fmt_channel(c: ChannelCfg) -> tuple[str, ...]:
    return (str(c.rx_enable_mask), str(c.tx_enable_mask), str(c.cascading))


def _fmt_adc(a: AdcCfg) -> tuple[str, ...]:
    return (str(a.bits_code), str(a.output_format))


def _fmt_adcbuf(a: AdcBufCfg) -> tuple[str, ...]:
    return tuple(str(v) for v in (a.subframe, a.output_format, a.sample_swap, a.chan_interleave, a.chirp_threshold))


def _fmt_profile(p: ProfileCfg) -> tuple[str, ...]:
    return (
        str(p.profile_id),
        _g(p.start_freq_hz / 1e9),
        _g(p.idle_time_s * 1e6),
        _g(p.adc_start_time_s * 1e6),
        _g(p.ramp_end_time_s * 1e6),
        str(p.tx_out_power_code),
        str(p.tx_phase_shifter),
        _g(p.slope_hz_per_s / 1e12),
        _g(p.tx_start_time_s * 1e6),
        str(p.num_adc_samples),
        _g(p.sample_rate_hz / 1e3),
        str(p.hpf1_code),
        str(p.hpf2_code),
        str(p.rx_gain_code),
    )


def _fmt_chirp(c: ChirpCfg) -> tuple[str, ...]:
    return (
        str(c.start_idx),
        str(c.end_idx),
        str(c.profile_id),
        _g(c.start_freq_var_hz),
        _g(c.slope_var_hz_per_s / 1e12),
        _g(c.idle_var_s * 1e6),
        _g(c.adc_start_var_s * 1e6),
        str(c.tx_enable_mask),
    )


def _fmt_frame(f: FrameCfg) -> tuple[str, ...]:
    return (
        str(f.chirp_start_idx),
        str(f.chirp_end_idx),
        str(f.num_loops),
        str(f.num_frames),
        _g(f.period_s * 1e3),
        str(f.trigger_select),
        _g(f.trigger_delay_s * 1e3),
    )


def _fmt_lvds(lv: LvdsStreamCfg) -> tuple[str, ...]:
    return (str(lv.subframe), str(lv.enable_header), str(lv.data_format), str(lv.enable_sw))


# ---------------------------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------------------------


class _Args:
    """Typed access to one command's arguments, raising ConfigError that names file, line and field."""

    def __init__(self, path: str, line: CfgLine, names: Sequence[str]) -> None:
        self.path = path
        self.line = line
        self.names = names
        if len(line.args) != len(names):
            raise ConfigError(
                path,
                line.line_no,
                line.command,
                f"expected {len(names)} arguments ({' '.join(names)}), got {len(line.args)}",
            )

    def _field(self, i: int) -> str:
        return f"{self.line.command} {self.names[i]}"

    def error(self, i: int, reason: str) -> ConfigError:
        return ConfigError(self.path, self.line.line_no, self._field(i), reason)

    def num(self, i: int) -> float:
        text = self.line.args[i]
        try:
            value = float(text)
        except ValueError:
            raise self.error(i, f"{text!r} is not a number") from None
        if not math.isfinite(value):
            raise self.error(i, f"{text!r} is not a finite number")
        return value

    def int(self, i: int, lo: int | None = None, hi: int | None = None) -> int:
        value = self.num(i)
        if value != int(value):
            raise self.error(i, f"{self.line.args[i]!r} is not an integer")
        v = int(value)
        if lo is not None and v < lo or hi is not None and v > hi:
            raise self.error(i, f"{v} is outside {lo}..{hi}")
        return v

    def pos(self, i: int) -> float:
        v = self.num(i)
        if v <= 0:
            raise self.error(i, f"{self.line.args[i]} must be positive")
        return v

    def nonneg(self, i: int) -> float:
        v = self.num(i)
        if v < 0:
            raise self.error(i, f"{self.line.args[i]} must not be negative")
        return v


def _quant(value: float, lsb: float) -> float:
    return round(value / lsb) * lsb


def _quant_time_s(us: float) -> float:
    return round(us * 1e-6 / TIME_LSB_S) * TIME_LSB_S


def _tokenize(text: str) -> list[CfgLine]:
    lines = []
    for n, raw in enumerate(text.splitlines(), start=1):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith("%"):
            lines.append(CfgLine(stripped, (), n))
            continue
        tokens = stripped.split()
        lines.append(CfgLine(tokens[0], tuple(tokens[1:]), n))
    return lines


def parse_cfg(path: str | Path, device: str | None = None) -> RadarConfig:
    """Parse the mmWave SDK .cfg file at ``path``.

    ``device`` (e.g. ``"iwr6843"``, ``"iwr1843"``) sets the frequency scale and limits; by default it is
    inferred from the start frequency. Raises :class:`ConfigError` (file, line, field) on bad input.
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ConfigError(str(p), 0, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return parse_cfg_text(text, source=str(p), device=device)


def parse_cfg_text(text: str, source: str = "<string>", device: str | None = None) -> RadarConfig:
    """Parse .cfg text; ``source`` names it in error messages. See :func:`parse_cfg`."""
    path = source
    lines = _tokenize(text)
    if not lines:
        raise ConfigError(path, 0, "", "empty configuration")
    if "\x00" in text:
        raise ConfigError(path, 0, "", "binary data, not an mmWave .cfg text file")

    def find(cmd: str) -> list[CfgLine]:
        return [ln for ln in lines if ln.command == cmd]

    # Device: needed before quantizing frequencies.
    profile_lines = find("profileCfg")
    if device is not None:
        try:
            spec = get_device(device)
        except KeyError as exc:
            raise ConfigError(path, 0, "device", str(exc.args[0])) from None
    elif profile_lines and len(profile_lines[0].args) >= 2:
        a = _Args(path, profile_lines[0], _PROFILE_NAMES)
        spec = infer_device(a.num(1))
    else:
        spec = get_device("iwr6843")

    dfe_mode = 1
    for ln in find("dfeDataOutputMode"):
        a = _Args(path, ln, ("modeType",))
        dfe_mode = a.int(0, 1, 3)

    for required in ("channelCfg", "adcCfg", "profileCfg", "chirpCfg"):
        if not find(required):
            raise ConfigError(path, 0, required, "missing required command")
    if dfe_mode == 1 and not find("frameCfg"):
        raise ConfigError(path, 0, "frameCfg", "missing required command (dfeDataOutputMode 1)")
    if dfe_mode == 3 and not find("advFrameCfg"):
        raise ConfigError(path, 0, "advFrameCfg", "missing required command (dfeDataOutputMode 3)")
    for once in ("channelCfg", "adcCfg", "frameCfg"):
        found = find(once)
        if len(found) > 1:
            raise ConfigError(path, found[1].line_no, once, f"repeated (first on line {found[0].line_no})")

    channel = _parse_channel(path, find("channelCfg")[0])
    if channel.tx_enable_mask >> spec.num_tx:
        ln = find("channelCfg")[0]
        raise ConfigError(
            path,
            ln.line_no,
            "channelCfg txChannelEn",
            f"mask {channel.tx_enable_mask} enables a TX the {spec.name} lacks ({spec.num_tx} TX)",
        )
    adc = _parse_adc(path, find("adcCfg")[0])
    adcbuf = tuple(_parse_adcbuf(path, ln) for ln in find("adcbufCfg"))
    profiles = tuple(_parse_profile(path, ln, spec) for ln in profile_lines)
    chirps = tuple(_parse_chirp(path, ln, spec) for ln in find("chirpCfg"))
    frame_lines = find("frameCfg")
    frame = _parse_frame(path, frame_lines[0]) if frame_lines else None
    lvds = tuple(_parse_lvds(path, ln) for ln in find("lvdsStreamCfg"))

    _validate(path, spec, channel, profiles, chirps, frame, profile_lines, find("chirpCfg"), frame_lines)

    # Waveform lines are kept with their quantized values written out, so that the file written back
    # holds exactly what the device would use and re-parses to an equal config.
    queues: dict[str, list[tuple[str, ...]]] = {
        "channelCfg": [_fmt_channel(channel)],
        "adcCfg": [_fmt_adc(adc)],
        "adcbufCfg": [_fmt_adcbuf(a) for a in adcbuf],
        "profileCfg": [_fmt_profile(p) for p in profiles],
        "chirpCfg": [_fmt_chirp(c) for c in chirps],
        "frameCfg": [_fmt_frame(frame)] if frame else [],
        "lvdsStreamCfg": [_fmt_lvds(lv) for lv in lvds],
    }
    lines = [CfgLine(ln.command, queues[ln.command].pop(0), ln.line_no) if ln.command in queues else ln for ln in lines]

    return RadarConfig(
        device_name=spec.name,
        dfe_output_mode=dfe_mode,
        channel=channel,
        adc=adc,
        adcbuf=adcbuf,
        profiles=profiles,
        chirps=chirps,
        frame=frame,
        lvds=lvds,
        lines=tuple(lines),
        source=source,
    )


_PROFILE_NAMES = (
    "profileId",
    "startFreq",
    "idleTime",
    "adcStartTime",
    "rampEndTime",
    "txOutPower",
    "txPhaseShifter",
    "freqSlopeConst",
    "txStartTime",
    "numAdcSamples",
    "digOutSampleRate",
    "hpfCornerFreq1",
    "hpfCornerFreq2",
    "rxGain",
)


def _parse_channel(path: str, ln: CfgLine) -> ChannelCfg:
    a = _Args(path, ln, ("rxChannelEn", "txChannelEn", "cascading"))
    rx, tx = a.int(0, 0, 15), a.int(1, 0, 7)
    if rx == 0:
        raise a.error(0, "no receiver enabled")
    if tx == 0:
        raise a.error(1, "no transmitter enabled")
    return ChannelCfg(rx, tx, a.int(2, 0, 2))


def _parse_adc(path: str, ln: CfgLine) -> AdcCfg:
    a = _Args(path, ln, ("numADCBits", "adcOutputFmt"))
    return AdcCfg(a.int(0, 0, 2), a.int(1, 0, 2))


def _parse_adcbuf(path: str, ln: CfgLine) -> AdcBufCfg:
    a = _Args(path, ln, ("subFrameIdx", "adcOutputFmt", "sampleSwap", "chanInterleave", "chirpThreshold"))
    return AdcBufCfg(a.int(0, -1, 3), a.int(1, 0, 1), a.int(2, 0, 1), a.int(3, 0, 1), a.int(4, 0, 8))


def _parse_profile(path: str, ln: CfgLine, spec: DeviceSpec) -> ProfileCfg:
    a = _Args(path, ln, _PROFILE_NAMES)
    start_ghz = a.num(1)
    if not spec.band_min_hz <= start_ghz * 1e9 <= spec.band_max_hz - 1e6:
        raise a.error(
            1,
            f"{start_ghz} GHz is outside the {spec.name} band "
            f"{spec.band_min_hz / 1e9:g}-{spec.band_max_hz / 1e9:g} GHz",
        )
    fs_ksps = a.pos(10)
    if fs_ksps * 1e3 > spec.max_sample_rate_hz:
        raise a.error(10, f"{fs_ksps:g} ksps is above the {spec.name} limit of {spec.max_sample_rate_hz / 1e3:g} ksps")
    slope_mhz_us = a.num(7)
    if slope_mhz_us == 0:
        raise a.error(7, "slope must not be zero")
    n = a.int(9, 1, 1024)
    prof = ProfileCfg(
        profile_id=a.int(0, 0, 3),
        start_freq_hz=_quant(start_ghz * 1e9, start_freq_lsb_hz(spec.freq_scale_hz)),
        idle_time_s=_quant_time_s(a.nonneg(2)),
        adc_start_time_s=_quant_time_s(a.nonneg(3)),
        ramp_end_time_s=_quant_time_s(a.pos(4)),
        tx_out_power_code=a.int(5, 0, 255),
        tx_phase_shifter=a.int(6, 0, 2**16 - 1),
        slope_hz_per_s=_quant(slope_mhz_us * 1e12, slope_lsb_hz_per_s(spec.freq_scale_hz)),
        tx_start_time_s=_quant_time_s(a.num(8)),
        num_adc_samples=n,
        sample_rate_hz=fs_ksps * 1e3,
        hpf1_code=a.int(11, 0, 3),
        hpf2_code=a.int(12, 0, 3),
        rx_gain_code=a.int(13, 0, 255),
    )
    window_end_s = prof.adc_start_time_s + prof.adc_window_s
    if window_end_s > prof.ramp_end_time_s + 1e-12:
        raise a.error(
            4,
            f"ADC window ends at {window_end_s * 1e6:.3f} us (adcStartTime {prof.adc_start_time_s * 1e6:g} us "
            f"+ {n} samples at {fs_ksps:g} ksps), after the ramp ends at {prof.ramp_end_time_s * 1e6:g} us",
        )
    return prof


def _parse_chirp(path: str, ln: CfgLine, spec: DeviceSpec) -> ChirpCfg:
    a = _Args(
        path,
        ln,
        (
            "startIdx",
            "endIdx",
            "profileId",
            "startFreqVar",
            "freqSlopeVar",
            "idleTimeVar",
            "adcStartVar",
            "txEnable",
        ),
    )
    start, end = a.int(0, 0, 511), a.int(1, 0, 511)
    if end < start:
        raise a.error(1, f"endIdx {end} is before startIdx {start}")
    return ChirpCfg(
        start_idx=start,
        end_idx=end,
        profile_id=a.int(2, 0, 3),
        start_freq_var_hz=_quant(a.num(3), start_freq_lsb_hz(spec.freq_scale_hz)),
        slope_var_hz_per_s=_quant(a.num(4) * 1e12, slope_lsb_hz_per_s(spec.freq_scale_hz)),
        idle_var_s=_quant_time_s(a.num(5)),
        adc_start_var_s=_quant_time_s(a.num(6)),
        tx_enable_mask=a.int(7, 0, 7),
    )


def _parse_frame(path: str, ln: CfgLine) -> FrameCfg:
    a = _Args(
        path,
        ln,
        (
            "chirpStartIdx",
            "chirpEndIdx",
            "numLoops",
            "numFrames",
            "framePeriodicity",
            "triggerSelect",
            "frameTriggerDelay",
        ),
    )
    start, end = a.int(0, 0, 511), a.int(1, 0, 511)
    if end < start:
        raise a.error(1, f"chirpEndIdx {end} is before chirpStartIdx {start}")
    return FrameCfg(
        chirp_start_idx=start,
        chirp_end_idx=end,
        num_loops=a.int(2, 1, 255),
        num_frames=a.int(3, 0, 65535),
        period_s=round(a.pos(4) * 1e-3 / 5e-9) * 5e-9,
        trigger_select=a.int(5, 1, 2),
        trigger_delay_s=a.nonneg(6) * 1e-3,
    )


def _parse_lvds(path: str, ln: CfgLine) -> LvdsStreamCfg:
    a = _Args(path, ln, ("subFrameIdx", "enableHeader", "dataFmt", "enableSW"))
    return LvdsStreamCfg(a.int(0, -1, 3), a.int(1, 0, 1), a.int(2, 0, 4), a.int(3, 0, 1))


def _validate(
    path: str,
    spec: DeviceSpec,
    channel: ChannelCfg,
    profiles: tuple[ProfileCfg, ...],
    chirps: tuple[ChirpCfg, ...],
    frame: FrameCfg | None,
    profile_lines: list[CfgLine],
    chirp_lines: list[CfgLine],
    frame_lines: list[CfgLine],
) -> None:
    """Cross-command checks: each names the line of the command that contradicts the others."""
    ids = [p.profile_id for p in profiles]
    for i, pid in enumerate(ids):
        if pid in ids[:i]:
            raise ConfigError(path, profile_lines[i].line_no, "profileCfg profileId", f"profile {pid} repeated")
    covered: dict[int, int] = {}
    for c, ln in zip(chirps, chirp_lines, strict=True):
        if c.profile_id not in ids:
            raise ConfigError(path, ln.line_no, "chirpCfg profileId", f"profile {c.profile_id} is not defined")
        bad_tx = c.tx_enable_mask & ~channel.tx_enable_mask
        if bad_tx:
            raise ConfigError(
                path,
                ln.line_no,
                "chirpCfg txEnable",
                f"chirp enables TX mask {c.tx_enable_mask} but channelCfg enables only {channel.tx_enable_mask}",
            )
        for idx in range(c.start_idx, c.end_idx + 1):
            covered[idx] = ln.line_no
    if frame is not None:
        fl = frame_lines[0]
        for idx in range(frame.chirp_start_idx, frame.chirp_end_idx + 1):
            if idx not in covered:
                raise ConfigError(path, fl.line_no, "frameCfg chirpEndIdx", f"chirp {idx} has no chirpCfg")
        frame_profiles = {
            c.profile_id for c in chirps if c.start_idx <= frame.chirp_end_idx and c.end_idx >= frame.chirp_start_idx
        }
        active = [p for p in profiles if p.profile_id in frame_profiles]
        if active:
            chirp_time_s = max(p.idle_time_s + p.ramp_end_time_s for p in active)
            n_chirps = (frame.chirp_end_idx - frame.chirp_start_idx + 1) * frame.num_loops
            if n_chirps * chirp_time_s > frame.period_s + 1e-12:
                raise ConfigError(
                    path,
                    fl.line_no,
                    "frameCfg framePeriodicity",
                    f"{frame.period_s * 1e3:g} ms is shorter than the {n_chirps} chirps of the frame "
                    f"({n_chirps * chirp_time_s * 1e3:.3f} ms)",
                )


_DEFAULT_CFG = Path(__file__).with_name("data") / "iwr6843_level.cfg"


def default_config() -> RadarConfig:
    """The project's default level-sensing waveform (``radareye/data/iwr6843_level.cfg``): 1 TX, 4 RX,
    256 samples at 12.5 Msps, 3.6 GHz sampled bandwidth, 4 chirps a frame, 50 Hz."""
    return parse_cfg(_DEFAULT_CFG)
