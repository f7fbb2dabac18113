"""``python -m radareye.hw.emulators cli|dca|both ...``: run the emulators until Ctrl-C.

Examples::

    python -m radareye.hw.emulators both --capture out/sim1 --dca-ip 127.0.0.2 --host-ip 127.0.0.1
    radareye record --cli-port <printed pty> --cfg out/sim1/capture.cfg --dca-ip 127.0.0.2 \\
        --host-ip 127.0.0.1 --frames 50 --out /tmp/rec1
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from radareye.constants import DCA_DEFAULT_CONFIG_PORT, DCA_DEFAULT_DATA_PORT


def _ints(text: str) -> set[int]:
    return {int(t) for t in text.split(",") if t.strip()} if text else set()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m radareye.hw.emulators", description=__doc__.splitlines()[0])
    p.add_argument("which", choices=["cli", "dca", "both"])
    p.add_argument("--capture", help="capture directory (capture.bin + capture.cfg) or a .bin to stream")
    p.add_argument("--cfg", help="its .cfg (frame size and period for pacing; default capture.cfg beside it)")
    p.add_argument("--dca-ip", default="127.0.0.2", help="emulated board address, loopback only (%(default)s)")
    p.add_argument("--host-ip", default="127.0.0.1", help="where data goes, loopback only (%(default)s)")
    p.add_argument("--config-port", type=int, default=DCA_DEFAULT_CONFIG_PORT)
    p.add_argument("--data-port", type=int, default=DCA_DEFAULT_DATA_PORT)
    p.add_argument("--drop", default="", help="comma-separated data-packet sequence numbers to drop")
    p.add_argument("--swap", default="", help="sequence numbers to send after their successor")
    p.add_argument("--no-lvds", action="store_true", help="report NO_LVDS_DATA instead of streaming")
    p.add_argument("--loop", action="store_true", help="repeat the capture forever")
    p.add_argument("--streaming", action="store_true", help="start as a radar left streaming")
    p.add_argument("--sdk-version", default="03.05.00.04")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from radareye.config import parse_cfg
    from radareye.hw.emulators import Dca1000Emulator, Iwr6843CliEmulator, linked_emulators

    args = build_parser().parse_args(argv)
    started: list = []
    try:
        if args.which == "cli":
            cli = Iwr6843CliEmulator(sdk_version=args.sdk_version, streaming=args.streaming).start()
            started.append(cli)
            print(f"CLI emulator on {cli.port}", flush=True)
        else:
            if not args.capture:
                print("--capture is required for dca/both", file=sys.stderr)
                return 2
            cap = Path(args.capture)
            bin_path = cap / "capture.bin" if cap.is_dir() else cap
            cfg_path = Path(args.cfg) if args.cfg else bin_path.with_name("capture.cfg")
            frame_bytes, period = 0, 0.0
            if cfg_path.exists():
                cfg = parse_cfg(cfg_path)
                frame_bytes, period = cfg.bytes_per_frame, cfg.frame_period_s
            common = dict(drop=_ints(args.drop), swap=_ints(args.swap), no_lvds=args.no_lvds, loop=args.loop)
            if args.which == "dca":
                board = Dca1000Emulator(
                    bin_path.read_bytes(),
                    args.dca_ip,
                    args.config_port,
                    args.host_ip,
                    args.data_port,
                    frame_bytes,
                    period,
                    recording=args.streaming,
                    sensor_running=True,
                    **common,
                ).start()
                started.append(board)
            else:
                cli, board = linked_emulators(
                    bin_path,
                    args.dca_ip,
                    args.config_port,
                    args.host_ip,
                    args.data_port,
                    frame_bytes,
                    period,
                    cli_kwargs={"sdk_version": args.sdk_version, "streaming": args.streaming},
                    recording=args.streaming,
                    sensor_running=args.streaming,
                    **common,
                )
                started.append(board.start())
                started.append(cli.start())
                print(f"CLI emulator on {cli.port}", flush=True)
            print(
                f"DCA1000 emulator on {args.dca_ip}:{args.config_port}, data to {args.host_ip}:{args.data_port}",
                flush=True,
            )
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        return 0
    finally:
        for e in reversed(started):
            e.stop()


if __name__ == "__main__":
    sys.exit(main())
