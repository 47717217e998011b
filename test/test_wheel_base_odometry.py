"""Counter unwrapping, exact-arc odometry against closed-form geometry, covariance, timesync."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from vdc_mm_control.wheel_base.odometry import DiffDriveOdometry, EncoderTracker, Unwrapper
from vdc_mm_control.wheel_base.timesync import ClockMapper

R, B = 0.05, 0.25


def _int32(v: int) -> int:
    v %= 1 << 32
    return v - (1 << 32) if v >= 1 << 31 else v


def test_unwrapper_over_many_wraps():
    # 40,000 counts/s for 30 hours in 10 ms steps crosses the int32 range ~2 times; use
    # bigger steps to cover many wraps quickly (still < half range per step).
    u = Unwrapper(32)
    true = 2**31 - 5
    assert u.update(_int32(true)) == _int32(true)
    start = _int32(true)
    for _ in range(5000):
        true += 1_500_000_000 if _ % 7 else -900_000_000
        got = u.update(_int32(true))
    assert got - start == true - (2**31 - 5)


@settings(max_examples=200, deadline=None)
@given(start=st.integers(0, 2**32 - 1),
       steps=st.lists(st.integers(-2**31 + 1, 2**31 - 1), max_size=50))
def test_unwrapper_property(start, steps):
    u = Unwrapper(32, signed=False)
    base = u.update(start)
    total = 0
    for s in steps:
        total += s
        assert u.update((start + total) % 2**32) - base == total


def test_straight_line_and_rotation_in_place():
    o = DiffDriveOdometry(R, B)
    o.update(0.0, 0.0)
    o.update(10.0, 10.0)
    s = o.state()
    assert s.x == pytest.approx(10.0 * R) and abs(s.y) < 1e-12 and s.yaw == 0.0
    o.reset()
    o.update(0.0, 0.0)
    phi = 1.0
    o.update(phi, -phi)
    s = o.state()
    assert abs(s.x) < 1e-12 and abs(s.y) < 1e-12
    assert s.yaw == pytest.approx(2 * R * phi / B)


@pytest.mark.parametrize('steps', [1, 7, 100])
def test_constant_curvature_arc_is_exact(steps):
    # Right wheel 2 rad/s, left 1 rad/s for 3 s: a circle of radius rho = B/2 (wr+wl)/(wr-wl).
    wr, wl, t = 2.0, 1.0, 3.0
    v = R * (wr + wl) / 2
    w = R * (wr - wl) / B
    rho = v / w
    o = DiffDriveOdometry(R, B)
    for k in range(steps + 1):
        o.update(wr * t * k / steps, wl * t * k / steps)
    s = o.state()
    th = w * t
    assert s.x == pytest.approx(rho * math.sin(th), abs=1e-12)
    assert s.y == pytest.approx(rho * (1 - math.cos(th)), abs=1e-12)
    assert s.yaw == pytest.approx(th)


def test_axle_offset_moves_base_link_on_a_circle():
    ax = 0.1  # axle 0.1 m ahead of base_link
    o = DiffDriveOdometry(R, B, axle=(ax, 0.0))
    o.update(0.0, 0.0)
    phi = math.pi / 2 * B / (2 * R)  # rotate by +90 deg about the axle midpoint
    o.update(phi, -phi)
    o.set_velocity(1.0, -1.0)
    s = o.state()
    assert s.yaw == pytest.approx(math.pi / 2)
    # base_link started at the origin, the axle at (0.1, 0): base_link is now at (0.1, -0.1).
    assert (s.x, s.y) == pytest.approx((ax, -ax))
    assert s.vy == pytest.approx(-(2 * R / B) * ax)


def test_covariance_grows_and_stays_symmetric_psd():
    o = DiffDriveOdometry(R, B, slip_variance=1e-3)
    last = 0.0
    for k in range(200):
        o.update(0.1 * k, 0.08 * k)
        c = o.state().pose_cov
        assert np.allclose(c, c.T)
        assert np.all(np.linalg.eigvalsh(c) > -1e-15)
        assert np.trace(c) >= last
        last = np.trace(c)
    assert last > 0


def test_tracker_rejects_jumps_and_rebases_after_reset():
    cpr = 12000
    tr = EncoderTracker(cpr, max_speed=60.0)
    s, rebase = tr.update(0, 0, 0, 0, 0)
    assert rebase and s.angle_right == 0.0
    s, rebase = tr.update(10_000, 100, -100, 0, 0)
    assert not rebase and s.angle_right == pytest.approx(100 * 2 * math.pi / cpr)
    # A count jump of 1e6 in 10 ms (> 5000 rad/s) is rejected, the old baseline kept.
    assert tr.update(20_000, 1_000_100, 100, 0, 0) == (None, False)
    s, _ = tr.update(30_000, 150, -50, 0, 0)
    assert s.angle_right == pytest.approx(150 * 2 * math.pi / cpr)
    # Persistent inconsistency (counters restarted): re-based after max_rejects samples.
    results = [tr.update(40_000 + 10_000 * k, 5_000_000 + k, 5_000_000, 0, 0)
               for k in range(tr.max_rejects)]
    assert [r[0] is None for r in results] == [True] * (tr.max_rejects - 1) + [False]
    assert results[-1][1] is True


def test_tracker_handles_wrapping_counters_and_clock():
    tr = EncoderTracker(12000)
    enc = 2**31 - 50
    t = 2**32 - 15_000
    tr.update(t, _int32(enc), 0, 0, 0)
    first = None
    for _ in range(10):
        enc += 100
        t += 10_000
        s, _ = tr.update(t % 2**32, _int32(enc), 0, 0, 0)
        first = first or s
    assert s.angle_right - first.angle_right == pytest.approx(900 * 2 * math.pi / 12000)
    assert s.time - first.time == pytest.approx(0.09)


def test_clock_mapper_removes_positive_jitter():
    rng = np.random.default_rng(3)
    cm = ClockMapper(window=100)
    offset = 1234.5
    errs = []
    for k in range(500):
        t = 0.01 * k
        delay = 0.002 + rng.exponential(0.003)
        stamp = cm.update(t, t + offset + delay)
        assert stamp <= t + offset + delay
        if k > 100:
            errs.append(stamp - (t + offset))
    assert max(errs) < 0.0025 and min(errs) >= 0.002
