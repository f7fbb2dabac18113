"""The IWR6843 demo firmware's CLI over its serial port (pyserial, imported lazily).

Protocol (``shared/docs/iwr6843.md``): 115200 8N1; the firmware echoes every character, ends its own lines
with ``\\n\\r`` and prints the prompt ``mmwDemo:/>`` without a newline. A command is sent terminated by ``\\n``;
the reply is read until the buffer ends with the prompt, the echo is stripped and the text classified:
``Done``, ``Error`` (``Error <n>``, usually after ``Error: ...``), ``not recognized``, ``Skipped`` (lines
starting with ``%``) or ``Ignored`` (an ``Ignored: ...`` line still followed by ``Done``, which succeeds).

:meth:`CliPort.configure` sends a :class:`radareye.config.RadarConfig` line by line and stops at the first
rejected line with a :class:`CliCommandError` naming the .cfg file, its line number and the device's message.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import Any

from radareye.config import CfgLine, RadarConfig
from radareye.errors import SourceError

#: Commands the SDK 3.x xWR68xx demo needs before its first sensorStart (a cfg lacking them was written for
#: an older SDK or another demo).
SDK3_REQUIRED_COMMANDS = (
    "dfeDataOutputMode",
    "channelCfg",
    "adcCfg",
    "adcbufCfg",
    "profileCfg",
    "chirpCfg",
    "lowPower",
    "guiMonitor",
    "cfarCfg",
    "multiObjBeamForming",
    "calibDcRangeSig",
    "clutterRemoval",
    "compRangeBiasAndRxChanPhase",
    "measureRangeBiasAndRxChanPhase",
    "aoaFovCfg",
    "cfarFovCfg",
    "extendedMaxVelocity",
    "CQRxSatMonitor",
    "CQSigImgMonitor",
    "analogMonitor",
    "lvdsStreamCfg",
    "calibData",
)


PROMPT = b"mmwDemo:/>"
#: CLI UART rate of the demo firmware [baud].
CLI_BAUD = 115200
#: Default time a command may take to answer [s] (sensorStart with calibration takes longest).
DEFAULT_COMMAND_TIMEOUT_S = 2.0
#: Longest line the firmware's CLI accepts [characters] and most tokens.
MAX_LINE_CHARS = 255
MAX_LINE_TOKENS = 40

DONE = "done"
ERROR = "error"
NOT_RECOGNIZED = "not_recognized"
SKIPPED = "skipped"
UNKNOWN = "unknown"


class CliCommandError(SourceError):
    """The device rejected a command.

    Attributes: ``source`` (.cfg file), ``line_no`` (its line, 0 when the command did not come from a file),
    ``command`` (the line sent), ``message`` (the device's own reply text).
    """

    def __init__(self, source: str, line_no: int, command: str, message: str) -> None:
        self.source, self.line_no, self.command, self.message = source, line_no, command, message
        where = f"{source}:{line_no}" if line_no else source
        super().__init__(f"{where}: the radar rejected `{command}`: {message}")


class CliTimeoutError(SourceError):
    """No prompt came back within the command's timeout."""


class CliPortLost(SourceError):
    """The serial port vanished (cable unplugged, board reset)."""


@dataclass(frozen=True)
class CliReply:
    """One command's outcome: ``status`` (done/error/not_recognized/skipped/unknown), the reply ``lines``
    (echo and prompt removed) and whether an ``Ignored:`` line was printed."""

    command: str
    status: str
    lines: tuple[str, ...]
    ignored: bool = False

    @property
    def ok(self) -> bool:
        return self.status in (DONE, SKIPPED)

    @property
    def text(self) -> str:
        return " | ".join(ln for ln in self.lines if ln)


def classify(command: str, reply_text: str) -> CliReply:
    """Classify the text between the echo and the prompt (``\\n\\r`` or ``\\r\\n`` line ends)."""
    lines = tuple(ln.strip() for ln in re.split(r"[\r\n]+", reply_text) if ln.strip())
    ignored = any(ln.startswith("Ignored") for ln in lines)
    if any("not recognized as a CLI command" in ln for ln in lines):
        status = NOT_RECOGNIZED
    elif any(re.match(r"Error\b", ln) for ln in lines):
        status = ERROR
    elif any(ln == "Skipped" or ln.startswith("Skipped") for ln in lines):
        status = SKIPPED
    elif any(ln == "Done" for ln in lines):
        status = DONE
    else:
        status = UNKNOWN
    return CliReply(command, status, lines, ignored)


def strip_echo(command: str, text: str) -> str:
    """Remove the echoed command (and its line end) from the front of ``text``."""
    t = text.lstrip("\r\n")
    if t.startswith(command):
        t = t[len(command) :]
    return t


@dataclass(frozen=True)
class VersionInfo:
    """What ``version`` reports: platform (e.g. ``xWR68xx``), SDK version (``03.05.00.04``) and the raw lines."""

    platform: str
    sdk_version: str
    lines: tuple[str, ...]

    @property
    def sdk_major_minor(self) -> tuple[int, int]:
        """(major, minor) of the SDK, e.g. (3, 5); (0, 0) when not reported."""
        m = re.match(r"0*(\d+)\.0*(\d+)", self.sdk_version)
        return (int(m.group(1)), int(m.group(2))) if m else (0, 0)


def parse_version(reply: CliReply) -> VersionInfo:
    platform = sdk = ""
    for ln in reply.lines:
        key, _, value = ln.partition(":")
        k = key.strip().lower()
        if k == "platform":
            platform = value.strip()
        elif "sdk version" in k:
            sdk = value.strip()
    return VersionInfo(platform, sdk, reply.lines)


def _port_errors() -> tuple[type[BaseException], ...]:
    """Exceptions a vanished serial port raises: OSError (pyserial's SerialException), ValueError/TypeError
    (a closed handle) and, on POSIX, termios.error (tcdrain on a hung-up tty)."""
    errors: tuple[type[BaseException], ...] = (OSError, ValueError, TypeError)
    try:
        import termios

        errors += (termios.error,)
    except ImportError:
        pass
    return errors


_PORT_ERRORS = _port_errors()


class CliPort:
    """The radar's CLI on a serial port.

    Args:
        port: device path (``/dev/ttyACM0``, ``COM5``, a pseudo-terminal of the emulator).
        baud: line rate (115200 for the demo firmware).
        timeout_s: default per-command timeout [s].
        serial_factory: builds the port (``serial.Serial`` by default; tests may inject a fake).

    Use as a context manager; :meth:`close` sends nothing (call :meth:`sensor_stop` first where needed).
    """

    def __init__(
        self,
        port: str,
        baud: int = CLI_BAUD,
        timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
        serial_factory: Any = None,
    ) -> None:
        self.port = port
        self.baud = int(baud)
        self.timeout_s = float(timeout_s)
        self._factory = serial_factory
        self._ser: Any = None
        self.transcript: list[tuple[str, CliReply]] = []

    def open(self) -> CliPort:
        if self._factory is None:
            import serial

            self._factory = serial.Serial
        try:
            self._ser = self._factory(self.port, self.baud, timeout=0.05, write_timeout=self.timeout_s)
        except (OSError, ValueError) as exc:  # serial.SerialException derives from OSError
            raise SourceError(
                f"cannot open CLI port {self.port}: {exc} (plugged in? the XDS110 'Application/User UART' port? "
                f"permission: add yourself to the dialout group)"
            ) from None
        return self

    def close(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except _PORT_ERRORS:
                pass
        self._ser = None

    def __enter__(self) -> CliPort:
        return self.open() if self._ser is None else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- low level -----------------------------------------------------------------------------------
    def _lost(self, exc: BaseException) -> CliPortLost:
        return CliPortLost(f"CLI port {self.port} vanished: {exc} (cable unplugged or board reset?)")

    def _write(self, data: bytes) -> None:
        try:
            self._ser.write(data)
            self._ser.flush()
        except _PORT_ERRORS as exc:
            raise self._lost(exc) from None

    def read_until_prompt(self, timeout_s: float) -> bytes:
        """Bytes up to and including the prompt; :class:`CliTimeoutError` when it did not come in time."""
        buf = bytearray()
        deadline = time.monotonic() + timeout_s
        while not buf.endswith(PROMPT):
            if time.monotonic() > deadline:
                raise CliTimeoutError(
                    f"no prompt from the radar on {self.port} within {timeout_s:g} s"
                    + (f" (got {bytes(buf[-80:])!r})" if buf else " (nothing received)")
                )
            try:
                chunk = self._ser.read(self._ser.in_waiting or 1)
            except _PORT_ERRORS as exc:
                raise self._lost(exc) from None
            buf += chunk
        return bytes(buf)

    def flush_input(self) -> bytes:
        """Discard (and return) whatever is waiting (a boot banner, a stale reply)."""
        try:
            waiting = self._ser.in_waiting
            return self._ser.read(waiting) if waiting else b""
        except _PORT_ERRORS as exc:
            raise self._lost(exc) from None

    def sync(self, timeout_s: float | None = None) -> None:
        """Provoke a prompt with an empty line and wait for it (the board answers an empty line with the
        prompt only)."""
        self.flush_input()
        self._write(b"\n")
        self.read_until_prompt(self.timeout_s if timeout_s is None else timeout_s)

    def send(self, command: str, timeout_s: float | None = None) -> CliReply:
        """Send one line and return its classified reply (does not raise on a rejected command)."""
        command = command.strip()
        if len(command) > MAX_LINE_CHARS or len(command.split()) > MAX_LINE_TOKENS:
            return CliReply(command, ERROR, (f"line longer than {MAX_LINE_CHARS} chars / {MAX_LINE_TOKENS} tokens",))
        self.flush_input()
        echo = command.encode("ascii", "replace")
        self._write(echo + b"\n")
        timeout = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout
        raw = self.read_until_prompt(timeout)
        # A stale prompt (the firmware sometimes prints two) may end the buffer before our echo arrived:
        # keep reading until the echo is in and a prompt follows it.
        while echo not in raw:
            raw += self.read_until_prompt(max(deadline - time.monotonic(), 0.0))
        raw = raw[raw.index(echo) :]
        text = raw[: -len(PROMPT)].decode("ascii", "replace")
        reply = classify(command, strip_echo(command, text))
        self.transcript.append((command, reply))
        return reply

    # ---- commands ------------------------------------------------------------------------------------
    def command(self, command: str, source: str = "", line_no: int = 0, timeout_s: float | None = None) -> CliReply:
        """Send and require success; a rejection raises :class:`CliCommandError` (file, line, message)."""
        try:
            reply = self.send(command, timeout_s)
        except CliTimeoutError as exc:
            where = f"{source}:{line_no}: " if line_no else ""
            raise CliTimeoutError(f"{where}`{command}`: {exc}") from None
        if not reply.ok:
            raise CliCommandError(source or self.port, line_no, command, reply.text or reply.status)
        return reply

    def version(self) -> VersionInfo:
        return parse_version(self.command("version"))

    def sensor_stop(self) -> CliReply:
        """``sensorStop``; returns the reply (``ignored`` True when the sensor was already stopped)."""
        return self.send("sensorStop")

    def sensor_start(self, timeout_s: float | None = None) -> CliReply:
        return self.command("sensorStart", timeout_s=timeout_s)

    def configure(self, cfg: RadarConfig, skip: tuple[str, ...] = ("sensorStart",)) -> list[CliReply]:
        """Send the configuration's lines in file order (comments left out, commands in ``skip`` held back)
        and return their replies. The first rejected line raises :class:`CliCommandError` with the file's
        line number and the device's message; nothing after it is sent."""
        out = []
        for line in config_lines(cfg):
            if line.command in skip:
                continue
            out.append(self.command(line.text(), cfg.source, line.line_no))
        return out


def config_lines(cfg: RadarConfig) -> list[CfgLine]:
    """The lines of a configuration that are sent to the device (comments dropped), with their line numbers."""
    return [ln for ln in cfg.lines if not ln.is_comment and ln.command.strip()]
