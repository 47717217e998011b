"""Workspace paths and quintic time scaling (vdc_mm_control.planning.paths)."""

from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pytest

from vdc_mm_control.planning.errors import InvalidWaypointsError
from vdc_mm_control.planning.paths import quintic_scaling, WaypointPath, WorkspaceTrajectory

SEED = [[0.14, -0.02, 0.4214], [7.8, -0.28, 0.4759]]
S_PATH = [[0.14, -0.02, 0.42], [1.0, 0.5, 0.40], [2.0, -0.5, 0.45], [3.0, 0.0, 0.42]]


def test_two_points_give_the_straight_segment():
    path = WaypointPath(SEED)
    a, b = np.array(SEED)
    assert path.length == pytest.approx(np.linalg.norm(b - a), rel=1e-12)
    s = np.linspace(0.0, path.length, 101)
    p, tan, curv = path.evaluate(s)
    expected = a + np.outer(s / path.length, b - a)
    np.testing.assert_allclose(p, expected, atol=1e-12)
    np.testing.assert_allclose(tan, np.tile((b - a) / path.length, (101, 1)), atol=1e-12)
    np.testing.assert_allclose(curv, 0.0, atol=1e-12)


def test_spline_passes_through_waypoints_and_is_arc_length_parametrised():
    path = WaypointPath(S_PATH)
    np.testing.assert_allclose(path.evaluate(path.waypoint_s)[0], S_PATH, atol=1e-12)
    s = np.linspace(0.0, path.length, 20001)
    p, tan, curv = path.evaluate(s)
    ds = s[1] - s[0]
    # finite differences of the points: unit speed, tangent and curvature consistent
    dp = np.gradient(p, ds, axis=0)
    ddp = np.gradient(dp, ds, axis=0)
    np.testing.assert_allclose(np.linalg.norm(dp[1:-1], axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(dp[1:-1], tan[1:-1], atol=1e-6)
    np.testing.assert_allclose(ddp[2:-2], curv[2:-2], atol=1e-4 * np.abs(curv).max() + 1e-6)
    # the polyline through the points is a lower bound of the length
    chord = np.linalg.norm(np.diff(S_PATH, axis=0), axis=1).sum()
    assert chord < path.length < 1.5 * chord


def test_quintic_scaling_rests_at_both_ends():
    sig, dsig, ddsig = quintic_scaling(np.array([0.0, 40.0]), 40.0)
    np.testing.assert_allclose(sig, [0.0, 1.0])
    np.testing.assert_allclose(dsig, 0.0, atol=1e-15)
    np.testing.assert_allclose(ddsig, 0.0, atol=1e-15)
    t = np.linspace(0.0, 40.0, 40001)
    sig, dsig, ddsig = quintic_scaling(t, 40.0)
    h = t[1] - t[0]
    np.testing.assert_allclose(np.gradient(sig, h)[1:-1], dsig[1:-1], atol=1e-8)
    np.testing.assert_allclose(np.gradient(dsig, h)[1:-1], ddsig[1:-1], atol=1e-8)
    assert np.all(np.diff(sig) >= 0.0)
    assert dsig.max() == pytest.approx(1.875 / 40.0, rel=1e-6)  # 15/8 of the mean speed


@pytest.mark.parametrize('waypoints, duration', [(SEED, 40.0), (S_PATH, 30.0)])
def test_trajectory_velocity_and_acceleration_match_positions(waypoints, duration):
    traj = WorkspaceTrajectory.from_waypoints(waypoints, duration)
    t = np.linspace(0.0, duration, 30001)
    p, v, a = traj.sample(t)
    h = t[1] - t[0]
    np.testing.assert_allclose(p[0], waypoints[0], atol=1e-12)
    np.testing.assert_allclose(p[-1], waypoints[-1], atol=1e-12)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-12)
    vmax, amax = np.abs(v).max(), np.abs(a).max()
    np.testing.assert_allclose(np.gradient(p, h, axis=0)[1:-1], v[1:-1], atol=1e-6 * vmax)
    np.testing.assert_allclose(np.gradient(v, h, axis=0)[1:-1], a[1:-1], atol=1e-3 * amax)
    # scalar sampling agrees with array sampling
    ps, vs, as_ = traj.sample(float(t[1234]))
    np.testing.assert_allclose(ps, p[1234])
    np.testing.assert_allclose(vs, v[1234])
    np.testing.assert_allclose(as_, a[1234])


def test_heading_to_names_the_next_waypoint():
    traj = WorkspaceTrajectory.from_waypoints(S_PATH, 30.0)
    path = traj.path
    assert path.heading_to(0.0) == 1
    assert path.heading_to(0.5 * (path.waypoint_s[1] + path.waypoint_s[2])) == 2
    assert path.heading_to(path.length) == 3
    assert traj.heading_to(30.0) == 3


@pytest.mark.parametrize('waypoints, index, words', [
    ([0.1, 0.2, 0.3, 0.4], None, 'multiple of 3'),
    ([[0.1, 0.2, 0.3]], None, 'at least 2'),
    ([[0.1, 0.2, 0.3], [np.nan, 0.0, 0.4]], 1, 'NaN'),
    ([[0.1, 0.2, 0.3], [1.0, np.inf, 0.4]], 1, 'NaN or infinite'),
    ([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3], [1.0, 0.0, 0.4]], 1, 'coincides'),
    ('abc', None, 'not numeric'),
])
def test_malformed_waypoints_are_rejected(waypoints, index, words):
    with pytest.raises(InvalidWaypointsError) as err:
        WaypointPath(waypoints)
    assert err.value.index == index
    assert words in str(err.value)


def test_reversal_is_rejected():
    with pytest.raises(InvalidWaypointsError) as err:
        WaypointPath([[0.0, 0.0, 0.4], [1.0, 0.0, 0.4], [0.5, 0.0, 0.4]])
    assert err.value.index == 1 and 'turns back' in str(err.value)


def test_duration_must_be_positive():
    with pytest.raises(ValueError, match='duration'):
        WorkspaceTrajectory.from_waypoints(SEED, 0.0)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-3.0, 3.0)] * 3), min_size=2, max_size=6))
def test_random_waypoints_interpolated(points):
    pts = np.array(points)
    assume(np.min(np.linalg.norm(np.diff(pts, axis=0), axis=1)) > 1e-2)
    try:
        path = WaypointPath(pts)
    except InvalidWaypointsError as exc:
        assert 'turns back' in str(exc)  # a reversal: oracle below
        chords = np.diff(pts, axis=0)
        cos = (chords[1:] * chords[:-1]).sum(axis=1) / (
            np.linalg.norm(chords[1:], axis=1) * np.linalg.norm(chords[:-1], axis=1))
        assert cos.min() < 0.0  # some waypoint turns back by more than 90 degrees
        return
    np.testing.assert_allclose(path.evaluate(path.waypoint_s)[0], pts, atol=1e-9)
    s = np.linspace(0.0, path.length, 5001)
    p = path.evaluate(s)[0]
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    # arc length: chords of a fine, evenly spaced subdivision are shorter than the arcs and
    # add up to the length
    assert np.all(seg <= s[1] - s[0] + 1e-9)
    assert seg.sum() == pytest.approx(path.length, rel=1e-4)
