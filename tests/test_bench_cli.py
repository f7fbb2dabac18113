"""`radareye bench SUITE`, `radareye plot DIR`: a tiny real suite through the command line."""

from __future__ import annotations

import csv
import json

import pytest

from radareye.cli.main import main
from tests.test_bench_runner import REAL


def test_bench_then_plot_from_the_command_line(tmp_path, capsys) -> None:
    suite = tmp_path / "real.toml"
    suite.write_text(REAL)
    out = tmp_path / "res"
    rc = main(["bench", str(suite), "--trackers", "peak,physics", "--out", str(out), "--executor", "inline"])
    assert rc == 0
    printed = capsys.readouterr()
    assert "| peak |" in printed.out and "| physics |" in printed.out
    assert "2/2 trials" in printed.err  # the progress bar is on stderr
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["trial_id"], r["tracker"]) for r in rows] == [
        ("static-c00-s31", "peak"),
        ("static-c00-s31", "physics"),
        ("pour-c00-s31", "peak"),
        ("pour-c00-s31", "physics"),
    ]
    assert all(r["status"] == "ok" for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["provenance"]["suite_file"] == str(suite)
    pytest.importorskip("matplotlib")
    assert main(["plot", str(out)]) == 0
    assert (out / "figures" / "fig3_evolution.png").exists() and (out / "figures" / "fig5_static.pdf").exists()


def test_unknown_suite_and_bad_folder_are_one_line_errors(tmp_path, capsys) -> None:
    assert main(["bench", "no-such-suite"]) == 2
    err = capsys.readouterr().err
    assert "unknown suite 'no-such-suite'" in err and "Traceback" not in err
    assert main(["plot", str(tmp_path)]) == 2
    assert "summary.json: not found" in capsys.readouterr().err
    (tmp_path / "b").mkdir()
    bad = tmp_path / "b" / "real.toml"  # the suite's name must match its file name
    bad.write_text(REAL.replace('role = "pour"', 'role = "pouring"'))
    assert main(["bench", str(bad)]) == 2
    assert "group[1].role" in capsys.readouterr().err


def test_independent_sweep_runs_a_capture_through_the_track_contract(tmp_path) -> None:
    """benchmarks.independent_sweep: one capture of the independent synthesizer (no interferer) written and run
    with the radar height and container radius only; the pouring error is the default's (< 0.2 cm median)."""
    from benchmarks.independent_sweep import _run_one

    name, pouring, every = _run_one(("pour-noint", str(tmp_path), {}))
    assert name == "pour-noint" and (tmp_path / "pour-noint" / "capture.bin").exists()
    assert pouring["empty"] == 0 and every["empty"] == 0
    assert pouring["median"] < 0.2 and every["max"] < 2.0
