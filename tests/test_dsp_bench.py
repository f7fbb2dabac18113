"""The dsp latency benchmark runs and reports the documented keys (no timing is asserted)."""

from __future__ import annotations

from benchmarks.latency_dsp import format_report, measure


def test_latency_dsp_keys():
    res = measure(n_frames=40, seed=0, n_literal=1, crb_trials=10)
    for key in ("beamform_literal_ms", "beamform_ms", "beamform_p99_ms", "ratio", "grid", "frame_shape"):
        assert key in res
    assert res["grid"] == [16, 64] and res["frame_shape"] == [4, 4, 256]
    assert res["threads"]["OPENBLAS_NUM_THREADS"] == "1"
    assert res["max_rel_err"] <= 1e-4
    assert len(res["crb_table"]) == 14
    assert "std/CRB" in format_report(res)


def test_latency_track_pour_frames_are_timed():
    """``pipeline_pour_ms``: the default pipeline is timed on every frame of an independent-synthesizer pour
    (median and p99 finite and ordered; no timing bound is asserted)."""
    from benchmarks.latency_track import _pour_pipeline_ms

    median_ms, p99_ms = _pour_pipeline_ms()
    assert 0.0 < median_ms <= p99_ms < 1e4
