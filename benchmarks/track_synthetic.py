"""Tracker accuracy on synthetic interferer scenes: what each physics option adds, against the baselines.

Every scene is closed-form point echoes in the device convention (positive beat frequency; lambda/2 RX
spacing) plus complex white noise, run through the real :class:`radareye.pipeline.Pipeline` (Hann-windowed
beamformer on the default grid). The surface is static for 30 frames (0.6 s, the pre-pour start), then rises
0.3 mm per frame (1.5 cm/s). Scenes (``SCENES``):

- ``clean``: the surface alone (integrated SNR ~50 dB).
- ``crossing``: a 2.5x stronger echo sweeps down through the beam at 30 cm/s (an arm passing), crossing the
  surface's range; 20 cm deep container.
- ``burst``: a 3x stronger echo 11 cm above the surface for 0.3 s (something bright entering the view).
- ``slow-crossing``: a 2.5x stronger echo crossing at 10 cm/s, faster than any fill but within the range bin
  for 40 frames: no spectral tracker can separate the two there (the case of issue #10's model-based stage).
- ``off-opening``: a 4x stronger echo from 0.6 rad off axis (outside the opening) at the surface's range.

Per scene and tracker variant: median / p95 / max absolute level error [cm] and the number of frames with an
error above 1 cm. Variants: the registered trackers plus ``physics`` with one option changed at a time
(``VARIANTS``), so the table shows what the rate bound, the opening window, monotone filling and the
refinement each contribute.

Run: ``.venv/bin/python -m benchmarks.track_synthetic [--json FILE] [--seed N]``.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

GEO_CUP = {"radar_height_m": 0.30, "container_radius_m": 0.04, "container_height_m": 0.10}
GEO_DEEP = {"radar_height_m": 0.40, "container_radius_m": 0.04, "container_height_m": 0.20}
SCENES = ("clean", "crossing", "burst", "slow-crossing", "off-opening")

#: name -> (registered tracker, options)
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "physics": ("physics", {}),
    "physics-paper": ("physics-paper", {}),
    "physics no rate bound": ("physics", {"max_flow_ml_per_s": None}),
    "physics no opening window": ("physics", {"opening_window": False}),
    "physics no refinement": ("physics", {"refine": None}),
    "physics refine=ml": ("physics", {"refine": "ml"}),
    "physics + monotone": ("physics", {"monotone": True}),
    "physics + level filter": ("physics", {"level_filter": True}),
    "peak": ("peak", {}),
    "smooth": ("smooth", {}),
    "kalman": ("kalman", {}),
}


def scene(name: str, seed: int = 0, n_frames: int = 140) -> tuple[dict[str, float], list, Any]:
    """(geometry dict, frames, true levels [m] per frame) of scene ``name``."""
    import numpy as np

    from radareye.config import default_config
    from radareye.constants import C_M_PER_S
    from radareye.frame import RadarFrame

    cfg = default_config()
    geo = GEO_DEEP if name in ("crossing", "burst") else GEO_CUP
    f = cfg.freqs_hz[None, :]
    m = np.arange(cfg.num_rx)[:, None]
    d = cfg.wavelength_m / 2

    def echo(range_m: float, angle_rad: float, amp: float) -> np.ndarray:
        return amp * np.exp(2j * np.pi * f * (2 * range_m - m * d * math.sin(angle_rad)) / C_M_PER_S)

    rng = np.random.default_rng(seed)
    levels = np.concatenate([np.full(30, 0.03), 0.03 + np.arange(n_frames - 30) * 3e-4])
    frames = []
    for t in range(n_frames):
        surface = geo["radar_height_m"] - levels[t]
        x = echo(surface, 0.0, 100.0)
        if name == "crossing" and 40 <= t < 77:
            x = x + echo(0.19 + (t - 40) * 0.006, 0.15, 250.0)
        elif name == "burst" and 50 <= t < 65:
            x = x + echo(surface - 0.11, 0.1, 300.0)
        elif name == "slow-crossing" and 40 <= t < 100:
            x = x + echo(0.20 + (t - 40) * 0.002, 0.15, 250.0)
        elif name == "off-opening" and 40 <= t < 100:
            x = x + echo(surface, 0.6, 400.0)
        noise = rng.standard_normal(cfg.frame_shape) + 1j * rng.standard_normal(cfg.frame_shape)
        adc = np.broadcast_to(x, cfg.frame_shape) + 5.0 * noise
        frames.append(RadarFrame(t, t * cfg.frame_period_s, adc.astype(np.complex64)))
    return geo, frames, levels


def run(seed: int = 0) -> dict[str, Any]:
    """{scene: {variant: {median_cm, p95_cm, max_cm, frames_over_1cm, frames}}} plus provenance."""
    import numpy as np

    from radareye.config import default_config
    from radareye.dsp.types import MountGeometry
    from radareye.pipeline import Pipeline

    cfg = default_config()
    out: dict[str, Any] = {"seed": seed, "scenes": {}}
    for name in SCENES:
        geo, frames, levels = scene(name, seed)
        rows = {}
        for variant, (tracker, opts) in VARIANTS.items():
            pipe = Pipeline(cfg, MountGeometry(**geo), tracker, tracker_options=opts)
            err = np.array([abs(pipe.process(fr).level_cm - levels[fr.index] * 100.0) for fr in frames])
            rows[variant] = {
                "median_cm": float(np.median(err)),
                "p95_cm": float(np.percentile(err, 95)),
                "max_cm": float(err.max()),
                "frames_over_1cm": int((err > 1.0).sum()),
                "frames": len(frames),
            }
        out["scenes"][name] = {"geometry": geo, "results": rows}
    return out


def format_report(res: dict[str, Any]) -> str:
    lines = []
    for name, sc in res["scenes"].items():
        lines.append(
            f"{name} (radar {sc['geometry']['radar_height_m']} m): median / p95 / max |error| cm, frames > 1 cm"
        )
        for variant, r in sc["results"].items():
            lines.append(
                f"  {variant:26s} {r['median_cm']:7.3f} {r['p95_cm']:7.2f} {r['max_cm']:7.2f}   "
                f"{r['frames_over_1cm']:3d} / {r['frames']}"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="also write the result dict to this file")
    args = ap.parse_args(argv)
    res = run(args.seed)
    print(format_report(res))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
