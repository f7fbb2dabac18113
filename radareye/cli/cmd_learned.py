"""``radareye train-learned``: train the learned baseline on simulated pours."""

from __future__ import annotations

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train-learned", help="train the learned tracker's CNN on simulated pours (CPU)")
    p.add_argument("--suite", default="train-learned", help="training suite (disjoint from evaluation suites)")
    p.add_argument("--out", default="models/learned.pt", help="where to save the weights + their config")
    p.add_argument("--epochs", type=int, default=15)
    p.add_argument("--seeds", type=int, help="seeds per case (default: the suite's)")
    p.add_argument("--history", type=int, default=8, help="spectra per input window")
    p.add_argument("--seed", type=int, default=0, help="initialization / shuffling seed")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from benchmarks.learned import train_learned

    info = train_learned(args.out, args.suite, args.seeds, args.epochs, args.history, args.seed)
    print(json.dumps(info, indent=2))
    return 0
