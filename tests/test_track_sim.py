"""On the simulator's pouring scenes the physics tracker keeps lock where peak picking jumps.

Runs the whole chain the CLI runs (``--source sim`` frames, Hann beamformer, each tracker's default measurement
stage and clutter filter: esprit for physics, the adaptive filter for peak) on the
analytic synthesizer's ``pour-basic-v1`` scene (10 s, 500 frames); truth is the scene's own level.
(``pour-slow-v1`` behaves alike: physics max error 1.6 cm, peak 11.8 cm; left out to keep the test short.)
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")


def _errors(scenario: str) -> dict[str, np.ndarray]:
    from radareye.dsp.types import MountGeometry
    from radareye.pipeline import Pipeline
    from sim.source import SimSource

    src = SimSource(scenario=scenario, synth="analytic")
    meta = src.metadata
    geo = MountGeometry(
        radar_height_m=meta["radar_height_m"],
        container_radius_m=meta["container_radius_m"],
        container_height_m=meta["container_height_m"],
    )
    pipes = {name: Pipeline(src.config, geo, name) for name in ("physics", "peak")}
    levels: dict[str, list[float]] = {name: [] for name in pipes}
    with src:
        for frame in src:
            for name, pipe in pipes.items():
                levels[name].append(pipe.process(frame).level_cm)
        truth = np.array([row.level_cm for row in src.truth])
    return {name: np.abs(np.array(v) - truth) for name, v in levels.items()}


@pytest.mark.slow
def test_physics_keeps_lock_on_a_simulated_pour() -> None:
    err = _errors("pour-basic-v1")
    # an estimate for every frame once the static start has three frames (a first frame whose only echoes
    # inside the container are weak against the rim gives none rather than a made-up level)
    phys = err["physics"][3:]
    assert np.isfinite(phys).all()
    # peak picking jumps to the stream / source container in some frames; physics never leaves the surface
    assert (err["peak"] > 3.0).sum() >= 2
    assert phys.max() < 2.0  # measured 0.38 cm (peak: 8.85 cm)
    assert np.median(phys) < 0.2  # measured 0.061 cm (peak: 0.31 cm)
