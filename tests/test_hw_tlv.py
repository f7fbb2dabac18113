"""SDK 3.x data-port TLV parser on the real xWR68xx recording: values, the zero-length quirk, resync."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from radareye.hw import tlv
from tests.conftest import fixture_path

TLV_FILE = "uart_tlv/xwr68xx_processed_stream_2019_12_04T21_44_51_663.dat"


@pytest.fixture(scope="module")
def stream() -> bytes:
    return fixture_path(TLV_FILE).read_bytes()


def test_fixture_frames_and_frame_209(stream):
    assert len(stream) == 79360
    frames = list(tlv.parse_stream(stream))
    assert len(frames) == 101
    assert [f.frame_number for f in frames] == list(range(209, 310))
    assert all(f.header.version == 0x03030002 and f.header.platform == 0xA6843 for f in frames)
    assert {t for f in frames for t, _ in f.tlvs} == {1, 7, 2, 6}
    assert all(f.header.total_packet_len % 32 == 0 for f in frames)
    assert sum(f.header.total_packet_len for f in frames) == len(stream)
    f = frames[0]
    assert f.header.total_packet_len == 768 and f.header.num_detected_obj == 7
    assert f.tlvs == ((1, 112), (7, 28), (2, 512), (6, 24))
    np.testing.assert_allclose(f.points[0], [0.019078, 0.085100, 0.0, 0.0], atol=1e-6)
    assert f.points.shape == (7, 4) and f.side_info.shape == (7, 2)
    assert tuple(f.side_info[0]) == (181, 852)
    assert len(f.range_profile) == 256
    assert list(f.range_profile[:4]) == [4391, 4404, 4409, 4074]
    assert int(f.range_profile.max()) == 4454 and int(np.argmax(f.range_profile)) == 58
    assert f.range_profile_db[58] == pytest.approx(4454 / 512 * 20 * math.log10(2))
    assert set(f.stats) == set(tlv.STATS_FIELDS)
    assert all(fr.skipped_bytes == 0 for fr in frames)


def test_zero_length_points_quirk(stream):
    frames = {f.frame_number: f for f in tlv.parse_stream(stream)}
    empty = sorted(k for k, f in frames.items() if f.header.num_detected_obj == 0)
    assert empty == [265, 266, 287, 293]
    for k in empty:
        f = frames[k]
        assert (1, 0) in f.tlvs
        assert f.points.shape == (0, 4) and f.range_profile is not None


def test_padding_is_not_zero_and_is_ignored(stream):
    f = next(tlv.parse_stream(stream))
    used = tlv.HEADER_BYTES + sum(8 + n for _, n in f.tlvs)
    pad = stream[used : f.header.total_packet_len]
    assert len(pad) > 0 and any(pad)


def test_chunked_feeding_gives_the_same_frames(stream):
    whole = [f.frame_number for f in tlv.parse_stream(stream)]
    parser = tlv.TlvParser()
    got = []
    for i in range(0, len(stream), 37):  # reads that cut headers and magic words
        got += [f.frame_number for f in parser.feed(stream[i : i + 37])]
    assert got == whole and parser.skipped_bytes == 0


def test_resync_after_garbage_between_frames(stream):
    frames = list(tlv.parse_stream(stream))
    cut = frames[10].offset
    rng = np.random.default_rng(5)
    garbage = bytes(rng.integers(0, 256, 333, dtype=np.uint8)) + tlv.MAGIC[:5]  # includes a partial magic
    bad = stream[:cut] + garbage + stream[cut:]
    got = list(tlv.parse_stream([bad[i : i + 100] for i in range(0, len(bad), 100)]))
    assert [f.frame_number for f in got] == list(range(209, 310))
    assert got[10].skipped_bytes == len(garbage)
    assert sum(f.skipped_bytes for f in got) == len(garbage)
    assert list(got[10].range_profile) == list(frames[10].range_profile)


def test_frame_cut_short_is_skipped_and_reported(stream):
    frames = list(tlv.parse_stream(stream))
    a, b = frames[20].offset, frames[21].offset
    bad = stream[: a + 300] + stream[b:]  # frame 229 lost its last bytes on the wire
    got = list(tlv.parse_stream(bad))
    numbers = [f.frame_number for f in got]
    assert 229 not in numbers and len(got) == 100
    assert got[20].frame_number == 230 and got[20].skipped_bytes == 300


def test_impossible_header_is_garbage():
    fake = tlv.MAGIC + struct.pack("<8I", 0x03030002, 12, 0xA6843, 1, 0, 0, 0, 0)  # length 12 < header
    assert list(tlv.parse_stream(fake)) == []


def test_profile_peak_parabola_on_closed_form():
    # A parabola in dB sampled at integer bins: its vertex is recovered exactly.
    x = np.arange(64, dtype=float)
    db = 50.0 - 3.0 * (x - 20.3) ** 2
    b, peak = tlv.profile_peak(db, 5, 40)
    assert b == pytest.approx(20.3, abs=1e-9)
    assert peak == pytest.approx(db[20])
    assert math.isnan(tlv.profile_peak(db, 40, 40)[0])


def test_range_bin_spacing():
    # TI profile_2d: 256 samples at 12.5 Msps, 166 MHz/us -> c*fs/(2*S*256) = 4.41 cm
    assert tlv.range_bin_spacing_m(256, 12.5e6, 166e12) == pytest.approx(299792458 * 12.5e6 / (2 * 166e12 * 256))
    assert tlv.range_bin_spacing_m(200, 10e6, 100e12) == pytest.approx(299792458 * 10e6 / (2 * 100e12 * 256))
