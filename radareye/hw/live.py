"""Live frame sources: ``iwr6843`` (CLI port + DCA1000 raw ADC) and ``iwr6843-tlv`` (the demo's data port).

:class:`Iwr6843Session` does the bring-up in the order TI requires and the tear-down on every exit path:

1. bind the host's UDP sockets (``host_ip:config_port``, ``host_ip:data_port``; receive buffer requested and
   checked) and open the CLI port, provoke the prompt;
2. detect a radar left streaming by an earlier run: data packets already arriving before anything was
   started, or ``sensorStop`` answering ``Done`` instead of ``Ignored: Sensor is already stopped``; it is
   stopped (``sensorStop``, then RECORD_STOP) and reported in :attr:`Iwr6843Session.notes`;
3. send the .cfg line by line (``sensorStart`` held back); a rejected line stops with the file's line number;
4. DCA1000: SYSTEM_CONNECT, READ_FPGA_VERSION, CONFIG_FPGA_GEN, CONFIG_PACKET_DATA, RECORD_START;
5. ``sensorStart``; frames are then cut from the byte stream by byte count (:class:`StreamAssembler`).

:meth:`Iwr6843Session.stop` sends ``sensorStop`` then RECORD_STOP (each attempted even when the other fails)
and closes port and sockets; it runs on normal end, errors and Ctrl-C, and may be called twice.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from radareye.config import RadarConfig, parse_cfg
from radareye.constants import (
    DCA_DEFAULT_CONFIG_PORT,
    DCA_DEFAULT_DATA_PORT,
    DCA_DEFAULT_HOST_IP,
    DCA_DEFAULT_IP,
)
from radareye.errors import SourceError
from radareye.estimate import LevelEstimate
from radareye.frame import RadarFrame
from radareye.hw import dca1000 as dca
from radareye.hw.cli_port import DEFAULT_COMMAND_TIMEOUT_S, CliPort, CliPortLost

#: Seconds without data after which a live stream is considered ended (or never started).
DEFAULT_DATA_TIMEOUT_S = 2.0
#: Seconds of silence on the data socket that show no earlier stream is still running.
STALE_QUIET_S = 0.15
#: Longest time spent discarding an old stream's packets after stopping it [s].
STALE_DRAIN_MAX_S = 2.0
#: sensorStart may take longer than other commands (calibration) [s].
SENSOR_START_TIMEOUT_S = 5.0


class NoLvdsDataError(SourceError):
    """The DCA1000 reported that no LVDS data reaches it."""


@dataclass(frozen=True)
class LiveOptions:
    """Where the radar and the DCA1000 are and how long to wait (every field from the command line)."""

    cli_port: str
    address: dca.DcaAddress
    cli_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S
    dca_timeout_s: float = dca.DEFAULT_COMMAND_TIMEOUT_S
    data_timeout_s: float = DEFAULT_DATA_TIMEOUT_S
    rcvbuf_bytes: int = dca.DEFAULT_RCVBUF_BYTES
    packet_delay_us: float = dca.DEFAULT_PACKET_DELAY_US
    reorder_packets: int = dca.DEFAULT_REORDER_PACKETS


def _add(group: argparse._ArgumentGroup, parser: argparse.ArgumentParser, *names: str, **kw: object) -> None:
    """Add an option unless another source already defined it on the same parser (e.g. ``--cfg``)."""
    taken = getattr(parser, "_option_string_actions", {})
    names = tuple(n for n in names if n not in taken)
    if names and names[0].startswith("--"):
        group.add_argument(*names, **kw)  # type: ignore[arg-type]


def add_live_arguments(parser: argparse.ArgumentParser, title: str = "live radar (iwr6843)") -> None:
    """The options shared by the live sources, ``record`` and ``doctor`` (TI defaults)."""
    g = parser.add_argument_group(title)
    _add(g, parser, "--cfg", help="mmWave SDK .cfg to send to the radar")
    _add(g, parser, "--device", help="device name (default: inferred from the cfg)")
    _add(g, parser, "--cli-port", help="the radar's CLI serial port, or 'auto' (XDS110 Application/User UART)")
    _add(g, parser, "--dca-ip", "--dca-host", dest="dca_ip", default=DCA_DEFAULT_IP, help="DCA1000 IP (%(default)s)")
    _add(g, parser, "--host-ip", default=DCA_DEFAULT_HOST_IP, help="this host's IP on the DCA link (%(default)s)")
    _add(g, parser, "--config-port", type=int, default=DCA_DEFAULT_CONFIG_PORT, help="UDP command port (%(default)s)")
    _add(g, parser, "--data-port", type=int, default=DCA_DEFAULT_DATA_PORT, help="UDP data port (%(default)s)")
    _add(g, parser, "--cli-timeout", type=float, default=DEFAULT_COMMAND_TIMEOUT_S, help="seconds per CLI command")
    _add(g, parser, "--data-timeout", type=float, default=DEFAULT_DATA_TIMEOUT_S, help="seconds without data = end")
    _add(g, parser, "--rcvbuf", type=int, default=dca.DEFAULT_RCVBUF_BYTES, help="UDP receive buffer to request")


def live_options_from_args(args: argparse.Namespace) -> LiveOptions:
    from radareye.hw.ports import resolve_cli_port

    port = getattr(args, "cli_port", None)
    if not port:
        raise SourceError("the live radar needs --cli-port PORT (or --cli-port auto)")
    return LiveOptions(
        cli_port=resolve_cli_port(port),
        address=dca.DcaAddress(args.dca_ip, args.host_ip, args.config_port, args.data_port),
        cli_timeout_s=getattr(args, "cli_timeout", DEFAULT_COMMAND_TIMEOUT_S),
        data_timeout_s=getattr(args, "data_timeout", DEFAULT_DATA_TIMEOUT_S),
        rcvbuf_bytes=getattr(args, "rcvbuf", dca.DEFAULT_RCVBUF_BYTES),
    )


def config_from_args(args: argparse.Namespace) -> RadarConfig:
    if not getattr(args, "cfg", None):
        raise SourceError("the live radar needs --cfg FILE.cfg (the configuration to send)")
    return parse_cfg(args.cfg, device=getattr(args, "device", None))


class Iwr6843Session:
    """One bring-up / stream / tear-down of an IWR6843 + DCA1000 (see the module docstring for the order).

    Args:
        config: the configuration to send (its line numbers are reported on rejection).
        options: ports, addresses, timeouts.
        log: called with one human-readable line per step/notice (default: nothing).
        cli_factory: serial factory passed to :class:`CliPort` (tests).

    After :meth:`start`, :meth:`frames` yields :class:`radareye.hw.dca1000.AssembledFrame` (raw bytes,
    zero-filled, ``lost_bytes``); :attr:`assembler` holds the stream statistics.
    """

    def __init__(
        self,
        config: RadarConfig,
        options: LiveOptions,
        log: Callable[[str], None] | None = None,
        cli_factory: object = None,
    ) -> None:
        config.require_supported("the live radar source")
        if config.chirps_per_frame == 0 or config.bytes_per_frame == 0:
            raise SourceError(f"{config.source}: no frameCfg, frame size unknown")
        self.config = config
        self.options = options
        self.log = log or (lambda msg: None)
        self.cli = CliPort(options.cli_port, timeout_s=options.cli_timeout_s, serial_factory=cli_factory)
        self.dca = dca.DCA1000(options.address, options.dca_timeout_s, options.rcvbuf_bytes)
        self.assembler = dca.StreamAssembler(config.bytes_per_frame, reorder_packets=options.reorder_packets)
        self.notes: list[str] = []
        self.fpga_version: dca.FpgaVersion | None = None
        self.left_streaming = False
        self.start_time_s = math.nan
        self._cli_open = self._dca_open = self._dca_connected = self._started = False
        self._stopped = False

    def _note(self, msg: str) -> None:
        self.notes.append(msg)
        self.log(msg)

    # ---- bring-up ------------------------------------------------------------------------------------
    def start(self) -> Iwr6843Session:
        try:
            self._start()
        except BaseException:
            self.stop()
            raise
        return self

    def _start(self) -> None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", dca.RcvbufWarning)
            self.dca.open()
        self._dca_open = True
        for w in caught:
            self._note(f"warning: {w.message}")
        self.cli.open()
        self._cli_open = True
        self.cli.sync()
        stale = self.dca.drain(STALE_QUIET_S, STALE_QUIET_S)  # anything arriving now is an old stream
        reply = self.cli.sensor_stop()
        if stale or (reply.ok and not reply.ignored):
            self.left_streaming = True
            why = f"{stale} data packets arrived before sensorStart" if stale else "sensorStop found it running"
            self._note(f"radar was left streaming by an earlier run ({why}): stopped it")
        if stale:
            self.dca.command(dca.SYSTEM_CONNECT, check=False)
            self.dca.command(dca.RECORD_STOP, check=False)
            self.dca.drain(STALE_QUIET_S, STALE_DRAIN_MAX_S)
            if self.dca.drain(STALE_QUIET_S, STALE_QUIET_S):
                raise SourceError(
                    "data keeps arriving from an earlier run after sensorStop and RECORD_STOP: power-cycle the "
                    "DCA1000 and press the radar's reset button"
                )
        n = len(self.cli.configure(self.config))
        self.log(f"sent {n} configuration lines from {self.config.source}")
        self.dca.system_connect()
        self._dca_connected = True
        self.fpga_version = self.dca.read_fpga_version()
        self.log(f"DCA1000 FPGA version {self.fpga_version}")
        self.dca.config_fpga(dca.fpga_gen_payload(self.config.device.lvds_lanes))
        self.dca.config_packet(dca.MAX_PACKET_SIZE, self.options.packet_delay_us)
        self.dca.record_start()
        self.start_time_s = time.time()
        self.cli.sensor_start(timeout_s=max(self.options.cli_timeout_s, SENSOR_START_TIMEOUT_S))
        self._started = True
        self.log("sensor started")

    # ---- streaming -----------------------------------------------------------------------------------
    def _check_async(self) -> None:
        for status in self.dca.poll_async():
            names = dca.async_status_names(status)
            if status >> dca.NO_LVDS_DATA_BIT & 1:
                raise NoLvdsDataError(
                    "DCA1000 reports NO_LVDS_DATA: no raw data reaches it (cfg needs `lvdsStreamCfg -1 0 1 0`; "
                    "check the 60-pin LVDS ribbon, the SOP switches of the radar board and the DCA1000 switches)"
                )
            if status >> dca.LVDS_BUFFER_FULL_BIT & 1:
                self._note("warning: DCA1000 reports LVDS_BUFFER_FULL: data lost inside the board")
            else:
                self._note(f"DCA1000 async status 0x{status:04X}: {', '.join(names)}")

    def frames(self) -> Iterator[dca.AssembledFrame]:
        """Frames as they complete, until the stream stays idle for ``data_timeout_s`` (then the open ones
        are flushed). Raises :class:`SourceError` when no data came at all and :class:`NoLvdsDataError` when
        the board says so."""
        if not self._started:
            raise SourceError("session not started")
        asm = self.assembler
        last_async = 0.0
        idle_since = time.monotonic()
        while True:
            pkt = self.dca.recv_packet(min(self.options.data_timeout_s, 0.05))
            now = time.monotonic()
            if pkt is None:
                self._check_async()
                if now - idle_since >= self.options.data_timeout_s:
                    break
                continue
            idle_since = now
            if now - last_async > 0.2:
                self._check_async()
                last_async = now
            yield from asm.feed(*pkt)
        self._check_async()
        if asm.stats.packets == 0:
            raise SourceError(
                f"no data from the DCA1000 within {self.options.data_timeout_s:g} s of sensorStart "
                f"(lvdsStreamCfg in the cfg? LVDS cable? host {self.options.address.host_ip}:"
                f"{self.options.address.data_port} reachable? firewall?)"
            )
        yield from asm.flush()

    # ---- tear-down -----------------------------------------------------------------------------------
    def stop(self) -> None:
        """``sensorStop`` then RECORD_STOP, each attempted even when the other fails; closes everything."""
        if self._stopped:
            return
        self._stopped = True
        errors = []
        if self._cli_open:
            try:
                self.cli.sensor_stop()
            except (SourceError, OSError) as exc:
                errors.append(f"sensorStop failed: {exc}")
            self.cli.close()
        if self._dca_open:
            if self._dca_connected:
                try:
                    self.dca.record_stop()
                except (SourceError, OSError) as exc:
                    errors.append(f"RECORD_STOP failed: {exc}")
                self.dca.poll_async()
            self.dca.close()
        for e in errors:
            self._note(f"warning: {e}")

    def __enter__(self) -> Iwr6843Session:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


class IWR6843Source:
    """Live raw-ADC frames from an IWR6843 through a DCA1000, as :class:`RadarFrame`.

    ``adc`` is decoded with :func:`radareye.io.replay.decode_frame` in the cfg's I/Q order (the demo streams
    Q first with ``adcbufCfg -1 0 1 1 1``), ``time_s`` is the host clock since RECORD_START at the frame's
    completion, ``lost_bytes`` counts zero-filled bytes. Opening (bring-up) happens at the first iteration
    or :meth:`open`; :meth:`close` stops the radar and the recording.
    """

    def __init__(
        self,
        config: RadarConfig,
        options: LiveOptions,
        max_frames: int | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.config = config
        self.options = options
        self.max_frames = max_frames
        self.session = Iwr6843Session(config, options, log=log)

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        add_live_arguments(parser)

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> IWR6843Source:
        import sys

        frames = getattr(args, "frames", None) or getattr(args, "max_frames", None)
        return cls(
            config_from_args(args),
            live_options_from_args(args),
            max_frames=frames,
            log=lambda m: print(m, file=sys.stderr),
        )

    def open(self) -> IWR6843Source:
        if not self.session._started:
            self.session.start()
        return self

    def __iter__(self) -> Iterator[RadarFrame]:
        from radareye.io.replay import decode_frame

        self.open()
        cfg = self.config
        layout = "4lane" if cfg.device.lvds_lanes == 4 else "iiqq"
        t0 = self.session.start_time_s
        n = 0
        try:
            for f in self.session.frames():
                words = np.frombuffer(f.data, dtype="<i2")
                adc = decode_frame(words, cfg, cfg.iq_order, layout, cfg.adc.bits)
                yield RadarFrame(index=f.index, time_s=f.host_time_s - t0, adc=adc, lost_bytes=f.lost_bytes)
                n += 1
                if self.max_frames is not None and n >= self.max_frames:
                    break
        finally:
            self.close()

    def close(self) -> None:
        self.session.stop()

    def __enter__(self) -> IWR6843Source:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------------------
# Data-port (TLV) source
# ---------------------------------------------------------------------------------------------------------

#: Baud rate of the demo's data port.
DATA_PORT_BAUD = 921600


@dataclass(frozen=True, eq=False)
class RangeProfileFrame:
    """One data-port frame reduced to what a range-only estimator needs.

    ``range_profile_db`` float64 [bins] (dB, log2-magnitude Q9 converted), ``bin_spacing_m`` [m/bin],
    ``frame_number`` as the firmware counts, ``skipped_bytes`` discarded before it (resync).
    """

    index: int
    time_s: float
    frame_number: int
    range_profile_db: np.ndarray
    bin_spacing_m: float
    skipped_bytes: int = 0
    lost_bytes: int = 0

    @property
    def complete(self) -> bool:
        return self.skipped_bytes == 0


def range_only_level_cm(
    frame: RangeProfileFrame, radar_height_m: float, min_range_m: float, max_range_m: float
) -> tuple[float, float]:
    """Range-only level estimate from the demo's range profile: ``(level_cm, surface range_m)``.

    The strongest range-profile peak between ``min_range_m`` and ``max_range_m`` is taken as the surface
    (parabolic sub-bin refinement on the dB values) and level = radar height - range. Limits: the profile is
    the sum over all antennas without angle selection, so the container's rim, walls and the pour stream
    compete with the surface at their own ranges; the range bin is the demo's (c*fs / (2*slope*nfft), e.g.
    4.4 cm for TI's profile_2d) and log2-magnitude quantization is 1/512 of a doubling; the static-clutter
    and DC-range calibration of the firmware's own cfg apply. Expect bin-level (few cm) accuracy at best.
    """
    from radareye.hw.tlv import profile_peak

    lo = int(math.floor(min_range_m / frame.bin_spacing_m))
    hi = int(math.ceil(max_range_m / frame.bin_spacing_m)) + 1
    b, _ = profile_peak(frame.range_profile_db, lo, hi)
    if not math.isfinite(b):
        return math.nan, math.nan
    r = b * frame.bin_spacing_m
    return (radar_height_m - r) * 100.0, r


class TlvSource:
    """Live processed output of the SDK 3.x demo on its data port: :class:`RangeProfileFrame` per frame.

    ``range_only = True`` tells a consumer (e.g. ``radareye track``) that frames carry a range profile
    instead of raw ADC: estimate with :meth:`level_estimate`.

    For users without a DCA1000: the cfg is sent whole (``sensorStart`` included) over the CLI port, the data
    port (921600 baud) is parsed with :class:`radareye.hw.tlv.TlvParser`. It yields range profiles, not raw
    ADC (no :class:`RadarFrame`): feed them to :func:`range_only_level_cm`. ``close`` sends ``sensorStop``.
    """

    def __init__(
        self,
        config: RadarConfig,
        cli_port: str,
        data_port: str,
        cli_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
        data_timeout_s: float = DEFAULT_DATA_TIMEOUT_S,
        max_frames: int | None = None,
        serial_factory: object = None,
    ) -> None:
        self.config = config
        self.cli = CliPort(cli_port, timeout_s=cli_timeout_s, serial_factory=serial_factory)
        self.data_port_name = data_port
        self.data_timeout_s = data_timeout_s
        self.max_frames = max_frames
        self._factory = serial_factory
        self._data = None
        self._open = False
        from radareye.hw.tlv import range_bin_spacing_m

        p = config.profile
        self.bin_spacing_m = range_bin_spacing_m(p.num_adc_samples, p.sample_rate_hz, p.slope_hz_per_s)

    range_only = True

    def level_estimate(
        self,
        frame: RangeProfileFrame,
        radar_height_m: float,
        min_range_m: float = 0.05,
        max_range_m: float | None = None,
    ) -> LevelEstimate:
        """:func:`range_only_level_cm` as a :class:`LevelEstimate` (confidence 0.5: range-only, see its limits);
        the search runs from ``min_range_m`` to ``max_range_m`` (default: the radar height)."""
        level_cm, r = range_only_level_cm(frame, radar_height_m, min_range_m, max_range_m or radar_height_m)
        if not math.isfinite(level_cm):
            return LevelEstimate.none()
        return LevelEstimate(level_cm, (-1, int(round(r / frame.bin_spacing_m))), 0.5, r)

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        add_live_arguments(parser, "live radar (iwr6843-tlv)")
        g = parser.add_argument_group("iwr6843-tlv data port")
        _add(g, parser, "--data-serial", help="the demo's data serial port, or 'auto' (XDS110 Auxiliary Data Port)")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> TlvSource:
        from radareye.hw.ports import resolve_cli_port, resolve_data_port

        if not getattr(args, "cli_port", None):
            raise SourceError("--source iwr6843-tlv needs --cli-port PORT (or auto)")
        return cls(
            config_from_args(args),
            resolve_cli_port(args.cli_port),
            resolve_data_port(getattr(args, "data_serial", None) or "auto"),
            cli_timeout_s=getattr(args, "cli_timeout", DEFAULT_COMMAND_TIMEOUT_S),
            data_timeout_s=getattr(args, "data_timeout", DEFAULT_DATA_TIMEOUT_S),
            max_frames=getattr(args, "frames", None),
        )

    def open(self) -> TlvSource:
        if self._open:
            return self
        factory = self._factory
        if factory is None:
            import serial

            factory = serial.Serial
        try:
            self._data = factory(self.data_port_name, DATA_PORT_BAUD, timeout=0.05)
        except (OSError, ValueError) as exc:
            raise SourceError(f"cannot open data port {self.data_port_name}: {exc}") from None
        self._open = True
        try:
            self.cli.open()
            self.cli.sync()
            self.cli.sensor_stop()
            self.cli.configure(self.config, skip=("sensorStart",))
            self.cli.sensor_start(timeout_s=max(self.cli.timeout_s, SENSOR_START_TIMEOUT_S))
        except BaseException:
            self.close()
            raise
        return self

    def __iter__(self) -> Iterator[RangeProfileFrame]:
        from radareye.hw.tlv import TlvParser

        self.open()
        parser = TlvParser()
        t0 = time.time()
        idle = time.monotonic()
        n = 0
        try:
            while True:
                try:
                    chunk = self._data.read(4096)  # type: ignore[union-attr]
                except (OSError, ValueError) as exc:
                    raise CliPortLost(f"data port {self.data_port_name} vanished: {exc}") from None
                if not chunk:
                    if time.monotonic() - idle > self.data_timeout_s:
                        return
                    continue
                idle = time.monotonic()
                for f in parser.feed(chunk):
                    db = f.range_profile_db
                    if db is None:
                        continue
                    t = time.time() - t0
                    yield RangeProfileFrame(n, t, f.frame_number, db, self.bin_spacing_m, f.skipped_bytes)
                    n += 1
                    if self.max_frames is not None and n >= self.max_frames:
                        return
        finally:
            self.close()

    def close(self) -> None:
        if self._open:
            try:
                self.cli.sensor_stop()
            except (SourceError, OSError):
                pass
            self.cli.close()
            if self._data is not None:
                self._data.close()
            self._open = False

    def __enter__(self) -> TlvSource:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()
