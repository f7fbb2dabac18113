"""The `radareye track` contract: CSV header, one row per frame in order, empty level where none, stderr only
for progress, scene.json mount, clear errors."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from radareye.cli.main import main
from radareye.config import default_config
from radareye.constants import C_M_PER_S
from radareye.io.replay import encode_frame

RADAR_HEIGHT_M = 0.30
N_FRAMES = 30
ZERO_FRAME = 12  # all-zero ADC: no estimate possible
LOST_FRAME = 20  # flagged in frames.csv as having lost bytes


def _true_level_cm(k: int) -> float:
    return 3.0 + 0.02 * k  # rises 0.2 mm per frame (1 cm/s at 50 Hz)


def _write_capture(d: Path, scene: bool = True) -> Path:
    """A closed-form point echo from the surface straight below (device convention: positive beat frequency,
    r[m, k] = A exp(+j 2 pi f_k 2 R / c)), in white noise, written with the real DCA1000 encoder."""
    cfg = default_config()
    f = cfg.freqs_hz
    rng = np.random.default_rng(7)
    d.mkdir(parents=True, exist_ok=True)
    with open(d / "capture.bin", "wb") as fh:
        for k in range(N_FRAMES):
            r_m = RADAR_HEIGHT_M - _true_level_cm(k) / 100.0
            x = 300.0 * np.exp(2j * np.pi * f * 2 * r_m / C_M_PER_S)
            noise = rng.standard_normal(cfg.frame_shape) + 1j * rng.standard_normal(cfg.frame_shape)
            adc = np.broadcast_to(x, cfg.frame_shape) + 5.0 * noise
            if k == ZERO_FRAME:
                adc = np.zeros(cfg.frame_shape, np.complex64)
            fh.write(encode_frame(adc, cfg.iq_order))
    (d / "capture.cfg").write_text(cfg.to_cfg())
    (d / "frames.csv").write_text(f"frame,host_time_s,lost_bytes\n{LOST_FRAME},,512\n")
    if scene:
        (d / "scene.json").write_text(json.dumps({"radar_height_m": RADAR_HEIGHT_M, "container_radius_m": 0.04}))
    return d


def _rows(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text)))


@pytest.mark.parametrize("tracker", ["physics", "peak", "smooth", "kalman"])
def test_track_csv_contract(tmp_path: Path, capsys: pytest.CaptureFixture[str], tracker: str) -> None:
    cap = _write_capture(tmp_path / "cap", scene=False)
    rc = main(
        [
            "track",
            "--source",
            "replay",
            "--adc",
            str(cap / "capture.bin"),
            "--cfg",
            str(cap / "capture.cfg"),
            "--radar-height",
            str(RADAR_HEIGHT_M),
            "--container-radius",
            "0.04",
            "--tracker",
            tracker,
        ]
    )
    out, err = capsys.readouterr()
    assert rc == 0
    rows = _rows(out)
    assert rows[0] == ["frame", "time_s", "level_cm"]
    body = rows[1:]
    assert len(body) == N_FRAMES
    assert [int(r[0]) for r in body] == list(range(N_FRAMES))
    period = default_config().frame_period_s
    assert [float(r[1]) for r in body] == pytest.approx([k * period for k in range(N_FRAMES)], abs=1e-6)
    assert body[LOST_FRAME][2] == ""  # lost bytes: no estimate
    assert body[ZERO_FRAME][2] == ""  # nothing measurable: no estimate
    assert f"{N_FRAMES} frames" in err and "2 without an estimate" in err  # the summary is on stderr ...
    assert "radareye track" not in out  # ... and never in the CSV
    for k, r in enumerate(body):
        if k in (LOST_FRAME, ZERO_FRAME):
            continue
        # a clean single echo: every tracker is within 2 mm (independent truth: the closed-form echo's range)
        assert float(r[2]) == pytest.approx(_true_level_cm(k), abs=0.2), (tracker, k, r)


def test_track_takes_mount_from_scene_json_and_writes_output(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cap = _write_capture(tmp_path / "cap", scene=True)
    out_csv = tmp_path / "out" / "levels.csv"
    rc = main(["track", "--adc", str(cap), "--output", str(out_csv), "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0 and out == "" and err == ""
    rows = _rows(out_csv.read_text())
    assert rows[0] == ["frame", "time_s", "level_cm"] and len(rows) == N_FRAMES + 1
    assert float(rows[5][2]) == pytest.approx(_true_level_cm(4), abs=0.2)


def test_track_without_radar_height_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cap = _write_capture(tmp_path / "cap", scene=False)
    rc = main(["track", "--adc", str(cap)])
    out, err = capsys.readouterr()
    assert rc == 2
    assert "--radar-height" in err and "scene.json" in err and "Traceback" not in err
    assert out == ""


def test_track_bad_capture_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(
        ["track", "--adc", str(tmp_path / "nope.bin"), "--cfg", str(tmp_path / "nope.cfg"), "--radar-height", "0.3"]
    )
    _, err = capsys.readouterr()
    assert rc == 2 and "nope" in err


def test_track_unknown_source_lists_the_known(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["track", "--source", "nosuch", "--radar-height", "0.3"])
    _, err = capsys.readouterr()
    assert "replay" in err


def test_track_help_lists_the_sources_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["track", "--source", "replay", "--help"])
    out, _ = capsys.readouterr()
    assert exc.value.code == 0 and "--adc" in out and "--radar-height" in out


def test_track_tracker_option_reaches_the_tracker(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from radareye.dsp.beamform import default_grid
    from radareye.dsp.types import MountGeometry

    cap = _write_capture(tmp_path / "cap", scene=True)
    # the spectrum path (--measure none): the tracker's own sub-bin refinement is what the option switches off
    assert main(["track", "--adc", str(cap), "-q", "--measure", "none", "--tracker-option", "refine=null"]) == 0
    rows = _rows(capsys.readouterr().out)[1:]
    ranges = np.array([RADAR_HEIGHT_M - float(r[2]) / 100.0 for r in rows if r[2]])
    grid = default_grid(default_config(), MountGeometry(RADAR_HEIGHT_M, 0.04))
    # without refinement every level is a grid cell's range
    dist = np.abs(ranges[:, None] - grid.ranges_m[None, :]).min(axis=1)
    assert dist.max() < 1e-6
    assert main(["track", "--adc", str(cap), "-q", "--measure", "none"]) == 0  # with it (default) they are not
    rows = _rows(capsys.readouterr().out)[1:]
    ranges = np.array([RADAR_HEIGHT_M - float(r[2]) / 100.0 for r in rows if r[2]])
    assert np.abs(ranges[:, None] - grid.ranges_m[None, :]).min(axis=1).max() > 1e-5
    assert main(["track", "--adc", str(cap), "-q", "--tracker-option", "no_such_option=1"]) == 2
    assert "no_such_option" in capsys.readouterr().err


def test_track_with_a_measurement_stage(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cap = _write_capture(tmp_path / "cap", scene=True)
    assert main(["track", "--adc", str(cap), "-q", "--measure", "zoom"]) == 0
    body = _rows(capsys.readouterr().out)[1:]
    assert [int(r[0]) for r in body] == list(range(N_FRAMES))
    assert body[ZERO_FRAME][2] == "" and body[LOST_FRAME][2] == ""
    assert float(body[25][2]) == pytest.approx(_true_level_cm(25), abs=0.2)
    assert main(["track", "--adc", str(cap), "-q", "--measure", "nosuch"]) == 2
    assert "nosuch" in capsys.readouterr().err
