"""Emulators of the IWR6843 demo CLI (pseudo-terminal) and the DCA1000 (loopback UDP) for tests and demos.

``python -m radareye.hw.emulators both --capture DIR`` runs both, linked (``sensorStart`` on the CLI starts
the DCA1000's stream of ``DIR/capture.bin``), and prints the CLI port to pass as ``--cli-port``.
"""

from __future__ import annotations

from pathlib import Path

from radareye.hw.emulators.dca1000 import Dca1000Emulator
from radareye.hw.emulators.iwr6843_cli import Iwr6843CliEmulator

__all__ = ["Dca1000Emulator", "Iwr6843CliEmulator", "linked_emulators"]


def linked_emulators(
    capture: bytes | str | Path,
    dca_ip: str,
    config_port: int,
    host_ip: str,
    data_port: int,
    frame_bytes: int = 0,
    frame_period_s: float = 0.0,
    cli_kwargs: dict | None = None,
    **dca_kwargs: object,
) -> tuple[Iwr6843CliEmulator, Dca1000Emulator]:
    """A CLI emulator and a DCA1000 emulator whose stream follows the CLI's sensorStart/sensorStop.

    Neither is started: use both as context managers (DCA first) or call ``start()``.
    """
    data = capture if isinstance(capture, bytes) else Path(capture).read_bytes()
    board = Dca1000Emulator(data, dca_ip, config_port, host_ip, data_port, frame_bytes, frame_period_s, **dca_kwargs)  # type: ignore[arg-type]
    kw = dict(cli_kwargs or {})
    if board.sensor_running:
        kw.setdefault("streaming", True)
    cli = Iwr6843CliEmulator(on_sensor_start=board.sensor_started, on_sensor_stop=board.sensor_stopped, **kw)
    return cli, board
