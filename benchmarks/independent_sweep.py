"""Pouring accuracy on captures of the independent synthesizer, through the track contract's geometry.

``python -m benchmarks.independent_sweep [--options JSON] [--out DIR]`` writes 21 captures of
``tests/independent_synth.py`` (no code shared with ``sim/`` or ``radareye``: the acceptance tests' scenes plus
interferers at other angles and strengths, receiver noise, roughness, a stronger stream, a lateral offset, DC
and IQ imbalance, another mount, a fast and a partial pour), runs the default pipeline on each with only the
radar height and the container radius known (the ``radareye track`` contract), and prints the pouring-frame
median / p95 / max |error| [cm] per capture and their summary. ``--options`` are keyword arguments of
:class:`radareye.pipeline.Pipeline` as JSON (e.g. ``'{"measure": "none"}'`` for the spectrum path,
``'{"driver_options": {"level_filter": false}}'``). Two worker processes, one BLAS thread each.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import zlib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def _captures() -> dict[str, tuple[Any, Any]]:
    """name -> (builder of (level_cm, pouring), Scene)."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from tests import independent_synth as synth
    from tests.test_acceptance_accuracy import CAPTURES

    scene = synth.Scene

    def pour() -> tuple[np.ndarray, np.ndarray]:
        return synth.static_then_fill(15, 175, 100, 0.0, 7.0)

    extra = {
        "pour-0db-0deg": (pour, scene(interferer_db=0.0, interferer_angle_rad=0.0)),
        "pour-6db-5deg": (pour, scene(interferer_db=6.0, interferer_angle_rad=math.radians(5.0))),
        "pour-noint": (pour, scene(interferer_db=None)),
        "pour-noise100": (pour, scene(interferer_db=0.0, noise_std=100.0)),
        "pour-rough6": (pour, scene(interferer_db=0.0, roughness_loss_db=6.0)),
        "pour-stream3x": (pour, scene(interferer_db=0.0, stream_rel=0.24)),
        "pour-offset2cm": (pour, scene(interferer_db=0.0, lateral_offset_m=0.02)),
        "pour-dc-iq": (
            pour,
            scene(interferer_db=0.0, dc_offset_counts=200 + 100j, iq_gain_ratio=1.1, iq_phase_error_deg=5.0),
        ),
        "pour-h40-r3": (pour, scene(interferer_db=6.0, radar_height_m=0.40, container_radius_m=0.03)),
        "pour-fast": (lambda: synth.static_then_fill(15, 60, 100, 0.0, 7.0), scene(interferer_db=0.0)),
        "pour-partial": (lambda: synth.static_then_fill(15, 100, 100, 3.0, 6.0), scene(interferer_db=6.0)),
    }
    return {**CAPTURES, **extra}


def _run_one(args: tuple[str, str, dict]) -> tuple[str, dict, dict]:
    """Write capture ``name`` under ``root`` (once) and run the pipeline on it; (name, pouring stats, all)."""
    name, root, options = args
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from radareye.dsp.types import MountGeometry
    from radareye.io.replay import ReplaySource
    from radareye.pipeline import Pipeline
    from tests import independent_synth as synth
    from tests.test_acceptance_accuracy import CFG_TEXT

    build, scene = _captures()[name]
    d = Path(root) / name
    if not (d / "truth.csv").exists():
        level, pouring = build()
        synth.write_capture(d, CFG_TEXT, level, pouring, scene, seed=zlib.crc32(name.encode()))
    src = ReplaySource(d / "capture.bin", d / "capture.cfg")
    geo = MountGeometry(radar_height_m=scene.radar_height_m, container_radius_m=scene.container_radius_m)
    pipe = Pipeline(src.config, geo, **options)
    levels = np.array([pipe.process(f).level_cm for f in src])
    src.close()
    truth, pouring = synth.read_truth(d / "truth.csv")
    return (
        name,
        synth.error_stats(levels, truth, pouring == 1),
        synth.error_stats(levels, truth, np.ones(truth.size, dtype=bool)),
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.independent_sweep", description=__doc__.splitlines()[0])
    p.add_argument("--options", default="{}", help="Pipeline keyword arguments as JSON (default: none)")
    p.add_argument("--out", help="capture folder, kept for reuse (default: a temporary one)")
    args = p.parse_args(argv)
    try:
        options = json.loads(args.options)
    except json.JSONDecodeError as exc:
        p.error(f"--options: not JSON: {exc}")
    if not isinstance(options, dict):
        p.error("--options: a JSON object of Pipeline keyword arguments")
    tmp = None if args.out else tempfile.TemporaryDirectory(prefix="independent-sweep-")
    root = args.out or tmp.name
    names = list(_captures())
    with ProcessPoolExecutor(2) as ex:
        results = list(ex.map(_run_one, [(n, root, options) for n in names]))
    print(f"independent synthesizer, {len(names)} captures, Pipeline options {json.dumps(options)}")
    print("| capture | pouring median / p95 / max [cm] | all frames median / p95 / max [cm] | no estimate |")
    print("|---|---|---|---|")
    medians, p95s, worst = [], [], 0.0
    for name, sp, sa in results:
        pour = "-" if not math.isfinite(sp["median"]) else f"{sp['median']:.3f} / {sp['p95']:.3f} / {sp['max']:.2f}"
        print(f"| {name} | {pour} | {sa['median']:.3f} / {sa['p95']:.3f} / {sa['max']:.2f} | {sa['empty']} |")
        if math.isfinite(sp["median"]):
            medians.append(sp["median"])
            p95s.append(sp["p95"])
        worst = max(worst, sa["max"])
    print(
        f"pouring captures: median of the medians {np.median(medians):.3f} cm, mean p95 {np.mean(p95s):.3f} cm, "
        f"worst p95 {np.max(p95s):.3f} cm; worst frame of any capture {worst:.2f} cm"
    )
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
