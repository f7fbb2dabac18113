"""Physics keeps lock where peak picking jumps: synthetic scenes of closed-form point echoes (device
convention, positive beat frequency) through the real Beamformer, with a strong interferer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radareye.config import default_config
from radareye.constants import C_M_PER_S
from radareye.dsp.types import MountGeometry
from radareye.frame import RadarFrame
from radareye.pipeline import Pipeline

CFG = default_config()
GEO = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10)
#: a deep container (20 cm): room in the range window for an interferer far from the surface
DEEP = MountGeometry(radar_height_m=0.40, container_radius_m=0.04, container_height_m=0.20)
BIN_M = CFG.range_resolution_m


def _echo(range_m: float, angle_rad: float, amplitude: float) -> np.ndarray:
    """r[m, k] = A exp(+j 2 pi f_k (2 R - m d sin(angle)) / c): the IF sample of a point echo at one-way range
    R seen at ``angle`` from boresight on RX m (lambda/2 spacing), written from the FMCW model, not the dsp."""
    f = CFG.freqs_hz[None, :]
    m = np.arange(CFG.num_rx)[:, None]
    d = CFG.wavelength_m / 2
    return amplitude * np.exp(2j * np.pi * f * (2 * range_m - m * d * math.sin(angle_rad)) / C_M_PER_S)


def _scene(
    kind: str, seed: int = 0, n: int = 140, geo: MountGeometry = GEO, burst_above_m: float = 0.08
) -> tuple[list[RadarFrame], np.ndarray, np.ndarray]:
    """Frames, true levels [m] and interferer ranges [m] (NaN when absent). 30 static frames, then the level
    rises 0.3 mm per frame (1.5 cm/s); the interferer is 2.5-3x stronger than the surface."""
    rng = np.random.default_rng(seed)
    levels = np.concatenate([np.full(30, 0.03), 0.03 + np.arange(n - 30) * 3e-4])
    inter = np.full(n, np.nan)
    frames = []
    for t in range(n):
        x = _echo(geo.radar_height_m - levels[t], 0.0, 100.0)
        if kind == "crossing" and 40 <= t < 77:  # an arm sweeping down through the beam at 30 cm/s
            inter[t] = 0.19 + (t - 40) * 0.006
            x = x + _echo(inter[t], 0.15, 250.0)
        if kind == "burst" and 50 <= t < 65:  # something bright above the surface for 0.3 s
            inter[t] = geo.radar_height_m - levels[t] - burst_above_m
            x = x + _echo(inter[t], 0.1, 300.0)
        noise = rng.standard_normal(CFG.frame_shape) + 1j * rng.standard_normal(CFG.frame_shape)
        adc = np.broadcast_to(x, CFG.frame_shape) + 5.0 * noise
        frames.append(RadarFrame(t, t * CFG.frame_period_s, adc.astype(np.complex64)))
    return frames, levels, inter


def _errors_cm(
    tracker: str, frames: list[RadarFrame], levels: np.ndarray, geo: MountGeometry = GEO, **opts: object
) -> np.ndarray:
    pipe = Pipeline(CFG, geo, tracker, tracker_options=opts, measure="none")  # the spectrum trackers' priors
    return np.array([pipe.process(fr).level_cm - levels[fr.index] * 100.0 for fr in frames])


@pytest.mark.parametrize("kind", ["crossing", "burst"])
def test_physics_keeps_lock_where_peak_jumps(kind: str) -> None:
    geo = DEEP
    frames, levels, inter = _scene(kind, geo=geo, burst_above_m=0.11)
    surface = geo.radar_height_m - levels
    # the interferer is clear of the surface: beyond the Hann window's main lobe (+/- 2 bins) and its near
    # sidelobes; closer than that the two echoes are not resolved in range and no spectral tracker can tell
    resolved = np.isfinite(inter) & (np.abs(inter - surface) > 2.5 * BIN_M)
    phys = np.abs(_errors_cm("physics", frames, levels, geo))
    peak = np.abs(_errors_cm("peak", frames, levels, geo))
    assert resolved.sum() >= 8
    # peak picking jumps to the interferer: errors of several cm while it is clear of the surface
    assert np.median(peak[resolved]) > 4.0
    # physics stays on the surface whenever the two echoes are resolved, and everywhere without the interferer
    assert phys[resolved].max() < 0.5
    assert phys[~np.isfinite(inter)].max() < 0.1
    assert (phys > 1.0).sum() < (peak > 1.0).sum()


def test_rate_bound_is_what_keeps_lock_in_the_burst() -> None:
    """Without the max-flow rate bound the path slides along the lobes to the interferer 8 cm away (the
    quantized Q x Q window alone allows 11 cm/s on the default grid); with it, it cannot. The interferer sits
    at the rim's range, where the inside-container window's edge tails would keep it out by themselves: that
    window is off here, so the rate bound alone is what is measured."""
    frames, levels, inter = _scene("burst")
    free = np.abs(_errors_cm("physics", frames, levels, max_flow_ml_per_s=None, inside_container=False))
    bound = np.abs(_errors_cm("physics", frames, levels, inside_container=False))
    on = np.isfinite(inter)
    assert free[on].max() > 4.0
    assert bound[on].max() < 0.5
    # with the window (default), its near-edge tails alone keep the path off the echo at the rim
    window = np.abs(_errors_cm("physics", frames, levels, max_flow_ml_per_s=None))
    assert window[on].max() < 0.5


def test_static_level_accuracy_sub_millimetre() -> None:
    """A static clean surface (integrated SNR ~50 dB): the refined physics level within 0.3 mm of the truth."""
    frames, levels, _ = _scene("none", n=40)
    err = np.abs(_errors_cm("physics", frames, levels))
    assert err.max() < 0.03
    coarse = np.abs(_errors_cm("physics", frames, levels, refine=None))
    assert coarse.max() < CFG.range_resolution_m * 100  # on the grid: within a cell, i.e. far below a bin
