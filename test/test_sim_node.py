"""The pybullet_sim node over real DDS: topics, lockstep protocol, bad commands, e-stop, exit."""

import copy
import math
import os

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from node_process import NodeProcess
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.messages import stamp_to_sec

pytestmark = pytest.mark.timeout(120)

NAMES = ['wheel_right_joint', 'wheel_left_joint', 'arm_joint_1', 'arm_joint_2', 'arm_joint_3']
PERIOD = 0.01


def sim(**params):
    base = {'control_period': PERIOD, 'lockstep_timeout': 0.1}
    base.update(params)
    return NodeProcess('pybullet_sim', params=base)


class Probe:
    """Subscribes to everything the sim publishes and plays the controller."""

    def __init__(self, node):
        self.n = node
        self.js = node.subscribe(JointState, '/joint_states')
        self.odom = node.subscribe(Odometry, '/odom')
        self.truth = node.subscribe(Odometry, '/ground_truth/odom')
        self.ee = node.subscribe(PointStamped, '/ground_truth/end_effector')
        self.clock = node.subscribe(Clock, '/clock', qos.CLOCK)
        self.diag = node.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        self.wheel = node.publisher(Float64MultiArray, '/wheel_base_controller/commands')
        self.arm = node.publisher(Float64MultiArray, '/arm_controller/commands')
        self.estop = node.publisher(Bool, '/emergency_stop', qos.LATCHED)

    def connected(self, proc):
        ok = self.n.spin_until(lambda: len(self.js) > 0 and self.wheel.get_subscription_count()
                               and self.arm.get_subscription_count(), timeout=30.0)
        assert ok, proc.output

    def send(self, wheel, arm):
        self.wheel.publish(Float64MultiArray(data=[float(x) for x in wheel]))
        self.arm.publish(Float64MultiArray(data=[float(x) for x in arm]))

    def next_state(self, after: float, timeout=10.0) -> JointState:
        """Wait for a joint state with a stamp later than ``after``."""
        def newer():
            return self.js and stamp_to_sec(self.js[-1].header.stamp) > after + 1e-12
        assert self.n.spin_until(newer, timeout), f'no state after t={after}'
        return self.js[-1]

    def step(self, wheel, arm) -> JointState:
        t = stamp_to_sec(self.js[-1].header.stamp)
        self.send(wheel, arm)
        return self.next_state(t)

    def status(self, suffix):
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name.endswith(suffix):
                    return st
        return None


@pytest.mark.parametrize('serialized', [True, False])
def test_topics_types_names_and_clock(ros_node, serialized):
    p = Probe(ros_node)
    with sim(serialized_publish=serialized, initial_base_pose=[0.5, -0.25, 0.3]) as proc:
        p.connected(proc)
        assert ros_node.spin_until(lambda: p.odom and p.truth and p.clock and p.diag and p.ee,
                                   15.0)
        ee = p.ee[-1]
        assert ee.header.frame_id == 'world'
        # straight-up arm on base_link: 0.11 + 0.14 + 0.15 + 0.15 m above it (URDF joint origins)
        assert (ee.point.x, ee.point.y, ee.point.z) == pytest.approx((0.5, -0.25, 0.6), abs=1e-9)
        js = p.js[-1]
        assert list(js.name) == NAMES
        assert len(js.position) == len(js.velocity) == len(js.effort) == 5
        assert stamp_to_sec(js.header.stamp) == 0.0
        assert p.odom[-1].header.frame_id == 'odom'
        assert p.odom[-1].child_frame_id == 'base_link'
        assert p.truth[-1].child_frame_id == 'base_link'
        truth, odom = p.truth[-1], p.odom[-1]
        assert truth.header.frame_id == 'world'
        assert (truth.pose.pose.position.x, truth.pose.pose.position.y,
                truth.pose.pose.position.z) == pytest.approx((0.5, -0.25, 0.05), abs=1e-9)
        assert (truth.pose.pose.orientation.z, truth.pose.pose.orientation.w) == pytest.approx(
            (math.sin(0.15), math.cos(0.15)), abs=1e-9)
        assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (0.5, -0.25)
        assert (odom.pose.pose.orientation.z, odom.pose.pose.orientation.w) == pytest.approx(
            (math.sin(0.15), math.cos(0.15)), abs=1e-12)
        assert odom.pose.covariance[0] > 0.0           # make_odometry's covariances
        names = {st.name for st in p.diag[-1].status}
        assert {'pybullet_sim: simulation', 'pybullet_sim: commands'} <= names
        s = p.step([0.2, 0.2], [0.0, 0.0, 0.0])
        assert stamp_to_sec(s.header.stamp) == pytest.approx(PERIOD, abs=1e-9)
        assert ros_node.spin_until(
            lambda: stamp_to_sec(p.clock[-1].clock) == pytest.approx(PERIOD), 5.0)
        assert ros_node.spin_until(
            lambda: stamp_to_sec(p.odom[-1].header.stamp) == pytest.approx(PERIOD), 5.0)
        np.testing.assert_allclose(s.effort, [0.2, 0.2, 0.0, 0.0, 0.0])
        assert proc.stop() == 0


@pytest.mark.parametrize('loop,executor', [('waitset', 'single'), ('waitset', 'events'),
                                           ('executor', 'single'), ('executor', 'events')])
def test_lockstep_waits_republishes_and_advances_one_period_per_pair(ros_node, loop, executor):
    p = Probe(ros_node)
    with sim(initial_joint_positions=[0.0, 0.0, 0.2, 0.3, 0.4], executor=executor,
             lockstep_loop=loop) as proc:
        p.connected(proc)
        # no commands: the same state again and again, same stamp, same values
        assert ros_node.spin_until(lambda: len(p.js) >= 4, 10.0)
        first = p.js[0]
        for js in p.js:
            assert stamp_to_sec(js.header.stamp) == 0.0
            assert list(js.position) == list(first.position)
        # half a pair does not advance time
        p.arm.publish(Float64MultiArray(data=[0.0, 0.1, 0.0]))
        n = len(p.js)
        assert ros_node.spin_until(lambda: len(p.js) >= n + 2, 10.0)
        assert all(stamp_to_sec(js.header.stamp) == 0.0 for js in p.js)
        # the other half completes it: exactly one period
        p.wheel.publish(Float64MultiArray(data=[0.0, 0.0]))
        s = p.next_state(0.0)
        assert stamp_to_sec(s.header.stamp) == pytest.approx(PERIOD, abs=1e-9)
        np.testing.assert_allclose(s.effort, [0.0, 0.0, 0.0, 0.1, 0.0])
        stamps = [stamp_to_sec(s.header.stamp)]
        for _ in range(10):
            stamps.append(stamp_to_sec(p.step([0.1, -0.1], [0.0, 0.1, 0.0]).header.stamp))
        np.testing.assert_allclose(np.diff(stamps), PERIOD, atol=1e-9)
        assert proc.stop() == 0


def test_bad_commands_are_rejected_reported_and_never_applied(ros_node):
    p = Probe(ros_node)
    with sim() as proc:
        p.connected(proc)
        # (commands are depth 1: give the sim time to take each one)
        p.wheel.publish(Float64MultiArray(data=[1.0, 1.0, 1.0]))     # wrong length
        p.arm.publish(Float64MultiArray(data=[0.0, math.nan, 0.0]))   # NaN
        ros_node.spin_for(0.3)
        p.arm.publish(Float64MultiArray(data=[math.inf, 0.0, 0.0]))   # inf
        ros_node.spin_for(0.3)
        assert all(stamp_to_sec(js.header.stamp) == 0.0 for js in p.js)   # nothing applied

        def reported():
            st = p.status('commands')
            if st is None:
                return False
            values = {kv.key: kv.value for kv in st.values}
            return (values.get('/wheel_base_controller/commands rejected') == '1'
                    and values.get('/arm_controller/commands rejected') == '2')
        assert ros_node.spin_until(reported, 10.0), [a.status for a in p.diag[-2:]]
        assert p.status('commands').level == DiagnosticStatus.WARN
        assert 'rejected message' in proc.output
        s = p.step([0.1, 0.1], [0.0, 9.0, 0.0])     # valid; arm 2 beyond its 6 N·m limit
        np.testing.assert_allclose(s.effort, [0.1, 0.1, 0.0, 6.0, 0.0])
        assert proc.stop() == 0


def test_emergency_stop_zeroes_efforts_until_released(ros_node):
    p = Probe(ros_node)
    with sim() as proc:
        p.connected(proc)
        p.estop.publish(Bool(data=True))
        assert proc.wait_for_output('emergency stop ENGAGED', 10.0), proc.output
        for _ in range(3):
            s = p.step([0.5, 0.5], [1.0, 1.0, 1.0])
            assert list(s.effort) == [0.0] * 5
        p.estop.publish(Bool(data=False))
        assert proc.wait_for_output('emergency stop released', 10.0), proc.output
        s = p.step([0.5, 0.5], [1.0, 1.0, 1.0])
        np.testing.assert_allclose(s.effort, [0.5, 0.5, 1.0, 1.0, 1.0])
        assert proc.stop() == 0


def _pd_run(ros_context, name, steps=60, **params):
    from node_process import TestNode
    node = TestNode(ros_context, name)
    try:
        return _pd_steps(node, steps, params)
    finally:
        node.close()


def _pd_steps(ros_node, steps, params):
    p = Probe(ros_node)
    out = []
    with sim(sensor_quantization=True, payload_mass=0.3, **params) as proc:
        p.connected(proc)
        s = p.js[-1]
        for _ in range(steps):
            q = np.array(s.position)
            qd = np.array(s.velocity)
            arm = 3.0 * (np.array([0.5, 0.4, 0.3]) - q[2:]) - 0.2 * qd[2:]
            s = p.step([0.3 - 0.2 * qd[0], 0.2 - 0.2 * qd[1]], arm)
            out.append(list(s.position) + list(s.velocity) + list(s.effort))
        t = stamp_to_sec(s.header.stamp)
        assert ros_node.spin_until(lambda: stamp_to_sec(p.truth[-1].header.stamp) == t, 5.0)
        out.append([p.truth[-1].pose.pose.position.x, p.truth[-1].pose.pose.position.y])
        assert proc.stop() == 0
    return out


def test_lockstep_runs_are_bit_identical(ros_context):
    a = _pd_run(ros_context, 'probe_a')
    b = _pd_run(ros_context, 'probe_b', executor='events', lockstep_loop='executor')
    assert abs(a[-1][0]) > 0.001       # the robot moved
    assert a == b                      # also across executors and loop variants


@pytest.mark.parametrize('executor', ['single', 'events'])
def test_real_time_mode_times_out_stale_commands(ros_node, executor):
    p = Probe(ros_node)
    with sim(lockstep=False, command_timeout=0.2, executor=executor) as proc:
        p.connected(proc)
        p.send([0.3, 0.3], [0.0, 0.5, 0.0])
        assert ros_node.spin_until(lambda: list(p.js[-1].effort) == [0.3, 0.3, 0.0, 0.5, 0.0],
                                   5.0), proc.output
        # no new command: after command_timeout the efforts drop to zero
        assert ros_node.spin_until(lambda: list(p.js[-1].effort) == [0.0] * 5, 5.0)
        t0 = stamp_to_sec(p.js[-1].header.stamp)
        assert ros_node.spin_until(lambda: stamp_to_sec(p.js[-1].header.stamp) > t0 + 0.1, 5.0)
        assert proc.stop() == 0


def test_a_second_joint_states_publisher_is_an_error(ros_node):
    p = Probe(ros_node)
    with sim() as first, sim() as second:
        p.connected(first)

        def flagged():
            st = p.status('simulation')
            return st is not None and st.level == DiagnosticStatus.ERROR and \
                'other node(s) publish /joint_states' in st.message
        assert ros_node.spin_until(flagged, 30.0), [a.status for a in p.diag[-2:]]
        text = 'other publisher(s) of /joint_states'   # logged by whichever sim saw it first
        assert ros_node.spin_until(
            lambda: text in first.output + second.output, 10.0), first.output + second.output
        assert first.stop() == 0 and second.stop() == 0


@pytest.mark.parametrize('params,name', [
    ({'control_period': 0.0015}, 'control_period'),
    ({'initial_joint_positions': [0.0, 0.0, 0.0]}, 'initial_joint_positions'),
    ({'initial_joint_positions': [0.0, 0.0, 0.0, 3.0, 0.0]}, 'initial_joint_positions'),
    ({'arm_joints': ['arm_joint_1', 'bogus']}, 'arm_joints'),
    ({'robot_description_file': '/nonexistent.urdf'}, 'robot_description_file'),
    ({'payload_mass': -1.0}, 'payload_mass'),
    ({'joints': ['arm_joint_1']}, 'joints'),
    pytest.param({'gui': True}, 'gui', marks=pytest.mark.skipif(
        bool(os.environ.get('DISPLAY')), reason='a display is available')),
])
def test_bad_parameters_fail_at_start_naming_the_parameter(params, name):
    proc = NodeProcess('pybullet_sim', params=params).start()
    rc = proc.wait(timeout=30.0)
    assert rc == 2, proc.output
    assert f"parameter '{name}'" in proc.output


def test_serialized_templates_round_trip_any_values():
    from rclpy.serialization import deserialize_message

    from vdc_mm_control.nodes.pybullet_sim import _CdrTemplate, _set_path, PybulletSim
    from vdc_mm_control.ros_common.messages import make_odometry, sec_to_stamp
    rng = np.random.default_rng(3)
    js = JointState(name=NAMES, position=[0.0] * 5, velocity=[0.0] * 5, effort=[0.0] * 5)
    cases = [(make_odometry(sec_to_stamp(0.0), 0, 0, 0, 0, 0), PybulletSim._ODOM_FIELDS),
             (Odometry(), PybulletSim._TRUTH_FIELDS),
             (js, [f'{a}[{i}]' for a in ('position', 'velocity', 'effort') for i in range(5)])]
    for proto, fields in cases:
        tpl = _CdrTemplate(proto, fields)
        assert tpl.ok
        for _ in range(20):
            values = (rng.normal(size=len(fields)) * 10.0 ** rng.integers(-8, 8)).tolist()
            sec, nsec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
            expected = copy.deepcopy(proto)
            for path, value in zip(fields, values):
                _set_path(expected, path, value)
            expected.header.stamp.sec, expected.header.stamp.nanosec = sec, nsec
            got = deserialize_message(tpl.pack(sec, nsec, values), type(proto))
            assert got == expected
