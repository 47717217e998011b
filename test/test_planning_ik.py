"""
Inverse kinematics of the mobile manipulator, checked against independent oracles.

Oracles: Pinocchio forward kinematics of the full URDF model (not the planner's reduced model),
the wheel geometry parsed from the URDF XML, and the unicycle re-integrated here from the
published wheel angles (fine exact-arc steps along the interpolated trajectory, the way the
controller follows it; one arc per knot interval where only the knots matter).
"""

import os
import xml.etree.ElementTree as ET

from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pinocchio as pin
import pytest

from urdf_factory import mobile_urdf, serial_arm_urdf, write_urdf
from vdc_mm_control.planning import (IkSettings, InvalidWaypointsError, JointLimitError,
                                     JointTrajectorySampler, MobileManipulatorKinematics,
                                     ModelError, PlanningError, RobotState, TrajectoryPlanner,
                                     UnreachableWaypointError)
from vdc_mm_control.resources import default_urdf

URDF = default_urdf()
WHEELS = ['wheel_right_joint', 'wheel_left_joint']
ARM = ['arm_joint_1', 'arm_joint_2', 'arm_joint_3']
P_EI, P_EF = (0.14, -0.02, 0.4214), (7.8, -0.28, 0.4759)
ARM_AT_START_EE = np.array([-0.2450, 0.4074, 1.7356])  # EE at (0.18, -0.045, 0.3565)
ARM_AT_P_EI = np.array([-0.1419, -0.0390, 1.8009])
L_PATH = [P_EI, (1.5, -0.02, 0.42), (1.5, 1.2, 0.45)]
S_PATH = [P_EI, (1.0, 0.5, 0.40), (2.0, -0.5, 0.45), (3.0, 0.0, 0.42)]


class Oracle:
    """Independent forward kinematics of a URDF robot on a planar differential-drive base."""

    def __init__(self, path, wheels, arm, ee='ee_link'):
        self.model = pin.buildModelFromUrdf(path)
        self.data = self.model.createData()
        self.fid = self.model.getFrameId(ee)
        self.arm = arm
        self.wheels = wheels
        root = ET.parse(path).getroot()
        if wheels:
            joints = {j.get('name'): j for j in root.findall('joint')}
            xyz = [np.array(joints[w].find('origin').get('xyz').split(), float) for w in wheels]
            child = joints[wheels[0]].find('child').get('link')
            link = [lk for lk in root.findall('link') if lk.get('name') == child][0]
            self.r = float(link.find('collision/geometry/cylinder').get('radius'))
            self.track = xyz[1][1] - xyz[0][1]
            self.axle = 0.5 * (xyz[0] + xyz[1])
            self.height = self.r - self.axle[2]
            rpy = [float(v) for v in joints[wheels[1]].find('origin').get('rpy').split()]
            self.left_sign = 1.0 if rpy[0] < 0 else -1.0  # rpy -pi/2: z -> +y (rolls forward)
        else:
            self.height = 0.0

    def ee(self, pose, q_arm):
        q = pin.neutral(self.model)
        for name, value in zip(self.arm, q_arm):
            j = self.model.joints[self.model.getJointId(name)]
            if j.nq == 2:
                q[j.idx_q:j.idx_q + 2] = np.cos(value), np.sin(value)
            else:
                q[j.idx_q] = value
        pin.framesForwardKinematics(self.model, self.data, q)
        f = self.data.oMf[self.fid].translation
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.array([pose[0] + c * f[0] - s * f[1], pose[1] + s * f[0] + c * f[1],
                         self.height + f[2]])

    def _unicycle(self, pose, dphi):
        ur, ul = self.r * dphi[0], self.left_sign * self.r * dphi[1]
        ds, dth = 0.5 * (ur + ul), (ur - ul) / self.track
        return ds, dth

    def arc(self, pose, dphi):
        """Exact arc of the axle midpoint for constant wheel rates."""
        ds, dth = self._unicycle(pose, dphi)
        ax, ay = self.axle[0], self.axle[1]
        c, s = np.cos(pose[2]), np.sin(pose[2])
        px, py = pose[0] + c * ax - s * ay, pose[1] + s * ax + c * ay
        if abs(dth) > 1e-12:
            rad = ds / dth
            px += rad * (np.sin(pose[2] + dth) - np.sin(pose[2]))
            py -= rad * (np.cos(pose[2] + dth) - np.cos(pose[2]))
        else:
            px += ds * c
            py += ds * s
        th = pose[2] + dth
        c, s = np.cos(th), np.sin(th)
        return np.array([px - (c * ax - s * ay), py - (s * ax + c * ay), th])

    def replay_knots(self, traj, pose0):
        nw = len(self.wheels)
        pose = np.array(pose0, float)
        out = []
        for k in range(len(traj.times)):
            if k and nw:
                pose = self.arc(pose, traj.positions[k, :nw] - traj.positions[k - 1, :nw])
            out.append(self.ee(pose, traj.positions[k, nw:]))
        return np.array(out)

    def replay_continuous(self, traj, pose0, sub=10, poses=None):
        """Robot tracking the interpolated joint trajectory exactly (fine unicycle steps)."""
        sampler = JointTrajectorySampler(traj.times, traj.positions, traj.velocities,
                                         traj.accelerations)
        nw = len(self.wheels)
        times = np.linspace(0.0, traj.times[-1], (len(traj.times) - 1) * sub + 1)
        pose = np.array(pose0, float)
        prev = sampler.sample(0.0)[0]
        out = []
        for i, t in enumerate(times):
            q = sampler.sample(float(t))[0]
            if i and nw:
                pose = self.arc(pose, q[:nw] - prev[:nw])
            prev = q
            out.append(self.ee(pose, q[nw:]))
            if poses is not None:
                poses.append(pose.copy())
        return times, np.array(out)

    def axle_point(self, pose):
        """World position of the axle midpoint A for a base pose."""
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.array([pose[0] + c * self.axle[0] - s * self.axle[1],
                         pose[1] + s * self.axle[0] + c * self.axle[1]])

    def path_errors(self, result, sub=10):
        """
        Largest tool-point error on the path part and A's largest drift during the approach.

        The robot follows the interpolated trajectory from the measured pose (replay_continuous);
        on the path the desired point is the workspace trajectory, delayed by the approach.
        """
        poses = []
        times, ee = self.replay_continuous(result.trajectory, result.measured.pose, sub, poses)
        t_a = result.path_start
        on = times >= t_a - 1e-9
        desired = result.workspace.sample(np.maximum(times[on] - t_a, 0.0))[0]
        path_err = float(np.max(np.linalg.norm(ee[on] - desired, axis=1)))
        drift = 0.0
        if self.wheels and (~on).any():
            a = np.array([self.axle_point(p) for p, o in zip(poses, on) if not o])
            drift = float(np.max(np.linalg.norm(a - self.axle_point(result.measured.pose),
                                                axis=1)))
        return path_err, drift, times, ee


@pytest.fixture(scope='module')
def kin():
    return MobileManipulatorKinematics(URDF, WHEELS, ARM, 'ee_link')


@pytest.fixture(scope='module')
def oracle():
    return Oracle(URDF, WHEELS, ARM)


def measured_state(arm=ARM_AT_START_EE, pose=(0.0, 0.0, 0.0), wheels=(0.0, 0.0)):
    return RobotState(np.array(pose, float), np.concatenate([wheels, arm]))


def path_knots(result):
    """Index of the knot where the path starts (end of the approach) and the path's times."""
    k = int(np.argmin(np.abs(result.trajectory.times - result.path_start)))
    assert abs(result.trajectory.times[k] - result.path_start) < 1e-9
    return k, result.trajectory.times[k:] - result.path_start


# -- kinematics ------------------------------------------------------------------------------
def test_base_geometry_from_urdf(kin, oracle):
    base = kin.base
    assert base.wheel_radius == pytest.approx(oracle.r)
    assert base.track == pytest.approx(oracle.track)
    assert base.base_height == pytest.approx(oracle.height)
    assert base.axle == pytest.approx((oracle.axle[0], oracle.axle[1]))
    r, b = oracle.r, oracle.track / 2
    np.testing.assert_allclose(base.B, [[r / 2, r / 2], [r / (2 * b), -r / (2 * b)]])


def test_forward_kinematics_matches_the_brief_and_the_oracle(kin, oracle):
    # the task's two examples (given to 4 decimals)
    np.testing.assert_allclose(kin.ee_position(np.zeros(3), ARM_AT_P_EI), P_EI, atol=1e-4)
    np.testing.assert_allclose(kin.ee_position(np.zeros(3), ARM_AT_START_EE),
                               (0.18, -0.045, 0.3565), atol=1e-4)
    rng = np.random.default_rng(1)
    for _ in range(20):
        pose = rng.uniform(-2, 2, 3)
        q = rng.uniform(kin.arm_lower, kin.arm_upper)
        np.testing.assert_allclose(kin.ee_position(pose, q), oracle.ee(pose, q), atol=1e-12)


def test_jacobian_matches_finite_differences_of_the_oracle(kin, oracle):
    rng = np.random.default_rng(2)
    for _ in range(10):
        pose = rng.uniform(-2, 2, 3)
        q = rng.uniform(kin.arm_lower, kin.arm_upper)
        u = rng.normal(size=5)
        _, jac = kin.ee_jacobian(pose, q)
        h = 1e-6
        plus = oracle.ee(oracle.arc(pose, h * u[:2]), q + h * u[2:])
        minus = oracle.ee(oracle.arc(pose, -h * u[:2]), q - h * u[2:])
        np.testing.assert_allclose(jac @ u, (plus - minus) / (2 * h), atol=1e-8)


def test_arc_integration_is_exact(kin, oracle):
    rng = np.random.default_rng(4)
    for _ in range(10):
        pose = rng.uniform(-2, 2, 3)
        dphi = rng.uniform(-20, 20, 2)
        np.testing.assert_allclose(kin.base.integrate(pose, dphi), oracle.arc(pose, dphi),
                                   atol=1e-12)
        # = the limit of many small steps
        fine = pose.copy()
        for _ in range(20000):
            fine = oracle.arc(fine, dphi / 20000)
        np.testing.assert_allclose(kin.base.integrate(pose, dphi), fine, atol=1e-9)
    straight = kin.base.integrate(np.zeros(3), np.array([2.0, 2.0]))
    np.testing.assert_allclose(straight, [2.0 * oracle.r, 0.0, 0.0], atol=1e-15)


def test_integration_along_sampled_wheel_angles_is_exact_arcs(kin, oracle):
    """DiffDrive.integrate_path (the planner's check) = the oracle's arcs, step by step."""
    rng = np.random.default_rng(6)
    phi = np.cumsum(rng.uniform(-0.3, 0.3, (400, 2)), axis=0)
    pose0 = np.array([0.4, -1.2, 2.9])
    poses = kin.base.integrate_path(pose0, phi)
    pose = pose0.copy()
    for k in range(1, len(phi)):
        pose = oracle.arc(pose, phi[k] - phi[k - 1])
        np.testing.assert_allclose(poses[k], pose, atol=1e-12)


# -- start point -----------------------------------------------------------------------------
def test_start_solve_reaches_p_ei_from_the_measured_state(kin, oracle):
    planner = TrajectoryPlanner(kin)
    start = planner.ik.solve_start(measured_state(), np.array(P_EI))
    np.testing.assert_allclose(oracle.ee(start.pose, start.joints[2:]), P_EI, atol=1e-9)
    np.testing.assert_allclose(start.joints[2:], ARM_AT_P_EI, atol=2e-3)  # the brief's posture
    np.testing.assert_array_equal(start.joints[:2], 0.0)  # base fixed in 'arm' mode
    np.testing.assert_array_equal(start.pose, 0.0)


def test_start_solve_turns_the_base_when_the_arm_alone_cannot(kin, oracle):
    # a start point behind the robot, out of the arm's reach with joint 1 limited to +-2.6 rad
    target = np.array([-0.25, -0.10, 0.40])
    planner = TrajectoryPlanner(kin, IkSettings(start_mode='arm'))
    with pytest.raises(UnreachableWaypointError) as err:
        planner.ik.solve_start(measured_state(), target)
    assert err.value.index == 0
    planner = TrajectoryPlanner(kin, IkSettings(start_mode='auto'))
    start = planner.ik.solve_start(measured_state(), target)
    np.testing.assert_allclose(oracle.ee(start.pose, start.joints[2:]), target, atol=1e-9)
    np.testing.assert_allclose(start.pose[:2], 0.0, atol=1e-12)  # turned in place
    assert abs(start.pose[2]) > 0.1
    np.testing.assert_allclose(oracle.arc(np.zeros(3), start.joints[:2]), start.pose, atol=1e-12)


# -- full trajectories -----------------------------------------------------------------------
def _check_plan(result, oracle, kin, tol=1e-3, fd_rel=1e-3, sub=10):
    traj = result.trajectory
    nw = len(oracle.wheels)
    n = len(traj)
    assert traj.positions.shape == traj.velocities.shape == traj.accelerations.shape
    assert traj.positions.shape == (n, kin.n)
    # the trajectory starts at the measured state, at rest
    np.testing.assert_allclose(traj.positions[0], result.measured.joints, atol=1e-12)
    np.testing.assert_allclose(traj.velocities[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(traj.accelerations[0], 0.0, atol=1e-12)
    # followed as interpolated: the tool is on the first waypoint when the path starts, on the
    # path everywhere after, at the last waypoint at the end
    path_err, drift, times, ee = oracle.path_errors(result, sub)
    k_a, _ = path_knots(result)
    at_start = ee[int(np.argmin(np.abs(times - result.path_start)))]
    np.testing.assert_allclose(at_start, result.workspace.path.waypoints[0], atol=1e-6)
    np.testing.assert_allclose(ee[-1], result.workspace.path.waypoints[-1], atol=1e-6)
    assert path_err < tol
    assert drift < 1e-9  # the approach turns the platform in place (or does not move it)
    # rates consistent with the positions on the path (central differences, O(dt^2) + Newton)
    h = np.diff(traj.times)
    assert np.allclose(h, h[0])
    q, v, a = traj.positions[k_a:], traj.velocities[k_a:], traj.accelerations[k_a:]
    fd_v = (q[2:] - q[:-2]) / (2 * h[0])
    fd_a = (q[2:] - 2 * q[1:-1] + q[:-2]) / h[0] ** 2
    v_err = np.abs(fd_v - v[1:-1]).max()
    a_err = np.abs(fd_a - a[1:-1]).max()
    assert v_err < fd_rel * np.abs(v).max()
    assert a_err < 5 * fd_rel * np.abs(a).max() + 1e-3
    np.testing.assert_allclose(traj.velocities[[k_a, -1]], 0.0, atol=1e-6)  # path at rest
    # joint limits
    assert np.all(traj.positions[:, nw:] >= kin.arm_lower)
    assert np.all(traj.positions[:, nw:] <= kin.arm_upper)
    assert np.all(np.abs(traj.velocities) <= kin.velocity_limits)
    return path_err, drift, v_err, a_err


@pytest.mark.parametrize('name, waypoints, duration', [
    ('seed', [P_EI, P_EF], 40.0), ('L', L_PATH, 30.0), ('S', S_PATH, 30.0)])
def test_trajectory_forward_kinematics_within_1mm(kin, oracle, name, waypoints, duration):
    planner = TrajectoryPlanner(kin)
    result = planner.plan(waypoints, duration, measured_state(), 0.02)
    errs = _check_plan(result, oracle, kin)
    print(f'\n{name}: {len(result.trajectory)} knots, planned in {result.planning_time:.3f} s; '
          f'max EE error along the interpolated trajectory {errs[0]:.2e} m; FD velocity '
          f'{errs[2]:.1e}, acceleration {errs[3]:.1e}')
    if name != 'seed':
        # a path with turns: the platform really turns
        assert np.ptp(result.ik.poses[:, 2]) > 0.5


def test_platform_does_the_travelling(kin):
    result = TrajectoryPlanner(kin).plan([P_EI, P_EF], 40.0, measured_state(), 0.05)
    final = result.ik.poses[-1]
    # the base travelled ~7.6 m; the arm stays near its start (comfortable) posture
    assert final[0] > 7.0
    k_a, _ = path_knots(result)
    assert np.abs(result.trajectory.positions[k_a:, 2:] - result.start.joints[2:]).max() < 0.5


def test_plan_from_a_moved_platform(kin, oracle):
    meas = measured_state(pose=(0.3, -0.1, 0.2), wheels=(12.0, -3.0))
    result = TrajectoryPlanner(kin).plan([(0.5, -0.05, 0.40), (2.0, 1.0, 0.44)], 20.0, meas, 0.02)
    _check_plan(result, oracle, kin)
    np.testing.assert_array_equal(result.trajectory.positions[0, :2], (12.0, -3.0))


# -- failures are reported, never a silent wrong trajectory ----------------------------------
@pytest.mark.parametrize('point, words', [((3.0, 0.0, 0.80), 'maximum height'),
                                          ((3.0, 0.0, 0.02), 'minimum height')])
def test_waypoint_out_of_height_range(kin, oracle, point, words):
    planner = TrajectoryPlanner(kin)
    with pytest.raises(UnreachableWaypointError) as err:
        planner.plan([P_EI, (1.0, 0.0, 0.4), point], 20.0, measured_state(), 0.05)
    assert err.value.index == 2 and words in str(err.value)
    zmin, zmax = planner.ik.height_range()
    # oracle: the arm stretched straight up
    assert zmax == pytest.approx(stretched_up_height(oracle), abs=1e-6)


def stretched_up_height(oracle) -> float:
    """Return the tool point's height with the arm stretched straight up (the oracle's FK)."""
    return oracle.ee(np.zeros(3), np.zeros(3))[2]


def test_nan_waypoint_rejected(kin):
    with pytest.raises(InvalidWaypointsError) as err:
        TrajectoryPlanner(kin).plan([P_EI, (np.nan, 0, 0.4)], 20.0, measured_state(), 0.05)
    assert err.value.index == 1


def test_too_fast_is_a_velocity_limit_error(kin):
    with pytest.raises(JointLimitError) as err:
        TrajectoryPlanner(kin).plan([P_EI, P_EF], 2.0, measured_state(), 0.02)
    assert err.value.kind == 'velocity' and err.value.joint in WHEELS


def test_height_just_below_the_maximum_is_still_planned_or_refused_loudly(kin, oracle):
    planner = TrajectoryPlanner(kin)
    with pytest.raises(UnreachableWaypointError) as err:
        planner.plan([P_EI, (1.0, 0.0, stretched_up_height(oracle) - 5e-4)], 10.0,
                     measured_state(), 0.02)
    assert err.value.index == 1 and 'maximum height' in str(err.value)
    # 1.5 mm below the top the arm is nearly stretched (damped), and still within 1 mm
    result = planner.plan([P_EI, (1.0, 0.0, stretched_up_height(oracle) - 1.5e-3)], 10.0,
                          measured_state(), 0.02)
    _check_plan(result, oracle, kin, fd_rel=5e-3)  # fast base rotations near the singularity


def test_ik_failure_names_the_waypoint(kin):
    # a Newton budget too small for the tolerance asked: the failure path must report it
    settings = IkSettings(max_iterations=1, tolerance=1e-16, fail_tolerance=1e-15)
    with pytest.raises(UnreachableWaypointError) as err:
        TrajectoryPlanner(kin, settings).plan(S_PATH, 30.0, measured_state(), 0.02)
    assert err.value.index == 1 and 'inverse kinematics failed' in str(err.value)


def test_bad_joint_names(kin):
    with pytest.raises(ModelError, match='nope'):
        MobileManipulatorKinematics(URDF, WHEELS, ['arm_joint_1', 'nope'], 'ee_link')
    with pytest.raises(ModelError, match='chain order'):
        MobileManipulatorKinematics(URDF, WHEELS, ARM[::-1], 'ee_link')
    with pytest.raises(ModelError, match='right, left'):
        MobileManipulatorKinematics(URDF, WHEELS[::-1], ARM, 'ee_link')


# -- any serial arm, any base ----------------------------------------------------------------
def test_four_joint_arm_on_an_offset_base(tmp_path):
    """A 4-joint arm (one continuous joint), base_link off the axle, left wheel axis flipped."""
    path = write_urdf(mobile_urdf(n_arm=4, seed=5, axes=('z', 'y', 'y', 'y'),
                                  left_axis_negative=True, dynamics=False), str(tmp_path))
    arm = [f'arm_joint_{i + 1}' for i in range(4)]
    kin4 = MobileManipulatorKinematics(path, WHEELS, arm, 'arm_ee_link')
    orc = Oracle(path, WHEELS, arm, 'arm_ee_link')
    assert kin4.base.signs == (1.0, -1.0)
    assert kin4.base.base_height == pytest.approx(orc.height)
    q0 = np.array([0.1, 0.5, 0.8, 0.6])
    meas = RobotState(np.zeros(3), np.concatenate([[0.0, 0.0], q0]))
    p0 = orc.ee(np.zeros(3), q0)
    waypoints = [p0 + (0.02, 0.01, 0.01), p0 + (1.0, 0.5, 0.0), p0 + (2.0, -0.3, 0.03)]
    result = TrajectoryPlanner(kin4).plan(waypoints, 25.0, meas, 0.02)
    assert result.trajectory.names == WHEELS + arm
    path_err, drift, _, _ = orc.path_errors(result)
    assert path_err < 1e-3 and drift < 1e-9


def test_fixed_base_arm(tmp_path):
    path = write_urdf(serial_arm_urdf(n=5, seed=2, payload=False), str(tmp_path))
    arm = [f'arm_joint_{i + 1}' for i in range(5)]
    kin5 = MobileManipulatorKinematics(path, [], arm, 'arm_ee_link')
    orc = Oracle(path, [], arm, 'arm_ee_link')
    rng = np.random.default_rng(0)
    q0 = rng.uniform(-1.0, 1.0, 5)
    meas = RobotState(np.zeros(3), q0)
    p0 = orc.ee(np.zeros(3), q0)
    waypoints = [p0 + (0.01, 0.0, 0.0), p0 + (0.05, 0.03, -0.02), p0 + (0.02, 0.06, 0.0)]
    result = TrajectoryPlanner(kin5).plan(waypoints, 10.0, meas, 0.02)
    assert result.trajectory.names == arm
    np.testing.assert_allclose(result.trajectory.positions[0], q0, atol=1e-12)
    k_a, t_path = path_knots(result)
    knots = orc.replay_knots(result.trajectory, meas.pose)[k_a:]
    desired = result.workspace.sample(t_path)[0]
    assert np.linalg.norm(knots - desired, axis=1).max() < 1e-6
    far = p0 + (5.0, 0.0, 0.0)
    with pytest.raises(UnreachableWaypointError) as err:
        TrajectoryPlanner(kin5).plan([waypoints[0], far], 10.0, meas, 0.02)
    assert err.value.index == 1 and 'reach' in str(err.value)
    assert os.path.exists(path)


def test_random_waypoints_planned_within_1mm_or_refused(kin, oracle):
    """
    Never a silent wrong trajectory: either FK follows the path or a PlanningError says why.

    Random waypoints (derandomised: the same 12 examples every run, so that both outcomes are
    known to be exercised, not one of them vacuously).
    """
    outcomes = []

    @settings(max_examples=12, deadline=None, derandomize=True, database=None)
    @given(st.lists(st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.2, 0.55)),
                    min_size=1, max_size=3),
           st.floats(8.0, 30.0))
    def check(points, duration):
        waypoints = [P_EI] + [tuple(p) for p in points]
        assume(np.min(np.linalg.norm(np.diff(waypoints, axis=0), axis=1)) > 0.3)
        try:
            result = TrajectoryPlanner(kin).plan(waypoints, duration, measured_state(), 0.05)
        except PlanningError as exc:
            # or the check of the interpolated motion refuses the sample period with its reason
            # (e.g. P_ei, (0, 1, 0.5), (0, 0, 0.5) in 8 s: 4.7 mm between knots at 0.05 s)
            assert isinstance(exc, (InvalidWaypointsError, UnreachableWaypointError,
                                    JointLimitError)) or (
                'between knots' in str(exc) and 'use sample_period <=' in str(exc)), exc
            if isinstance(exc, UnreachableWaypointError):
                assert 1 <= exc.index < len(waypoints)
            outcomes.append('refused')
            return
        traj = result.trajectory
        path_err, drift, _, _ = oracle.path_errors(result, sub=4)
        assert path_err < 1e-3 and drift < 1e-9
        desired = result.workspace.sample(path_knots(result)[1])[0]
        assert np.all(traj.positions[:, 2:] >= kin.arm_lower)
        assert np.all(traj.positions[:, 2:] <= kin.arm_upper)
        assert np.all(np.abs(traj.velocities) <= kin.velocity_limits)
        zmin, zmax = TrajectoryPlanner(kin).ik.height_range()
        assert np.all((desired[:, 2] > zmin) & (desired[:, 2] < zmax))
        outcomes.append('planned')

    check()
    assert outcomes.count('planned') >= 3 and 'refused' in outcomes, outcomes
