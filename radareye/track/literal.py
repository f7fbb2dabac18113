"""Literal references of the physics tracker's minimum-cost path (slow; for tests and the latency benchmark).

- :class:`LiteralPhysicsTracker`: the same incremental problem as :class:`radareye.track.physics.
  PhysicsTracker`, written as explicit Python loops over every allowed transition (target cell x source cell),
  with the paper's transition cost evaluated term by term and the constraints checked one by one. Back-pointers
  are kept for every slot (no ring, no commit), so its :meth:`path` is the exact optimum.
- :func:`path_cost` and :func:`brute_force_path`: the cost of a given path and the optimum by enumerating
  every path, for tiny inputs (validates the literal tracker itself).

Conventions (shared with the fast tracker, see its module docstring): the predecessor of slot 0 is a
phantom node with P = 0 (pinned to the start cell, free, or after a static period any allowed cell at the cost
-2 sum of the static frames' P there); E_t(x) is the cost of the best path ending at x.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from radareye.constants import C_M_PER_S
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import Tracker, container_range_mask, opening_mask, spectrum_usable
from radareye.track.kalman import RangeFilter
from radareye.track.physics import auto_rise_cells, penalty_weights
from radareye.track.refine import RangeRefiner


def transition_cost(
    p_from: float, p_to: float, di: int, dj: int, w: float = 1.0, w_theta: float = 0.1, w_tau: float = 0.1
) -> float:
    """The paper's cost of one transition: -P_t(i, j) - P_t+1(i', j') + w (w_theta |di| + w_tau |dj|)."""
    return -p_from - p_to + w * (w_theta * abs(di) + w_tau * abs(dj))


def allowed(
    di: int,
    dj: int,
    q: int,
    max_cells: int | None = None,
    monotone: bool = False,
    slosh_cells: int = 0,
) -> bool:
    """Whether a transition by (di, dj) cells is allowed: inside the Q x Q neighbourhood, |dj| <= max_cells
    (the rate bound, None = none) and, when ``monotone``, dj <= slosh_cells (range may not grow more)."""
    half = (q - 1) // 2
    if abs(di) > half or abs(dj) > half:
        return False
    if max_cells is not None and abs(dj) > max_cells:
        return False
    if monotone and dj > slosh_cells:
        return False
    return True


def cumulative_allowance_cells(max_rate_m_per_s: float | None, times_s: list[float], range_step_m: float) -> int | None:
    """Range cells the rate bound allows at the last of the slots at ``times_s``: floor of the cumulative
    allowance v * (t_last - t_first) / step minus its floor one slot earlier (None = no bound)."""
    if max_rate_m_per_s is None or not range_step_m > 0:
        return None
    total = 0.0
    floors = [0]
    for a, b in itertools.pairwise(times_s):
        total += max_rate_m_per_s * max(b - a, 0.0) / range_step_m
        floors.append(math.floor(total + 1e-9))
    return floors[-1] - floors[-2] if len(floors) > 1 else 0


def path_cost(powers: list[np.ndarray], path: list[tuple[int, int]], **weights: float) -> float:
    """Cost of ``path`` (one (i, j) per slot) through normalized spectra ``powers`` ([n_a, n_r] each), the sum
    of :func:`transition_cost` over consecutive slots (no phantom start)."""
    total = 0.0
    for t in range(len(path) - 1):
        (i, j), (k, m) = path[t], path[t + 1]
        total += transition_cost(float(powers[t][i, j]), float(powers[t + 1][k, m]), k - i, m - j, **weights)
    return total


def brute_force_path(
    powers: list[np.ndarray], q: int, start: tuple[int, int] | None = None, **weights: float
) -> list[tuple[int, int]]:
    """The minimum-cost path by enumerating every sequence of cells (tiny inputs only: n_cells ** T paths).

    ``start``: the phantom predecessor of slot 0 (P = 0; its transition into slot 0 is charged and must be
    allowed); None = free start (slot 0 counted once as a path end, plus -P_0 for the free phantom sitting on
    the same cell, i.e. like an interior node).
    """
    n_a, n_r = powers[0].shape
    cells = [(i, j) for i in range(n_a) for j in range(n_r)]
    best, best_path = math.inf, None
    for cand in itertools.product(cells, repeat=len(powers)):
        ok = all(allowed(b[0] - a[0], b[1] - a[1], q) for a, b in itertools.pairwise(cand))
        if not ok:
            continue
        c = path_cost(powers, list(cand), **weights)
        if start is None:
            c += -float(powers[0][cand[0]])
        else:
            di, dj = cand[0][0] - start[0], cand[0][1] - start[1]
            if not allowed(di, dj, q):
                continue
            c += transition_cost(0.0, float(powers[0][cand[0]]), di, dj, **weights)
        if c < best:
            best, best_path = c, list(cand)
    assert best_path is not None
    return best_path


class LiteralPhysicsTracker(Tracker):
    """Loop-by-loop reference of :class:`radareye.track.physics.PhysicsTracker` (same options, same results,
    about 10^3 times slower). ``history`` is accepted and ignored: every back-pointer is kept."""

    def __init__(
        self,
        grid: AoaTofGrid,
        geometry: MountGeometry,
        q: int = 5,
        w: float = 1.0,
        w_theta: float = 0.1,
        w_tau: float = 0.1,
        normalize: str = "max",
        init_frames: int = 10,
        max_flow_ml_per_s: float | None = 150.0,
        rate_margin_cm_per_s: float = 2.0,
        monotone: bool | str = False,
        slosh_cells: int = 0,
        opening_window: bool = True,
        inside_container: bool = True,
        refine: str | None = "parabolic",
        level_filter: bool = False,
        edge_tails: bool = True,
        history: int = 0,
        frame_period_s: float = 0.02,
        penalty_unit: str = "resolution",
        range_resolution_m: float = 0.0416,
        angle_resolution_rad: float = 0.5,
    ) -> None:
        super().__init__(grid, geometry)
        self.q, self.w, self.w_theta, self.w_tau = q, w, w_theta, w_tau
        self.penalty_unit = penalty_unit
        self.range_resolution_m, self.angle_resolution_rad = range_resolution_m, angle_resolution_rad
        self._a, self._b = penalty_weights(
            grid, w, w_theta, w_tau, penalty_unit, range_resolution_m, angle_resolution_rad
        )
        self.normalize = normalize
        self.init_frames = init_frames
        if max_flow_ml_per_s is None:
            self.max_rate_m_per_s = None
        else:
            area = math.pi * geometry.container_radius_m**2
            self.max_rate_m_per_s = max_flow_ml_per_s * 1e-6 / area + rate_margin_cm_per_s / 100.0
        self.monotone, self.slosh_cells = monotone, slosh_cells
        self._rise_cells = auto_rise_cells(grid)
        self.opening_window = opening_window
        self.edge_tails = edge_tails
        self.mask = opening_mask(grid, geometry) if opening_window else np.ones(grid.shape, dtype=bool)
        if inside_container:
            self.mask &= container_range_mask(grid, geometry)
        self.refiner = RangeRefiner(refine, grid, geometry)
        self.level_filter = RangeFilter() if level_filter else None
        self.frame_period_s = frame_period_s
        self.reset(None)

    def set_waveform(self, freqs_hz: np.ndarray, spacing_m: float) -> None:
        """As :meth:`radareye.track.physics.PhysicsTracker.set_waveform`."""
        super().set_waveform(freqs_hz, spacing_m)
        f = np.asarray(freqs_hz, dtype=np.float64)
        if f.shape[0] > 1:
            self.range_resolution_m = C_M_PER_S / (2.0 * abs(f[-1] - f[0]) * f.shape[0] / (f.shape[0] - 1))
            self._a, self._b = penalty_weights(
                self.grid,
                self.w,
                self.w_theta,
                self.w_tau,
                self.penalty_unit,
                self.range_resolution_m,
                self.angle_resolution_rad,
            )

    def reset(self, initial: LevelEstimate | None = None) -> None:
        n_a, n_r = self.grid.shape
        self.refiner.reset()
        if self.level_filter is not None:
            self.level_filter.reset()
        self._bps: list[list[list[tuple[int, int]]]] = []  # per slot: [i'][j'] -> source cell
        self._updates: list[object] = []  # per update: slot number, "init" or None
        self._last_t = math.nan
        self._times = [0.0]  # slot times as the allowance sees them (dt of each slot accumulated)
        self._init: list[list[float]] | None = None
        self._init_n = 0
        self._start: tuple[int, int] | None = None
        self._soft = False  # the start is the best path's predecessor of slot 0 (after a static period)
        self._filling = False
        self._prev = [[0.0] * n_r for _ in range(n_a)]
        start = self._initial_cell(initial)
        if start is not None:
            if not self.mask[start]:
                cells = [(i, j) for i in range(n_a) for j in range(n_r) if self.mask[i, j]]
                start = min(cells, key=lambda c: (c[0] - start[0]) ** 2 + (c[1] - start[1]) ** 2)
            self._pin(start)
        elif self.init_frames > 0:
            self._e = None
            self._init = [[0.0] * n_r for _ in range(n_a)]
        else:
            self._e = [[0.0 if self.mask[i, j] else math.inf for j in range(n_r)] for i in range(n_a)]

    def _pin(self, cell: tuple[int, int]) -> None:
        n_a, n_r = self.grid.shape
        self._e = [[math.inf] * n_r for _ in range(n_a)]
        self._e[cell[0]][cell[1]] = 0.0
        self._prev = [[0.0] * n_r for _ in range(n_a)]
        self._start = cell

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        power = np.asarray(self._check(spectrum), dtype=np.float64)
        n_a, n_r = self.grid.shape
        if not spectrum_usable(power):
            self._updates.append(None)
            return LevelEstimate.none()
        usable = [[bool(self.mask[i, j]) for j in range(n_r)] for i in range(n_a)]
        # the nearest allowed range cell (rim - 1 cm with inside_container): the near edge the tails run into
        j0 = min([j for j in range(n_r) if any(self.mask[i, j] for i in range(n_a))] or [0])
        if self.edge_tails and n_r >= 3:
            env = [max(float(power[i, j]) for i in range(n_a)) for j in range(n_r)]
            k = j0  # leading descent of the range envelope from j0: env[j0] > env[j0 + 1] > ... > env[k]
            while k < n_r - 1 and env[k + 1] < env[k]:
                k += 1
            m = 0  # trailing ascent into the grid's last cell
            while m < n_r - 1 and env[n_r - 2 - m] < env[n_r - 1 - m]:
                m += 1
            if (k > j0 or m) and any(self.mask[i, j] for i in range(n_a) for j in range(k, n_r - m)):
                usable = [[usable[i][j] and k <= j < n_r - m for j in range(n_r)] for i in range(n_a)]
        p = [[float(power[i, j]) if usable[i][j] else 0.0 for j in range(n_r)] for i in range(n_a)]
        if self.normalize == "max":
            peak = max(max(row) for row in p)
            if not peak > 0:
                self._updates.append(None)
                return LevelEstimate.none()
            p = [[v / peak for v in row] for row in p]
        elif usable == [[bool(self.mask[i, j]) for j in range(n_r)] for i in range(n_a)]:
            p = [[float(power[i, j]) for j in range(n_r)] for i in range(n_a)]
        t = float(spectrum.time_s)
        if self._e is None:
            for i in range(n_a):
                for j in range(n_r):
                    self._init[i][j] += p[i][j]
            self._init_n += 1
            self._updates.append("init")
            cells = [(i, j) for i in range(n_a) for j in range(n_r) if self.mask[i, j]]
            v = self._init
            interior = [
                (i, j)
                for (i, j) in cells
                if 0 < j < n_r - 1
                and v[i][j] > (v[i][j - 1] if self.mask[i, j - 1] else -math.inf)
                and v[i][j] >= (v[i][j + 1] if self.mask[i, j + 1] else -math.inf)
            ]
            best = max(interior or cells, key=lambda c: (v[c[0]][c[1]], -c[0] * n_r - c[1]))
            if self._init_n >= self.init_frames:
                # every allowed cell may start the path, at the cost of staying there through the init frames
                # (each frame an interior slot: two transitions charge it); best is only the estimate meanwhile
                self._e = [[-2.0 * v[i][j] if self.mask[i, j] else math.inf for j in range(n_r)] for i in range(n_a)]
                self._prev = [[0.0] * n_r for _ in range(n_a)]
                self._start = best
                self._soft = True
                self._last_t = t
            r = self._filtered(self.refiner.refine(spectrum, *best), t)
            return self._estimate(best[0], best[1], r, p[best[0]][best[1]])
        dt = t - self._last_t if math.isfinite(self._last_t) else self.frame_period_s
        if not (math.isfinite(dt) and dt > 0):
            dt = self.frame_period_s
        step = self.grid.range_step_m if n_r > 1 else 0.0
        self._times.append(self._times[-1] + dt)
        max_cells = cumulative_allowance_cells(self.max_rate_m_per_s, self._times, step)
        half = (self.q - 1) // 2
        mono = self.monotone is True or (self.monotone == "auto" and self._filling)
        e_new = [[math.inf] * n_r for _ in range(n_a)]
        bp = [[(-1, -1)] * n_r for _ in range(n_a)]
        for i2 in range(n_a):
            for j2 in range(n_r):
                if not self.mask[i2, j2]:
                    continue
                for i1 in range(max(0, i2 - half), min(n_a, i2 + half + 1)):
                    for j1 in range(max(0, j2 - half), min(n_r, j2 + half + 1)):
                        di, dj = i2 - i1, j2 - j1
                        if not allowed(di, dj, self.q, max_cells, mono, self.slosh_cells):
                            continue
                        c = self._e[i1][j1] + transition_cost(
                            self._prev[i1][j1], p[i2][j2], di, dj, 1.0, self._a, self._b
                        )
                        if c < e_new[i2][j2]:
                            e_new[i2][j2], bp[i2][j2] = c, (i1, j1)
        finite = [(e_new[i][j], i, j) for i in range(n_a) for j in range(n_r) if math.isfinite(e_new[i][j])]
        if not finite:  # every cell unreachable: restart free from here
            e_new = [[-p[i][j] if self.mask[i, j] else math.inf for j in range(n_r)] for i in range(n_a)]
            finite = [(e_new[i][j], i, j) for i in range(n_a) for j in range(n_r) if self.mask[i, j]]
        _, bi, bj = min(finite)
        if self.monotone == "auto" and not self._filling and self._start is not None:
            self._filling = bj <= self._start[1] - self._rise_cells
        self._bps.append(bp)
        self._updates.append(len(self._bps) - 1)
        self._e, self._prev, self._last_t = e_new, p, t
        return self._estimate(bi, bj, self._filtered(self.refiner.refine(spectrum, bi, bj), t), p[bi][bj])

    def _filtered(self, range_m: float, time_s: float) -> float:
        if self.level_filter is None:
            return range_m
        return self.level_filter.update(range_m, time_s, self.frame_period_s)[0]

    def path(self) -> np.ndarray:
        n_a, n_r = self.grid.shape
        cells: list[tuple[int, int]] = []
        if self._bps:
            finite = [(self._e[i][j], i, j) for i in range(n_a) for j in range(n_r)]
            _, i, j = min(finite)
            cells = [(i, j)]
            for s in range(len(self._bps) - 1, 0, -1):
                cells.append(self._bps[s][cells[-1][0]][cells[-1][1]])
            cells.reverse()
        start = self._start
        if self._soft and cells and self._bps[0][cells[0][0]][cells[0][1]] != (-1, -1):
            start = self._bps[0][cells[0][0]][cells[0][1]]
        out = np.full((len(self._updates), 2), -1, dtype=np.int64)
        for k, u in enumerate(self._updates):
            if isinstance(u, int):
                out[k] = cells[u]
            elif u == "init" and start is not None:
                out[k] = start
        return out
