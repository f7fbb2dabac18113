"""Physical and device constants: the single source of truth for the whole project.

Every module that needs the speed of light, a device frequency scale or a register LSB imports it from here.
"""

from __future__ import annotations

#: Speed of light in vacuum [m/s] (exact, SI definition).
C_M_PER_S: float = 299_792_458.0

#: Standard gravity [m/s^2], used by the fluid model.
G_M_PER_S2: float = 9.80665

#: Frequency scale of the 60 GHz mmWave family (xWR68xx) [Hz]: the synthesizer's register unit.
FREQ_SCALE_60GHZ_HZ: float = 2.7e9
#: Frequency scale of the 77 GHz family (xWR14xx/16xx/18xx) [Hz].
FREQ_SCALE_77GHZ_HZ: float = 3.6e9

#: Width of the frequency and slope registers: values are multiples of scale / 2**26.
FREQ_REG_BITS: int = 26


def start_freq_lsb_hz(freq_scale_hz: float) -> float:
    """Start-frequency register LSB [Hz]: 2.7e9 / 2**26 = 40.23 Hz on 60 GHz parts."""
    return freq_scale_hz / 2**FREQ_REG_BITS


def slope_lsb_hz_per_s(freq_scale_hz: float) -> float:
    """Slope register LSB [Hz/s]: 2.7e9 * 900 / 2**26 Hz/us = 36.2 kHz/us on 60 GHz parts."""
    return freq_scale_hz * 900.0 / 2**FREQ_REG_BITS * 1e6


#: Timing register LSB [s]: idle, ADC start, ramp end and TX start times are multiples of 10 ns.
TIME_LSB_S: float = 10e-9

#: Bytes per complex 16-bit ADC sample (I and Q, int16 each).
BYTES_PER_COMPLEX_SAMPLE: int = 4

#: DCA1000 defaults (TI's): board and host addresses, UDP ports.
DCA_DEFAULT_IP: str = "192.168.33.180"
DCA_DEFAULT_HOST_IP: str = "192.168.33.30"
DCA_DEFAULT_CONFIG_PORT: int = 4096
DCA_DEFAULT_DATA_PORT: int = 4098
