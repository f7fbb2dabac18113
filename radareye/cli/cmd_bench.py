"""``radareye bench SUITE``: benchmark suites (the latency suite for now; the suite runner is added by the
benchmarks work)."""

from __future__ import annotations

import argparse
import json
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark suite (latency, quick, static-fill, pour, ...)")
    p.add_argument("suite", help="suite name")
    p.add_argument("--json", help="write the latency results to this JSON file")
    p.set_defaults(func=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    if args.suite == "latency":
        from benchmarks.latency import run

        result = run()
        text = json.dumps(result, indent=2)
        if args.json:
            with open(args.json, "w") as fh:
                fh.write(text + "\n")
        print(text)
        return 0
    print(f"radareye bench: unknown suite {args.suite!r}", file=sys.stderr)
    return 2
