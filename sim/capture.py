"""Writing simulated captures in the real format: what a real IWR6843 + DCA1000 recording leaves behind.

A capture directory holds

- ``capture.cfg``: the waveform as a complete mmWave SDK .cfg (:meth:`RadarConfig.to_cfg`, every line of the
  source file in order, so a real device accepts it);
- ``capture.bin``: the DCA1000 2-lane raw stream (``IIQQ`` pairs per RX per chirp, I/Q order from the cfg's
  ``adcbufCfg`` sample swap, :func:`radareye.io.replay.encode_frame`), appended and flushed frame by frame
  so an interrupted run leaves whole frames readable by ``--source replay``;
- ``truth.csv``: ``frame,time_s,level_cm,volume_ml,pouring`` (one row per written frame, flushed with it);
- ``scene.json``: the mount geometry the pipeline needs (``radar_height_m`` radar to the inner bottom,
  ``container_radius_m``, ``container_height_m``, ``lateral_offset_m``, ``tilt_rad``), the provenance
  (``scenario``, ``seed``, ``synth``, package versions) and, once finished, ``frames``.
"""

from __future__ import annotations

import csv
import json
import math
import platform
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata as importlib_metadata
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from radareye.config import RadarConfig
from radareye.errors import CaptureError
from radareye.io.replay import encode_frame

TRUTH_HEADER = ("frame", "time_s", "level_cm", "volume_ml", "pouring")
CAPTURE_FILES = ("capture.cfg", "capture.bin", "truth.csv", "scene.json")
_VERSIONED_PACKAGES = ("radareye", "numpy", "scipy", "mujoco", "sionna-rt", "mitsuba", "drjit")


def package_versions(packages: Iterable[str] = _VERSIONED_PACKAGES) -> dict[str, str]:
    """Installed versions of ``packages`` (from package metadata, nothing imported) plus Python's."""
    out = {"python": platform.python_version()}
    for name in packages:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            continue
    return out


@dataclass(frozen=True)
class TruthRow:
    """One ``truth.csv`` row: frame index, time [s], level [cm] above the inner bottom, volume [ml], pouring."""

    frame: int
    time_s: float
    level_cm: float
    volume_ml: float
    pouring: bool

    def cells(self) -> list[str]:
        return [
            str(int(self.frame)),
            f"{self.time_s:.6f}",
            f"{self.level_cm:.5f}",
            f"{self.volume_ml:.4f}",
            "1" if self.pouring else "0",
        ]


def _truth_row(row: Any, index: int) -> TruthRow:
    if isinstance(row, TruthRow):
        return row
    if isinstance(row, Mapping):
        return TruthRow(int(row["frame"]), float(row["time_s"]), float(row["level_cm"]), float(row["volume_ml"]),
                        bool(row["pouring"]))  # fmt: skip
    try:
        frame, time_s, level_cm, volume_ml, pouring = row
    except (TypeError, ValueError):
        raise CaptureError(
            f"truth row {index}: expected (frame, time_s, level_cm, volume_ml, pouring), got {row!r}"
        ) from None
    return TruthRow(int(frame), float(time_s), float(level_cm), float(volume_ml), bool(pouring))


class CaptureWriter:
    """Incremental writer of a capture directory (see the module docstring). Use as a context manager.

    Args:
        out_dir: the directory (created; existing capture files in it are replaced).
        config: the waveform of every frame.
        meta: scene.json content; must hold ``radar_height_m`` (radar to the inner bottom, m).
    """

    def __init__(self, out_dir: str | Path, config: RadarConfig, meta: Mapping[str, Any]) -> None:
        self.dir = Path(out_dir)
        self.config = config
        if "radar_height_m" not in meta:
            raise CaptureError(f"{self.dir}: scene.json needs radar_height_m (radar to the container's inner bottom)")
        height = meta["radar_height_m"]
        if not isinstance(height, int | float) or not math.isfinite(height) or height <= 0:
            raise CaptureError(f"{self.dir}: radar_height_m must be a positive number of metres, got {height!r}")
        config.require_supported("the capture writer")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CaptureError(f"{self.dir}: cannot create the capture directory: {exc}") from None
        if self.dir.is_file():
            raise CaptureError(f"{self.dir}: is a file, expected a directory")
        self.meta: dict[str, Any] = {
            "format": "radareye-capture-1",
            "frame_period_s": config.frame_period_s,
            "frame_shape": list(config.frame_shape),
            "iq_order": config.iq_order,
            "layout": "iiqq",
            "versions": package_versions(),
            **dict(meta),
        }
        self.frames = 0
        (self.dir / "capture.cfg").write_text(config.to_cfg())
        self._write_meta()
        self._bin = open(self.dir / "capture.bin", "wb")  # noqa: SIM115 (closed in close())
        self._truth_file = open(self.dir / "truth.csv", "w", newline="")  # noqa: SIM115
        self._truth = csv.writer(self._truth_file)
        self._truth.writerow(TRUTH_HEADER)
        self._truth_file.flush()

    def _write_meta(self) -> None:
        tmp = self.dir / "scene.json.tmp"
        tmp.write_text(json.dumps(self.meta, indent=2, sort_keys=True) + "\n")
        tmp.replace(self.dir / "scene.json")

    def write(self, adc: np.ndarray, truth: Any) -> None:
        """Append one frame (complex [chirps, rx, samples] in ADC counts; rounded and clipped to int16) and
        its truth row (a :class:`TruthRow`, a mapping or a 5-tuple in ``TRUTH_HEADER`` order)."""
        a = np.asarray(adc)
        if a.shape != self.config.frame_shape:
            raise CaptureError(
                f"{self.dir}: frame {self.frames} has shape {a.shape}, the cfg's frame shape is "
                f"{self.config.frame_shape} [chirps, rx, samples]"
            )
        if not np.isfinite(a).all():
            raise CaptureError(f"{self.dir}: frame {self.frames} holds NaN or inf")
        row = _truth_row(truth, self.frames)
        self._bin.write(encode_frame(a, iq_order=self.config.iq_order, layout="iiqq"))
        self._bin.flush()
        self._truth.writerow(row.cells())
        self._truth_file.flush()
        self.frames += 1

    def close(self) -> None:
        """Close the files and record the frame count in scene.json (idempotent)."""
        if self._bin.closed:
            return
        self._bin.close()
        self._truth_file.close()
        self.meta["frames"] = self.frames
        self._write_meta()

    def __enter__(self) -> CaptureWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None):
        self.close()


def write_capture(
    out_dir: str | Path,
    config: RadarConfig,
    frames_adc: Iterable[np.ndarray],
    truth: Iterable[Any],
    meta: Mapping[str, Any],
) -> int:
    """Write a whole capture directory; returns the number of frames written.

    ``frames_adc`` and ``truth`` are consumed together, lazily (generators are fine); they must have the
    same length. See :class:`CaptureWriter` for the arguments and checks.
    """
    with CaptureWriter(out_dir, config, meta) as w:
        it_t = iter(truth)
        for adc in frames_adc:
            try:
                row = next(it_t)
            except StopIteration:
                raise CaptureError(f"{out_dir}: truth ended after {w.frames} rows, before the frames") from None
            w.write(adc, row)
        if next(it_t, None) is not None:
            raise CaptureError(f"{out_dir}: more truth rows than the {w.frames} frames")
        return w.frames
