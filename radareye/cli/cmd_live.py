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


def run_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from radareye.io.export import export_frames
    from radareye.io.replay import ReplaySource

    ns = argparse.Namespace(
        adc=args.capture, cfg=args.cfg, iq_order=None, layout=None, packet_headers=False, adc_bits=None
    )
    src = ReplaySource.from_args(ns)
    out = Path(args.out) if args.out else src.path.with_suffix(f".{args.format}")
    with src:
        n = export_frames(src, src.config, out, args.format, source=str(src.path))
    lost = sum(1 for k in range(len(src)) if src._lost.get(k, 0))
    print(
        f"wrote {n} frames of {src.config.frame_shape} [chirps, rx, samples] to {out} ({lost} flagged lost)",
        file=sys.stderr,
    )
    return 0
