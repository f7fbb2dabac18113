"""DCA1000 protocol, real pcap traffic, byte-count reassembly (loss, reorder, 48-bit counts), receive buffers."""

from __future__ import annotations

import socket
import warnings

import numpy as np
import pytest

from radareye.config import parse_cfg
from radareye.errors import SourceError
from radareye.hw import dca1000 as d
from radareye.hw.emulators import Dca1000Emulator
from radareye.hw.pcap import read_udp
from radareye.io.replay import decode_frame
from tests.conftest import REPO, fixture_path, free_udp_port

DEFAULT_CFG = REPO / "radareye" / "data" / "iwr6843_level.cfg"


# ---- wire formats and the real pcaps -------------------------------------------------------------------


def test_command_encoding_matches_doc_layout():
    pkt = d.encode_command(d.CONFIG_FPGA_GEN, d.FPGA_GEN_IWR6843)
    assert pkt.hex() == "5aa50300060001020102031eaaee"
    assert d.decode_command(pkt) == (d.CONFIG_FPGA_GEN, bytes.fromhex("01020102031e"))
    # packet size 1472, 25 us -> 25 * 1000 / 8 = 3125 = 0x0C35
    assert d.packet_data_payload(1472, 25.0).hex() == "c005350c0000"
    with pytest.raises(ValueError):
        d.packet_data_payload(1473)
    assert d.fpga_gen_payload(2) == d.FPGA_GEN_IWR6843
    assert d.fpga_gen_payload(4).hex() == "0101010203" + "1e"  # xWR1443: LVDS mode 1 = 4 lanes


def test_pcap_command_replies_and_fpga_version():
    path = fixture_path("dca1000_pcap/test_cmd.pcap")
    replies = [d.decode_reply(u.payload) for u in read_udp(path)]
    assert [r.code for r in replies] == [0x01, 0x02, 0x05, 0x06, 0x0B, 0x03, 0x04, 0x09, 0x0A, 0x0E]
    assert all(r.status == 0 for r in replies[:-1])
    v = d.decode_fpga_version(replies[-1].status)
    assert replies[-1].status == 0x0402
    assert (v.major, v.minor, v.playback) == (2, 8, False)
    assert d.encode_fpga_version(2, 8) == 0x0402


def _one_frame_packets():
    path = fixture_path("dca1000_pcap/test_one_frame.pcap")
    return list(read_udp(path))


def test_pcap_one_frame_sequence_and_byte_counts():
    dgrams = _one_frame_packets()
    assert all(u.src_ip == "192.168.33.180" and u.src_port == 1024 for u in dgrams)
    cmd = [d.decode_reply(u.payload) for u in dgrams if u.dst_port == 4096]
    assert [(r.code, r.status) for r in cmd[:5]] == [(0x09, 0), (0x01, 0), (0x03, 0), (0x0B, 0), (0x05, 0)]
    assert (cmd[-1].code, cmd[-1].status) == (d.ASYNC_STATUS, 0x0100)
    assert d.async_status_names(cmd[-1].status) == ["RECORD_COMPLETED"]
    data = [d.decode_data_packet(u.payload) for u in dgrams if u.dst_port == 4098]
    assert [s for s, _, _ in data] == list(range(1, 13))
    assert [c for _, c, _ in data] == [1456 * k for k in range(12)]
    assert [len(p) for _, _, p in data] == [1456] * 11 + [368]
    assert sum(len(p) for _, _, p in data) == 16384


def test_pcap_one_frame_q_first_samples():
    data = [d.decode_data_packet(u.payload) for u in _one_frame_packets() if u.dst_port == 4098]
    asm = d.StreamAssembler(16384, reorder_packets=0)
    frames = []
    for s, c, p in data:
        frames += asm.feed(s, c, p)
    frames += asm.flush()
    assert len(frames) == 1 and frames[0].lost_bytes == 0
    words = np.frombuffer(frames[0].data, "<i2")
    assert list(words[:4]) == [168, -356, -255, -497]
    # Literal IIQQ Q-first decode, pair by pair, as the reference.
    ref = []
    for k in range(0, len(words), 4):
        q0, q1, i0, i1 = (int(x) for x in words[k : k + 4])
        ref += [complex(i0, q0), complex(i1, q1)]
    assert len(ref) == 4096
    assert ref[0] == -255 + 168j and ref[1] == -497 - 356j
    assert ref[4065] == 223 + 120j and ref[3293] == -90 - 615j
    assert ref[415] == -88 + 193j and ref[1255] == 366 - 21j
    # The project's decoder with a cfg of 4 chirps x 4 RX x 256 samples (16384 bytes), Q first.
    cfg = parse_cfg(DEFAULT_CFG)
    assert cfg.bytes_per_frame == 16384 and cfg.iq_order == "QI"
    adc = decode_frame(words, cfg, "QI").reshape(-1)
    np.testing.assert_array_equal(adc, np.asarray(ref, np.complex64))


# ---- reassembly ----------------------------------------------------------------------------------------


def _packets(stream: bytes, payload: int = 1456, start_count: int = 0, start_seq: int = 1):
    out = []
    for k, off in enumerate(range(0, len(stream), payload)):
        out.append((start_seq + k, start_count + off, stream[off : off + payload]))
    return out


def _affected_frames(packets, dropped, frame_bytes, start_count=0):
    """Reference: frames touched by the byte ranges of the dropped packets."""
    hit = {}
    for s, c, p in packets:
        if s in dropped:
            lo, hi = c - start_count, c - start_count + len(p)
            for k in range(lo // frame_bytes, (hi - 1) // frame_bytes + 1):
                a, b = max(lo, k * frame_bytes), min(hi, (k + 1) * frame_bytes)
                hit[k] = hit.get(k, 0) + b - a
    return hit


def _assemble(asm, packets):
    frames = []
    for s, c, p in packets:
        frames += asm.feed(s, c, p, now_s=0.0)
    return frames + asm.flush(now_s=0.0)


@pytest.mark.parametrize("frame_bytes", [16384, 1000, 1456 * 3])
def test_assembly_without_loss_is_the_stream(frame_bytes):
    rng = np.random.default_rng(1)
    stream = rng.integers(0, 256, frame_bytes * 7, dtype=np.uint8).tobytes()
    frames = _assemble(d.StreamAssembler(frame_bytes), _packets(stream))
    assert [f.index for f in frames] == list(range(7))
    assert b"".join(f.data for f in frames) == stream
    assert all(f.lost_bytes == 0 for f in frames)


def test_dropped_packets_flag_exactly_the_affected_frames():
    fb = 16384
    rng = np.random.default_rng(2)
    stream = rng.integers(1, 256, fb * 10, dtype=np.uint8).tobytes()  # no zero bytes: holes are visible
    pkts = _packets(stream)
    dropped = {3, 12, 13, 57}  # 12 straddles frames 0/1 (bytes 16016..17472)
    asm = d.StreamAssembler(fb)
    frames = _assemble(asm, [p for p in pkts if p[0] not in dropped])
    expected = _affected_frames(pkts, dropped, fb)
    assert len(frames) == 10
    assert {f.index: f.lost_bytes for f in frames if f.lost_bytes} == expected
    assert set(expected) == {0, 1, 4, 5}  # 57 straddles frames 4/5 (bytes 81536..82992)
    out = b"".join(f.data for f in frames)
    assert len(out) == len(stream)  # never shifted
    for s, c, p in pkts:
        assert out[c : c + len(p)] == (bytes(len(p)) if s in dropped else p)
    assert asm.stats.lost_packets == 4 and asm.stats.reordered_packets == 0
    assert asm.stats.lost_bytes == 4 * 1456


def test_reordered_packets_are_put_back():
    fb = 8192
    rng = np.random.default_rng(3)
    stream = rng.integers(0, 256, fb * 6, dtype=np.uint8).tobytes()
    pkts = _packets(stream)
    order = list(pkts)
    for i in (4, 9, 20):  # swap with the next one
        order[i], order[i + 1] = order[i + 1], order[i]
    order[25], order[29] = order[29], order[25]
    asm = d.StreamAssembler(fb, reorder_packets=8)
    frames = _assemble(asm, order)
    assert b"".join(f.data for f in frames) == stream
    assert all(f.lost_bytes == 0 for f in frames)
    # packets arriving after a higher sequence number: 3 swapped pairs + 26, 27, 28 and 25 after 29
    assert asm.stats.reordered_packets == 7 and asm.stats.lost_packets == 0


def test_packet_later_than_the_window_is_late_and_flagged():
    fb = 4096
    stream = bytes(range(256)) * (fb * 4 // 256)
    pkts = _packets(stream)
    late = pkts.pop(1)  # bytes 1456..2912 of frame 0
    pkts.append(late)  # arrives after everything
    asm = d.StreamAssembler(fb, reorder_packets=2)
    frames = _assemble(asm, pkts)
    assert {f.index: f.lost_bytes for f in frames if f.lost_bytes} == {0: 1456}
    assert asm.stats.late_packets == 1 and asm.stats.lost_packets == 0


def test_duplicates_are_ignored():
    fb = 2048
    stream = (np.arange(fb * 2) % 251).astype(np.uint8).tobytes()
    pkts = _packets(stream)
    frames = _assemble(d.StreamAssembler(fb), pkts[:2] + pkts[1:2] + pkts[2:])
    assert b"".join(f.data for f in frames) == stream


def test_48_bit_byte_counts_beyond_2_32():
    fb = 16384
    start = (1 << 32) - 3 * fb  # frame boundary 3 frames before 2**32: the counter crosses 32 bits
    rng = np.random.default_rng(4)
    stream = rng.integers(1, 256, fb * 6, dtype=np.uint8).tobytes()
    pkts = _packets(stream, start_count=start, start_seq=2_949_796)  # ~4 GiB / 1456 packets so far
    wire = [d.decode_data_packet(d.encode_data_packet(s, c, p)) for s, c, p in pkts]
    assert max(c for _, c, _ in wire) > 1 << 32
    assert wire == pkts
    assert int.from_bytes(d.encode_data_packet(1, (1 << 32) + 5, b"")[4:10], "little") == (1 << 32) + 5
    dropped = {pkts[40][0]}  # a packet beyond 2**32 (stream offset 58240 > 3 frames)
    asm = d.StreamAssembler(fb, start_byte=start)
    frames = _assemble(asm, [p for p in wire if p[0] not in dropped])
    n = len(b"".join(p for _, _, p in pkts)) // fb
    assert [f.index for f in frames] == list(range(n))
    expected = _affected_frames(pkts, dropped, fb, start_count=start)
    assert {f.index: f.lost_bytes for f in frames if f.lost_bytes} == expected
    assert min(expected) >= 3  # the hole lies past the 2**32 boundary
    with pytest.raises(ValueError):
        d.encode_data_packet(1, 1 << 48, b"")


def test_partial_tail_is_kept_apart():
    fb = 4096
    stream = (np.arange(fb * 2 + 1000) % 253).astype(np.uint8).tobytes()
    asm = d.StreamAssembler(fb)
    frames = _assemble(asm, _packets(stream))
    assert len(frames) == 2
    tail, holes = asm.partial_tail()
    assert tail == stream[2 * fb :] and holes == 0


# ---- receive buffer ------------------------------------------------------------------------------------


def _rmem_max() -> int | None:
    try:
        return int(open("/proc/sys/net/core/rmem_max").read())
    except OSError:
        return None


def test_rcvbuf_capped_warns_with_sysctl_hint():
    cap = _rmem_max()
    if cap is None:
        pytest.skip("no /proc/sys/net/core/rmem_max (not Linux)")
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        granted = d.request_rcvbuf(s, cap // 2)
        assert granted == cap // 2  # within the cap: granted as asked
    finally:
        s.close()
    port_c, port_d = free_udp_port(), free_udp_port()
    addr = d.DcaAddress("127.0.0.2", "127.0.0.1", port_c, port_d)
    ask = cap * 4
    with pytest.warns(d.RcvbufWarning, match=rf"sudo sysctl -w net.core.rmem_max={ask}"):
        board = d.DCA1000(addr, rcvbuf_bytes=ask).open()
    try:
        assert board.rcvbuf_granted == cap  # the kernel caps at rmem_max
    finally:
        board.close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d.DCA1000(addr, rcvbuf_bytes=cap // 4).open().close()


# ---- the board's command path against the emulator -----------------------------------------------------


def test_commands_against_emulator_and_timeout():
    pc, pd = free_udp_port(), free_udp_port()
    addr = d.DcaAddress("127.0.0.2", "127.0.0.1", pc, pd)
    with Dca1000Emulator(b"", "127.0.0.2", pc, "127.0.0.1", pd, fpga_version=(2, 9)) as emu:
        with d.DCA1000(addr, command_timeout_s=1.0, rcvbuf_bytes=1 << 16) as board:
            board.system_connect()
            assert str(board.read_fpga_version()) == "2.9 (record)"
            board.config_fpga()
            board.config_packet(1472, 25.0)
            board.record_start()
            board.record_stop()
            board.poll_async()
        assert emu.commands == [0x09, 0x0E, 0x03, 0x0B, 0x05, 0x06]
    with Dca1000Emulator(b"", "127.0.0.2", pc, "127.0.0.1", pd, silent=True):
        with d.DCA1000(addr, command_timeout_s=0.2, rcvbuf_bytes=1 << 16) as board:
            with pytest.raises(SourceError, match="did not answer SYSTEM_CONNECT within 0.2 s"):
                board.system_connect()


def test_host_address_not_local_is_named():
    # 192.0.2.1 (TEST-NET-1) is never a local address; binding fails before anything is sent.
    board = d.DCA1000(d.DcaAddress("127.0.0.2", "192.0.2.1", free_udp_port(), free_udp_port()))
    with pytest.raises(SourceError, match="192.0.2.1 is not assigned to any local interface"):
        board.open()


def test_emulator_refuses_non_loopback():
    with pytest.raises(ValueError, match="loopback"):
        Dca1000Emulator(b"", "192.168.33.180", 4096, "127.0.0.1", 4098)


def test_implausible_byte_count_is_not_zero_filled():
    fb = 4096
    stream = (np.arange(fb * 3) % 249).astype(np.uint8).tobytes()
    pkts = _packets(stream)
    pkts.insert(3, (99, 1 << 46, b"\x01" * 100))  # a corrupt header: 64 TiB ahead
    asm = d.StreamAssembler(fb, max_gap_bytes=1 << 20)
    frames = _assemble(asm, pkts)
    assert b"".join(f.data for f in frames) == stream
    assert asm.stats.implausible_packets == 1
