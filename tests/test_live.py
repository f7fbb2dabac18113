"""The live view renders real frames headless (Agg) into PNGs that are not blank."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from radareye.config import default_config
from radareye.constants import C_M_PER_S
from radareye.io.replay import encode_frame

pytest.importorskip("matplotlib", reason="matplotlib (extra 'plots') is not installed")


def _write_capture(d: Path, ranges_m: list[float]) -> None:
    """Closed-form point echoes (positive beat), one range per frame, plus a little noise."""
    cfg = default_config()
    f = cfg.freqs_hz[None, None, :]
    m = np.arange(cfg.num_rx)[None, :, None]
    spacing = C_M_PER_S / cfg.center_freq_hz / 2
    rng = np.random.default_rng(0)
    frames = []
    for r in ranges_m:
        phase = 2 * np.pi * f * (2 * r / C_M_PER_S - m * spacing * np.sin(0.05) / C_M_PER_S)
        adc = 2000 * np.exp(1j * phase) * np.ones((cfg.chirps_per_frame, 1, 1))
        adc = adc + rng.normal(0, 20, adc.shape) + 1j * rng.normal(0, 20, adc.shape)
        frames.append(encode_frame(adc.astype(np.complex64), cfg.iq_order))
    (d / "capture.cfg").write_text(cfg.to_cfg())
    (d / "capture.bin").write_bytes(b"".join(frames))


def test_live_headless_png(tmp_path: Path) -> None:
    from matplotlib.image import imread

    _write_capture(tmp_path, [0.26, 0.259, 0.258, 0.257])
    out = tmp_path / "png"
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "radareye.cli.main",
            "live",
            "--source",
            "replay",
            "--adc",
            str(tmp_path),
            "--radar-height",
            "0.30",
            "--tracker",
            "peak",
            "--save-png",
            str(out),
            "--frames",
            "3",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env={"MPLBACKEND": "Agg", "PATH": "/usr/bin:/bin"},
    )
    assert res.returncode == 0, res.stderr
    pngs = sorted(out.glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]
    img = imread(pngs[-1])[..., :3]
    assert img.std() > 0.05  # not a blank canvas
    colours = np.unique((img * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) > 50  # the spectrum image, lines and text, not a flat fill
    # the spectrum panel (left third) holds the bright echo: some strongly yellow pixels (viridis maximum)
    left = img[:, : img.shape[1] // 3]
    assert ((left[..., 0] > 0.8) & (left[..., 1] > 0.8) & (left[..., 2] < 0.3)).sum() > 20
