"""Real-time view: the AoA-ToF spectrum, the range profile and the level curve of the chosen tracker.

:class:`LiveView` owns a matplotlib figure with three panels and is fed ``(spectrum, estimate, time_s)``
per frame. Interactive use draws into a window; headless use (``MPLBACKEND=Agg`` or ``save_dir``) renders
PNG files. matplotlib is imported only here.
"""

from __future__ import annotations

import math
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate


class LiveView:
    """Three-panel live figure.

    Args:
        grid: the spectra's grid (angles [rad] from boresight, one-way ranges [m]).
        geometry: the mount (to draw ranges as levels).
        tracker_name: shown in the title.
        history_s: seconds of level curve kept on screen.
        interactive: draw into a window (False: off-screen Agg canvas).
    """

    def __init__(
        self,
        grid: AoaTofGrid,
        geometry: MountGeometry,
        tracker_name: str = "",
        history_s: float = 20.0,
        interactive: bool = True,
    ) -> None:
        import matplotlib

        if not interactive:
            matplotlib.use("Agg", force=True)
        import matplotlib.pyplot as plt

        self.plt = plt
        self.grid = grid
        self.geometry = geometry
        self.interactive = interactive
        self.history_s = history_s
        self.times: deque[float] = deque()
        self.levels: deque[float] = deque()
        self.fig, (self.ax_spec, self.ax_prof, self.ax_level) = plt.subplots(
            1, 3, figsize=(11, 3.6), gridspec_kw={"width_ratios": [1.3, 1.0, 1.5]}
        )
        angles_deg = np.degrees(grid.angles_rad)
        ranges_cm = grid.ranges_m * 100.0
        extent = (ranges_cm[0], ranges_cm[-1], angles_deg[0], angles_deg[-1])
        self.im = self.ax_spec.imshow(
            np.zeros(grid.shape), origin="lower", aspect="auto", extent=extent, cmap="viridis", vmin=0, vmax=1
        )
        (self.mark,) = self.ax_spec.plot([], [], "r+", ms=12, mew=2)
        self.ax_spec.set_xlabel("range [cm]")
        self.ax_spec.set_ylabel("angle [deg]")
        self.ax_spec.set_title("AoA-ToF spectrum (normalized)")
        (self.prof,) = self.ax_prof.plot(ranges_cm, np.zeros(grid.shape[1]), "k-")
        self.prof_mark = self.ax_prof.axvline(np.nan, color="r")
        self.ax_prof.set_xlim(ranges_cm[0], ranges_cm[-1])
        self.ax_prof.set_ylim(-40, 1)
        self.ax_prof.set_xlabel("range [cm]")
        self.ax_prof.set_ylabel("max over angle [dB]")
        self.ax_prof.set_title("range profile")
        (self.curve,) = self.ax_level.plot([], [], "b-")
        self.ax_level.set_xlabel("time [s]")
        self.ax_level.set_ylabel("level [cm]")
        self.ax_level.set_title(f"level ({tracker_name})" if tracker_name else "level")
        top = (geometry.container_height_m or (geometry.radar_height_m - grid.ranges_m[0])) * 100.0
        self.ax_level.set_ylim(-0.5, top + 0.5)
        self.fig.tight_layout()
        if interactive:
            plt.ion()
            plt.show(block=False)

    def update(self, spectrum: Spectrum | None, estimate: LevelEstimate, time_s: float) -> None:
        """Add one frame (``spectrum`` None for a skipped frame: only the level curve advances)."""
        self.times.append(time_s)
        self.levels.append(estimate.level_cm if estimate.valid else math.nan)
        while self.times and self.times[0] < time_s - self.history_s:
            self.times.popleft()
            self.levels.popleft()
        if spectrum is not None:
            p = np.asarray(spectrum.power, dtype=np.float64)
            peak = p.max()
            norm = p / peak if peak > 0 else p
            self.im.set_data(norm)
            prof = norm.max(axis=0)
            self.prof.set_ydata(20 * np.log10(np.maximum(prof, 1e-3)))
        if estimate.valid and estimate.bin[0] >= 0:
            i, _ = estimate.bin
            r_cm = estimate.range_m * 100.0
            self.mark.set_data([r_cm], [math.degrees(self.grid.angles_rad[i])])
            self.prof_mark.set_xdata([r_cm, r_cm])
        self.curve.set_data(np.asarray(self.times), np.asarray(self.levels))
        self.ax_level.set_xlim(max(0.0, time_s - self.history_s), max(time_s, 1e-3))

    def draw(self) -> None:
        """Render: a window refresh when interactive, else the off-screen canvas."""
        if self.interactive:
            self.fig.canvas.draw_idle()
            self.plt.pause(0.001)
        else:
            self.fig.canvas.draw()

    def save(self, path: str | Path) -> None:
        self.fig.savefig(path, dpi=80)

    def close(self) -> None:
        self.plt.close(self.fig)


def run_live(
    pipe: Any,
    source: Any,
    tracker_name: str,
    pace: bool = True,
    save_dir: str | Path | None = None,
    max_frames: int | None = None,
    draw_every: int = 1,
) -> int:
    """Feed ``source`` through ``pipe`` into a :class:`LiveView`; returns the number of frames shown.

    ``pace``: sleep so that frames are shown at their recorded times (replay, simulation). ``save_dir``:
    headless, write ``frame_NNNNN.png`` every ``draw_every`` frames.
    """
    view = LiveView(pipe.grid, pipe.geometry, tracker_name, interactive=save_dir is None)
    out = Path(save_dir) if save_dir is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    n = 0
    t_wall0 = time.perf_counter()
    t_frame0: float | None = None
    try:
        for frame in source:
            est = pipe.process(frame)
            view.update(pipe.last_spectrum, est, frame.time_s)
            if t_frame0 is None:
                t_frame0 = frame.time_s
            if pace:
                wait = (frame.time_s - t_frame0) - (time.perf_counter() - t_wall0)
                if wait > 0:
                    time.sleep(wait)
            if n % draw_every == 0:
                view.draw()
                if out is not None:
                    view.save(out / f"frame_{frame.index:05d}.png")
            n += 1
            if max_frames is not None and n >= max_frames:
                break
    finally:
        view.close()
    return n
