"""RadarConfig against the nine real TI / xwr_raw_ros .cfg files and against bad input."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from radareye.config import parse_cfg, parse_cfg_text
from radareye.constants import C_M_PER_S
from radareye.errors import ConfigError, UnsupportedConfigError
from tests.conftest import FIXTURES, fixture_path

CFG_FILES = [
    "cfg/ti_sdk_3_5_xwr68xx/profile_2d.cfg",
    "cfg/ti_sdk_3_5_xwr68xx/profile_3d.cfg",
    "cfg/ti_sdk_3_5_xwr68xx/profile_2d_bpm.cfg",
    "cfg/ti_sdk_3_5_xwr68xx/profile_advanced_subframe.cfg",
    "cfg/ti_sdk_3_5_xwr68xx/profile_calibration.cfg",
    "cfg/xwr_raw_ros/6843aop_doppler_v0.cfg",
    "cfg/xwr_raw_ros/6843aop_range_v0.cfg",
    "cfg/xwr_raw_ros/6843ods_doppler_v0.cfg",
    "cfg/xwr_raw_ros/6843ods_range_v0.cfg",
]


@pytest.mark.parametrize("rel", CFG_FILES)
def test_real_cfg_parses_and_round_trips(rel: str) -> None:
    cfg = parse_cfg(fixture_path(rel))
    again = parse_cfg_text(cfg.to_cfg())
    assert again == cfg
    assert again.to_cfg() == cfg.to_cfg()
    # every non-waveform command is kept verbatim and in order
    original = [ln.split() for ln in fixture_path(rel).read_text().splitlines() if ln.strip()]
    kept = [ln.split() for ln in cfg.to_cfg().splitlines()]
    assert [t[0] for t in kept] == [t[0] for t in original]
    for o, k in zip(original, kept, strict=True):
        if o[0] in ("guiMonitor", "cfarCfg", "compRangeBiasAndRxChanPhase", "sensorStart", "calibData"):
            assert o == k


def test_profile_2d_derived_values() -> None:
    cfg = parse_cfg(fixture_path("cfg/ti_sdk_3_5_xwr68xx/profile_2d.cfg"))
    lsb_f = 2.7e9 / 2**26
    lsb_s = 2.7e9 * 900 / 2**26 * 1e6
    # quantized to the register LSBs, within half an LSB of what was written
    assert cfg.start_freq_hz / lsb_f == pytest.approx(round(cfg.start_freq_hz / lsb_f), abs=1e-6)
    assert abs(cfg.start_freq_hz - 60e9) <= lsb_f / 2
    assert abs(cfg.slope_hz_per_s - 166e12) <= lsb_s / 2
    assert cfg.slope_hz_per_s / lsb_s == pytest.approx(round(cfg.slope_hz_per_s / lsb_s), abs=1e-6)
    # the TI visualizer's own header comments: 3399.68 MHz useful sweep, 0.044 m range resolution
    assert cfg.sampled_bandwidth_hz / 1e6 == pytest.approx(3399.68, abs=0.5)
    assert cfg.range_resolution_m == pytest.approx(0.044, abs=0.0005)
    # f_k = startFreq + slope * (adcStart + k / fs)
    k = np.arange(256)
    expect = cfg.start_freq_hz + cfg.slope_hz_per_s * (3e-6 + k / 12.5e6)
    np.testing.assert_allclose(cfg.freqs_hz, expect, rtol=0, atol=1e-3)
    assert cfg.max_range_m == pytest.approx(12.5e6 * C_M_PER_S / (2 * cfg.slope_hz_per_s))
    assert cfg.chirps_per_frame == 64 and cfg.num_loops == 32 and cfg.chirps_per_loop == 2
    assert cfg.tx_order == (0, 2)
    assert cfg.rx_channels == (0, 1, 2, 3)
    assert cfg.frame_period_s == pytest.approx(0.1)
    assert cfg.adc.bits == 16 and cfg.adc.is_complex
    assert cfg.iq_order == "QI"  # adcbufCfg -1 0 1 1 1: sampleSwap 1
    assert cfg.bytes_per_frame == 256 * 4 * 64 * 4


def test_3d_and_aop_tx_orders() -> None:
    assert parse_cfg(fixture_path("cfg/ti_sdk_3_5_xwr68xx/profile_3d.cfg")).tx_order == (0, 2, 1)
    aop = parse_cfg(fixture_path("cfg/xwr_raw_ros/6843aop_range_v0.cfg"))
    assert aop.tx_order == (0, 1, 2)
    assert aop.frame_period_s == pytest.approx(0.033333, abs=1e-8)
    assert aop.num_samples == 224


def test_advanced_subframe_parsed_but_reported_unsupported() -> None:
    cfg = parse_cfg(fixture_path("cfg/ti_sdk_3_5_xwr68xx/profile_advanced_subframe.cfg"))
    assert cfg.dfe_output_mode == 3
    assert len(cfg.profiles) == 4
    assert [p.num_adc_samples for p in cfg.profiles] == [128, 256, 256, 512]
    assert any("advanced frame" in f for f in cfg.unsupported_features)
    with pytest.raises(UnsupportedConfigError, match="advanced frame"):
        cfg.require_supported("replay")


def test_bpm_reported_unsupported() -> None:
    cfg = parse_cfg(fixture_path("cfg/ti_sdk_3_5_xwr68xx/profile_2d_bpm.cfg"))
    assert any("BPM" in f for f in cfg.unsupported_features)


def test_default_config_is_the_level_waveform() -> None:
    from radareye.config import default_config

    cfg = default_config()
    assert cfg.frame_shape == (4, 4, 256)
    assert cfg.range_resolution_m == pytest.approx(C_M_PER_S / (2 * 3.6e9), rel=0.01)
    assert cfg.freqs_hz[-1] <= 64e9 and cfg.freqs_hz[0] >= 60e9
    assert not cfg.unsupported_features


GOOD = """\
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 1 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 60 7 3 24 0 0 166 1 256 12500 0 0 158
chirpCfg 0 0 0 0 0 0 0 1
frameCfg 0 0 4 0 20 1 0
lvdsStreamCfg -1 0 1 0
sensorStart
"""


def _bad(old: str, new: str) -> str:
    assert old in GOOD
    return GOOD.replace(old, new)


@pytest.mark.parametrize(
    ("text", "line_no", "field"),
    [
        (_bad("channelCfg 15 1 0", "channelCfg 15 1"), 4, "channelCfg"),
        (_bad("adcCfg 2 1", "adcCfg two 1"), 5, "adcCfg numADCBits"),
        (_bad("profileCfg 0 60 ", "profileCfg 0 65 "), 7, "profileCfg startFreq"),
        (_bad("profileCfg 0 60 ", "profileCfg 0 59.5 "), 7, "profileCfg startFreq"),
        (_bad("256 12500", "256 20000"), 7, "profileCfg digOutSampleRate"),
        (_bad("profileCfg 0 60 7 3 24 ", "profileCfg 0 60 7 3 20 "), 7, "profileCfg rampEndTime"),
        (_bad("chirpCfg 0 0 0 0 0 0 0 1", "chirpCfg 0 0 0 0 0 0 0 4"), 8, "chirpCfg txEnable"),
        (_bad("chirpCfg 0 0 0 0 0 0 0 1", "chirpCfg 0 0 1 0 0 0 0 1"), 8, "chirpCfg profileId"),
        (_bad("frameCfg 0 0 4 0 20 1 0", "frameCfg 0 1 4 0 20 1 0"), 9, "frameCfg chirpEndIdx"),
        (_bad("frameCfg 0 0 4 0 20 1 0", "frameCfg 0 0 255 0 0.5 1 0"), 9, "frameCfg framePeriodicity"),
        (_bad("adcbufCfg -1 0 1 1 1", "adcbufCfg -1 0 2 1 1"), 6, "adcbufCfg sampleSwap"),
        (_bad("frameCfg 0 0 4 0 20 1 0", "frameCfg 0 0 4 0 nan 1 0"), 9, "frameCfg framePeriodicity"),
    ],
)
def test_bad_input_names_line_and_field(text: str, line_no: int, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        parse_cfg_text(text, source="bad.cfg")
    assert err.value.line_no == line_no
    assert err.value.field == field
    assert str(err.value).startswith(f"bad.cfg:{line_no}: {field}:")


@pytest.mark.parametrize("missing", ["channelCfg", "adcCfg", "profileCfg", "chirpCfg", "frameCfg"])
def test_missing_required_command(missing: str) -> None:
    text = "\n".join(ln for ln in GOOD.splitlines() if not ln.startswith(missing))
    with pytest.raises(ConfigError, match=f"{missing}: missing required command"):
        parse_cfg_text(text, source="m.cfg")


def test_tabs_comments_and_trailing_blanks() -> None:
    text = "% comment\n\n" + GOOD.replace("channelCfg 15 1 0", "channelCfg\t15\t1 0   ").replace("\n", "  \n")
    cfg = parse_cfg_text(text)
    assert cfg.rx_channels == (0, 1, 2, 3)
    assert cfg.lines[0].is_comment


def test_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        parse_cfg(tmp_path / "nope.cfg")
    empty = tmp_path / "empty.cfg"
    empty.write_text("")
    with pytest.raises(ConfigError, match="empty"):
        parse_cfg(empty)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "radareye.cli.main", *args], capture_output=True, text=True, timeout=60
    )


def test_cli_info_all_real_cfgs() -> None:
    if not FIXTURES.exists():
        pytest.skip(f"fixtures folder not found: {FIXTURES}")
    for rel in CFG_FILES:
        res = _cli("info", "--cfg", str(FIXTURES / rel))
        assert res.returncode == 0, res.stderr
        assert "range resolution" in res.stdout
    res = _cli("info", "--json", "--cfg", str(FIXTURES / CFG_FILES[0]))
    import json

    data = json.loads(res.stdout)
    assert data["frame_shape"] == [64, 4, 256]
    assert math.isclose(data["frame_rate_hz"], 10.0)


def test_cli_info_broken_cfg_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "broken.cfg"
    bad.write_text(_bad("profileCfg 0 60 ", "profileCfg 0 66 "))
    res = _cli("info", "--cfg", str(bad))
    assert res.returncode != 0
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert f"{bad}:7:" in lines[0] and "startFreq" in lines[0]
    assert "Traceback" not in res.stderr
