"""Training data and training of the learned baseline (``radareye train-learned``).

A training set is built from a suite file (``benchmarks/suites/train-learned.toml`` by default: scenario
variants and seeds disjoint from every evaluation suite). Each trial streams a simulated pour through the
same beamformer and grid the pipeline uses, and records per frame the normalized spectrum and the true
surface range (radar height - true level). Windows of the last ``history`` spectra are the inputs.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.runner import _geometry, _radar_config
from benchmarks.suite import TrialSpec, load_suite
from radareye.errors import RadarEyeError
from radareye.track.learned import (
    DEFAULT_HISTORY,
    ModelMeta,
    history_windows,
    normalize_spectrum,
    parameter_count,
    range_to_target,
    save_model,
    train_model,
    waveform_fingerprint,
)

DEFAULT_MODEL_PATH = Path("models/learned.pt")


def trial_spectra(spec: TrialSpec) -> tuple[np.ndarray, np.ndarray, Any, Any]:
    """Stream one trial: normalized spectra float32 [T, n_angle, n_range], true ranges [T] [m], grid, cfg."""
    from radareye.frame import RadarFrame
    from radareye.pipeline import Pipeline
    from sim.echo.base import load_synthesizer
    from sim.scenario import load_scenario
    from sim.scene import PourScene

    scenario = load_scenario(spec.scenario, overrides=spec.overrides_for("scenario"))
    cfg = _radar_config(scenario)
    synth = load_synthesizer(spec.synth)(cfg, **spec.overrides_for("synth"))
    geometry = _geometry(scenario, spec.overrides_for("geometry"))
    pipe = Pipeline(cfg, geometry, tracker="peak", **spec.overrides_for("pipeline"))
    n_frames = spec.n_frames
    if spec.duration_s is not None:
        n_frames = int(round(spec.duration_s / cfg.frame_period_s))
    rng = np.random.default_rng([spec.seed, 1])
    spectra, ranges = [], []
    for i, state in enumerate(PourScene(scenario, seed=spec.seed).states(cfg.frame_period_s, n_frames)):
        frame = RadarFrame(index=i, time_s=float(state.time_s), adc=synth.frame(state, rng))
        spectra.append(normalize_spectrum(pipe.spectrum(frame).power))
        ranges.append(geometry.radar_height_m - state.truth.level_cm / 100.0)
    return np.stack(spectra), np.asarray(ranges), pipe.grid, cfg


def build_training_set(
    suite: str = "train-learned", seeds: int | None = None, history: int = DEFAULT_HISTORY, log: Any = None
) -> tuple[np.ndarray, np.ndarray, ModelMeta]:
    """Windows float32 [N, history, n_angle, n_range], targets float32 [N] and the model meta for ``suite``.

    Every trial must produce spectra on the same grid and waveform (one mount); otherwise a clear error.
    """
    s = load_suite(suite)
    trials = s.trials(seeds=seeds, trackers=["peak"])
    xs, ys = [], []
    grid = cfg = None
    for k, spec in enumerate(trials):
        spectra, ranges, g, c = trial_spectra(spec)
        if grid is None:
            grid, cfg = g, c
        elif g.shape != grid.shape or not np.allclose(g.ranges_m, grid.ranges_m):
            raise RadarEyeError(
                f"{s.path}: trial {spec.trial_id} has another grid than the first trial; one mount only"
            )
        xs.append(history_windows(spectra, history))
        ys.append(range_to_target(ranges, grid.ranges_m))
        if log:
            log(f"trial {k + 1}/{len(trials)} {spec.trial_id}: {len(ranges)} frames")
    meta = ModelMeta(
        history=history,
        angles_rad=[float(a) for a in grid.angles_rad],
        ranges_m=[float(r) for r in grid.ranges_m],
        waveform=waveform_fingerprint(cfg),
        train_info={"suite": s.name, "suite_sha256": s.sha256, "seeds": sorted({t.seed for t in trials})},
    )
    return np.concatenate(xs), np.concatenate(ys), meta


def train_learned(
    out: str | Path = DEFAULT_MODEL_PATH,
    suite: str = "train-learned",
    seeds: int | None = None,
    epochs: int = 15,
    history: int = DEFAULT_HISTORY,
    seed: int = 0,
    quiet: bool = False,
) -> dict[str, Any]:
    """Build the training set, train, save to ``out``; returns a summary (sizes, losses, times)."""

    def log(msg: str) -> None:
        if not quiet:
            print(f"train-learned: {msg}", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    x, y, meta = build_training_set(suite, seeds, history, log)
    t_data = time.perf_counter() - t0
    log(f"{x.shape[0]} windows of {x.shape[1:]} in {t_data:.1f} s; training {epochs} epochs")
    model, losses = train_model(x, y, meta, epochs=epochs, seed=seed, log=log)
    t_train = time.perf_counter() - t0 - t_data
    span_cm = (meta.ranges_m[-1] - meta.ranges_m[0]) * 100
    info = {
        **(meta.train_info or {}),
        "windows": int(x.shape[0]),
        "epochs": epochs,
        "final_loss": losses[-1],
        "final_rms_error_cm": float(np.sqrt(losses[-1]) * span_cm),
        "parameters": parameter_count(model),
        "data_s": round(t_data, 2),
        "train_s": round(t_train, 2),
    }
    meta = ModelMeta(meta.history, meta.angles_rad, meta.ranges_m, meta.waveform, meta.format_version, info)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_model(out, model, meta)
    log(f"saved {out}: {info['parameters']} parameters, training rms error {info['final_rms_error_cm']:.2f} cm")
    return info
