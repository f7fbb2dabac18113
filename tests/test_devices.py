"""Other boards: 77 GHz parts parse with their own frequency scale, limits and LVDS lanes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from radareye.config import parse_cfg_text
from radareye.devices import DEVICES, get_device
from radareye.errors import ConfigError
from radareye.io.replay import ReplaySource, encode_frame

CFG_77 = """\
dfeDataOutputMode 1
channelCfg 15 {tx} 0
adcCfg 2 1
adcbufCfg -1 0 1 1 1
profileCfg 0 77 7 6 60 0 0 60 1 256 {fs} 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
frameCfg 0 0 8 0 40 1 0
"""


def test_77ghz_inferred_and_quantized_with_its_scale() -> None:
    cfg = parse_cfg_text(CFG_77.format(tx=1, fs=5000))
    assert cfg.device_name == "iwr1843"
    lsb_f = 3.6e9 / 2**26  # 53.64 Hz
    lsb_s = 3.6e9 * 900 / 2**26 * 1e6  # 48.28 kHz/us
    assert cfg.start_freq_hz / lsb_f == pytest.approx(round(cfg.start_freq_hz / lsb_f), abs=1e-6)
    assert abs(cfg.slope_hz_per_s - 60e12) <= lsb_s / 2
    assert cfg.slope_hz_per_s / lsb_s == pytest.approx(round(cfg.slope_hz_per_s / lsb_s), abs=1e-6)
    assert parse_cfg_text(cfg.to_cfg()) == cfg


def test_device_limits() -> None:
    with pytest.raises(ConfigError, match="iwr1642 lacks"):
        parse_cfg_text(CFG_77.format(tx=7, fs=5000), device="iwr1642")
    with pytest.raises(ConfigError, match="above the iwr1642 limit"):
        parse_cfg_text(CFG_77.format(tx=1, fs=10000), device="iwr1642")
    with pytest.raises(ConfigError, match="outside the iwr6843 band"):
        parse_cfg_text(CFG_77.format(tx=1, fs=5000), device="iwr6843")
    with pytest.raises(ConfigError, match="unknown device"):
        parse_cfg_text(CFG_77.format(tx=1, fs=5000), device="awr9999")
    assert get_device("IWR-1443").lvds_lanes == 4
    assert {d.freq_scale_hz for d in DEVICES.values()} == {2.7e9, 3.6e9}


def test_xwr1443_replays_four_lane_layout(tmp_path: Path) -> None:
    cfg = parse_cfg_text(CFG_77.format(tx=1, fs=5000), device="iwr1443")
    rng = np.random.default_rng(0)
    adc = (rng.integers(-500, 500, cfg.frame_shape) + 1j * rng.integers(-500, 500, cfg.frame_shape)).astype(
        np.complex64
    )
    # literal 4-lane writer: per sample, X0 of RX0..RX3 then X1 of RX0..RX3 (X0 = Q with sampleSwap 1)
    words = []
    for c in range(cfg.chirps_per_frame):
        for k in range(cfg.num_samples):
            words += [adc[c, r, k].imag for r in range(4)] + [adc[c, r, k].real for r in range(4)]
    path = tmp_path / "c.bin"
    path.write_bytes(np.asarray(words, dtype="<i2").tobytes())
    src = ReplaySource(path, cfg)
    assert src.layout == "4lane"
    np.testing.assert_array_equal(src.frame(0).adc, adc)
    assert encode_frame(adc, "QI", "4lane") == path.read_bytes()
