"""The paper's physics-informed tracker: a minimum-cost path through the AoA-ToF spectra, solved incrementally.

Cost (the paper's)
------------------
A path visits one grid cell x_t = (i_t, j_t) (angle index, range index) per slot t. A transition from
(i, j) at t to (i', j') at t + 1 costs

    c = -P_t(i, j) - P_{t+1}(i', j') + w * (w_theta * |i - i'| + w_tau * |j - j'|),

with w_theta = w_tau = 0.1 and w = 1 by default, and is allowed only inside the Q x Q neighbourhood
|i - i'|, |j - j'| <= (Q - 1) / 2 (Q = 5). The index distances are counted in resolution cells by default
(``penalty_unit="resolution"``: |dj| scaled by range_step / (c / 2B), |di| by angle_step / (2 / n_rx)), so
that moving by one range resolution cell costs a tenth of a frame's peak on any grid; ``penalty_unit="cell"``
uses raw grid indices as the paper writes them (on the default grid, 18 cells per range bin, that makes the
path lag a moving surface). The path's cost is the sum over its transitions; the estimate at slot T is the
end cell of the minimum-cost path over slots 0..T.

Normalization
-------------
``normalize="max"`` (default) divides every spectrum by its maximum over the cells the tracker may use (the
opening window when that option is on): the best cell of every frame is worth exactly -1, so the weights have
the same meaning at every SNR, receiver gain and range, and a frame cannot dominate the path by being loud.
``"none"`` uses P as given (for tests and for inputs that are already normalized).

Incremental solution (Viterbi)
------------------------------
E_t(x) is the cost of the best path ending at x at slot t. With the previous normalized spectrum P_{t-1}:

    E_t(x') = min_{x in N(x')} [E_{t-1}(x) - P_{t-1}(x) + w (w_theta |di| + w_tau |dj|)] - P_t(x').

The penalty is separable (L1), so the Q x Q minimum is computed exactly as a 1-D minimum over range offsets
followed by a 1-D minimum over angle offsets: 2Q shifted candidates per cell instead of Q^2, vectorized in
numpy on preallocated strided views. Each update is O(n_angle * n_range * Q), independent of T; the arg-mins
(two bytes per cell and slot, see :class:`_MinPlus`) are kept in a ring of ``history`` slots and
:meth:`PhysicsTracker.path` backtracks through them. When the ring is full its oldest three quarters are
committed from the then-best path (the standard truncated traceback; survivor paths merge within a few frames,
far inside the 1024 slots that stay live), so memory stays bounded on endless live streams. E is shifted by
its minimum every update (arg-mins unchanged) so it never grows.

Start
-----
``reset(initial)`` with a level estimate pins the path's predecessor of slot 0 to that cell (its ``bin``, or
the cell nearest its level): the static level before pouring is the reliable start. ``reset(None)`` (the
default) takes the first ``init_frames`` spectra as the static pre-pour period: the estimate during it is the
strongest interior range peak of their running mean (inside the opening window; :func:`strongest_interior_peak`
skips maxima on the grid's edge cells, which belong to echoes outside the window such as the TX->RX leakage).
The level is constant during that period, so when it ends every allowed cell x may start the path, at the cost
of the path that stayed on x through it, E(x) = -2 sum_t P_t(x) (each static frame weighs as an interior slot:
two transitions charge it), and the DP goes on from there; the path's start (what :meth:`PhysicsTracker.path`
reports for the init frames) is its best path's predecessor of the first slot, revised as evidence comes in.
Pinning the start to the strongest cell instead would be wrong whenever a static echo outshines the surface
during those frames only: the rim of a tall container before the adaptive clutter filter has learnt it
(12 cm container, 0.3 m mount: the rim, 2x the empty bottom at first, fades within ~30 frames; pinned there,
the path then needed 2.6 s to cross the 12 cm to the bottom under the rate bound: 95 frames off by > 2 cm,
p95 12.3 cm; now 24 frames, p95 1.6 cm, as the kalman tracker; ``sweep-containers`` seed 5000).
``init_frames=0`` starts the DP free (every cell equally likely).

Beyond the paper (each an option; ``physics-paper`` in the registry turns them all off)
-------------------------------------------------------------------------------------
- ``max_flow_ml_per_s`` (default 150): the level cannot rise faster than the largest inflow over the opening's
  area, v = q / (pi R^2) (3 cm/s for 150 ml/s into a 4 cm radius), plus ``rate_margin_cm_per_s`` (default
  2 cm/s) for slosh and ripple. Enforced exactly below the grid step by :class:`RateAllowance` (range moves
  are allowed on a schedule that totals v * tau over any time tau). The path may lag a fast slosh by a few
  cells; the refinement climbs to the lobe's peak from there, so the reported level follows.
- ``monotone`` (class default off; the registered ``physics`` tracker uses ``"auto"``): while filling, the
  level does not fall, so a transition may move the range (away from the radar) by at most ``slosh_cells``
  cells (default 0: only sub-cell slosh, which the sub-bin refinement follows). A per-transition tolerance,
  not cumulative. Only valid for filling captures. ``"auto"`` engages it once the estimate has risen
  :data:`AUTO_RISE_M` (1 cm) above the start, so a path that started on a wrong, higher echo (a rim that
  outshines the empty bottom) can still fall to the surface before the pour. Measured: quick suite pour max
  2.15 -> 1.71 cm; independent +6 dB interferer pour median 1.70 -> 1.02 cm; an 8 cm container 0.68 ->
  0.77 cm median (always-on: 4.89 cm, stuck on the rim).
- ``opening_window`` (default on): the surface echo comes from inside the container's opening: cells whose
  direction at their range falls outside it (:func:`radareye.track.base.opening_mask`) are unreachable.
- ``inside_container`` (default on): the surface lies between the bottom and the rim, so ranges beyond the
  bottom (the table around the container) or above the rim are unreachable
  (:func:`radareye.track.base.container_range_mask`, 1 cm margin).
- ``refine`` (default ``"parabolic"``): sub-cell range at the tracked cell (:mod:`radareye.track.refine`).
- ``edge_tails`` (default on): cells on a monotone slope of the range envelope running into the nearest range
  cell the tracker may use (the grid's first, or rim - 1 cm with ``inside_container``) or into the grid's last
  cell (:func:`edge_tails`) are the main-lobe tail of an echo outside the window (the TX->RX leakage, the
  gripper or source container above the rim; the table or the bottom seen through oil beyond the farthest):
  they get P = 0 in the cost and the normalization, so the path cannot be pulled onto the window's edge.
  Near the rim the slope is found from the allowed window's first cell (8 cm container, ``sweep-containers``
  seed 5000: the gripper's tail just inside rim - 1 cm held the path early in the pour; pouring frames off by
  > 2 cm 73 -> 43). Far from the radar it is found from the grid's last cell, not from the bottom + 1 cm
  limit: an empty container's surface is its bottom, whose echo may peak just beyond that limit (a PP
  bottom: 1.2 cm beyond), and the slope into it is the surface's own lobe.
- ``level_filter`` (default off): the path chooses *which* echo is the surface; its refined range is then
  smoothed by a gated constant-velocity Kalman filter (:class:`radareye.track.kalman.RangeFilter`: 2 mm
  measurement noise, 0.5 m/s^2 process, 3-sigma gate, re-initialized after 10 gated frames), which rejects
  the single-frame pulls of the stream and ripple that the spectrum's peak suffers. Off by default: while an
  interferer overlaps the surface the gate holds a prediction that can drift by centimetres until it
  re-initializes (synthetic 30 cm/s crossing: 3.2 cm after the crossing, against 0.01 cm without the filter).

What each adds (``python -m benchmarks.track_synthetic``, seed 0; |error| max over 140 frames): in a 0.3 s
burst of a 3x stronger echo 11 cm above the surface the rate bound is what keeps lock (0.20 cm with it,
11.0 cm without, as for peak); in a 30 cm/s crossing of a 2.5x echo it halves the frames off by > 1 cm
(17 vs 21; peak 33) and the remaining ones are frames where the two echoes are within a range bin or two,
which no spectral tracker separates; the refinement takes the clean static median from 0.07 cm (grid) to
0.003 cm (parabolic) or 0.001 cm (``ml``); monotone filling helps slow crossings (38 vs 59 frames > 1 cm);
the opening window changes nothing on the default grid, whose angles already span only the opening.

Candidates
----------
:meth:`PhysicsTracker.update_candidates` takes the per-frame (range, angle, amplitude) candidates of a surface
measurement stage (issue #10) instead of a spectrum: they are rasterized onto the grid
(:func:`candidates_to_power`) so the same DP applies, and the level comes from the candidate nearest the
tracked cell when it lies within ``gate_m`` (6 mm) of it; otherwise the reported range moves with the path's
cell from the last reported one, so that an echo elsewhere in the ridge cannot make the level jump further
than the rate-bounded path (simulated pours: max error 3.8 -> 1.0 cm).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.lib.stride_tricks import as_strided

from radareye.constants import C_M_PER_S
from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import Tracker, container_range_mask, opening_mask
from radareye.track.kalman import RangeFilter
from radareye.track.refine import RangeRefiner

#: dtype of the DP arrays: float32 halves the memory traffic; E is shifted to min 0 every update, so its
#: values stay O(10) and float32's 1e-7 relative precision resolves cost differences far below any weight.
DP_DTYPE = np.float32
_INIT = -2  # marker: an update consumed by the static initialization
_SKIP = -1  # marker: an update that gave no estimate (unusable spectrum)


def penalty_weights(
    grid: AoaTofGrid,
    w: float,
    w_theta: float,
    w_tau: float,
    unit: str,
    range_resolution_m: float,
    angle_resolution_rad: float,
) -> tuple[float, float]:
    """Cost per grid cell of angle and of range movement: (w * w_theta * sa, w * w_tau * sr).

    ``unit="cell"``: sa = sr = 1, the paper's index distances on whatever grid is used. ``unit="resolution"``
    (default): distances in resolution cells, sr = range_step / range_resolution_m (c / 2B) and
    sa = angle_step / angle_resolution_rad (2 / n_rx rad at lambda/2 spacing), so the weights mean the same on
    a finely oversampled grid (the default grid samples range every 1/18 bin) as on the paper's coarse one:
    moving by one range resolution cell costs w * w_tau whatever the grid.
    """
    if unit == "cell":
        return w * w_theta, w * w_tau
    if unit != "resolution":
        raise ValueError(f"penalty_unit must be 'cell' or 'resolution', got {unit!r}")
    n_a, n_r = grid.shape
    sr = abs(grid.range_step_m) / range_resolution_m if n_r > 1 else 1.0
    sa = abs(float(grid.angles_rad[1] - grid.angles_rad[0])) / angle_resolution_rad if n_a > 1 else 1.0
    return w * w_theta * sa, w * w_tau * sr


class RateAllowance:
    """Range cells a path may move at each slot under a level-rate bound v, exactly and without extra state.

    The displacement allowed over any stretch of time tau is v * tau. On a grid whose range step exceeds
    v * dt (the default grid: 2.3 mm against 1 mm per 20 ms frame at 5 cm/s) a per-transition bound of
    ceil(v dt / step) cells would let the path run at a cell per frame, several times faster than v. Instead
    the allowance accumulates with time, A_s = sum of v dt / step over the slots so far, and slot s may move
    by n_s = floor(A_s) - floor(A_{s-1}) cells (0 on most slots). Over any run of slots the moves total at most
    v * tau / step + 1 cells: the rate bound with one cell of slack, the same for every path, so the problem
    stays a Markov (time-varying) shortest path and the DP stays exact.
    """

    def __init__(self, max_rate_m_per_s: float | None, range_step_m: float) -> None:
        self.rate = max_rate_m_per_s
        self.step = float(range_step_m)
        self.reset()

    def reset(self) -> None:
        self._acc = 0.0

    def cells(self, dt_s: float) -> int | None:
        """Cells allowed between the previous slot and this one (None: no bound)."""
        if self.rate is None or not self.step > 0:
            return None
        before = math.floor(self._acc + 1e-9)
        self._acc += self.rate * max(float(dt_s), 0.0) / self.step
        return math.floor(self._acc + 1e-9) - before


#: ``monotone="auto"``: level rise [m] above the start cell after which filling is taken to have begun.
AUTO_RISE_M = 0.01


def auto_rise_cells(grid: AoaTofGrid) -> int:
    """Range cells of :data:`AUTO_RISE_M` on ``grid`` (at least one)."""
    step = abs(grid.range_step_m) if grid.ranges_m.shape[0] > 1 else math.inf
    return max(1, math.ceil(AUTO_RISE_M / step)) if math.isfinite(step) else 1


def neighbourhood(q: int, max_cells: int | None, monotone: bool, slosh_cells: int) -> tuple[int, int, int]:
    """Allowed offsets of one transition: (lo, hi, ha) with range offsets dj = j' - j in [lo, hi] and angle
    offsets |di| <= ha.

    Args:
        q: the paper's neighbourhood size Q (odd, >= 1).
        max_cells: range cells the rate bound allows at this slot (:class:`RateAllowance`), None = no bound.
        monotone: forbid the range to grow (level to fall) by more than ``slosh_cells`` cells.
        slosh_cells: tolerance of the monotone constraint [cells].
    """
    h = (q - 1) // 2
    lo, hi = -h, h
    if max_cells is not None:
        lo, hi = max(lo, -max_cells), min(hi, max_cells)
    if monotone:
        hi = min(hi, max(0, int(slosh_cells)))
    return lo, hi, h


class _MinPlus:
    """min over the allowed window of A(x) + penalty(x -> x'), with the arg-min encoded, on fixed buffers.

    ``step(A, lo, hi, ha)`` returns ``(M, code1, code2)``: M [n_a, n_r] (:data:`DP_DTYPE`) with
    M(i', j') = min_{|di| <= ha, lo <= dj <= hi} A(i' - di, j' - dj) + a |di| + b |dj| (out-of-grid sources
    excluded), exact because the L1 penalty separates into a range pass (M1, over dj) and an angle pass (over
    di). The arg-mins are kept as bit masks (uint8 [n_a, n_r]) of the window positions that reach the minimum:
    bit k of ``code1[i, j']`` is set when dj = hi - k attains M1(i, j'), bit k of ``code2[i', j']`` when
    di = ha - k attains M(i', j'); :meth:`PhysicsTracker._backtrack` decodes them (lowest set bit: the first
    minimum, as ``argmin``). Computing the masks costs three vectorized calls where ``argmin`` over the short
    window axis would cost several times more.
    """

    def __init__(self, n_a: int, n_r: int, a: float, b: float) -> None:
        self.n_a, self.n_r, self.a, self.b = n_a, n_r, float(a), float(b)
        self._views: dict[tuple[int, int, int], tuple] = {}
        self._ones = np.ones(n_a * n_r, dtype=np.uint8)

    def _buffers(self, lo: int, hi: int, ha: int) -> tuple:
        key = (lo, hi, ha)
        if key not in self._views:
            n_a, n_r = self.n_a, self.n_r
            w1, w2 = hi - lo + 1, 2 * ha + 1
            if max(w1, w2) > 8:
                raise ValueError(f"neighbourhood wider than 8 cells ({w1} x {w2}): use q <= 7")
            p1 = np.full((n_a, n_r + w1 - 1), np.inf, dtype=DP_DTYPE)
            s0, s1 = p1.strides
            v1 = as_strided(p1, shape=(w1, n_a, n_r), strides=(s1, s0, s1))  # v1[k, i, j'] = p1[i, j' + k]
            pen1 = (self.b * np.abs(hi - np.arange(w1, dtype=DP_DTYPE)))[:, None, None].astype(
                DP_DTYPE
            )  # k <-> dj = hi - k
            p2 = np.full((n_a + 2 * ha, n_r), np.inf, dtype=DP_DTYPE)
            t0, t1 = p2.strides
            v2 = as_strided(p2, shape=(w2, n_a, n_r), strides=(t0, t0, t1))  # v2[k, i', j'] = p2[i' + k, j']
            pen2 = (self.a * np.abs(ha - np.arange(w2, dtype=DP_DTYPE)))[:, None, None].astype(
                DP_DTYPE
            )  # k <-> di = ha - k
            bufs = (
                p1,
                v1,
                pen1,
                np.empty((w1, n_a, n_r), dtype=DP_DTYPE),
                np.empty((w1, n_a, n_r), dtype=bool),
                (1 << np.arange(w1)).astype(np.uint8),
                p2,
                v2,
                pen2,
                np.empty((w2, n_a, n_r), dtype=DP_DTYPE),
                np.empty((w2, n_a, n_r), dtype=bool),
                (1 << np.arange(w2)).astype(np.uint8),
            )
            self._views[key] = bufs
        return self._views[key]

    def step(self, a_cost: np.ndarray, lo: int, hi: int, ha: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p1, v1, pen1, c1, q1, bit1, p2, v2, pen2, c2, q2, bit2 = self._buffers(lo, hi, ha)
        n_a, n_r = self.n_a, self.n_r
        if lo == hi == 0:  # no range move allowed at this slot (most slots under the rate bound)
            m1 = a_cost
            code1 = self._ones
        else:
            p1[:, hi : hi + n_r] = a_cost  # padded index of source j = j' - dj is j' + (hi - dj)
            np.add(v1, pen1, out=c1)
            m1 = np.minimum.reduce(c1, axis=0)
            np.equal(c1, m1, out=q1)
            code1 = bit1 @ q1.view(np.uint8).reshape(bit1.shape[0], -1)
        p2[ha : ha + n_a] = m1  # padded index of source i = i' - di is i' + (ha - di)
        np.add(v2, pen2, out=c2)
        m2 = np.minimum.reduce(c2, axis=0)
        np.equal(c2, m2, out=q2)
        code2 = bit2 @ q2.view(np.uint8).reshape(bit2.shape[0], -1)
        return m2, code1.reshape(n_a, n_r), code2.reshape(n_a, n_r)


def candidates_to_power(
    grid: AoaTofGrid,
    ranges_m: np.ndarray,
    angles_rad: np.ndarray,
    amplitudes: np.ndarray,
    spread_m: float,
) -> np.ndarray:
    """Rasterize point candidates onto ``grid``: each candidate puts a triangular ridge of half-width
    ``spread_m`` along range, peaked at its range with its amplitude, into the angle cell nearest its angle
    (the maximum where ridges overlap).

    Args:
        ranges_m, angles_rad, amplitudes: float [C] each (one-way range [m], angle from boresight [rad],
            linear amplitude >= 0).
        spread_m: half-width of the ridge [m] (e.g. the range resolution).
    Returns:
        float64 [n_angle, n_range].
    """
    out = np.zeros(grid.shape)
    r = np.atleast_1d(np.asarray(ranges_m, dtype=np.float64))
    a = np.atleast_1d(np.asarray(angles_rad, dtype=np.float64))
    amp = np.atleast_1d(np.asarray(amplitudes, dtype=np.float64))
    if not r.shape == a.shape == amp.shape or r.ndim != 1:
        raise ValueError(
            f"candidates_to_power: ranges, angles and amplitudes must be [C] each, got {r.shape}, {a.shape}, "
            f"{amp.shape}"
        )
    ok = np.isfinite(r) & np.isfinite(a) & np.isfinite(amp)  # a candidate with a NaN / inf field is skipped
    if not ok.all():
        r, a, amp = r[ok], a[ok], amp[ok]
    if r.shape[0] == 0:
        return out
    ranges = np.asarray(grid.ranges_m, dtype=np.float64)
    angles = np.asarray(grid.angles_rad, dtype=np.float64)
    rows = np.abs(angles[None, :] - a[:, None]).argmin(axis=1)  # the nearest angle cell of each candidate
    ridges = amp[:, None] * np.maximum(1.0 - np.abs(ranges[None, :] - r[:, None]) / spread_m, 0.0)
    np.maximum.at(out, rows, ridges)  # the maximum where ridges meet (repeated rows accumulate)
    return out


def edge_tails(power: np.ndarray) -> tuple[int, int]:
    """Range cells at either end of the grid that lie on a monotone slope running into the edge.

    On the range envelope e[j] = max over angle of P[:, j]: if e[0] > e[1] > ... > e[k] (e[k+1] >= e[k]),
    cells 0..k-1 are the main-lobe tail of an echo nearer than the window (the TX->RX leakage); if e rises
    into the last cell over m steps, the last m cells are the tail of an echo beyond it (the table, the bottom
    seen through oil). Such cells cannot hold the surface, which lies inside the window and makes its own
    local maximum.

    Returns:
        (k, m): the number of tail cells at the near and at the far end.
    """
    return _envelope_tails(np.asarray(power).max(axis=0))


def _envelope_tails(env: np.ndarray) -> tuple[int, int]:
    """:func:`edge_tails` of the range envelope ``env`` (float [n_range])."""
    n = env.shape[0]
    if n < 3:
        return 0, 0
    not_down = env[1:] >= env[:-1]
    not_up = (env[:-1] >= env[1:])[::-1]
    k = int(not_down.argmax()) if not_down.any() else n - 1
    m = int(not_up.argmax()) if not_up.any() else n - 1
    return k, m


def strongest_interior_peak(power: np.ndarray, mask: np.ndarray) -> int:
    """Flat index of the strongest cell of ``power`` [n_a, n_r] that is a local maximum along range strictly
    inside the grid (P[j-1] < P[j] >= P[j+1], 0 < j < n_r - 1) and allowed by ``mask``; the plain masked argmax
    when there is none.

    A maximum on the grid's first or last range cell is the main-lobe tail of an echo outside the window (the
    TX->RX leakage just before the nearest range, the table beyond the bottom), never the surface, which lies
    inside the window; this is how the static start avoids them.
    """
    p = np.where(mask, power, -np.inf)
    if p.shape[1] >= 3:
        peak = np.zeros(p.shape, dtype=bool)
        peak[:, 1:-1] = (p[:, 1:-1] > p[:, :-2]) & (p[:, 1:-1] >= p[:, 2:])
        if peak.any():
            return int(np.argmax(np.where(peak, p, -np.inf)))
    return int(np.argmax(p))


class PhysicsTracker(Tracker):
    """The paper's min-cost path tracker, incremental, with optional physics priors (module docstring).

    Args:
        grid, geometry: see :class:`radareye.track.base.Tracker`.
        q: neighbourhood size Q (odd).
        w, w_theta, w_tau: penalty weights (cost per cell of angle / range movement is w * w_theta / w * w_tau).
        normalize: ``"max"`` or ``"none"``.
        init_frames: static frames used to find the start when ``reset(None)``; 0 = free start.
        max_flow_ml_per_s: largest inflow [ml/s] for the rate bound; None = no bound.
        rate_margin_cm_per_s: extra rate allowed for slosh and ripple [cm/s].
        monotone: filling is monotone (see the module docstring); ``slosh_cells`` its tolerance.
        opening_window: restrict the path to cells inside the container's opening.
        opening_margin_m: ... widened by this much [m] (:func:`radareye.track.base.opening_mask`).
        inside_container: restrict the path to ranges between the bottom and the rim
            (:func:`radareye.track.base.container_range_mask`).
        refine: sub-cell refinement at the tracked cell (:class:`radareye.track.refine.RangeRefiner`).
        edge_tails: give no reward to cells on a monotone slope into the nearest allowed range cell or into the
            grid's last range cell (:func:`edge_tails`).
        level_filter: smooth the refined range of the path's cell with a gated constant-velocity Kalman
            filter (:class:`radareye.track.kalman.RangeFilter`).
        history: back-pointer slots kept for :meth:`path` (ring buffer).
        frame_period_s: time between updates used for the rate bound when spectra carry no usable time.
        penalty_unit, range_resolution_m, angle_resolution_rad: what one unit of |di|, |dj| is
            (:func:`penalty_weights`); :meth:`set_waveform` replaces the range resolution by the waveform's.
    """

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
        opening_margin_m: float = 0.0,
        inside_container: bool = True,
        refine: str | None = "parabolic",
        level_filter: bool = False,
        edge_tails: bool = True,
        history: int = 4096,
        frame_period_s: float = 0.02,
        penalty_unit: str = "resolution",
        range_resolution_m: float = 0.0416,
        angle_resolution_rad: float = 0.5,
    ) -> None:
        super().__init__(grid, geometry)
        if q < 1 or q % 2 == 0:
            raise ValueError(f"q (the neighbourhood size Q) must be odd and >= 1, got {q}")
        if normalize not in ("max", "none"):
            raise ValueError(f"normalize must be 'max' or 'none', got {normalize!r}")
        if history < 8:
            raise ValueError(f"history must be >= 8 slots, got {history}")
        self.q, self.w, self.w_theta, self.w_tau = int(q), float(w), float(w_theta), float(w_tau)
        self.normalize = normalize
        self.init_frames = int(init_frames)
        self.max_flow_ml_per_s = max_flow_ml_per_s
        self.rate_margin_cm_per_s = float(rate_margin_cm_per_s)
        if monotone not in (True, False, "auto"):
            raise ValueError(f"monotone must be true, false or 'auto', got {monotone!r}")
        self.monotone = monotone if monotone == "auto" else bool(monotone)
        self._rise_cells = auto_rise_cells(grid)
        self.slosh_cells = int(slosh_cells)
        self.opening_window = bool(opening_window)
        self.inside_container = bool(inside_container)
        self.edge_tails = bool(edge_tails)
        self.refine = refine
        self.refiner = RangeRefiner(refine, grid, geometry)
        self.level_filter = RangeFilter() if level_filter else None
        self.history = int(history)
        self.frame_period_s = float(frame_period_s)
        n_a, n_r = grid.shape
        self._n_a, self._n_r = n_a, n_r
        self._step_m = grid.range_step_m if n_r > 1 else 0.0
        if max_flow_ml_per_s is None:
            self.max_rate_m_per_s: float | None = None
        else:
            area_m2 = math.pi * geometry.container_radius_m**2
            self.max_rate_m_per_s = float(max_flow_ml_per_s) * 1e-6 / area_m2 + self.rate_margin_cm_per_s / 100.0
        self.opening_margin_m = float(opening_margin_m)
        self.mask = (
            opening_mask(grid, geometry, self.opening_margin_m) if opening_window else np.ones(grid.shape, dtype=bool)
        )
        if inside_container:
            self.mask &= container_range_mask(grid, geometry)
        allowed_j = np.flatnonzero(self.mask.any(axis=0))
        self._near_j = int(allowed_j[0]) if allowed_j.size else 0
        self._mask_cost = np.where(self.mask, 0.0, np.inf).astype(DP_DTYPE)
        self._mask01 = self.mask.astype(np.float32)
        self.penalty_unit = penalty_unit
        self.range_resolution_m = float(range_resolution_m)
        self.angle_resolution_rad = float(angle_resolution_rad)
        self._set_weights()
        self.reset(None)

    def _set_weights(self) -> None:
        self.cell_weights = penalty_weights(
            self.grid,
            self.w,
            self.w_theta,
            self.w_tau,
            self.penalty_unit,
            self.range_resolution_m,
            self.angle_resolution_rad,
        )
        self._minplus = _MinPlus(self._n_a, self._n_r, *self.cell_weights)

    def set_waveform(self, freqs_hz: np.ndarray, spacing_m: float) -> None:
        """Also takes the range resolution c / 2B of the waveform for ``penalty_unit="resolution"``."""
        super().set_waveform(freqs_hz, spacing_m)
        f = np.asarray(freqs_hz, dtype=np.float64)
        if f.shape[0] > 1:
            bw = abs(f[-1] - f[0]) * f.shape[0] / (f.shape[0] - 1)
            self.range_resolution_m = C_M_PER_S / (2.0 * bw)
            self._set_weights()

    # ---- state ----------------------------------------------------------------------------------------
    def reset(self, initial: LevelEstimate | None = None) -> None:
        self._code1 = np.zeros((self.history, self._n_a, self._n_r), dtype=np.uint8)
        self._code2 = np.zeros((self.history, self._n_a, self._n_r), dtype=np.uint8)
        self._win: list[tuple[int, int, int]] = [(0, 0, 0)] * self.history  # (lo, hi, ha) of each stored slot
        self._updates: list[int] = []  # per update: DP slot, _INIT or _SKIP
        self._committed: list[int] = []  # flat cells of slots 0.._base-1
        self._base = 0  # first slot not committed
        self._slot = -1  # last DP slot
        self._last_t = math.nan
        self._allowance = RateAllowance(self.max_rate_m_per_s, self._step_m)
        self._init_sum: np.ndarray | None = None
        self._init_count = 0
        self._init_cell: int | None = None
        self._soft_start = False  # the start is the static period's best cell, decided by the path
        self._filling = False  # monotone='auto': filling detected (the level rose AUTO_RISE_M above the start)
        self._prev = np.zeros((self._n_a, self._n_r), dtype=DP_DTYPE)
        self._cand_last = (math.nan, math.nan)  # update_candidates: (last reported range, its cell's range) [m]
        self.refiner.reset()
        if self.level_filter is not None:
            self.level_filter.reset()
        start = self._initial_cell(initial)
        if start is not None:
            self._seed(self._nearest_allowed(start))
        elif self.init_frames > 0:
            self._e = None  # DP starts after the static initialization
            self._init_sum = np.zeros((self._n_a, self._n_r), dtype=DP_DTYPE)
        else:
            self._e = self._mask_cost.copy()  # free start

    def _nearest_allowed(self, cell: tuple[int, int]) -> int:
        i, j = cell
        if self.mask[i, j]:
            return i * self._n_r + j
        ii, jj = np.nonzero(self.mask)
        k = int(np.argmin((ii - i) ** 2 + (jj - j) ** 2))
        return int(ii[k]) * self._n_r + int(jj[k])

    def _seed(self, flat: int) -> None:
        """Pin the predecessor of the next slot to cell ``flat`` (E = 0 there, inf elsewhere; P_prev = 0)."""
        self._e = np.full((self._n_a, self._n_r), np.inf, dtype=DP_DTYPE)
        self._e.flat[flat] = 0.0
        self._prev = np.zeros((self._n_a, self._n_r), dtype=DP_DTYPE)
        self._init_cell = flat

    def _seed_static(self, cell: int) -> None:
        """End of the static period: every allowed cell x may be the start, at the cost of a path that stayed
        on x through the init frames, E(x) = -2 sum_t P_t(x) (each frame counted as an interior slot of the
        path: two transitions); P_prev = 0. ``cell`` (the strongest interior peak of that sum) is the estimate
        reported meanwhile; the path's start is the best path's predecessor of its first slot."""
        self._e = np.where(self.mask, -2.0 * self._init_sum, np.inf).astype(DP_DTYPE)
        self._e -= self._e.flat[int(np.argmin(self._e))]
        self._prev = np.zeros((self._n_a, self._n_r), dtype=DP_DTYPE)
        self._init_cell = cell
        self._soft_start = True

    # ---- updates --------------------------------------------------------------------------------------
    def _normalized(self, power: np.ndarray) -> np.ndarray | None:
        # P = |a^H r| >= 0, so the maximum over the usable cells is the maximum of P * mask01; NaN and inf
        # anywhere propagate into it (inf * 0 = NaN), so the same reduction checks that the spectrum is usable.
        weights = self._mask01
        if self.edge_tails:
            j0 = self._near_j  # the nearest allowed range cell: the window's near edge (the rim's, or the grid's)
            env = power.max(axis=0)  # the range envelope, once for both ends
            near = j0 + _envelope_tails(env[j0:])[0]
            far = _envelope_tails(env)[1]
            # (only while an allowed cell remains between the tails: else the frame would give no estimate)
            if (near > j0 or far) and self.mask[:, near : self._n_r - far].any():
                weights = weights.copy()
                weights[:, :near] = 0.0
                if far:
                    weights[:, self._n_r - far :] = 0.0
        p = np.multiply(power, weights, dtype=DP_DTYPE)
        peak = float(p.max())
        if not (math.isfinite(peak) and peak > 0.0):
            return None
        if self.normalize == "max":
            p *= DP_DTYPE(1.0 / peak)
        elif weights is self._mask01:
            return np.asarray(power, dtype=DP_DTYPE)
        return p

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        """One spectrum -> the end of the current best path, refined; NaN for an unusable spectrum."""
        power = self._check(spectrum)
        p = self._normalized(power)
        if p is None:
            self._updates.append(_SKIP)
            return LevelEstimate.none()
        cell, conf = self._advance(p, spectrum.time_s)
        i, j = divmod(cell, self._n_r)
        return self._estimate(i, j, self._filtered(self.refiner.refine(spectrum, i, j), spectrum.time_s), conf)

    def _filtered(self, range_m: float, time_s: float) -> float:
        if self.level_filter is None:
            return range_m
        return self.level_filter.update(range_m, float(time_s), self.frame_period_s)[0]

    def update_candidates(
        self,
        ranges_m: np.ndarray,
        angles_rad: np.ndarray,
        amplitudes: np.ndarray,
        time_s: float,
        spread_m: float = 0.0416,
        gate_m: float | None = 0.006,
    ) -> LevelEstimate:
        """One frame of surface-measurement candidates -> level estimate (see the module docstring).

        Args:
            ranges_m, angles_rad, amplitudes: float [C] (one-way range [m], angle [rad], linear amplitude).
            time_s: frame time [s].
            spread_m: half-width of each candidate's ridge on the grid [m] (default: one 4.16 cm range bin).
            gate_m: the candidate nearest the tracked cell gives the range only within this distance of the
                cell [m]; farther (the surface's echo missing this frame, another echo nearby) the range
                follows the path: the last reported range moved by the path's cell step since then, so that
                the level cannot jump by more than the path (whose moves the rate bound limits). None:
                within ``spread_m`` (the earlier behaviour).
        Returns:
            the estimate (NaN with no candidates).
        """
        ranges_m = np.atleast_1d(np.asarray(ranges_m, dtype=np.float64))
        p = self._normalized(candidates_to_power(self.grid, ranges_m, angles_rad, amplitudes, spread_m))
        if p is None:
            self._updates.append(_SKIP)
            return LevelEstimate.none()
        cell, conf = self._advance(p, time_s)
        i, j = divmod(cell, self._n_r)
        r_cell = float(self.grid.ranges_m[j])
        k = int(np.argmin(np.abs(ranges_m - r_cell)))
        gate = spread_m if gate_m is None else float(gate_m)
        init = self._updates[-1] == _INIT  # the static start: the cell is not a path yet, nothing to follow
        if abs(ranges_m[k] - r_cell) <= gate:
            r = float(ranges_m[k])
        elif not init and math.isfinite(self._cand_last[0]):
            r = self._cand_last[0] + (r_cell - self._cand_last[1])
        else:
            r = r_cell
        self._cand_last = (r, r_cell)
        return self._estimate(i, j, self._filtered(r, time_s), conf)

    def _advance(self, p: np.ndarray, time_s: float) -> tuple[int, float]:
        """Consume a normalized spectrum; returns (flat cell of the estimate, confidence)."""
        if self._e is None:  # static initialization
            self._init_sum += p
            self._init_count += 1
            self._updates.append(_INIT)
            cell = strongest_interior_peak(self._init_sum, self.mask)
            if self._init_count >= self.init_frames:
                self._seed_static(cell)
                self._last_t = float(time_s)
            return cell, float(p.flat[cell])
        dt = float(time_s) - self._last_t if math.isfinite(self._last_t) else self.frame_period_s
        if not (math.isfinite(dt) and dt > 0):
            dt = self.frame_period_s
        lo, hi, ha = neighbourhood(self.q, self._allowance.cells(dt), self.monotone_now, self.slosh_cells)
        m, code1, code2 = self._minplus.step(self._e - self._prev, lo, hi, ha)
        e = np.subtract(m, p, out=m)
        e += self._mask_cost
        best = int(np.argmin(e))
        if not math.isfinite(e.flat[best]):  # every cell unreachable: restart free from here
            e = self._mask_cost - p
            best = int(np.argmin(e))
        e -= e.flat[best]
        if self._slot + 1 - self._base >= self.history:  # the ring is full: commit its oldest 3/4
            self._commit(self.history - self.history // 4)
        self._slot += 1
        slot = self._slot
        k = slot % self.history
        if lo != hi:  # a slot without range moves needs no range arg-min (the backtrack knows dj = 0)
            self._code1[k] = code1
        self._code2[k] = code2
        self._win[k] = (lo, hi, ha)
        self._e, self._prev = e, p
        self._last_t = float(time_s)
        self._updates.append(slot)
        if self.monotone == "auto" and not self._filling and self._init_cell is not None:
            self._filling = best % self._n_r <= self._init_cell % self._n_r - self._rise_cells
        return best, float(p.flat[best])

    @property
    def monotone_now(self) -> bool:
        """Whether the monotone constraint applies to the next transition (``monotone='auto'``: once the
        estimate has risen :data:`AUTO_RISE_M` above the start, i.e. the pour has begun)."""
        return self.monotone is True or (self.monotone == "auto" and self._filling)

    # ---- path -----------------------------------------------------------------------------------------
    def _backtrack(self, start: bool = False) -> list[int]:
        """Flat cells of slots _base.._slot of the current best path; with ``start`` (only while _base is 0)
        preceded by the cell of its phantom predecessor of slot 0 (the start)."""
        if self._slot < self._base:
            return []
        n_a, n_r, h = self._n_a, self._n_r, self.history
        i, j = divmod(int(np.argmin(self._e)), n_r)
        out = [i * n_r + j]
        code1 = self._code1.reshape(h, -1)
        code2 = self._code2.reshape(h, -1)
        win = self._win
        last = self._base - 1 if start and self._base == 0 else self._base
        for s in range(self._slot, last, -1):  # this loop runs over the whole ring: kept lean
            k = s % h
            lo, hi, ha = win[k]
            c = int(code2[k, i * n_r + j])
            i = min(max(i - ha + ((c & -c).bit_length() - 1 if c else 0), 0), n_a - 1)
            if lo != hi:
                c = int(code1[k, i * n_r + j])
                j = min(max(j - hi + ((c & -c).bit_length() - 1 if c else 0), 0), n_r - 1)
            out.append(i * n_r + j)
        out.reverse()
        return out

    def _commit(self, n: int) -> None:
        if self._base == 0 and self._soft_start:  # the start leaves the ring with slot 0: fix it now
            cells = self._backtrack(start=True)
            self._init_cell, cells = cells[0], cells[1:]
            self._soft_start = False
        else:
            cells = self._backtrack()
        self._committed.extend(cells[:n])
        self._base += n

    def path(self) -> np.ndarray:
        """int64 [T, 2] (angle index, range index) of the current best path at every update so far:
        the static start cell for initialization frames, (-1, -1) for updates without an estimate."""
        init = self._init_cell
        if self._soft_start and self._base == 0 and self._slot >= 0:
            cells = self._backtrack(start=True)
            init, slots = cells[0], cells[1:]
        else:
            slots = self._committed + self._backtrack()
        out = np.full((len(self._updates), 2), -1, dtype=np.int64)
        for k, s in enumerate(self._updates):
            if s >= 0:
                cell = slots[s]
            elif s == _INIT and init is not None:
                cell = init
            else:
                continue
            out[k] = divmod(cell, self._n_r)
        return out
