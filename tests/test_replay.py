"""DCA1000 replay against the real corner-reflector capture and hand-built files of every layout."""

from __future__ import annotations

import json
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from radareye.config import default_config
from radareye.errors import CaptureError
from radareye.io.replay import PartialCaptureWarning, ReplaySource, encode_frame
from tests.conftest import fixture_path

RAW = "raw_adc/iwr6843_dca1000_adc_data_Raw_0.bin"

# The fixture's waveform (TI's model script): 256 samples, 64 loops of 3 TX chirps, 4 RX, I first.
FIXTURE_CFG = """\
dfeDataOutputMode 1
channelCfg 15 7 0
adcCfg 2 1
adcbufCfg -1 0 0 1 1
profileCfg 0 60 7 3 24 0 0 166 1 256 12500 0 0 158
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 4
chirpCfg 2 2 0 0 0 0 0 2
frameCfg 0 2 64 0 100 1 0
"""


def _range_peaks(src: ReplaySource) -> list[int]:
    adc = src.frame(0).adc
    spec = np.fft.fft(adc * np.hanning(adc.shape[-1]), axis=-1)
    power = (np.abs(spec) ** 2).sum(axis=(0, 1))
    return [int(b) for b in np.argsort(power)[::-1][:3]]


@pytest.fixture
def fixture_cfg(tmp_path: Path) -> Path:
    p = tmp_path / "fixture.cfg"
    p.write_text(FIXTURE_CFG)
    return p


def test_corner_reflector_at_bin_38(fixture_cfg: Path) -> None:
    src = ReplaySource(fixture_path(RAW), fixture_cfg)
    assert len(src) == 1 and src.leftover_bytes == 0
    assert src.iq_order == "IQ" and src.layout == "iiqq"
    frame = src.frame(0)
    assert frame.adc.dtype == np.complex64 and frame.adc.shape == (192, 4, 256)
    # first int16 words 6561 112 3761 4568 -4038 -2288 -408 -7117 (IIQQ, I first)
    np.testing.assert_array_equal(frame.adc[0, 0, :4], [6561 + 3761j, 112 + 4568j, -4038 - 408j, -2288 - 7117j])
    assert _range_peaks(src) == [38, 37, 39]


def test_wrong_layouts_do_not_find_bin_38(fixture_cfg: Path) -> None:
    assert _range_peaks(ReplaySource(fixture_path(RAW), fixture_cfg, layout="iqiq"))[0] == 90
    assert _range_peaks(ReplaySource(fixture_path(RAW), fixture_cfg, iq_order="QI"))[0] == 218


def _literal_iiqq(adc: np.ndarray, iq_order: str) -> bytes:
    """Slow literal writer of the 2-lane layout: per chirp, per RX, X0(n) X0(n+1) X1(n) X1(n+1)."""
    words = []
    chirps, rx, n = adc.shape
    for c in range(chirps):
        for r in range(rx):
            for s in range(0, n, 2):
                a, b = adc[c, r, s], adc[c, r, s + 1]
                x0 = (a.real, b.real) if iq_order == "IQ" else (a.imag, b.imag)
                x1 = (a.imag, b.imag) if iq_order == "IQ" else (a.real, b.real)
                words += [*x0, *x1]
    return np.asarray(words, dtype="<i2").tobytes()


def _random_adc(cfg, rng: np.random.Generator) -> np.ndarray:
    shape = cfg.frame_shape
    return (rng.integers(-3000, 3000, shape) + 1j * rng.integers(-3000, 3000, shape)).astype(np.complex64)


@pytest.mark.parametrize("iq_order", ["IQ", "QI"])
def test_encoder_matches_literal_layout(iq_order: str) -> None:
    cfg = default_config()
    adc = _random_adc(cfg, np.random.default_rng(1))
    assert encode_frame(adc, iq_order, "iiqq") == _literal_iiqq(adc, iq_order)


@pytest.mark.parametrize("layout", ["iiqq", "iqiq", "4lane"])
@pytest.mark.parametrize("iq_order", ["IQ", "QI"])
def test_round_trip_every_layout(tmp_path: Path, layout: str, iq_order: str) -> None:
    cfg = default_config()
    rng = np.random.default_rng(2)
    frames = [_random_adc(cfg, rng) for _ in range(3)]
    path = tmp_path / "c.bin"
    path.write_bytes(b"".join(encode_frame(f, iq_order, layout) for f in frames))
    src = ReplaySource(path, cfg, iq_order=iq_order, layout=layout)
    got = list(src)
    assert [f.index for f in got] == [0, 1, 2]
    assert [f.time_s for f in got] == pytest.approx([0.0, 0.02, 0.04])
    for a, b in zip(frames, got, strict=True):
        np.testing.assert_array_equal(a, b.adc)
        assert b.complete


def test_iqiq_literal(tmp_path: Path) -> None:
    cfg = default_config()
    adc = _random_adc(cfg, np.random.default_rng(3))
    words = np.stack([adc.real, adc.imag], axis=-1).astype("<i2")  # I0 Q0 I1 Q1 ...
    path = tmp_path / "iqiq.bin"
    path.write_bytes(words.tobytes())
    np.testing.assert_array_equal(ReplaySource(path, cfg, iq_order="IQ", layout="iqiq").frame(0).adc, adc)


@pytest.mark.parametrize("bits", [12, 14])
def test_sign_extension(tmp_path: Path, bits: int) -> None:
    cfg = default_config()
    n = int(np.prod(cfg.frame_shape)) * 2
    values = np.resize(np.array([0, 1, -1, 2 ** (bits - 1) - 1, -(2 ** (bits - 1)), -5]), n)
    raw = (values & ((1 << bits) - 1)).astype("<u2")  # two's complement in the low bits, high bits zero
    path = tmp_path / "narrow.bin"
    path.write_bytes(raw.tobytes())
    adc = ReplaySource(path, cfg, iq_order="IQ", layout="iqiq", adc_bits=bits).frame(0).adc
    np.testing.assert_array_equal(adc.real.ravel(), values[0::2])
    np.testing.assert_array_equal(adc.imag.ravel(), values[1::2])


def test_partial_file_reads_whole_frames_and_warns(tmp_path: Path) -> None:
    cfg = default_config()
    rng = np.random.default_rng(4)
    frames = [_random_adc(cfg, rng) for _ in range(2)]
    path = tmp_path / "partial.bin"
    path.write_bytes(b"".join(encode_frame(f, cfg.iq_order) for f in frames) + b"\x01" * 1000)
    with pytest.warns(PartialCaptureWarning, match="1000 bytes left over"):
        src = ReplaySource(path, cfg)
    assert len(src) == 2 and src.leftover_bytes == 1000
    np.testing.assert_array_equal(src.frame(1).adc, frames[1])


def test_empty_missing_and_too_short(tmp_path: Path) -> None:
    cfg = default_config()
    empty = tmp_path / "empty.bin"
    empty.write_bytes(b"")
    with pytest.raises(CaptureError, match="empty"):
        ReplaySource(empty, cfg)
    with pytest.raises(CaptureError, match="no such file"):
        ReplaySource(tmp_path / "missing.bin", cfg)
    short = tmp_path / "short.bin"
    short.write_bytes(b"\0" * 100)
    with pytest.raises(CaptureError, match="less than one frame"):
        ReplaySource(short, cfg)


def _packetize(stream: bytes, size: int = 1456) -> list[tuple[int, int, bytes]]:
    return [(i // size + 1, i, stream[i : i + size]) for i in range(0, len(stream), size)]


def _with_headers(packets: list[tuple[int, int, bytes]]) -> bytes:
    out = b""
    for seq, count, payload in packets:
        out += seq.to_bytes(4, "little") + len(payload).to_bytes(4, "little") + count.to_bytes(6, "little")
        out += payload
    return out


def test_packet_headers_with_a_lost_packet_flag_not_shift(tmp_path: Path) -> None:
    cfg = default_config()
    rng = np.random.default_rng(5)
    frames = [_random_adc(cfg, rng) for _ in range(4)]
    stream = b"".join(encode_frame(f, cfg.iq_order) for f in frames)
    packets = _packetize(stream)
    lost_seq = 10  # inside frame 1 (8192-byte frames, 1456-byte packets)
    kept = [p for p in packets if p[0] != lost_seq]
    kept[3], kept[4] = kept[4], kept[3]  # and two packets stored out of order
    path = tmp_path / "hdr.bin"
    path.write_bytes(_with_headers(kept))
    got = list(ReplaySource(path, cfg, packet_headers=True))
    assert len(got) == 4
    lost_start = (lost_seq - 1) * 1456
    hit = {lost_start // cfg.bytes_per_frame, (lost_start + 1455) // cfg.bytes_per_frame}
    for f, ref in zip(got, frames, strict=True):
        if f.index in hit:
            assert f.lost_bytes > 0
        else:
            assert f.lost_bytes == 0
            np.testing.assert_array_equal(f.adc, ref)  # nothing shifted
    assert sum(f.lost_bytes for f in got) == 1456


def test_frames_csv_beside_capture_sets_flags(tmp_path: Path) -> None:
    cfg = default_config()
    rng = np.random.default_rng(6)
    (tmp_path / "capture.bin").write_bytes(b"".join(encode_frame(_random_adc(cfg, rng)) for _ in range(3)))
    (tmp_path / "frames.csv").write_text("frame,host_time_s,lost_bytes\n0,0.0,0\n1,0.02,512\n2,0.04,0\n")
    src = ReplaySource(tmp_path / "capture.bin", cfg, iq_order="IQ")
    assert [f.lost_bytes for f in src] == [0, 512, 0]


@pytest.mark.slow
def test_large_capture_streams_in_constant_memory(tmp_path: Path) -> None:
    cfg = default_config()
    path = tmp_path / "big.bin"
    n_frames = 200_000  # 1.6 GB, sparse on disk
    with path.open("wb") as fh:
        fh.truncate(n_frames * cfg.bytes_per_frame)
    src = ReplaySource(path, cfg)
    assert len(src) == n_frames
    tracemalloc.start()
    for k in range(n_frames - 50, n_frames):
        src.frame(k)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 5 * 2**20


def test_replay_stats_cli(tmp_path: Path) -> None:
    cfg = default_config()
    rng = np.random.default_rng(7)
    (tmp_path / "capture.cfg").write_text(cfg.to_cfg())
    frames = [_random_adc(cfg, rng) for _ in range(5)]
    (tmp_path / "capture.bin").write_bytes(b"".join(encode_frame(f, cfg.iq_order) for f in frames) + b"\0" * 10)
    res = subprocess.run(
        [sys.executable, "-m", "radareye.cli.main", "replay-stats", "--adc", str(tmp_path), "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["frames"] == 5
    assert out["duration_s"] == pytest.approx(0.1)
    assert out["partial_tail_bytes"] == 10
    assert "10 bytes left over" in res.stderr
    power = np.mean(np.abs(np.stack(frames)) ** 2, axis=(0, 1, 3))
    assert [out["rx_power_db"][f"RX{r}"] for r in range(4)] == pytest.approx(10 * np.log10(power), abs=1e-3)
