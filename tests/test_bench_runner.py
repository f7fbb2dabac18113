"""The runner: trial order, failure handling, tidy CSV + summary, and identical results on every executor.

The executor tests use a toy trial (deterministic arrays from the seed) so that they exercise the runner and
the executors alone; ``test_real_trials_match_across_executors`` runs the real scene -> synth -> pipeline
trial on a tiny suite.
"""

from __future__ import annotations

import csv
import io
import json
import math

import numpy as np
import pytest

from benchmarks.metrics import tracking_metrics
from benchmarks.runner import (
    CSV_COLUMNS,
    BenchError,
    InlineExecutor,
    Progress,
    TrialResult,
    _metric_rows,
    load_results,
    make_executor,
    run_suite,
    run_trials,
)
from benchmarks.suite import TrialSpec, parse_suite

TOY = """
name = "toy"
trackers = ["physics", "peak"]
seeds = 2
base_seed = 7

[[group]]
name = "static"
role = "static-fill"
scenario = "static-fill-v1"
param = "scenario:static.level_m"
values = [0.01, 0.05]

[[group]]
name = "pour"
role = "pour"
scenario = "pour-basic-v1"
save_spectra = true

[[group]]
name = "snr"
role = "sweep"
scenario = "pour-basic-v1"
param = "synth:noise_figure_db"
values = [12.0, 40.0]
"""


def toy_data(spec: TrialSpec) -> dict[str, np.ndarray]:
    """Deterministic arrays shaped like a real trial's (see benchmarks.runner.TRIAL_ARRAYS)."""
    rng = np.random.default_rng(spec.seed)
    n = 60
    t = np.arange(n) / 50.0
    if spec.role == "static-fill":
        truth = np.full(n, 100.0 * float(spec.overrides_for("scenario")["static.level_m"]))
        pouring = np.zeros(n, bool)
    else:
        truth = np.clip((t - 0.3) * 5.0, 0.0, None) + 1.0
        pouring = t > 0.3
    noise = 0.05 * (1.0 + float(spec.overrides_for("synth").get("noise_figure_db", 12.0)) / 12.0)
    est = np.stack([truth + noise * rng.standard_normal(n) for _ in spec.trackers])
    est[-1, 20:25] += 5.0  # the last tracker jumps away for 5 frames
    data = {
        "time_s": t,
        "truth_level_cm": truth,
        "truth_volume_ml": truth * 50.0,
        "pouring": pouring,
        "trackers": np.asarray(spec.trackers, dtype=str),
        "tracker_error": np.asarray([""] * len(spec.trackers), dtype=str),
        "est_level_cm": est,
        "est_range_m": 0.3 - est / 100.0,
        "confidence": np.ones_like(est),
        "latency_ms": 0.1 * (1.0 + np.arange(len(spec.trackers)))[:, None] + 0.01 * rng.random(est.shape),
        "path_range_m": 0.3 - est / 100.0,
        "radar_height_m": np.float64(0.3),
        "container_radius_m": np.float64(0.04),
    }
    if spec.save_spectra:
        ranges = np.linspace(0.2, 0.32, 40)
        angles = np.linspace(-0.4, 0.4, 9)
        prof = np.exp(-(((ranges[None, :] - (0.3 - truth[:, None] / 100.0)) / 0.01) ** 2)).astype(np.float32)
        data.update(
            grid_angles_rad=angles,
            grid_ranges_m=ranges,
            profile=prof,
            spectrum_frames=np.array([0, 40]),
            spectra=np.stack([np.outer(np.hanning(9), prof[0]), np.outer(np.hanning(9), prof[40])]).astype(np.float32),
        )
    return data


def toy_trial(spec: TrialSpec) -> TrialResult:
    """A module-level (picklable) trial: fails on purpose for the second seed of the 40 dB case."""
    if spec.case_label == "40" and spec.seed == 8:
        return TrialResult(spec, "failed", "RuntimeError: on purpose", 0.0, [], {})
    data = toy_data(spec)
    return TrialResult(spec, "ok", "", 0.01, _metric_rows(spec, data), data)


def _strip(rows: list[dict]) -> list[dict]:
    """Rows without the measured times (which differ between runs), NaN made comparable."""
    return [
        {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in r.items()
            if "latency" not in k and "wall" not in k
        }
        for r in rows
    ]


def test_toy_suite_results_csv_and_summary(tmp_path) -> None:
    suite = parse_suite(TOY, "toy.toml")
    err = io.StringIO()
    run_suite(suite, tmp_path, executor="inline", fn=toy_trial, progress_stream=err)
    assert "10/10 trials" in err.getvalue() and "1 failed" in err.getvalue()
    s2, rows = load_results(tmp_path)
    assert s2["n_trials"] == 10 and s2["n_failed"] == 1
    assert list(rows[0].keys())[: len(CSV_COLUMNS)] == list(CSV_COLUMNS)
    assert len(rows) == 2 * 9  # the failed toy trial returned no rows
    # one CSV row reproduces the metric computed independently from the saved npz
    row = next(r for r in rows if r["trial_id"] == "pour-c00-s7" and r["tracker"] == "peak")
    with np.load(tmp_path / "trials" / "pour-c00-s7.npz") as z:
        err_peak = np.abs(z["est_level_cm"][1] - z["truth_level_cm"])
        assert float(row["median_err_cm"]) == pytest.approx(np.median(err_peak), rel=1e-5)
        assert float(row["lock_loss_frac"]) == pytest.approx(5 / 60)
    # the pooled table pools frames of both seeds
    pooled = next(r for r in s2["table"] if r["group"] == "pour" and r["case"] == "*" and r["tracker"] == "physics")
    errs = []
    for seed in (7, 8):
        with np.load(tmp_path / "trials" / f"pour-c00-s{seed}.npz") as z:
            errs.append(np.abs(z["est_level_cm"][0] - z["truth_level_cm"]))
    assert pooled["median_err_cm"] == pytest.approx(np.median(np.concatenate(errs)), rel=1e-5)
    assert pooled["n_trials"] == 2
    lat = []
    for seed in (7, 8):
        with np.load(tmp_path / "trials" / f"pour-c00-s{seed}.npz") as z:
            lat.append(z["latency_ms"][0])
    assert pooled["latency_median_ms"] == pytest.approx(np.median(np.concatenate(lat)), rel=1e-5)
    peak = next(r for r in s2["table"] if r["group"] == "pour" and r["case"] == "*" and r["tracker"] == "peak")
    assert peak["latency_median_ms"] > 0.15  # the toy's second tracker takes 0.2 ms, the first 0.1 ms
    prov = s2["provenance"]
    assert prov["suite_sha256"] == suite.sha256 and prov["executor"] == "inline" and prov["seeds"] == [7, 8]
    assert set(prov["packages"]) >= {"numpy", "radareye"} and prov["machine"]["cpu_count"] >= 1
    assert (tmp_path / "suite.toml").read_text() == TOY
    assert [t["status"] for t in s2["trials"]].count("failed") == 1


def test_trials_come_back_in_order_whatever_the_executor(tmp_path) -> None:
    suite = parse_suite(TOY, "toy.toml")
    specs = suite.trials(trackers=["physics", "peak"])
    inline = run_trials(specs, InlineExecutor(), fn=toy_trial)
    local = run_trials(specs, make_executor("local:2"), fn=toy_trial)
    assert [r.spec.trial_id for r in local] == [s.trial_id for s in specs]
    for a, b in zip(inline, local, strict=True):
        assert _strip(a.rows) == _strip(b.rows)
        for k in a.data:
            np.testing.assert_array_equal(a.data[k], b.data[k])


def test_dask_local_cluster_matches_local(tmp_path) -> None:
    distributed = pytest.importorskip("distributed")
    suite = parse_suite(TOY, "toy.toml")
    a = run_suite(suite, tmp_path / "a", executor="local:2", fn=toy_trial, progress_stream=io.StringIO())
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        port = cluster.scheduler_address.rsplit(":", 1)[1]
        b = run_suite(
            suite, tmp_path / "b", executor=f"dask://127.0.0.1:{port}", fn=toy_trial, progress_stream=io.StringIO()
        )
    assert b["provenance"]["executor"] == f"dask:tcp://127.0.0.1:{port}"
    _, rows_a = load_results(tmp_path / "a")
    _, rows_b = load_results(tmp_path / "b")
    assert _strip(rows_a) == _strip(rows_b)
    assert [t["status"] for t in a["trials"]] == [t["status"] for t in b["trials"]]


def test_run_trial_failure_is_recorded_not_raised() -> None:
    from benchmarks.runner import run_trial

    spec = parse_suite(TOY, "toy.toml").trials()[0]
    bad = TrialSpec(**{**spec.__dict__, "scenario": "no-such-scenario-v9"})
    res = run_trial(bad)
    assert res.status == "failed" and "no-such-scenario-v9" in res.error
    assert [r["status"] for r in res.rows] == ["failed", "failed"] and res.rows[0]["error"] == res.error


def test_executor_strings() -> None:
    assert make_executor("local").describe().startswith("local:2 ")
    assert make_executor("local:3").describe().startswith("local:3 ")
    assert make_executor("dask://10.0.0.1:8786").describe() == "dask:tcp://10.0.0.1:8786"
    for bad in ("dask://nohost", "local:x", "ray://a:1", "local:0"):
        with pytest.raises(BenchError):
            make_executor(bad)


def test_unreachable_dask_scheduler_is_a_clear_error(tmp_path) -> None:
    pytest.importorskip("distributed")
    suite = parse_suite(TOY, "toy.toml")
    ex = make_executor("dask://127.0.0.1:9")
    ex.timeout_s = 1.0
    with pytest.raises(BenchError, match="cannot reach the Dask scheduler"):
        run_suite(suite, tmp_path, executor=ex, fn=toy_trial, progress_stream=io.StringIO())


def test_progress_text() -> None:
    s = io.StringIO()
    p = Progress(4, s, width=8)
    p.update(True, "a ok")
    p.update(False, "b failed")
    lines = s.getvalue().splitlines()
    assert lines[0].startswith("[##......] 1/4 trials  0 failed")
    assert lines[1].startswith("[####....] 2/4 trials  1 failed") and lines[1].endswith("b failed")


def test_unknown_trackers_are_skipped_and_recorded(tmp_path) -> None:
    suite = parse_suite(TOY, "toy.toml")
    summary = run_suite(
        suite, tmp_path, trackers=["peak", "no-such"], executor="inline", fn=toy_trial, progress_stream=io.StringIO()
    )
    assert summary["trackers"] == ["peak"] and "no-such" in summary["skipped_trackers"]
    with pytest.raises(BenchError, match="none of the trackers"):
        run_suite(suite, tmp_path, trackers=["no-such"], executor="inline", fn=toy_trial)
    assert json.loads((tmp_path / "summary.json").read_text())["skipped_trackers"]


def test_nan_metrics_are_empty_csv_fields(tmp_path) -> None:
    suite = parse_suite(TOY, "toy.toml")
    run_suite(suite, tmp_path, executor="inline", fn=toy_trial, progress_stream=io.StringIO())
    with open(tmp_path / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    static = [r for r in rows if r["group"] == "static"]
    assert all(r["median_err_pouring_cm"] == "" for r in static)  # no pouring frames: NaN -> empty
    assert not any(v.lower() == "nan" for r in rows for v in r.values())
    assert math.isfinite(tracking_metrics(np.zeros(2), np.zeros(2), np.arange(2.0))["median_err_cm"])


REAL = """
name = "real"
trackers = ["physics", "peak"]
seeds = 1
base_seed = 31

[[group]]
name = "static"
role = "static-fill"
scenario = "static-fill-v1"
n_frames = 8
param = "scenario:static.level_m"
values = [0.03]

[[group]]
name = "pour"
role = "pour"
scenario = "pour-basic-v1"
n_frames = 12
save_spectra = true
"""


def test_real_trial_equals_the_sim_source_through_the_pipeline() -> None:
    """A trial without overrides sees exactly the frames of ``radareye track --source sim`` (SimSource): each
    tracker's levels (the pipelines run one after the other over the trial, each as it would alone) and the
    saved range profiles (the physics pipeline's spectra of those frames)."""
    from benchmarks.runner import run_trial
    from radareye.dsp.types import MountGeometry
    from radareye.pipeline import Pipeline
    from sim.source import SimSource

    spec = parse_suite(REAL, "real.toml").trials()[1]
    res = run_trial(spec)
    assert res.status == "ok", res.error
    src = SimSource("pour-basic-v1", seed=31, frames=12)
    md = src.metadata
    geometry = MountGeometry(
        md["radar_height_m"], md["container_radius_m"], md["container_height_m"], md["lateral_offset_m"], md["tilt_rad"]
    )
    pipe = Pipeline(src.config, geometry, tracker="peak")
    levels = [pipe.process(f).level_cm for f in src]
    np.testing.assert_array_equal(res.data["est_level_cm"][1], np.asarray(levels))
    np.testing.assert_allclose(res.data["truth_level_cm"], [t.level_cm for t in src.truth])
    assert res.data["profile"].shape == (12, res.data["grid_ranges_m"].shape[0])
    assert res.data["spectra"].shape[0] == 2
    physics = Pipeline(src.config, geometry, tracker="physics")
    levels, profiles = [], []
    for f in SimSource("pour-basic-v1", seed=31, frames=12):
        levels.append(physics.process(f).level_cm)
        profiles.append(np.asarray(physics.last_spectrum.power, dtype=np.float32).max(axis=0))
    np.testing.assert_array_equal(res.data["est_level_cm"][0], np.asarray(levels))
    np.testing.assert_array_equal(res.data["profile"], np.asarray(profiles))


@pytest.mark.slow
def test_real_trials_match_across_executors(tmp_path) -> None:
    distributed = pytest.importorskip("distributed")
    suite = parse_suite(REAL, "real.toml")
    run_suite(suite, tmp_path / "a", executor="local:2", progress_stream=io.StringIO())
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, protocol="tcp://", host="127.0.0.1", dashboard_address=None
    ) as cluster:
        port = cluster.scheduler_address.rsplit(":", 1)[1]
        run_suite(suite, tmp_path / "b", executor=f"dask://127.0.0.1:{port}", progress_stream=io.StringIO())
    sa, rows_a = load_results(tmp_path / "a")
    sb, rows_b = load_results(tmp_path / "b")
    assert sa["n_failed"] == 0, sa["trials"]
    assert _strip(rows_a) == _strip(rows_b)
    for t in sa["trials"]:
        with np.load(tmp_path / "a" / "trials" / f"{t['trial_id']}.npz") as za:
            with np.load(tmp_path / "b" / "trials" / f"{t['trial_id']}.npz") as zb:
                for k in za.files:
                    if k != "latency_ms":
                        np.testing.assert_array_equal(za[k], zb[k], err_msg=k)


def test_extra_metric_hook_adds_csv_columns(tmp_path) -> None:
    from benchmarks.metrics import METRIC_HOOKS, register_metric

    @register_metric("final-error")
    def _final(data: dict, k: int) -> dict:
        return {"final_err_cm": float(abs(data["est_level_cm"][k][-1] - data["truth_level_cm"][-1]))}

    try:
        text = TOY.replace("base_seed = 7", 'base_seed = 7\nextra_metrics = ["final-error"]')
        run_suite(
            parse_suite(text, "toy.toml"), tmp_path, executor="inline", fn=toy_trial, progress_stream=io.StringIO()
        )
        with open(tmp_path / "results.csv") as fh:
            rows = list(csv.DictReader(fh))
        row = next(r for r in rows if r["trial_id"] == "pour-c00-s7" and r["tracker"] == "physics")
        with np.load(tmp_path / "trials" / "pour-c00-s7.npz") as z:
            expect = abs(z["est_level_cm"][0][-1] - z["truth_level_cm"][-1])
        assert float(row["final_err_cm"]) == pytest.approx(expect, rel=1e-5)
    finally:
        METRIC_HOOKS.pop("final-error", None)


def final_error(data: dict, k: int) -> dict:
    """An extra metric given by import path (works in worker processes)."""
    return {"final_err_cm": float(abs(data["est_level_cm"][k][-1] - data["truth_level_cm"][-1]))}


def test_extra_metric_by_import_path_in_worker_processes(tmp_path) -> None:
    text = TOY.replace("base_seed = 7", 'base_seed = 7\nextra_metrics = ["tests.test_bench_runner:final_error"]')
    run_suite(parse_suite(text, "toy.toml"), tmp_path, executor="local:2", fn=toy_trial, progress_stream=io.StringIO())
    with open(tmp_path / "results.csv") as fh:
        rows = [r for r in csv.DictReader(fh)]
    assert all(r["final_err_cm"] != "" for r in rows)
