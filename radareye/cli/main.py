"""Entry point of the ``radareye`` console script.

Subcommands are registered by modules listed in :data:`COMMAND_MODULES`; each module has
``register(subparsers)`` that adds its parser(s) with ``set_defaults(func=run)``. Modules import heavy
dependencies only inside their ``run`` functions, so ``radareye info`` starts fast.

Errors derived from :class:`radareye.errors.RadarEyeError` (and bad files) are printed as one line on
stderr with exit status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Sequence

from radareye.errors import RadarEyeError

COMMAND_MODULES = (
    "radareye.cli.cmd_info",  # info, replay-stats
    "radareye.cli.cmd_track",  # track
    "radareye.cli.cmd_simulate",  # simulate
    "radareye.cli.cmd_bench",  # bench, plot, demo
    "radareye.cli.cmd_hw",  # record, doctor
    "radareye.cli.cmd_live",  # live, export
    "radareye.cli.cmd_learned",  # train-learned
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="radareye",
        description="Liquid-level tracking with a TI IWR6843 mmWave radar: simulate, replay, record, track.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # a command module not written yet
                continue
            raise
        module.register(sub)
    return parser


def _format_warning(message: Warning | str, category: type[Warning], *args: object, **kwargs: object) -> str:
    return f"warning: {message}\n"


def _one_blas_thread() -> None:
    """The pipeline's matrix products are tiny (16 x 256 by 256 x 64): OpenBLAS's thread pool makes them
    several times slower on a 2-core machine (measured: `radareye track` on a 500-frame capture 2.5 s with the
    pool, 0.54 s with one thread, identical output). One thread unless the user set the BLAS environment."""
    if any(v in os.environ for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")):
        return
    from radareye.dsp.threads import set_blas_threads

    set_blas_threads(1)


def main(argv: Sequence[str] | None = None) -> int:
    warnings.formatwarning = _format_warning  # type: ignore[assignment]
    _one_blas_thread()
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except RadarEyeError as exc:
        print(f"radareye {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"radareye {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
