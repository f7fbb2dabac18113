"""The learned baseline: a compact CNN from a short history of AoA-ToF spectra to the surface range.

The paper compares its tracker with a compact deep network adapted from an audio pouring model. This is a
small re-design in that spirit, sized for the CPU:

Input: the last ``history`` spectra on the tracker's grid, each divided by its own maximum (so the network
sees shape, not absolute power), float32 [history, n_angle, n_range] (history acts as input channels).

Architecture (:func:`build_model`)::

    Conv2d(history -> 16, 3x3, pad 1) + ReLU
    Conv2d(16 -> 16, 3x3, pad 1) + ReLU
    max over the angle axis                    -> [16, n_range]
    Conv1d(16 -> 32, 5, pad 2) + ReLU
    Conv1d(32 -> 32, 5, pad 2, stride 2) + ReLU
    flatten -> Linear(32 * ceil(n_range / 2) -> 64) + ReLU -> Linear(64 -> 1) -> sigmoid

For the default 8-frame history on a 16 x 64 grid this is about 75 k parameters (``parameter_count``).
The output is the surface's one-way range as a fraction of the grid's range window, so the level follows
from the mounting geometry like every other tracker's (and a change of radar height does not need
retraining as long as the container stays inside the grid).

Weights are saved with the metadata they expect (:class:`ModelMeta`: grid, history, waveform
fingerprint); a model trained for another grid or waveform is refused with a clear error. torch is
imported only when a model is built, trained or loaded.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.errors import RadarEyeError
from radareye.estimate import LevelEstimate
from radareye.track.base import Tracker, spectrum_usable

DEFAULT_HISTORY = 8


class ModelMismatchError(RadarEyeError):
    """A saved model that does not fit the grid or waveform it is asked to run on."""


@dataclass(frozen=True)
class ModelMeta:
    """What a saved model expects.

    Attributes:
        history: number of consecutive spectra per input.
        angles_rad, ranges_m: the grid it was trained on (lists of floats).
        waveform: fingerprint of the radar waveform (``waveform_fingerprint``), or {} when unknown.
        format_version: of the saved file.
        train_info: free-form provenance (suite, seeds, epochs, final loss).
    """

    history: int
    angles_rad: list[float]
    ranges_m: list[float]
    waveform: dict[str, Any]
    format_version: int = 1
    train_info: dict[str, Any] | None = None

    @property
    def grid_shape(self) -> tuple[int, int]:
        return (len(self.angles_rad), len(self.ranges_m))


def waveform_fingerprint(cfg: Any) -> dict[str, Any]:
    """The waveform quantities a spectrum's appearance depends on (RadarConfig -> dict of plain numbers)."""
    return {
        "frame_shape": list(cfg.frame_shape),
        "start_freq_hz": round(float(cfg.start_freq_hz), 1),
        "sampled_bandwidth_hz": round(float(cfg.sampled_bandwidth_hz), 1),
        "sample_rate_hz": round(float(cfg.sample_rate_hz), 1),
    }


def build_model(history: int, n_angle: int, n_range: int) -> Any:
    """The network described in the module docstring (a ``torch.nn.Module``)."""
    import torch
    from torch import nn

    class LevelNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.conv2d = nn.Sequential(
                nn.Conv2d(history, 16, 3, padding=1), nn.ReLU(), nn.Conv2d(16, 16, 3, padding=1), nn.ReLU()
            )
            self.conv1d = nn.Sequential(
                nn.Conv1d(16, 32, 5, padding=2), nn.ReLU(), nn.Conv1d(32, 32, 5, padding=2, stride=2), nn.ReLU()
            )
            n_out = 32 * math.ceil(n_range / 2)
            self.head = nn.Sequential(nn.Flatten(), nn.Linear(n_out, 64), nn.ReLU(), nn.Linear(64, 1))

        def forward(self, x: torch.Tensor) -> torch.Tensor:  # x: [B, history, n_angle, n_range]
            h = self.conv2d(x).amax(dim=2)
            return torch.sigmoid(self.head(self.conv1d(h))).squeeze(-1)

    return LevelNet()


def parameter_count(model: Any) -> int:
    return int(sum(p.numel() for p in model.parameters()))


def normalize_spectrum(power: np.ndarray) -> np.ndarray:
    """float32 [n_angle, n_range] divided by its maximum (zeros stay zeros)."""
    p = np.asarray(power, dtype=np.float32)
    peak = float(p.max()) if p.size else 0.0
    return p / peak if peak > 0 and math.isfinite(peak) else np.zeros_like(p)


def history_windows(spectra: np.ndarray, history: int) -> np.ndarray:
    """Stack sliding windows: spectra float32 [T, n_angle, n_range] -> [T, history, n_angle, n_range].

    Window t holds frames t-history+1..t; frames before the first are the first frame repeated (what the
    tracker sees while its history fills up).
    """
    s = np.asarray(spectra, dtype=np.float32)
    pad = np.concatenate([np.repeat(s[:1], history - 1, axis=0), s], axis=0)
    idx = np.arange(s.shape[0])[:, None] + np.arange(history)[None, :]
    return pad[idx]


def range_to_target(ranges_m: np.ndarray, grid_ranges_m: np.ndarray) -> np.ndarray:
    """Surface range [m] -> network target in [0, 1] over the grid's range window."""
    lo, hi = float(grid_ranges_m[0]), float(grid_ranges_m[-1])
    return ((np.asarray(ranges_m, dtype=np.float64) - lo) / (hi - lo)).astype(np.float32)


def target_to_range(target: np.ndarray | float, grid_ranges_m: np.ndarray) -> np.ndarray | float:
    lo, hi = float(grid_ranges_m[0]), float(grid_ranges_m[-1])
    return lo + np.asarray(target, dtype=np.float64) * (hi - lo)


def train_model(
    windows: np.ndarray,
    targets: np.ndarray,
    meta: ModelMeta,
    epochs: int = 20,
    batch_size: int = 128,
    lr: float = 2e-3,
    seed: int = 0,
    log: Any = None,
) -> tuple[Any, list[float]]:
    """Train a fresh :func:`build_model` network with Adam on mean-squared error.

    Args:
        windows: float32 [N, history, n_angle, n_range] normalized spectrum histories.
        targets: float32 [N] range targets in [0, 1] (:func:`range_to_target`).
        meta: what the model is trained for (grid, history).
        epochs, batch_size, lr: optimizer settings; ``seed`` fixes initialization and shuffling.
        log: optional callable(str) for per-epoch progress.

    Returns:
        (model in eval mode, per-epoch mean training loss).
    """
    import torch

    torch.manual_seed(seed)
    x = torch.from_numpy(np.ascontiguousarray(windows, dtype=np.float32))
    y = torch.from_numpy(np.ascontiguousarray(targets, dtype=np.float32))
    if x.shape[1:] != (meta.history, *meta.grid_shape):
        raise ModelMismatchError(f"training windows of shape {tuple(x.shape[1:])} do not fit the model meta")
    model = build_model(meta.history, *meta.grid_shape)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    for epoch in range(epochs):
        model.train()
        perm = torch.randperm(x.shape[0], generator=gen)
        total = 0.0
        for start in range(0, x.shape[0], batch_size):
            idx = perm[start : start + batch_size]
            opt.zero_grad()
            loss = torch.mean((model(x[idx]) - y[idx]) ** 2)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.shape[0]
        losses.append(total / x.shape[0])
        if log:
            log(f"epoch {epoch + 1}/{epochs}: loss {losses[-1]:.3e}")
    model.eval()
    return model, losses


def save_model(path: str | Path, model: Any, meta: ModelMeta) -> None:
    """Save weights and metadata to one file (``torch.save`` of a plain dict)."""
    import torch

    torch.save({"meta": json.dumps(asdict(meta)), "state_dict": model.state_dict()}, Path(path))


def load_model(path: str | Path) -> tuple[Any, ModelMeta]:
    """Load a model saved by :func:`save_model` (weights only, no pickled code)."""
    import torch

    p = Path(path)
    if not p.exists():
        raise ModelMismatchError(f"{p}: no such model file (train one with `radareye train-learned`)")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
        meta = ModelMeta(**json.loads(blob["meta"]))
    except Exception as exc:  # torch raises many types for a bad file
        raise ModelMismatchError(f"{p}: not a radareye learned model ({exc})") from None
    model = build_model(meta.history, *meta.grid_shape)
    model.load_state_dict(blob["state_dict"])
    model.eval()
    return model, meta


def _interp_matrix(x_out: np.ndarray, x_in: np.ndarray) -> np.ndarray:
    """Linear-interpolation matrix W [len(x_out), len(x_in)]: W @ y(x_in) ~ y(x_out) (x_in ascending)."""
    x_in = np.asarray(x_in, dtype=np.float64)
    x_out = np.asarray(x_out, dtype=np.float64)
    w = np.zeros((x_out.shape[0], x_in.shape[0]), dtype=np.float32)
    if x_in.shape[0] == 1:
        w[:, 0] = 1.0
        return w
    j = np.clip(np.searchsorted(x_in, x_out, side="right") - 1, 0, x_in.shape[0] - 2)
    t = (x_out - x_in[j]) / (x_in[j + 1] - x_in[j])
    w[np.arange(x_out.shape[0]), j] = 1.0 - t
    w[np.arange(x_out.shape[0]), j + 1] = t
    return w


def check_compatible(
    meta: ModelMeta, grid: AoaTofGrid, waveform: dict[str, Any] | None, path: str
) -> tuple[np.ndarray, np.ndarray] | None:
    """Refuse a model trained for another waveform, or for a region the grid does not cover.

    Returns None when ``grid`` is the model's own grid, else the interpolation matrices (angles, ranges)
    that resample a spectrum on ``grid`` onto the model's grid: a grid that covers the model's region
    (e.g. a wider range window for the same mount) is accepted, anything else is refused naming both.
    """
    if waveform is not None and meta.waveform and waveform != meta.waveform:
        diff = {k: (meta.waveform.get(k), waveform.get(k)) for k in waveform if meta.waveform.get(k) != waveform.get(k)}
        raise ModelMismatchError(f"{path}: model was trained for another waveform (trained vs now: {diff})")
    m_a, m_r = np.asarray(meta.angles_rad), np.asarray(meta.ranges_m)
    if (
        meta.grid_shape == grid.shape
        and np.allclose(m_a, grid.angles_rad, atol=1e-9)
        and np.allclose(m_r, grid.ranges_m, atol=1e-9)
    ):
        return None
    tol = 1e-9
    covers = (
        grid.ranges_m[0] <= m_r[0] + tol
        and grid.ranges_m[-1] >= m_r[-1] - tol
        and grid.angles_rad[0] <= m_a[0] + tol
        and grid.angles_rad[-1] >= m_a[-1] - tol
    )
    if not covers:
        raise ModelMismatchError(
            f"{path}: model was trained for a {meta.grid_shape[0]} x {meta.grid_shape[1]} grid over "
            f"{m_r[0]:.4f}..{m_r[-1]:.4f} m, {np.degrees(m_a[0]):.1f}..{np.degrees(m_a[-1]):.1f} deg; this "
            f"pipeline's grid {grid.shape[0]} x {grid.shape[1]} over "
            f"{grid.ranges_m[0]:.4f}..{grid.ranges_m[-1]:.4f} m, "
            f"{np.degrees(grid.angles_rad[0]):.1f}..{np.degrees(grid.angles_rad[-1]):.1f} deg does not cover it "
            "(another set-up: retrain with `radareye train-learned`)"
        )
    return _interp_matrix(m_a, grid.angles_rad), _interp_matrix(m_r, grid.ranges_m)


class LearnedTracker(Tracker):
    """Tracker ``learned``: the CNN of this module applied to the last ``history`` spectra.

    Options:
        model_path: the saved model (default ``$RADAREYE_LEARNED_MODEL`` or ``models/learned.pt``).
        config: the RadarConfig of the spectra; when given, the model's waveform fingerprint must match.

    A pipeline grid that covers the model's region (same mount, wider window) is resampled onto the model's
    grid; one that does not is refused (:func:`check_compatible`).

    ``confidence`` is 1 - |2 * output - 1| clipped near the grid's ends (an output pinned at a window edge
    is the network saying "not in range"). Frames whose spectrum is unusable give NaN and are not added to
    the history.
    """

    def __init__(
        self, grid: AoaTofGrid, geometry: MountGeometry, model_path: str | Path | None = None, config: Any = None
    ) -> None:
        super().__init__(grid, geometry)
        import os

        import torch

        self._torch = torch
        path = Path(model_path or os.environ.get("RADAREYE_LEARNED_MODEL", "models/learned.pt"))
        self.model, self.meta = load_model(path)
        self._resample = check_compatible(
            self.meta, grid, waveform_fingerprint(config) if config is not None else None, str(path)
        )
        self.history = self.meta.history
        self._buf: deque[np.ndarray] = deque(maxlen=self.history)

    def reset(self, initial: LevelEstimate | None = None) -> None:
        self._buf.clear()
        self._bins = []

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        power = self._check(spectrum)
        if not spectrum_usable(power):
            self._bins.append((-1, -1))
            return LevelEstimate.none()
        if self._resample is not None:  # a covering grid: linear interpolation onto the model's grid
            w_a, w_r = self._resample
            p = normalize_spectrum(w_a @ np.asarray(power, dtype=np.float32) @ w_r.T)
        else:
            p = normalize_spectrum(power)
        self._buf.append(p)
        while len(self._buf) < self.history:
            self._buf.appendleft(self._buf[0])
        x = np.stack(self._buf)[None]
        with self._torch.no_grad():
            out = float(self.model(self._torch.from_numpy(x))[0])
        range_m = float(target_to_range(out, np.asarray(self.meta.ranges_m)))
        j = int(np.argmin(np.abs(self.grid.ranges_m - range_m)))
        i = int(np.argmax(power[:, j]))
        self._bins.append((i, j))
        edge = min(out, 1.0 - out)
        return self._estimate(i, j, range_m, confidence=min(1.0, 10.0 * edge))
