"""``radareye export`` (capture -> HDF5/npz cube) and ``radareye live`` (real-time view)."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write a capture as an HDF5 or npz cube with its config and loss flags")
    p.add_argument("capture", help="capture directory (capture.bin + capture.cfg [+ frames.csv]) or a .bin")
    p.add_argument("--cfg", help="the .cfg (default: capture.cfg beside the .bin)")
    p.add_argument("--format", choices=["h5", "npz"], default="h5")
    p.add_argument("--out", help="output file (default: capture.h5 / capture.npz beside the capture)")
    p.set_defaults(func=run_export)

    from radareye.cli.cmd_track import DEFAULT_SOURCE, _TwoStageParser
    from radareye.io.registry import SOURCES
    from radareye.track.base import TRACKERS

    p = sub.add_parser(
        "live",
        help="real-time view: AoA-ToF spectrum, range profile, level curve (matplotlib)",
        description="Show a source live; source options depend on --source (see `radareye live --source NAME -h`).",
    )
    p.__class__ = _TwoStageParser
    p.add_argument("--source", default=DEFAULT_SOURCE, choices=sorted(SOURCES), help="frame source")
    p.add_argument("--radar-height", type=float, metavar="METRES", help="radar to the container's inner bottom [m]")
    p.add_argument("--container-radius", type=float, metavar="METRES", help="inner radius of the opening [m]")
    p.add_argument("--container-height", type=float, metavar="METRES", help="inner height bottom to rim [m]")
    p.add_argument("--tracker", default="physics", choices=list(TRACKERS))
    p.add_argument(
        "--clutter",
        default="auto",
        help="static-clutter filter (radareye.dsp.clutter): auto (default: none behind the tracker's measurement "
        "stage, adaptive on the spectrum path), adaptive, none",
    )
    p.add_argument(
        "--measure",
        default="auto",
        metavar="STAGE",
        help="surface-measurement stage (as for `radareye track`): auto (default), none, or a radareye.measure stage",
    )
    p.add_argument("--no-pace", action="store_true", help="do not pace replayed frames at their recorded rate")
    p.add_argument("--save-png", metavar="DIR", help="headless: write PNG frames to DIR instead of a window")
    p.add_argument("--frames", type=int, metavar="N", help="stop after N frames")
    p.add_argument("--draw-every", type=int, default=1, metavar="K", help="redraw every K frames")
    p.set_defaults(func=run_live_cmd)


def run_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from radareye.io.export import export_frames
    from radareye.io.replay import ReplaySource

    ns = argparse.Namespace(
        adc=args.capture, cfg=args.cfg, iq_order=None, layout=None, packet_headers=False, adc_bits=None
    )
    src = ReplaySource.from_args(ns)
    out = Path(args.out) if args.out else src.path.with_suffix(f".{args.format}")
    lost = 0

    def frames():  # counts the frames flagged lost on the way through
        nonlocal lost
        for frame in src:
            lost += not frame.complete
            yield frame

    with src:
        n = export_frames(frames(), src.config, out, args.format, source=str(src.path))
    print(
        f"wrote {n} frames of {src.config.frame_shape} [chirps, rx, samples] to {out} ({lost} flagged lost)",
        file=sys.stderr,
    )
    return 0


LIVE_SOURCES = ("iwr6843", "iwr6843-tlv")  # paced by the hardware itself


def run_live_cmd(args: argparse.Namespace) -> int:
    from radareye.cli.cmd_track import mount_geometry
    from radareye.io.registry import load_source_class
    from radareye.live import run_live
    from radareye.pipeline import Pipeline

    source = load_source_class(args.source).from_args(args)
    try:
        geometry, _ = mount_geometry(args, source)
        pipe = Pipeline(source.config, geometry, tracker=args.tracker, clutter=args.clutter, measure=args.measure)
        pace = not args.no_pace and args.source not in LIVE_SOURCES and not args.save_png
        n = run_live(pipe, source, args.tracker, pace, args.save_png, args.frames, max(1, args.draw_every))
    finally:
        source.close()
    print(f"radareye live: {n} frames shown", file=sys.stderr)
    return 0
