"""Per-frame cost of the ESPRIT stage on a capture, fast paths against their literal forms, side by side
(``python -m benchmarks.esprit_profile CAPTURE_DIR [CAPTURE_DIR ...]``).

A capture directory holds capture.bin / capture.cfg (``radareye simulate`` writes one, with scene.json for
the mount; without scene.json the mount is ``--radar-height`` / ``--container-radius``). For each capture the
whole pipeline (raw ADC frame -> level, ``Pipeline(cfg, geometry, tracker="physics", measure="esprit")``) runs
``--rounds`` times in each of three configurations, interleaved:

- ``fast``: the stage as registered (the compiled kernels of :mod:`radareye.measure._jit` where numba is
  available);
- ``numpy``: the same stage with ``jit=False`` (the numpy forms of the same steps);
- ``literal``: the numpy stage with ``EspritStage._fit_reference`` (the whole [M, n_basis + Q, Q + P] system
  solved every Gauss-Newton step) in place of ``_fit`` and ``warm_needs_fit=False`` (a warm start tried
  after every frame).

Printed: the stage's ``measure`` and the whole pipeline's latency per frame (median, p99 [ms]) of each, the
ESPRIT starts and fits per frame (the stage's work: H0 and H1, warm starts and the sticky hypothesis), the
stage's ratios, how many frames' levels differ by more than 1e-3 cm, and the three fits replayed on the same
recorded calls (us per fit, min of 3 rounds). ``--profile`` adds a cProfile listing of ``measure`` (fast). One core:
BLAS threads are limited to 1 before numpy loads; the machine's load average is printed (shared machines
vary in absolute time, ratios less).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402


def _frames_and_geometry(d: Path, height_m: float, radius_m: float) -> tuple[Any, list, Any]:
    from radareye.dsp.types import MountGeometry
    from radareye.io.registry import load_source_class

    ns = argparse.Namespace(
        adc=str(d / "capture.bin"), cfg=str(d / "capture.cfg"), iq_order=None, layout=None, packet_headers=False
    )
    ns.adc_bits, ns.device = None, None
    src = load_source_class("replay").from_args(ns)
    frames = list(src)
    meta = json.loads((d / "scene.json").read_text()) if (d / "scene.json").exists() else {}
    geo = MountGeometry(
        radar_height_m=float(meta.get("radar_height_m", height_m)),
        container_radius_m=float(meta.get("container_radius_m", radius_m)),
        container_height_m=meta.get("container_height_m"),
    )
    cfg = src.config
    src.close()
    return cfg, frames, geo


def _run(
    cfg: Any, frames: list, geo: Any, mode: str, record: list | None = None, options: dict | None = None
) -> dict[str, np.ndarray]:
    """One pass of the pipeline over the frames in configuration ``mode`` ("fast", "numpy" or "literal"):
    levels [cm], stage and pipeline seconds per frame; ``options``: stage options of every configuration."""
    from radareye.pipeline import Pipeline

    literal = mode == "literal"
    opts = dict(options or {})
    if mode != "fast":
        opts["jit"] = False
    if literal:
        opts["warm_needs_fit"] = False
    pipe = Pipeline(cfg, geo, tracker="physics", measure="esprit", measure_options=opts or None)
    stage = pipe.tracker.stage
    if literal:
        stage._fit = stage._fit_reference
    if record is not None:
        inner = stage._fit

        def recording_fit(*a: Any) -> Any:
            record.append(tuple(np.copy(x) if isinstance(x, np.ndarray) else x for x in a))
            return inner(*a)

        stage._fit = recording_fit
    t_stage: list[float] = []
    measure = stage.measure

    def timed_measure(spectrum: Any, prior: Any = None) -> Any:
        t0 = time.perf_counter()
        out = measure(spectrum, prior)
        t_stage.append(time.perf_counter() - t0)
        return out

    stage.measure = timed_measure
    counts = {"esprit": 0, "fit": 0}
    for name, key in (("_initial_poles", "esprit"), ("_fit", "fit")):
        inner_fn = getattr(stage, name)

        def counted(*a: Any, _inner: Any = inner_fn, _key: str = key, **k: Any) -> Any:
            counts[_key] += 1
            return _inner(*a, **k)

        setattr(stage, name, counted)
    levels, t_pipe = [], []
    for f in frames:
        t0 = time.perf_counter()
        est = pipe.process(f)
        t_pipe.append(time.perf_counter() - t0)
        levels.append(est.level_cm)
    n = max(len(frames), 1)
    return {
        "levels": np.array(levels),
        "stage": np.array(t_stage),
        "pipe": np.array(t_pipe),
        "obj": stage,
        "per_frame": {k: v / n for k, v in counts.items()},
    }


def _ms(t: np.ndarray) -> str:
    return f"median {1e3 * np.median(t):.3f} p99 {1e3 * np.percentile(t, 99):.3f}"


def _profile(cfg: Any, frames: list, geo: Any) -> None:
    """cProfile listing (by own time) of the stage's ``measure`` over one pass of the fast pipeline."""
    import cProfile
    import pstats

    from radareye.measure import esprit

    prof = cProfile.Profile()
    orig = esprit.EspritStage.measure

    def profiled(self: Any, *a: Any) -> Any:
        prof.enable()
        try:
            return orig(self, *a)
        finally:
            prof.disable()

    esprit.EspritStage.measure = profiled
    try:
        _run(cfg, frames, geo, "fast")
    finally:
        esprit.EspritStage.measure = orig
    pstats.Stats(prof).sort_stats("tottime").print_stats(15)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("captures", nargs="+", type=Path)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--radar-height", type=float, default=0.30)
    ap.add_argument("--container-radius", type=float, default=0.04)
    ap.add_argument("--profile", action="store_true")
    ap.add_argument(
        "--option", action="append", default=[], metavar="NAME=JSON", help="stage option (both configurations)"
    )
    args = ap.parse_args(argv)
    options = {k: json.loads(v) for k, v in (o.split("=", 1) for o in args.option)}
    if options:
        print(f"stage options {options}")
    print(f"load average {os.getloadavg()[0]:.2f}; times per frame [ms], one BLAS thread")
    for d in args.captures:
        cfg, frames, geo = _frames_and_geometry(d, args.radar_height, args.container_radius)
        modes = ("literal", "numpy", "fast")
        runs: dict[str, list[dict]] = {m: [] for m in modes}
        calls: list = []
        for k in range(args.rounds):
            for m in modes:
                rec = calls if (k == 0 and m == "fast") else None
                runs[m].append(_run(cfg, frames, geo, m, rec, options=options))
        cat = {m: {key: np.concatenate([r[key] for r in runs[m]]) for key in ("stage", "pipe")} for m in modes}
        print(f"{d} ({len(frames)} frames)")
        for m in modes:
            pf = runs[m][0]["per_frame"]
            print(
                f"  {m:<8} stage {_ms(cat[m]['stage'])} | pipeline {_ms(cat[m]['pipe'])} | per frame "
                f"{pf['esprit']:.2f} ESPRIT starts, {pf['fit']:.2f} fits"
            )
        med = {m: float(np.median(cat[m]["stage"])) for m in modes}
        differ = []
        for m in ("literal", "numpy"):
            dl = np.abs(runs["fast"][0]["levels"] - runs[m][0]["levels"])
            dl[np.isnan(runs["fast"][0]["levels"]) & np.isnan(runs[m][0]["levels"])] = 0.0
            differ.append(f"{m} {int(np.sum(~(dl <= 1e-3)))}")
        print(
            f"  stage median ratio literal / fast {med['literal'] / med['fast']:.2f}, numpy / fast "
            f"{med['numpy'] / med['fast']:.2f}; frames whose level differs from fast's by > 1e-3 cm: "
            + ", ".join(differ)
        )
        stage = runs["fast"][0]["obj"]
        fits = {"literal": type(stage)._fit_reference, "numpy": type(stage)._fit_numpy, "fast": type(stage)._fit}
        best = {m: np.inf for m in fits}
        for _ in range(3):
            for m, fn in fits.items():
                t0 = time.perf_counter()
                for a in calls:
                    fn(stage, *a)
                best[m] = min(best[m], (time.perf_counter() - t0) / max(len(calls), 1))
        print(
            f"  {len(calls)} recorded fits replayed: literal {1e6 * best['literal']:.0f} us, numpy "
            f"{1e6 * best['numpy']:.0f} us, fast {1e6 * best['fast']:.0f} us per fit (ratios to fast "
            f"{best['literal'] / best['fast']:.2f}, {best['numpy'] / best['fast']:.2f})"
        )
        if args.profile:
            _profile(cfg, frames, geo)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
