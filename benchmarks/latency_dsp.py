"""Latency of the dsp layer on one core, and the range refinement against the Cramer-Rao bound.

``measure()`` runs the timing in a child Python process whose BLAS/OpenMP pools are limited to one thread
(``OMP_NUM_THREADS`` / ``OPENBLAS_NUM_THREADS`` / ``MKL_NUM_THREADS`` = 1, set before numpy is imported)
and which is pinned to one CPU (``os.sched_setaffinity``, where the OS has it): "one core" means exactly
that, whatever the parent process has imported. Timings are wall-clock ``time.perf_counter`` per frame on
the default waveform (``radareye.config.default_config()``) and the default grid of a typical mount (radar
30 cm above the bottom of a 10 cm deep cup of 4 cm radius), on random frames seeded with ``seed``.

Printed/returned keys: ``beamform_literal_ms`` (median of the literal loop reference on r),
``beamform_ms`` / ``beamform_p99_ms`` (the fast :meth:`Beamformer.power` on the same r), ``ratio``
(literal / fast medians, measured side by side in the same process), ``frame_ms`` / ``frame_p99_ms`` (the
whole :class:`Beamformer` call on a raw frame: chirp combination + spectrum), ``clutter_adaptive_ms`` (one
update of the surface-excluding background, on a closed-form scene), ``grid`` [n_angle, n_range],
``frame_shape`` [chirps, rx, samples], ``max_rel_err`` (fast vs literal on the timed frames), ``beamform_pool_ms`` /
``beamform_pool_p99_ms`` (the fast beamformer in a second child with numpy's default BLAS pool, unpinned:
what an unlimited real-time process pays), and ``crb_table`` (range error std of the
zoom and ML refinements vs the bound over integrated SNR 10-40 dB).

Run: ``.venv/bin/python -m benchmarks.latency_dsp [--frames N] [--json FILE]``.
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


def _percentile_ms(times_s: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(times_s), q) * 1e3)


def _measure_here(n_frames: int, n_literal: int, seed: int, crb_trials: int) -> dict[str, Any]:
    """The measurement itself, in the current process (``measure`` calls it in a one-thread child)."""
    import time

    import numpy as np

    from radareye.config import default_config
    from radareye.dsp.beamform import Beamformer, beamform_literal, default_grid
    from radareye.dsp.clutter import make_clutter
    from radareye.dsp.refine import monte_carlo_range_std
    from radareye.dsp.types import MountGeometry

    cfg = default_config()
    geo = MountGeometry(**GEOMETRY)
    grid = default_grid(cfg, geo)
    bf = Beamformer(cfg, grid)
    rng = np.random.default_rng(seed)
    shape = cfg.frame_shape
    frames = [
        (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64) * 100
        for _ in range(min(n_frames, 64))
    ]
    rs = [bf.combine(a) for a in frames]

    for r in rs[:8]:  # warm-up
        bf.power(r)
    t_fast = []
    for i in range(n_frames):
        r = rs[i % len(rs)]
        t0 = time.perf_counter()
        bf.power(r)
        t_fast.append(time.perf_counter() - t0)
    t_frame = []
    for i in range(n_frames):
        a = frames[i % len(frames)]
        t0 = time.perf_counter()
        bf(a, i)
        t_frame.append(time.perf_counter() - t0)
    t_lit = []
    max_err = 0.0
    for i in range(n_literal):
        r = rs[i % len(rs)]
        t0 = time.perf_counter()
        p_lit = beamform_literal(r, cfg.freqs_hz, grid, bf.spacing_m)
        t_lit.append(time.perf_counter() - t0)
        p_fast = bf.power(r).astype(np.float64)
        max_err = max(max_err, float(np.max(np.abs(p_fast - p_lit)) / np.max(p_lit)))
    # The adaptive clutter filter on a closed-form scene (leakage 4 cm, rim 20 cm, surface 25 cm moving
    # 0.5 mm/frame, table 45 cm, white noise): random frames would make it re-acquire every frame.
    from radareye.constants import C_M_PER_S

    def echo(range_m: float, angle_rad: float, amp: complex) -> np.ndarray:
        m = np.arange(cfg.num_rx)[:, None]
        ph = cfg.freqs_hz[None, :] * (2 * range_m - m * bf.spacing_m * np.sin(angle_rad)) / C_M_PER_S
        return amp * np.exp(2j * np.pi * ph)

    static = echo(0.04, 0.0, 5.0) + echo(0.20, 0.15, 0.3j) + echo(0.45, 0.3, 1.0)
    flt = make_clutter("adaptive", cfg, geo)
    t_clut = []
    for i in range(min(n_frames, 200)):
        r = static + echo(0.25 - 0.0005 * i, 0.0, 1.0)
        r = (r + 0.05 * (rng.standard_normal(r.shape) + 1j * rng.standard_normal(r.shape))).astype(np.complex64)
        t0 = time.perf_counter()
        flt.update(r)
        t_clut.append(time.perf_counter() - t0)

    crb: list[dict[str, Any]] = []
    for method in ("zoom", "ml"):
        for row in monte_carlo_range_std(
            cfg.freqs_hz, [10, 15, 20, 25, 30, 35, 40], crb_trials, seed=seed, method=method
        ):
            crb.append({"method": method, **row})

    lit_ms = _percentile_ms(t_lit, 50)
    fast_ms = _percentile_ms(t_fast, 50)
    try:
        n_cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n_cpus = -1
    return {
        "beamform_literal_ms": lit_ms,
        "beamform_literal_p99_ms": _percentile_ms(t_lit, 99),
        "beamform_ms": fast_ms,
        "beamform_p99_ms": _percentile_ms(t_fast, 99),
        "ratio": lit_ms / fast_ms,
        "frame_ms": _percentile_ms(t_frame, 50),
        "frame_p99_ms": _percentile_ms(t_frame, 99),
        "clutter_adaptive_ms": _percentile_ms(t_clut, 50),
        "max_rel_err": max_err,
        "grid": list(grid.shape),
        "frame_shape": list(cfg.frame_shape),
        "n_frames": n_frames,
        "n_literal": n_literal,
        "seed": seed,
        "threads": {v: os.environ.get(v) for v in THREAD_VARS},
        "cpus_allowed": n_cpus,
        "numpy": np.__version__,
        "geometry": GEOMETRY,
        "crb_table": crb,
    }


def _measure_pool_here(n_frames: int, seed: int) -> dict[str, Any]:
    """The fast beamformer with numpy's default BLAS thread pool (no limits, no pinning): median/p99 ms."""
    import time

    import numpy as np

    from radareye.config import default_config
    from radareye.dsp.beamform import Beamformer, default_grid
    from radareye.dsp.threads import blas_threads
    from radareye.dsp.types import MountGeometry

    cfg = default_config()
    bf = Beamformer(cfg, default_grid(cfg, MountGeometry(**GEOMETRY)))
    rng = np.random.default_rng(seed)
    r = (
        rng.standard_normal((cfg.num_rx, cfg.num_samples)) + 1j * rng.standard_normal((cfg.num_rx, cfg.num_samples))
    ).astype(np.complex64)
    for _ in range(8):
        bf.power(r)
    t = []
    for _ in range(n_frames):
        t0 = time.perf_counter()
        bf.power(r)
        t.append(time.perf_counter() - t0)
    return {
        "beamform_pool_ms": _percentile_ms(t, 50),
        "beamform_pool_p99_ms": _percentile_ms(t, 99),
        "blas_pool_threads": blas_threads(),
    }


def _run_child(code: str, env: dict[str, str]) -> dict[str, Any]:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.run([sys.executable, "-c", code], env=env, cwd=root, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"latency_dsp child failed (rc {proc.returncode}):\n{proc.stderr.strip()}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure(
    n_frames: int = 2000, seed: int = 0, n_literal: int = 5, crb_trials: int = 300, pool: bool = True
) -> dict[str, Any]:
    """Measure on one core in a child process (see the module docstring); returns the result dict.

    ``pool``: also time the fast beamformer in a second child with numpy's default BLAS thread pool
    (``beamform_pool_ms``, ``beamform_pool_p99_ms``, ``blas_pool_threads``): the cost of not limiting BLAS
    threads, side by side with ``beamform_ms`` (see :mod:`radareye.dsp.threads`).
    """
    env = dict(os.environ)
    env.update({v: "1" for v in THREAD_VARS})
    code = (
        "import json, os, sys\n"
        "try:\n    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})\nexcept AttributeError:\n    pass\n"
        "from benchmarks.latency_dsp import _measure_here\n"
        f"print(json.dumps(_measure_here({int(n_frames)}, {int(n_literal)}, {int(seed)}, {int(crb_trials)})))\n"
    )
    res = _run_child(code, env)
    if pool:
        env_pool = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
        code_pool = (
            "import json\nfrom benchmarks.latency_dsp import _measure_pool_here\n"
            f"print(json.dumps(_measure_pool_here({int(n_frames)}, {int(seed)})))\n"
        )
        res.update(_run_child(code_pool, env_pool))
    return res


def format_report(res: dict[str, Any]) -> str:
    """Human-readable summary: the latency lines and the CRB table."""
    lines = [
        f"dsp latency, one core, grid {res['grid'][0]} x {res['grid'][1]}, frame {res['frame_shape']}:",
        f"  literal beamformer  {res['beamform_literal_ms']:10.3f} ms (median of {res['n_literal']})",
        f"  fast beamformer     {res['beamform_ms']:10.4f} ms median, {res['beamform_p99_ms']:.4f} ms p99",
        f"  ratio literal/fast  {res['ratio']:10.0f} x   (max rel. error {res['max_rel_err']:.2e})",
        f"  whole frame (combine + spectrum) {res['frame_ms']:.4f} ms median, {res['frame_p99_ms']:.4f} ms p99",
        f"  adaptive clutter update          {res['clutter_adaptive_ms']:.4f} ms median",
    ]
    if "beamform_pool_ms" in res:
        lines.append(
            f"  fast beamformer, default BLAS pool ({res['blas_pool_threads']} threads, unpinned): "
            f"{res['beamform_pool_ms']:.4f} ms median, {res['beamform_pool_p99_ms']:.4f} ms p99 "
            f"({res['beamform_pool_ms'] / res['beamform_ms']:.1f}x the one-thread time)"
        )
    lines += [
        "range refinement vs the Cramer-Rao bound (one reflector, white noise, rho over rx x samples):",
        "  method  SNR[dB]   std[mm]   CRB[mm]  std/CRB  bias[mm]  phase CRB[mm]",
    ]
    for row in res["crb_table"]:
        lines.append(
            f"  {row['method']:6s} {row['snr_db']:7.0f} {row['std_m'] * 1e3:9.4f} {row['crb_m'] * 1e3:9.4f} "
            f"{row['ratio']:8.2f} {row['bias_m'] * 1e3:9.4f} {row['crb_phase_m'] * 1e3:12.4f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=2000)
    ap.add_argument("--literal", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="also write the result dict to this file")
    args = ap.parse_args(argv)
    res = measure(args.frames, args.seed, args.literal)
    print(format_report(res))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
