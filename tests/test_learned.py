"""The learned baseline: training reduces the loss, saved models reload exactly, mismatches are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="torch (extra 'learned') is not installed")

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum  # noqa: E402
from radareye.track.learned import (  # noqa: E402
    LearnedTracker,
    ModelMeta,
    ModelMismatchError,
    build_model,
    history_windows,
    load_model,
    normalize_spectrum,
    parameter_count,
    range_to_target,
    save_model,
    train_model,
)

GRID = AoaTofGrid(np.linspace(-0.3, 0.3, 8), np.linspace(0.20, 0.30, 24))
GEOM = MountGeometry(radar_height_m=0.30)


def _toy_spectra(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A bright blob at a random range cell on noise: [n, 8, 24] spectra and the blob's range [m]."""
    ranges = rng.uniform(GRID.ranges_m[2], GRID.ranges_m[-3], n)
    j = (ranges - GRID.ranges_m[0]) / GRID.range_step_m
    cols = np.arange(GRID.shape[1])[None, None, :]
    blob = np.exp(-0.5 * (cols - j[:, None, None]) ** 2) * np.hanning(GRID.shape[0])[None, :, None]
    return (blob + 0.05 * rng.random((n, *GRID.shape))).astype(np.float32), ranges


def _meta(history: int = 2) -> ModelMeta:
    return ModelMeta(history, list(GRID.angles_rad), list(GRID.ranges_m), {"frame_shape": [4, 4, 256]})


def test_training_reduces_loss() -> None:
    spectra, ranges = _toy_spectra(256, np.random.default_rng(0))
    windows = history_windows(spectra, 2)
    _, losses = train_model(windows, range_to_target(ranges, GRID.ranges_m), _meta(), epochs=8, batch_size=32)
    assert losses[-1] < 0.5 * losses[0]


def test_history_windows_repeat_first_frame() -> None:
    s = np.arange(3 * 2 * 2, dtype=np.float32).reshape(3, 2, 2)
    w = history_windows(s, 3)
    assert w.shape == (3, 3, 2, 2)
    np.testing.assert_array_equal(w[0], np.stack([s[0], s[0], s[0]]))
    np.testing.assert_array_equal(w[2], s)


def test_save_reload_identical_and_tracker(tmp_path: Path) -> None:
    import torch

    spectra, ranges = _toy_spectra(64, np.random.default_rng(1))
    model, _ = train_model(history_windows(spectra, 2), range_to_target(ranges, GRID.ranges_m), _meta(), epochs=1)
    path = tmp_path / "m.pt"
    save_model(path, model, _meta())
    again, meta = load_model(path)
    x = torch.from_numpy(history_windows(np.stack([normalize_spectrum(s) for s in spectra[:5]]), 2))
    with torch.no_grad():
        np.testing.assert_array_equal(model(x).numpy(), again(x).numpy())
    assert meta == _meta()
    tracker = LearnedTracker(GRID, GEOM, model_path=path)
    est = [tracker.update(Spectrum(s, GRID, np.zeros((4, 8), np.complex64))) for s in spectra[:5]]
    with torch.no_grad():
        expect = again(x).numpy()
    got = [(e.range_m - GRID.ranges_m[0]) / (GRID.ranges_m[-1] - GRID.ranges_m[0]) for e in est]
    np.testing.assert_allclose(got, expect, rtol=1e-5, atol=1e-6)
    assert all(abs(e.level_cm - (GEOM.radar_height_m - e.range_m) * 100) < 1e-9 for e in est)
    nothing = tracker.update(Spectrum(np.zeros(GRID.shape, np.float32), GRID, np.zeros((4, 8), np.complex64)))
    assert not nothing.valid


def test_mismatched_grid_and_waveform_refused(tmp_path: Path) -> None:
    path = tmp_path / "m.pt"
    save_model(path, build_model(2, *GRID.shape), _meta())
    other = AoaTofGrid(GRID.angles_rad, np.linspace(0.25, 0.35, 24))
    with pytest.raises(ModelMismatchError, match="grid"):
        LearnedTracker(other, GEOM, model_path=path)

    class _Cfg:
        frame_shape = (8, 4, 128)
        start_freq_hz = 60e9
        sampled_bandwidth_hz = 3e9
        sample_rate_hz = 1e7

    with pytest.raises(ModelMismatchError, match="waveform"):
        LearnedTracker(GRID, GEOM, model_path=path, config=_Cfg())
    with pytest.raises(ModelMismatchError, match="no such model"):
        LearnedTracker(GRID, GEOM, model_path=tmp_path / "none.pt")


def test_parameter_count_documented() -> None:
    assert 70_000 < parameter_count(build_model(8, 16, 64)) < 80_000


def test_covering_grid_is_resampled_onto_the_model_grid(tmp_path: Path) -> None:
    import torch

    path = tmp_path / "m.pt"
    model = build_model(2, *GRID.shape)
    save_model(path, model, _meta())
    wide = AoaTofGrid(np.linspace(-0.4, 0.4, 11), np.linspace(0.15, 0.32, 40))
    tracker = LearnedTracker(wide, GEOM, model_path=path)
    rng = np.random.default_rng(3)
    spectra = rng.random((3, *wide.shape)).astype(np.float32)
    est = [tracker.update(Spectrum(s, wide, np.zeros((4, 8), np.complex64))) for s in spectra]

    # independent resampling: separable linear interpolation with np.interp along each axis
    def resample(p: np.ndarray) -> np.ndarray:
        rows = np.stack([np.interp(GRID.ranges_m, wide.ranges_m, row) for row in p])
        cols = np.stack([np.interp(GRID.angles_rad, wide.angles_rad, col) for col in rows.T]).T
        return normalize_spectrum(cols)

    x = history_windows(np.stack([resample(s) for s in spectra]), 2)
    with torch.no_grad():
        expect = model(torch.from_numpy(x)).numpy()
    got = [(e.range_m - GRID.ranges_m[0]) / (GRID.ranges_m[-1] - GRID.ranges_m[0]) for e in est]
    np.testing.assert_allclose(got, expect, rtol=1e-4, atol=1e-5)
    assert all(0 <= e.bin[1] < wide.shape[1] for e in est)
