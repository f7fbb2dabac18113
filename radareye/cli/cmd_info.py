"""``radareye info`` (the derived waveform of a .cfg) and ``radareye replay-stats`` (a capture's contents)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import numpy as np


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help="print the waveform an mmWave .cfg defines")
    p.add_argument("--cfg", required=True, help="mmWave SDK .cfg file")
    p.add_argument("--device", help="device name (default: inferred from the start frequency)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run_info)

    p = sub.add_parser("replay-stats", help="frame count, duration, per-RX power of a DCA1000 capture")
    p.add_argument("--adc", required=True, help="DCA1000 raw .bin (or a capture directory)")
    p.add_argument("--cfg", help="its .cfg (default: capture.cfg beside the .bin)")
    p.add_argument("--device", help="device name (default: inferred)")
    p.add_argument("--iq-order", choices=["IQ", "QI"], help="override the cfg's sample swap")
    p.add_argument("--layout", choices=["iiqq", "iqiq", "4lane"], help="raw layout")
    p.add_argument("--packet-headers", action="store_true", help="file stores 14-byte packet headers")
    p.add_argument("--adc-bits", type=int, choices=[12, 14, 16], help="override the cfg's ADC bits")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.set_defaults(func=run_replay_stats)


def _si(x: float, unit: str) -> str:
    for scale, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u")):
        if abs(x) >= scale:
            return f"{x / scale:.6g} {prefix}{unit}"
    return f"{x:.6g} {unit}"


def run_info(args: argparse.Namespace) -> int:
    from radareye.config import parse_cfg

    cfg = parse_cfg(args.cfg, device=args.device)
    s = cfg.summary()
    if args.json:
        json.dump(s, sys.stdout, indent=2)
        print()
        return 0
    p = cfg.profile
    rows = [
        ("file", s["source"]),
        ("device", f"{cfg.device_name} ({cfg.device.description})"),
        ("frame mode", {1: "frame", 2: "continuous wave", 3: "advanced frame"}[cfg.dfe_output_mode]),
        ("start frequency", _si(p.start_freq_hz, "Hz")),
        ("slope", f"{p.slope_hz_per_s / 1e12:.6g} MHz/us"),
        ("samples / sample rate", f"{p.num_adc_samples} at {_si(p.sample_rate_hz, 'sps')}"),
        ("sampled band", f"{_si(cfg.freqs_hz[0], 'Hz')} .. {_si(cfg.freqs_hz[-1], 'Hz')}"),
        ("sampled bandwidth", _si(cfg.sampled_bandwidth_hz, "Hz")),
        ("ramp bandwidth", _si(cfg.ramp_bandwidth_hz, "Hz")),
        ("range resolution", f"{cfg.range_resolution_m * 100:.3f} cm"),
        ("max range", f"{cfg.max_range_m:.3f} m"),
        ("frame period / rate", f"{cfg.frame_period_s * 1e3:.4g} ms / {cfg.frame_rate_hz:.4g} Hz"),
        ("frames", "infinite" if not s["num_frames"] else str(s["num_frames"])),
        (
            "chirps",
            f"{cfg.chirps_per_loop} per loop x {cfg.num_loops} loops = {cfg.chirps_per_frame} per frame",
        ),
        ("TX order per loop", " ".join(f"TX{t}" if t >= 0 else "multi" for t in cfg.tx_order) or "-"),
        ("RX enabled", " ".join(f"RX{r}" for r in cfg.rx_channels)),
        ("ADC", f"{cfg.adc.bits} bit, {s['adc_format']}"),
        ("I/Q order", {"IQ": "I first (sampleSwap 0)", "QI": "Q first (sampleSwap 1)"}[cfg.iq_order]),
        ("frame shape", f"{cfg.frame_shape} [chirps, rx, samples], {cfg.bytes_per_frame} bytes"),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    for feat in cfg.unsupported_features:
        print(f"{'note':<{width}}  not supported by the pipeline yet: {feat}")
    return 0


def run_replay_stats(args: argparse.Namespace) -> int:
    from radareye.io.replay import PartialCaptureWarning, ReplaySource

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PartialCaptureWarning)
        src = ReplaySource.from_args(args)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    cfg = src.config
    power = np.zeros(cfg.num_rx)
    lost_frames = []
    with src:
        for frame in src:
            power += np.mean(np.abs(frame.adc) ** 2, axis=(0, 2))
            if not frame.complete:
                lost_frames.append(frame.index)
    n = len(src)
    power_db = 10 * np.log10(np.maximum(power / n, 1e-30))
    out = {
        "file": str(src.path),
        "cfg": cfg.source,
        "frames": n,
        "duration_s": n * cfg.frame_period_s,
        "frame_period_s": cfg.frame_period_s,
        "frame_shape": list(cfg.frame_shape),
        "iq_order": src.iq_order,
        "layout": src.layout,
        "rx_power_db": {f"RX{r}": round(float(p), 3) for r, p in zip(cfg.rx_channels, power_db, strict=True)},
        "partial_tail_bytes": src.leftover_bytes,
        "frames_with_lost_bytes": lost_frames,
    }
    if args.json:
        json.dump(out, sys.stdout, indent=2)
        print()
        return 0
    print(f"file        {out['file']}")
    print(f"frames      {n} of shape {tuple(cfg.frame_shape)} [chirps, rx, samples] ({src.layout}, {src.iq_order})")
    print(f"duration    {out['duration_s']:.3f} s at {cfg.frame_rate_hz:.4g} Hz")
    print("RX power    " + ", ".join(f"{k} {v:.2f} dB" for k, v in out["rx_power_db"].items()) + " (ADC counts^2)")
    if src.leftover_bytes:
        print(f"partial     yes: {src.leftover_bytes} bytes after the last whole frame were not read")
    else:
        print("partial     no: the file holds whole frames only")
    if lost_frames:
        more = " ..." if len(lost_frames) > 20 else ""
        print(f"lost data   {len(lost_frames)} frames flagged (zero-filled bytes): {lost_frames[:20]}{more}")
    if not math.isfinite(out["duration_s"]):
        print("note        no frame period in the cfg")
    return 0
