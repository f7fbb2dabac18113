"""A conformance check every registered frame source must pass (in the spirit of Gymnasium's env checker).

``check_source(source)`` raises :class:`SourceConformanceError` describing the first violation of the
frame contract (:mod:`radareye.frame`).
"""

from __future__ import annotations

import math

import numpy as np

from radareye.config import RadarConfig
from radareye.errors import RadarEyeError
from radareye.frame import RadarFrame


class SourceConformanceError(RadarEyeError):
    """A frame source that breaks the frame contract."""


def check_source(source: object, max_frames: int = 5) -> list[RadarFrame]:
    """Check ``source`` against the FrameSource contract; returns the frames it read (at most ``max_frames``).

    Checks: a :class:`RadarConfig` ``config``; frames are :class:`RadarFrame` with complex64 ``adc`` of shape
    ``config.frame_shape`` [chirps, rx, samples], finite values, strictly increasing indices, non-decreasing
    finite times, integer ``lost_bytes`` >= 0 (sources with ``range_only = True`` yield frames with a finite 1-D
    ``range_profile_db`` instead of ``adc``); ``close()`` can be called twice; the context-manager protocol.
    """
    name = type(source).__name__
    cfg = getattr(source, "config", None)
    if not isinstance(cfg, RadarConfig):
        raise SourceConformanceError(f"{name}.config is {type(cfg).__name__}, not RadarConfig")
    for attr in ("__iter__", "close", "__enter__", "__exit__"):
        if not callable(getattr(source, attr, None)):
            raise SourceConformanceError(f"{name} has no {attr}()")
    range_only = bool(getattr(source, "range_only", False))
    frames: list[RadarFrame] = []
    for frame in source:  # type: ignore[attr-defined]
        where = f"{name} frame #{len(frames)}"
        if range_only:  # frames carry a range profile (float [bins]) instead of raw ADC
            prof = getattr(frame, "range_profile_db", None)
            if not isinstance(prof, np.ndarray) or prof.ndim != 1 or not np.isfinite(prof).all():
                raise SourceConformanceError(f"{where}: range-only frame needs a finite 1-D range_profile_db")
        elif not isinstance(frame, RadarFrame):
            raise SourceConformanceError(f"{where} is {type(frame).__name__}, not RadarFrame")
        elif not isinstance(frame.adc, np.ndarray) or frame.adc.dtype != np.complex64:
            raise SourceConformanceError(
                f"{where}: adc must be a complex64 ndarray, got {getattr(frame.adc, 'dtype', None)}"
            )
        elif frame.adc.shape != cfg.frame_shape:
            raise SourceConformanceError(
                f"{where}: adc shape {frame.adc.shape} != config frame_shape {cfg.frame_shape}"
            )
        elif not np.isfinite(frame.adc).all():
            raise SourceConformanceError(f"{where}: adc holds NaN or inf")
        if not isinstance(frame.lost_bytes, int | np.integer) or frame.lost_bytes < 0:
            raise SourceConformanceError(f"{where}: lost_bytes must be an int >= 0, got {frame.lost_bytes!r}")
        if not math.isfinite(frame.time_s):
            raise SourceConformanceError(f"{where}: time_s is not finite")
        if frames:
            if frame.index <= frames[-1].index:
                raise SourceConformanceError(f"{where}: index {frame.index} after {frames[-1].index}")
            if frame.time_s < frames[-1].time_s:
                raise SourceConformanceError(f"{where}: time_s {frame.time_s} before {frames[-1].time_s}")
        frames.append(frame)
        if len(frames) >= max_frames:
            break
    if not frames:
        raise SourceConformanceError(f"{name} yielded no frame")
    source.close()  # type: ignore[attr-defined]
    source.close()  # type: ignore[attr-defined]
    return frames
