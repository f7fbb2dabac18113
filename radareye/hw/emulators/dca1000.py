"""A DCA1000EVM emulator on loopback UDP: answers commands and streams a capture file as data packets.

It listens on ``dca_ip:config_port`` (e.g. 127.0.0.2:4096), answers every command with an 8-byte reply
(status 0, READ_FPGA_VERSION with the encoded version), and while it is recording *and* the radar streams
(:meth:`Dca1000Emulator.sensor_started`, called by the CLI emulator on ``sensorStart``) sends the capture's
bytes to ``host_ip:data_port`` as DCA1000 data packets (u32 sequence from 1, u48 byte count, payload), paced
frame by frame. Packets can be dropped or swapped with their successor (by sequence number); ``no_lvds``
sends the async status NO_LVDS_DATA instead of data; RECORD_STOP is followed by the async status
RECORD_COMPLETED (0x0100) as the board does. Only 127.x addresses are accepted.
"""

from __future__ import annotations

import select
import socket
import threading
import time

from radareye.hw import dca1000 as d

#: Seconds between the polls of the command socket.
_POLL_S = 0.005


def _require_loopback(ip: str, what: str) -> None:
    if not ip.startswith("127."):
        raise ValueError(f"the emulator only uses loopback addresses; {what} {ip!r} is not 127.x")


class Dca1000Emulator:
    """Emulated DCA1000.

    Args:
        capture: the raw byte stream to send (e.g. a capture.bin's bytes).
        dca_ip, config_port: where it listens for commands (loopback only).
        host_ip, data_port: where data packets go (loopback only).
        frame_bytes: bytes per frame, for pacing (0: no pacing, send as fast as possible).
        frame_period_s: sleep after each frame's packets.
        payload_bytes: data bytes per packet (1456 as the real board at packet size 1472).
        drop: sequence numbers never sent.
        swap: sequence numbers sent after their successor (reordering).
        no_lvds: on sensorStart send async NO_LVDS_DATA and no data.
        fpga_version: (major, minor) reported by READ_FPGA_VERSION.
        silent: answer nothing (a board that is off or unreachable).
        recording, sensor_running: initial state (a board an earlier run left streaming).
        loop: restart the capture when it ends (byte counts keep growing).
        start_byte_count, start_sequence: counters of the first packet (to exercise 48-bit counts).
    """

    def __init__(
        self,
        capture: bytes,
        dca_ip: str,
        config_port: int,
        host_ip: str,
        data_port: int,
        frame_bytes: int = 0,
        frame_period_s: float = 0.0,
        payload_bytes: int = d.MAX_PAYLOAD_BYTES,
        drop: set[int] | tuple[int, ...] = (),
        swap: set[int] | tuple[int, ...] = (),
        no_lvds: bool = False,
        fpga_version: tuple[int, int] = (2, 8),
        silent: bool = False,
        recording: bool = False,
        sensor_running: bool = False,
        loop: bool = False,
        start_byte_count: int = 0,
        start_sequence: int = 1,
    ) -> None:
        _require_loopback(dca_ip, "dca_ip")
        _require_loopback(host_ip, "host_ip")
        self.capture = bytes(capture)
        self.dca_ip, self.config_port = dca_ip, int(config_port)
        self.host_ip, self.data_port = host_ip, int(data_port)
        self.frame_bytes = int(frame_bytes)
        self.frame_period_s = float(frame_period_s)
        self.payload_bytes = int(payload_bytes)
        self.drop = set(drop)
        self.swap = set(swap)
        self.no_lvds = no_lvds
        self.fpga_version = fpga_version
        self.silent = silent
        self.recording = recording
        self.sensor_running = sensor_running
        self.loop = loop
        self.start_byte_count = int(start_byte_count)
        self.start_sequence = int(start_sequence)
        self.commands: list[int] = []  # codes received, in order
        self.packets_sent = 0
        self._reply_to: tuple[str, int] | None = (host_ip, self.config_port) if recording else None
        self._reset_counters()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._cmd: socket.socket | None = None
        self._data: socket.socket | None = None

    def _reset_counters(self) -> None:
        self._seq = self.start_sequence
        self._count = self.start_byte_count
        self._offset = 0
        self._held: bytes | None = None
        self._no_lvds_sent = False

    # ---- lifecycle -----------------------------------------------------------------------------------
    def start(self) -> Dca1000Emulator:
        self._cmd = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._cmd.bind((self.dca_ip, self.config_port))
        self._data = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._data.bind((self.dca_ip, 0))
        for target, name in ((self._serve, "dca-emulator-cmd"), (self._stream, "dca-emulator-data")):
            t = threading.Thread(target=target, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        for s in (self._cmd, self._data):
            if s is not None:
                s.close()
        self._cmd = self._data = None

    def __enter__(self) -> Dca1000Emulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- radar link ----------------------------------------------------------------------------------
    def sensor_started(self) -> None:
        with self._lock:
            self.sensor_running = True

    def sensor_stopped(self) -> None:
        with self._lock:
            self.sensor_running = False

    @property
    def bytes_streamed(self) -> int:
        """Capture bytes sent so far (dropped packets included)."""
        return self._offset

    # ---- commands ------------------------------------------------------------------------------------
    def _send_async(self, status: int) -> None:
        if self._reply_to is not None and self._cmd is not None:
            self._cmd.sendto(d.encode_reply(d.ASYNC_STATUS, status), self._reply_to)

    def _serve(self) -> None:
        assert self._cmd is not None
        while not self._stop.is_set():
            if not select.select([self._cmd], [], [], _POLL_S * 10)[0]:
                continue
            try:
                pkt, addr = self._cmd.recvfrom(2048)
            except OSError:
                continue
            try:
                code, payload = d.decode_command(pkt)
            except ValueError:
                continue
            self.commands.append(code)
            if self.silent:
                continue
            self._reply_to = (addr[0], addr[1])
            status, was = 0, False
            with self._lock:
                if code == d.READ_FPGA_VERSION:
                    status = d.encode_fpga_version(*self.fpga_version)
                elif code == d.RECORD_START:
                    self.recording = True
                    self._reset_counters()
                elif code == d.RECORD_STOP:
                    was = self.recording
                    self.recording = False
                elif code == d.CONFIG_PACKET_DATA and len(payload) >= 2:
                    size = int.from_bytes(payload[:2], "little")
                    status = 0 if 0 < size <= d.MAX_PACKET_SIZE else 1
            self._cmd.sendto(d.encode_reply(code, status), addr)
            if code == d.RECORD_STOP and was:
                self._send_async(1 << d.RECORD_COMPLETED_BIT)

    # ---- data ----------------------------------------------------------------------------------------
    def _emit(self, seq: int, count: int, payload: bytes) -> None:
        assert self._data is not None
        pkt = d.encode_data_packet(seq, count, payload)
        if seq in self.drop:
            return
        if seq in self.swap and self._held is None:
            self._held = pkt
            return
        self._data.sendto(pkt, (self.host_ip, self.data_port))
        self.packets_sent += 1
        if self._held is not None and self._held is not pkt:
            held, self._held = self._held, None
            self._data.sendto(held, (self.host_ip, self.data_port))
            self.packets_sent += 1

    def _stream(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                active = self.recording and self.sensor_running
                if active and self.no_lvds:
                    if not self._no_lvds_sent:
                        self._send_async(1 << d.NO_LVDS_DATA_BIT)
                        self._no_lvds_sent = True
                    active = False
                if active and self._offset >= len(self.capture):
                    if self.loop and self.capture:
                        self._offset = 0
                    else:
                        active = False
                if active:
                    end = len(self.capture)
                    if self.frame_bytes:
                        end = min(end, (self._offset // self.frame_bytes + 1) * self.frame_bytes)
                    while self._offset < end:
                        chunk = self.capture[self._offset : self._offset + self.payload_bytes]
                        self._emit(self._seq, self._count, chunk)
                        self._seq += 1
                        self._count += len(chunk)
                        self._offset += len(chunk)
                elif self._held is not None and self._data is not None:
                    held, self._held = self._held, None  # a swapped packet at the very end
                    self._data.sendto(held, (self.host_ip, self.data_port))
            time.sleep(self.frame_period_s if active and self.frame_period_s > 0 else _POLL_S)
