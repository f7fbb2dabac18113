"""``radareye bench latency``: per-frame latency of the pipeline's parts, measured on one core.

The dsp part (:mod:`benchmarks.latency_dsp`: beamformer literal vs fast, grid, frame shape, refinement vs the
bound) and the trackers' part (:mod:`benchmarks.latency_track`: ``tracker_ms`` for every registered tracker,
``tracker_literal_ms``, ``pipeline_ms`` / ``pipeline_p99_ms`` raw frame -> level, ``tracker_ms_vs_T``) are
each measured in a one-thread child process pinned to one CPU and merged into one dict.
"""

from __future__ import annotations

import sys
from typing import Any


def run(n_frames: int = 2000, seed: int = 0) -> dict[str, Any]:
    """All latency results as one JSON-ready dict (the dsp keys at the top level, see
    :mod:`benchmarks.latency_dsp`); the human-readable report goes to stderr."""
    from benchmarks.latency_dsp import format_report, measure

    res = measure(n_frames=n_frames, seed=seed)
    print(format_report(res), file=sys.stderr)
    try:
        from benchmarks import latency_track  # type: ignore[attr-defined]
    except ImportError:
        latency_track = None
    if latency_track is not None and hasattr(latency_track, "measure"):
        track = latency_track.measure(seed=seed)
        print(latency_track.format_report(track), file=sys.stderr)
        res.update(track)
    return res
