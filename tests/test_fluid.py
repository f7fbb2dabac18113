"""The analytic pouring model against independent references: brute-force volume integrals, the closed-form
slow-tilt limit, the literal weir integral, ballistics and the potential-flow sloshing frequency."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special

from sim import fluid
from sim.fluid import (
    G_M_PER_S2,
    PourFluid,
    SourceFlow,
    TargetLiquid,
    column_volume_m3,
    lip_volume_m3,
    liquid_props,
    onset_angle_rad,
    surface_area_m2,
    weir_flow_m3_per_s,
)

R, H = 0.04, 0.12  # the scenarios' source cup


def brute_volume(r: float, h: float, m: float, a: float, n: int = 2001) -> float:
    """Literal double integral on a fine grid: sum over the disc of clip(a + m x, 0, h) dA."""
    x = np.linspace(-r, r, n)
    y = np.linspace(-r, r, n)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    inside = xx**2 + yy**2 <= r * r
    col = np.clip(a + m * xx, 0.0, h)
    cell = (x[1] - x[0]) * (y[1] - y[0])
    return float(np.sum(col * inside) * cell)


@pytest.mark.parametrize(
    "m, a",
    [(0.0, 0.05), (0.5, 0.06), (1.0, 0.02), (2.0, 0.01), (3.0, -0.05), (0.8, 0.11), (5.0, 0.3)],
)
def test_column_volume_matches_brute_force_integral(m: float, a: float) -> None:
    ref = brute_volume(R, H, m, a)
    got = column_volume_m3(R, H, m, a)
    assert got == pytest.approx(ref, rel=3e-3, abs=1e-8)


def test_lip_volume_is_pi_r2_times_mean_column_before_the_bottom_shows() -> None:
    # while the surface through the lip meets the opposite wall above the bottom (tan <= H / 2R) the held
    # liquid is a cylinder cut by a plane through its axis' point at height H - R tan: V = pi R^2 (H - R tan)
    for deg in (5.0, 20.0, 40.0, 55.0):
        th = math.radians(deg)
        assert math.tan(th) <= H / (2 * R)
        assert lip_volume_m3(R, H, th) == pytest.approx(math.pi * R * R * (H - R * math.tan(th)), rel=1e-12)
    assert lip_volume_m3(R, H, 0.0) == pytest.approx(math.pi * R * R * H)
    assert lip_volume_m3(R, H, math.pi / 2) == 0.0
    # beyond: the brute-force integral with the plane through the lip
    th = math.radians(70.0)
    m = math.tan(th)
    assert lip_volume_m3(R, H, th) == pytest.approx(brute_volume(R, H, m, H - R * m), rel=3e-3)


def test_surface_area_is_the_ellipse_before_the_bottom_shows_and_matches_a_grid_beyond() -> None:
    th = math.radians(30.0)
    assert surface_area_m2(R, H, th) == pytest.approx(math.pi * R * R / math.cos(th), rel=1e-12)
    th = math.radians(70.0)
    m = math.tan(th)
    x = np.linspace(-R, R, 4001)
    chord = 2 * np.sqrt(np.maximum(R * R - x * x, 0))
    wet = (H - R * m) + m * x > 0
    ref = np.trapezoid(chord * wet, x) / math.cos(th)
    assert surface_area_m2(R, H, th) == pytest.approx(ref, rel=2e-3)


@pytest.mark.parametrize("fill_m, doc_deg", [(0.070, 41.0), (0.050, 55.0)])
def test_onset_angles_of_physics_md(fill_m: float, doc_deg: float) -> None:
    # physics.md: pouring starts near 41 deg at 70 mm fill and 55 deg at 50 mm for a typical cup
    # (R = 36 mm, H = 101 mm); for h0 >= H/2 the liquid reaches the lip at tan(theta) = (H - h0) / R.
    r, h = 0.036, 0.101
    got = math.degrees(onset_angle_rad(r, h, math.pi * r * r * fill_m))
    assert got == pytest.approx(math.degrees(math.atan((h - fill_m) / r)), abs=0.01)
    assert got == pytest.approx(doc_deg, rel=0.10)


def tilt_run(rate_deg_s: float, fill_m: float, r: float = R, h: float = H, dt: float = 0.002, t_end: float = 80.0):
    src = SourceFlow(r, h, math.pi * r * r * fill_m)
    out = []
    t = 0.0
    while t < t_end:
        th = math.radians(min(rate_deg_s * t, 89.0))
        src.step(dt, th)
        out.append((th, src.flow_m3_per_s, src.volume_m3))
        t += dt
    return np.array(out)


def test_outflow_starts_at_the_onset_angle_in_a_slow_tilt() -> None:
    fill = 0.09
    run = tilt_run(1.0, fill)
    first = run[np.argmax(run[:, 1] > 0), 0]
    onset = math.atan((H - fill) / R)
    assert first == pytest.approx(onset, rel=0.10)
    assert first >= onset - 1e-9  # nothing leaves before the liquid reaches the lip


def test_slow_tilt_flow_and_peak_follow_the_quasi_static_limit() -> None:
    # q = -dV_lip/dtheta * dtheta/dt; before the bottom shows dV_lip/dtheta = -pi R^3 sec^2(theta).
    # The weir needs a head d ~ sqrt(q) above the lip, and the layer it fills lags the tilt, so the model
    # approaches the limit like sqrt(rate): within 10 % at 0.2 deg/s, and closer than at 1 deg/s.
    fill = 0.10
    onset = math.atan((H - fill) / R)
    knee = math.atan(H / (2 * R))
    angles = np.radians([math.degrees(onset) + 8, 0.5 * (math.degrees(onset) + math.degrees(knee)), 54.0])
    assert angles[-1] < knee
    ratios = {}
    peaks = {}
    for rate in (0.2, 1.0):
        w = math.radians(rate)
        run = tilt_run(rate, fill, dt=0.01, t_end=88.0 / rate)
        theta, q = run[:, 0], run[:, 1]
        idx = [int(np.argmin(np.abs(theta - a))) for a in angles]
        ratios[rate] = np.array([q[i] / (math.pi * R**3 * w / math.cos(theta[i]) ** 2) for i in idx])
        peaks[rate] = q.max() / w
    assert np.all(np.abs(ratios[0.2] - 1.0) < 0.10), ratios[0.2]
    assert np.all(np.abs(ratios[0.2] - 1.0) < np.abs(ratios[1.0] - 1.0))
    # peak: the quasi-static flow from a brute-force held volume, differentiated numerically
    grid = np.radians(np.arange(math.degrees(onset), 89.0, 0.25))
    v = np.array([brute_volume(R, H, math.tan(t), H - R * math.tan(t), n=801) for t in grid])
    peak_qs = np.max(-np.gradient(v, grid))  # per rad/s of tilt rate
    assert peaks[0.2] == pytest.approx(peak_qs, rel=0.10)


def test_physics_md_slow_tilt_figure_is_the_limit_and_a_10_deg_s_tilt_lags_it() -> None:
    # physics.md: "in the slow-tilt limit q ~ pi R^3 sec^2 dtheta/dt (about 68 ml/s at 10 deg/s)". For the 4 cm
    # cup at 45 deg the limit is 70 ml/s. A real 10 deg/s tilt needs a ~1 cm head over the lip for that flow,
    # and filling that layer lags the tilt: the model gives less at 45 deg, and the deficit shrinks like
    # sqrt(rate) (see the test above), so 10 deg/s sits between 55 % and 90 % of the limit.
    fill = 0.11  # onset at atan(1/4) = 14 deg, so 45 deg is well after the start and before the knee (56 deg)
    w = math.radians(10.0)
    limit = math.pi * R**3 * w / math.cos(math.radians(45.0)) ** 2
    assert limit * 1e6 == pytest.approx(68.0, rel=0.10)
    run = tilt_run(10.0, fill, t_end=6.0)
    i = int(np.argmin(np.abs(run[:, 0] - math.radians(45.0))))
    assert 0.55 * limit < run[i, 1] < 0.9 * limit


def literal_weir(r: float, theta: float, d: float, cd: float = 0.6) -> float:
    """q = C_d int_0^d W(z) sqrt(2 g (d - z)) dz with W from the rim circle's points (adaptive quad)."""

    def width(z: float) -> float:
        # rim point at angle phi from the lip sits r sin(theta) (1 - cos phi) above it, at lateral r sin(phi)
        c = 1.0 - z / (r * math.sin(theta))
        if c <= -1.0:
            return 0.0
        return 2.0 * r * math.sin(math.acos(c))

    val, _ = integrate.quad(lambda z: width(z) * math.sqrt(2 * G_M_PER_S2 * (d - z)), 0.0, d, limit=200)
    return cd * val


@pytest.mark.parametrize("deg, d", [(30.0, 0.002), (45.0, 0.008), (70.0, 0.015), (85.0, 0.03)])
def test_weir_flow_matches_the_literal_integral(deg: float, d: float) -> None:
    th = math.radians(deg)
    assert weir_flow_m3_per_s(R, th, d) == pytest.approx(literal_weir(R, th, d), rel=1e-3)


def test_weir_flow_small_head_asymptote() -> None:
    # near the lip 1 - cos(phi) ~ phi^2 / 2 = z / (R s): W(z) ~ 2 sqrt(2 R z / s), so
    # q -> C_d 2 sqrt(2 R / s) sqrt(2 g) int_0^d sqrt(z (d - z)) dz = C_d 2 sqrt(2 R / s) sqrt(2 g) (pi / 8) d^2
    th, d = math.radians(50.0), 1e-5
    s = math.sin(th)
    ref = 0.6 * 2 * math.sqrt(2 * R / s) * math.sqrt(2 * G_M_PER_S2) * math.pi / 8 * d * d
    assert weir_flow_m3_per_s(R, th, d) == pytest.approx(ref, rel=1e-3)
    assert weir_flow_m3_per_s(R, th, 0.0) == 0.0


def make_pour(tilt_profile, t_end: float = 8.0, dt: float = 0.002, lip=(-0.02, 0.0, 0.15), seed: int = 0):
    rng = np.random.default_rng(seed)
    tgt = TargetLiquid(0.04, 0.10, 0.0, liquid_props("water"), rng)
    src = SourceFlow(R, H, math.pi * R * R * 0.095)
    pf = PourFluid(src, tgt, (0.0, 0.0), 0.005)
    v0 = src.volume_m3
    levels, flows = [], []
    t = 0.0
    n = int(round(t_end / dt))
    for j in range(n):
        t = j * dt
        pf.step(t, dt, tilt_profile(t), lip, (1.0, 0.0))
        levels.append(tgt.mean_level_m)
        flows.append(src.flow_m3_per_s)
    return pf, v0, np.array(levels), np.array(flows)


def ramp(t: float) -> float:
    return math.radians(min(max((t - 0.5) * 20.0, 0.0), 78.0)) if t < 6.0 else 0.0


def test_volume_out_of_the_source_equals_volume_into_the_target() -> None:
    pf, v0, _, _ = make_pour(ramp)
    out = v0 - pf.source.volume_m3
    assert out > 300e-6  # a real pour
    assert not pf.parcels  # everything has landed
    assert pf.target.spilled_m3 == 0.0
    assert pf.target.volume_m3 == pytest.approx(out, rel=1e-3)
    # and at every instant: source + in flight + target = initial
    pf2, v02, _, _ = make_pour(ramp, t_end=3.0)
    assert pf2.source.volume_m3 + pf2.in_flight_m3 + pf2.target.volume_m3 == pytest.approx(v02, rel=1e-9)
    assert pf2.in_flight_m3 > 0


def test_target_level_never_decreases() -> None:
    _, _, levels, _ = make_pour(ramp)
    assert np.all(np.diff(levels) >= 0.0)
    assert levels[-1] > 0.05


def test_free_fall_delay_and_ballistic_stream() -> None:
    lip = (-0.02, 0.0, 0.15)
    bottom = 0.005
    first = None
    rng = np.random.default_rng(0)
    tgt = TargetLiquid(0.04, 0.10, 0.0, liquid_props("water"), rng)
    src = SourceFlow(R, H, math.pi * R * R * 0.095)
    pf = PourFluid(src, tgt, (0.0, 0.0), bottom)
    dt = 0.002
    t_emit = None
    j_first = 0
    for j in range(3000):
        t = j * dt
        pf.step(t, dt, ramp(t), lip, (1.0, 0.0))
        if t_emit is None and pf.emitted_m3 > 0:
            t_emit = t + 0.5 * dt
        if tgt.volume_m3 > 0:
            first = t + dt
            j_first = j
            break
    assert t_emit is not None and first is not None
    drop = lip[2] - bottom
    assert first - t_emit == pytest.approx(math.sqrt(2 * drop / G_M_PER_S2), abs=2 * dt)
    # stream geometry while pouring: on the parabola z = z0 - g x^2 / (2 v0^2) of its parcels; continuity
    for j in range(j_first + 1, j_first + 400):
        pf.step(j * dt, dt, ramp(j * dt), lip, (1.0, 0.0))
    t_now = (j_first + 400) * dt
    pts, radii = pf.stream(t_now)
    assert len(pts) >= 5
    assert np.all(np.diff(pts[:, 2]) < 0)  # lip first, falling
    assert pts[0, 2] == pytest.approx(lip[2], abs=0.01)
    assert pts[-1, 2] >= pf.surface_z_m - 1e-9
    for p in list(pf.parcels)[::20]:
        tau = t_now - p.t_emit_s
        v0 = p.velocity_m_per_s[0]
        assert v0 > 0
        x = p.origin_m[0] + v0 * tau
        z = p.origin_m[2] - G_M_PER_S2 * (x - p.origin_m[0]) ** 2 / (2 * v0 * v0)
        assert z == pytest.approx(p.origin_m[2] - 0.5 * G_M_PER_S2 * tau * tau, abs=1e-12)
    # continuity: q = pi r^2 |v| for the newest parcel
    newest = pf.parcels[-1]
    tau = t_now - newest.t_emit_s
    speed = math.hypot(newest.velocity_m_per_s[0], G_M_PER_S2 * tau)
    assert math.pi * radii[0] ** 2 * speed == pytest.approx(newest.flow_m3_per_s, rel=1e-6)


def test_slosh_frequency_and_decay_match_potential_flow() -> None:
    r, depth = 0.04, 0.05
    tgt = TargetLiquid(r, 0.10, math.pi * r * r * depth, liquid_props("water"), np.random.default_rng(0))
    tgt.slosh0_m = 1e-3  # released from a 1 mm displacement on the axis
    dt = 0.0005
    xs = []
    for _ in range(int(4.0 / dt)):
        tgt.step(dt, 0.0, (0.0, 0.0), 0.0)
        xs.append(tgt.slosh0_m)
    xs = np.array(xs)
    k = special.jn_zeros(1, 1)[0] / r  # J0'(kR) = -J1(kR) = 0
    w_ref = math.sqrt(G_M_PER_S2 * k * math.tanh(k * depth))
    crossings = np.nonzero((xs[:-1] > 0) & (xs[1:] <= 0))[0]
    period = np.mean(np.diff(crossings)) * dt
    assert 2 * math.pi / period == pytest.approx(w_ref, rel=0.01)
    # amplitude decays by exp(-zeta w t); the level's mean is untouched (the mode is volume-neutral)
    zeta = fluid.slosh_damping_ratio(r, 1e-6)
    assert 0.001 < zeta < 0.02
    env_start = np.max(np.abs(xs[: int(0.5 / dt)]))
    env_end = np.max(np.abs(xs[-int(0.5 / dt) :]))
    assert env_end / env_start == pytest.approx(math.exp(-zeta * w_ref * 3.5), rel=0.15)
    assert tgt.mean_level_m == pytest.approx(depth, rel=1e-12)


def test_stream_impact_roughens_and_the_surface_settles_after_the_pour() -> None:
    pf, _, _, _ = make_pour(ramp, t_end=5.0)
    during = pf.target.roughness_m
    assert 2e-4 < during < 1.5e-3
    # keep stepping with the source upright: roughness decays to the floor, slosh decays
    slosh_start = abs(pf.target.slosh0_m) + pf.target.slosh1_m
    for j in range(10000):
        pf.step(5.0 + j * 0.002, 0.002, 0.0, (-0.02, 0.0, 0.15), (1.0, 0.0))
    assert pf.target.roughness_m < 0.1 * during
    assert pf.target.roughness_m >= TargetLiquid.ROUGHNESS_FLOOR_M
    assert slosh_start > 0


def test_overflow_spills_over_the_rim_and_conserves_volume() -> None:
    tgt = TargetLiquid(0.03, 0.05, 0.0, liquid_props("water"), np.random.default_rng(0))
    cap = math.pi * 0.03**2 * 0.05
    total = 0.0
    for _ in range(1000):
        tgt.step(0.002, 2e-7, (0.0, 0.0), 1.0)
        total += 2e-7
    assert total > cap
    assert tgt.volume_m3 == pytest.approx(cap, rel=1e-12)
    assert tgt.volume_m3 + tgt.spilled_m3 == pytest.approx(total, rel=1e-12)
    assert tgt.mean_level_m == pytest.approx(0.05)


def test_bessel_helpers_match_scipy() -> None:
    x = np.linspace(0, 3.9, 40)
    assert np.allclose([fluid._bessel_j0(v) for v in x], special.j0(x), atol=1e-9)
    assert np.allclose([fluid._bessel_j1(v) for v in x], special.j1(x), atol=1e-9)
    assert special.j0(fluid._J1_ROOT) == pytest.approx(fluid._J0_AT_J1_ROOT, abs=1e-9)
    assert special.j1(fluid._J1P_ROOT) == pytest.approx(fluid._J1_AT_J1P_ROOT, abs=1e-9)


def test_same_seed_same_slosh_different_seed_differs() -> None:
    a = make_pour(ramp, t_end=4.0, seed=3)[0].target
    b = make_pour(ramp, t_end=4.0, seed=3)[0].target
    c = make_pour(ramp, t_end=4.0, seed=4)[0].target
    assert (a.slosh0_m, a.slosh1_x, a.roughness_m) == (b.slosh0_m, b.slosh1_x, b.roughness_m)
    assert a.slosh0_m != c.slosh0_m
    assert a.volume_m3 == c.volume_m3  # the seed moves the slosh, not the volume


def test_unknown_liquid_is_a_clear_error() -> None:
    with pytest.raises(KeyError, match="unknown liquid 'mercury'"):
        liquid_props("mercury")
