"""The CLI serial protocol against the firmware-like emulator on a pseudo-terminal, and port discovery."""

from __future__ import annotations

import os
import time
from types import SimpleNamespace

import pytest

from radareye.config import parse_cfg
from radareye.errors import SourceError
from radareye.hw import cli_port as cp
from radareye.hw.emulators import Iwr6843CliEmulator
from radareye.hw.ports import classify_ports, resolve_cli_port, resolve_data_port
from tests.conftest import REPO, fixture_path

DEFAULT_CFG = REPO / "radareye" / "data" / "iwr6843_level.cfg"
pytest.importorskip("serial")
if not hasattr(os, "openpty"):
    pytest.skip("the CLI emulator needs POSIX pseudo-terminals", allow_module_level=True)


def _line_of(path, command: str) -> int:
    """1-based line number of the first line of ``path`` starting with ``command`` (reference)."""
    for n, text in enumerate(open(path).read().splitlines(), start=1):
        if text.strip().split()[:1] == [command]:
            return n
    raise AssertionError(command)


def test_classify_reply_texts():
    assert cp.classify("x", "Done\n\r").status == cp.DONE
    r = cp.classify("sensorStop", "Ignored: Sensor is already stopped\n\rDone\n\r")
    assert r.ok and r.ignored
    assert cp.classify("x", "Error: Invalid usage of the CLI command\n\rError -1\n\r").status == cp.ERROR
    assert cp.classify("foo", "'foo' is not recognized as a CLI command\n\r").status == cp.NOT_RECOGNIZED
    assert cp.classify("% c", "Skipped\n\r").status == cp.SKIPPED
    assert cp.strip_echo("sensorStop", "sensorStop\n\rDone\n\r") == "\n\rDone\n\r"


def test_emulator_echo_prompt_and_line_endings():
    import serial

    with Iwr6843CliEmulator(banner=False) as emu:
        ser = serial.Serial(emu.port, 115200, timeout=0.05)
        ser.write(b"flushCfg\n")
        buf = b""
        deadline = time.monotonic() + 2
        while not buf.endswith(b"mmwDemo:/>") and time.monotonic() < deadline:
            buf += ser.read(64)
        ser.close()
    assert buf == b"flushCfg\n\rDone\n\rmmwDemo:/>"


def test_configure_full_cfg_and_version():
    cfg = parse_cfg(DEFAULT_CFG)
    with Iwr6843CliEmulator() as emu, cp.CliPort(emu.port, timeout_s=2.0) as cli:
        cli.sync()
        v = cli.version()
        assert (v.platform, v.sdk_version, v.sdk_major_minor) == ("xWR68xx", "03.05.00.04", (3, 5))
        replies = cli.configure(cfg)
        assert all(r.ok for r in replies)
        assert "sensorStart" not in emu.received
        assert replies[0].ignored  # the cfg's leading sensorStop on a stopped sensor
        cli.sensor_start()
        assert emu.running
        assert cli.sensor_stop().ok and not emu.running


@pytest.mark.parametrize(
    "name", ["profile_2d.cfg", "profile_3d.cfg", "profile_calibration.cfg", "profile_advanced_subframe.cfg"]
)
def test_ti_profiles_are_accepted(name):
    path = fixture_path(f"cfg/ti_sdk_3_5_xwr68xx/{name}")
    cfg = parse_cfg(path)
    with Iwr6843CliEmulator() as emu, cp.CliPort(emu.port) as cli:
        cli.sync()
        cli.configure(cfg)
        cli.sensor_start()
        assert emu.running


def test_rejected_line_reports_cfg_line_number_and_device_message():
    cfg = parse_cfg(DEFAULT_CFG)
    msg = "Error: profileCfg: invalid ramp end time"
    with Iwr6843CliEmulator(reject={"profileCfg": msg}) as emu, cp.CliPort(emu.port) as cli:
        cli.sync()
        with pytest.raises(cp.CliCommandError) as ei:
            cli.configure(cfg)
        assert "chirpCfg 0 0 0 0 0 0 0 1" not in emu.received  # nothing after the rejected line
    e = ei.value
    assert e.line_no == _line_of(DEFAULT_CFG, "profileCfg") == 12
    assert e.source == str(DEFAULT_CFG)
    assert msg in e.message and "Error -1" in e.message
    assert f"{DEFAULT_CFG}:12:" in str(e)


def test_unknown_command_and_bad_arguments_are_errors(tmp_path):
    bad = tmp_path / "bad.cfg"
    text = DEFAULT_CFG.read_text().replace("lowPower 0 0", "lowPower 0 0\nfrobnicate 1 2")
    bad.write_text(text)
    cfg = parse_cfg(bad)
    with Iwr6843CliEmulator() as emu, cp.CliPort(emu.port) as cli:
        cli.sync()
        with pytest.raises(cp.CliCommandError, match="not recognized as a CLI command") as ei:
            cli.configure(cfg)
        assert ei.value.line_no == _line_of(bad, "frobnicate")
        r = cli.send("channelCfg 15 1")
        assert r.status == cp.ERROR and "Invalid usage" in r.text


def test_sensor_start_before_full_configuration_is_refused():
    with Iwr6843CliEmulator() as emu, cp.CliPort(emu.port) as cli:
        cli.sync()
        cli.command("channelCfg 15 1 0")
        with pytest.raises(cp.CliCommandError, match="Full configuration must be provided"):
            cli.sensor_start()
        assert not emu.running


def test_no_reply_times_out_with_line_number():
    cfg = parse_cfg(DEFAULT_CFG)
    with Iwr6843CliEmulator(silent={"cfarCfg"}) as emu, cp.CliPort(emu.port, timeout_s=0.3) as cli:
        cli.sync()
        t = time.monotonic()
        with pytest.raises(cp.CliTimeoutError, match=rf":{_line_of(DEFAULT_CFG, 'cfarCfg')}: `cfarCfg"):
            cli.configure(cfg)
        assert time.monotonic() - t < 3.0
        assert emu.received[-1].startswith("cfarCfg")


def test_port_vanishes_mid_configuration():
    cfg = parse_cfg(DEFAULT_CFG)
    with Iwr6843CliEmulator(vanish_on="frameCfg") as emu, cp.CliPort(emu.port, timeout_s=1.0) as cli:
        cli.sync()
        with pytest.raises((cp.CliPortLost, cp.CliTimeoutError)) as ei:
            cli.configure(cfg)
    assert isinstance(ei.value, cp.CliPortLost), ei.value
    assert "vanished" in str(ei.value)


def test_open_missing_port_is_clear():
    with pytest.raises(SourceError, match="cannot open CLI port /dev/does-not-exist"):
        cp.CliPort("/dev/does-not-exist").open()


# ---- port discovery ------------------------------------------------------------------------------------


def _info(device, vid, pid, description, location, serial="X1"):
    return SimpleNamespace(
        device=device, vid=vid, pid=pid, description=description, interface=None, product=None,
        location=location, serial_number=serial,
    )  # fmt: skip


def test_xds110_ports_are_classified():
    infos = [
        _info("/dev/ttyS0", None, None, "n/a", None, None),
        _info("/dev/ttyACM1", 0x0451, 0xBEF3, "XDS110 Class Auxiliary Data Port", "1-2:1.3"),
        _info("/dev/ttyACM0", 0x0451, 0xBEF3, "XDS110 Class Application/User UART", "1-2:1.0"),
        _info("/dev/ttyUSB0", 0x0403, 0x6001, "FT232R USB UART", "1-3:1.0"),
    ]
    ports = classify_ports(infos)
    assert [(p.device, p.role, p.probe) for p in ports] == [
        ("/dev/ttyACM0", "cli", "XDS110"),
        ("/dev/ttyACM1", "data", "XDS110"),
    ]
    assert resolve_cli_port("auto", ports) == "/dev/ttyACM0"
    assert resolve_data_port("auto", ports) == "/dev/ttyACM1"
    assert resolve_cli_port("/dev/ttyACM7", ports) == "/dev/ttyACM7"


def test_cp2105_and_ambiguity():
    infos = [
        _info("/dev/ttyUSB0", 0x10C4, 0xEA70, "CP2105 Dual USB to UART Bridge Enhanced Com Port", "1-1:1.0", "A"),
        _info("/dev/ttyUSB1", 0x10C4, 0xEA70, "CP2105 Dual USB to UART Bridge Standard Com Port", "1-1:1.1", "A"),
        _info("/dev/ttyACM0", 0x0451, 0xBEF3, "XDS110 Class Application/User UART", "1-2:1.0", "B"),
    ]
    ports = classify_ports(infos)
    assert {(p.device, p.role) for p in ports} == {
        ("/dev/ttyUSB0", "cli"),
        ("/dev/ttyUSB1", "data"),
        ("/dev/ttyACM0", "cli"),
    }
    with pytest.raises(SourceError, match="several radar boards"):
        resolve_cli_port("auto", ports)
    with pytest.raises(SourceError, match="no CLI"):
        resolve_cli_port("auto", [])


def test_double_prompt_does_not_shift_replies():
    cfg = parse_cfg(DEFAULT_CFG)
    with Iwr6843CliEmulator(double_prompt=True) as emu, cp.CliPort(emu.port) as cli:
        cli.sync()
        replies = cli.configure(cfg)
        assert [r.command for r in replies] == [ln.text() for ln in cp.config_lines(cfg) if ln.command != "sensorStart"]
        assert all(r.ok for r in replies)
        r = cli.send("bogusCmd")
        assert r.status == cp.NOT_RECOGNIZED
        assert cli.version().sdk_version == "03.05.00.04"
