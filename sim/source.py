"""The ``sim`` frame source: a scenario's MuJoCo pouring scene through an echo synthesizer, streamed.

``SimSource(scenario, synth, seed)`` yields exactly the frames ``radareye simulate`` writes for the same
scenario, synthesizer, seed and waveform (the command writes what this source yields). Besides the frame
contract it exposes the ground truth (``truth``: one :class:`sim.capture.TruthRow` per frame yielded so far,
``last_state``: the :class:`sim.state.SceneState` of the last frame) and the mount geometry
(``radar_height_m``, ``container_radius_m`` and ``metadata``, the content of the capture's scene.json), so
``radareye track --source sim`` needs no ``--radar-height``.

Randomness: the scene is seeded with ``seed``; the synthesizer's fading and receiver noise draw from
``numpy.random.default_rng([seed, SYNTH_STREAM])``, one generator for the whole run, frames in order.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from radareye.config import RadarConfig, default_config, parse_cfg
from radareye.errors import SourceError
from radareye.frame import RadarFrame
from sim.capture import TruthRow, package_versions
from sim.echo.base import SYNTHESIZERS, load_synthesizer

DEFAULT_SCENARIO = "pour-basic-v1"
#: Second word of the synthesizer's seed sequence (keeps its stream apart from the scene's).
SYNTH_STREAM = 0x5EED


def array_plane_mount(radar: Any) -> dict[str, float]:
    """The mount fields of :class:`radareye.dsp.types.MountGeometry` for a scenario's radar pose.

    The pipeline's geometry lives in the array plane (radar x, along the RX line = world x, and the
    boresight): ``lateral_offset_m`` is signed, the container axis relative to the radar along +x, i.e.
    ``-offset_x_m`` (the radar sits at the target + offset). The scenario's ``tilt_deg`` turns the boresight
    about the radar's x axis, out of the array plane: a 1-D array does not see it in angle, so the in-plane
    ``tilt_rad`` is 0 (the specular surface path still runs vertically; its range is unchanged).
    """
    return {"lateral_offset_m": -float(radar.offset_x_m), "tilt_rad": 0.0}


class SimSource:
    """Simulated frames of a scenario (see the module docstring).

    Args:
        scenario: a registered scenario id (``sim.scenario.list_scenarios()``) or a .toml path.
        synth: synthesizer name in :data:`sim.echo.base.SYNTHESIZERS` (``analytic`` default, ``sionna``).
        seed: scene + synthesis seed (default: the scenario's own seed).
        frames: number of frames (default: the scenario's duration at the waveform's frame rate).
        config: the waveform (default :func:`radareye.config.default_config`).
        synth_options: keyword options of the synthesizer class.
    """

    def __init__(
        self,
        scenario: str | Path = DEFAULT_SCENARIO,
        synth: str = "analytic",
        seed: int | None = None,
        frames: int | None = None,
        config: RadarConfig | None = None,
        synth_options: Mapping[str, Any] | None = None,
    ) -> None:
        from sim.scenario import load_scenario
        from sim.scene import PourScene

        self.config = config if config is not None else default_config()
        self.config.require_supported("the simulator")
        self.scenario = load_scenario(scenario)
        self.seed = int(self.scenario.seed if seed is None else seed)
        if frames is not None and frames < 1:
            raise SourceError(f"--frames must be >= 1, got {frames}")
        period = self.config.frame_period_s
        if not (math.isfinite(period) and period > 0):
            raise SourceError(f"{self.config.source}: the waveform has no frame period (frameCfg)")
        self.num_frames = int(frames) if frames is not None else int(round(self.scenario.duration_s / period))
        self.synth_name = synth
        try:
            cls = load_synthesizer(synth)
        except KeyError as exc:
            raise SourceError(str(exc.args[0])) from None
        self.synthesizer = cls(self.config, **dict(synth_options or {}))
        self.scene = PourScene(self.scenario, self.seed)
        self.radar_height_m = float(self.scene.radar_height_m)
        self.container_radius_m = float(self.scene.container_radius_m)
        self.truth: list[TruthRow] = []
        self.last_state = None
        self._closed = False
        r = self.scenario.radar
        self.metadata: dict[str, Any] = {
            "radar_height_m": self.radar_height_m,
            "container_radius_m": self.container_radius_m,
            "container_height_m": float(self.scenario.target.inner_height_m),
            **array_plane_mount(r),
            "scenario": self.scenario.id,
            "seed": self.seed,
            "synth": synth,
            "liquid": self.scenario.liquid,
            "frames_planned": self.num_frames,
        }

    # ---- CLI ----------------------------------------------------------------------------------------
    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        g = parser.add_argument_group("sim source")
        g.add_argument(
            "--scenario", default=DEFAULT_SCENARIO, help=f"scenario id or .toml (default {DEFAULT_SCENARIO})"
        )
        g.add_argument("--synth", default="analytic", choices=list(SYNTHESIZERS), help="echo synthesizer")
        g.add_argument("--seed", type=int, help="scene and synthesis seed (default: the scenario's)")
        g.add_argument("--frames", type=int, metavar="N", help="frames to simulate (default: the whole scenario)")
        g.add_argument("--sim-cfg", metavar="CFG", help="waveform .cfg (default: radareye/data/iwr6843_level.cfg)")

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> SimSource:
        cfg_path = getattr(args, "sim_cfg", None)
        cfg = parse_cfg(cfg_path) if cfg_path else None
        return cls(
            scenario=getattr(args, "scenario", DEFAULT_SCENARIO),
            synth=getattr(args, "synth", "analytic"),
            seed=getattr(args, "seed", None),
            frames=getattr(args, "frames", None),
            config=cfg,
        )

    # ---- frames -------------------------------------------------------------------------------------
    def __len__(self) -> int:
        return self.num_frames

    def __iter__(self) -> Iterator[RadarFrame]:
        if self._closed:
            raise SourceError("SimSource is closed")
        self.truth = []
        rng = np.random.default_rng([self.seed, SYNTH_STREAM])
        states = self.scene.states(frame_period_s=self.config.frame_period_s, n_frames=self.num_frames)
        for state in states:
            if self._closed:
                return
            adc = self.synthesizer.frame(state, rng)
            self.last_state = state
            t = state.truth
            self.truth.append(TruthRow(state.frame, state.time_s, t.level_cm, t.volume_ml, t.pouring))
            yield RadarFrame(index=state.frame, time_s=state.time_s, adc=adc)

    def capture_metadata(self) -> dict[str, Any]:
        """scene.json content for a capture of this source (metadata + package versions)."""
        return {**self.metadata, "versions": package_versions()}

    def close(self) -> None:
        self._closed = True

    def __enter__(self) -> SimSource:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None):
        self.close()
