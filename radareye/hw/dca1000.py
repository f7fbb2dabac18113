"""DCA1000EVM over UDP: the command protocol, data-packet decoding and byte-stream reassembly.

Wire formats (little-endian, see ``shared/docs/iwr6843.md``):

- command: ``u16 0xA55A | u16 code | u16 size | payload | u16 0xEEAA``;
- reply (and async status from the board): ``u16 0xA55A | u16 code | u16 status | u16 0xEEAA``;
- data packet: ``u32 sequence (from 1) | u48 byte count of all data sent before this packet | payload``.

The host binds ``host_ip:config_port`` and ``host_ip:data_port`` and sends commands to
``dca_ip:config_port``. Nothing here has an address built in: the caller passes them (the CLI's defaults are
TI's, :mod:`radareye.constants`), so an emulator on another loopback address can stand in for the board.

:class:`StreamAssembler` turns packets into frames by byte count (never by packet boundaries): lost packets
leave zero-filled holes at their place and the frames they touch carry ``lost_bytes > 0``; reordered
packets are put back at their byte offset as long as they arrive within the reorder window.
"""

from __future__ import annotations

import errno
import select
import socket
import struct
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field

from radareye.errors import SourceError

HEADER = 0xA55A
FOOTER = 0xEEAA

RESET_FPGA = 0x01
RESET_AR_DEV = 0x02
CONFIG_FPGA_GEN = 0x03
CONFIG_EEPROM = 0x04
RECORD_START = 0x05
RECORD_STOP = 0x06
SYSTEM_CONNECT = 0x09
ASYNC_STATUS = 0x0A
CONFIG_PACKET_DATA = 0x0B
READ_FPGA_VERSION = 0x0E

COMMAND_NAMES: dict[int, str] = {
    RESET_FPGA: "RESET_FPGA",
    RESET_AR_DEV: "RESET_AR_DEV",
    CONFIG_FPGA_GEN: "CONFIG_FPGA_GEN",
    CONFIG_EEPROM: "CONFIG_EEPROM",
    RECORD_START: "RECORD_START",
    RECORD_STOP: "RECORD_STOP",
    SYSTEM_CONNECT: "SYSTEM_CONNECT",
    ASYNC_STATUS: "ASYNC_STATUS",
    CONFIG_PACKET_DATA: "CONFIG_PACKET_DATA",
    READ_FPGA_VERSION: "READ_FPGA_VERSION",
}

#: Async status bits (code 0x0A) by name, as the DCA1000 CLI reports them.
ASYNC_STATUS_BITS: dict[int, str] = {
    0: "NO_LVDS_DATA",
    1: "NO_HEADER",
    2: "EEPROM_FAILURE",
    3: "SD_CARD_DETECTED",
    4: "SD_CARD_REMOVED",
    5: "SD_CARD_FULL",
    6: "MODE_CONFIG_FAILURE",
    7: "DDR_FULL",
    8: "RECORD_COMPLETED",
    9: "LVDS_BUFFER_FULL",
    10: "PLAYBACK_COMPLETED",
    11: "PLAYBACK_OUT_OF_SEQ",
}
NO_LVDS_DATA_BIT = 0
RECORD_COMPLETED_BIT = 8
LVDS_BUFFER_FULL_BIT = 9

#: CONFIG_FPGA_GEN payload for the IWR6843 as TI's DCA1000 CLI sends it: log mode raw (1), 2 LVDS lanes (2),
#: transfer mode LVDS capture (1), capture to Ethernet (2), 16-bit data (3), 30 s LVDS timeout (0x1E).
FPGA_GEN_IWR6843 = bytes([0x01, 0x02, 0x01, 0x02, 0x03, 0x1E])


def fpga_gen_payload(lvds_lanes: int = 2, timeout_s: int = 30) -> bytes:
    """CONFIG_FPGA_GEN payload for a device with ``lvds_lanes`` LVDS lanes (LVDS mode 1 = 4 lanes, 2 = 2 lanes),
    raw mode, LVDS capture over Ethernet, 16-bit data, ``timeout_s`` LVDS timeout."""
    if lvds_lanes not in (2, 4):
        raise ValueError(f"the DCA1000 takes 2 or 4 LVDS lanes, not {lvds_lanes}")
    return bytes([0x01, 1 if lvds_lanes == 4 else 2, 0x01, 0x02, 0x03, int(timeout_s) & 0xFF])


#: Largest UDP payload the DCA1000 packs into one packet (CONFIG_PACKET_DATA packet size, bytes).
MAX_PACKET_SIZE = 1472
#: Raw-data bytes per data packet at the maximum packet size.
MAX_PAYLOAD_BYTES = 1456
#: Data-packet header: u32 sequence + u48 byte count.
DATA_HEADER_BYTES = 10
#: Inter-packet delay TI's tools use by default [us].
DEFAULT_PACKET_DELAY_US = 25.0
#: Receive buffer requested on the data socket [bytes] (a 1 Gb/s link fills 16 MiB in 134 ms).
DEFAULT_RCVBUF_BYTES = 16 * 1024 * 1024
#: Seconds to wait for a command reply.
DEFAULT_COMMAND_TIMEOUT_S = 1.0
#: Packets a late (reordered) packet may trail the newest one and still be put in place.
DEFAULT_REORDER_PACKETS = 8
#: Largest jump of the byte count accepted as lost data rather than a corrupt header [bytes] (1 s at 1 Gb/s).
DEFAULT_MAX_GAP_BYTES = 125_000_000
#: Sequence numbers remembered for duplicate detection.
_RECENT_SEQUENCES = 4096


# ---------------------------------------------------------------------------------------------------------
# Wire formats
# ---------------------------------------------------------------------------------------------------------


def encode_command(code: int, payload: bytes = b"") -> bytes:
    """One command datagram: header, code, payload size, payload, footer."""
    return struct.pack("<HHH", HEADER, code, len(payload)) + bytes(payload) + struct.pack("<H", FOOTER)


def decode_command(data: bytes) -> tuple[int, bytes]:
    """Inverse of :func:`encode_command` (used by the emulator): ``(code, payload)``; ValueError if malformed."""
    if len(data) < 8:
        raise ValueError(f"command of {len(data)} bytes is shorter than 8")
    head, code, size = struct.unpack_from("<HHH", data)
    if head != HEADER or len(data) != 8 + size or struct.unpack_from("<H", data, 6 + size)[0] != FOOTER:
        raise ValueError(f"malformed command {data.hex()}")
    return code, bytes(data[6 : 6 + size])


def encode_reply(code: int, status: int) -> bytes:
    """One 8-byte reply or async-status datagram."""
    return struct.pack("<HHHH", HEADER, code, status & 0xFFFF, FOOTER)


@dataclass(frozen=True)
class Reply:
    """A decoded reply: ``code`` (command it answers, or 0x0A for async status) and ``status``."""

    code: int
    status: int

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.code, f"0x{self.code:02X}")

    @property
    def ok(self) -> bool:
        return self.status == 0


def decode_reply(data: bytes) -> Reply:
    """Decode an 8-byte reply; raises :class:`SourceError` on anything else."""
    if len(data) != 8:
        raise SourceError(f"DCA1000 reply of {len(data)} bytes (expected 8): {bytes(data).hex()}")
    head, code, status, foot = struct.unpack("<HHHH", data)
    if head != HEADER or foot != FOOTER:
        raise SourceError(f"DCA1000 reply with bad header/footer: {bytes(data).hex()}")
    return Reply(code, status)


def async_status_names(status: int) -> list[str]:
    """Names of the bits set in an async status value (unknown bits as ``BIT<n>``)."""
    return [ASYNC_STATUS_BITS.get(b, f"BIT{b}") for b in range(16) if status >> b & 1]


@dataclass(frozen=True)
class FpgaVersion:
    """FPGA version from the READ_FPGA_VERSION status: major = s & 0x7F, minor = (s >> 7) & 0x7F,
    bit 14 set for a playback build."""

    major: int
    minor: int
    playback: bool

    def __str__(self) -> str:
        return f"{self.major}.{self.minor} ({'playback' if self.playback else 'record'})"


def decode_fpga_version(status: int) -> FpgaVersion:
    return FpgaVersion(status & 0x7F, (status >> 7) & 0x7F, bool(status >> 14 & 1))


def encode_fpga_version(major: int, minor: int, playback: bool = False) -> int:
    return (major & 0x7F) | (minor & 0x7F) << 7 | int(playback) << 14


def packet_data_payload(packet_size: int = MAX_PACKET_SIZE, delay_us: float = DEFAULT_PACKET_DELAY_US) -> bytes:
    """CONFIG_PACKET_DATA payload: ``u16 packetSize | u16 delay (us * 1000 / 8) | u16 0``."""
    if not 0 < packet_size <= MAX_PACKET_SIZE:
        raise ValueError(f"packet size {packet_size} outside 1..{MAX_PACKET_SIZE}")
    return struct.pack("<HHH", packet_size, int(round(delay_us * 1000 / 8)), 0)


def encode_data_packet(sequence: int, byte_count: int, payload: bytes) -> bytes:
    """One data packet (used by the emulator and tests): u32 sequence, u48 byte count, payload."""
    if not 0 <= byte_count < 1 << 48:
        raise ValueError(f"byte count {byte_count} does not fit 48 bits")
    return struct.pack("<I", sequence) + byte_count.to_bytes(6, "little") + bytes(payload)


def decode_data_packet(data: bytes) -> tuple[int, int, bytes]:
    """``(sequence, byte_count, payload)`` of one data packet; the byte count is the full 48 bits."""
    if len(data) < DATA_HEADER_BYTES:
        raise ValueError(f"data packet of {len(data)} bytes is shorter than its {DATA_HEADER_BYTES}-byte header")
    seq = struct.unpack_from("<I", data)[0]
    count = int.from_bytes(data[4:10], "little")
    return seq, count, bytes(data[DATA_HEADER_BYTES:])


# ---------------------------------------------------------------------------------------------------------
# Reassembly
# ---------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class AssembledFrame:
    """One frame cut from the byte stream.

    ``data`` is exactly ``frame_bytes`` long, zero-filled where bytes were lost; ``lost_bytes`` counts them.
    ``host_time_s`` is the host clock (``time.time()``) when the frame's last byte was received.
    """

    index: int
    data: bytes
    lost_bytes: int
    host_time_s: float


@dataclass
class StreamStats:
    """Counters of one reassembled stream."""

    packets: int = 0
    bytes_received: int = 0
    lost_packets: int = 0
    reordered_packets: int = 0
    late_packets: int = 0
    duplicate_packets: int = 0
    lost_bytes: int = 0
    frames: int = 0
    frames_with_loss: int = 0
    implausible_packets: int = 0
    max_sequence: int = 0
    distinct_packets: int = 0
    recent: set[int] = field(default_factory=set, repr=False)


class StreamAssembler:
    """Reassemble DCA1000 data packets into frames by their 48-bit byte counts.

    Args:
        frame_bytes: bytes per frame (``RadarConfig.bytes_per_frame``).
        start_byte: stream offset of frame 0's first byte (0 for a recording started with RECORD_START).
        reorder_packets: a frame is finished once the newest packet lies this many packet sizes past its
            end; a packet arriving later than that for a finished frame is counted as late (its bytes stay
            zero-filled and flagged).
        max_gap_bytes: a packet whose byte count jumps further than this past the newest byte received is
            taken for a corrupt header (counted in ``stats.implausible_packets``, not used) instead of
            zero-filling gigabytes.

    :meth:`feed` returns the frames finished by that packet, in order; :meth:`flush` finishes everything
    still open (frames without any received byte are reported whole-lost). The first frame index is
    ``start_byte // frame_bytes`` counting from 0 at ``start_byte``.
    """

    def __init__(
        self,
        frame_bytes: int,
        start_byte: int = 0,
        reorder_packets: int = DEFAULT_REORDER_PACKETS,
        max_gap_bytes: int = DEFAULT_MAX_GAP_BYTES,
    ) -> None:
        if frame_bytes <= 0:
            raise ValueError(f"frame_bytes must be positive, got {frame_bytes}")
        self.frame_bytes = int(frame_bytes)
        self.start_byte = int(start_byte)
        self.reorder_packets = int(reorder_packets)
        self.max_gap_bytes = int(max_gap_bytes)
        self.stats = StreamStats()
        self._next = 0  # next frame index to finish
        self._open: dict[int, tuple[bytearray, bytearray]] = {}  # index -> (data, received mask)
        self._times: dict[int, float] = {}  # index -> host time of its latest byte
        self._high = self.start_byte  # highest stream byte seen (exclusive)
        self._payload_max = MAX_PAYLOAD_BYTES

    @property
    def next_frame(self) -> int:
        """Index of the next frame to be finished."""
        return self._next

    @property
    def stream_end(self) -> int:
        """Highest stream offset received (exclusive), relative to ``start_byte``."""
        return self._high - self.start_byte

    def _buffers(self, k: int) -> tuple[bytearray, bytearray]:
        buf = self._open.get(k)
        if buf is None:
            buf = (bytearray(self.frame_bytes), bytearray(self.frame_bytes))
            self._open[k] = buf
        return buf

    def feed(self, sequence: int, byte_count: int, payload: bytes, now_s: float | None = None) -> list[AssembledFrame]:
        """Add one packet; returns the frames this packet finished (possibly none)."""
        st = self.stats
        now = time.time() if now_s is None else now_s
        st.packets += 1
        if byte_count - self._high > self.max_gap_bytes:
            st.implausible_packets += 1
            return []
        if sequence in st.recent:
            st.duplicate_packets += 1
            return []
        if sequence < st.max_sequence:
            st.reordered_packets += 1
        st.recent.add(sequence)
        st.distinct_packets += 1
        st.max_sequence = max(st.max_sequence, sequence)
        st.lost_packets = st.max_sequence - st.distinct_packets
        if len(st.recent) > _RECENT_SEQUENCES:
            floor = st.max_sequence - _RECENT_SEQUENCES // 2
            st.recent = {s for s in st.recent if s >= floor}
        st.bytes_received += len(payload)
        self._payload_max = max(self._payload_max, len(payload))
        lo = byte_count - self.start_byte
        hi = lo + len(payload)
        if hi <= self._next * self.frame_bytes:
            if hi > 0:
                st.late_packets += 1
            return self._finish_ready(now)
        lo_c = max(lo, self._next * self.frame_bytes)
        k = lo_c // self.frame_bytes
        pos = lo_c
        if lo_c > lo:
            st.late_packets += 1  # its start belongs to frames already finished
        while pos < hi:
            data, mask = self._buffers(k)
            a = pos - k * self.frame_bytes
            b = min(hi, (k + 1) * self.frame_bytes) - k * self.frame_bytes
            data[a:b] = payload[pos - lo : pos - lo + (b - a)]
            mask[a:b] = b"\x01" * (b - a)
            self._times[k] = now
            pos = (k + 1) * self.frame_bytes
            k += 1
        self._high = max(self._high, self.start_byte + hi)
        return self._finish_ready(now)

    def _finish_ready(self, now: float) -> list[AssembledFrame]:
        out = []
        margin = self.reorder_packets * self._payload_max
        while (self._next + 1) * self.frame_bytes + margin <= self.stream_end:
            out.append(self._finish(self._next, now))
        return out

    def _finish(self, k: int, now: float) -> AssembledFrame:
        data, mask = self._open.pop(k, (bytearray(self.frame_bytes), bytearray(self.frame_bytes)))
        now = self._times.pop(k, now)
        lost = self.frame_bytes - mask.count(1)
        st = self.stats
        st.frames += 1
        if lost:
            st.frames_with_loss += 1
            st.lost_bytes += lost
        self._next = k + 1
        return AssembledFrame(k, bytes(data), lost, now)

    def flush(self, now_s: float | None = None, through_frame: int | None = None) -> list[AssembledFrame]:
        """Finish the open frames up to and including ``through_frame`` (default: every frame that ends at or
        before the highest byte received; the bytes of an incomplete last frame stay in :meth:`partial_tail`,
        since a stream that stops mid-frame never sent the rest)."""
        now = time.time() if now_s is None else now_s
        last = self.stream_end // self.frame_bytes - 1 if through_frame is None else through_frame
        return [self._finish(self._next, now) for _ in range(self._next, last + 1)]

    def partial_tail(self) -> tuple[bytes, int]:
        """Bytes received past the last finished frame (an incomplete frame at the end of the stream) and
        how many of them are zero-filled holes; ``(b"", 0)`` when none."""
        end = self.stream_end - self._next * self.frame_bytes
        if end <= 0:
            return b"", 0
        data, mask = self._open.get(self._next, (bytearray(self.frame_bytes), bytearray(self.frame_bytes)))
        return bytes(data[:end]), end - mask[:end].count(1)


# ---------------------------------------------------------------------------------------------------------
# The board
# ---------------------------------------------------------------------------------------------------------


def request_rcvbuf(sock: socket.socket, requested_bytes: int) -> int:
    """Ask for a receive buffer of ``requested_bytes`` and return what the kernel granted [bytes].

    Linux doubles the value it stores (bookkeeping overhead) and reports the doubled number; the granted
    usable size is reported halved there so that it compares with the request.
    """
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(requested_bytes))
    got = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
    return got // 2 if sys.platform.startswith("linux") else got


def rcvbuf_hint(requested_bytes: int) -> str:
    """The command that lifts the kernel's cap on receive buffers (Linux)."""
    return f"sudo sysctl -w net.core.rmem_max={int(requested_bytes)}"


class RcvbufWarning(UserWarning):
    """The kernel granted a smaller UDP receive buffer than requested (risk of packet loss)."""


@dataclass(frozen=True)
class DcaAddress:
    """Where the board and the host are: IPs and UDP ports (TI defaults live in the CLI options)."""

    dca_ip: str
    host_ip: str
    config_port: int
    data_port: int


class DCA1000:
    """Control and data sockets of one DCA1000EVM.

    Args:
        address: board/host IPs and ports.
        command_timeout_s: seconds to wait for each reply.
        rcvbuf_bytes: receive buffer requested on the data socket; :attr:`rcvbuf_granted` holds what the
            kernel gave and a :class:`RcvbufWarning` with the sysctl fix is issued when it was capped.

    :meth:`open` binds both sockets; a host address not assigned to a local interface is reported as such.
    Async status messages (code 0x0A) arriving while waiting for a reply are kept in :attr:`async_events`.
    """

    def __init__(
        self,
        address: DcaAddress,
        command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
        rcvbuf_bytes: int = DEFAULT_RCVBUF_BYTES,
    ) -> None:
        self.address = address
        self.command_timeout_s = float(command_timeout_s)
        self.rcvbuf_requested = int(rcvbuf_bytes)
        self.rcvbuf_granted = 0
        self.async_events: list[int] = []
        self._cmd: socket.socket | None = None
        self._data: socket.socket | None = None

    # ---- sockets -------------------------------------------------------------------------------------
    def open(self) -> DCA1000:
        a = self.address
        cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for s, port in ((cmd, a.config_port), (data, a.data_port)):
                try:
                    s.bind((a.host_ip, port))
                except OSError as exc:
                    if exc.errno == errno.EADDRNOTAVAIL:
                        raise SourceError(
                            f"host address {a.host_ip} is not assigned to any local interface: give the "
                            f"Ethernet port wired to the DCA1000 this static address (e.g. `sudo ip addr add "
                            f"{a.host_ip}/24 dev eth0`) or pass --host-ip"
                        ) from None
                    if exc.errno == errno.EADDRINUSE:
                        raise SourceError(
                            f"UDP {a.host_ip}:{port} is in use (another capture running? mmWave Studio or the "
                            f"DCA1000 CLI still open?)"
                        ) from None
                    raise SourceError(f"cannot bind UDP {a.host_ip}:{port}: {exc.strerror or exc}") from None
            self.rcvbuf_granted = request_rcvbuf(data, self.rcvbuf_requested)
            if self.rcvbuf_granted < self.rcvbuf_requested:
                warnings.warn(
                    f"UDP receive buffer capped at {self.rcvbuf_granted} bytes (asked {self.rcvbuf_requested}): "
                    f"packets may be lost at high data rates; run `{rcvbuf_hint(self.rcvbuf_requested)}`",
                    RcvbufWarning,
                    stacklevel=2,
                )
        except BaseException:
            cmd.close()
            data.close()
            raise
        self._cmd, self._data = cmd, data
        return self

    def close(self) -> None:
        for s in (self._cmd, self._data):
            if s is not None:
                s.close()
        self._cmd = self._data = None

    def __enter__(self) -> DCA1000:
        return self.open() if self._cmd is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- commands ------------------------------------------------------------------------------------
    def command(self, code: int, payload: bytes = b"", check: bool = True) -> Reply:
        """Send one command and wait for its reply; a non-zero status raises :class:`SourceError` when
        ``check``. No reply within the timeout raises :class:`SourceError`."""
        if self._cmd is None:
            raise SourceError("DCA1000 sockets are not open")
        a = self.address
        name = COMMAND_NAMES.get(code, f"0x{code:02X}")
        pkt = encode_command(code, payload)
        try:
            self._cmd.sendto(pkt, (a.dca_ip, a.config_port))
        except ConnectionRefusedError:  # an ICMP error left by an earlier datagram: send again
            self._cmd.sendto(pkt, (a.dca_ip, a.config_port))
        deadline = time.monotonic() + self.command_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._cmd], [], [], left)[0]:
                raise SourceError(
                    f"DCA1000 at {a.dca_ip}:{a.config_port} did not answer {name} within {self.command_timeout_s:g} s "
                    f"(powered? Ethernet cable? SW2 set to 'SW_CONFIG'/default IP? host {a.host_ip} correct?)"
                )
            try:
                pkt, _ = self._cmd.recvfrom(2048)
            except ConnectionRefusedError:
                continue
            reply = decode_reply(pkt)
            if reply.code == ASYNC_STATUS:
                self.async_events.append(reply.status)
                continue
            if reply.code != code:
                continue  # a stale reply to an earlier command
            if check and not reply.ok:
                raise SourceError(f"DCA1000 refused {name}: status 0x{reply.status:04X}")
            return reply

    def system_connect(self) -> None:
        self.command(SYSTEM_CONNECT)

    def reset_fpga(self) -> None:
        self.command(RESET_FPGA)

    def read_fpga_version(self) -> FpgaVersion:
        return decode_fpga_version(self.command(READ_FPGA_VERSION, check=False).status)

    def config_fpga(self, payload: bytes = FPGA_GEN_IWR6843) -> None:
        self.command(CONFIG_FPGA_GEN, payload)

    def config_packet(self, packet_size: int = MAX_PACKET_SIZE, delay_us: float = DEFAULT_PACKET_DELAY_US) -> None:
        self.command(CONFIG_PACKET_DATA, packet_data_payload(packet_size, delay_us))

    def record_start(self) -> None:
        self.command(RECORD_START)

    def record_stop(self) -> None:
        self.command(RECORD_STOP)

    def poll_async(self) -> list[int]:
        """Read async status messages waiting on the config socket (non-blocking); returns the new ones."""
        new: list[int] = []
        while self._cmd is not None and select.select([self._cmd], [], [], 0)[0]:
            try:
                pkt, _ = self._cmd.recvfrom(2048)
            except ConnectionRefusedError:
                continue
            try:
                reply = decode_reply(pkt)
            except SourceError:
                continue
            if reply.code == ASYNC_STATUS:
                new.append(reply.status)
        self.async_events.extend(new)
        return new

    # ---- data ----------------------------------------------------------------------------------------
    def recv_packet(self, timeout_s: float) -> tuple[int, int, bytes] | None:
        """One data packet ``(sequence, byte_count, payload)``, or None when none came within ``timeout_s``."""
        if self._data is None:
            raise SourceError("DCA1000 sockets are not open")
        if not select.select([self._data], [], [], max(timeout_s, 0.0))[0]:
            return None
        pkt, _ = self._data.recvfrom(65536)
        try:
            return decode_data_packet(pkt)
        except ValueError:
            return None

    def drain(self, quiet_s: float, max_s: float) -> int:
        """Discard data packets until none arrived for ``quiet_s`` or ``max_s`` passed; returns how many were
        discarded."""
        n = 0
        deadline = time.monotonic() + max_s
        while time.monotonic() < deadline and self.recv_packet(quiet_s) is not None:
            n += 1
        return n

    def packets(self, idle_timeout_s: float) -> Iterator[tuple[int, int, bytes]]:
        """Data packets until none arrives for ``idle_timeout_s``."""
        while True:
            p = self.recv_packet(idle_timeout_s)
            if p is None:
                return
            yield p
