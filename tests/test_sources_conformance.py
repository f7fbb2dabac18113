"""Every registered frame source passes the conformance check (the registry is enumerated: a new source
without a factory here fails the test)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from radareye.config import default_config
from radareye.io.conformance import check_source
from radareye.io.registry import SOURCES, load_source_class
from radareye.io.replay import encode_frame
from tests.conftest import fixture_path, free_udp_port

HOST, BOARD = "127.0.0.1", "127.0.0.2"


def _capture(d: Path, n: int = 6) -> bytes:
    cfg = default_config()
    rng = np.random.default_rng(0)
    shape = cfg.frame_shape
    data = b"".join(
        encode_frame((rng.normal(0, 300, shape) + 1j * rng.normal(0, 300, shape)).astype(np.complex64), cfg.iq_order)
        for _ in range(n)
    )
    (d / "capture.cfg").write_text(cfg.to_cfg())
    (d / "capture.bin").write_bytes(data)
    return data


def _replay(tmp: Path):
    _capture(tmp)
    return load_source_class("replay")(tmp / "capture.bin", tmp / "capture.cfg")


def _h5(tmp: Path):
    pytest.importorskip("h5py")
    from radareye.io.export import export_frames

    src = _replay(tmp)
    export_frames(src, src.config, tmp / "c.h5")
    return load_source_class("h5")(tmp / "c.h5")


def _sim(tmp: Path):
    pytest.importorskip("mujoco")
    return load_source_class("sim")(scenario="static-fill-v1", frames=5, seed=0)


def _iwr6843(tmp: Path):
    pytest.importorskip("serial")
    if not hasattr(os, "openpty"):
        pytest.skip("the CLI emulator needs POSIX pseudo-terminals")
    from radareye.hw import dca1000 as dca
    from radareye.hw.emulators import linked_emulators
    from radareye.hw.live import LiveOptions

    cfg = default_config()
    ports = free_udp_port(HOST), free_udp_port(HOST)
    cli, board = linked_emulators(_capture(tmp), BOARD, ports[0], HOST, ports[1], cfg.bytes_per_frame, 0.002)
    board.start()
    cli.start()
    addr = dca.DcaAddress(BOARD, HOST, ports[0], ports[1])
    src = load_source_class("iwr6843")(cfg, LiveOptions(cli.port, addr, data_timeout_s=0.5, rcvbuf_bytes=1 << 20))
    src._emulators = (cli, board)  # stopped by the test
    return src


def _iwr6843_tlv(tmp: Path):
    pytest.importorskip("serial")
    if not hasattr(os, "openpty"):
        pytest.skip("the CLI emulator needs POSIX pseudo-terminals")
    from radareye.hw.emulators import Iwr6843CliEmulator

    stream = fixture_path("uart_tlv/xwr68xx_processed_stream_2019_12_04T21_44_51_663.dat").read_bytes()
    emu = Iwr6843CliEmulator(data_stream=stream).start()
    src = load_source_class("iwr6843-tlv")(default_config(), emu.port, emu.data_port, data_timeout_s=0.5)
    src._emulators = (emu,)
    return src


FACTORIES: dict[str, Callable[[Path], object]] = {
    "replay": _replay,
    "h5": _h5,
    "sim": _sim,
    "iwr6843": _iwr6843,
    "iwr6843-tlv": _iwr6843_tlv,
}


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_registered_source_conforms(name: str, tmp_path: Path) -> None:
    assert name in FACTORIES, f"registered source {name!r} has no conformance factory in this test"
    src = FACTORIES[name](tmp_path)
    try:
        frames = check_source(src, max_frames=4)
        assert len(frames) == 4
    finally:
        for emu in getattr(src, "_emulators", ()):
            emu.stop()
