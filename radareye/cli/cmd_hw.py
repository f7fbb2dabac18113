"""``radareye record`` (a live IWR6843 + DCA1000 capture) and ``radareye doctor`` (pre-flight check)."""

from __future__ import annotations

import argparse
import sys


def register(sub: argparse._SubParsersAction) -> None:
    from radareye.hw.live import add_live_arguments

    p = sub.add_parser("record", help="record raw ADC from a live IWR6843 + DCA1000 (capture.cfg/.bin, frames.csv)")
    p.add_argument("--source", default="iwr6843", choices=["iwr6843"], help="live source (%(default)s)")
    add_live_arguments(p)
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--frames", type=int, help="stop after N frames")
    stop.add_argument("--seconds", type=float, help="stop after S seconds")
    p.add_argument("--out", required=True, help="output directory (capture.cfg, capture.bin, frames.csv)")
    p.set_defaults(func=run_record)

    p = sub.add_parser("doctor", help="pre-flight check: serial ports, CLI, firmware vs cfg, host IP, DCA1000, buffers")
    add_live_arguments(p, "what to check")
    p.set_defaults(func=run_doctor)


def run_record(args: argparse.Namespace) -> int:
    from radareye.errors import SourceError
    from radareye.hw.live import Iwr6843Session, config_from_args, live_options_from_args
    from radareye.hw.record import record

    if args.frames is not None and args.frames <= 0:
        raise SourceError("--frames must be positive")
    if args.seconds is not None and args.seconds <= 0:
        raise SourceError("--seconds must be positive")
    cfg = config_from_args(args)
    session = Iwr6843Session(cfg, live_options_from_args(args), log=lambda m: print(m, file=sys.stderr))
    summary = record(session, args.out, max_frames=args.frames, max_seconds=args.seconds)
    for line in summary.lines():
        print(line)
    return 130 if summary.stop_reason == "interrupted" else 0


def run_doctor(args: argparse.Namespace) -> int:
    from radareye.hw import dca1000 as dca
    from radareye.hw.doctor import FAIL, run_doctor

    checks = run_doctor(
        args.cli_port,
        dca.DcaAddress(args.dca_ip, args.host_ip, args.config_port, args.data_port),
        cfg_path=args.cfg,
        device=args.device,
        cli_timeout_s=args.cli_timeout,
        rcvbuf_bytes=args.rcvbuf,
    )
    for c in checks:
        print(c.line())
    failed = [c for c in checks if c.status == FAIL]
    print(f"{len(checks) - len(failed)} of {len(checks)} steps passed or skipped, {len(failed)} failed")
    return 1 if failed else 0
