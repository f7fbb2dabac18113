"""`radareye track --source iwr6843-tlv`: range-only levels from the demo's data port (real TLV recording)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import pytest

pytest.importorskip("serial", reason="pyserial (extra 'hardware') is not installed")

from radareye.cli.main import main  # noqa: E402
from radareye.hw.emulators.iwr6843_cli import Iwr6843CliEmulator  # noqa: E402
from tests.conftest import fixture_path  # noqa: E402

CFG = Path(__file__).resolve().parents[1] / "radareye" / "data" / "iwr6843_level.cfg"


def test_track_tlv_range_only(capsys: pytest.CaptureFixture[str]) -> None:
    from radareye.config import parse_cfg
    from radareye.hw import tlv

    stream = fixture_path("uart_tlv/xwr68xx_processed_stream_2019_12_04T21_44_51_663.dat").read_bytes()
    ref = list(tlv.parse_stream(stream))
    cfg = parse_cfg(CFG)
    with Iwr6843CliEmulator(data_stream=stream) as emu:
        rc = main(
            [
                "track",
                "--source",
                "iwr6843-tlv",
                "--cli-port",
                emu.port,
                "--data-serial",
                emu.data_port,
                "--cfg",
                str(CFG),
                "--radar-height",
                "3.0",
                "--data-timeout",
                "0.5",
                "--quiet",
            ]
        )
    assert rc == 0
    rows = list(csv.reader(io.StringIO(capsys.readouterr().out)))
    assert rows[0] == ["frame", "time_s", "level_cm"]
    assert len(rows) - 1 == len(ref) == 101
    # frame 209's profile peaks at bin 58 (fixtures README): the level is the radar height minus that range,
    # refined by a parabola through bins 57..59 (computed here from the fixture's values)
    p = ref[0].range_profile_db
    vertex = 58 + 0.5 * (p[57] - p[59]) / (p[57] - 2 * p[58] + p[59])
    spacing_m = 299792458.0 * cfg.sample_rate_hz / (2 * cfg.slope_hz_per_s * 256)
    assert math.isclose(float(rows[1][2]), (3.0 - vertex * spacing_m) * 100, abs_tol=1e-3)
