"""Accuracy-latency table of every measurement stage (``python -m benchmarks.measure``).

Scenarios (closed-form signals written here, independent of the stages' own models; complex white noise;
integrated SNR rho = |A_wanted|^2 * M * K / sigma^2 over the chirp-combined frame, as in docs/physics.md):

- ``two-echo``: the wanted (surface) echo and one static interferer (rim / table / bottom-like) inside the
  same range bin: separation 0.2 .. 1.0 range bin (either side), relative strength -6 .. +6 dB, random
  phases, both from boresight, rho = 30 dB (``--snr-db``). Before each trial the stage learns the static
  scene from ``--pre-frames`` pre-pour frames in which the surface sat 1.5 bins further away (the level
  then changed); then it measures ``--frames`` frames of the new scene (a stateful stage sees them in
  order) and the error of the last frame's surface candidate (the non-clutter candidate nearest the prior)
  is scored. The prior is the true range + U(-3, 3) mm, a tracker's prediction.
- ``single``: one echo, rho 10 .. 40 dB, 3 x ``--trials`` frames per SNR, against the frequency-only
  Cramer-Rao bound (all stages see the same frames, so their medians share the luck of the draw).
- ``two-echo by SNR``: the two-echo scenario again at ``--snr-sweep`` SNRs (half the trials).
- ``pipeline``: raw ADC frame -> level through ``radareye.pipeline.Pipeline``, spectrum-only ``physics+none``
  vs ``MeasuredTracker(esprit, physics)``, timed interleaved (:func:`run_pipeline_latency`).

Reported per stage: median and p95 absolute range error [mm] by separation, by relative strength and by
SNR, the two-echo Cramer-Rao bounds (computed here from the Fisher information of the model with unknown
complex amplitudes; "free": both ranges unknown, "known pole": the interferer's range known), and the
stage's median / p99 latency per frame [ms] on one core (BLAS threads limited to 1 before numpy loads, the
process pinned to one CPU), the stages timed interleaved on the same frames, with the ratio to the first
stage (``peak``). The machine's load average is printed: on a shared machine absolute times vary, ratios less.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402

import numpy as np  # noqa: E402

from radareye.config import RadarConfig, default_config  # noqa: E402
from radareye.constants import C_M_PER_S  # noqa: E402
from radareye.dsp.beamform import Beamformer, make_grid  # noqa: E402
from radareye.dsp.types import Spectrum  # noqa: E402
from radareye.measure import make_stage, stage_names, surface_candidate  # noqa: E402

#: Range window of the benchmark scene [m] (a ~30 cm mount over a 10 cm cup).
WINDOW_M = (0.20, 0.42)
CENTRE_M = 0.31


@dataclass(frozen=True)
class Echo:
    range_m: float
    amplitude: complex
    angle_rad: float = 0.0


def synth_r(cfg: RadarConfig, echoes: list[Echo], sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Chirp-combined received vector complex64 [rx, samples] of point echoes plus complex white noise of
    power sigma^2 per sample: r[m, k] = sum A exp(j 2 pi f_k (2 R - m d sin(phi)) / c)."""
    f = np.asarray(cfg.freqs_hz, dtype=np.float64)[None, :]
    m = np.arange(cfg.num_rx, dtype=np.float64)[:, None]
    d = cfg.wavelength_m / 2.0
    x = np.zeros((cfg.num_rx, f.shape[1]), dtype=np.complex128)
    for e in echoes:
        x += e.amplitude * np.exp(2j * np.pi * f * (2.0 * e.range_m - m * d * math.sin(e.angle_rad)) / C_M_PER_S)
    x += sigma / math.sqrt(2.0) * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))
    return x.astype(np.complex64)


def crb_two_echo_m(cfg: RadarConfig, sep_bins: float, rel_db: float, snr_db: float, known_pole: bool) -> float:
    """Cramer-Rao bound [m] of the wanted echo's range next to an interferer ``sep_bins`` away (same angle),
    both with unknown complex amplitudes; ``known_pole``: the interferer's range is known."""
    n_k = cfg.num_samples
    n_m = cfg.num_rx
    k = np.arange(n_k, dtype=np.float64)
    w = 2.0 * math.pi / n_k
    sigma2 = n_m * n_k / 10 ** (snr_db / 10.0)  # |A_wanted| = 1
    cols = []
    for p, (b, amp) in enumerate(((0.0, 1.0), (sep_bins, 10 ** (rel_db / 20.0)))):
        base = np.exp(1j * w * b * k)
        blocks = []
        if not (known_pole and p == 1):
            blocks.append(amp * 1j * k * base)  # d/d(omega) [per rad/sample], common to all antennas
        for col in blocks:
            cols.append(np.tile(col, n_m))
        for m in range(n_m):  # per-antenna complex amplitudes (real, imaginary part)
            e = np.zeros(n_m * n_k, dtype=np.complex128)
            e[m * n_k : (m + 1) * n_k] = base
            cols.append(e)
            cols.append(1j * e)
    jac = np.stack(cols, axis=1)
    fim = 2.0 / sigma2 * np.real(jac.conj().T @ jac)
    std_omega = math.sqrt(np.linalg.inv(fim)[0, 0])
    beta = 4.0 * math.pi * cfg.slope_hz_per_s / (C_M_PER_S * cfg.sample_rate_hz)
    return std_omega / beta


def _spectrum(bf: Beamformer, r: np.ndarray, index: int) -> Spectrum:
    return Spectrum(power=bf.power(r), grid=bf.grid, r=r, frame_index=index)


def run(
    trials: int = 40,
    snr_db: float = 30.0,
    seps: tuple[float, ...] = (0.2, 0.3, 0.5, 0.7, 1.0),
    rels_db: tuple[float, ...] = (-6.0, 0.0, 6.0),
    snrs_single_db: tuple[float, ...] = (10.0, 20.0, 30.0, 40.0),
    pre_frames: int = 16,
    frames: int = 4,
    stages: list[str] | None = None,
    seed: int = 0,
) -> dict:
    """Run both scenarios for every stage; returns a JSON-ready dict (see the module docstring)."""
    cfg = default_config()
    grid = make_grid((-0.4, 0.4), WINDOW_M, 16, 64)
    bf = Beamformer(cfg, grid)
    bin_m = cfg.range_resolution_m
    names = stage_names() if stages is None else stages
    out: dict = {"config": {"trials": trials, "snr_db": snr_db, "pre_frames": pre_frames, "frames": frames}}
    out["crb_two_echo_mm"] = {
        f"{s:g}": {
            "free": 1e3 * crb_two_echo_m(cfg, s, 0.0, snr_db, False),
            "known_pole": 1e3 * crb_two_echo_m(cfg, s, 0.0, snr_db, True),
        }
        for s in seps
    }
    out["crb_single_mm"] = {
        f"{s:g}": 1e3 * crb_two_echo_m(cfg, 50.0, -300.0, s, False) for s in snrs_single_db
    }  # far, negligible interferer = single echo
    stages_built = {name: make_stage(name, cfg, grid) for name in names}
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {n: [] for n in names}
    two: dict[str, list[tuple[float, float, float]]] = {n: [] for n in names}  # (sep, rel, |err|)
    single: dict[str, list[tuple[float, float]]] = {n: [] for n in names}
    miss = 1.0  # a frame without a surface candidate counts as a 1 m error (and is counted)
    # Every stage sees the same frames, one after the other (paired accuracy, interleaved timing).
    for sep in seps:
        for rel in rels_db:
            for _ in range(trials):
                side = rng.choice([-1.0, 1.0])
                r_c = CENTRE_M + rng.uniform(-0.5, 0.5) * bin_m
                r_s = r_c + side * sep * bin_m
                r_pre = r_s + side * 1.5 * bin_m
                a_c = 10 ** (rel / 20.0) * np.exp(2j * math.pi * rng.uniform())
                a_s = np.exp(2j * math.pi * rng.uniform())
                sigma = math.sqrt(cfg.num_rx * cfg.num_samples / 10 ** (snr_db / 10.0))
                pre = [
                    _spectrum(bf, synth_r(cfg, [Echo(r_pre, a_s), Echo(r_c, a_c)], sigma, rng), i)
                    for i in range(pre_frames)
                ]
                cur = [
                    _spectrum(bf, synth_r(cfg, [Echo(r_s, a_s), Echo(r_c, a_c)], sigma, rng), i) for i in range(frames)
                ]
                prior = r_s + rng.uniform(-0.003, 0.003)
                for name, stage in stages_built.items():
                    stage.reset()
                    stage.learn_static(pre, surface_range_m=r_pre)
                    err = math.nan
                    for spec in cur:
                        t0 = time.perf_counter()
                        cands = stage.measure(spec, prior)
                        times[name].append(time.perf_counter() - t0)
                        best = surface_candidate(cands, prior)
                        err = miss if best is None else abs(best.range_m - r_s)
                    two[name].append((sep, rel, err))
    for snr in snrs_single_db:
        for _ in range(3 * trials):  # single echoes are cheap: three times the trials
            r_s = CENTRE_M + rng.uniform(-0.5, 0.5) * bin_m
            a_s = np.exp(2j * math.pi * rng.uniform())
            sigma = math.sqrt(cfg.num_rx * cfg.num_samples / 10 ** (snr / 10.0))
            cur = [_spectrum(bf, synth_r(cfg, [Echo(r_s, a_s)], sigma, rng), i) for i in range(frames)]
            prior = r_s + rng.uniform(-0.003, 0.003)
            for name, stage in stages_built.items():
                stage.reset()
                err = math.nan
                for spec in cur:
                    best = surface_candidate(stage.measure(spec, prior), prior)
                    err = miss if best is None else abs(best.range_m - r_s)
                single[name].append((snr, err))

    def stats(e: np.ndarray) -> dict[str, float]:
        return {
            "median_mm": float(np.median(e) * 1e3),
            "p95_mm": float(np.percentile(e, 95) * 1e3),
            "misses": int(np.sum(e >= miss)),
        }

    results: dict = {}
    ref = float(np.median(times[names[0]])) if names else math.nan
    for name in names:
        a2 = np.array(two[name])
        a1 = np.array(single[name])
        t = np.array(times[name])
        results[name] = {
            "two_echo": stats(a2[:, 2]),
            "by_sep": {f"{s:g}": stats(a2[a2[:, 0] == s, 2]) for s in seps},
            "by_rel_db": {f"{r:g}": stats(a2[a2[:, 1] == r, 2]) for r in rels_db},
            "single_by_snr": {f"{s:g}": stats(a1[a1[:, 0] == s, 1]) for s in snrs_single_db} if a1.size else {},
            "latency_ms": float(np.median(t) * 1e3),
            "latency_p99_ms": float(np.percentile(t, 99) * 1e3),
            "latency_vs_first": float(np.median(t) / ref),
        }
    out["stages"] = results
    return out


def format_table(res: dict) -> str:
    """The accuracy-latency table as text."""
    stages = res["stages"]
    seps = list(next(iter(stages.values()))["by_sep"])
    rels = list(next(iter(stages.values()))["by_rel_db"])
    snrs = list(next(iter(stages.values()))["single_by_snr"])
    cfg = res["config"]
    first = next(iter(stages))
    lines = [
        f"two echoes inside one bin, integrated SNR {cfg['snr_db']:g} dB, {cfg['trials']} trials per cell; "
        "median |range error| [mm] (p95 in the 'all' column)",
        f"{'stage':<12}"
        + "".join(f"sep {s:>4}" + " " * 2 for s in seps)
        + f"{'all (p95)':>16}"
        + "".join(f"{'rel ' + r + 'dB':>10}" for r in rels)
        + f"{'lat ms':>9}{'p99 ms':>9}{'x ' + first:>9}",
    ]
    for name, r in stages.items():
        row = f"{name:<12}" + "".join(f"{r['by_sep'][s]['median_mm']:8.2f}  " for s in seps)
        row += f"{r['two_echo']['median_mm']:8.2f} ({r['two_echo']['p95_mm']:5.2f})"
        misses = r["two_echo"]["misses"]
        row += "".join(f"{r['by_rel_db'][x]['median_mm']:10.2f}" for x in rels)
        row += f"{r['latency_ms']:9.3f}{r['latency_p99_ms']:9.3f}{r['latency_vs_first']:9.1f}"
        lines.append(row + (f"  {misses} frames without a surface candidate" if misses else ""))
    crb = res["crb_two_echo_mm"]
    lines.append(
        f"{'CRB free':<12}" + "".join(f"{crb[s]['free']:8.2f}  " for s in seps) + "   (std, interferer range unknown)"
    )
    lines.append(
        f"{'CRB known':<12}"
        + "".join(f"{crb[s]['known_pole']:8.2f}  " for s in seps)
        + "   (std, interferer range known)"
    )
    lines.append("")
    lines.append("single echo: median |range error| [mm] by integrated SNR")
    lines.append(f"{'stage':<12}" + "".join(f"{s + ' dB':>10}" for s in snrs))
    for name, r in stages.items():
        lines.append(f"{name:<12}" + "".join(f"{r['single_by_snr'][s]['median_mm']:10.3f}" for s in snrs))
    lines.append(
        f"{'0.674 CRB':<12}"
        + "".join(f"{0.674 * res['crb_single_mm'][s]:10.3f}" for s in snrs)
        + "   (median |error| of an estimator at the bound)"
    )
    return "\n".join(lines)


def run_pipeline_latency(n_frames: int = 300, seed: int = 0) -> dict:
    """Raw ADC frame -> level, everything included, two pipelines timed interleaved on the same frames:
    ``Pipeline`` with the spectrum-only ``physics+none`` tracker, and with ``MeasuredTracker(esprit, physics)``;
    a surface rising 0.8 mm per frame through a static echo of about equal strength (30 dB), started from
    the pre-pour level. Returns median / p99 per-frame times [ms] and the median range error [mm]."""
    from radareye.dsp.beamform import default_grid
    from radareye.dsp.types import MountGeometry
    from radareye.estimate import LevelEstimate
    from radareye.frame import RadarFrame
    from radareye.measure import MeasuredTracker
    from radareye.pipeline import Pipeline
    from radareye.track.base import make_tracker

    cfg = default_config()
    geo = MountGeometry(radar_height_m=0.34, container_radius_m=0.04, container_height_m=0.12)
    grid = default_grid(cfg, geo)
    rng = np.random.default_rng(seed)
    sigma = math.sqrt(cfg.num_rx * cfg.num_samples / 10**3)
    r_c, r0 = 0.300, 0.340
    frames, truth = [], []
    for i in range(n_frames):
        r_s = max(r0 - 8e-4 * max(i - 12, 0), 0.26)
        r = synth_r(cfg, [Echo(r_s, 1.0), Echo(r_c, 0.9j, 0.05)], sigma, rng)
        frames.append(RadarFrame(index=i, time_s=0.02 * i, adc=np.repeat(r[None], cfg.chirps_per_frame, axis=0)))
        truth.append(r_s)
    opts = {"max_flow_ml_per_s": 400.0}
    pipes = {
        "physics+none": Pipeline(cfg, geo, tracker="physics", grid=grid, tracker_options=opts, measure="none"),
        "esprit+physics": Pipeline(
            cfg,
            geo,
            tracker=MeasuredTracker(make_stage("esprit", cfg, grid, geo), make_tracker("physics", grid, geo, **opts)),
            grid=grid,
        ),
    }
    start = LevelEstimate(level_cm=(geo.radar_height_m - r0) * 100.0, range_m=r0)
    times: dict[str, list[float]] = {n: [] for n in pipes}
    errs: dict[str, list[float]] = {n: [] for n in pipes}
    for p in pipes.values():
        p.reset(start)
    for f, r_true in zip(frames, truth, strict=True):
        for name, p in pipes.items():
            t0 = time.perf_counter()
            est = p.process(f)
            times[name].append(time.perf_counter() - t0)
            if f.index >= 12:
                errs[name].append(abs(est.range_m - r_true) if est.valid else math.inf)
    return {
        name: {
            "pipeline_ms": float(np.median(times[name][12:]) * 1e3),
            "pipeline_p99_ms": float(np.percentile(times[name][12:], 99) * 1e3),
            "median_error_mm": float(np.median(errs[name]) * 1e3),
            "max_error_mm": float(np.max(errs[name]) * 1e3),
        }
        for name in pipes
    }


def run_snr_sweep(snrs_db: list[float], trials: int, stages: list[str] | None, seed: int = 0) -> dict:
    """The two-echo scenario at several integrated SNRs: {snr: {stage: two_echo stats}}."""
    out = {}
    for snr in snrs_db:
        res = run(trials, snr, snrs_single_db=(), stages=stages, seed=seed)
        out[f"{snr:g}"] = {name: r["two_echo"] for name, r in res["stages"].items()}
    return out


def format_sweep(sweep: dict) -> str:
    snrs = list(sweep)
    names = list(next(iter(sweep.values())))
    lines = ["two echoes (all separations and strengths) by integrated SNR: median |range error| [mm] (p95)"]
    lines.append(f"{'stage':<12}" + "".join(f"{s + ' dB':>18}" for s in snrs))
    for n in names:
        cells = "".join(f"{sweep[s][n]['median_mm']:9.2f} ({sweep[s][n]['p95_mm']:6.2f})" for s in snrs)
        lines.append(f"{n:<12}" + cells)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.measure", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=40, help="trials per (separation, strength) cell")
    p.add_argument("--snr-db", type=float, default=30.0, help="integrated SNR of the wanted echo [dB]")
    p.add_argument("--pre-frames", type=int, default=16, help="pre-pour frames the static model learns from")
    p.add_argument("--frames", type=int, default=4, help="frames measured per trial (the last is scored)")
    p.add_argument("--stages", nargs="*", help="stages to run (default: all registered)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--snr-sweep", type=float, nargs="*", default=[20.0, 40.0], help="extra SNRs [dB] of the two-echo sweep"
    )
    p.add_argument("--json", help="also write the results to this JSON file")
    a = p.parse_args(argv)
    try:  # "one core": BLAS pools are limited to one thread above, the process is pinned to one CPU here
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    print(f"one CPU, BLAS threads 1; 1-min load average of the machine at the start: {load:.1f}")
    res = run(a.trials, a.snr_db, pre_frames=a.pre_frames, frames=a.frames, stages=a.stages, seed=a.seed)
    print(format_table(res))
    if a.snr_sweep:
        sweep = run_snr_sweep(sorted({*a.snr_sweep, a.snr_db}), max(a.trials // 2, 4), a.stages, a.seed)
        res["two_echo_by_snr"] = sweep
        print()
        print(format_sweep(sweep))
    pipe = run_pipeline_latency(seed=a.seed)
    res["pipeline"] = pipe
    print()
    print("raw ADC frame -> level (beamforming, measurement, tracker), surface through a static echo, 30 dB:")
    for name, r in pipe.items():
        print(
            f"  {name:<16} {r['pipeline_ms']:.3f} ms median, {r['pipeline_p99_ms']:.3f} ms p99; "
            f"range error median {r['median_error_mm']:.2f} mm, max {r['max_error_mm']:.2f} mm"
        )
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
