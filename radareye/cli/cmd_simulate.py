"""``radareye simulate``: a scenario -> a capture directory in the real IWR6843 + DCA1000 format.

    radareye simulate --scenario pour-basic-v1 [--synth analytic|sionna] [--seed N] [--frames N] --out DIR

writes ``DIR/capture.cfg``, ``DIR/capture.bin``, ``DIR/truth.csv`` and ``DIR/scene.json`` (see
:mod:`sim.capture`); ``radareye track --source replay --adc DIR`` then needs nothing else. The frames are
those of ``--source sim`` with the same options. Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import sys
import time


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="simulate a pouring scenario into a DCA1000-format capture directory")
    p.add_argument("--scenario", default="pour-basic-v1", help="scenario id or .toml (default pour-basic-v1)")
    p.add_argument("--synth", default="analytic", help="echo synthesizer: analytic (default) or sionna")
    p.add_argument("--seed", type=int, help="scene and synthesis seed (default: the scenario's)")
    p.add_argument("--frames", type=int, metavar="N", help="frames to simulate (default: the whole scenario)")
    p.add_argument("--cfg", help="waveform .cfg (default: radareye/data/iwr6843_level.cfg)")
    p.add_argument("--out", required=True, metavar="DIR", help="capture directory to write")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    from radareye.config import parse_cfg
    from sim.capture import CaptureWriter
    from sim.source import SimSource

    cfg = parse_cfg(args.cfg) if args.cfg else None
    src = SimSource(scenario=args.scenario, synth=args.synth, seed=args.seed, frames=args.frames, config=cfg)
    n = len(src)
    t0 = time.perf_counter()
    last = t0
    with src, CaptureWriter(args.out, src.config, src.capture_metadata()) as writer:
        for frame in src:
            writer.write(frame.adc, src.truth[-1])
            now = time.perf_counter()
            if not args.quiet and (now - last > 1.0 or writer.frames == n):
                last = now
                print(
                    f"\rsimulate {src.scenario.id} [{args.synth}] frame {writer.frames}/{n} "
                    f"({writer.frames / max(now - t0, 1e-9):.0f} frames/s)",
                    end="",
                    file=sys.stderr,
                    flush=True,
                )
    if not args.quiet:
        print(
            f"\nwrote {writer.frames} frames ({writer.frames * src.config.bytes_per_frame} bytes) to {args.out} "
            f"in {time.perf_counter() - t0:.1f} s: capture.cfg capture.bin truth.csv scene.json",
            file=sys.stderr,
        )
    return 0
