"""Device table of the TI mmWave parts whose configs and captures the project reads.

Each entry states what validation and raw-data reading need: RF band, the synthesizer's frequency scale
(which sets the start-frequency and slope LSBs), the maximum complex sample rate, the antenna counts and the
LVDS lane count the DCA1000 sees.
"""

from __future__ import annotations

from dataclasses import dataclass

from radareye.constants import FREQ_SCALE_60GHZ_HZ, FREQ_SCALE_77GHZ_HZ


@dataclass(frozen=True)
class DeviceSpec:
    """Static facts of one mmWave part."""

    name: str
    band_min_hz: float
    band_max_hz: float
    freq_scale_hz: float
    max_sample_rate_hz: float  # complex 1x output
    num_tx: int
    num_rx: int
    lvds_lanes: int
    description: str


DEVICES: dict[str, DeviceSpec] = {
    spec.name: spec
    for spec in (
        DeviceSpec("iwr6843", 60e9, 64e9, FREQ_SCALE_60GHZ_HZ, 12.5e6, 3, 4, 2, "IWR6843 ISK (60-64 GHz)"),
        DeviceSpec("iwr6843aop", 60e9, 64e9, FREQ_SCALE_60GHZ_HZ, 12.5e6, 3, 4, 2, "IWR6843 AoP"),
        DeviceSpec("iwr6843ods", 60e9, 64e9, FREQ_SCALE_60GHZ_HZ, 12.5e6, 3, 4, 2, "IWR6843 ISK-ODS"),
        DeviceSpec("iwr1443", 76e9, 81e9, FREQ_SCALE_77GHZ_HZ, 18.75e6, 3, 4, 4, "xWR1443 (76-81 GHz, 4 LVDS lanes)"),
        DeviceSpec("iwr1642", 76e9, 81e9, FREQ_SCALE_77GHZ_HZ, 6.25e6, 2, 4, 2, "xWR1642 (76-81 GHz)"),
        DeviceSpec("iwr1843", 76e9, 81e9, FREQ_SCALE_77GHZ_HZ, 12.5e6, 3, 4, 2, "xWR1843 (76-81 GHz)"),
    )
}

DEFAULT_DEVICE = "iwr6843"


def get_device(name: str) -> DeviceSpec:
    """Look a device up by name (case-insensitive); unknown names raise ``KeyError`` listing the known."""
    key = name.lower().replace("-", "").replace("_", "")
    for spec in DEVICES.values():
        if spec.name == key:
            return spec
    raise KeyError(f"unknown device {name!r}; known: {', '.join(DEVICES)}")


def infer_device(start_freq_ghz: float) -> DeviceSpec:
    """Guess the device family from a profile's start frequency.

    60-64 GHz is unambiguous (IWR6843 family). In 76-81 GHz the parts differ in lanes and sample rates,
    so the IWR1843 is assumed; pass ``--device`` for an xWR1443 or xWR1642 capture.
    """
    if start_freq_ghz < 70.0:
        return DEVICES["iwr6843"]
    return DEVICES["iwr1843"]
