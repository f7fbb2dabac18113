"""A minimal reader of classic pcap files (Ethernet / IPv4 / UDP), enough to replay DCA1000 traffic.

Only what the DCA1000's traffic needs: little- or big-endian classic pcap (micro- or nanosecond
timestamps), link type 1 (Ethernet, optional 802.1Q tag) or 101 (raw IPv4), IPv4 without fragmentation,
UDP. Frames padded to the Ethernet minimum are cut at the UDP length. Other packets are skipped.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from radareye.errors import CaptureError

_MAGICS = {
    b"\xd4\xc3\xb2\xa1": ("<", 1e-6),
    b"\xa1\xb2\xc3\xd4": (">", 1e-6),
    b"\x4d\x3c\xb2\xa1": ("<", 1e-9),
    b"\xa1\xb2\x3c\x4d": (">", 1e-9),
}
LINKTYPE_ETHERNET = 1
LINKTYPE_RAW = 101


@dataclass(frozen=True)
class UdpDatagram:
    """One UDP datagram: capture time [s], addresses, ports and payload."""

    time_s: float
    src_ip: str
    src_port: int
    dst_ip: str
    dst_port: int
    payload: bytes


def _ip(b: bytes) -> str:
    return ".".join(str(x) for x in b)


def read_udp(path: str | Path) -> Iterator[UdpDatagram]:
    """UDP datagrams of a pcap file in capture order; CaptureError for a file that is not classic pcap."""
    p = Path(path)
    data = p.read_bytes()
    if len(data) < 24 or data[:4] not in _MAGICS:
        raise CaptureError(f"{p}: not a classic pcap file (pcapng is not supported)")
    e, tick = _MAGICS[data[:4]]
    linktype = struct.unpack_from(e + "I", data, 20)[0]
    if linktype not in (LINKTYPE_ETHERNET, LINKTYPE_RAW):
        raise CaptureError(f"{p}: link type {linktype} not supported (Ethernet or raw IPv4 only)")
    pos = 24
    while pos + 16 <= len(data):
        sec, frac, incl, _orig = struct.unpack_from(e + "IIII", data, pos)
        pos += 16
        frame = data[pos : pos + incl]
        pos += incl
        if len(frame) < incl:
            raise CaptureError(f"{p}: last record truncated at byte {pos - incl}")
        off = 0
        if linktype == LINKTYPE_ETHERNET:
            if len(frame) < 14:
                continue
            ethertype = struct.unpack_from(">H", frame, 12)[0]
            off = 14
            if ethertype == 0x8100 and len(frame) >= 18:
                ethertype = struct.unpack_from(">H", frame, 16)[0]
                off = 18
            if ethertype != 0x0800:
                continue
        if len(frame) < off + 20 or frame[off] >> 4 != 4:
            continue
        ihl = (frame[off] & 0x0F) * 4
        if frame[off + 9] != 17:  # not UDP
            continue
        src, dst = _ip(frame[off + 12 : off + 16]), _ip(frame[off + 16 : off + 20])
        u = off + ihl
        if len(frame) < u + 8:
            continue
        sport, dport, ulen = struct.unpack_from(">HHH", frame, u)
        yield UdpDatagram(sec + frac * tick, src, sport, dst, dport, bytes(frame[u + 8 : u + ulen]))
