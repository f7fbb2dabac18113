"""``radareye track``: any frame source -> per-frame liquid level as CSV.

Contract (other tools rely on it)::

    radareye track --source replay --adc CAPTURE.bin --cfg CAPTURE.cfg --radar-height METRES \\
        [--container-radius METRES] [--tracker physics|peak|smooth|kalman|...] [--output levels.csv]

- Output: CSV with the header ``frame,time_s,level_cm`` and one row per frame, in frame order, to
  ``--output`` or stdout. ``level_cm`` is the level above the container's inner bottom; it is empty for a
  frame where no estimate could be made (lost bytes, unusable spectrum), never a made-up number. Frame numbers
  a source skips entirely (a live stream that lost whole frames) get rows with an empty level too, so row k
  is frame first + k.
- ``--radar-height``: distance from the radar to the container's inner bottom [m]. When omitted, it (and the
  container radius/height, lateral offset and tilt) is taken from ``scene.json`` beside the capture (what
  ``radareye simulate`` writes) or from the source's own ``metadata``; otherwise the command stops with an
  error saying so.
- The source is chosen with ``--source`` (any entry of :data:`radareye.io.registry.SOURCES`); its own
  options (``--adc``/``--cfg`` for ``replay``, ...) come from the source class's ``add_arguments``: the
  parser is built in two stages, ``--source`` first, then that source's options.
- Progress and the summary go to stderr only (``--quiet`` silences them).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from radareye.errors import RadarEyeError

DEFAULT_SOURCE = "replay"


class _TwoStageParser(argparse.ArgumentParser):
    """The ``track`` parser: before parsing, reads ``--source`` and adds that source's own options."""

    _source_added: str | None = None

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        if self._source_added is None:
            from radareye.io.registry import load_source_class

            pre = argparse.ArgumentParser(add_help=False)
            pre.add_argument("--source", default=DEFAULT_SOURCE)
            known, _ = pre.parse_known_args(list(sys.argv[1:] if args is None else args))
            try:
                cls = load_source_class(known.source)
            except KeyError as exc:
                self.error(str(exc.args[0]))
            except ImportError as exc:
                self.error(f"source {known.source!r} cannot be loaded: {exc}")
            cls.add_arguments(self)
            self._source_added = known.source
        return super().parse_known_args(args, namespace)


def _tracker_option(text: str) -> tuple[str, Any]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed: Any = json.loads(value)
    except ValueError:
        parsed = value
    return key.replace("-", "_"), parsed


def register(sub: argparse._SubParsersAction) -> None:
    from radareye.io.registry import SOURCES
    from radareye.track.base import TRACKERS

    p = sub.add_parser(
        "track",
        help="track the liquid level of a capture / simulation / live radar; CSV frame,time_s,level_cm",
        description=(
            "Per-frame liquid level as CSV (frame,time_s,level_cm; empty level_cm where no estimate). "
            "Source options depend on --source (see `radareye track --source NAME --help`)."
        ),
    )
    p.__class__ = _TwoStageParser
    p.add_argument(
        "--source",
        default=DEFAULT_SOURCE,
        choices=sorted(SOURCES),
        help=f"frame source (default {DEFAULT_SOURCE}); its options are listed below when given",
    )
    g = p.add_argument_group("mount and tracker")
    g.add_argument("--radar-height", type=float, metavar="METRES", help="radar to the container's inner bottom [m]")
    g.add_argument("--container-radius", type=float, metavar="METRES", help="inner radius of the opening [m]")
    g.add_argument("--container-height", type=float, metavar="METRES", help="inner height bottom to rim [m]")
    g.add_argument(
        "--tracker",
        default="physics",
        choices=list(TRACKERS),
        help="tracker (default physics): " + "; ".join(f"{k}: {v.help}" for k, v in TRACKERS.items()),
    )
    g.add_argument(
        "--tracker-option",
        action="append",
        default=[],
        type=_tracker_option,
        metavar="KEY=VALUE",
        help='tracker keyword option, VALUE as JSON (e.g. monotone=true, refine="ml"); repeatable',
    )
    g.add_argument(
        "--clutter",
        default=None,
        help="static-clutter filter (radareye.dsp.clutter): adaptive (default on the spectrum path; learns the rim, "
        "table and leakage, never the surface), none (default behind a measurement stage, which models static "
        "clutter itself), first-frames",
    )
    g.add_argument(
        "--measure",
        metavar="STAGE",
        default="auto",
        help="surface-measurement stage in front of the tracker (radareye.measure: esprit, peak, zoom, ml, phase, "
        "disc, esprit-free); auto (default): esprit for the physics tracker, none for the others; none: the "
        "tracker works on the spectrum",
    )
    g.add_argument("--window", default="hann", choices=["none", "hann"], help="beamformer sample window (hann)")
    o = p.add_argument_group("output")
    o.add_argument("--output", "-o", metavar="CSV", help="write the levels here (default stdout)")
    o.add_argument("--max-frames", type=int, metavar="N", help="stop after N frames")
    o.add_argument("--quiet", "-q", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run_track)


def _metadata(args: argparse.Namespace, source: object) -> dict[str, Any]:
    meta = getattr(source, "metadata", None)
    if isinstance(meta, dict) and meta:
        return meta
    adc = getattr(args, "adc", None)
    if adc:
        from radareye.io.replay import capture_metadata

        return capture_metadata(adc)
    return {}


def mount_geometry(args: argparse.Namespace, source: object) -> tuple[Any, str]:
    """The :class:`MountGeometry` from the options, else from the capture's scene.json / source metadata.

    Returns (geometry, where it came from). Raises :class:`RadarEyeError` when the radar height is unknown.
    """
    from radareye.dsp.types import MountGeometry

    meta = _metadata(args, source)
    height = args.radar_height if args.radar_height is not None else meta.get("radar_height_m")
    if height is None:
        where = getattr(args, "adc", None)
        hint = f" and no scene.json with radar_height_m beside {where}" if where else ""
        raise RadarEyeError(
            f"--radar-height METRES is required (distance from the radar to the container's inner bottom){hint}"
        )
    try:
        height = float(height)
    except (TypeError, ValueError):
        raise RadarEyeError(f"scene.json: radar_height_m must be a number, got {height!r}") from None
    if not (math.isfinite(height) and height > 0):
        raise RadarEyeError(f"--radar-height must be a positive number of metres, got {height!r}")
    radius = args.container_radius if args.container_radius is not None else meta.get("container_radius_m", 0.04)
    cheight = args.container_height if args.container_height is not None else meta.get("container_height_m")
    try:
        geo = MountGeometry(
            radar_height_m=height,
            container_radius_m=float(radius),
            container_height_m=None if cheight is None else float(cheight),
            lateral_offset_m=float(meta.get("lateral_offset_m", 0.0)),
            tilt_rad=float(meta.get("tilt_rad", 0.0)),
        )
    except (TypeError, ValueError) as exc:
        raise RadarEyeError(f"scene.json: bad mount geometry field: {exc}") from None
    if not geo.container_radius_m > 0:
        raise RadarEyeError(f"--container-radius must be > 0, got {geo.container_radius_m!r}")
    src = "options" if args.radar_height is not None else "scene.json / source metadata"
    return geo, src


class _RangeOnlyPipeline:
    """Stands in for :class:`radareye.pipeline.Pipeline` on sources whose frames carry a range profile
    instead of raw ADC (``range_only = True``, e.g. ``iwr6843-tlv``): the source's own range-only estimate."""

    def __init__(self, source: Any, geometry: Any) -> None:
        self.source = source
        self.geometry = geometry
        self.cfg = source.config

    def process(self, frame: Any) -> Any:
        h = self.geometry.radar_height_m
        return self.source.level_estimate(frame, h, max_range_m=h + 0.02)


def _fmt_level(level_cm: float) -> str:
    return f"{level_cm:.4f}" if math.isfinite(level_cm) else ""


def run_track(args: argparse.Namespace) -> int:
    from radareye.io.registry import load_source_class
    from radareye.pipeline import Pipeline

    cls = load_source_class(args.source)
    source = cls.from_args(args)
    try:
        geometry, geo_from = mount_geometry(args, source)
        options = dict(args.tracker_option)
        if getattr(source, "range_only", False):  # e.g. iwr6843-tlv: range profiles, no raw ADC
            pipe = _RangeOnlyPipeline(source, geometry)
            if not args.quiet:
                print(
                    f"radareye track: source {args.source} gives range profiles only: range-only estimate "
                    "(bin-level accuracy, no angle selection, no tracker)",
                    file=sys.stderr,
                )
        else:
            from radareye.measure.base import STAGES

            if args.measure not in ("auto", "none") and args.measure not in STAGES:
                raise RadarEyeError(
                    f"--measure: unknown stage {args.measure!r}; known: auto, none, {', '.join(STAGES)}"
                )
            try:
                pipe = Pipeline(
                    source.config,
                    geometry,
                    tracker=args.tracker,
                    clutter=args.clutter or "auto",
                    tracker_options=options,
                    window=args.window,
                    measure=args.measure,
                )
            except TypeError as exc:
                raise RadarEyeError(f"--tracker-option: {exc}") from None
            if not args.quiet:
                stage = f" after measurement stage {pipe.measure}" if pipe.measure else " on the spectrum"
                print(
                    f"radareye track: source {args.source}, tracker {args.tracker}{stage}, grid {pipe.grid.shape} "
                    f"[angle, range], radar height {geometry.radar_height_m:.4f} m ({geo_from})",
                    file=sys.stderr,
                )
        out: TextIO
        if args.output:
            Path(args.output).parent.mkdir(parents=True, exist_ok=True)
            out = open(args.output, "w", newline="")  # noqa: SIM115 - closed below
        else:
            out = sys.stdout
        try:
            stats = _track(pipe, source, out, args)
        finally:
            if out is not sys.stdout:
                out.close()
            else:
                out.flush()
    finally:
        source.close()
    if not args.quiet:
        print(
            f"radareye track: {stats['rows']} frames in {stats['elapsed_s']:.2f} s, "
            f"{stats['empty']} without an estimate ({stats['lost']} with lost bytes, {stats['missing']} never "
            f"received){' -> ' + args.output if args.output else ''}",
            file=sys.stderr,
        )
    return 0


def _track(pipe: Any, source: Any, out: TextIO, args: argparse.Namespace) -> dict[str, Any]:
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["frame", "time_s", "level_cm"])
    period = pipe.cfg.frame_period_s
    rows = empty = lost = missing = 0
    last_index: int | None = None
    last_time = math.nan
    t0 = last_report = time.perf_counter()
    for frame in source:
        if last_index is not None and frame.index > last_index + 1:
            for k in range(last_index + 1, frame.index):  # frames the source never delivered: kept, empty
                t_k = last_time + (k - last_index) * period if math.isfinite(period) else math.nan
                writer.writerow([k, f"{t_k:.6f}" if math.isfinite(t_k) else "", ""])
                rows += 1
                empty += 1
                missing += 1
        elif last_index is not None and frame.index <= last_index:
            print(
                f"radareye track: warning: frame {frame.index} arrived after frame {last_index}; "
                "written in arrival order",
                file=sys.stderr,
            )
        est = pipe.process(frame)
        if not frame.complete:
            lost += 1
        if not est.valid:
            empty += 1
        writer.writerow([frame.index, f"{frame.time_s:.6f}", _fmt_level(est.level_cm)])
        rows += 1
        last_index = frame.index if last_index is None else max(last_index, frame.index)
        last_time = frame.time_s
        now = time.perf_counter()
        if not args.quiet and now - last_report > 2.0:
            print(f"radareye track: {rows} frames ({rows / (now - t0):.0f} frames/s)", file=sys.stderr)
            last_report = now
        if args.max_frames is not None and rows >= args.max_frames:
            break
    return {"rows": rows, "empty": empty, "lost": lost, "missing": missing, "elapsed_s": time.perf_counter() - t0}
