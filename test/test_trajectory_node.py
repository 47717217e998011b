"""
trajectory_node over real DDS: a real node process, a real rclpy probe node in the test.

The probe publishes a fake measured state (JointState + Odometry), receives the joint trajectory
(transient local: a subscriber created afterwards still gets it) and checks it with Pinocchio
forward kinematics of the full URDF, the platform pose integrated from the interpolated wheel
angles the way the controller follows them (Oracle.replay_continuous of test_planning_ik).
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from node_process import NodeProcess
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from test_planning_ik import ARM, ARM_AT_START_EE, Oracle, P_EF, P_EI, URDF, WHEELS
from trajectory_msgs.msg import JointTrajectory

from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.messages import make_joint_state, make_odometry, sec_to_stamp

STAMP = 12.5           # s, the stamp of the fake measured state
POSE = (0.0, 0.0, 0.0)  # the seed: platform at the origin


class Knots:
    """A received JointTrajectory as arrays (wheels first as published)."""

    def __init__(self, msg):
        self.names = list(msg.joint_names)
        self.times = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                               for p in msg.points])
        self.positions = np.array([p.positions for p in msg.points])
        self.velocities = np.array([p.velocities for p in msg.points])
        self.accelerations = np.array([p.accelerations for p in msg.points])


def _publish_state(probe, pubs, wheels=(0.0, 0.0), stamp=STAMP):
    js_pub, odom_pub = pubs
    st = sec_to_stamp(stamp)
    names = WHEELS + ARM
    q = list(wheels) + list(ARM_AT_START_EE)
    js_pub.publish(make_joint_state(names, q, [0.0] * 5, [0.0] * 5, st))
    odom_pub.publish(make_odometry(st, POSE[0], POSE[1], POSE[2], 0.0, 0.0))


def distinct(bucket):
    """Distinct trajectories (DDS may deliver a latched sample again to a matching reader)."""
    out, seen = [], set()
    for m in bucket:
        key = (stamp_of(m), len(m.points), tuple(m.points[0].positions),
               tuple(m.points[-1].positions))
        if key not in seen:
            seen.add(key)
            out.append(m)
    return out


def _wait(probe, bucket, count, pubs=None, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and len(distinct(bucket)) < count:
        if pubs is not None:
            _publish_state(probe, pubs)
        probe.spin_for(0.1)
    return len(distinct(bucket)) >= count


@pytest.fixture(scope='module')
def oracle():
    return Oracle(URDF, WHEELS, ARM)


def test_trajectory_over_dds(ros_node, oracle):
    probe = ros_node
    pubs = (probe.publisher(JointState, '/joint_states', qos.STATE_PUB),
            probe.publisher(Odometry, '/odom', qos.STATE_PUB))
    diags = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
    with NodeProcess('trajectory_node', params={'duration': 40.0, 'sample_period': 0.05},
                     params_files=['config/trajectory_node.yaml']) as node:
        early = probe.subscribe(JointTrajectory, '/vdc_controller/joint_trajectory', qos.LATCHED)
        assert _wait(probe, early, 1, pubs), node.output
        # a late-joining subscriber still gets the latched trajectory and path
        late = probe.subscribe(JointTrajectory, '/vdc_controller/joint_trajectory', qos.LATCHED)
        paths = probe.subscribe(Path, '/trajectory_node/desired_path', qos.LATCHED)
        assert probe.spin_until(lambda: late and paths, 10.0), node.output
        msg = late[0]
        assert stamp_of(msg) == pytest.approx(STAMP, abs=1e-9)
        traj = Knots(msg)
        assert traj.names == WHEELS + ARM
        n = len(traj.times)
        # an approach from the measured state (the seed's tool is 80 mm off P_ei), then 40 s
        approach = traj.times[-1] - 40.0
        assert n == round(traj.times[-1] / 0.05) + 1 and 1.0 <= approach < 10.0
        for arr in (traj.positions, traj.velocities, traj.accelerations):
            assert arr.shape == (n, 5)
        # the first point is the measured state
        np.testing.assert_allclose(traj.positions[0], [0.0, 0.0] + list(ARM_AT_START_EE))
        times, ee = replay(oracle, traj)
        assert passes(ee, P_EI) and passes(ee[-1:], P_EF)
        path = paths[0]
        assert path.header.frame_id == 'odom' and len(path.poses) == n
        desired = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                            for p in path.poses])
        assert np.linalg.norm(ee[::4] - desired, axis=1).max() < 1e-3

        # a Path message triggers a re-plan from the latest measured state
        new = [(0.18, -0.03, 0.40), (0.8, 0.3, 0.42), (1.5, 0.0, 0.44)]
        for _ in range(10):
            _publish_state(probe, pubs, wheels=(4.0, 4.0))
            probe.spin_for(0.05)
        path_pub = probe.publisher(Path, '/trajectory_node/path', qos.COMMAND)
        assert probe.wait_for_subscribers(path_pub)
        path_pub.publish(make_path(new))
        assert _wait(probe, early, 2), node.output
        replanned = Knots(distinct(early)[1])
        np.testing.assert_allclose(replanned.positions[0, :2], 4.0)
        # the fake odometry says the base is at the origin although the wheels moved
        _, ee = replay(oracle, replanned)
        assert passes(ee, new[0]) and passes(ee[-1:], new[-1])

        # the ~/replan service re-plans the waypoints parameter
        res = probe.call(Trigger, '/trajectory_node/replan', Trigger.Request(), timeout=30.0)
        assert res.success, res.message
        assert _wait(probe, early, 3), node.output
        assert passes(replay(oracle, Knots(distinct(early)[2]))[1], P_EI)

        # a live change of the waypoints re-plans; an invalid one is refused, naming it
        live = [0.16, -0.03, 0.41, 1.2, 0.2, 0.43]
        res = _set(probe, 'waypoints', live)
        assert res.successful, res.reason
        assert _wait(probe, early, 4), node.output
        _, ee = replay(oracle, Knots(distinct(early)[3]))
        assert passes(ee, live[:3]) and passes(ee[-1:], live[3:])
        for bad in ([0.1, 0.2, 0.3, 0.4], [0.1, 0.2, 0.3, 0.1, 0.2, 0.3]):
            res = _set(probe, 'waypoints', bad)
            assert not res.successful and 'waypoints' in res.reason
        probe.spin_for(0.5)
        assert len(distinct(early)) == 4

        # unreachable waypoints: a clear error, on /diagnostics too, and nothing published
        diags.clear()
        path_pub.publish(make_path([(0.18, -0.03, 0.40), (1.0, 0.0, 0.95)]))
        assert probe.spin_until(lambda: _diag_error(diags), 10.0), node.output
        probe.spin_for(1.0)
        assert len(distinct(early)) == 4
        assert 'waypoint 1' in node.output and 'unreachable' in node.output
        message = _diag_error(diags)
        assert 'waypoint 1' in message and 'maximum height' in message
        path_pub.publish(make_path([(0.18, -0.03, 0.40), (float('nan'), 0.0, 0.4)]))
        probe.spin_for(1.0)
        assert len(distinct(early)) == 4 and 'NaN' in node.output

        # malformed measured states are rejected, counted on /diagnostics, never planned from
        bad_js = make_joint_state(WHEELS + ARM, [0.0] * 5, [0.0] * 5, [0.0] * 5,
                                  sec_to_stamp(STAMP))
        bad_js.position = [0.0, 0.0, float('nan'), 0.0, 0.0]
        pubs[0].publish(bad_js)
        probe.spin_for(0.3)  # the state subscription is best effort, depth 1
        short = make_joint_state(WHEELS + ARM, [0.0] * 4, [0.0] * 5, [0.0] * 5,
                                 sec_to_stamp(STAMP))
        pubs[0].publish(short)
        probe.spin_for(0.3)
        pubs[1].publish(make_odometry(sec_to_stamp(STAMP), float('inf'), 0.0, 0.0, 0.0, 0.0))
        probe.spin_for(0.3)
        unset = make_odometry(sec_to_stamp(STAMP), 0.0, 0.0, 0.0, 0.0, 0.0)
        unset.pose.pose.orientation.w = 0.0     # an unset quaternion: no yaw, not yaw 0
        pubs[1].publish(unset)
        diags.clear()
        assert probe.spin_until(lambda: _rejections(diags) == (2, 2), 10.0), _rejections(diags)
        assert 'unit quaternion' in _inputs(diags)['odom last rejection']
        assert 'rejected message' in node.output
        assert node.stop() == 0


def _inputs(diags) -> dict:
    """Key-values of the latest 'trajectory_node: inputs' diagnostics status ({} if none)."""
    for arr in reversed(diags):
        for st in arr.status:
            if st.name == 'trajectory_node: inputs':
                return {v.key: v.value for v in st.values}
    return {}


def _rejections(diags):
    kv = _inputs(diags)
    return (int(kv['joint_states rejected']), int(kv['odom rejected'])) if kv else None


def _set(probe, name, value):
    req = SetParameters.Request()
    req.parameters = [Parameter(name, value=value).to_parameter_msg()]
    return probe.call(SetParameters, '/trajectory_node/set_parameters', req,
                      timeout=30.0).results[0]


def replay(oracle, traj, pose=POSE, sub=4):
    """Tool points of the trajectory followed as interpolated, from the measured pose."""
    return oracle.replay_continuous(traj, pose, sub)


def passes(ee, point, tol=1e-6):
    """Whether the replayed tool passes through ``point``."""
    return float(np.min(np.linalg.norm(ee - np.asarray(point), axis=1))) < tol


def stamp_of(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def make_path(points, stamps=None):
    msg = Path()
    msg.header.frame_id = 'odom'
    for i, p in enumerate(points):
        ps = PoseStamped()
        ps.header.frame_id = 'odom'
        if stamps is not None:
            ps.header.stamp = sec_to_stamp(stamps[i])
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = p
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    return msg


def _diag_error(diags):
    for arr in diags:
        for st in arr.status:
            if st.name == 'trajectory_node: planning' and st.level == DiagnosticStatus.ERROR:
                return st.message
    return ''


@pytest.mark.parametrize('value, words', [
    ('[0.1, 0.2, 0.3, 0.4]', 'at least 6'),
    ('[0.1, 0.2, 0.3, 0.4, 0.5, 0.4, 0.1]', 'multiple of 3'),
    ('[0.14, -0.02, 0.4214, 7.8, -0.28, .nan]', 'finite'),
    ('[0.14, -0.02, 0.4214, 0.14, -0.02, 0.4214]', 'coincides'),
    ('[0.14, -0.02, 0.4214, 1.0, 0.0, 0.95]', 'outside the heights'),
])
def test_bad_waypoints_exit_non_zero_naming_the_parameter(value, words):
    node = NodeProcess('trajectory_node', extra_args=[], params=None)
    node.args += ['-p', f'waypoints:={value}']
    with node:
        rc = node.wait(timeout=30.0)
    assert rc != 0
    assert "parameter 'waypoints'" in node.output and words in node.output, node.output
