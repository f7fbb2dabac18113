"""sim.capture: the written capture reads back exactly through the real-format replay reader."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from radareye.config import default_config, parse_cfg, parse_cfg_text
from radareye.errors import CaptureError
from radareye.io.replay import ReplaySource
from sim.capture import TRUTH_HEADER, CaptureWriter, write_capture


def _frames(cfg, n, seed=0):
    rng = np.random.default_rng(seed)
    shape = cfg.frame_shape
    for _ in range(n):
        re = rng.integers(-32768, 32768, shape)
        im = rng.integers(-32768, 32768, shape)
        yield (re + 1j * im).astype(np.complex64)


@pytest.mark.parametrize("sample_swap", [0, 1])
def test_round_trip_through_replay_source(tmp_path, sample_swap):
    text = default_config().to_cfg().replace("adcbufCfg -1 0 1 1 1", f"adcbufCfg -1 0 {sample_swap} 1 1")
    cfg = parse_cfg_text(text, source="swap.cfg")
    assert cfg.iq_order == ("QI" if sample_swap else "IQ")
    frames = list(_frames(cfg, 5))
    truth = [(k, k * cfg.frame_period_s, 0.5 * k, 10.0 * k, k % 2 == 1) for k in range(5)]
    n = write_capture(tmp_path, cfg, iter(frames), iter(truth), {"radar_height_m": 0.3, "scenario": "x", "seed": 7})
    assert n == 5
    for name in ("capture.cfg", "capture.bin", "truth.csv", "scene.json"):
        assert (tmp_path / name).exists(), name
    assert (tmp_path / "capture.bin").stat().st_size == 5 * cfg.bytes_per_frame
    back_cfg = parse_cfg(tmp_path / "capture.cfg")
    assert back_cfg == cfg
    src = ReplaySource(tmp_path / "capture.bin", back_cfg)
    got = [f.adc for f in src]
    assert len(got) == 5
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(a, b)
    # the bytes themselves: first word pair of RX0 chirp 0 is X0(0) X0(1) with X0 = Q when Q first
    words = np.fromfile(tmp_path / "capture.bin", dtype="<i2", count=4)
    x0 = frames[0][0, 0, :2].imag if sample_swap else frames[0][0, 0, :2].real
    x1 = frames[0][0, 0, :2].real if sample_swap else frames[0][0, 0, :2].imag
    np.testing.assert_array_equal(words, np.r_[x0, x1].astype(np.int16))
    rows = list(csv.reader(open(tmp_path / "truth.csv")))
    assert tuple(rows[0]) == TRUTH_HEADER
    assert rows[3] == ["2", f"{2 * cfg.frame_period_s:.6f}", "1.00000", "20.0000", "0"]
    meta = json.loads((tmp_path / "scene.json").read_text())
    assert meta["radar_height_m"] == 0.3 and meta["seed"] == 7 and meta["frames"] == 5
    assert "numpy" in meta["versions"]


def test_partial_capture_keeps_whole_frames(tmp_path):
    cfg = default_config()
    gen = _frames(cfg, 3)
    with pytest.raises(RuntimeError):
        with CaptureWriter(tmp_path, cfg, {"radar_height_m": 0.3}) as w:
            w.write(next(gen), (0, 0.0, 0.0, 0.0, False))
            w.write(next(gen), (1, 0.02, 0.0, 0.0, False))
            raise RuntimeError("interrupted")
    src = ReplaySource(tmp_path / "capture.bin", tmp_path / "capture.cfg")
    assert len(list(src)) == 2
    assert len(list(csv.reader(open(tmp_path / "truth.csv")))) == 3


def test_bad_input_is_reported(tmp_path):
    cfg = default_config()
    with pytest.raises(CaptureError, match="radar_height_m"):
        CaptureWriter(tmp_path / "a", cfg, {})
    with CaptureWriter(tmp_path / "b", cfg, {"radar_height_m": 0.3}) as w:
        with pytest.raises(CaptureError, match=r"frame 0 has shape \(2, 2\)"):
            w.write(np.zeros((2, 2), np.complex64), (0, 0, 0, 0, 0))
    with pytest.raises(CaptureError, match="truth ended after 1 rows"):
        write_capture(tmp_path / "c", cfg, _frames(cfg, 2), [(0, 0, 0, 0, 0)], {"radar_height_m": 0.3})
