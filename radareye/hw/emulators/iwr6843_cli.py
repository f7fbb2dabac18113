"""A firmware-like emulator of the IWR6843 demo CLI on a pseudo-terminal (``os.openpty``, POSIX only).

It behaves as the SDK 3.5 xWR68xx demo does on its CLI UART: echoes every character (a CR becomes LF), ends
its own lines with ``\\n\\r``, prints the prompt ``mmwDemo:/>`` without a newline, answers ``Done``,
``Error: ... / Error -1``, ``'<cmd>' is not recognized as a CLI command``, ``Skipped`` (``%`` lines) and
``Ignored: ...`` + ``Done``; checks argument counts and a few values; refuses the first ``sensorStart``
until every demo command was received; ``version`` reports the platform and SDK.

Failure modes for tests: ``reject`` (command -> device message), ``silent`` (commands that never get an
answer), ``vanish_on`` (the pty disappears when that command arrives), ``streaming`` (a radar left running by
an earlier run). ``on_sensor_start`` / ``on_sensor_stop`` callbacks link it to the DCA1000 emulator.
"""

from __future__ import annotations

import os
import select
import threading
import tty
from collections.abc import Callable

from radareye.hw.cli_port import SDK3_REQUIRED_COMMANDS

PROMPT = "mmwDemo:/>"
EOL = "\n\r"

#: Argument counts of the demo's commands (a tuple lists every accepted count).
COMMAND_ARGS: dict[str, tuple[int, ...]] = {
    "sensorStart": (0, 1),
    "sensorStop": (0,),
    "flushCfg": (0,),
    "dfeDataOutputMode": (1,),
    "channelCfg": (3,),
    "adcCfg": (2,),
    "adcbufCfg": (5,),
    "profileCfg": (14,),
    "chirpCfg": (8,),
    "frameCfg": (7,),
    "advFrameCfg": (5,),
    "subFrameCfg": (10,),
    "lowPower": (2,),
    "guiMonitor": (7,),
    "cfarCfg": (9,),
    "multiObjBeamForming": (3,),
    "calibDcRangeSig": (5,),
    "clutterRemoval": (2,),
    "compRangeBiasAndRxChanPhase": (25,),
    "measureRangeBiasAndRxChanPhase": (3,),
    "aoaFovCfg": (5,),
    "cfarFovCfg": (4,),
    "extendedMaxVelocity": (2,),
    "CQRxSatMonitor": (5,),
    "CQSigImgMonitor": (3,),
    "analogMonitor": (2,),
    "lvdsStreamCfg": (4,),
    "bpmCfg": (4,),
    "calibData": (3,),
    "configDataPort": (2,),
    "queryDemoStatus": (0,),
    "version": (0,),
    "help": (0,),
}

#: Commands that must have been received before the first sensorStart (the firmware's rule).
REQUIRED_FOR_START = SDK3_REQUIRED_COMMANDS

DEFAULT_SDK_VERSION = "03.05.00.04"
DEFAULT_PLATFORM = "xWR68xx"


class Iwr6843CliEmulator:
    """The demo CLI on a pseudo-terminal; :attr:`port` is the path a client opens (e.g. ``/dev/pts/5``).

    Args:
        sdk_version: reported by ``version`` and the banner.
        platform: reported by ``version`` (``xWR68xx``).
        streaming: start in the running state (a radar an earlier run left streaming).
        reject: command name -> message line printed before ``Error -1`` when that command arrives.
        silent: command names that get no answer at all (no prompt).
        vanish_on: the pty is closed (port vanishes) when this command arrives.
        on_sensor_start, on_sensor_stop: called when the sensor starts / stops.
        banner: print the boot banner at start.
        mute: answer nothing at all, not even an empty line (a board held in reset, wrong port).
        double_prompt: print a second prompt after each reply, late (when the next input arrives), as some
            firmware builds do; a host that stops at the first prompt then takes it for the next reply.
        data_stream: bytes written to a second pty, the data port (:attr:`data_port`), while the sensor
            runs (e.g. a recorded TLV stream), ``data_chunk_bytes`` every ``data_chunk_period_s``.

    :attr:`received` lists every line received, in order. Use as a context manager or call :meth:`start` /
    :meth:`stop`.
    """

    def __init__(
        self,
        sdk_version: str = DEFAULT_SDK_VERSION,
        platform: str = DEFAULT_PLATFORM,
        streaming: bool = False,
        reject: dict[str, str] | None = None,
        silent: tuple[str, ...] | set[str] = (),
        vanish_on: str | None = None,
        on_sensor_start: Callable[[], None] | None = None,
        on_sensor_stop: Callable[[], None] | None = None,
        banner: bool = True,
        mute: bool = False,
        data_stream: bytes = b"",
        data_chunk_bytes: int = 768,
        data_chunk_period_s: float = 0.001,
        double_prompt: bool = False,
    ) -> None:
        self.sdk_version = sdk_version
        self.platform = platform
        self.running = streaming
        self.configured_once = streaming
        self.reject = dict(reject or {})
        self.silent = set(silent)
        self.vanish_on = vanish_on
        self.on_sensor_start = on_sensor_start
        self.on_sensor_stop = on_sensor_stop
        self.banner = banner
        self.mute = mute
        self.double_prompt = double_prompt
        self._extra_prompt = False
        self.data_stream = bytes(data_stream)
        self.data_chunk_bytes = int(data_chunk_bytes)
        self.data_chunk_period_s = float(data_chunk_period_s)
        self.data_port = ""
        self._data_fds = (-1, -1)
        self._data_thread: threading.Thread | None = None
        self.received: list[str] = []
        self.seen: set[str] = set()
        self._master = -1
        self._slave = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.port = ""

    # ---- lifecycle -----------------------------------------------------------------------------------
    def start(self) -> Iwr6843CliEmulator:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        self.port = os.ttyname(self._slave)
        if self.banner and not self.mute:
            self._write(
                f"{EOL}******************************************{EOL}"
                f"{self.platform} MMW Demo {self.sdk_version}{EOL}"
                f"******************************************{EOL}{PROMPT}"
            )
        self._thread = threading.Thread(target=self._run, name="iwr6843-cli-emulator", daemon=True)
        self._thread.start()
        if self.data_stream:
            m, sl = os.openpty()
            tty.setraw(sl)
            self._data_fds = (m, sl)
            self.data_port = os.ttyname(sl)
            self._data_thread = threading.Thread(target=self._run_data, name="iwr6843-data-emulator", daemon=True)
            self._data_thread.start()
        return self

    def _run_data(self) -> None:
        pos = 0
        while not self._stop.is_set() and pos < len(self.data_stream):
            if self.running and self._data_fds[0] >= 0:
                chunk = self.data_stream[pos : pos + self.data_chunk_bytes]
                try:
                    os.write(self._data_fds[0], chunk)
                except OSError:
                    return
                pos += len(chunk)
            self._stop.wait(self.data_chunk_period_s)

    def stop(self) -> None:
        self._stop.set()
        for t in (self._thread, self._data_thread):
            if t is not None:
                t.join(timeout=2.0)
        self._close_fds()
        for fd in self._data_fds:
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._data_fds = (-1, -1)

    def vanish(self) -> None:
        """Close the pty now, as an unplugged cable would."""
        self._close_fds()

    def _close_fds(self) -> None:
        for attr in ("_master", "_slave"):
            fd = getattr(self, attr)
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
                setattr(self, attr, -1)

    def __enter__(self) -> Iwr6843CliEmulator:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- I/O -----------------------------------------------------------------------------------------
    def _write(self, text: str) -> None:
        if self._master >= 0:
            try:
                os.write(self._master, text.encode("ascii", "replace"))
            except OSError:
                pass

    def _run(self) -> None:
        line = bytearray()
        while not self._stop.is_set() and self._master >= 0:
            try:
                ready = select.select([self._master], [], [], 0.02)[0]
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                data = os.read(self._master, 1024)
            except OSError:
                continue  # no client has the slave open yet (EIO); keep waiting
            if self.mute:
                continue
            if self._extra_prompt:
                self._extra_prompt = False
                self._write("\n" + PROMPT)
            for b in data:
                ch = b"\n" if b == 0x0D else bytes([b])
                if ch == b"\n":
                    self._write(EOL)
                    text = line.decode("ascii", "replace")
                    line.clear()
                    self._handle(text)
                    if self._master < 0:
                        return
                else:
                    self._write(ch.decode("ascii", "replace"))
                    line += ch

    def _reply(self, *lines: str) -> None:
        self._write("".join(ln + EOL for ln in lines) + PROMPT)
        self._extra_prompt = self.double_prompt  # sent late: just before the next echo

    # ---- commands ------------------------------------------------------------------------------------
    def _handle(self, text: str) -> None:
        stripped = text.strip()
        if not stripped:
            self._write(PROMPT)
            return
        self.received.append(stripped)
        tokens = stripped.split()
        cmd, args = tokens[0], tokens[1:]
        if cmd == self.vanish_on:
            self.vanish()
            return
        if cmd in self.silent:
            return
        if cmd.startswith("%"):
            self._reply("Skipped")
            return
        if cmd not in COMMAND_ARGS:
            self._reply(f"'{cmd}' is not recognized as a CLI command", "type help for more information")
            return
        if cmd in self.reject:
            self._reply(self.reject[cmd], "Error -1")
            return
        if len(args) not in COMMAND_ARGS[cmd]:
            self._reply("Error: Invalid usage of the CLI command", "Error -1")
            return
        bad = self._check_values(cmd, args)
        if bad:
            self._reply(f"Error: {bad}", "Error -1")
            return
        handler = getattr(self, f"_cmd_{cmd}", None)
        if handler is not None:
            handler(args)
            return
        if self.running and cmd not in ("queryDemoStatus", "help"):
            self._reply("Error: Sensor is running, issue sensorStop first", "Error -1")
            return
        self.seen.add(cmd)
        self._reply("Done")

    def _check_values(self, cmd: str, args: list[str]) -> str:
        try:
            nums = [float(a) for a in args]
        except ValueError:
            return f"Invalid argument in {cmd}"
        if cmd == "channelCfg" and not (0 < nums[0] <= 15 and 0 < nums[1] <= 7):
            return "Invalid RX/TX channel mask"
        if cmd == "adcCfg" and not (nums[0] in (0, 1, 2) and nums[1] in (0, 1, 2)):
            return "Invalid ADC configuration"
        if cmd == "profileCfg" and not 60.0 <= nums[1] <= 64.0:
            return "Invalid start frequency for this device"
        if cmd == "frameCfg" and nums[4] <= 0:
            return "Invalid frame periodicity"
        return ""

    def _cmd_sensorStop(self, args: list[str]) -> None:
        if not self.running:
            self._reply("Ignored: Sensor is already stopped", "Done")
            return
        self.running = False
        if self.on_sensor_stop is not None:
            self.on_sensor_stop()
        self._reply("Done")

    def _cmd_sensorStart(self, args: list[str]) -> None:
        if self.running:
            self._reply("Ignored: Sensor is already started", "Done")
            return
        missing = [c for c in REQUIRED_FOR_START if c not in self.seen]
        has_frame = "frameCfg" in self.seen or "advFrameCfg" in self.seen
        if not self.configured_once and (missing or not has_frame):
            self._reply(
                "Error: Full configuration must be provided before sensor can be started the first time",
                "Error -1",
            )
            return
        self.configured_once = True
        self.running = True
        if self.on_sensor_start is not None:
            self.on_sensor_start()
        self._reply("Done")

    def _cmd_flushCfg(self, args: list[str]) -> None:
        if self.running:
            self._reply("Error: Sensor is running, issue sensorStop first", "Error -1")
            return
        self.seen.clear()
        self.configured_once = False
        self._reply("Done")

    def _cmd_version(self, args: list[str]) -> None:
        self._reply(
            f"Platform                : {self.platform}",
            f"mmWave SDK Version      : {self.sdk_version}",
            "Device Info             : IWR68XX QM non-secure ES 02.00",
            "RF F/W Version          : 06.03.02.06.20.08.11",
            "RF F/W Patch            : 00.00.00.00.00.00.00",
            "mmWaveLink Version      : 01.02.06.06",
            "Lot number              : 0",
            "Wafer number            : 0",
            "Die coordinates in wafer: X = 0, Y = 0",
            "Done",
        )

    def _cmd_queryDemoStatus(self, args: list[str]) -> None:
        self._reply(f"Sensor State: {int(self.running)}", "Data port baud rate: 921600", "Done")
