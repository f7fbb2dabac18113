"""Run a suite's trials on an executor and save tidy results with provenance.

One trial (:func:`run_trial`) streams frames in memory: ``sim.scene.PourScene(scenario, seed)`` ->
``sim.echo`` synthesizer (fading and noise from the generator :class:`sim.source.SimSource` uses for the
same seed, so a trial without overrides sees exactly the frames of ``radareye track --source sim``) -> one
:class:`radareye.pipeline.Pipeline` per tracker, all fed the same frames. Nothing is written by a trial: it
returns a :class:`TrialResult` holding its per-tracker metric rows and the arrays the figures need, so the
same function runs in a local process pool, on a Dask cluster whose workers share no file system with the
caller, or inline. Results depend only on the trial specs (seeds included): every executor gives the same
numbers apart from the measured latencies and wall times.

Output folder written by :func:`run_suite` (and read back by :mod:`benchmarks.plots` only from there):

- ``results.csv``: tidy, one row per trial x tracker (columns :data:`CSV_COLUMNS`, then extra metrics);
  a failed trial or tracker has ``status=failed`` and its ``error``, metric fields empty.
- ``summary.json``: provenance (git commit and dirty flag, package versions, python, machine, command,
  suite file + sha256, seeds, executor, trackers skipped and why) and the pooled table per group x tracker
  and per group x case x tracker (:func:`pooled_table`).
- ``suite.toml``: the exact suite text that ran.
- ``trials/TRIAL_ID.npz``: per-frame arrays of the trial (:data:`TRIAL_ARRAYS`).
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from benchmarks.metrics import METRIC_COLUMNS, extra_metrics, tracking_metrics
from benchmarks.suite import Suite, TrialSpec
from radareye.errors import RadarEyeError

CSV_COLUMNS = (
    "suite",
    "trial_id",
    "group",
    "role",
    "case",
    "case_value",
    "scenario",
    "seed",
    "synth",
    "tracker",
    "status",
    "error",
    *METRIC_COLUMNS,
    "trial_wall_s",
)

#: arrays of a trial's npz. T frames, N trackers, A x R the spectrum grid (only with save_spectra).
TRIAL_ARRAYS = {
    "time_s": "float64 [T] frame times [s]",
    "truth_level_cm": "float64 [T] true level [cm]",
    "truth_volume_ml": "float64 [T] true volume in the target [ml]",
    "pouring": "bool [T] truth's pouring flag",
    "trackers": "str [N] tracker names",
    "tracker_error": "str [N] '' or the error that stopped the tracker",
    "est_level_cm": "float64 [N, T] estimates [cm], NaN where none (or the tracker failed)",
    "est_range_m": "float64 [N, T] one-way range of the estimate [m]",
    "confidence": "float64 [N, T] 0..1",
    "latency_ms": "float64 [N, T] pipeline time per update [ms] (each pipeline over the trial on its own)",
    "path_range_m": "float64 [N, T] range of each frame on the tracker's final path() [m], NaN if none",
    "radar_height_m": "float64 [] radar to the inner bottom [m]",
    "container_radius_m": "float64 [] inner radius [m]",
    "grid_angles_rad": "float64 [A] (save_spectra)",
    "grid_ranges_m": "float64 [R] (save_spectra)",
    "profile": "float32 [T, R] max over angle of each frame's spectrum (save_spectra)",
    "spectrum_frames": "int64 [2] frames of the saved spectra: static (after the pour, else frame 0), mid-pour",
    "spectra": "float32 [2, A, R] the spectra at spectrum_frames (save_spectra)",
}


#: echo labels (prefixes) of the interferers that ``trial:interferer_gain_db`` scales.
INTERFERER_LABELS = ("gripper", "source", "stream", "double")


class BenchError(RadarEyeError):
    """A benchmark run that cannot start or a results folder that cannot be read: names what and where."""


# ---------------------------------------------------------------------------------------------------------
# One trial
# ---------------------------------------------------------------------------------------------------------


@dataclass
class TrialResult:
    """What a trial returns: its spec, ``status`` (``ok``/``failed``), the error string of a failed trial,
    its wall time [s], one metric row per tracker and the arrays of :data:`TRIAL_ARRAYS`."""

    spec: TrialSpec
    status: str
    error: str = ""
    wall_s: float = 0.0
    rows: list[dict[str, Any]] = field(default_factory=list)
    data: dict[str, np.ndarray] = field(default_factory=dict)


def run_trial(spec: TrialSpec) -> TrialResult:
    """Run one trial (numpy's BLAS at one thread); never raises for a problem of the trial itself (it comes
    back ``failed``)."""
    t0 = time.perf_counter()
    try:
        with _one_blas_thread():
            data = _stream_trial(spec)
        rows = _metric_rows(spec, data)
        return TrialResult(spec, "ok", "", time.perf_counter() - t0, rows, data)
    except Exception as exc:  # a failed trial is recorded and the suite carries on
        err = f"{type(exc).__name__}: {exc}"
        tb = traceback.extract_tb(exc.__traceback__)
        if tb:
            last = tb[-1]
            err += f" (at {Path(last.filename).name}:{last.lineno})"
        return TrialResult(spec, "failed", err, time.perf_counter() - t0, _failed_rows(spec, err), {})


def _one_blas_thread() -> Any:
    """numpy's BLAS pool at one thread for the trial (per-update latencies are single-core numbers whatever
    the executor; see :mod:`radareye.dsp.threads`), a no-op where that module is missing."""
    try:
        from radareye.dsp.threads import blas_thread_limit
    except ImportError:
        import contextlib

        return contextlib.nullcontext()
    return blas_thread_limit(1)


def _radar_config(scenario: Any) -> Any:
    """The waveform of a trial: the default .cfg, as :class:`sim.source.SimSource` uses (the scenarios'
    frame rate is the waveform's 50 Hz)."""
    from radareye.config import default_config

    return default_config()


def _geometry(scenario: Any, over: dict[str, Any]) -> Any:
    """The mount the pipeline is told about: the same fields as the simulator's scene.json
    (:class:`sim.source.SimSource` ``metadata``), so a trial equals ``radareye track --source sim``; a suite's
    ``geometry:`` overrides replace fields (e.g. to model a mis-measured radar height)."""
    from radareye.dsp.types import MountGeometry

    fields: dict[str, Any] = {
        "radar_height_m": float(scenario.radar_height_m),
        "container_radius_m": float(scenario.container_radius_m),
    }
    target = getattr(scenario, "target", None)
    radar = getattr(scenario, "radar", None)
    if target is not None:
        fields["container_height_m"] = float(target.inner_height_m)
    if radar is not None:
        from sim.source import array_plane_mount

        fields.update(array_plane_mount(radar))
    fields.update(over)
    return MountGeometry(**fields)


def _synth_rng(seed: int) -> np.random.Generator:
    """The synthesizer's generator: the same stream :class:`sim.source.SimSource` uses for ``seed``."""
    try:
        from sim.source import SYNTH_STREAM
    except ImportError:
        SYNTH_STREAM = 0x5EED
    return np.random.default_rng([seed, SYNTH_STREAM])


def _stream_trial(spec: TrialSpec) -> dict[str, np.ndarray]:
    from radareye.frame import RadarFrame
    from radareye.pipeline import Pipeline
    from sim.echo.base import load_synthesizer
    from sim.scenario import load_scenario
    from sim.scene import PourScene

    scenario = load_scenario(spec.scenario, overrides=spec.overrides_for("scenario"))
    cfg = _radar_config(scenario)
    synth = load_synthesizer(spec.synth)(cfg, **spec.overrides_for("synth"))
    geometry = _geometry(scenario, spec.overrides_for("geometry"))
    n_frames = spec.n_frames
    if spec.duration_s is not None:
        n_dur = int(round(spec.duration_s / cfg.frame_period_s))
        n_frames = n_dur if n_frames is None else min(n_frames, n_dur)

    names = list(spec.trackers)
    n_trk = len(names)
    pipe_kw = spec.overrides_for("pipeline")
    trk_kw = spec.overrides_for("tracker")
    pipelines: list[Any] = []
    errors = [""] * n_trk
    for k, name in enumerate(names):
        try:
            kw = dict(pipe_kw)
            if trk_kw:
                kw["tracker_options"] = trk_kw
            if spec.overrides_for("stage"):
                kw["measure_options"] = spec.overrides_for("stage")
            if spec.overrides_for("driver"):
                kw["driver_options"] = spec.overrides_for("driver")
            # "physics+esprit": that measurement stage in front; "physics+none": the spectrum only; a plain
            # name: the tracker's default stage (radareye.pipeline.DEFAULT_MEASURE), as `radareye track`
            tracker_name, plus, stage = name.partition("+")
            pipelines.append(Pipeline(cfg, geometry, tracker=tracker_name, measure=stage if plus else "auto", **kw))
        except Exception as exc:  # this tracker cannot run here (e.g. no trained model): record, go on
            pipelines.append(None)
            errors[k] = f"{type(exc).__name__}: {exc}"
    if all(p is None for p in pipelines):
        raise RuntimeError(
            "no tracker could be built: " + "; ".join(f"{n}: {e}" for n, e in zip(names, errors, strict=True))
        )

    beamformer = None
    if spec.save_spectra:
        beamformer = _spectrum_maker(cfg, geometry, pipelines, names)

    make_adc = _frame_maker(synth, spec.overrides_for("trial").get("interferer_gain_db"))
    scene = PourScene(scenario, seed=spec.seed)
    rng = _synth_rng(spec.seed)
    time_s: list[float] = []
    truth: list[tuple[float, float, bool]] = []
    est = {key: [[] for _ in range(n_trk)] for key in ("level", "range", "conf", "lat")}
    profiles: list[np.ndarray] = []
    spectra: list[np.ndarray] = []
    frames: list[RadarFrame] = []  # the whole trial first (a 500-frame trial of 4 chirps is ~16 MB)
    for i, state in enumerate(scene.states(frame_period_s=cfg.frame_period_s, n_frames=n_frames)):
        if n_frames is not None and i >= n_frames:
            break
        adc = make_adc(state, rng)
        frames.append(RadarFrame(index=i, time_s=float(state.time_s), adc=adc))
        time_s.append(float(state.time_s))
        truth.append((float(state.truth.level_cm), float(state.truth.volume_ml), bool(state.truth.pouring)))
    # then each pipeline over the trial's frames on its own, as on a live stream: nothing else runs between
    # two of its frames, so its latency is not that of cold caches (interleaved with the synthesizer and the
    # other pipelines, every pipeline here measured ~0.25 ms slower per frame); the frames and so the levels
    # are the same either way (the scene does not depend on the estimates)
    for k in range(n_trk):
        for frame in frames:
            pipe = pipelines[k]
            if pipe is None:
                e_level, e_range, e_conf, lat = math.nan, math.nan, math.nan, math.nan
            else:
                try:
                    t0 = time.perf_counter_ns()
                    e = pipe.process(frame)
                    lat = (time.perf_counter_ns() - t0) * 1e-6
                    e_level, e_range, e_conf = float(e.level_cm), float(e.range_m), float(e.confidence)
                except Exception as exc:  # the tracker died mid-trial: keep its frames so far, stop it
                    errors[k] = f"{type(exc).__name__} at frame {frame.index}: {exc}"
                    pipelines[k] = None
                    e_level, e_range, e_conf, lat = math.nan, math.nan, math.nan, math.nan
            est["level"][k].append(e_level)
            est["range"][k].append(e_range)
            est["conf"][k].append(e_conf)
            est["lat"][k].append(lat)
            if beamformer is not None and k == beamformer.source_index:  # its spectrum of this frame
                spectra.append(beamformer(frame))
                profiles.append(spectra[-1].max(axis=0))
    if beamformer is not None and beamformer.source_index is None:
        for frame in frames:
            spectra.append(beamformer(frame))
            profiles.append(spectra[-1].max(axis=0))
    n = len(time_s)
    if n == 0:
        raise RuntimeError("the scene produced no frames")
    tr = np.array(truth, dtype=np.float64).reshape(n, 3)
    data: dict[str, np.ndarray] = {
        "time_s": np.asarray(time_s, dtype=np.float64),
        "truth_level_cm": tr[:, 0],
        "truth_volume_ml": tr[:, 1],
        "pouring": tr[:, 2].astype(bool),
        "trackers": np.asarray(names, dtype=str),
        "tracker_error": np.asarray(errors, dtype=str),
        "est_level_cm": np.asarray(est["level"], dtype=np.float64).reshape(n_trk, n),
        "est_range_m": np.asarray(est["range"], dtype=np.float64).reshape(n_trk, n),
        "confidence": np.asarray(est["conf"], dtype=np.float64).reshape(n_trk, n),
        "latency_ms": np.asarray(est["lat"], dtype=np.float64).reshape(n_trk, n),
        "path_range_m": np.full((n_trk, n), np.nan),
        "radar_height_m": np.float64(geometry.radar_height_m),
        "container_radius_m": np.float64(geometry.container_radius_m),
    }
    for k, pipe in enumerate(pipelines):
        data["path_range_m"][k] = _path_ranges(pipe, n)
    if beamformer is not None and spectra:
        pouring = data["pouring"]
        # the static spectrum: the last frame when the pour has ended by then (liquid at rest), else frame 0
        static_idx = n - 1 if pouring.any() and not pouring[-1] else 0
        pour_idx = int(np.flatnonzero(pouring)[pouring.sum() // 2]) if pouring.any() else n - 1
        data["grid_angles_rad"] = np.asarray(beamformer.grid.angles_rad, dtype=np.float64)
        data["grid_ranges_m"] = np.asarray(beamformer.grid.ranges_m, dtype=np.float64)
        data["profile"] = np.stack(profiles).astype(np.float32)
        data["spectrum_frames"] = np.array([static_idx, pour_idx], dtype=np.int64)
        data["spectra"] = np.stack([spectra[static_idx], spectra[pour_idx]]).astype(np.float32)
    return data


def _frame_maker(synth: Any, interferer_gain_db: float | None) -> Callable[[Any, np.random.Generator], np.ndarray]:
    """``synth.frame``, or with the interferers' echoes scaled by ``interferer_gain_db`` (same random draws:
    the synthesizer's own ``echoes(state, rng)`` then its ADC stage ``synth.adc(echoes, rng)``)."""
    if interferer_gain_db is None:
        return synth.frame
    if not (hasattr(synth, "echoes") and hasattr(synth, "adc")):
        raise BenchError(f"{type(synth).__name__} has no echoes()/adc stages: trial:interferer_gain_db needs both")
    gain = 10.0 ** (float(interferer_gain_db) / 20.0)

    def make(state: Any, rng: np.random.Generator) -> np.ndarray:
        from sim.echo.base import Echoes

        e = synth.echoes(state, rng)
        labels = np.asarray(e.label).astype(str)
        hit = np.zeros(labels.shape[0], dtype=bool)
        for prefix in INTERFERER_LABELS:
            hit |= np.char.startswith(labels, prefix)
        amp = np.where(hit, e.amplitude * gain, e.amplitude)
        return synth.adc(Echoes(e.delay_s, amp, e.direction, e.velocity_m_per_s, e.label), rng)

    return make


def _spectrum_maker(cfg: Any, geometry: Any, pipelines: list[Any], names: list[str]) -> Callable[[Any], Any]:
    """Per frame, the spectrum the trackers saw: the ``last_spectrum`` of the physics pipeline (else the first
    built one), taken after it processed the frame (``make.source_index``: that pipeline's index); a separate
    beamformer on the same grid when the pipeline keeps none (``source_index`` None; a frame the pipeline
    skipped gives an all-zero spectrum)."""
    from radareye.dsp.beamform import Beamformer, default_grid

    order = ([names.index("physics")] if "physics" in names else []) + list(range(len(names)))
    source = next((pipelines[k] for k in order if pipelines[k] is not None), None)
    grid = getattr(source, "grid", None) or default_grid(cfg, geometry)
    if source is not None and hasattr(source, "last_spectrum"):

        def make(frame: Any) -> np.ndarray:
            sp = source.last_spectrum
            return np.zeros(grid.shape, np.float32) if sp is None else np.asarray(sp.power, dtype=np.float32)

    else:
        bf = Beamformer(cfg, grid)

        def make(frame: Any) -> np.ndarray:
            return np.asarray(bf.process(frame).power, dtype=np.float32)

    make.grid = grid  # type: ignore[attr-defined]
    make.source_index = (  # type: ignore[attr-defined]
        pipelines.index(source) if source is not None and hasattr(source, "last_spectrum") else None
    )
    return make


def _path_ranges(pipe: Any, n: int) -> np.ndarray:
    """Ranges [m] of the cells on a pipeline's tracker path (the physics tracker's final optimal path)."""
    out = np.full(n, np.nan)
    tracker = getattr(pipe, "tracker", None)
    if tracker is None or not hasattr(tracker, "path"):
        return out
    try:
        path = np.asarray(tracker.path(), dtype=np.int64).reshape(-1, 2)
        ranges = np.asarray(tracker.grid.ranges_m, dtype=np.float64)
    except Exception:
        return out
    m = min(n, path.shape[0])
    j = path[-m:, 1] if m else path[:0, 1]
    ok = (j >= 0) & (j < ranges.shape[0])
    vals = np.where(ok, ranges[np.clip(j, 0, ranges.shape[0] - 1)], np.nan)
    out[n - m :] = vals
    return out


def _base_row(spec: TrialSpec, tracker: str) -> dict[str, Any]:
    return {
        "suite": spec.suite,
        "trial_id": spec.trial_id,
        "group": spec.group,
        "role": spec.role,
        "case": spec.case_label,
        "case_value": spec.case_value,
        "scenario": spec.scenario,
        "seed": spec.seed,
        "synth": spec.synth,
        "tracker": tracker,
    }


def _metric_rows(spec: TrialSpec, data: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    rows = []
    for k, name in enumerate(data["trackers"]):
        row = _base_row(spec, str(name))
        err = str(data["tracker_error"][k])
        if err and not np.isfinite(data["est_level_cm"][k]).any():
            row.update(status="failed", error=err)
        else:
            row.update(status="ok", error=err)
            row.update(
                tracking_metrics(
                    data["truth_level_cm"],
                    data["est_level_cm"][k],
                    data["time_s"],
                    data["latency_ms"][k],
                    data["pouring"],
                    spec.lock_threshold_cm,
                )
            )
            if spec.extra_metrics:
                row.update(extra_metrics(spec.extra_metrics, data, k))
        rows.append(row)
    return rows


def _failed_rows(spec: TrialSpec, err: str) -> list[dict[str, Any]]:
    rows = []
    for name in spec.trackers:
        row = _base_row(spec, name)
        row.update(status="failed", error=err)
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------------------
# Executors
# ---------------------------------------------------------------------------------------------------------


class Executor:
    """Runs ``fn`` over items, yielding results as they complete (any order). Subclasses: inline, local
    process pool, Dask. ``describe()`` is what provenance records."""

    def map_unordered(self, fn: Callable[[TrialSpec], TrialResult], items: Sequence[TrialSpec]) -> Iterator:
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def close(self) -> None:
        pass


class InlineExecutor(Executor):
    """Runs trials one after the other in this process (debugging, profiling)."""

    def map_unordered(self, fn: Callable[[TrialSpec], TrialResult], items: Sequence[TrialSpec]) -> Iterator:
        for it in items:
            yield fn(it)

    def describe(self) -> str:
        return "inline"


#: environment of the local worker processes: one BLAS / OpenMP thread each, so that two workers on two
#: cores do not oversubscribe them (measured here: a 4 x 256 x 64 beamforming matmul went from ~0.2 ms to
#: ~15 ms per frame with the default thread pools of two processes competing) and the per-update
#: latencies are single-core numbers, like the latency benchmark's.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class LocalExecutor(Executor):
    """A ``concurrent.futures`` process pool (spawned workers, so no state leaks between runs), each worker
    started with :data:`WORKER_ENV`."""

    def __init__(self, workers: int = 2) -> None:
        if workers < 1:
            raise BenchError(f"local executor needs >= 1 worker, got {workers}")
        self.workers = workers

    def map_unordered(self, fn: Callable[[TrialSpec], TrialResult], items: Sequence[TrialSpec]) -> Iterator:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        saved = {k: os.environ.get(k) for k in WORKER_ENV}
        os.environ.update(WORKER_ENV)  # inherited by the spawned workers before they import numpy
        try:
            yield from self._run(fn, items, ProcessPoolExecutor, as_completed, mp)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def _run(self, fn: Callable, items: Sequence[TrialSpec], pool_cls: Any, as_completed: Any, mp: Any) -> Iterator:
        with pool_cls(max_workers=min(self.workers, max(1, len(items))), mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(fn, it): it for it in items}
            for fut in as_completed(futures):
                yield _result_or_failure(fut, futures[fut])

    def describe(self) -> str:
        return f"local:{self.workers} (1 BLAS thread per worker)"


class DaskExecutor(Executor):
    """Trials on an existing Dask cluster (``dask://HOST:PORT`` -> scheduler ``tcp://HOST:PORT``)."""

    def __init__(self, address: str, timeout_s: float = 30.0) -> None:
        self.address = address
        self.timeout_s = timeout_s

    def map_unordered(self, fn: Callable[[TrialSpec], TrialResult], items: Sequence[TrialSpec]) -> Iterator:
        try:
            from distributed import Client, as_completed
        except ImportError as exc:  # optional dependency
            raise BenchError(
                f"--executor dask:// needs dask.distributed ({exc}); pip install 'radareye[dist]'"
            ) from None
        try:
            client = Client(self.address, timeout=self.timeout_s, set_as_default=False)
        except OSError as exc:
            raise BenchError(f"cannot reach the Dask scheduler at {self.address}: {exc}") from None
        try:
            with client.as_current():
                futures = client.map(fn, list(items), pure=False)
                spec_of = {f.key: it for f, it in zip(futures, items, strict=True)}
                for fut in as_completed(futures):
                    yield _result_or_failure(fut, spec_of[fut.key])
        finally:
            client.close()

    def describe(self) -> str:
        return f"dask:{self.address}"


def _result_or_failure(fut: Any, spec: TrialSpec) -> TrialResult:
    """A future's TrialResult; a worker that died or could not unpickle the trial becomes a failed trial."""
    try:
        return fut.result()
    except Exception as exc:
        err = f"executor: {type(exc).__name__}: {exc}"
        return TrialResult(spec, "failed", err, 0.0, _failed_rows(spec, err), {})


def make_executor(spec: str = "local") -> Executor:
    """``local`` (2 workers), ``local:N``, ``inline`` or ``dask://HOST:PORT``."""
    if spec == "inline":
        return InlineExecutor()
    if spec == "local" or spec.startswith("local:"):
        n = spec.partition(":")[2]
        try:
            return LocalExecutor(int(n) if n else 2)
        except ValueError:
            raise BenchError(f"--executor {spec!r}: the worker count must be an integer") from None
    if spec.startswith("dask://"):
        hostport = spec[len("dask://") :]
        host, sep, port = hostport.rpartition(":")
        if not sep or not host or not port.isdigit():
            raise BenchError(f"--executor {spec!r}: expected dask://HOST:PORT")
        return DaskExecutor(f"tcp://{host}:{port}")
    raise BenchError(f"--executor {spec!r}: expected local, local:N, inline or dask://HOST:PORT")


# ---------------------------------------------------------------------------------------------------------
# Progress on stderr
# ---------------------------------------------------------------------------------------------------------


class Progress:
    """A plain-text progress bar: ``[#####.....] 5/10 trials  1 failed  12 s  ETA 12 s``.

    On a terminal the line is redrawn in place; otherwise one line per finished trial is written.
    """

    def __init__(self, total: int, stream: TextIO | None = None, label: str = "trials", width: int = 24) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.label = label
        self.width = width
        self.done = 0
        self.failed = 0
        self.t0 = time.perf_counter()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def line(self, last: str = "") -> str:
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / self.done * (self.total - self.done) if self.done else math.nan
        eta_txt = f"ETA {eta:.0f} s" if math.isfinite(eta) else "ETA ?"
        text = (
            f"[{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} {self.label}  "
            f"{self.failed} failed  {elapsed:.0f} s  {eta_txt}"
        )
        return f"{text}  {last}" if last else text

    def update(self, ok: bool, last: str = "") -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        if self.tty:
            self.stream.write("\r" + self.line(last)[:160].ljust(100))
        else:
            self.stream.write(self.line(last) + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ---------------------------------------------------------------------------------------------------------
# The suite
# ---------------------------------------------------------------------------------------------------------


def resolve_trackers(requested: Sequence[str]) -> tuple[list[str], dict[str, str]]:
    """Split requested tracker names into the registered ones and ``{name: why skipped}`` for the rest.

    ``TRACKER+STAGE`` (e.g. ``physics+esprit``) names a tracker behind a surface-measurement stage of
    :mod:`radareye.measure` (``+none``: on the spectrum, without its default stage); both parts must be
    registered."""
    from radareye.measure.base import STAGES
    from radareye.track.base import TRACKERS

    ok, skipped = [], {}
    for name in requested:
        tracker, plus, stage = name.partition("+")
        if tracker not in TRACKERS:
            skipped[name] = f"tracker {tracker!r} is not registered (known: {', '.join(TRACKERS)})"
        elif plus and stage != "none" and stage not in STAGES:
            skipped[name] = f"measurement stage {stage!r} is not registered (known: {', '.join(STAGES)})"
        else:
            ok.append(name)
    return ok, skipped


def run_trials(
    specs: Sequence[TrialSpec],
    executor: Executor,
    progress: Progress | None = None,
    fn: Callable[[TrialSpec], TrialResult] = run_trial,
) -> list[TrialResult]:
    """Run trials on ``executor`` and return their results in trial order (whatever order they finished)."""
    results: dict[int, TrialResult] = {}
    for res in executor.map_unordered(fn, specs):
        results[res.spec.index] = res
        if progress is not None:
            progress.update(res.status == "ok", f"{res.spec.trial_id} {res.status}")
    if progress is not None:
        progress.close()
    missing = [s.trial_id for s in specs if s.index not in results]
    if missing:
        raise BenchError(f"executor returned no result for trials {missing}")
    return [results[s.index] for s in specs]


def run_suite(
    suite: Suite,
    out_dir: str | Path,
    *,
    trackers: Sequence[str] | None = None,
    synth: str | None = None,
    seeds: int | None = None,
    executor: str | Executor = "local",
    progress_stream: TextIO | None = None,
    command: Sequence[str] | None = None,
    fn: Callable[[TrialSpec], TrialResult] = run_trial,
) -> dict[str, Any]:
    """Run every trial of ``suite`` and write ``out_dir`` (see the module docstring). Returns the summary.

    ``trackers`` not in the registry are skipped and recorded in the summary (``skipped_trackers``).
    """
    requested = list(trackers) if trackers is not None else list(suite.trackers)
    names, skipped = resolve_trackers(requested)
    if not names:
        raise BenchError(f"none of the trackers {requested} is registered: " + "; ".join(skipped.values()))
    for name, why in skipped.items():
        print(f"radareye bench: skipping {name}: {why}", file=progress_stream or sys.stderr)
    specs = suite.trials(seeds=seeds, trackers=names, synth=synth)
    ex = make_executor(executor) if isinstance(executor, str) else executor
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "trials").mkdir(exist_ok=True)
    t0 = time.perf_counter()
    try:
        results = run_trials(specs, ex, Progress(len(specs), progress_stream), fn)
    finally:
        ex.close()
    wall_s = time.perf_counter() - t0
    summary = write_results(out, suite, results, executor=ex.describe(), skipped=skipped, command=command)
    summary["wall_s"] = wall_s
    _write_json(out / "summary.json", summary)
    return summary


def write_results(
    out: Path,
    suite: Suite,
    results: Sequence[TrialResult],
    *,
    executor: str,
    skipped: dict[str, str] | None = None,
    command: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Write results.csv, trials/*.npz, suite.toml and summary.json into ``out``; return the summary."""
    rows = [dict(r, trial_wall_s=res.wall_s) for res in results for r in res.rows]
    extra_cols = sorted({k for r in rows for k in r} - set(CSV_COLUMNS))
    with open(out / "results.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[*CSV_COLUMNS, *extra_cols], extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _csv_value(r.get(k)) for k in (*CSV_COLUMNS, *extra_cols)})
    for res in results:
        if res.data:
            np.savez_compressed(out / "trials" / f"{res.spec.trial_id}.npz", **res.data)
    (out / "suite.toml").write_text(suite.text)
    prov = provenance(suite, executor, command)
    prov["seeds"] = sorted({r.spec.seed for r in results})
    summary = {
        "suite": suite.name,
        "description": suite.description,
        "provenance": prov,
        "trials": [
            {
                "trial_id": r.spec.trial_id,
                "group": r.spec.group,
                "role": r.spec.role,
                "case": r.spec.case_label,
                "case_value": r.spec.case_value,
                "scenario": r.spec.scenario,
                "overrides": dict(r.spec.overrides),
                "seed": r.spec.seed,
                "synth": r.spec.synth,
                "status": r.status,
                "error": r.error,
                "wall_s": round(r.wall_s, 3),
            }
            for r in results
        ],
        "n_trials": len(results),
        "n_failed": sum(r.status != "ok" for r in results),
        "trackers": list(results[0].spec.trackers) if results else [],
        "skipped_trackers": dict(skipped or {}),
        "groups": {g.name: {"role": g.role, "param": g.param, "label": g.label} for g in suite.groups},
        "table": pooled_table(results, suite.lock_threshold_cm),
    }
    _write_json(out / "summary.json", summary)
    return summary


def pooled_table(results: Sequence[TrialResult], lock_threshold_cm: float = 2.0) -> list[dict[str, Any]]:
    """Metrics of every frame of a group's successful trials pooled, per group x tracker (``case`` = ``*``)
    and per group x case x tracker. Latency is pooled over updates too."""
    buckets: dict[tuple[str, str, str], list[tuple[TrialResult, int]]] = {}
    order: list[tuple[str, str, str]] = []
    for res in results:
        if res.status != "ok":
            continue
        for k, name in enumerate(res.data["trackers"]):
            for case in ("*", res.spec.case_label):
                key = (res.spec.group, case, str(name))
                if key not in buckets:
                    buckets[key] = []
                    order.append(key)
                buckets[key].append((res, k))
    table = []
    for key in order:
        group, case, name = key
        parts = buckets[key]
        est = np.concatenate([r.data["est_level_cm"][kk] for r, kk in parts])
        if not np.isfinite(est).any():
            continue
        truth = np.concatenate([r.data["truth_level_cm"] for r, _ in parts])
        lat = np.concatenate([r.data["latency_ms"][kk] for r, kk in parts])
        pouring = np.concatenate([r.data["pouring"] for r, _ in parts])
        # time continues across trials so that lock-loss episodes never join two trials
        times, offset = [], 0.0
        for r, _ in parts:
            t = r.data["time_s"]
            times.append(t - t[0] + offset)
            offset = float(times[-1][-1]) + 1e3
        m = tracking_metrics(truth, est, np.concatenate(times), lat, pouring, lock_threshold_cm)
        first = parts[0][0].spec
        m = {
            kk: (round(v, 6) if isinstance(v, float) and math.isfinite(v) else (None if isinstance(v, float) else v))
            for kk, v in m.items()
        }
        table.append(
            {
                "group": group,
                "role": first.role,
                "case": case,
                "case_value": first.case_value if case != "*" else None,
                "tracker": name,
                "n_trials": len(parts),
                **m,
            }
        )
    return table


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if not math.isfinite(v) else f"{v:.6g}"
    return v


def _write_json(path: Path, obj: Any) -> None:
    path.write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# ---------------------------------------------------------------------------------------------------------
# Provenance
# ---------------------------------------------------------------------------------------------------------

_PACKAGES = ("radareye", "numpy", "scipy", "mujoco", "sionna-rt", "torch", "dask", "distributed", "matplotlib")


def provenance(suite: Suite | None, executor: str, command: Sequence[str] | None = None) -> dict[str, Any]:
    """Where results came from: git commit (+ dirty flag), package versions, python, machine, suite file,
    its sha256, base seed, executor, command line, UTC time."""
    from importlib import metadata

    versions = {}
    for pkg in _PACKAGES:
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    repo = Path(__file__).resolve().parents[1]
    return {
        "git_commit": _git(repo, "rev-parse", "HEAD"),
        "git_dirty_files": len((_git(repo, "status", "--porcelain", "--untracked-files=no") or "").splitlines()),
        "git_dirty": bool(_git(repo, "status", "--porcelain", "--untracked-files=no")),
        "packages": versions,
        "python": platform.python_version(),
        "machine": {
            "node": platform.node(),
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(),
        },
        "suite_file": suite.path if suite else None,
        "suite_sha256": suite.sha256 if suite else None,
        "base_seed": suite.base_seed if suite else None,
        "executor": executor,
        "command": list(command) if command is not None else list(sys.argv),
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def _git(repo: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True, timeout=10, check=True)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


# ---------------------------------------------------------------------------------------------------------
# Reading results back
# ---------------------------------------------------------------------------------------------------------


def load_results(out_dir: str | Path) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """``(summary, rows)`` of a results folder written by :func:`run_suite`."""
    out = Path(out_dir)
    s_path, c_path = out / "summary.json", out / "results.csv"
    for p in (s_path, c_path):
        if not p.exists():
            raise BenchError(f"{p}: not found (is {out} a folder written by `radareye bench`?)")
    try:
        summary = json.loads(s_path.read_text())
    except json.JSONDecodeError as exc:
        raise BenchError(f"{s_path}: not valid JSON: {exc}") from None
    with open(c_path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return summary, rows


def load_trial(out_dir: str | Path, trial_id: str) -> dict[str, np.ndarray]:
    """The arrays of one trial (:data:`TRIAL_ARRAYS`)."""
    p = Path(out_dir) / "trials" / f"{trial_id}.npz"
    if not p.exists():
        raise BenchError(f"{p}: not found")
    with np.load(p, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def ok_trials(summary: dict[str, Any], group: str | None = None, role: str | None = None) -> Iterable[dict]:
    """The successful trials of a summary, optionally of one group or role."""
    for t in summary.get("trials", []):
        if t["status"] != "ok":
            continue
        if group is not None and t["group"] != group:
            continue
        if role is not None and t["role"] != role:
            continue
        yield t


def spec_with(spec: TrialSpec, **changes: Any) -> TrialSpec:
    """A copy of a spec with some fields changed (tests, re-runs)."""
    return replace(spec, **changes)
