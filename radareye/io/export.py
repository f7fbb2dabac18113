"""Export captures as self-describing array files, and replay them (the ``h5`` source).

Layout of both formats:

- ``adc``: complex64 [frames, chirps, rx, samples] (ADC counts);
- ``time_s``: float64 [frames], frame times [s];
- ``lost_bytes``: int64 [frames], bytes zero-filled in transport (0 = complete frame);
- ``frame_index``: int64 [frames];
- attributes / entries ``cfg`` (the mmWave .cfg text, parsed back with :func:`parse_cfg_text`),
  ``source`` (where the frames came from) and ``format_version``.

HDF5 files are written frame by frame into a chunked, resizable dataset and flushed as they go, so an
interrupted export leaves the frames written so far readable. ``npz`` holds the whole cube in memory.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from radareye.config import RadarConfig, parse_cfg_text
from radareye.errors import CaptureError
from radareye.frame import RadarFrame

FORMAT_VERSION = 1


def export_frames(
    frames: Iterable[RadarFrame], config: RadarConfig, out_path: str | Path, fmt: str = "h5", source: str = ""
) -> int:
    """Write ``frames`` to ``out_path`` as ``h5`` or ``npz``; returns the number of frames written."""
    out = Path(out_path)
    if fmt == "h5":
        import h5py

        shape = config.frame_shape
        n = 0
        with h5py.File(out, "w") as h5:
            h5.attrs["cfg"] = config.to_cfg()
            h5.attrs["source"] = source
            h5.attrs["format_version"] = FORMAT_VERSION
            adc = h5.create_dataset("adc", (0, *shape), maxshape=(None, *shape), dtype=np.complex64, chunks=(1, *shape))
            cols = {
                name: h5.create_dataset(name, (0,), maxshape=(None,), dtype=dt, chunks=(1024,))
                for name, dt in (("time_s", np.float64), ("lost_bytes", np.int64), ("frame_index", np.int64))
            }
            for frame in frames:
                adc.resize(n + 1, axis=0)
                adc[n] = frame.adc
                for name, value in (
                    ("time_s", frame.time_s),
                    ("lost_bytes", frame.lost_bytes),
                    ("frame_index", frame.index),
                ):
                    cols[name].resize(n + 1, axis=0)
                    cols[name][n] = value
                n += 1
                if n % 64 == 0:
                    h5.flush()
        return n
    if fmt == "npz":
        items = list(frames)
        np.savez(
            out,
            adc=np.stack([f.adc for f in items]) if items else np.zeros((0, *config.frame_shape), np.complex64),
            time_s=np.array([f.time_s for f in items], dtype=np.float64),
            lost_bytes=np.array([f.lost_bytes for f in items], dtype=np.int64),
            frame_index=np.array([f.index for f in items], dtype=np.int64),
            cfg=np.array(config.to_cfg()),
            source=np.array(source),
            format_version=np.array(FORMAT_VERSION),
        )
        return len(items)
    raise ValueError(f"unknown export format {fmt!r}; use h5 or npz")


class H5Source:
    """Replays a file written by :func:`export_frames` (HDF5 or npz) through the same pipeline."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise CaptureError(f"{self.path}: no such file")
        self._h5 = None
        try:
            if self.path.suffix == ".npz":
                data = np.load(self.path)
                self._arrays = {k: data[k] for k in data.files}
                cfg_text = str(self._arrays["cfg"])
            else:
                import h5py

                self._h5 = h5py.File(self.path, "r")
                self._arrays = {k: self._h5[k] for k in ("adc", "time_s", "lost_bytes", "frame_index")}
                cfg_text = self._h5.attrs["cfg"]
        except (OSError, KeyError, ValueError) as exc:
            raise CaptureError(f"{self.path}: not a radareye export ({exc})") from None
        self.config = parse_cfg_text(str(cfg_text), source=f"{self.path}:cfg")
        adc = self._arrays["adc"]
        if tuple(adc.shape[1:]) != self.config.frame_shape:
            raise CaptureError(
                f"{self.path}: adc shape {adc.shape[1:]} does not match its cfg {self.config.frame_shape}"
            )

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        parser.add_argument_group("h5 source").add_argument("--h5", help="file written by `radareye export`")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> H5Source:
        if not getattr(args, "h5", None):
            raise CaptureError("--source h5 needs --h5 FILE")
        return cls(args.h5)

    def __len__(self) -> int:
        return int(self._arrays["adc"].shape[0])

    def __iter__(self) -> Iterator[RadarFrame]:
        a = self._arrays
        for k in range(len(self)):
            yield RadarFrame(
                index=int(a["frame_index"][k]),
                time_s=float(a["time_s"][k]),
                adc=np.asarray(a["adc"][k], dtype=np.complex64),
                lost_bytes=int(a["lost_bytes"][k]),
            )

    def close(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None

    def __enter__(self) -> H5Source:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
