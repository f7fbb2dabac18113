"""``radareye doctor``: a pre-flight check of the radar, the DCA1000 and this host, one line per step.

Steps (each PASS / FAIL / SKIP with a fix hint on failure): serial ports present and which look like an
XDS110; the CLI answers; ``version`` reports the SDK and platform; the cfg fits that SDK and platform; the
host address is assigned to a local interface; the DCA1000 answers SYSTEM_CONNECT and reports its FPGA
version; the kernel's receive-buffer limit allows the requested SO_RCVBUF. Nothing is started: the doctor
sends only ``version`` on the CLI and SYSTEM_CONNECT / READ_FPGA_VERSION to the DCA1000.
"""

from __future__ import annotations

import errno
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from radareye.errors import RadarEyeError
from radareye.hw import dca1000 as dca
from radareye.hw.cli_port import SDK3_REQUIRED_COMMANDS

PASS, FAIL, SKIP = "PASS", "FAIL", "SKIP"


#: Platform string of ``version`` -> RF band of the cfg it can run [GHz].
PLATFORM_BANDS_GHZ = {"68": (60.0, 64.0), "18": (76.0, 81.0), "16": (76.0, 81.0), "14": (76.0, 81.0)}

RMEM_MAX_PATH = "/proc/sys/net/core/rmem_max"


@dataclass(frozen=True)
class Check:
    """One step's outcome."""

    step: str
    status: str
    detail: str
    hint: str = ""

    def line(self) -> str:
        s = f"{self.status}  {self.step}: {self.detail}"
        return s + (f"  -> fix: {self.hint}" if self.hint and self.status == FAIL else "")


def check_serial_ports(cli_port: str | None, list_ports: Callable[[], list[Any]] | None = None) -> Check:
    from radareye.hw.ports import classify_ports, list_serial_ports

    infos = (list_ports or list_serial_ports)()
    radar = classify_ports(infos)
    xds = ", ".join(f"{p.device} ({p.probe} {p.role})" for p in radar) or "none look like an XDS110/CP2105"
    if cli_port and cli_port != "auto":
        if os.path.exists(cli_port):
            return Check("serial ports", PASS, f"{cli_port} present; {len(infos)} serial ports, radar-like: {xds}")
        return Check(
            "serial ports",
            FAIL,
            f"{cli_port} does not exist; radar-like ports: {xds}",
            "plug the board's USB in (the XDS110 port), check `ls /dev/ttyACM*` or pass the right --cli-port",
        )
    if any(p.role == "cli" for p in radar):
        return Check("serial ports", PASS, f"{len(infos)} serial ports, radar-like: {xds}")
    return Check(
        "serial ports",
        FAIL,
        f"{len(infos)} serial ports, {xds}",
        "plug the board's USB in and power it (5 V), on Linux join the dialout group; or pass --cli-port",
    )


def check_cli(port: str, timeout_s: float, serial_factory: Any = None) -> tuple[list[Check], Any]:
    """The CLI answers a prompt and ``version``: returns the checks and the VersionInfo (or None)."""
    from radareye.hw.cli_port import CliPort

    out: list[Check] = []
    try:
        with CliPort(port, timeout_s=timeout_s, serial_factory=serial_factory) as cli:
            cli.sync()
            out.append(Check("CLI answers", PASS, f"prompt mmwDemo:/> on {port}"))
            try:
                v = cli.version()
            except RadarEyeError as exc:
                out.append(Check("CLI version", FAIL, str(exc), "flash the SDK 3.x out-of-box demo (xwr68xx_mmw_demo)"))
                return out, None
    except RadarEyeError as exc:
        out.append(
            Check(
                "CLI answers",
                FAIL,
                str(exc),
                "set the SOP switches to functional mode and press reset (NRST); is the out-of-box demo "
                "flashed? is this the Application/User UART (not the data port)?",
            )
        )
        out.append(Check("CLI version", SKIP, "CLI did not answer"))
        return out, None
    if not v.sdk_version or not v.platform:
        out.append(Check("CLI version", FAIL, f"version did not report SDK/platform: {v.lines}", "flash TI's demo"))
        return out, None
    out.append(Check("CLI version", PASS, f"platform {v.platform}, mmWave SDK {v.sdk_version}"))
    return out, v


def check_cfg_matches(cfg_path: str, version: Any, device: str | None = None) -> Check:
    from radareye.config import parse_cfg

    step = "cfg matches firmware"
    try:
        cfg = parse_cfg(cfg_path, device=device)
    except RadarEyeError as exc:
        return Check(step, FAIL, str(exc), "fix the .cfg line named")
    problems, hints = [], []
    if version is not None:
        m = next((k for k in PLATFORM_BANDS_GHZ if k in version.platform), None)
        if m is not None:
            lo, hi = PLATFORM_BANDS_GHZ[m]
            f = cfg.start_freq_hz / 1e9
            if not lo <= f <= hi:
                problems.append(f"start frequency {f:g} GHz is outside {version.platform}'s {lo:g}-{hi:g} GHz")
                hints.append(f"use a cfg written for {version.platform}")
        major, _ = version.sdk_major_minor
        if major >= 3:
            present = {ln.command for ln in cfg.lines}
            missing = [c for c in SDK3_REQUIRED_COMMANDS if c not in present]
            if missing:
                problems.append(f"lacks {', '.join(missing)} that SDK {version.sdk_version}'s demo requires")
                hints.append("take the command set of a TI SDK 3.x profile (an older SDK's cfg?)")
        elif major:
            problems.append(f"firmware SDK {version.sdk_version} is older than the 3.x this project supports")
            hints.append("flash the SDK 3.5 out-of-box demo")
    if not cfg.lvds:
        problems.append("no lvdsStreamCfg: raw ADC will not reach the DCA1000")
        hints.append("add `lvdsStreamCfg -1 0 1 0`")
    feats = cfg.unsupported_features
    if feats:
        problems.append("unsupported by the pipeline: " + "; ".join(feats))
        hints.append("use a single-profile frame-mode cfg")
    if problems:
        return Check(step, FAIL, f"{cfg_path}: " + "; ".join(problems), "; ".join(hints))
    what = f"SDK {version.sdk_version} / {version.platform}" if version is not None else "(firmware unknown)"
    return Check(step, PASS, f"{cfg_path} fits {what}")


def check_host_address(host_ip: str) -> Check:
    step = "host address"
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host_ip, 0))
    except OSError as exc:
        if exc.errno == errno.EADDRNOTAVAIL:
            return Check(
                step,
                FAIL,
                f"{host_ip} is not assigned to any local interface",
                f"`sudo ip addr add {host_ip}/24 dev <the Ethernet port wired to the DCA1000>` (Windows: static "
                f"IPv4 {host_ip}, mask 255.255.255.0)",
            )
        return Check(step, FAIL, f"cannot bind {host_ip}: {exc.strerror or exc}", "check --host-ip")
    finally:
        s.close()
    return Check(step, PASS, f"{host_ip} is assigned to a local interface")


def check_dca(address: dca.DcaAddress, timeout_s: float) -> Check:
    step = "DCA1000"
    board = dca.DCA1000(address, timeout_s, rcvbuf_bytes=0)
    try:
        with board:
            board.system_connect()
            v = board.read_fpga_version()
    except RadarEyeError as exc:
        return Check(
            step,
            FAIL,
            str(exc),
            f"power the DCA1000 (its own 5 V or the radar's), connect its Ethernet port, check --dca-ip "
            f"{address.dca_ip} (SW2.5 'SW_CONFIG' for the EEPROM address) and that no firewall drops UDP "
            f"{address.config_port}/{address.data_port}",
        )
    if v.playback:
        return Check(step, FAIL, f"FPGA version {v}: a playback build", "flash the record FPGA image")
    return Check(step, PASS, f"answers SYSTEM_CONNECT at {address.dca_ip}:{address.config_port}, FPGA version {v}")


def read_rmem_max(path: str = RMEM_MAX_PATH) -> int | None:
    try:
        with open(path) as fh:
            return int(fh.read().strip())
    except (OSError, ValueError):
        return None


def check_rcvbuf(requested_bytes: int) -> Check:
    step = "receive buffer"
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        granted = dca.request_rcvbuf(s, requested_bytes)
    finally:
        s.close()
    cap = read_rmem_max()
    cap_text = f" (net.core.rmem_max {cap})" if cap is not None else ""
    if granted < requested_bytes:
        return Check(
            step,
            FAIL,
            f"asked {requested_bytes} bytes, the kernel granted {granted}{cap_text}: packets will be dropped at "
            f"high rates",
            f"`{dca.rcvbuf_hint(requested_bytes)}` (add net.core.rmem_max={requested_bytes} to /etc/sysctl.conf "
            f"to keep it)",
        )
    return Check(step, PASS, f"granted {granted} bytes as asked{cap_text}")


def run_doctor(
    cli_port: str | None,
    address: dca.DcaAddress,
    cfg_path: str | None = None,
    device: str | None = None,
    cli_timeout_s: float = 2.0,
    dca_timeout_s: float = dca.DEFAULT_COMMAND_TIMEOUT_S,
    rcvbuf_bytes: int = dca.DEFAULT_RCVBUF_BYTES,
    list_ports: Callable[[], list[Any]] | None = None,
    serial_factory: Any = None,
) -> list[Check]:
    """Every step in order (see the module docstring)."""
    from radareye.hw.ports import resolve_cli_port

    checks = [check_serial_ports(cli_port, list_ports)]
    port = None
    try:
        from radareye.hw.ports import classify_ports, list_serial_ports

        known = classify_ports((list_ports or list_serial_ports)()) if (cli_port or "auto") == "auto" else None
        port = resolve_cli_port(cli_port or "auto", known)
    except RadarEyeError as exc:
        checks.append(Check("CLI answers", SKIP, str(exc)))
        checks.append(Check("CLI version", SKIP, "no CLI port"))
    version = None
    if port is not None:
        if checks[0].status == FAIL:
            checks.append(Check("CLI answers", SKIP, f"{port} not present"))
            checks.append(Check("CLI version", SKIP, "no CLI port"))
        else:
            cli_checks, version = check_cli(port, cli_timeout_s, serial_factory)
            checks.extend(cli_checks)
    if cfg_path:
        checks.append(check_cfg_matches(cfg_path, version, device))
    else:
        checks.append(Check("cfg matches firmware", SKIP, "no --cfg given"))
    host = check_host_address(address.host_ip)
    checks.append(host)
    if host.status == PASS:
        checks.append(check_dca(address, dca_timeout_s))
    else:
        checks.append(Check("DCA1000", SKIP, f"host address {address.host_ip} not usable"))
    checks.append(check_rcvbuf(rcvbuf_bytes))
    return checks
