"""Find the radar's serial ports (``--cli-port auto``): XDS110 (IWR6843ISK) and CP2105 (AoP/ODS carriers).

The XDS110 debug probe on TI's EVMs enumerates as USB 0451:BEF3 with two UARTs: interface 0 "XDS110 Class
Application/User UART" (the CLI, 115200) and interface 3 "XDS110 Class Auxiliary Data Port" (data,
921600). The IWR6843AOPEVM/ODS carriers without XDS110 use a Silicon Labs CP2105 (10C4:EA70): "Enhanced
Com Port" is the CLI, "Standard Com Port" the data port. :func:`classify_ports` is pure (testable on port
lists); :func:`list_radar_ports` asks pyserial (imported lazily).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from radareye.errors import SourceError

XDS110_VID_PID = (0x0451, 0xBEF3)
CP2105_VID_PID = (0x10C4, 0xEA70)

CLI = "cli"
DATA = "data"


@dataclass(frozen=True)
class RadarPort:
    """A serial port that looks like one of the radar's: ``role`` is ``cli``, ``data`` or ``unknown``;
    ``probe`` is ``XDS110`` or ``CP2105``; ``group`` identifies the board (USB serial number or location)."""

    device: str
    role: str
    probe: str
    description: str
    group: str


def _interface_number(location: str | None) -> int | None:
    m = re.search(r":\d+\.(\d+)$", location or "")
    return int(m.group(1)) if m else None


def classify_port(info: Any) -> RadarPort | None:
    """Classify one pyserial ``ListPortInfo``-like object (``device``, ``vid``, ``pid``, ``description``,
    ``interface``, ``location``, ``serial_number``); None when it is not a radar port."""
    vid, pid = getattr(info, "vid", None), getattr(info, "pid", None)
    text = " ".join(str(getattr(info, a, "") or "") for a in ("description", "interface", "product"))
    iface = _interface_number(getattr(info, "location", None))
    group = str(getattr(info, "serial_number", "") or re.sub(r":[\d.]+$", "", getattr(info, "location", "") or ""))
    if (vid, pid) == XDS110_VID_PID or "XDS110" in text:
        if "Application/User UART" in text or iface == 0:
            role = CLI
        elif "Auxiliary Data Port" in text or iface == 3:
            role = DATA
        else:
            role = "unknown"
        return RadarPort(info.device, role, "XDS110", text.strip(), group)
    if (vid, pid) == CP2105_VID_PID or "CP2105" in text:
        if "Enhanced" in text or iface == 0:
            role = CLI
        elif "Standard" in text or iface == 1:
            role = DATA
        else:
            role = "unknown"
        return RadarPort(info.device, role, "CP2105", text.strip(), group)
    return None


def classify_ports(infos: list[Any]) -> list[RadarPort]:
    """The radar-like ports among ``infos``, sorted by device name."""
    out = [p for p in (classify_port(i) for i in infos) if p is not None]
    return sorted(out, key=lambda p: p.device)


def list_serial_ports() -> list[Any]:
    """Every serial port pyserial sees (``ListPortInfo`` objects)."""
    from serial.tools import list_ports

    return list(list_ports.comports())


def list_radar_ports() -> list[RadarPort]:
    return classify_ports(list_serial_ports())


def _resolve(port: str, role: str, ports: list[RadarPort] | None) -> str:
    if port != "auto":
        return port
    found = [p for p in (list_radar_ports() if ports is None else ports) if p.role == role]
    name = "CLI (XDS110 Application/User UART)" if role == CLI else "data (XDS110 Auxiliary Data Port)"
    if not found:
        raise SourceError(
            f"--cli-port auto: no {name} port found (is the board plugged in and powered? on Linux check "
            f"`ls /dev/ttyACM*` and that you are in the dialout group); pass the port explicitly"
        )
    if len({p.group for p in found}) > 1:
        raise SourceError(
            f"several radar boards found ({', '.join(p.device for p in found)}): pass the {role} port explicitly"
        )
    return found[0].device


def resolve_cli_port(port: str, ports: list[RadarPort] | None = None) -> str:
    """``port`` itself, or for ``"auto"`` the single board's CLI port (SourceError when none or several)."""
    return _resolve(port, CLI, ports)


def resolve_data_port(port: str, ports: list[RadarPort] | None = None) -> str:
    """Like :func:`resolve_cli_port` for the data port."""
    return _resolve(port, DATA, ports)
