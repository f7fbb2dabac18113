"""The contract between scene geometry and ADC synthesis.

A synthesizer turns a :class:`sim.state.SceneState` into :class:`Echoes` (a list of propagation paths),
and :func:`sim.echo.adc.adc_from_echoes` turns echoes into the raw ADC frame the IWR6843 records. Both the
analytic and the sionna-rt synthesizers produce ``Echoes``, so everything after the path list (antenna
array phases with the wideband term, IF filter, noise, quantization) is shared.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from radareye.config import RadarConfig
from sim.state import SceneState


@dataclass(frozen=True)
class Echoes:
    """Propagation paths from the TX antenna back to the receive array.

    Attributes:
        delay_s: float64 [P], round-trip delay referenced to the array's phase centre (RX0) [s].
        amplitude: complex128 [P], received voltage relative to the transmitted one at the centre
            frequency for isotropic antennas (reflection, spreading, roughness included); the TX/RX element
            patterns are applied from ``direction`` by :class:`sim.echo.adc.AdcSynthesis`.
        direction: float64 [P, 3], unit vectors in the radar frame pointing from the radar towards where
            each path arrives from (x along the array, z the boresight).
        velocity_m_per_s: float64 [P], rate of change of the one-way path length (half the round-trip
            rate) [m/s]; moves the path between chirps of a frame.
        label: str [P], what each path is (``surface``, ``bottom``, ``rim``, ``gripper``, ``stream``, ...).
    """

    delay_s: np.ndarray
    amplitude: np.ndarray
    direction: np.ndarray
    velocity_m_per_s: np.ndarray
    label: np.ndarray

    def __len__(self) -> int:
        return int(self.delay_s.shape[0])

    @staticmethod
    def concat(parts: list[Echoes]) -> Echoes:
        parts = [p for p in parts if len(p)]
        if not parts:
            return Echoes(np.zeros(0), np.zeros(0, complex), np.zeros((0, 3)), np.zeros(0), np.zeros(0, str))
        return Echoes(
            np.concatenate([p.delay_s for p in parts]),
            np.concatenate([p.amplitude for p in parts]),
            np.concatenate([p.direction for p in parts]),
            np.concatenate([p.velocity_m_per_s for p in parts]),
            np.concatenate([p.label.astype(object) for p in parts]),
        )


class Synthesizer(Protocol):
    """Scene -> ADC. ``frame(state)`` returns complex64 [chirps, rx, samples] in ADC counts."""

    config: RadarConfig

    def echoes(self, state: SceneState) -> Echoes: ...

    def frame(self, state: SceneState, rng: np.random.Generator) -> np.ndarray: ...


SYNTHESIZERS: dict[str, str] = {
    "analytic": "sim.echo.analytic:AnalyticSynthesizer",
    "sionna": "sim.echo.sionna_rt:SionnaSynthesizer",
}


def load_synthesizer(name: str) -> type:
    """Import and return the synthesizer class registered as ``name`` (lazy: sionna only when asked)."""
    try:
        target = SYNTHESIZERS[name]
    except KeyError:
        raise KeyError(f"unknown synthesizer {name!r}; known: {', '.join(SYNTHESIZERS)}") from None
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)
