"""
The planner on any path, from any start pose (issue 9, item 2), through the planning API.

Every trajectory is judged the way the controller follows it: ``JointTrajectorySampler`` between
the knots, the platform integrated here from the interpolated wheel angles (the oracle's own
exact arcs on small steps) and Pinocchio forward kinematics of the full URDF
(``Oracle.path_errors`` of test_planning_ik). Paths: the seed's, an L (2 m along x, then 2 m
along y), 1 m sideways, a 2 m square back to the start, a first waypoint behind the robot and
one beside it.
"""

import math
import re

import numpy as np
import pytest

from test_planning_ik import (ARM, ARM_AT_START_EE, measured_state, Oracle, P_EF, P_EI,
                              path_knots, URDF, WHEELS)
from vdc_mm_control.planning import (IkSettings, JointTrajectorySampler,
                                     MobileManipulatorKinematics, PlanningError,
                                     TrajectoryPlanner, UnreachableWaypointError)
from vdc_mm_control.planning.planner import PlannerSettings

Z = 0.42
SEED = ([P_EI, P_EF], 40.0)
L_PATH = ([P_EI, (2.14, -0.02, Z), (2.14, 1.98, Z)], 30.0)
SIDEWAYS = ([P_EI, (0.14, 0.98, Z)], 20.0)
SQUARE = ([P_EI, (2.14, -0.02, Z), (2.14, 1.98, Z), (0.14, 1.98, Z), P_EI], 60.0)
BEHIND = ([(-0.2, 0.0, 0.40), (-2.2, 0.0, Z)], 20.0)      # out of the arm's reach unturned
BESIDE = ([(0.0, 0.25, 0.40), (0.0, 2.25, Z)], 20.0)      # on the axle line, left


@pytest.fixture(scope='module')
def kin():
    return MobileManipulatorKinematics(URDF, WHEELS, ARM, 'ee_link')


@pytest.fixture(scope='module')
def oracle():
    return Oracle(URDF, WHEELS, ARM)


def to_world(pose, points):
    """Points given in the frame of a platform pose (x, y, yaw), in the world."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return [(pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1], p[2])
            for p in points]


def sampled(traj, t0, t1, n=2001):
    """Return the interpolated joint positions and rates over [t0, t1]."""
    sampler = JointTrajectorySampler(traj.times, traj.positions, traj.velocities,
                                     traj.accelerations)
    times = np.linspace(t0, t1, n)
    q, qd, _ = sampler.sample_many(times)
    return times, q, qd


# -- the trajectory starts at the measured state ---------------------------------------------
def test_the_seed_starts_at_the_measured_state_with_a_gentle_approach(kin, oracle):
    """The seed's tool starts 80 mm off P_ei: a timed arm motion, not a step of the arm."""
    meas = measured_state()
    result = TrajectoryPlanner(kin).plan(*SEED, meas, 0.02)
    traj = result.trajectory
    np.testing.assert_array_equal(traj.positions[0], meas.joints)
    start_tool = oracle.ee(meas.pose, ARM_AT_START_EE)
    assert np.linalg.norm(start_tool - np.array(P_EI)) > 0.07
    app = result.approach
    assert app is not None and app.turn == 0.0
    # duration rule: 1.875 max |dq| / approach_velocity, at least approach_min_duration,
    # rounded up to whole knot intervals
    k_a, _ = path_knots(result)
    arm_delta = traj.positions[k_a, 2:] - meas.joints[2:]
    h = traj.times[1] - traj.times[0]
    expected = math.ceil(max(1.0, 1.875 * np.abs(arm_delta).max() / 0.2) / h - 1e-9) * h
    assert result.path_start == pytest.approx(expected, abs=1e-9)
    times, q, qd = sampled(traj, 0.0, result.path_start)
    np.testing.assert_array_equal(q[:, :2], 0.0)            # the wheels do not move
    assert np.abs(qd[:, 2:]).max() <= 0.2 + 1e-9             # capped joint speed
    early = q[times <= 2.0, 2:]
    assert np.ptp(early, axis=0).max() < 0.5                 # the controller's acceptance
    path_err, drift, _, _ = oracle.path_errors(result)
    assert path_err < 1e-3 and drift == 0.0


@pytest.mark.parametrize('start_pose', [(0.0, 0.0, 0.0), (1.5, -2.0, 2.5), (-3.0, 1.0, -math.pi)])
def test_a_first_waypoint_behind_the_robot_is_reached_by_a_timed_turn(kin, oracle, start_pose):
    """Behind the robot, from any start pose: the platform turns in place over time."""
    meas = measured_state(pose=start_pose, wheels=(3.0, -1.0))
    waypoints = to_world(start_pose, BEHIND[0])
    with pytest.raises(UnreachableWaypointError) as err:   # the arm alone cannot
        TrajectoryPlanner(kin, IkSettings(start_mode='arm')).plan(
            waypoints, BEHIND[1], meas, 0.02)
    assert err.value.index == 0 and 'not reachable' in str(err.value)
    result = TrajectoryPlanner(kin).plan(waypoints, BEHIND[1], meas, 0.02)
    traj = result.trajectory
    np.testing.assert_array_equal(traj.positions[0], meas.joints)
    app = result.approach
    assert abs(app.turn) > 1.5
    # the turn is wheel motion over time: opposite, monotone, at the capped yaw rate
    k_a, _ = path_knots(result)
    wheels = traj.positions[:k_a + 1, :2] - meas.joints[:2]
    steps = np.diff(wheels, axis=0)
    direction = np.sign(wheels[-1, 0])
    assert direction != 0.0
    assert np.all(steps[:, 0] * direction >= 0.0)
    np.testing.assert_allclose(wheels[:, 0], -wheels[:, 1], atol=1e-12)
    times, q, qd = sampled(traj, 0.0, result.path_start)
    yaw_rate = oracle.r / oracle.track * (qd[:, 0] - oracle.left_sign * qd[:, 1])
    assert np.abs(yaw_rate).max() <= 0.5 + 1e-9
    assert result.path_start >= 1.875 * abs(app.turn) / 0.5 - 1e-9
    path_err, drift, _, _ = oracle.path_errors(result)
    assert path_err < 1e-3 and drift < 1e-9                  # turned about the axle midpoint


def test_a_first_waypoint_beside_the_robot(kin, oracle):
    """On the axle line the platform cannot move the tool sideways: auto turns it first."""
    pose = (0.4, 0.3, 0.7)
    meas = measured_state(pose=pose)
    result = TrajectoryPlanner(kin).plan(to_world(pose, BESIDE[0]), BESIDE[1], meas, 0.02)
    assert abs(result.approach.turn) > 0.5
    path_err, drift, _, _ = oracle.path_errors(result)
    assert path_err < 1e-3 and drift < 1e-9


def test_no_approach_when_the_tool_is_on_the_first_waypoint(kin, oracle):
    meas = measured_state()
    here = oracle.ee(meas.pose, ARM_AT_START_EE)
    result = TrajectoryPlanner(kin).plan([here, here + (1.0, 0.2, 0.05)], 10.0, meas, 0.02)
    assert result.approach is None and result.path_start == 0.0
    np.testing.assert_allclose(result.trajectory.positions[0], meas.joints, atol=1e-12)


# -- the check covers the interpolated motion -------------------------------------------------
@pytest.mark.parametrize('name, path, period', [
    ('L', L_PATH, 0.5), ('L', L_PATH, 1.0), ('square', SQUARE, 0.5), ('square', SQUARE, 1.0),
    ('sideways', SIDEWAYS, 1.0), ('seed', SEED, 1.0), ('behind', BEHIND, 1.0)])
def test_coarse_sample_periods_follow_the_path_between_knots(kin, oracle, name, path, period):
    """
    Interpolated, the trajectory stays within 1 mm at coarse knots.

    Before: 2.5 mm between knots on the L at 0.5 s (the knots assumed one arc per interval
    while the interpolated wheels do not move on arcs), and a misleading refusal at 1.0 s
    (Newton steps with the instantaneous Jacobian).
    """
    result = TrajectoryPlanner(kin).plan(*path, measured_state(), period)
    path_err, drift, _, _ = oracle.path_errors(result, sub=50)
    assert path_err < 1e-3 and drift < 1e-9
    # the planner's own check (sampler, exact arcs on <= 5 ms steps) agrees with the oracle's
    assert result.max_tool_error == pytest.approx(path_err, rel=0.1, abs=2e-6)
    print(f'\n{name} at {period} s: {path_err * 1000:.4f} mm (oracle), '
          f'{result.max_tool_error * 1000:.4f} mm (planner)')


def test_a_too_coarse_sample_period_is_refused_with_the_real_reason(kin, oracle):
    """Straight lines with tight blends at 0.5 s: the error between knots is named."""
    kwargs = {'path_shape': 'lines', 'blend_radius': 0.1}
    with pytest.raises(PlanningError) as err:
        TrajectoryPlanner(kin).plan(*L_PATH, measured_state(), 0.5, **kwargs)
    message = str(err.value)
    assert 'at sample_period 0.5 s the interpolated motion misses the path by' in message
    assert 'between knots (limit 1 mm' in message
    stated = float(re.search(r'by ([0-9.]+) mm', message).group(1)) * 1e-3
    suggested = float(re.search(r'use sample_period <= ([0-9.e-]+) s', message).group(1))
    # the reason is true: the same trajectory, accepted with a looser limit, misses by that much
    loose = TrajectoryPlanner(kin, planner_settings=PlannerSettings(tool_tolerance=1.0)).plan(
        *L_PATH, measured_state(), 0.5, **kwargs)
    path_err, _, _, _ = oracle.path_errors(loose, sub=50)
    assert path_err > 1e-3
    assert stated == pytest.approx(path_err, rel=0.05)
    # and the suggestion works
    assert suggested < 0.5
    result = TrajectoryPlanner(kin).plan(*L_PATH, measured_state(), suggested, **kwargs)
    assert oracle.path_errors(result)[0] < 1e-3


# -- timing from the waypoints ----------------------------------------------------------------
@pytest.mark.parametrize('shape', ['spline', 'lines'])
def test_waypoint_times_are_kept(kin, oracle, shape):
    """With waypoint times the tool passes each waypoint at its time; duration is ignored."""
    waypoints, _ = L_PATH
    times = [0.0, 11.0, 20.0]
    result = TrajectoryPlanner(kin).plan(waypoints, 999.0, measured_state(), 0.02,
                                         waypoint_times=times, path_shape=shape,
                                         blend_radius=0.2)
    assert result.workspace.duration == 20.0
    assert result.trajectory.duration == pytest.approx(result.path_start + 20.0)
    _, _, t, ee = oracle.path_errors(result)
    for i, ti in enumerate(times):
        k = int(np.argmin(np.abs(t - (result.path_start + ti))))
        assert abs(t[k] - result.path_start - ti) < 1e-9
        gap = np.linalg.norm(ee[k] - np.array(waypoints[i]))
        if shape == 'spline' or i in (0, len(times) - 1):
            assert gap < 1e-6
        else:   # a blended corner: then at the point of the path nearest the corner
            nearest = np.min(np.linalg.norm(ee - np.array(waypoints[i]), axis=1))
            assert 0.0 < gap < 0.2 and gap == pytest.approx(nearest, abs=1e-3)
    assert oracle.path_errors(result)[0] < 1e-3


# -- straight segments with blended corners ---------------------------------------------------
def _distance_to_legs(points, waypoints):
    w = np.asarray(waypoints, float)
    out = []
    for p in points:
        best = np.inf
        for a, b in zip(w[:-1], w[1:]):
            t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
            best = min(best, np.linalg.norm(p - a - t * (b - a)))
        out.append(best)
    return np.array(out)


@pytest.mark.parametrize('name, path', [('L', L_PATH), ('square', SQUARE)])
def test_lines_with_blends_stay_on_the_legs(kin, oracle, name, path):
    """The spline strays 0.19 m (L) / 0.35 m (square) off the legs; lines only at corners."""
    rho = 0.2
    waypoints = path[0]
    result = TrajectoryPlanner(kin).plan(*path, measured_state(), 0.02, path_shape='lines',
                                         blend_radius=rho)
    path_err, drift, t, ee = oracle.path_errors(result)
    assert path_err < 1e-3 and drift < 1e-9
    on = t >= result.path_start
    off = _distance_to_legs(ee[on], waypoints)
    corners = np.asarray(waypoints[1:-1], float)
    near = np.min(np.linalg.norm(ee[on][:, None, :] - corners[None], axis=2), axis=1)
    # outside the blend spheres on the legs (to the planner's 1 mm), inside them bounded
    assert off[near > rho + 1e-3].max() < 1e-3
    assert off.max() < 0.4 * rho
    spline = TrajectoryPlanner(kin).plan(*path, measured_state(), 0.02)
    _, _, t2, ee2 = oracle.path_errors(spline)
    assert _distance_to_legs(ee2[t2 >= spline.path_start][::10], waypoints).max() > 0.15
