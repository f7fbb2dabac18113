"""The physics tracker: incremental DP == literal loops == brute-force enumeration; options; bounded memory."""

from __future__ import annotations

import numpy as np
import pytest

from radareye.dsp.types import AoaTofGrid, MountGeometry, Spectrum
from radareye.estimate import LevelEstimate
from radareye.track.base import opening_mask
from radareye.track.literal import LiteralPhysicsTracker, brute_force_path
from radareye.track.physics import PhysicsTracker

GEO = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.10)


def _grid(n_a: int, n_r: int) -> AoaTofGrid:
    return AoaTofGrid(np.linspace(-0.3, 0.3, n_a), np.linspace(0.21, 0.31, n_r))


def _spectra(grid: AoaTofGrid, n: int, seed: int) -> list[Spectrum]:
    rng = np.random.default_rng(seed)
    return [
        Spectrum(rng.random(grid.shape).astype(np.float32), grid, np.zeros((4, 8), np.complex64), t, 0.02 * t)
        for t in range(n)
    ]


OPTION_SETS = [
    {},
    {"edge_tails": False},
    {"monotone": True},
    {"max_flow_ml_per_s": None, "opening_window": False},
    {"init_frames": 0, "q": 3},
    {"q": 7, "w": 2.0, "penalty_unit": "cell"},
    {"init_frames": 0, "max_flow_ml_per_s": 20.0, "monotone": True, "slosh_cells": 1},
    {"monotone": "auto", "max_flow_ml_per_s": None, "opening_window": False},
]


@pytest.mark.parametrize("options", OPTION_SETS)
def test_incremental_equals_literal_on_random_spectra(options: dict) -> None:
    grid = _grid(5, 11)
    fast = PhysicsTracker(grid, GEO, history=64, **options)
    lit = LiteralPhysicsTracker(grid, GEO, **options)
    for s in _spectra(grid, 40, seed=len(str(options))):
        a, b = fast.update(s), lit.update(s)
        assert a.bin == b.bin
        assert a.level_cm == pytest.approx(b.level_cm, abs=1e-9)
    np.testing.assert_array_equal(fast.path(), lit.path())


def test_pinned_start_equals_literal_and_starts_next_to_it() -> None:
    grid = _grid(4, 9)
    start = LevelEstimate(level_cm=float("nan"), bin=(2, 4))
    fast = PhysicsTracker(grid, GEO, opening_window=False, max_flow_ml_per_s=None)
    lit = LiteralPhysicsTracker(grid, GEO, opening_window=False, max_flow_ml_per_s=None)
    fast.reset(start)
    lit.reset(start)
    for s in _spectra(grid, 25, seed=3):
        assert fast.update(s).bin == lit.update(s).bin
    np.testing.assert_array_equal(fast.path(), lit.path())
    first = fast.path()[0]
    assert abs(first[0] - 2) <= 2 and abs(first[1] - 4) <= 2  # inside the Q x Q window of the start


@pytest.mark.parametrize("seed", range(4))
def test_literal_equals_brute_force_enumeration(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    grid = _grid(2, 3)
    powers = [rng.random(grid.shape) for _ in range(4)]
    opts = dict(
        q=3,
        normalize="none",
        init_frames=0,
        max_flow_ml_per_s=None,
        opening_window=False,
        refine=None,
        edge_tails=False,  # the enumeration scores the raw powers
    )
    lit = LiteralPhysicsTracker(grid, GEO, penalty_unit="cell", **opts)
    fast = PhysicsTracker(grid, GEO, penalty_unit="cell", **opts)
    for t, p in enumerate(powers):
        s = Spectrum(p, grid, np.zeros((4, 8), np.complex64), t, 0.02 * t)
        lit.update(s)
        fast.update(s)
    best = brute_force_path(powers, q=3)
    assert [tuple(c) for c in lit.path()] == best
    assert [tuple(c) for c in fast.path()] == best


def test_path_backtracks_to_a_revised_past() -> None:
    """A late frame can change which past cells lie on the best path: path() reflects the revision."""
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.2, 0.3, 7))
    opts = dict(q=3, normalize="none", init_frames=0, max_flow_ml_per_s=None, opening_window=False, refine=None)
    tr = PhysicsTracker(grid, GEO, penalty_unit="cell", **opts)
    p = np.zeros((3, 1, 7))
    p[0, 0, 2] = p[0, 0, 4] = 1.0  # tie at slot 0 between cells 2 and 4
    p[1, 0, 3] = 1.0
    p[2, 0, 5] = 3.0  # slot 2 decides: reachable from 4 via 4 -> 4/5 ...
    for t in range(3):
        tr.update(Spectrum(p[t], grid, None, t, 0.02 * t))
    path = tr.path()[:, 1].tolist()
    assert path[2] == 5 and abs(path[1] - path[2]) <= 1 and abs(path[0] - path[1]) <= 1


def test_history_ring_keeps_memory_bounded_and_path_complete() -> None:
    grid = _grid(3, 6)
    tr = PhysicsTracker(grid, GEO, history=16, init_frames=0, opening_window=False)
    n = 200
    for s in _spectra(grid, n, seed=5):
        tr.update(s)
    assert tr._code1.shape[0] == 16  # noqa: SLF001 - the ring does not grow
    path = tr.path()
    assert path.shape == (n, 2) and (path >= 0).all()
    steps = np.abs(np.diff(path, axis=0))
    # within the live (uncommitted) part of the ring, at least its last quarter, every step respects the window
    assert (steps[-3:] <= 2).all()


def test_unusable_spectrum_gives_nan_and_no_path_cell() -> None:
    grid = _grid(3, 6)
    tr = PhysicsTracker(grid, GEO, init_frames=0)
    good = _spectra(grid, 3, seed=1)
    tr.update(good[0])
    est = tr.update(Spectrum(np.zeros(grid.shape, np.float32), grid, None, 1, 0.02))
    assert not est.valid and est.bin == (-1, -1)
    tr.update(good[2])
    path = tr.path()
    assert path.shape == (3, 2) and tuple(path[1]) == (-1, -1) and (path[[0, 2]] >= 0).all()


def test_opening_window_excludes_cells_outside_the_opening() -> None:
    grid = AoaTofGrid(np.linspace(-0.6, 0.6, 13), np.linspace(0.21, 0.31, 6))
    mask = opening_mask(grid, GEO)
    # at 0.25 m an off-axis angle of 0.6 rad lands 0.25 * sin(0.6) = 14 cm from the axis: outside a 4 cm opening
    assert not mask[0].any() and not mask[-1].any() and mask[6].all()
    p = np.full(grid.shape, 0.1, dtype=np.float32)
    p[0, 3] = 1.0  # strongest echo outside the opening
    p[6, 3] = 0.5
    tr = PhysicsTracker(grid, GEO, init_frames=0)
    est = tr.update(Spectrum(p, grid, None, 0, 0.0))
    assert est.bin == (6, 3)
    assert PhysicsTracker(grid, GEO, init_frames=0, opening_window=False).update(
        Spectrum(p, grid, None, 0, 0.0)
    ).bin == (0, 3)


def test_monotone_forbids_falling_level() -> None:
    """With monotone on, a surface echo that moves away (level falls) by many cells is not followed."""
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.20, 0.30, 41))
    opts = dict(init_frames=0, opening_window=False, max_flow_ml_per_s=None, refine=None)
    mono, free = PhysicsTracker(grid, GEO, monotone=True, **opts), PhysicsTracker(grid, GEO, **opts)
    mono.reset(LevelEstimate(float("nan"), bin=(0, 10)))  # the static pre-pour level
    free.reset(LevelEstimate(float("nan"), bin=(0, 10)))
    j = np.arange(41)
    for t in range(30):
        centre = 10 + t  # range grows one cell per frame: the level falls
        p = np.exp(-0.5 * ((j - centre) / 3.0) ** 2)[None, :]
        s = Spectrum(p, grid, None, t, 0.02 * t)
        em, ef = mono.update(s), free.update(s)
    assert ef.bin[1] >= 37
    assert em.bin[1] <= 10
    assert (np.diff(mono.path()[:, 1]) <= 0).all()


def test_auto_monotone_engages_once_the_level_has_risen() -> None:
    """monotone='auto': free before the pour (an echo moving away is followed), monotone once the estimate
    has risen AUTO_RISE_M above the start (then a fall is refused)."""
    from radareye.track.physics import AUTO_RISE_M

    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.20, 0.30, 41))
    rise = int(np.ceil(AUTO_RISE_M / grid.range_step_m))
    opts = dict(init_frames=0, opening_window=False, max_flow_ml_per_s=None, refine=None)
    j = np.arange(41)

    def run(centres: list[int]) -> tuple[PhysicsTracker, LevelEstimate]:
        tr = PhysicsTracker(grid, GEO, monotone="auto", **opts)
        tr.reset(LevelEstimate(float("nan"), bin=(0, 20)))
        est = None
        for t, c in enumerate(centres):
            est = tr.update(Spectrum(np.exp(-0.5 * ((j - c) / 3.0) ** 2)[None, :], grid, None, t, 0.02 * t))
        return tr, est

    tr, est = run([20 + k for k in range(15)])  # level falls from the start: not filling, followed
    assert not tr.monotone_now and est.bin[1] >= 33
    up = [20 - k for k in range(rise + 2)]  # rises by more than AUTO_RISE_M, then falls again
    tr, est = run(up + [up[-1] + k for k in range(1, 15)])  # the echo ends at cell up[-1] + 14 (> 20)
    assert tr.monotone_now and est.bin[1] <= 20  # the level never falls below the start again
    with pytest.raises(ValueError, match="monotone"):
        PhysicsTracker(grid, GEO, monotone="sometimes")


def test_candidates_feed_the_same_dp_and_give_the_candidates_range() -> None:
    """Surface-measurement candidates (issue #10): the DP keeps continuity over them, the level is the
    candidate's own (sub-cell) range."""
    grid = AoaTofGrid(np.linspace(-0.2, 0.2, 5), np.linspace(0.20, 0.30, 51))
    tr = PhysicsTracker(grid, GEO, init_frames=0)
    for t in range(30):
        r_surface = 0.27 - 1e-4 * t
        ranges, angles, amps = [r_surface], [0.0], [1.0]
        if 10 <= t < 16:  # a stronger candidate 6 cm away for a few frames
            ranges.append(0.21)
            angles.append(0.1)
            amps.append(3.0)
        est = tr.update_candidates(np.array(ranges), np.array(angles), np.array(amps), time_s=0.02 * t)
        assert est.range_m == pytest.approx(r_surface, abs=1e-12), t
    assert not tr.update_candidates(np.array([]), np.array([]), np.array([]), time_s=1.0).valid


def test_static_start_skips_a_maximum_on_the_grid_edge() -> None:
    """A strong echo just outside the window (the TX->RX leakage) leaves its lobe's tail, highest on the first
    range cell; the start is the surface's interior peak, not that edge."""
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.06, 0.32, 53))
    j = np.arange(53)
    p = (3.0 * np.exp(-0.5 * ((j + 4) / 6.0) ** 2) + np.exp(-0.5 * ((j - 40) / 3.0) ** 2))[None, :]
    assert int(np.argmax(p)) == 0  # the plain argmax is the edge
    tr = PhysicsTracker(grid, MountGeometry(0.30, 0.04), init_frames=3, refine=None)
    ests = [tr.update(Spectrum(p, grid, None, t, 0.02 * t)) for t in range(10)]
    assert all(e.bin[1] == 40 for e in ests)


def test_inside_container_excludes_ranges_beyond_the_bottom() -> None:
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.20, 0.34, 57))  # bottom at 0.30 m, table ring at 0.33 m
    j_table = int(np.argmin(np.abs(grid.ranges_m - 0.33)))
    j_surf = int(np.argmin(np.abs(grid.ranges_m - 0.27)))
    j = np.arange(57)
    p = (4.0 * np.exp(-0.5 * ((j - j_table) / 2.0) ** 2) + np.exp(-0.5 * ((j - j_surf) / 2.0) ** 2))[None, :]
    geo = MountGeometry(0.30, 0.04, 0.10)
    inside = PhysicsTracker(grid, geo, init_frames=2).update(Spectrum(p, grid, None))
    outside = PhysicsTracker(grid, geo, init_frames=2, inside_container=False).update(Spectrum(p, grid, None))
    assert inside.bin[1] == j_surf and inside.level_cm > 0
    assert outside.bin[1] == j_table and outside.level_cm < 0


def test_edge_tails_keep_the_path_off_a_slope_into_the_window_edge() -> None:
    """After the pour a strong echo just outside the window (leakage) makes its tail the highest cells; the
    path, pulled there without the option, stays on the surface's interior peak with it."""
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.06, 0.32, 53))
    j = np.arange(53)
    surface = np.exp(-0.5 * ((j - 40) / 3.0) ** 2)
    leak = 4.0 * np.exp(-0.5 * ((j + 3) / 6.0) ** 2)
    geo = MountGeometry(0.30, 0.04)
    opts = dict(init_frames=0, max_flow_ml_per_s=None, refine=None)
    on, off = PhysicsTracker(grid, geo, **opts), PhysicsTracker(grid, geo, edge_tails=False, **opts)
    for t in range(200):
        p = (surface + leak * min(1.0, t / 50.0))[None, :]  # the leakage grows (e.g. the receiver warms up)
        s = Spectrum(p, grid, None, t, 0.02 * t)
        e_on, e_off = on.update(s), off.update(s)
    assert e_on.bin[1] == 40
    assert e_off.bin[1] < 10


def _lobe(j: np.ndarray, centre: float, width_cells: float) -> np.ndarray:
    return np.exp(-0.5 * ((j - centre) / width_cells) ** 2)


def test_static_start_leaves_a_fading_rim_echo_at_once() -> None:
    """A 12 cm container: before the clutter filter has learnt it, the rim's echo (nearer, 2x the empty
    bottom's) is the strongest of the first init frames, then fades. The static period is evidence for every
    cell, not a pin on its strongest one: the path starts on the surface and is there within a few frames
    (a pinned start would cross the 10 cm to the surface at the 5 cm/s rate bound, for 2 s)."""
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.16, 0.32, 81))  # 2 mm cells
    geo = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.12)
    j = np.arange(81)
    j_rim, j_surf = 12.3, 65  # 0.185 m (rim), 0.29 m (surface at 1 cm)
    spectra = [
        Spectrum(
            (2.0 * np.exp(-t / 8.0) * _lobe(j, j_rim, 8.0) + _lobe(j, j_surf, 8.0))[None, :], grid, None, t, 0.02 * t
        )
        for t in range(60)
    ]
    fast = PhysicsTracker(grid, geo, history=16, refine=None)  # the ring commits the start cell too
    lit = LiteralPhysicsTracker(grid, geo, refine=None)
    bins = []
    for s in spectra:
        a, b = fast.update(s), lit.update(s)
        assert a.bin == b.bin
        bins.append(a.bin[1])
    np.testing.assert_array_equal(fast.path(), lit.path())
    assert bins[4] == round(j_rim)  # the init frames' estimate: the strongest echo so far, the rim
    assert all(b == j_surf for b in bins[15:])
    assert (fast.path()[:, 1] == j_surf).all()  # in hindsight the whole path, init frames included


def test_edge_tails_at_the_container_window_edge() -> None:
    """An 8 cm container: the gripper above the rim is outside the inside-container window (rim - 1 cm), but
    its lobe's tail slopes down into the window's first cells, higher than the surface. Those cells get no
    reward (the tail of an echo outside the window), so the start and the path stay on the surface."""
    grid = AoaTofGrid(np.array([0.0]), np.linspace(0.16, 0.32, 81))
    geo = MountGeometry(radar_height_m=0.30, container_radius_m=0.04, container_height_m=0.08)
    j = np.arange(81)
    j_surf = 55  # 0.27 m: level 3 cm
    p = (4.0 * _lobe(j, 17.5, 8.0) + _lobe(j, j_surf, 8.0))[None, :]  # gripper at 0.195 m, window from 0.21 m
    fast, lit = PhysicsTracker(grid, geo, refine=None), LiteralPhysicsTracker(grid, geo, refine=None)
    for t in range(20):
        s = Spectrum(p, grid, None, t, 0.02 * t)
        a, b = fast.update(s), lit.update(s)
        assert a.bin == b.bin == (0, j_surf)
    np.testing.assert_array_equal(fast.path(), lit.path())


def _candidates_to_power_literal(
    grid: AoaTofGrid, ranges_m: np.ndarray, angles_rad: np.ndarray, amps: np.ndarray, spread_m: float
) -> np.ndarray:
    """One candidate at a time: its triangular ridge along range in the nearest angle row, the maximum where
    ridges meet; candidates with a non-finite field skipped."""
    out = np.zeros(grid.shape)
    for r, a, amp in zip(ranges_m, angles_rad, amps, strict=True):
        if not (np.isfinite(r) and np.isfinite(a) and np.isfinite(amp)):
            continue
        i = min(range(grid.shape[0]), key=lambda k: abs(grid.angles_rad[k] - a))
        for j in range(grid.shape[1]):
            out[i, j] = max(out[i, j], amp * max(0.0, 1.0 - abs(grid.ranges_m[j] - r) / spread_m))
    return out


def test_candidates_to_power_equals_the_one_candidate_at_a_time_form() -> None:
    from radareye.track.physics import candidates_to_power

    grid = AoaTofGrid(np.linspace(-0.4, 0.4, 16), np.linspace(0.2, 0.42, 64))
    rng = np.random.default_rng(8)
    for n in (0, 1, 3, 9):
        r = rng.uniform(0.18, 0.44, n)
        a = rng.choice(grid.angles_rad, n) + rng.uniform(-0.02, 0.02, n)  # several in one row
        amp = rng.uniform(0.0, 3.0, n)
        if n >= 3:
            r[1], amp[2] = np.nan, np.inf  # skipped
        got = candidates_to_power(grid, r, a, amp, 0.0416)
        np.testing.assert_array_equal(got, _candidates_to_power_literal(grid, r, a, amp, 0.0416))
    with pytest.raises(ValueError, match="must be"):
        candidates_to_power(grid, np.zeros(2), np.zeros(3), np.zeros(2), 0.04)
