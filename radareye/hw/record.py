"""``radareye record``: a live IWR6843 + DCA1000 capture written as the simulator writes its captures.

``DIR/capture.cfg`` the configuration sent (``RadarConfig.to_cfg()``: the quantized values the device uses),
written before the radar starts; ``DIR/capture.bin`` the raw byte stream exactly as the DCA1000 sent it,
lost bytes zero-filled at their place (a loss-free run is byte-identical to what the board streamed);
``DIR/frames.csv`` with header ``frame,host_time_s,lost_bytes`` (host_time_s = Unix time [s] when the
frame's last byte arrived; lost_bytes > 0 exactly for frames that lost data). Both files are appended and
flushed frame by frame, so a crash or an unplugged cable leaves a replayable capture of everything so far.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from radareye.errors import SourceError
from radareye.hw.dca1000 import AssembledFrame, rcvbuf_hint
from radareye.hw.live import Iwr6843Session

FRAMES_CSV_HEADER = "frame,host_time_s,lost_bytes\n"


@dataclass
class RecordSummary:
    """What a recording produced; ``stop_reason`` is ``frames``, ``seconds``, ``stream ended``,
    ``interrupted`` or ``error: ...``."""

    out_dir: Path
    frames: int = 0
    bytes_written: int = 0
    packets: int = 0
    lost_packets: int = 0
    reordered_packets: int = 0
    late_packets: int = 0
    lost_bytes: int = 0
    frames_with_loss: int = 0
    partial_tail_bytes: int = 0
    duration_s: float = 0.0
    stop_reason: str = ""
    notes: list[str] = field(default_factory=list)
    rcvbuf_requested: int = 0
    rcvbuf_granted: int = 0

    def lines(self) -> list[str]:
        out = [
            f"recorded {self.frames} frames, {self.bytes_written} bytes in {self.duration_s:.2f} s to {self.out_dir}"
            f" (stopped: {self.stop_reason})",
            f"packets {self.packets} received, {self.lost_packets} lost, {self.reordered_packets} reordered, "
            f"{self.late_packets} too late; {self.lost_bytes} bytes zero-filled in {self.frames_with_loss} frames",
        ]
        if self.lost_packets and self.rcvbuf_granted < self.rcvbuf_requested:
            out.append(
                f"the UDP receive buffer was capped at {self.rcvbuf_granted} bytes (asked {self.rcvbuf_requested}): "
                f"run `{rcvbuf_hint(self.rcvbuf_requested)}` and record again"
            )
        if self.partial_tail_bytes:
            out.append(f"{self.partial_tail_bytes} bytes of an incomplete last frame kept at the end of capture.bin")
        return out


def record(
    session: Iwr6843Session,
    out_dir: str | Path,
    max_frames: int | None = None,
    max_seconds: float | None = None,
    log: Callable[[str], None] | None = None,
) -> RecordSummary:
    """Start ``session``, write frames to ``out_dir`` until ``max_frames`` / ``max_seconds`` / the stream
    ends / Ctrl-C, and stop the session (sensorStop, then RECORD_STOP) on every exit path.

    Refuses to overwrite an existing non-empty ``capture.bin``. Errors during the run are re-raised after
    the files are closed and the radar stopped; Ctrl-C ends the recording normally (``interrupted``).
    """
    out = Path(out_dir)
    log = log or (lambda msg: None)
    out.mkdir(parents=True, exist_ok=True)
    bin_path = out / "capture.bin"
    if bin_path.exists() and bin_path.stat().st_size > 0:
        raise SourceError(f"{bin_path} exists: choose another --out (a capture is never overwritten)")
    (out / "capture.cfg").write_text(session.config.to_cfg())
    summary = RecordSummary(out)
    t0 = time.monotonic()
    with bin_path.open("wb") as fbin, (out / "frames.csv").open("w", newline="") as fcsv:
        fcsv.write(FRAMES_CSV_HEADER)
        fcsv.flush()

        def write(f: AssembledFrame) -> None:
            # The row first: if the run dies in between, a row without data is harmless to a replay, data
            # without its row would lose the frame's loss flag. A Ctrl-C waits until the frame is written
            # (_ctrl_c_after), so the row, the data and the summary never disagree.
            with _ctrl_c_after():
                fcsv.write(f"{f.index},{f.host_time_s:.6f},{f.lost_bytes}\n")
                fcsv.flush()
                fbin.write(f.data)
                fbin.flush()
                summary.frames += 1
                summary.bytes_written += len(f.data)
                summary.lost_bytes += f.lost_bytes
                summary.frames_with_loss += f.lost_bytes > 0

        def keep_rest() -> None:
            """Whole frames held in the reorder window, then the bytes of an incomplete last frame."""
            for f in session.assembler.flush():
                write(f)
            _write_tail(session, fbin, summary)

        try:
            session.start()
            t0 = time.monotonic()
            ended = True
            for f in session.frames():
                write(f)
                if max_frames is not None and summary.frames >= max_frames:
                    summary.stop_reason, ended = "frames", False
                    break
                if max_seconds is not None and time.monotonic() - t0 >= max_seconds:
                    summary.stop_reason, ended = "seconds", False
                    break
            if ended:
                summary.stop_reason = "stream ended"
                _write_tail(session, fbin, summary)
        except KeyboardInterrupt:
            summary.stop_reason = "interrupted"
            keep_rest()
        except BaseException as exc:
            summary.stop_reason = f"error: {exc}"
            keep_rest()
            raise
        finally:
            session.stop()
            summary.duration_s = time.monotonic() - t0
            st = session.assembler.stats
            summary.packets = st.packets
            summary.lost_packets = st.lost_packets
            summary.reordered_packets = st.reordered_packets
            summary.late_packets = st.late_packets
            summary.notes = list(session.notes)
            summary.rcvbuf_requested = session.dca.rcvbuf_requested
            summary.rcvbuf_granted = session.dca.rcvbuf_granted
    return summary


@contextmanager
def _ctrl_c_after() -> Iterator[None]:
    """A SIGINT (Ctrl-C) that arrives inside the block is raised as KeyboardInterrupt when the block ends, not
    in its middle. Only in the main thread (the only one Python delivers signals to); elsewhere a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[object] = []

    def defer(signum: int, frame: object) -> None:
        pending.append(frame)

    previous = signal.signal(signal.SIGINT, defer)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if pending:
        raise KeyboardInterrupt


def _write_tail(session: Iwr6843Session, fbin: object, summary: RecordSummary) -> None:
    """Keep the bytes of an incomplete last frame (the board sent them) at the end of capture.bin."""
    tail, holes = session.assembler.partial_tail()
    summary.lost_bytes += holes
    if tail:
        fbin.write(tail)  # type: ignore[attr-defined]
        fbin.flush()  # type: ignore[attr-defined]
        summary.partial_tail_bytes = len(tail)
        summary.bytes_written += len(tail)
