"""``radareye bench latency``: per-frame latency of the pipeline's parts, measured on one core.

This file holds the dsp part (:mod:`benchmarks.latency_dsp`); the trackers' part
(``benchmarks/latency_track.py`` with ``measure() -> dict``) is merged in when it exists.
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
        res.update(latency_track.measure(seed=seed))
    return res
