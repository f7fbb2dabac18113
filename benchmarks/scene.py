"""Real-time factor of the pouring scene: ``python -m benchmarks.scene [--scenario ID] [--repeats N]``.

Runs the scenario's full pour (MJCF build, path planning, IK, MuJoCo stepping at 2 ms with the computed-
torque controller, the analytic fluid, one SceneState per radar frame) ``--repeats`` times after one warm-up
run (so that the one-off imports of mujoco and scipy and the cached tilt solve for ``fill_level_m`` are not
counted; their costs are printed separately) and
prints the median wall time and the real-time factor = simulated seconds / wall seconds, on this one core.
The components are timed side by side in the same process: the fluid model alone (replaying the simulated
tilt and lip), and MuJoCo stepping alone.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="pour-basic-v1")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    import mujoco  # noqa: F401
    import scipy.interpolate  # noqa: F401

    t_import = time.perf_counter() - t0

    from sim.fluid import PourFluid, SourceFlow, TargetLiquid, liquid_props
    from sim.scenario import load_scenario
    from sim.scene import PourScene

    sc = load_scenario(args.scenario)
    sim_s = sc.n_frames * sc.frame_period_s

    def run_once() -> tuple[float, list]:
        start = time.perf_counter()
        states = list(PourScene(sc, seed=args.seed).states())
        return time.perf_counter() - start, states

    from sim.scene import poured_volume_m3

    poured_volume_m3.cache_clear()
    start = time.perf_counter()
    PourScene(sc, seed=args.seed)  # solves the tilt for fill_level_m (cached per process afterwards)
    t_solve = time.perf_counter() - start
    run_once()  # warm-up
    walls = []
    states: list = []
    for _ in range(args.repeats):
        wall, states = run_once()
        walls.append(wall)
    wall = statistics.median(walls)

    # the fluid alone, driven by the tilt and lip of the simulated frames (interpolated to 2 ms steps)
    fluid_wall = math.nan
    if sc.source is not None:
        t_frames = np.array([s.time_s for s in states])
        tilt = np.array([math.acos(min(1.0, s.source.pose.rotation[2, 2])) for s in states])
        lips = np.array(
            [s.source.pose.to_world(np.array([sc.source.inner_radius_m, 0, sc.source.inner_height_m])) for s in states]
        )
        dt = 0.002
        n = int(sim_s / dt)
        ts = np.arange(n) * dt
        tilt_i = np.interp(ts, t_frames, tilt)
        lip_i = np.stack([np.interp(ts, t_frames, lips[:, i]) for i in range(3)], axis=1).tolist()
        start = time.perf_counter()
        tl = TargetLiquid(
            sc.target.inner_radius_m, sc.target.inner_height_m, 0.0, liquid_props(sc.liquid), np.random.default_rng(0)
        )
        fl = PourFluid(
            SourceFlow(sc.source.inner_radius_m, sc.source.inner_height_m, sc.source_initial_volume_ml * 1e-6),
            tl,
            (0.0, 0.0),
            sc.target.bottom_thickness_m,
        )
        for j in range(n):
            fl.step(j * dt, dt, float(tilt_i[j]), lip_i[j], (1.0, 0.0))
        fluid_wall = time.perf_counter() - start

    print(f"scenario {sc.id}: {sim_s:.2f} s simulated, {sc.n_frames} frames at {sc.frame_rate_hz:g} Hz, 2 ms physics")
    print(f"import mujoco+scipy (once per process, not counted): {t_import * 1e3:.0f} ms")
    print(f"tilt solve for fill_level_m (once per scenario and process, not counted): {t_solve * 1e3:.0f} ms")
    print(
        f"full scene: median {wall * 1e3:.1f} ms over {args.repeats} runs "
        f"(min {min(walls) * 1e3:.1f}, max {max(walls) * 1e3:.1f})"
    )
    print(f"real-time factor: {sim_s / wall:.1f}x (target > 20x)")
    if not math.isnan(fluid_wall):
        print(
            f"fluid model alone: {fluid_wall * 1e3:.1f} ms ({sim_s / fluid_wall:.0f}x real time, "
            f"{fluid_wall / wall:.0%} of the scene)"
        )
    last = states[-1]
    print(
        f"final level {last.truth.level_cm:.3f} cm, volume {last.truth.volume_ml:.1f} ml, "
        f"source {last.source_liquid_volume_ml:.1f} ml"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
