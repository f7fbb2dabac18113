"""``kalman``: a constant-velocity Kalman filter on the per-frame peak, with gating.

What most users would try first. Written directly in numpy (a 2-state filter is a few lines; filterpy is not
installed and would add nothing here).

- State x = [range_m, range_rate_m_per_s]; constant-velocity model with white-acceleration process noise of
  spectral density ``accel_std_m_per_s2**2`` (discrete Q for step dt: [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] q).
- Measurement z = the range of the spectrum's maximum (parabolically refined), noise std
  ``meas_std_m`` (default 2 mm, a fraction of the 2.3 mm grid step plus the surface's ripple).
- Gating: a measurement whose normalized innovation squared exceeds ``gate_chi2`` (default 9, i.e. 3 sigma)
  is rejected and the filter only predicts; after ``max_misses`` consecutive rejections (default 10) it
  re-initializes on the measurement (otherwise a real jump could never be followed).
- Confidence: the fraction of the last 10 frames whose measurement passed the gate.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import Tracker, range_m_from_level, spectrum_usable
from radareye.track.refine import RangeRefiner


class RangeFilter:
    """The same constant-velocity Kalman filter with gating, on a scalar range, in plain Python floats (a few
    microseconds per update): used by :class:`radareye.track.physics.PhysicsTracker` (``level_filter``) to
    smooth the refined range of the cell its path selects.

    Args: as :class:`KalmanTracker` (``meas_std_m``, ``accel_std_m_per_s2``, ``gate_chi2``, ``max_misses``), and
        reset_m: None (default): gating as in :class:`KalmanTracker` (a rejected measurement is replaced by the
            prediction, which coasts on the last rate for up to ``max_misses`` frames). A distance [m]: no
            chi-square gate; a measurement farther than this from the prediction re-initializes the filter on
            itself at once (the selected echo jumped, e.g. the path moved to another echo: the filter must
            neither hold nor extrapolate a stale rate), every other one is filtered.
    """

    def __init__(
        self,
        meas_std_m: float = 0.002,
        accel_std_m_per_s2: float = 0.5,
        gate_chi2: float = 9.0,
        max_misses: int = 10,
        reset_m: float | None = None,
    ) -> None:
        self.r_var = float(meas_std_m) ** 2
        self.q_acc = float(accel_std_m_per_s2) ** 2
        self.gate_chi2 = float(gate_chi2)
        self.max_misses = int(max_misses)
        self.reset_m = None if reset_m is None else float(reset_m)
        self.reset()

    def reset(self) -> None:
        self.x = math.nan  # range [m]
        self.v = 0.0  # range rate [m/s]
        self.p00 = self.p01 = self.p11 = 0.0
        self.t = math.nan
        self.misses = 0

    def _init(self, z: float, t: float) -> None:
        self.x, self.v, self.t, self.misses = z, 0.0, t, 0
        self.p00, self.p01, self.p11 = self.r_var, 0.0, 0.05**2

    def update(self, z: float, t: float, default_dt_s: float = 0.02) -> tuple[float, bool]:
        """Measurement ``z`` [m] at time ``t`` [s] -> (filtered range [m], whether z passed the gate)."""
        if not math.isfinite(self.x):
            self._init(z, t)
            return z, True
        dt = t - self.t if math.isfinite(self.t) else default_dt_s
        if not (math.isfinite(dt) and dt > 0):
            dt = default_dt_s
        q = self.q_acc
        x = self.x + dt * self.v
        p00 = self.p00 + 2 * dt * self.p01 + dt * dt * self.p11 + q * dt**4 / 4
        p01 = self.p01 + dt * self.p11 + q * dt**3 / 2
        p11 = self.p11 + q * dt * dt
        s = p00 + self.r_var
        nu = z - x
        if self.reset_m is not None:
            if not abs(nu) <= self.reset_m:
                self._init(z, t)
                return z, False
            passed = True
        else:
            passed = nu * nu / s <= self.gate_chi2
        v = self.v
        if passed:
            k0, k1 = p00 / s, p01 / s
            x, v = x + k0 * nu, v + k1 * nu
            p00, p01, p11 = p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01
            self.misses = 0
        else:
            self.misses += 1
        self.x, self.v, self.p00, self.p01, self.p11, self.t = x, v, p00, p01, p11, t
        if self.misses >= self.max_misses:
            self._init(z, t)
        return self.x, passed


class KalmanTracker(Tracker):
    """Constant-velocity Kalman filter on the argmax range with chi-square gating (module docstring).

    Args:
        grid, geometry: see :class:`radareye.track.base.Tracker`.
        meas_std_m: measurement noise std [m].
        accel_std_m_per_s2: process noise (white acceleration) std [m/s^2].
        gate_chi2: gate on the normalized innovation squared (1 degree of freedom).
        max_misses: consecutive gated-out measurements before re-initializing.
        refine: refinement of the per-frame peak (default ``"parabolic"``).
        frame_period_s: step used when spectra carry no usable time [s].
    """

    def __init__(
        self,
        grid: AoaTofGrid,
        geometry: MountGeometry,
        meas_std_m: float = 0.002,
        accel_std_m_per_s2: float = 0.5,
        gate_chi2: float = 9.0,
        max_misses: int = 10,
        refine: str | None = "parabolic",
        frame_period_s: float = 0.02,
    ) -> None:
        super().__init__(grid, geometry)
        self.r_var = float(meas_std_m) ** 2
        self.q_acc = float(accel_std_m_per_s2) ** 2
        self.gate_chi2 = float(gate_chi2)
        self.max_misses = int(max_misses)
        self.refiner = RangeRefiner(refine, grid, geometry)
        self.frame_period_s = float(frame_period_s)
        self._ranges = np.asarray(grid.ranges_m, dtype=np.float64)
        self.reset(None)

    def reset(self, initial: LevelEstimate | None = None) -> None:
        self._bins = []
        self.refiner.reset()
        self._x: np.ndarray | None = None
        self._p = np.zeros((2, 2))
        self._t = math.nan
        self._misses = 0
        self._passed: deque[bool] = deque(maxlen=10)
        if initial is not None and initial.valid:
            r0 = (
                initial.range_m
                if math.isfinite(initial.range_m)
                else range_m_from_level(initial.level_cm, self.geometry)
            )
            self._x = np.array([r0, 0.0])
            self._p = np.diag([self.r_var, 0.01**2])

    def _init(self, z: float, t: float) -> None:
        self._x = np.array([z, 0.0])
        self._p = np.diag([self.r_var, 0.05**2])
        self._t = t
        self._misses = 0

    def update(self, spectrum: Spectrum) -> LevelEstimate:
        power = self._check(spectrum)
        if not spectrum_usable(power):
            self._bins.append((-1, -1))
            return LevelEstimate.none()
        i, j = divmod(int(np.argmax(power)), power.shape[1])
        z = self.refiner.refine(spectrum, i, j)
        t = float(spectrum.time_s)
        if self._x is None:
            self._init(z, t)
            self._passed.append(True)
        else:
            dt = t - self._t if math.isfinite(self._t) else self.frame_period_s
            if not (math.isfinite(dt) and dt > 0):
                dt = self.frame_period_s
            f = np.array([[1.0, dt], [0.0, 1.0]])
            q = self.q_acc * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
            x = f @ self._x
            p = f @ self._p @ f.T + q
            s = p[0, 0] + self.r_var
            nu = z - x[0]
            if nu * nu / s <= self.gate_chi2:
                k = p[:, 0] / s
                x = x + k * nu
                p = p - np.outer(k, p[0, :])
                self._misses = 0
                self._passed.append(True)
            else:
                self._misses += 1
                self._passed.append(False)
            self._x, self._p, self._t = x, p, t
            if self._misses >= self.max_misses:
                self._init(z, t)
        r = float(self._x[0])
        jj = int(np.argmin(np.abs(self._ranges - r)))
        ii = int(np.argmax(power[:, jj]))
        self._bins.append((ii, jj))
        return self._estimate(ii, jj, r, sum(self._passed) / len(self._passed))
