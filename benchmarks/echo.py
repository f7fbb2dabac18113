"""Echo-synthesis throughput: ``python -m benchmarks.echo [--scenario ID] [--frames N] [--repeats N]``.

Measured side by side in one process, on one core (BLAS/OpenMP threads pinned to 1 before numpy loads),
for the default waveform (4 chirps x 4 RX x 256 samples):

1. ``adc``: :class:`sim.echo.adc.AdcSynthesis` on 30 synthetic paths (10 moving, 20 static), receiver
   noise and int16 quantization included -- against ``direct``, the same beat signal written as one
   ``exp(j 2 pi f_k tau_pcmk)`` over the full [P, C, M, K] phase array (complex128), the obvious numpy
   implementation. Both are checked to agree before timing.
2. ``analytic echoes``: :meth:`AnalyticSynthesizer.echoes` on the scenario's SceneStates (all paths).
3. ``analytic frame``: :meth:`AnalyticSynthesizer.frame` (dynamic paths + the cached static ones + ADC).

Frames/s are reported from CPU time (``time.process_time``) and wall time; the median of ``--repeats``.
On a shared machine the wall figure is the less reliable one.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402

import numpy as np  # noqa: E402

TARGET_FPS = 2000.0


def _timed(fn: Callable[[], None], n: int, repeats: int) -> tuple[float, float]:
    """Median (cpu, wall) frames/s of ``fn`` called ``n`` times, over ``repeats`` runs after a warm-up."""
    fn()
    cpu, wall = [], []
    for _ in range(repeats):
        c0, w0 = time.process_time(), time.perf_counter()
        for _ in range(n):
            fn()
        cpu.append(n / max(time.process_time() - c0, 1e-9))
        wall.append(n / max(time.perf_counter() - w0, 1e-9))
    return statistics.median(cpu), statistics.median(wall)


def _synthetic_echoes(n_paths: int, n_moving: int, seed: int):
    from sim.echo.base import Echoes

    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_paths, 3)) * 0.3
    d[:, 2] = 1.0
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    v = np.zeros(n_paths)
    v[:n_moving] = rng.uniform(-0.2, 0.2, n_moving)
    return Echoes(
        delay_s=2 * rng.uniform(0.05, 0.6, n_paths) / 299_792_458.0,
        amplitude=(rng.normal(size=n_paths) + 1j * rng.normal(size=n_paths)) * 1e-4,
        direction=d,
        velocity_m_per_s=v,
        label=np.array(["x"] * n_paths, dtype=object),
    )


def _direct_beat(echoes, cfg) -> np.ndarray:
    """Reference: the full phase array and one complex exponential per (path, chirp, rx, sample)."""
    c0 = 299_792_458.0
    p = cfg.profile
    n_c, n_m, n_k = cfg.frame_shape
    fk = cfg.freqs_hz
    tk = p.adc_start_time_s + np.arange(n_k) / p.sample_rate_hz
    t = np.arange(n_c)[:, None] * cfg.chirp_period_s + tk[None, :]  # [C, K]
    d = cfg.wavelength_m / 2
    tau = (
        echoes.delay_s[:, None, None, None]
        + 2 * echoes.velocity_m_per_s[:, None, None, None] * t[None, :, None, :] / c0
        - np.arange(n_m)[None, None, :, None] * d * echoes.direction[:, 0, None, None, None] / c0
    )
    ph = fk * tau - 0.5 * p.slope_hz_per_s * echoes.delay_s[:, None, None, None] ** 2
    return np.einsum("p,pcmk->cmk", echoes.amplitude, np.exp(2j * np.pi * ph))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="pour-basic-v1")
    ap.add_argument("--frames", type=int, default=500, help="scenario frames to synthesize per repeat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--paths", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cpu", type=int, help="pin the process to this CPU (default: the first one allowed)")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {args.cpu if args.cpu is not None else allowed[0]})

    from radareye.config import default_config
    from sim.echo.adc import AdcSynthesis
    from sim.echo.analytic import AnalyticSynthesizer

    cfg = default_config()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    cpus = os.cpu_count() or 0
    print(
        f"waveform {cfg.frame_shape} [chirps, rx, samples]; one core; median of {args.repeats} repeats; "
        f"load average {load:.1f} on {cpus} CPUs (other load slows both columns, wall the most)"
    )
    print(f"{'what':<44} {'frames/s (cpu)':>15} {'frames/s (wall)':>16}")

    echoes = _synthetic_echoes(args.paths, args.paths // 3, args.seed)
    adc = AdcSynthesis(cfg, quantize=False, leakage=False, antenna=None, hpf=False)
    fast = adc.beat(echoes)
    ref = _direct_beat(echoes, cfg)
    err = float(np.max(np.abs(fast - ref)) / np.max(np.abs(ref)))
    adc_full = AdcSynthesis(cfg)
    rng = np.random.default_rng(args.seed)
    n_rep = max(args.frames, 200)
    c_fast, w_fast = _timed(lambda: adc_full(echoes, rng), n_rep, args.repeats)
    c_dir, w_dir = _timed(lambda: _direct_beat(echoes, cfg), max(n_rep // 5, 20), args.repeats)
    print(f"{f'adc, {args.paths} paths ({args.paths // 3} moving), noise + int16':<44} {c_fast:>15.0f} {w_fast:>16.0f}")
    print(f"{'direct exp over [P, C, M, K] (beat only)':<44} {c_dir:>15.0f} {w_dir:>16.0f}")
    print(f"{'  ratio adc / direct':<44} {c_fast / c_dir:>15.1f} {w_fast / w_dir:>16.1f}   (max rel. diff {err:.1e})")

    from sim.scenario import load_scenario
    from sim.scene import PourScene

    states = list(PourScene(load_scenario(args.scenario), args.seed).states(n_frames=args.frames))
    syn = AnalyticSynthesizer(cfg)
    n_paths = [len(syn.echoes(s)) for s in states]
    it = {"i": 0}

    def one_echoes() -> None:
        syn.echoes(states[it["i"] % len(states)], rng)
        it["i"] += 1

    def one_frame() -> None:
        syn.frame(states[it["i"] % len(states)], rng)
        it["i"] += 1

    c_e, w_e = _timed(one_echoes, len(states), args.repeats)
    c_f, w_f = _timed(one_frame, len(states), args.repeats)
    print(f"{f'analytic echoes, {args.scenario}':<44} {c_e:>15.0f} {w_e:>16.0f}")
    print(f"{f'analytic frame, {args.scenario}':<44} {c_f:>15.0f} {w_f:>16.0f}")
    print(
        f"paths per frame in {args.scenario}: mean {np.mean(n_paths):.1f}, min {min(n_paths)}, max {max(n_paths)} "
        f"(+1 leakage); target {TARGET_FPS:.0f} frames/s: "
        f"{'met' if c_f >= TARGET_FPS else 'NOT met'} by the analytic frame (cpu time), "
        f"{'met' if c_fast >= TARGET_FPS else 'NOT met'} by the ADC stage alone"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
