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

from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.messages import stamp_to_sec
import yaml

pytestmark = pytest.mark.timeout(120)

NAMES = ['wheel_right_joint', 'wheel_left_joint', 'arm_joint_1', 'arm_joint_2', 'arm_joint_3']
with open(default_urdf()[:-len('.urdf')] + '.actuators.yaml') as _f:
    ACTUATORS = yaml.safe_load(_f)
PERIOD = 0.01


def sim(**params):
    # the protocol tests want the command's effect in the very next state: ideal loop timing
    # (this robot's latencies and sample rates: test_sim_robot.py, test_loop_timing.py)
    base = {'control_period': PERIOD, 'lockstep_timeout': 0.1, 'loop_timing': 'ideal'}
    base.update(params)
    return NodeProcess('pybullet_sim', params=base)


class Probe:
    """Subscribes to everything the sim publishes and plays the controller."""

    def __init__(self, node):
        self.n = node
        # the sim publishes one JointState per driver group (wheels, then the arm); ``js`` holds
        # the merged state, one entry per arm message, with the newest wheel message (both
        # stamped alike with ideal loop timing; in real time with this robot's timing the wheels
        # are published at every other arm message, as their drivers do)
        self.groups = []
        self.js = []
        node.node.create_subscription(JointState, '/joint_states', self._on_js, qos.STATE_PUB)
        self.odom = node.subscribe(Odometry, '/odom')
        self.truth = node.subscribe(Odometry, '/ground_truth/odom')
        self.ee = node.subscribe(PointStamped, '/ground_truth/end_effector')
        self.clock = node.subscribe(Clock, '/clock', qos.CLOCK)
        self.diag = node.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        self.wheel = node.publisher(Float64MultiArray, '/wheel_base_controller/commands')
        self.arm = node.publisher(Float64MultiArray, '/arm_controller/commands')
        self.estop = node.publisher(Bool, '/emergency_stop', qos.LATCHED)

    def _on_js(self, msg):
        self.groups.append(msg)
        if 'arm_joint_1' not in msg.name:
            return
        parts = [msg]
        wheels = next((m for m in reversed(self.groups) if 'arm_joint_1' not in m.name), None)
        if wheels is not None:
            parts.insert(0, wheels)
        merged = JointState(header=msg.header)
        merged.name = [n for part in parts for n in part.name]
        for field in ('position', 'velocity', 'effort'):
            setattr(merged, field, [x for part in parts for x in getattr(part, field)])
        self.js.append(merged)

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
    # ideal actuators: the published effort is the command (checked below)
    with sim(serialized_publish=serialized, initial_base_pose=[0.5, -0.25, 0.3],
             ideal_actuators=True) as proc:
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
             lockstep_loop=loop, ideal_actuators=True) as proc:   # effort = command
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
        # effort = the delivered motor torque (actuator models, default): arm 2 clamped to
        # 6 N·m -> goal current min(6 / k_c, I_max) = I_max, delivered k_t * I_max at rest
        mx = ACTUATORS['actuator_types']['dynamixel_mx64']
        amps = round(mx['current_limit'] / mx['current_resolution']) * mx['current_resolution']
        assert s.effort[3] == pytest.approx(mx['torque_constant'] * amps, rel=1e-9)
        assert s.effort[2] == 0.0 and s.effort[4] == 0.0
        # wheels: the MCU current loop rises towards 0.1 / k_c A within the period
        wheel = ACTUATORS['actuator_types']['wheel_gearmotor_30to1']
        full = wheel['torque_constant'] * 0.1 / wheel['command_torque_constant']
        assert 0.3 * full < s.effort[0] < 1.02 * full
        assert proc.stop() == 0


def test_emergency_stop_zeroes_efforts_until_released(ros_node):
    p = Probe(ros_node)
    with sim(ideal_actuators=True) as proc:      # ideal: effort = the command, exactly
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
    # ideal actuators: the published effort is the applied command itself
    with sim(lockstep=False, command_timeout=0.2, executor=executor, ideal_actuators=True,
             on_command_timeout='zero') as proc:
        p.connected(proc)
        p.send([0.3, 0.3], [0.0, 0.5, 0.0])
        assert ros_node.spin_until(lambda: list(p.js[-1].effort) == [0.3, 0.3, 0.0, 0.5, 0.0],
                                   5.0), proc.output
        # no new command: after command_timeout the efforts drop to zero
        assert ros_node.spin_until(lambda: list(p.js[-1].effort) == [0.0] * 5, 5.0)
        t0 = stamp_to_sec(p.js[-1].header.stamp)
        assert ros_node.spin_until(lambda: stamp_to_sec(p.js[-1].header.stamp) > t0 + 0.1, 5.0)
        assert proc.stop() == 0
    # the default, as the arm driver: the servos hold the arm themselves, the wheels get zero
    bent = [0.0, 0.0, 0.3, 0.8, 1.2]
    with sim(lockstep=False, command_timeout=0.2, executor=executor,
             initial_joint_positions=bent) as proc:
        p.connected(proc)
        assert ros_node.spin_until(lambda: len(p.js) > 60, 10.0)     # > 0.6 s, no command
        q = np.array(p.js[-1].position)
        assert np.all(np.abs(q[2:] - bent[2:]) < 0.02), q             # held, not fallen
        # wheels: no current (what the current loop still delivers decays within microseconds)
        assert np.all(np.abs(p.js[-1].effort[:2]) < 1e-3) and np.any(p.js[-1].effort[2:])
        assert ros_node.spin_until(
            lambda: (p.status('simulation') is not None and 'held by its servos'
                     in p.status('simulation').message), 5.0)
        assert proc.stop() == 0


def test_real_time_steps_and_publishes_at_the_drivers_bus_rates(ros_node):
    """
    Real time with this robot's timing: a tick per arm bus cycle (5 ms), as the drivers run.

    Each group's /joint_states once per sample (arm 5 ms, wheels 10 ms, as their drivers
    publish), /clock once per control period; a command is handed to the physics at the next
    tick, not at the next control period (test/test_loop_timing.py has the exact timing).
    """
    p = Probe(ros_node)
    with sim(lockstep=False, loop_timing='robot', control_period=0.015) as proc:
        p.connected(proc)
        n0 = len(p.groups)
        assert ros_node.spin_until(lambda: len(p.groups) > n0 + 150, 10.0)
        stamps = {g: [stamp_to_sec(m.header.stamp) for m in p.groups[n0:]
                      if (m.name[0] == 'arm_joint_1') == (g == 'arm')] for g in ('arm', 'wheel')}
        for group, period in (('arm', 0.005), ('wheel', 0.010)):
            steps = np.round(np.diff(stamps[group]) / period, 6)
            # best effort QoS may drop one now and then: every step a whole number of periods,
            # nearly all of them one, no sample twice
            assert np.all(steps >= 1) and np.all(steps == np.round(steps)), (group, steps)
            assert np.mean(steps == 1) > 0.9, (group, steps)
        # /clock (and the ground truth) once per control period, as in lockstep
        clocks = np.round(np.diff([stamp_to_sec(c.clock) for c in p.clock[-50:]]) / 0.015, 6)
        assert np.all(clocks >= 1) and np.mean(clocks == 1) > 0.9, clocks
        assert ros_node.spin_until(
            lambda: (p.status('simulation') is not None
                     and any(v.key == 'real_time_tick_s' and float(v.value) == 0.005
                             for v in p.status('simulation').values)), 5.0)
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
    ({'actuator_file': '/nonexistent.actuators.yaml'}, 'actuator_file'),
    ({'actuator_file': 'BAD_RESISTANCE'}, 'actuator_file'),
    pytest.param({'gui': True}, 'gui', marks=pytest.mark.skipif(
        bool(os.environ.get('DISPLAY')), reason='a display is available')),
])
def test_bad_parameters_fail_at_start_naming_the_parameter(params, name, tmp_path):
    if params.get('actuator_file') == 'BAD_RESISTANCE':
        bad = copy.deepcopy(ACTUATORS)
        bad['actuator_types']['dynamixel_mx64']['resistance'] = -2.0
        path = tmp_path / 'bad.actuators.yaml'
        path.write_text(yaml.safe_dump(bad))
        params = {'actuator_file': str(path)}
    proc = NodeProcess('pybullet_sim', params=params).start()
    rc = proc.wait(timeout=30.0)
    assert rc == 2, proc.output
    assert f"parameter '{name}'" in proc.output
    if 'actuator_file' in params and 'nonexistent' not in params['actuator_file']:
        assert 'actuator_types.dynamixel_mx64.resistance' in proc.output


def test_state_messages_are_the_same_serialised_or_not():
    """The CDR templates hold the values of the message objects, for every topic."""
    from rclpy.serialization import deserialize_message

    from vdc_mm_control.ros_common.sim_messages import StateMessages
    from vdc_mm_control.sim.localization import LocalizationSettings
    from vdc_mm_control.sim.pybullet_robot import PybulletRobot, SimConfig
    frames = ('odom', 'world', 'base_link')
    fast, plain = (StateMessages(NAMES, 2, frames, serialized=x) for x in (True, False))
    assert fast.serialized and not plain.serialized and fast.topics == plain.topics
    with PybulletRobot(SimConfig(default_urdf(), localization=LocalizationSettings())) as r:
        for k in range(8):
            s = r.step([0.2, 0.1, 0.3 * math.sin(k), 0.5, -0.2])
            for a, b in zip(fast.build(s), plain.build(s)):
                if isinstance(a, bytes):   # (CDR padding bytes may differ: compare values)
                    assert deserialize_message(a, type(b)) == b
                else:
                    assert a == b


def test_built_joint_states_keep_their_own_stamps():
    """A message kept after the next build (a queue, a recorder) still has its own stamp."""
    from vdc_mm_control.ros_common.sim_messages import StateMessages
    from vdc_mm_control.sim.pybullet_robot import PybulletRobot, SimConfig
    plain = StateMessages(NAMES, 2, ('odom', 'world', 'base_link'), serialized=False)
    with PybulletRobot(SimConfig(default_urdf())) as r:
        kept = [[m for m in plain.build(r.step([0.0] * 5)) if isinstance(m, JointState)]
                for _ in range(3)]
    stamps = [[m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]
              for msgs in kept]
    assert stamps[0][0] < stamps[1][0] < stamps[2][0], stamps


def test_serialized_templates_round_trip_any_values():
    from rclpy.serialization import deserialize_message

    from vdc_mm_control.ros_common.messages import make_odometry, sec_to_stamp
    from vdc_mm_control.ros_common.sim_messages import (CdrTemplate, ODOM_FIELDS, set_path,
                                                        TRUTH_FIELDS)
    rng = np.random.default_rng(3)
    js = JointState(name=NAMES, position=[0.0] * 5, velocity=[0.0] * 5, effort=[0.0] * 5)
    cases = [(make_odometry(sec_to_stamp(0.0), 0, 0, 0, 0, 0), ODOM_FIELDS),
             (Odometry(), TRUTH_FIELDS),
             (js, [f'{a}[{i}]' for a in ('position', 'velocity', 'effort') for i in range(5)])]
    for proto, fields in cases:
        tpl = CdrTemplate(proto, fields)
        assert tpl.ok
        for _ in range(20):
            values = (rng.normal(size=len(fields)) * 10.0 ** rng.integers(-8, 8)).tolist()
            sec, nsec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
            expected = copy.deepcopy(proto)
            for path, value in zip(fields, values):
                set_path(expected, path, value)
            expected.header.stamp.sec, expected.header.stamp.nanosec = sec, nsec
            got = deserialize_message(tpl.pack(sec, nsec, values), type(proto))
            assert got == expected


def test_robot_loop_timing_publishes_each_driver_group_at_its_sample_time(ros_node):
    """One JointState per driver group, stamped with its sample time (as the drivers do)."""
    p = Probe(ros_node)
    with sim(loop_timing='robot', control_period=0.015) as proc:
        p.connected(proc)
        for _ in range(4):
            p.step([0.0, 0.0], [0.0, 0.0, 0.0])
        t = stamp_to_sec(p.clock[-1].clock)
        assert t == pytest.approx(0.06)
        arm = [m for m in p.groups if 'arm_joint_1' in m.name][-1]
        wheels = [m for m in p.groups if 'wheel_right_joint' in m.name][-1]
        assert list(arm.name) == NAMES[2:] and list(wheels.name) == NAMES[:2]
        # arm: bus cycle 5 ms, 2 ms latency; wheels: telemetry 10 ms, 4 ms latency
        assert stamp_to_sec(arm.header.stamp) == pytest.approx(0.055)
        assert stamp_to_sec(wheels.header.stamp) == pytest.approx(0.05)
        assert ros_node.spin_until(
            lambda: p.odom and stamp_to_sec(p.odom[-1].header.stamp) == pytest.approx(0.05), 5.0)
        assert proc.stop() == 0
