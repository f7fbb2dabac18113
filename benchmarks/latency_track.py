"""Latency of the trackers and of the whole pipeline (raw ADC frame -> level) on one core.

``measure()`` runs in a child Python process limited to one BLAS/OpenMP thread and pinned to one CPU (as
:mod:`benchmarks.latency_dsp` does). Inputs: the default waveform and the default grid of a typical mount
(radar 30 cm above the bottom of a 10 cm deep cup of 4 cm radius); frames are a closed-form surface echo
rising 0.3 mm per frame in complex white noise (seeded), so trackers do their normal work (peaks, climbs,
gates) rather than chasing noise. Times are ``time.perf_counter`` around each call.

Keys:

- ``tracker_ms`` / ``tracker_p99_ms``: {name: median / p99 ms per ``update``} for every registered tracker
  on the same precomputed spectra.
- ``tracker_literal_ms``: median ms per update of the loop reference
  (:class:`radareye.track.literal.LiteralPhysicsTracker`, same options as ``physics``), measured in the same
  process, and ``tracker_literal_ratio`` = literal / physics medians.
- ``pipeline_ms`` / ``pipeline_p99_ms``: :meth:`radareye.pipeline.Pipeline.process` with the physics tracker
  as ``radareye track`` runs it, on raw ADC frames: chirp combination, Hann-windowed beamforming, the default
  esprit measurement stage (its static model learned from the first 10 frames), the DP update on its
  candidates, range -> level; ``pipeline_by_tracker_ms`` the same for every tracker (each with its default
  stage and clutter filter); ``pipeline_spectrum_ms`` the physics tracker on the spectrum (``measure="none"``,
  no clutter filter: beamforming, DP, parabolic refinement) and ``pipeline_adaptive_clutter_ms`` that with the
  adaptive clutter filter (the spectrum path's default).
- ``pipeline_pour_ms`` / ``pipeline_pour_p99_ms``: the default pipeline on a pouring capture of the independent
  synthesizer (:func:`_pour_pipeline_ms`), harder frames than the clean echo above.
- ``tracker_ms_vs_T``: {"100", "1000", "10000": median ms of the physics update over the 100 updates that
  follow the T-th}; flat because each update is O(grid) whatever T. ``tracker_ms_vs_T_max`` gives the
  largest single update in each window (a ring commit, every 3072 updates, backtracks the 4096-slot ring;
  scheduler preemption on a shared machine shows up here too) and ``tracker_commit_ms`` one commit's time.

Run: ``.venv/bin/python -m benchmarks.latency_track [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from typing import Any

GEOMETRY = {"radar_height_m": 0.30, "container_radius_m": 0.04, "container_height_m": 0.10}
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS")
T_CHECKPOINTS = (100, 1000, 10000)


def _frames(n: int, seed: int) -> list:
    import numpy as np

    from radareye.config import default_config
    from radareye.constants import C_M_PER_S
    from radareye.frame import RadarFrame

    cfg = default_config()
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        r_m = GEOMETRY["radar_height_m"] - 0.02 - 3e-4 * (k % 200)
        x = 300.0 * np.exp(2j * np.pi * cfg.freqs_hz * 2 * r_m / C_M_PER_S)
        noise = rng.standard_normal(cfg.frame_shape) + 1j * rng.standard_normal(cfg.frame_shape)
        adc = (np.broadcast_to(x, cfg.frame_shape) + 20.0 * noise).astype(np.complex64)
        out.append(RadarFrame(k, k * cfg.frame_period_s, adc))
    return out


def _pour_pipeline_ms() -> tuple[float, float]:
    """Median and p99 ms per frame of the default pipeline (physics behind esprit) on a pouring capture of the
    independent synthesizer (``tests/independent_synth.py``: 0 -> 7 cm in 3.5 s, a 0 dB interferer at 14 deg
    crossing the surface's range, stream, roughness; 290 frames): the frames the stage works hardest on, where
    the single clean echo of :func:`_frames` is its easiest case."""
    import tempfile
    import time
    from pathlib import Path

    import numpy as np

    from radareye.dsp.types import MountGeometry
    from radareye.io.replay import ReplaySource
    from radareye.pipeline import Pipeline
    from tests import independent_synth as synth

    root = Path(__file__).resolve().parents[1]
    cfg_text = (root / "radareye" / "data" / "iwr6843_level.cfg").read_text()
    with tempfile.TemporaryDirectory(prefix="latency-pour-") as tmp:
        level, pouring = synth.static_then_fill(15, 175, 100, 0.0, 7.0)
        scene = synth.Scene(interferer_db=0.0)
        synth.write_capture(Path(tmp), cfg_text, level, pouring, scene, seed=14)
        src = ReplaySource(Path(tmp) / "capture.bin", Path(tmp) / "capture.cfg")
        frames = list(src)
        src.close()
    pipe = Pipeline(
        src.config, MountGeometry(radar_height_m=scene.radar_height_m, container_radius_m=scene.container_radius_m)
    )
    ts = []
    for f in frames:
        t0 = time.perf_counter()
        pipe.process(f)
        ts.append(time.perf_counter() - t0)
    ts_ms = np.asarray(ts[10:]) * 1e3  # past the pre-pour frames
    return float(np.median(ts_ms)), float(np.percentile(ts_ms, 99))


def _measure_here(n_updates: int, n_literal: int, seed: int) -> dict[str, Any]:
    import dataclasses
    import time

    import numpy as np

    from radareye.config import default_config
    from radareye.dsp.types import MountGeometry
    from radareye.errors import RadarEyeError
    from radareye.pipeline import Pipeline
    from radareye.track.base import TRACKERS, make_tracker
    from radareye.track.literal import LiteralPhysicsTracker

    def pct(ts: list[float], q: float) -> float:
        return float(np.percentile(np.asarray(ts), q) * 1e3)

    cfg = default_config()
    geo = MountGeometry(**GEOMETRY)
    frames = _frames(200, seed)
    base = Pipeline(cfg, geo, "peak")
    grid = base.grid
    spectra = [base.spectrum(f) for f in frames]

    def time_tracker(tr: Any, n: int) -> list[float]:
        ts = []
        for k in range(n):
            s = dataclasses.replace(spectra[k % len(spectra)], frame_index=k, time_s=k * cfg.frame_period_s)
            t0 = time.perf_counter()
            tr.update(s)
            ts.append(time.perf_counter() - t0)
        return ts

    tracker_ms, tracker_p99 = {}, {}
    for name in TRACKERS:
        try:
            tr = make_tracker(name, grid, geo)
        except (ImportError, OSError, RadarEyeError) as exc:  # optional dependency or trained model missing
            tracker_ms[name] = f"unavailable: {exc}"
            continue
        tr.set_waveform(cfg.freqs_hz, base.beamformer.spacing_m)
        ts = time_tracker(tr, n_updates)[50:]  # past the static initialization
        tracker_ms[name], tracker_p99[name] = pct(ts, 50), pct(ts, 99)

    lit = LiteralPhysicsTracker(grid, geo, **TRACKERS["physics"].options)
    lit.set_waveform(cfg.freqs_hz, base.beamformer.spacing_m)
    t_lit = time_tracker(lit, 10 + n_literal)[10:]
    fast = make_tracker("physics", grid, geo)
    t_fast = time_tracker(fast, 10 + n_updates)[10:]
    lit_ms, fast_ms = pct(t_lit, 50), pct(t_fast, 50)

    pipe_ms, pipe_p99 = {}, {}
    for name in TRACKERS:
        if not isinstance(tracker_ms.get(name), float):
            continue
        pipe = Pipeline(cfg, geo, name)
        ts = []
        for k in range(n_updates):
            f = frames[k % len(frames)]
            f = dataclasses.replace(f, index=k, time_s=k * cfg.frame_period_s)
            t0 = time.perf_counter()
            pipe.process(f)
            ts.append(time.perf_counter() - t0)
        pipe_ms[name], pipe_p99[name] = pct(ts[50:], 50), pct(ts[50:], 99)
    spectrum_ms: dict[str, float] = {}
    for key, clutter in (("none", "none"), ("adaptive", "adaptive")):
        pipe = Pipeline(cfg, geo, "physics", clutter=clutter, measure="none")
        ts = []
        for k in range(min(n_updates, 1000)):
            f = dataclasses.replace(frames[k % len(frames)], index=k, time_s=k * cfg.frame_period_s)
            t0 = time.perf_counter()
            pipe.process(f)
            ts.append(time.perf_counter() - t0)
        spectrum_ms[key] = pct(ts[50:], 50)

    pour_ms, pour_p99 = _pour_pipeline_ms()

    vs_t, vs_t_max = {}, {}
    tr = make_tracker("physics", grid, geo)
    last = max(T_CHECKPOINTS) + 100
    ts = time_tracker(tr, last)
    for t in T_CHECKPOINTS:
        window = ts[t : t + 100]
        vs_t[str(t)], vs_t_max[str(t)] = pct(window, 50), float(max(window) * 1e3)
    t0 = time.perf_counter()
    tr._commit(0)  # noqa: SLF001 - a full backtrack of the ring, what a commit costs
    commit_ms = (time.perf_counter() - t0) * 1e3

    try:
        n_cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n_cpus = -1
    return {
        "tracker_ms": tracker_ms,
        "tracker_p99_ms": tracker_p99,
        "tracker_literal_ms": lit_ms,
        "tracker_literal_fast_ms": fast_ms,
        "tracker_literal_ratio": lit_ms / fast_ms,
        "pipeline_ms": pipe_ms["physics"],
        "pipeline_p99_ms": pipe_p99["physics"],
        "pipeline_by_tracker_ms": pipe_ms,
        "pipeline_by_tracker_p99_ms": pipe_p99,
        "pipeline_spectrum_ms": spectrum_ms["none"],
        "pipeline_adaptive_clutter_ms": spectrum_ms["adaptive"],
        "pipeline_pour_ms": pour_ms,
        "pipeline_pour_p99_ms": pour_p99,
        "tracker_ms_vs_T": vs_t,
        "tracker_ms_vs_T_max": vs_t_max,
        "tracker_commit_ms": commit_ms,
        "track_grid": list(grid.shape),
        "track_n_updates": n_updates,
        "track_n_literal": n_literal,
        "track_seed": seed,
        "track_cpus_allowed": n_cpus,
        "track_geometry": GEOMETRY,
    }


def measure(n_updates: int = 2000, seed: int = 0, n_literal: int = 5) -> dict[str, Any]:
    """Measure on one core in a child process (see the module docstring); returns the result dict."""
    env = dict(os.environ)
    env.update({v: "1" for v in THREAD_VARS})
    code = (
        "import json, os, sys\n"
        "try:\n    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})\nexcept AttributeError:\n    pass\n"
        "from benchmarks.latency_track import _measure_here\n"
        f"print(json.dumps(_measure_here({int(n_updates)}, {int(n_literal)}, {int(seed)})))\n"
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"latency_track child failed (rc {proc.returncode}):\n{proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def format_report(res: dict[str, Any]) -> str:
    """Human-readable summary of :func:`measure`'s result."""
    g = res["track_grid"]
    lines = [f"tracker latency, one core, grid {g[0]} x {g[1]} (median / p99 ms per update):"]
    for name, ms in res["tracker_ms"].items():
        if isinstance(ms, float):
            lines.append(f"  {name:14s} {ms:8.4f} / {res['tracker_p99_ms'][name]:.4f}")
        else:
            lines.append(f"  {name:14s} {ms}")
    lines += [
        f"  literal physics {res['tracker_literal_ms']:8.2f} ms = {res['tracker_literal_ratio']:.0f} x the "
        f"incremental one ({res['tracker_literal_fast_ms']:.4f} ms) side by side",
        "physics update vs T (median ms of the 100 updates after T; max): "
        + ", ".join(f"T={t}: {v:.4f} ({res['tracker_ms_vs_T_max'][t]:.3f})" for t, v in res["tracker_ms_vs_T"].items()),
        f"  one ring commit (backtrack of the ring) {res['tracker_commit_ms']:.2f} ms, every 3072 updates",
        "pipeline, raw ADC frame -> level (median / p99 ms):",
    ]
    for name, ms in res["pipeline_by_tracker_ms"].items():
        lines.append(f"  {name:14s} {ms:8.4f} / {res['pipeline_by_tracker_p99_ms'][name]:.4f}")
    lines.append(
        f"  physics on the spectrum (--measure none) {res['pipeline_spectrum_ms']:.4f} ms median, with the "
        f"adaptive clutter filter {res['pipeline_adaptive_clutter_ms']:.4f} ms"
    )
    lines.append(
        f"  physics (default) on a pour of the independent synthesizer (interferer crossing the surface) "
        f"{res['pipeline_pour_ms']:.4f} / {res['pipeline_pour_p99_ms']:.4f}"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--updates", type=int, default=2000)
    ap.add_argument("--literal", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="also write the result dict to this file")
    args = ap.parse_args(argv)
    res = measure(args.updates, args.seed, args.literal)
    print(format_report(res))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
