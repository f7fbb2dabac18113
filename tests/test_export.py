"""Export to HDF5/npz and replay through the h5 source; the source conformance checker."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from radareye.config import default_config
from radareye.frame import RadarFrame
from radareye.io.conformance import SourceConformanceError, check_source
from radareye.io.export import H5Source, export_frames
from radareye.io.replay import ReplaySource, encode_frame


def _capture(tmp_path: Path, n: int = 4) -> list[np.ndarray]:
    cfg = default_config()
    rng = np.random.default_rng(0)
    shape = cfg.frame_shape
    frames = [
        (rng.integers(-999, 999, shape) + 1j * rng.integers(-999, 999, shape)).astype(np.complex64) for _ in range(n)
    ]
    (tmp_path / "capture.cfg").write_text(cfg.to_cfg())
    (tmp_path / "capture.bin").write_bytes(b"".join(encode_frame(f, cfg.iq_order) for f in frames))
    (tmp_path / "frames.csv").write_text(
        "frame,host_time_s,lost_bytes\n" + "".join(f"{k},{k * 0.02},{256 if k == 2 else 0}\n" for k in range(n))
    )
    return frames


@pytest.mark.parametrize("fmt", ["h5", "npz"])
def test_export_round_trip(tmp_path: Path, fmt: str) -> None:
    frames = _capture(tmp_path)
    res = subprocess.run(
        [sys.executable, "-m", "radareye.cli.main", "export", str(tmp_path), "--format", fmt],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    src = H5Source(tmp_path / f"capture.{fmt}")
    assert src.config == default_config()
    got = list(src)
    assert [f.lost_bytes for f in got] == [0, 0, 256, 0]
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(a, b.adc)
    src.close()


def test_replay_and_h5_sources_conform(tmp_path: Path) -> None:
    _capture(tmp_path)
    check_source(ReplaySource(tmp_path / "capture.bin", tmp_path / "capture.cfg"))
    out = tmp_path / "x.h5"
    with ReplaySource(tmp_path / "capture.bin", tmp_path / "capture.cfg") as src:
        export_frames(src, src.config, out)
    check_source(H5Source(out))


class _BadShape:
    def __init__(self) -> None:
        self.config = default_config()

    def __iter__(self):
        yield RadarFrame(0, 0.0, np.zeros((1, 4, 256), np.complex64))

    def close(self) -> None: ...

    def __enter__(self):
        return self

    def __exit__(self, *a: object) -> None: ...


def test_checker_rejects_wrong_shape() -> None:
    with pytest.raises(SourceConformanceError, match="shape"):
        check_source(_BadShape())
