"""The vdc_controller node as a real process over DDS: start-up, control, bad input, safety."""

import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from node_process import NodeProcess
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParamMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vdc_mm_control.core.baselines import reduced_dynamics
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.messages import make_joint_state, make_odometry, sec_to_stamp

NAMES = ['wheel_right_joint', 'wheel_left_joint', 'arm_joint_1', 'arm_joint_2', 'arm_joint_3']
Q0 = np.array([0.3, -0.2, -0.14, -0.04, 1.8])


@pytest.mark.parametrize('params, name', [
    ({'controller_type': 'bogus'}, 'controller_type'),
    ({'lambda': [1.0, 2.0]}, 'lambda'),
    ({'control_rate': -5.0}, 'control_rate'),
    ({'body_gain': [1.0, 2.0]}, 'body_gain'),
    ({'arm_joints': ['arm_joint_1', 'no_such_joint']}, 'no_such_joint'),
])
def test_bad_parameters_exit_nonzero_naming_them(params, name):
    with NodeProcess('vdc_controller', params=params) as proc:
        rc = proc.wait(timeout=30)
    assert rc == 2, proc.output
    assert name in proc.output


def hold_trajectory(q, names=NAMES, duration=5.0):
    """Return a trajectory that holds ``q`` (stamp 0: start now)."""
    msg = JointTrajectory()
    msg.joint_names = list(names)
    for t in (0.0, duration):
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in q]
        pt.velocities = [0.0] * len(q)
        pt.accelerations = [0.0] * len(q)
        pt.time_from_start = Duration(sec=int(t), nanosec=0)
        msg.points.append(pt)
    return msg


def gravity_torque(q):
    """Return the oracle: Pinocchio's gravity torque reduced through the wheel kinematics."""
    model = RobotModel.from_urdf(default_urdf(), base='differential_drive',
                                 wheel_joints=NAMES[:2], arm_joints=NAMES[2:])
    _, h = reduced_dynamics(model, model.pin_model.createData(), np.asarray(q), np.zeros(5))
    return h, model.effort_limits


class Harness:
    """Publishes states/trajectories to the controller and collects its commands."""

    def __init__(self, probe):
        self.probe = probe
        self.wheel = probe.subscribe(Float64MultiArray, '/wheel_base_controller/commands',
                                     qos.COMMAND)
        self.arm = probe.subscribe(Float64MultiArray, '/arm_controller/commands', qos.COMMAND)
        self.diag = probe.subscribe(DiagnosticArray, '/diagnostics', qos.DIAGNOSTICS)
        self.js = probe.publisher(JointState, '/joint_states', qos.STATE_PUB)
        self.traj = probe.publisher(JointTrajectory, '/vdc_controller/joint_trajectory',
                                    qos.LATCHED)
        self.estop = probe.publisher(Bool, '/emergency_stop', qos.LATCHED)

    def state(self, t, q=Q0, qd=None, names=NAMES):
        qd = np.zeros(len(q)) if qd is None else qd
        self.js.publish(make_joint_state(names, q, qd, np.zeros(len(q)), sec_to_stamp(t)))

    def step(self, t, q=Q0, timeout=5.0):
        """Publish a state and wait for the command pair it produces; return the 5 efforts."""
        n, m = len(self.arm), len(self.wheel)
        self.state(t, q)
        assert self.probe.spin_until(lambda: len(self.arm) > n and len(self.wheel) > m,
                                     timeout), f'no command for the state at t = {t}'
        return np.array(list(self.wheel[-1].data) + list(self.arm[-1].data))

    def fresh_states(self, now, count=10, timeout=10.0):
        """
        Publish ``count`` states stamped ``now()`` 30 ms apart, more until an arm command came.

        The probe's subscription may match the controller's arm publisher late.
        """
        deadline = time.monotonic() + timeout
        k = 0
        while k < count or (not self.arm and time.monotonic() < deadline):
            self.state(now())
            self.probe.spin_for(0.03)
            k += 1
        assert self.arm, f'no arm command after {k} fresh states'

    def diag_value(self, key):
        values = self.diag_values(key)
        return values[-1] if values else None

    def diag_values(self, key):
        """Return every value published under ``key``, oldest first."""
        return [kv.value for msg in self.diag for st in msg.status for kv in st.values
                if kv.key == key]


def test_on_state_control_safety_and_bad_input(ros_node):
    params = {'control_mode': 'on_state', 'control_rate': 100.0}
    with NodeProcess('vdc_controller', params=params) as proc:
        h = Harness(ros_node)
        assert ros_node.wait_for_subscribers(h.js, 1, timeout=20), proc.output
        # Without a trajectory nothing is published in on_state mode (lockstep determinism).
        h.state(0.01)
        ros_node.spin_for(0.5)
        assert not h.arm and not h.wheel
        h.traj.publish(hold_trajectory(Q0))
        ros_node.spin_for(0.5)

        # Desired = measured at rest: the VDC torque is the gravity torque (Pinocchio oracle).
        tau = h.step(0.02)
        g, limits = gravity_torque(Q0)
        assert np.allclose(tau, np.clip(g, -limits, limits), atol=1e-9), (tau, g)
        # The same stamp again (a republished lockstep state) gives no second command.
        n = len(h.arm)
        h.state(0.02)
        ros_node.spin_for(0.4)
        assert len(h.arm) == n

        # A far target saturates at the URDF effort limits, never beyond.
        tau = h.step(0.03, q=Q0 + np.array([50.0, -50.0, 0, 2.5, -2.5]))
        assert np.all(np.abs(tau) <= limits + 1e-12) and np.any(np.abs(tau) == limits)

        # Malformed states are rejected (and counted), never used.
        n = len(h.arm)
        bad = make_joint_state(NAMES, Q0, np.zeros(5), np.zeros(5), sec_to_stamp(0.04))
        bad.position[3] = float('nan')
        h.js.publish(bad)
        short = make_joint_state(NAMES, Q0, np.zeros(4), np.zeros(5), sec_to_stamp(0.05))
        h.js.publish(short)
        ros_node.spin_for(0.5)
        assert len(h.arm) == n

        # A trajectory with unknown joint names is rejected; the old one stays active.
        h.traj.publish(hold_trajectory(Q0, names=NAMES[:4] + ['bogus']))
        ros_node.spin_for(0.3)
        tau = h.step(0.06)
        assert np.allclose(tau, np.clip(g, -limits, limits), atol=1e-9)

        # Emergency stop -> zero effort; release -> control again.
        h.estop.publish(Bool(data=True))
        ros_node.spin_for(0.3)
        assert np.all(h.step(0.07) == 0.0)
        h.estop.publish(Bool(data=False))
        ros_node.spin_for(0.3)
        assert np.allclose(h.step(0.08), np.clip(g, -limits, limits), atol=1e-9), proc.output

        # ~/enable false -> zero effort.
        res = ros_node.call(SetBool, '/vdc_controller/enable', SetBool.Request(data=False),
                            resend_every=3.0)
        assert res.success
        assert np.all(h.step(0.09) == 0.0)
        ros_node.call(SetBool, '/vdc_controller/enable', SetBool.Request(data=True),
                      resend_every=3.0)
        res = ros_node.call(Trigger, '/vdc_controller/reset_adaptation', Trigger.Request())
        assert res.success

        # A live change to an invalid value is refused with the reason; a valid one applies.
        req = SetParameters.Request()
        req.parameters = [ParamMsg(name='lambda', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0, 2.0]))]
        res = ros_node.call(SetParameters, '/vdc_controller/set_parameters', req,
                            resend_every=3.0)
        assert not res.results[0].successful and 'lambda' in res.results[0].reason
        req.parameters = [ParamMsg(name='effort_limits', value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[0.1] * 5))]
        res = ros_node.call(SetParameters, '/vdc_controller/set_parameters', req,
                            resend_every=3.0)
        assert res.results[0].successful
        tau = h.step(0.10, q=Q0 + np.array([0, 0, 0, 2.5, -2.5]))
        assert np.all(np.abs(tau) <= 0.1 + 1e-12)

        # At rest on a hold trajectory every adapted subsystem's error is 0, inside its dead
        # zone: each diagnostics period with an update says so (the others: no update).
        zone = 'adaptation dead zone'
        assert ros_node.spin_until(
            lambda: '100 % of the updates inside' in h.diag_values(zone), timeout=5.0), (
            h.diag_values(zone), proc.output)
        assert set(h.diag_values(zone)) <= {'100 % of the updates inside', 'no update'}, \
            h.diag_values(zone)

        # Both counts from the diagnostics published after the last rejection (the first
        # message with the states' count may predate the trajectory's rejection).
        assert ros_node.spin_until(
            lambda: (h.diag_value('/joint_states rejected'),
                     h.diag_value('joint_trajectory rejected')) == ('2', '1'), timeout=5.0), (
            h.diag_value('/joint_states rejected'), h.diag_value('joint_trajectory rejected'),
            proc.output)
        assert proc.stop() == 0, proc.output


def test_malformed_poses_are_refused_and_a_baseline_does_not_reset(ros_node):
    """/odom and /localization/odom without a yaw (an unset quaternion, a NaN): counted, unused."""
    with NodeProcess('vdc_controller', params={'controller_type': 'pd'}) as proc:
        h = Harness(ros_node)
        odom = ros_node.publisher(Odometry, '/odom', qos.STATE_PUB)
        world = ros_node.publisher(Odometry, '/localization/odom', qos.STATE_PUB)
        assert ros_node.wait_for_subscribers(world, 1, timeout=20), proc.output
        assert ros_node.wait_for_subscribers(odom, 1, timeout=20), proc.output
        unset = make_odometry(sec_to_stamp(0.5), 0.1, 0.0, 0.0, 0.0, 0.0)
        unset.pose.pose.orientation.w = 0.0
        nan = make_odometry(sec_to_stamp(0.6), float('nan'), 0.0, 0.0, 0.0, 0.0)
        for msg in (unset, nan):
            world.publish(msg)
        odom.publish(unset)
        assert ros_node.spin_until(
            lambda: (h.diag_value('/localization/odom rejected'), h.diag_value('/odom rejected'),
                     h.diag_value('world poses rejected')) == ('2', '1', '2'), timeout=10.0), (
            h.diag_value('/localization/odom rejected'), h.diag_value('/odom rejected'),
            proc.output)
        assert h.diag_value('/localization/odom last rejection') == 'non-finite pose'
        assert h.diag_value('world poses') == '0'
        res = ros_node.call(Trigger, '/vdc_controller/reset_adaptation', Trigger.Request())
        assert not res.success and 'does not adapt' in res.message
        assert proc.stop() == 0, proc.output


def test_timer_mode_stale_input_stops_the_wheels_and_holds_the_arm(ros_node):
    # adaptation off: the estimates stay the nominal model, whose static torque is the oracle's
    params = {'control_mode': 'timer', 'control_rate': 50.0, 'input_timeout': 0.2,
              'adaptation_enabled': False}
    with NodeProcess('vdc_controller', params=params) as proc:
        h = Harness(ros_node)
        assert ros_node.wait_for_subscribers(h.js, 1, timeout=20), proc.output
        # No states yet: zero wheel effort, and no arm command (the drivers hold the arm).
        assert ros_node.spin_until(lambda: len(h.wheel) > 3, timeout=10)
        assert all(np.all(np.array(m.data) == 0.0) for m in h.wheel)
        assert not h.arm
        h.traj.publish(hold_trajectory(Q0))
        clock = ros_node.node.get_clock()

        def now():
            return clock.now().nanoseconds * 1e-9
        h.fresh_states(now)  # fresh states: gravity compensation
        g, limits = gravity_torque(Q0)
        assert np.allclose(list(h.wheel[-1].data) + list(h.arm[-1].data),
                           np.clip(g, -limits, limits), atol=1e-6)
        q1 = Q0 + np.array([0.0, 0.0, 0.2, -0.3, 0.25])
        for _ in range(3):      # the arm pushed off the trajectory: feedback against it
            h.state(now(), q=q1)
            ros_node.spin_for(0.03)
        ros_node.spin_for(0.5)  # states stop: after input_timeout, zero wheel effort and the
        g1 = gravity_torque(q1)[0]            # arm held against gravity where it was (no feedback)
        assert np.allclose(list(h.arm[-1].data), g1[2:], atol=1e-6), proc.output
        assert np.all(np.array(h.wheel[-1].data) == 0.0)

        # a live control_rate (and input_timeout) change retimes the timers
        def rate():
            n = len(h.wheel)
            ros_node.spin_for(1.0)
            return len(h.wheel) - n
        before = rate()
        req = SetParameters.Request(parameters=[
            Parameter('control_rate', value=20.0).to_parameter_msg(),
            Parameter('input_timeout', value=0.1).to_parameter_msg()])
        res = ros_node.call(SetParameters, '/vdc_controller/set_parameters', req,
                            resend_every=3.0)
        assert all(r.successful for r in res.results), res.results
        after = rate()
        assert 40 <= before <= 55 and 15 <= after <= 23, (before, after)
        assert proc.stop() == 0, proc.output


def test_timer_mode_holds_before_a_trajectory_and_refuses_future_stamps(ros_node):
    params = {'control_mode': 'timer', 'control_rate': 50.0, 'input_timeout': 0.2}
    with NodeProcess('vdc_controller', params=params) as proc:
        h = Harness(ros_node)
        assert ros_node.wait_for_subscribers(h.js, 1, timeout=20), proc.output
        clock = ros_node.node.get_clock()

        def now():
            return clock.now().nanoseconds * 1e-9
        h.fresh_states(now)  # fresh states, no trajectory: the arm is held (gravity, no wheels)
        g, limits = gravity_torque(Q0)
        assert np.allclose(list(h.arm[-1].data), g[2:], atol=1e-6), proc.output
        assert np.all(np.array(h.wheel[-1].data) == 0.0)
        n = len(h.arm)
        q1 = Q0 + np.array([0.0, 0.0, 0.2, -0.3, 0.25])
        t_future = now() + 2.0   # a state stamped 2 s ahead: stale at once, not for 2 s
        h.state(t_future, q=q1)
        assert ros_node.spin_until(lambda: len(h.arm) > n + 2, timeout=5)
        # stale: no feedback (the hold at Q0 would push back), zero wheel effort, the arm
        # held against gravity where it is
        assert np.allclose(list(h.arm[-1].data), gravity_torque(q1)[0][2:], atol=1e-6)
        assert np.all(np.array(h.wheel[-1].data) == 0.0)
        assert ros_node.spin_until(
            lambda: any('future' in st.message for m in h.diag for st in m.status), 5.0)
        assert proc.stop() == 0, proc.output


def test_sim_time_zero_effort_when_the_clock_dies(ros_node):
    """A killed simulator stops /clock: the steady watchdog still stops the control (by wall)."""
    from rosgraph_msgs.msg import Clock
    params = {'control_mode': 'timer', 'control_rate': 50.0, 'input_timeout': 0.2,
              'use_sim_time': True}
    with NodeProcess('vdc_controller', params=params) as proc:
        h = Harness(ros_node)
        pub_clock = ros_node.publisher(Clock, '/clock', qos.CLOCK)
        assert ros_node.wait_for_subscribers(h.js, 1, timeout=20), proc.output
        assert ros_node.wait_for_subscribers(pub_clock, 1, timeout=20), proc.output
        t = 100.0
        q1 = Q0 + np.array([0.0, 0.0, 0.2, -0.3, 0.25])
        for k in range(40):      # held at the first pose, the later states pushed away from it
            pub_clock.publish(Clock(clock=sec_to_stamp(t)))
            h.state(t, q=Q0 if k < 25 else q1)
            ros_node.spin_for(0.02)
            t += 0.02
        g1 = gravity_torque(q1)[0][2:]
        holding = np.array(h.arm[-1].data)
        assert np.any(np.abs(holding) > 0.05) and not np.allclose(holding, g1, atol=1e-3), \
            proc.output                            # holding Q0 with feedback
        n = len(h.arm)
        stopped = ros_node.node.get_clock().now().nanoseconds * 1e-9  # wall (probe: no sim time)
        assert ros_node.spin_until(
            lambda: len(h.arm) > n and np.allclose(h.arm[-1].data, g1, atol=1e-6), 2.0), \
            (h.arm[-1].data, g1, proc.output)
        waited = ros_node.node.get_clock().now().nanoseconds * 1e-9 - stopped
        assert waited < 0.2 + 0.03, waited         # within input_timeout, plus delivery
        assert np.all(np.array(h.wheel[-1].data) == 0.0)   # and the wheels have zero effort
        assert proc.stop() == 0, proc.output


def test_nothing_but_zero_after_shutdown_safely():
    """Stopped in process (a container, --single-process): no command follows its zero."""
    import rclpy
    from node_process import TestNode
    from vdc_mm_control.nodes.vdc_controller import VdcControllerNode
    rclpy.init()
    try:
        node = VdcControllerNode()            # package defaults: on_state mode
        probe = TestNode(rclpy.get_default_context())
        probe.executor.add_node(node)
        h = Harness(probe)
        assert probe.wait_for_subscribers(h.js, 1, timeout=20)
        assert probe.spin_until(lambda: node.pub_arm.get_subscription_count() > 0, timeout=20)
        h.traj.publish(hold_trajectory(Q0))
        probe.spin_for(0.5)
        clock = probe.node.get_clock()
        for _ in range(5):                    # fresh states: the arm is held against gravity
            h.state(clock.now().nanoseconds * 1e-9)
            probe.spin_for(0.03)
        assert np.any(np.array(h.arm[-1].data) != 0.0)
        node.shutdown_safely()
        assert probe.spin_until(lambda: np.all(np.array(h.arm[-1].data) == 0.0), timeout=5)
        n = len(h.arm)
        for _ in range(5):                    # states keep coming: no answer any more
            h.state(clock.now().nanoseconds * 1e-9)
            probe.spin_for(0.05)
        probe.spin_for(0.3)
        assert len(h.arm) == n and np.all(np.array(h.wheel[-1].data) == 0.0)
        probe.executor.remove_node(node)
        node.destroy_node()
        probe.close()
    finally:
        rclpy.try_shutdown()
