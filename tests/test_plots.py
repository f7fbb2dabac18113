"""Figures regenerate from a saved results folder alone (PNG + PDF, column width)."""

from __future__ import annotations

import io
import shutil

import pytest

from benchmarks.runner import BenchError, run_suite
from benchmarks.suite import parse_suite
from tests.test_bench_runner import TOY, toy_trial

EXPECTED = (
    "fig2_spectra",
    "fig3_evolution",
    "fig5_static",
    "fig6a_pour_curves",
    "fig6b_errors",
    "fig6c_latency",
    "sweep_snr",
)


def test_plot_from_moved_results_folder(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.image import imread

    from benchmarks.plots import plot_results

    run_suite(
        parse_suite(TOY, "toy.toml"), tmp_path / "run", executor="inline", fn=toy_trial, progress_stream=io.StringIO()
    )
    moved = tmp_path / "elsewhere"
    shutil.copytree(tmp_path / "run", moved)  # nothing but the folder is needed
    files = plot_results(moved, dpi=100)
    names = {p.name for p in files}
    for stem in EXPECTED:
        assert f"{stem}.png" in names and f"{stem}.pdf" in names, stem
    for p in files:
        assert p.stat().st_size > 2000, p
        if p.suffix == ".pdf":
            assert p.read_bytes()[:5] == b"%PDF-"
    img = imread(moved / "figures" / "fig6b_errors.png")
    width_in = img.shape[1] / 100.0
    assert 3.0 < width_in < 4.2  # a paper column, 3.5 in (tight bounding box)


def test_missing_data_skips_figures_with_a_note(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    from benchmarks.plots import plot_results

    only_static = TOY.split('[[group]]\nname = "pour"')[0]
    run_suite(
        parse_suite(only_static, "s.toml"), tmp_path, executor="inline", fn=toy_trial, progress_stream=io.StringIO()
    )
    names = {p.stem for p in plot_results(tmp_path, dpi=72)}
    assert "fig5_static" in names and "fig6c_latency" in names
    assert "fig2_spectra" not in names
    note = (tmp_path / "figures" / "README.txt").read_text()
    assert "fig2: no pour trial with saved spectra" in note


def test_not_a_results_folder(tmp_path) -> None:
    from benchmarks.plots import plot_results

    with pytest.raises(BenchError, match="summary.json: not found"):
        plot_results(tmp_path)
