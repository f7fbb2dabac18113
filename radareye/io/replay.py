"""Reading DCA1000 raw captures: the ``replay`` frame source.

Layouts (see ``shared/docs/iwr6843.md``):

- ``iiqq`` (default): the DCA1000's raw 2-lane stream as recorded. Per chirp, per enabled RX, samples come
  in pairs ``X0(n) X0(n+1) X1(n) X1(n+1)``; (X0, X1) = (I, Q) when I is first (mmWave Studio, adcbufCfg
  sampleSwap 0), (Q, I) when Q is first (SDK demo over LVDS, sampleSwap 1).
- ``iqiq``: files rewritten by the DCA1000 CLI with ``reorderEnable: 1``: ``X0(n) X1(n)`` pairs.
- ``4lane``: 4-lane devices (xWR1443): per sample, X0 of RX0..RX3 then X1 of RX0..RX3.
- ``packet_headers=True``: each stored packet carries a 14-byte header (u32 sequence, u32 payload size,
  u48 byte count) in front of its payload; gaps in the byte count are lost data, zero-filled and flagged.

The I/Q order comes from the cfg's ``adcbufCfg`` sample swap unless overridden. 12/14-bit captures are
sign-extended. Files are memory-mapped: a multi-GB capture streams in constant memory.
"""

from __future__ import annotations

import argparse
import csv
import json
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from radareye.config import RadarConfig, parse_cfg
from radareye.errors import CaptureError
from radareye.frame import RadarFrame

LAYOUTS = ("iiqq", "iqiq", "4lane")
PACKET_HEADER_BYTES = 14


class PartialCaptureWarning(UserWarning):
    """A capture whose size is not a whole number of frames."""


def decode_frame(
    words: np.ndarray,
    cfg: RadarConfig,
    iq_order: str = "IQ",
    layout: str = "iiqq",
    adc_bits: int = 16,
) -> np.ndarray:
    """Decode one frame of raw int16 words into the ADC cube.

    Args:
        words: int16 (or uint16) array of ``bytes_per_frame // 2`` words in stream order.
        cfg: the capture's configuration (chirps, RX, samples).
        iq_order: ``"IQ"`` (I first) or ``"QI"`` (Q first).
        layout: one of ``iiqq``, ``iqiq``, ``4lane``.
        adc_bits: 12, 14 or 16; narrower samples are sign-extended from their low bits.

    Returns:
        complex64 array [chirps, rx, samples] (ADC counts).
    """
    chirps, rx, n = cfg.frame_shape
    w = np.asarray(words)
    if adc_bits != 16:
        u = w.view(np.uint16).astype(np.int32) & ((1 << adc_bits) - 1)
        u[u >= 1 << (adc_bits - 1)] -= 1 << adc_bits
        w = u
    w = w.astype(np.float32, copy=False)
    if layout == "iiqq":
        if n % 2:
            raise CaptureError("the IIQQ layout needs an even number of samples per chirp")
        q = w.reshape(chirps, rx, n // 2, 2, 2)  # [.., pair, X0/X1, n/n+1]
        x0 = q[:, :, :, 0, :].reshape(chirps, rx, n)
        x1 = q[:, :, :, 1, :].reshape(chirps, rx, n)
    elif layout == "iqiq":
        q = w.reshape(chirps, rx, n, 2)
        x0, x1 = q[..., 0], q[..., 1]
    elif layout == "4lane":
        q = w.reshape(chirps, n, 2, rx)  # [chirp, sample, X0/X1, rx]
        x0 = q[:, :, 0, :].transpose(0, 2, 1)
        x1 = q[:, :, 1, :].transpose(0, 2, 1)
    else:
        raise ValueError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
    i, qq = (x0, x1) if iq_order == "IQ" else (x1, x0)
    out = np.empty((chirps, rx, n), dtype=np.complex64)
    out.real = i
    out.imag = qq
    return out


def encode_frame(adc: np.ndarray, iq_order: str = "IQ", layout: str = "iiqq") -> bytes:
    """Inverse of :func:`decode_frame` for 16-bit data: ADC cube [chirps, rx, samples] -> raw bytes.

    Values are rounded and clipped to int16 (what the ADC's 16-bit words can hold).
    """
    chirps, rx, n = adc.shape
    i = np.clip(np.rint(adc.real), -32768, 32767).astype("<i2")
    q = np.clip(np.rint(adc.imag), -32768, 32767).astype("<i2")
    x0, x1 = (i, q) if iq_order == "IQ" else (q, i)
    if layout == "iiqq":
        out = np.empty((chirps, rx, n // 2, 2, 2), dtype="<i2")
        out[:, :, :, 0, :] = x0.reshape(chirps, rx, n // 2, 2)
        out[:, :, :, 1, :] = x1.reshape(chirps, rx, n // 2, 2)
    elif layout == "iqiq":
        out = np.stack([x0, x1], axis=-1)
    elif layout == "4lane":
        out = np.stack([x0.transpose(0, 2, 1), x1.transpose(0, 2, 1)], axis=2)
    else:
        raise ValueError(f"unknown layout {layout!r}; known: {', '.join(LAYOUTS)}")
    return np.ascontiguousarray(out).tobytes()


class _PacketIndex:
    """Byte-stream view of a file of 14-byte-header packets: maps stream offsets to file offsets."""

    def __init__(self, path: Path, mm: np.ndarray) -> None:
        starts, counts, sizes = [], [], []
        pos, total = 0, mm.shape[0]
        while pos + PACKET_HEADER_BYTES <= total:
            head = mm[pos : pos + PACKET_HEADER_BYTES].tobytes()
            size = int.from_bytes(head[4:8], "little")
            count = int.from_bytes(head[8:14], "little")
            if size == 0 or size > 65536:
                raise CaptureError(f"{path}: packet header at byte {pos} has an impossible size {size}")
            if pos + PACKET_HEADER_BYTES + size > total:
                warnings.warn(
                    f"{path}: last packet at byte {pos} is truncated ({total - pos - PACKET_HEADER_BYTES} of "
                    f"{size} payload bytes); its bytes are treated as lost",
                    PartialCaptureWarning,
                    stacklevel=3,
                )
                break
            starts.append(pos + PACKET_HEADER_BYTES)
            counts.append(count)
            sizes.append(size)
            pos += PACKET_HEADER_BYTES + size
        self.file_starts = np.asarray(starts, dtype=np.int64)
        self.stream_starts = np.asarray(counts, dtype=np.int64)
        self.sizes = np.asarray(sizes, dtype=np.int64)
        order = np.argsort(self.stream_starts, kind="stable")
        self.file_starts, self.stream_starts, self.sizes = (
            self.file_starts[order],
            self.stream_starts[order],
            self.sizes[order],
        )
        self.stream_bytes = int((self.stream_starts + self.sizes).max()) if len(starts) else 0

    def read(self, mm: np.ndarray, start: int, length: int) -> tuple[bytes, int]:
        """Stream bytes [start, start+length): returns (bytes zero-filled where missing, missing count)."""
        buf = bytearray(length)
        have = 0
        lo = int(np.searchsorted(self.stream_starts + self.sizes, start, side="right"))
        for k in range(lo, len(self.stream_starts)):
            s, size, f = int(self.stream_starts[k]), int(self.sizes[k]), int(self.file_starts[k])
            if s >= start + length:
                break
            a, b = max(s, start), min(s + size, start + length)
            if b > a:
                buf[a - start : b - start] = mm[f + a - s : f + b - s].tobytes()
                have += b - a
        return bytes(buf), length - have


class ReplaySource:
    """Frames of a recorded DCA1000 capture.

    Args:
        adc_path: the raw ``.bin`` file.
        config: its configuration (a :class:`RadarConfig` or a path to the .cfg).
        iq_order: ``"IQ"``/``"QI"`` to override the cfg's adcbufCfg sample swap.
        layout: ``iiqq`` (default; ``4lane`` is chosen for 4-lane devices), ``iqiq``.
        packet_headers: the file stores 14-byte packet headers (DCA1000 CLI post-processing mode).
        adc_bits: override the cfg's adcCfg bits (12, 14, 16).
        frames_csv: loss flags and host times as written by ``radareye record`` (``frame,host_time_s,
            lost_bytes``); by default ``frames.csv`` beside the .bin is used when present.

    A file whose size is not a whole number of frames is read up to the last whole frame, with a
    :class:`PartialCaptureWarning` stating the bytes left over (see :attr:`leftover_bytes`).
    """

    def __init__(
        self,
        adc_path: str | Path,
        config: RadarConfig | str | Path,
        iq_order: str | None = None,
        layout: str | None = None,
        packet_headers: bool = False,
        adc_bits: int | None = None,
        frames_csv: str | Path | None = None,
    ) -> None:
        self.path = Path(adc_path)
        self.config = config if isinstance(config, RadarConfig) else parse_cfg(config)
        self.config.require_supported("replay")
        cfg = self.config
        if cfg.chirps_per_frame == 0:
            raise CaptureError(f"{cfg.source}: the configuration has no frameCfg, frame size unknown")
        self.iq_order = (iq_order or cfg.iq_order).upper()
        if self.iq_order not in ("IQ", "QI"):
            raise ValueError(f"iq_order must be 'IQ' or 'QI', got {iq_order!r}")
        self.layout = layout or ("4lane" if cfg.device.lvds_lanes == 4 else "iiqq")
        if self.layout not in LAYOUTS:
            raise ValueError(f"layout must be one of {', '.join(LAYOUTS)}, got {layout!r}")
        self.adc_bits = adc_bits or cfg.adc.bits
        self.frame_bytes = cfg.bytes_per_frame
        if not self.path.exists():
            raise CaptureError(f"{self.path}: no such file")
        if self.path.is_dir():
            raise CaptureError(f"{self.path}: is a directory, expected a DCA1000 .bin file")
        size = self.path.stat().st_size
        if size == 0:
            raise CaptureError(f"{self.path}: empty file")
        try:
            self._mm = np.memmap(self.path, dtype=np.uint8, mode="r")
        except (OSError, ValueError) as exc:
            raise CaptureError(f"{self.path}: cannot read: {exc}") from None
        self._packets = _PacketIndex(self.path, self._mm) if packet_headers else None
        stream_bytes = self._packets.stream_bytes if self._packets else size
        self.num_frames = stream_bytes // self.frame_bytes
        self.leftover_bytes = stream_bytes - self.num_frames * self.frame_bytes
        if self.num_frames == 0:
            raise CaptureError(
                f"{self.path}: {stream_bytes} bytes is less than one frame ({self.frame_bytes} bytes for "
                f"{cfg.frame_shape} [chirps, rx, samples]); is this the capture of {cfg.source}?"
            )
        if self.leftover_bytes:
            warnings.warn(
                f"{self.path}: {stream_bytes} bytes is not a whole number of {self.frame_bytes}-byte frames; "
                f"read {self.num_frames} frames, {self.leftover_bytes} bytes left over at the end",
                PartialCaptureWarning,
                stacklevel=2,
            )
        self._host_times, self._lost = self._read_frames_csv(frames_csv)

    # ---- options shared with the CLI -----------------------------------------------------------------
    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        g = parser.add_argument_group("replay source")
        g.add_argument("--adc", help="DCA1000 raw capture (.bin); or a directory holding capture.bin")
        g.add_argument("--cfg", help="its mmWave .cfg (default: capture.cfg beside the .bin)")
        g.add_argument("--iq-order", choices=["IQ", "QI"], help="override the cfg's adcbufCfg sample swap")
        g.add_argument("--layout", choices=list(LAYOUTS), help="raw layout (default iiqq, 4lane on xWR1443)")
        g.add_argument("--packet-headers", action="store_true", help="file stores 14-byte packet headers")
        g.add_argument("--adc-bits", type=int, choices=[12, 14, 16], help="override the cfg's ADC bits")
        if not any("--device" in a.option_strings for a in parser._actions):
            g.add_argument("--device", help="iwr6843 (default for 60 GHz), iwr6843aop, iwr1443, iwr1642, iwr1843")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> ReplaySource:
        if not args.adc:
            raise CaptureError("--source replay needs --adc FILE.bin (or a capture directory)")
        adc = Path(args.adc)
        if adc.is_dir():
            adc = adc / "capture.bin"
        cfg = Path(args.cfg) if args.cfg else adc.with_name("capture.cfg")
        if not cfg.exists():
            raise CaptureError(f"{cfg}: no such .cfg (pass --cfg)")
        return cls(
            adc,
            parse_cfg(cfg, device=getattr(args, "device", None)),
            iq_order=args.iq_order,
            layout=args.layout,
            packet_headers=args.packet_headers,
            adc_bits=args.adc_bits,
        )

    def _read_frames_csv(self, frames_csv: str | Path | None) -> tuple[dict[int, float], dict[int, int]]:
        p = Path(frames_csv) if frames_csv else self.path.with_name("frames.csv")
        if not p.exists():
            return {}, {}
        times, lost = {}, {}
        with p.open(newline="") as fh:
            for n, row in enumerate(csv.DictReader(fh), start=2):
                try:
                    k = int(row["frame"])
                    if row.get("host_time_s"):
                        times[k] = float(row["host_time_s"])
                    if row.get("lost_bytes"):
                        lost[k] = int(row["lost_bytes"])
                except (KeyError, ValueError, TypeError):
                    raise CaptureError(f"{p}:{n}: bad row {row!r} (expected frame,host_time_s,lost_bytes)") from None
        return times, lost

    # ---- frames --------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.num_frames

    def raw_frame(self, index: int) -> tuple[bytes | np.ndarray, int]:
        """Raw bytes of frame ``index`` and the number of them that were lost (zero-filled)."""
        start = index * self.frame_bytes
        if self._packets is not None:
            data, missing = self._packets.read(self._mm, start, self.frame_bytes)
            return data, missing
        return self._mm[start : start + self.frame_bytes], 0

    def frame(self, index: int) -> RadarFrame:
        """Decode frame ``index`` (0-based)."""
        if not 0 <= index < self.num_frames:
            raise IndexError(f"frame {index} out of range 0..{self.num_frames - 1}")
        raw, missing = self.raw_frame(index)
        words = np.frombuffer(raw, dtype="<i2")
        adc = decode_frame(words, self.config, self.iq_order, self.layout, self.adc_bits)
        lost = max(missing, self._lost.get(index, 0))
        t = index * self.config.frame_period_s
        return RadarFrame(index=index, time_s=t, adc=adc, lost_bytes=lost)

    def __iter__(self) -> Iterator[RadarFrame]:
        for k in range(self.num_frames):
            yield self.frame(k)

    def close(self) -> None:
        self._mm = None  # the memory map closes when its last reference goes

    def __enter__(self) -> ReplaySource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def capture_metadata(adc_path: str | Path) -> dict[str, object]:
    """``scene.json`` beside a capture (written by ``radareye simulate``), or ``{}`` when absent."""
    p = Path(adc_path)
    meta = (p if p.is_dir() else p.parent) / "scene.json"
    if not meta.exists():
        return {}
    try:
        return json.loads(meta.read_text())
    except (OSError, ValueError) as exc:
        raise CaptureError(f"{meta}: not readable JSON: {exc}") from None
