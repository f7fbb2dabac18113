"""``radareye doctor`` against the emulators: every step passing, then each failure with its fix hint."""

from __future__ import annotations

import os
from types import SimpleNamespace

import pytest

from radareye.hw import dca1000 as d
from radareye.hw.doctor import FAIL, PASS, SKIP, read_rmem_max, run_doctor
from radareye.hw.emulators import Dca1000Emulator, Iwr6843CliEmulator
from tests.conftest import REPO, free_udp_port

pytest.importorskip("serial")
if not hasattr(os, "openpty"):
    pytest.skip("the CLI emulator needs POSIX pseudo-terminals", allow_module_level=True)

DEFAULT_CFG = REPO / "radareye" / "data" / "iwr6843_level.cfg"
HOST, BOARD = "127.0.0.1", "127.0.0.2"


@pytest.fixture
def address():
    return d.DcaAddress(BOARD, HOST, free_udp_port(), free_udp_port())


def _ok_rcvbuf() -> int:
    cap = read_rmem_max()
    return min(cap, 1 << 20) if cap else 1 << 16


def _xds(port):
    return lambda: [
        SimpleNamespace(device=port, vid=0x0451, pid=0xBEF3, description="XDS110 Class Application/User UART",
                        interface=None, product=None, location="1-2:1.0", serial_number="L1")
    ]  # fmt: skip


def _by_step(checks):
    return {c.step: c for c in checks}


def _doctor(cli_port, address, cfg=DEFAULT_CFG, rcvbuf=None, list_ports=None, **kw):
    return _by_step(
        run_doctor(
            cli_port,
            address,
            cfg_path=str(cfg) if cfg else None,
            cli_timeout_s=0.5,
            dca_timeout_s=0.3,
            rcvbuf_bytes=rcvbuf or _ok_rcvbuf(),
            list_ports=list_ports or (lambda: []),
            **kw,
        )
    )


def test_all_steps_pass_against_emulators(address):
    with Dca1000Emulator(b"", BOARD, address.config_port, HOST, address.data_port), Iwr6843CliEmulator() as cli:
        checks = _doctor(cli.port, address)
        assert cli.received == ["version"]  # the doctor starts nothing
    assert [c.status for c in checks.values()] == [PASS] * 7, [c.line() for c in checks.values()]
    assert "platform xWR68xx, mmWave SDK 03.05.00.04" in checks["CLI version"].detail
    assert "FPGA version 2.8 (record)" in checks["DCA1000"].detail
    assert list(checks) == ["serial ports", "CLI answers", "CLI version", "cfg matches firmware", "host address",
                            "DCA1000", "receive buffer"]  # fmt: skip


def test_cli_port_auto_uses_the_xds110_port(address):
    with Dca1000Emulator(b"", BOARD, address.config_port, HOST, address.data_port), Iwr6843CliEmulator() as cli:
        checks = _doctor("auto", address, list_ports=_xds(cli.port))
    assert checks["serial ports"].status == PASS and "XDS110 cli" in checks["serial ports"].detail
    assert checks["CLI version"].status == PASS


def test_missing_serial_port(address):
    checks = _doctor("/dev/does-not-exist", address)
    assert checks["serial ports"].status == FAIL and "plug" in checks["serial ports"].hint
    assert checks["CLI answers"].status == SKIP
    checks = _doctor("auto", address)
    assert checks["serial ports"].status == FAIL
    assert checks["CLI answers"].status == SKIP and "no CLI" in checks["CLI answers"].detail


def test_cli_not_answering(address):
    with Iwr6843CliEmulator(mute=True) as cli:
        checks = _doctor(cli.port, address)
    c = checks["CLI answers"]
    assert c.status == FAIL and "no prompt" in c.detail and "SOP" in c.hint
    assert checks["CLI version"].status == SKIP


def test_old_sdk_and_wrong_platform(address):
    with Iwr6843CliEmulator(sdk_version="02.01.00.04") as cli:
        c = _doctor(cli.port, address)["cfg matches firmware"]
    assert c.status == FAIL and "older than the 3.x" in c.detail
    with Iwr6843CliEmulator(platform="xWR18xx") as cli:
        c = _doctor(cli.port, address)["cfg matches firmware"]
    assert c.status == FAIL and "outside xWR18xx's 76-81 GHz" in c.detail


def test_cfg_lacking_sdk3_commands(address, tmp_path):
    cfg = tmp_path / "old.cfg"
    cfg.write_text("\n".join(ln for ln in DEFAULT_CFG.read_text().splitlines() if not ln.startswith("calibData")))
    with Iwr6843CliEmulator() as cli:
        c = _doctor(cli.port, address, cfg=cfg)["cfg matches firmware"]
    assert c.status == FAIL and "lacks calibData" in c.detail and "SDK 3.x profile" in c.hint


def test_host_address_not_local(address):
    bad = d.DcaAddress(BOARD, "192.0.2.1", address.config_port, address.data_port)  # TEST-NET-1: never local
    with Iwr6843CliEmulator() as cli:
        checks = _doctor(cli.port, bad)
    c = checks["host address"]
    assert c.status == FAIL and "192.0.2.1 is not assigned" in c.detail and "sudo ip addr add 192.0.2.1/24" in c.hint
    assert checks["DCA1000"].status == SKIP  # nothing sent anywhere


def test_dca_not_answering(address):
    with Dca1000Emulator(b"", BOARD, address.config_port, HOST, address.data_port, silent=True):
        with Iwr6843CliEmulator() as cli:
            c = _doctor(cli.port, address)["DCA1000"]
    assert c.status == FAIL and "did not answer SYSTEM_CONNECT" in c.detail and "power the DCA1000" in c.hint


def test_receive_buffer_capped(address):
    cap = read_rmem_max()
    if cap is None:
        pytest.skip("no /proc/sys/net/core/rmem_max (not Linux)")
    ask = cap * 4
    with Iwr6843CliEmulator() as cli:
        c = _doctor(cli.port, address, rcvbuf=ask)["receive buffer"]
    assert c.status == FAIL and f"granted {cap}" in c.detail
    assert f"sudo sysctl -w net.core.rmem_max={ask}" in c.hint


def test_doctor_command_line(address, capsys):
    from radareye.cli.main import main

    with Dca1000Emulator(b"", BOARD, address.config_port, HOST, address.data_port), Iwr6843CliEmulator() as cli:
        argv = ["doctor", "--cli-port", cli.port, "--cfg", str(DEFAULT_CFG), "--dca-host", BOARD, "--host-ip", HOST,
                "--config-port", str(address.config_port), "--data-port", str(address.data_port)]  # fmt: skip
        rc_ok = main([*argv, "--rcvbuf", str(_ok_rcvbuf())])
        out_ok = capsys.readouterr().out
        rc_bad = main([*argv, "--rcvbuf", str((read_rmem_max() or 1 << 20) * 4)])
        out_bad = capsys.readouterr().out
    assert rc_ok == 0 and out_ok.count("PASS ") == 7
    assert rc_bad == 1 and "FAIL  receive buffer" in out_bad and "-> fix: `sudo sysctl -w net.core.rmem_max=" in out_bad
