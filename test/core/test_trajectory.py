"""Trajectory generation: boundary conditions, limits from the thrust margin, touchdown."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.trajectory import (
    LandingPlanConfig,
    QuinticSegment,
    TouchdownDetector,
    available_thrust,
    flight_limits,
    plan_landing,
    plan_segment,
)

AIRFRAME = load_airframe(section='nominal')
HEALTHY = np.ones(4)


def _dense(traj, step=0.01):
    t = np.arange(traj.t_start, traj.t_end + 3.0, step)
    samples = [traj.sample(float(ti)) for ti in t]
    return t, *(np.array(x) for x in zip(*samples, strict=True))


def test_quintic_matches_both_boundary_states():
    p0, v0, a0 = np.array([0, 0, 5.0]), np.array([1.0, -0.5, 0.2]), np.array([0.3, 0, 0])
    p1, v1, a1 = np.array([4.0, 2, 3.0]), np.array([0, 0, -0.3]), np.zeros(3)
    seg = QuinticSegment.between(2.0, 3.5, p0, v0, a0, p1, v1, a1)
    for t, expect in ((2.0, (p0, v0, a0)), (5.5, (p1, v1, a1))):
        for got, want in zip(seg.sample(t, order=2), expect, strict=True):
            np.testing.assert_allclose(got, want, atol=1e-9)


def test_quintic_derivatives_are_consistent():
    seg = QuinticSegment.between(0.0, 2.0, np.zeros(3), np.ones(3), np.zeros(3),
                                 np.array([3.0, 1, -1]), np.zeros(3), np.zeros(3))
    t = np.linspace(0.0, 2.0, 2001)
    p, v, a, _ = seg.sample(t)
    np.testing.assert_allclose(np.gradient(p, t, axis=1)[:, 5:-5], v[:, 5:-5], atol=1e-5)
    np.testing.assert_allclose(np.gradient(v, t, axis=1)[:, 5:-5], a[:, 5:-5], atol=1e-5)


def test_available_thrust_follows_the_weakest_motor():
    t_max = AIRFRAME.max_thrust_per_motor
    e = np.array([1.0, 0.6, 1.0, 1.0])
    assert available_thrust(AIRFRAME, e) == pytest.approx(4 * 0.6 * t_max)
    assert available_thrust(AIRFRAME, e, yaw_enabled=False) == pytest.approx(2 * 1.6 * t_max)


def test_limits_shrink_with_the_fault_and_stay_flyable():
    healthy = flight_limits(AIRFRAME, HEALTHY)
    damaged = flight_limits(AIRFRAME, [1.0, 0.6, 1.0, 1.0])
    assert damaged.thrust_ratio < healthy.thrust_ratio
    assert damaged.tilt < healthy.tilt
    assert damaged.accel_up < healthy.accel_up
    assert damaged.speed_xy <= healthy.speed_xy
    # Level flight at the tilt limit uses at most half of the thrust margin.
    n = damaged.thrust_ratio
    assert 1.0 / math.cos(damaged.tilt) <= 1.0 + 0.5 * (n - 1.0) + 1e-9
    # Climb acceleration within what the margin gives: g (n - 1).
    assert damaged.accel_up <= AIRFRAME.gravity * (damaged.thrust_ratio - 1.0) + 1e-9


def test_segment_respects_limits_and_is_not_wastefully_slow():
    limits = flight_limits(AIRFRAME, [1.0, 0.6, 1.0, 1.0])
    seg = plan_segment(0.0, (np.array([0, 0, 10.0]), np.zeros(3), np.zeros(3)),
                       (np.array([12.0, -5.0, 6.0]), np.zeros(3), np.zeros(3)), limits)
    t = np.linspace(0.0, seg.duration, 400)
    _, v, a = seg.sample(t, order=2)
    assert np.hypot(v[0], v[1]).max() <= limits.speed_xy + 1e-6
    assert np.hypot(a[0], a[1]).max() <= limits.accel_xy + 1e-6
    assert (-v[2]).max() <= limits.descent_rate + 1e-6
    assert (-a[2]).max() <= limits.accel_down + 1e-6 and a[2].max() <= limits.accel_up + 1e-6
    # Within 10 % of the tightest limit somewhere (duration search step is 8 %).
    usage = max(np.hypot(v[0], v[1]).max() / limits.speed_xy,
                np.hypot(a[0], a[1]).max() / limits.accel_xy,
                (-v[2]).max() / limits.descent_rate, a[2].max() / limits.accel_up)
    assert usage > 0.85


def test_braking_from_above_the_new_speed_limit_is_possible():
    limits = flight_limits(AIRFRAME, [1.0, 1.0, 1.0, 0.5])
    v0 = np.array([limits.speed_xy * 1.5, 0.0, 0.0])
    seg = plan_segment(0.0, (np.array([0, 0, 8.0]), v0, np.zeros(3)),
                       (np.array([10.0, 0, 8.0]), np.zeros(3), np.zeros(3)), limits)
    _, v, _ = seg.sample(np.linspace(0.0, seg.duration, 200), order=2)
    assert np.hypot(v[0], v[1]).max() <= np.hypot(*v0[:2]) + 1e-6


def test_landing_plan_descends_vertically_over_the_site_at_the_final_rate():
    limits = flight_limits(AIRFRAME, [1.0, 0.6, 1.0, 1.0])
    config = LandingPlanConfig(approach_altitude_min=4.0, flare_height=1.0,
                               final_descent_rate=0.3)
    start = (np.array([0.0, 0.0, 8.0]), np.array([1.0, 0.0, 0.0]), np.zeros(3))
    site = np.array([5.0, -3.0])
    traj = plan_landing(10.0, start, site, limits, config)
    t, p, v, a = _dense(traj)
    # Continuity at the joints (minimum-jerk segments share full states).
    assert np.abs(np.diff(p, axis=0)).max() < 0.05
    assert np.abs(np.diff(v, axis=0)).max() < 0.05
    # Transit at >= the current height; below the transit height only over the site.
    low = p[:, 2] < 8.0 - 1e-6
    np.testing.assert_allclose(p[low, :2], np.tile(site, (low.sum(), 1)), atol=1e-6)
    # Below the flare height: the constant final rate, never faster.
    final = p[:, 2] < config.flare_height - 1e-3
    np.testing.assert_allclose(v[final & (p[:, 2] > -0.29), 2], -0.3, atol=1e-6)
    assert (-v[:, 2]).max() <= limits.descent_rate + 1e-6
    assert p[:, 2].min() >= -config.sink_depth - 1e-9


def test_landing_plan_climbs_to_the_approach_altitude_when_low():
    limits = flight_limits(AIRFRAME, HEALTHY)
    traj = plan_landing(0.0, (np.array([0.0, 0, 2.0]), np.zeros(3), np.zeros(3)),
                        (6.0, 0.0), limits, LandingPlanConfig(approach_altitude_min=4.0))
    _, p, _, _ = _dense(traj)
    moving = np.hypot(p[:, 0] - 6.0, p[:, 1]) > 0.5
    # Far from the site the path is never lower than it started.
    assert p[moving, 2].min() >= 2.0 - 1e-6


def test_touchdown_detected_when_the_ground_stops_the_descent():
    det = TouchdownDetector()
    t, z, z_sp = 0.0, 1.0, 1.0
    detected_at = None
    for _ in range(600):
        t += 0.01
        z_sp -= 0.003
        vz = -0.3 if z > 0.0 else 0.0
        z = max(0.0, z + vz * 0.01)
        if det.update(t, z, vz, z_sp) and detected_at is None:
            detected_at = t
    # Contact at t ~ 3.33 s; lag 0.1 m reached ~0.33 s later; confirmed 0.2 s after that.
    assert detected_at is not None and 3.5 < detected_at < 4.2


def test_no_touchdown_while_still_descending_or_hovering_high():
    det = TouchdownDetector()
    for k in range(200):
        assert not det.update(0.01 * k, 3.0 - 0.003 * k, -0.3, 2.95 - 0.003 * k)
    det.reset()
    for k in range(200):
        assert not det.update(0.01 * k, 2.0, 0.0, 1.5)  # high up: not ground contact


def test_bad_segment_input_raises():
    limits = flight_limits(AIRFRAME, HEALTHY)
    with pytest.raises(ValueError):
        plan_segment(0.0, (np.array([0, np.nan, 1.0]), np.zeros(3), np.zeros(3)),
                     (np.ones(3), np.zeros(3), np.zeros(3)), limits)
    with pytest.raises(ValueError):
        available_thrust(AIRFRAME, [1.0, 1.0, 1.0])


def test_a_start_acceleration_beyond_every_duration_still_gives_a_plan():
    limits = flight_limits(AIRFRAME, [1.0, 0.3, 1.0, 1.0], yaw_enabled=False)
    start = (np.array([0.0, 0, 5.0]), np.array([1.5, -0.5, 0.0]), np.array([6.0, 4.0, 0.0]))
    end = (np.array([2.0, 0.0, 5.0]), np.zeros(3), np.zeros(3))
    seg = plan_segment(0.0, start, end, limits)
    for got, want in zip(seg.sample(seg.t_end, order=2), end, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-9)
    np.testing.assert_allclose(seg.sample(0.0, order=1)[1], start[1], atol=1e-12)


def test_touchdown_detected_after_a_fall_while_the_plan_was_still_high():
    det = TouchdownDetector()
    hits = [det.update(0.01 * k, 0.0, 0.0, 5.0) for k in range(30)]
    assert not hits[10] and hits[-1]


def test_sampling_at_one_time_gives_the_bits_of_the_array_path():
    # The supervisor samples its plan twice a step through the scalar path: it must not
    # change a single bit of what the array path (and so every campaign) computes.
    rng = np.random.default_rng(11)
    for _ in range(300):
        seg = QuinticSegment.between(rng.uniform(0, 100), rng.uniform(0.2, 30),
                                     *(rng.normal(0, 5, 3) for _ in range(6)))
        for t in [*rng.uniform(seg.t0 - 1, seg.t_end + 1, 5), seg.t0, seg.t_end]:
            for fast, slow in zip(seg.sample(float(t)), seg.sample(np.array(t)), strict=True):
                assert np.array_equal(fast, slow)
