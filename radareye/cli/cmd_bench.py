"""``radareye bench SUITE``, ``radareye plot DIR`` and ``radareye demo --out DIR``.

``bench`` runs a suite of :mod:`benchmarks.suite` (files in ``benchmarks/suites/``) on a local process pool
or a Dask cluster and writes tidy results (:mod:`benchmarks.runner`); ``bench latency`` runs the latency
benchmark (``--json FILE`` writes its JSON). ``plot`` regenerates the figures of a results folder from the
saved results only. ``demo`` is what ``make demo`` runs: train the learned baseline when it is registered
and no model exists, run the ``quick`` suite, write every figure and print the headline table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

DEFAULT_TRACKERS = "physics,peak,smooth,kalman,learned"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run a benchmark suite (latency, quick, static-fill, pour, sweeps ...)")
    p.add_argument("suite", help="suite name (a file of benchmarks/suites/) or path of a suite .toml; 'latency'")
    p.add_argument(
        "--trackers", default=None, help=f"comma-separated trackers (default: the suite's; e.g. {DEFAULT_TRACKERS})"
    )
    p.add_argument("--synth", default=None, help="echo synthesizer: analytic | sionna (default: the suite's)")
    p.add_argument("--seeds", type=int, default=None, help="seeds per case (default: the suite's)")
    p.add_argument("--out", default=None, help="results folder (default results/SUITE)")
    p.add_argument("--executor", default="local", help="local (2 processes), local:N, inline or dask://HOST:PORT")
    p.add_argument("--json", help="latency suite: write its JSON to this file")
    p.add_argument("--plot", action="store_true", help="also write the figures into OUT/figures")
    p.set_defaults(func=run_bench)

    q = sub.add_parser("plot", help="regenerate the figures of a results folder (PNG + PDF) from saved results")
    q.add_argument("dir", help="results folder written by `radareye bench`")
    q.add_argument("--out", default=None, help="figure folder (default DIR/figures)")
    q.set_defaults(func=run_plot)

    d = sub.add_parser("demo", help="run the quick suite (training the learned model if needed) and plot it")
    d.add_argument("--out", default="results/demo", help="results folder (default results/demo)")
    d.add_argument("--executor", default="local", help="local (2 processes), local:N, inline or dask://HOST:PORT")
    d.add_argument("--trackers", default=None, help="comma-separated trackers (default: the quick suite's)")
    d.add_argument(
        "--model", default=None, help="learned model file (default $RADAREYE_LEARNED_MODEL or models/learned.pt)"
    )
    d.add_argument("--no-train", action="store_true", help="never train the learned model (skip it if there is none)")
    d.set_defaults(func=run_demo)


def _split(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [t.strip() for t in text.split(",") if t.strip()]
    return names or None


def run_bench(args: argparse.Namespace) -> int:
    if args.suite == "latency":
        return _run_latency(args)
    from benchmarks.runner import run_suite
    from benchmarks.suite import load_suite

    suite = load_suite(args.suite)
    out = Path(args.out or f"results/{suite.name}")
    summary = run_suite(
        suite,
        out,
        trackers=_split(args.trackers),
        synth=args.synth,
        seeds=args.seeds,
        executor=args.executor,
        command=["radareye", *sys.argv[1:]],
    )
    print(headline_table(summary))
    print(
        f"results: {out}/results.csv, {out}/summary.json ({summary['n_failed']} of {summary['n_trials']} trials failed)"
    )
    if args.plot:
        _plot(out)
    return 1 if summary["n_failed"] == summary["n_trials"] else 0


def _run_latency(args: argparse.Namespace) -> int:
    from benchmarks.latency import run

    result = run()
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w") as fh:
            fh.write(text + "\n")
    if args.out:
        from benchmarks.runner import provenance

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "latency.json").write_text(
            json.dumps({"latency": result, "provenance": provenance(None, "inline")}, indent=2) + "\n"
        )
    print(text)
    return 0


def run_plot(args: argparse.Namespace) -> int:
    _plot(Path(args.dir), Path(args.out) if args.out else None)
    return 0


def _plot(results_dir: Path, out: Path | None = None) -> list[Path]:
    from benchmarks.plots import plot_results

    files = plot_results(results_dir, out)
    pngs = sorted(p.name for p in files if p.suffix == ".png")
    where = out or results_dir / "figures"
    print(f"figures ({len(pngs)} PNG + PDF) in {where}: {', '.join(pngs)}", file=sys.stderr)
    notes = (where / "README.txt").read_text().split("Skipped:\n", 1)
    if len(notes) == 2:
        print("skipped figures:\n" + notes[1].rstrip(), file=sys.stderr)
    return files


def run_demo(args: argparse.Namespace) -> int:
    from benchmarks.runner import resolve_trackers, run_suite
    from benchmarks.suite import load_suite

    t0 = time.perf_counter()
    out = Path(args.out)
    suite = load_suite("quick")
    trackers = _split(args.trackers) or list(suite.trackers)
    if "learned" in trackers and resolve_trackers(["learned"])[0]:
        model = Path(args.model or os.environ.get("RADAREYE_LEARNED_MODEL") or "models/learned.pt").resolve()
        if not model.exists():
            if args.no_train or not _train_learned(model):
                print("radareye demo: no learned model; skipping the learned tracker", file=sys.stderr)
                trackers.remove("learned")
        if model.exists():
            os.environ["RADAREYE_LEARNED_MODEL"] = str(model)  # inherited by the local worker processes
    summary = run_suite(suite, out, trackers=trackers, executor=args.executor, command=["radareye", *sys.argv[1:]])
    _plot(out)
    table = headline_table(summary)
    (out / "headline.md").write_text(table + "\n\n" + sweep_table(summary) + "\n")
    print(table)
    print(
        f"demo: {summary['n_trials']} trials ({summary['n_failed']} failed) in {time.perf_counter() - t0:.0f} s; "
        f"results and figures in {out}"
    )
    return 1 if summary["n_failed"] == summary["n_trials"] else 0


#: options of the demo's small learned model (the full default training takes ~8 min on 2 busy cores):
#: one seed per case of the training suite and a few epochs.
DEMO_TRAIN_OPTIONS = ("--seeds", "1", "--epochs", "5")


def _train_learned(model: Path) -> bool:
    """Train a small learned baseline with its own command (``radareye train-learned --out MODEL`` plus
    :data:`DEMO_TRAIN_OPTIONS`, its default training suite, disjoint from the evaluation suites); True when
    a model was saved."""
    from radareye.cli.main import build_parser

    parser = build_parser()
    try:
        train_args = parser.parse_args(["train-learned", "--out", str(model), *DEMO_TRAIN_OPTIONS])
    except SystemExit:
        print("radareye demo: `radareye train-learned` is not available", file=sys.stderr)
        return False
    print(f"radareye demo: no learned model at {model}; training one (radareye train-learned)", file=sys.stderr)
    model.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        rc = int(train_args.func(train_args) or 0)
    except Exception as exc:  # the demo goes on without the learned tracker
        print(f"radareye demo: training failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return False
    print(f"radareye demo: training took {time.perf_counter() - t0:.0f} s (exit {rc})", file=sys.stderr)
    return rc == 0 and model.exists()


def headline_table(summary: dict[str, Any]) -> str:
    """Markdown table: per tracker, median / p95 error of the static-fill and pour groups, lock loss during
    pours, median per-update latency (pooled over every frame of the groups' successful trials)."""
    table = summary.get("table", [])

    def pick(role: str) -> dict[str, dict]:
        groups = [g for g, v in summary.get("groups", {}).items() if v.get("role") == role]
        if not groups:
            return {}
        return {r["tracker"]: r for r in table if r["group"] == groups[0] and r["case"] == "*"}

    static, pour = pick("static-fill"), pick("pour")
    lat_rows = [r for r in table if r["case"] == "*"]

    def f(v: Any, fmt: str = ".3f") -> str:
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)

    prov = summary.get("provenance", {})
    commit = (prov.get("git_commit") or "?")[:10] + ("+dirty" if prov.get("git_dirty") else "")
    lines = [
        f"suite {summary.get('suite')} at {commit}, {prov.get('utc', '?')}, executor {prov.get('executor', '?')}: "
        "errors in cm (pooled over every frame of the group's trials), latency = raw ADC frame -> level per "
        "update, one core",
        "",
        "| tracker | static median | static p95 | pour median | pour p95 | pour max | pour lock loss "
        "| pour re-acquire max [s] | latency median [ms] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in summary.get("trackers", []):
        s, p = static.get(name, {}), pour.get(name, {})
        lats = [r["latency_median_ms"] for r in lat_rows if r["tracker"] == name and r["latency_median_ms"] is not None]
        lat = sorted(lats)[len(lats) // 2] if lats else None
        lines.append(
            f"| {name} | {f(s.get('median_err_cm'))} | {f(s.get('p95_err_cm'))} | {f(p.get('median_err_cm'))} | "
            f"{f(p.get('p95_err_cm'))} | {f(p.get('max_err_cm'), '.2f')} | {f(p.get('lock_loss_frac'), '.1%')} | "
            f"{f(p.get('reacquire_max_s'), '.2f')} | {f(lat, '.3f')} |"
        )
    skipped = summary.get("skipped_trackers") or {}
    for name, why in skipped.items():
        lines.append(f"| {name} | skipped: {why} ||||||||")
    return "\n".join(lines)


def sweep_table(summary: dict[str, Any]) -> str:
    """Markdown table of the sweep groups: median / p95 error [cm] and lock loss per case x tracker."""
    groups = [g for g, v in summary.get("groups", {}).items() if v.get("role") == "sweep"]
    rows = [r for r in summary.get("table", []) if r["group"] in groups and r["case"] != "*"]
    if not rows:
        return ""
    lines = [
        "| sweep | case | tracker | median [cm] | p95 [cm] | lock loss | trials |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        med, p95, ll = r.get("median_err_cm"), r.get("p95_err_cm"), r.get("lock_loss_frac")
        lines.append(
            f"| {r['group']} | {r['case']} | {r['tracker']} | {'-' if med is None else f'{med:.3f}'} | "
            f"{'-' if p95 is None else f'{p95:.3f}'} | {'-' if ll is None else f'{ll:.1%}'} | {r['n_trials']} |"
        )
    return "\n".join(lines)
