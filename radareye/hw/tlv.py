"""Data-port TLV frames of the mmWave SDK 3.x out-of-box demo (xWR68xx), with resynchronisation.

A frame is a 40-byte little-endian header (magic ``02 01 04 03 06 05 08 07``, version, totalPacketLen,
platform, frameNumber, timeCpuCycles, numDetectedObj, numTLVs, subFrameNumber) followed by ``numTLVs`` TLVs
(u32 type, u32 payload length, payload) and padding up to ``totalPacketLen`` (a multiple of 32; the padding
content is arbitrary). :class:`TlvParser` is incremental (feed it serial reads); bytes that are not part of
a frame (garbage, a frame cut short) are skipped up to the next magic word and counted in
``skipped_bytes``, never silently.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

MAGIC = bytes([0x02, 0x01, 0x04, 0x03, 0x06, 0x05, 0x08, 0x07])
HEADER_BYTES = 40
TLV_HEADER_BYTES = 8
#: Largest totalPacketLen accepted before a header is taken for garbage [bytes].
MAX_PACKET_BYTES = 1 << 20

TLV_POINTS = 1
TLV_RANGE_PROFILE = 2
TLV_NOISE_PROFILE = 3
TLV_AZIMUTH_HEATMAP = 4
TLV_RANGE_DOPPLER = 5
TLV_STATS = 6
TLV_POINT_SIDE_INFO = 7
TLV_AZIMUTH_ELEVATION_HEATMAP = 8
TLV_TEMPERATURE = 9

STATS_FIELDS = (
    "inter_frame_processing_time_us",
    "transmit_output_time_us",
    "inter_frame_processing_margin_us",
    "inter_chirp_processing_margin_us",
    "active_frame_cpu_load_pct",
    "inter_frame_cpu_load_pct",
)


@dataclass(frozen=True)
class TlvHeader:
    version: int
    total_packet_len: int
    platform: int
    frame_number: int
    time_cpu_cycles: int
    num_detected_obj: int
    num_tlvs: int
    subframe_number: int


@dataclass(frozen=True, eq=False)
class TlvFrame:
    """One decoded data-port frame.

    Attributes:
        header: the 40-byte header's fields.
        tlvs: ``(type, length)`` of each TLV in order (length = payload bytes).
        points: float32 [numDetectedObj, 4] (x, y, z [m], radial velocity [m/s]); shape [0, 4] if absent.
        side_info: int16 [numDetectedObj, 2] (snr, noise) in units of 0.1 dB; shape [0, 2] if absent.
        range_profile: uint16 [bins], Q9 log2 magnitude (``None`` if absent); :attr:`range_profile_db`.
        noise_profile: uint16 [bins], same format (``None`` if absent).
        azimuth_heatmap: complex64 [range bins * virtual antennas] (imag then real int16 on the wire).
        range_doppler: uint16 flat array (``None`` if absent).
        stats: dict of :data:`STATS_FIELDS` (``{}`` if absent).
        temperature: raw 28-byte payload of type 9 (``None`` if absent).
        raw: every TLV payload by type (the last one if a type repeats).
        skipped_bytes: bytes discarded before this frame while resynchronising.
        offset: stream offset of the frame's magic word.
    """

    header: TlvHeader
    tlvs: tuple[tuple[int, int], ...]
    points: np.ndarray
    side_info: np.ndarray
    range_profile: np.ndarray | None
    noise_profile: np.ndarray | None
    azimuth_heatmap: np.ndarray | None
    range_doppler: np.ndarray | None
    stats: dict[str, int]
    temperature: bytes | None
    raw: dict[int, bytes] = field(repr=False)
    skipped_bytes: int = 0
    offset: int = 0

    @property
    def frame_number(self) -> int:
        return self.header.frame_number

    @property
    def range_profile_db(self) -> np.ndarray | None:
        """Range profile in dB (float64 [bins]): Q9 log2 magnitude * 20 log10(2) / 512."""
        if self.range_profile is None:
            return None
        return self.range_profile.astype(np.float64) * (20.0 * math.log10(2.0) / 512.0)


def parse_header(buf: bytes | bytearray | memoryview, pos: int = 0) -> TlvHeader:
    """Decode the 32 bytes after the magic word at ``pos``."""
    return TlvHeader(*struct.unpack_from("<8I", buf, pos + len(MAGIC)))


def decode_frame(packet: bytes, skipped_bytes: int = 0, offset: int = 0) -> TlvFrame:
    """Decode one whole packet (``totalPacketLen`` bytes from the magic word). ValueError when its TLVs do
    not fit in the packet."""
    h = parse_header(packet)
    pos = HEADER_BYTES
    tlvs: list[tuple[int, int]] = []
    raw: dict[int, bytes] = {}
    for _ in range(h.num_tlvs):
        if pos + TLV_HEADER_BYTES > len(packet):
            raise ValueError(f"frame {h.frame_number}: TLV header at byte {pos} beyond the packet ({len(packet)})")
        typ, length = struct.unpack_from("<II", packet, pos)
        pos += TLV_HEADER_BYTES
        if pos + length > len(packet):
            raise ValueError(f"frame {h.frame_number}: TLV type {typ} of {length} bytes overruns the packet")
        tlvs.append((typ, length))
        raw[typ] = bytes(packet[pos : pos + length])
        pos += length
    n = h.num_detected_obj
    points = np.zeros((0, 4), np.float32)
    if TLV_POINTS in raw and raw[TLV_POINTS]:  # the demo sends a zero-length type 1 when nothing was detected
        points = np.frombuffer(raw[TLV_POINTS], "<f4").reshape(-1, 4).astype(np.float32)
    side = np.zeros((0, 2), np.int16)
    if raw.get(TLV_POINT_SIDE_INFO):
        side = np.frombuffer(raw[TLV_POINT_SIDE_INFO], "<i2").reshape(-1, 2).astype(np.int16)
    if len(points) not in (0, n):
        raise ValueError(f"frame {h.frame_number}: {len(points)} points but numDetectedObj {n}")

    def u16(t: int) -> np.ndarray | None:
        return np.frombuffer(raw[t], "<u2").astype(np.uint16) if t in raw else None

    heat = None
    if TLV_AZIMUTH_HEATMAP in raw:
        w = np.frombuffer(raw[TLV_AZIMUTH_HEATMAP], "<i2").reshape(-1, 2).astype(np.float32)
        heat = (w[:, 1] + 1j * w[:, 0]).astype(np.complex64)
    stats = {}
    if len(raw.get(TLV_STATS, b"")) >= 24:
        stats = dict(zip(STATS_FIELDS, struct.unpack_from("<6I", raw[TLV_STATS]), strict=True))
    return TlvFrame(
        header=h,
        tlvs=tuple(tlvs),
        points=points,
        side_info=side,
        range_profile=u16(TLV_RANGE_PROFILE),
        noise_profile=u16(TLV_NOISE_PROFILE),
        azimuth_heatmap=heat,
        range_doppler=u16(TLV_RANGE_DOPPLER),
        stats=stats,
        temperature=raw.get(TLV_TEMPERATURE),
        raw=raw,
        skipped_bytes=skipped_bytes,
        offset=offset,
    )


class TlvParser:
    """Incremental parser: :meth:`feed` bytes as they arrive, get whole frames back.

    A candidate header whose totalPacketLen is impossible (smaller than the header, larger than
    :data:`MAX_PACKET_BYTES`) or whose TLVs do not fit is taken for garbage: the parser moves one byte on and
    looks for the next magic word. A frame whose claimed length holds another magic word was cut short: it
    is skipped up to that word (8 given bytes occur inside a real frame with probability ~len/2**64).
    Skipped bytes are added to the next frame's ``skipped_bytes`` and to
    :attr:`skipped_bytes` in total.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._base = 0  # stream offset of _buf[0]
        self._pending_skip = 0
        self.skipped_bytes = 0
        self.frames = 0

    def _skip(self, n: int) -> None:
        del self._buf[:n]
        self._base += n
        self._pending_skip += n
        self.skipped_bytes += n

    def feed(self, data: bytes) -> list[TlvFrame]:
        self._buf += data
        out: list[TlvFrame] = []
        while True:
            i = self._buf.find(MAGIC)
            if i < 0:
                keep = len(MAGIC) - 1  # a magic word may straddle two reads
                if len(self._buf) > keep:
                    self._skip(len(self._buf) - keep)
                return out
            if i:
                self._skip(i)
            if len(self._buf) < HEADER_BYTES:
                return out
            h = parse_header(self._buf)
            if not HEADER_BYTES <= h.total_packet_len <= MAX_PACKET_BYTES:
                self._skip(1)
                continue
            # A magic word inside the claimed length means this frame was cut short (bytes lost on the
            # wire): its bytes up to the next frame are skipped and reported.
            j = self._buf.find(MAGIC, len(MAGIC), min(len(self._buf), h.total_packet_len))
            if j >= 0:
                self._skip(j)
                continue
            if len(self._buf) < h.total_packet_len:
                return out
            packet = bytes(self._buf[: h.total_packet_len])
            try:
                frame = decode_frame(packet, self._pending_skip, self._base)
            except (ValueError, struct.error):
                self._skip(1)
                continue
            del self._buf[: h.total_packet_len]
            self._base += h.total_packet_len
            self._pending_skip = 0
            self.frames += 1
            out.append(frame)

    @property
    def buffered_bytes(self) -> int:
        """Bytes held waiting for the rest of a frame."""
        return len(self._buf)


def parse_stream(chunks: bytes | Iterable[bytes]) -> Iterator[TlvFrame]:
    """Frames of a recorded data-port stream (bytes or an iterable of byte chunks)."""
    parser = TlvParser()
    if isinstance(chunks, (bytes, bytearray, memoryview)):
        chunks = [bytes(chunks)]
    for chunk in chunks:
        yield from parser.feed(chunk)


def range_bin_spacing_m(num_adc_samples: int, sample_rate_hz: float, slope_hz_per_s: float) -> float:
    """Range-profile bin spacing of the demo [m]: its range FFT has the next power of two of the ADC samples,
    so a bin is c * fs / (2 * slope * nfft)."""
    from radareye.constants import C_M_PER_S

    nfft = 1 << max(0, math.ceil(math.log2(num_adc_samples)))
    return C_M_PER_S * sample_rate_hz / (2.0 * slope_hz_per_s * nfft)


def profile_peak(profile_db: np.ndarray, lo_bin: int, hi_bin: int) -> tuple[float, float]:
    """Peak of a range profile within bins [lo_bin, hi_bin): ``(fractional bin, peak dB)``.

    Sub-bin position by a parabola through the peak and its neighbours on the dB values (a log-magnitude
    parabola; exact for a Gaussian main lobe, within ~0.1 bin for a Hann-windowed sinc). NaN when the window
    is empty.
    """
    p = np.asarray(profile_db, dtype=np.float64)
    lo, hi = max(0, lo_bin), min(len(p), hi_bin)
    if hi <= lo:
        return math.nan, math.nan
    k = lo + int(np.argmax(p[lo:hi]))
    frac = 0.0
    if 0 < k < len(p) - 1:
        a, b, c = p[k - 1], p[k], p[k + 1]
        den = a - 2 * b + c
        if den < 0:
            frac = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return k + frac, float(p[k])
