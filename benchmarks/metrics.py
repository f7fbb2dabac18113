"""Per-trial, per-tracker metrics of level tracking, and a registry of extra metrics suites can ask for.

Definitions (all on the frames of one trial, one tracker):

- error: ``|estimate - truth|`` [cm] per frame; a frame without an estimate (NaN) has no error value.
- ``median_err_cm``, ``p95_err_cm``, ``max_err_cm``: over the frames that have an estimate (NaN if none).
- ``median_err_pouring_cm``: median over the frames where the truth says the liquid is being poured.
- ``invalid_frac``: fraction of frames without an estimate.
- ``lock_loss_frac``: fraction of frames whose error exceeds ``lock_threshold_cm`` (2 cm by default) or that
  have no estimate.
- lock-loss episodes: maximal runs of consecutive lost frames. An episode's re-acquisition time is the time
  from its first lost frame to the next frame in lock [s]; an episode still running at the end of the trial
  lasts to the last frame's time plus one frame period and sets ``lost_at_end``. A trial that starts out of
  lock counts that as an episode too (time to acquire).
  ``reacquire_mean_s`` / ``reacquire_max_s``: mean / longest episode (0 when lock is never lost);
  ``n_lock_losses``: number of episodes.
- ``latency_median_ms``, ``latency_p95_ms``: per-update time of the pipeline (raw ADC frame -> estimate) [ms].

Extra metrics: ``@register_metric("name")`` on a function ``(data: dict[str, np.ndarray], tracker_index:
int) -> dict[str, float]``; a suite lists ``extra_metrics = ["name"]`` (or ``"package.module:function"``,
imported where the trial runs: the form to use with process or Dask workers) and every row gets the
returned columns.
``data`` holds the trial's arrays as saved in its npz (see :mod:`benchmarks.runner`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

METRIC_COLUMNS = (
    "median_err_cm",
    "p95_err_cm",
    "max_err_cm",
    "median_err_pouring_cm",
    "invalid_frac",
    "lock_loss_frac",
    "n_lock_losses",
    "reacquire_mean_s",
    "reacquire_max_s",
    "lost_at_end",
    "latency_median_ms",
    "latency_p95_ms",
    "n_frames",
)

MetricHook = Callable[[dict[str, np.ndarray], int], dict[str, float]]
METRIC_HOOKS: dict[str, MetricHook] = {}


def register_metric(name: str) -> Callable[[MetricHook], MetricHook]:
    """Decorator: register an extra per-trial metric under ``name`` (see the module docstring)."""

    def deco(fn: MetricHook) -> MetricHook:
        METRIC_HOOKS[name] = fn
        return fn

    return deco


def lock_loss_episodes(lost: np.ndarray, time_s: np.ndarray) -> tuple[list[float], bool]:
    """Durations [s] of the runs of consecutive lost frames, and whether the last run reaches the end.

    ``lost`` bool [T], ``time_s`` float [T] increasing. A run from frame a to b (inclusive) followed by a
    frame in lock at b+1 lasts ``time_s[b+1] - time_s[a]``; a run that reaches the end lasts
    ``time_s[-1] - time_s[a] + dt`` with dt the median frame period.
    """
    lost = np.asarray(lost, dtype=bool)
    time_s = np.asarray(time_s, dtype=np.float64)
    n = lost.shape[0]
    if n == 0 or not lost.any():
        return [], False
    dt = float(np.median(np.diff(time_s))) if n > 1 else 0.0
    padded = np.concatenate([[False], lost, [False]]).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)  # index of the first frame back in lock (may be n)
    durations = []
    for a, b in zip(starts, ends, strict=True):
        durations.append(float(time_s[b] - time_s[a]) if b < n else float(time_s[-1] - time_s[a] + dt))
    return durations, bool(ends[-1] == n)


def tracking_metrics(
    truth_cm: np.ndarray,
    est_cm: np.ndarray,
    time_s: np.ndarray,
    latency_ms: np.ndarray | None = None,
    pouring: np.ndarray | None = None,
    lock_threshold_cm: float = 2.0,
) -> dict[str, float]:
    """Metrics of one tracker on one trial (definitions in the module docstring).

    Args:
        truth_cm: float [T] true level [cm].
        est_cm: float [T] estimated level [cm], NaN where the tracker gave none.
        time_s: float [T] frame times [s].
        latency_ms: float [T] per-update time [ms] (None: latency columns are NaN).
        pouring: bool [T] truth's pouring flag (None: ``median_err_pouring_cm`` is NaN).
        lock_threshold_cm: error above which a frame counts as lock lost [cm].
    """
    truth_cm = np.asarray(truth_cm, dtype=np.float64)
    est_cm = np.asarray(est_cm, dtype=np.float64)
    if truth_cm.shape != est_cm.shape or truth_cm.ndim != 1:
        raise ValueError(f"truth_cm {truth_cm.shape} and est_cm {est_cm.shape} must be equal 1-D shapes")
    n = truth_cm.shape[0]
    err = np.abs(est_cm - truth_cm)
    valid = np.isfinite(err)
    ev = err[valid]
    lost = ~valid | (np.where(valid, err, 0.0) > lock_threshold_cm)
    episodes, lost_at_end = lock_loss_episodes(lost, time_s)
    out: dict[str, float] = {
        "median_err_cm": _q(ev, 50),
        "p95_err_cm": _q(ev, 95),
        "max_err_cm": float(ev.max()) if ev.size else math.nan,
        "median_err_pouring_cm": math.nan,
        "invalid_frac": float(1.0 - valid.mean()) if n else math.nan,
        "lock_loss_frac": float(lost.mean()) if n else math.nan,
        "n_lock_losses": float(len(episodes)),
        "reacquire_mean_s": float(np.mean(episodes)) if episodes else 0.0,
        "reacquire_max_s": float(np.max(episodes)) if episodes else 0.0,
        "lost_at_end": float(lost_at_end),
        "latency_median_ms": math.nan,
        "latency_p95_ms": math.nan,
        "n_frames": float(n),
    }
    if pouring is not None:
        pouring = np.asarray(pouring, dtype=bool)
        out["median_err_pouring_cm"] = _q(err[pouring & valid], 50)
    if latency_ms is not None:
        lat = np.asarray(latency_ms, dtype=np.float64)
        lat = lat[np.isfinite(lat)]
        out["latency_median_ms"] = _q(lat, 50)
        out["latency_p95_ms"] = _q(lat, 95)
    return out


def _q(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q)) if x.size else math.nan


def extra_metrics(names: tuple[str, ...] | list[str], data: dict[str, np.ndarray], tracker_index: int) -> dict:
    """Run the registered hooks ``names`` on one tracker of a trial; an unknown name raises ``KeyError``."""
    out: dict[str, float] = {}
    for name in names:
        out.update(metric_hook(name)(data, tracker_index))
    return out


def metric_hook(name: str) -> MetricHook:
    """A registered hook, or ``"package.module:function"`` imported on first use (so that hooks defined in
    other modules also exist in executor worker processes)."""
    if name in METRIC_HOOKS:
        return METRIC_HOOKS[name]
    module, sep, attr = name.partition(":")
    if sep:
        import importlib

        fn = getattr(importlib.import_module(module), attr)
        METRIC_HOOKS[name] = fn
        return fn
    raise KeyError(f"unknown extra metric {name!r}; registered: {', '.join(sorted(METRIC_HOOKS))} (or module:function)")
