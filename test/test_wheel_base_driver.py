"""
The real wheel_base_driver node (subprocess) against the MCU emulator on a pty (real pyserial).

The emulator runs in the test process, so the tests read its true state (wheel angles, the
robot's planar pose, the MCU mode) and compare the driver's /joint_states and /odom with it.
The test plays the controller: it publishes wheel torques on /wheel_base_controller/commands.
"""

import math
import pathlib
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from node_process import NodeProcess
import numpy as np
import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from vdc_mm_control.core.actuators import pwm_ripple
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.messages import quaternion_to_yaw, stamp_to_sec
from vdc_mm_control.wheel_base import protocol as p
from vdc_mm_control.wheel_base.emulator import WheelBaseEmulator
from vdc_mm_control.wheel_base.plant import BasePlant

CONFIG = pathlib.Path(__file__).resolve().parent.parent / 'config' / 'wheel_base_driver.yaml'


@pytest.fixture
def emu(tmp_path):
    # MCU clock and encoder counters start just below their wrap points.
    e = WheelBaseEmulator(str(tmp_path / 'ttyBASE'), time_offset_us=2**32 - 2_000_000,
                          encoder_offset=2**31 - 5000, seed=1).start()
    yield e
    e.stop()


class Bench:
    """The probe node's view of the driver."""

    def __init__(self, ros_node, emu) -> None:
        self.n = ros_node
        self.emu = emu
        self.js = ros_node.subscribe(JointState, '/joint_states')
        self.odom = ros_node.subscribe(Odometry, '/odom')
        self.diag = ros_node.subscribe(DiagnosticArray, '/diagnostics')
        self.cmd = ros_node.publisher(Float64MultiArray, '/wheel_base_controller/commands')
        self.estop = ros_node.publisher(Bool, '/emergency_stop', qos.LATCHED)

    def start(self, **params) -> NodeProcess:
        node = NodeProcess('wheel_base_driver', params_files=[str(CONFIG)],
                           params={'port': self.emu.port, **params}).start()
        try:
            assert self.n.spin_until(lambda: len(self.js) > 3 and len(self.odom) > 3, 20.0), \
                node.output
            assert self.n.wait_for_subscribers(self.cmd)
        except BaseException:
            node.stop()
            raise
        return node

    def send(self, efforts) -> None:
        self.cmd.publish(Float64MultiArray(data=[float(e) for e in efforts]))

    def drive(self, seconds: float, torque_fn, period: float = 0.02) -> None:
        """Publish torque_fn(t, joint_state) every period for seconds."""
        t0 = time.monotonic()
        next_t = t0
        while True:
            now = time.monotonic()
            if now - t0 >= seconds:
                return
            if now >= next_t:
                self.send(torque_fn(now - t0, self.js[-1] if self.js else None))
                next_t += period
            self.n.executor.spin_once(timeout_sec=max(0.0, min(0.005, next_t - now)))

    def drive_until(self, pred, torque_fn, timeout: float = 5.0) -> bool:
        """Drive with torque_fn until pred() holds (checked every period); return pred()."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            if pred():
                return True
            self.drive(0.05, torque_fn)
        return pred()

    def diag_values(self, task: str) -> dict:
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name == f'wheel_base_driver: {task}':
                    values = {kv.key: kv.value for kv in st.values}
                    values.update(_level=st.level, _message=st.message)
                    return values
        return {}

    def set_param(self, name: str, value):
        """Set a parameter of the driver through its service; return the SetParametersResult."""
        req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        return self.n.call(SetParameters, '/wheel_base_driver/set_parameters', req,
                           timeout=5.0).results[0]

    def fresh_diag(self, task: str, timeout: float = 3.0) -> dict:
        n = len(self.diag)
        assert self.n.spin_until(lambda: len(self.diag) > n, timeout)
        return self.diag_values(task)


def speed_controller(profile, gain: float = 0.03, friction: float = 0.02):
    """Return a torque law tracking wheel speeds profile(t) -> (w_right, w_left)."""
    def law(t, js):
        want = profile(t)
        have = js.velocity if js is not None else (0.0, 0.0)
        return [gain * (w - h) + friction * math.copysign(1.0, w) * (abs(w) > 0.1)
                for w, h in zip(want, have)]
    return law


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def odom_pose(msg: Odometry):
    q = msg.pose.pose.orientation
    return msg.pose.pose.position.x, msg.pose.pose.position.y, quaternion_to_yaw(
        q.x, q.y, q.z, q.w)


def wait_stationary(bench: Bench, timeout: float = 4.0) -> None:
    assert bench.n.spin_until(
        lambda: max(abs(w) for w in bench.emu.snapshot()['wheel_omega']) < 1e-3, timeout)
    bench.n.spin_for(0.2)  # the last telemetry of the stationary robot reaches /odom


def test_torque_gives_model_motion_and_every_stop_path(ros_node, emu):
    b = Bench(ros_node, emu)
    node = b.start()
    try:
        tau = 0.06  # N m per wheel: ~6 rad/s after 1 s, far from voltage saturation
        true_amps = []         # the emulator's armature currents (its ground truth)

        def push(t, js):
            if t > 0.3:
                true_amps.append(emu.snapshot()['current'])
            return [tau, tau]
        b.drive(1.2, push)
        assert emu.snapshot()['mode'] == p.Mode.CURRENT
        samples = [m for m in b.js if abs(m.effort[0] - tau) < 0.01 and m.velocity[0] > 0.3]
        assert len(samples) > 50
        # Efforts come from the measured current: within two ADC steps of the command.
        k = emu.motor.torque_constant
        assert all(abs(m.effort[0] - tau) <= 2 * 0.0098 * k for m in samples[5:])
        # Expected motion between two samples from the emulator's motor model (closed form of
        # J dw/dt = tau - tc - b w with J = Jw + m r^2 / 2 for equal torques on both wheels).
        a, z = samples[3], samples[-3]
        dt = stamp_to_sec(z.header.stamp) - stamp_to_sec(a.header.stamp)
        m = emu.motor
        j = BasePlant(emu.motor, emu.base).straight_inertia
        # The loop holds its reading at the setpoint: the true current is lower by the reading's
        # bias (the mean of the ripple at the 4 conversion phases, at the mid-interval duty),
        # within the reading's rounding (half an ADC step at most, plus the firmware's 1 mA).
        sp = tau / m.torque_constant
        w_mid = 0.5 * (a.velocity[0] + z.velocity[0])
        vbat = emu.base.battery_voltage
        duty = (m.resistance * sp + m.ke * m.gear_ratio * w_mid) / vbat
        bias = sum(pwm_ripple(duty, (k + 0.5) / m.current_samples, vbat, m.inductance,
                              m.pwm_frequency)
                   for k in range(m.current_samples)) / m.current_samples
        held = np.mean(true_amps, axis=0)
        assert np.all(np.abs(held - (sp - bias)) <= 0.5 * m.current_sense_resolution + 5e-4), \
            (held, sp, bias)
        decay = math.exp(-m.viscous_friction * dt / j)
        for i in (0, 1):
            # the motion the mechanical model gives for the torque the current really makes
            w_inf = (m.torque_constant * held[i] - m.coulomb_friction) / m.viscous_friction
            w0 = a.velocity[i]
            assert z.velocity[i] == pytest.approx(w_inf + (w0 - w_inf) * decay, rel=0.03)
            dphi = w_inf * dt + (w0 - w_inf) * j / m.viscous_friction * (1 - decay)
            assert z.position[i] - a.position[i] == pytest.approx(dphi, rel=0.03)
        # Straight line: /odom x advanced by r * dphi, heading unchanged.
        assert abs(odom_pose(b.odom[-1])[2]) < 0.01

        # Host-side command timeout: commands stop, the driver disables (not the MCU watchdog).
        b.n.spin_until(lambda: emu.snapshot()['mode'] == p.Mode.DISABLED, 2.0)
        snap = emu.snapshot()
        assert snap['mode'] == p.Mode.DISABLED and not snap['watchdog_tripped']
        wait_stationary(b)
        assert abs(b.js[-1].velocity[0]) < 0.05
        assert 'command timeout' in b.fresh_diag('commands')['_message']

        # Malformed commands are rejected and counted; they never enable the motors.
        for bad in ([0.1], [math.nan, 0.0], [0.1, math.inf, 0.0]):
            b.send(bad)
            b.n.spin_for(0.05)
        assert int(b.fresh_diag('commands')['wheel commands rejected']) == 3
        assert emu.snapshot()['mode'] == p.Mode.DISABLED

        # Emergency stop: disables while commands keep coming; released, commands drive again.
        push = (lambda t, js: [0.05, 0.05])
        mode = (lambda m: lambda: emu.snapshot()['mode'] == m)
        assert b.drive_until(mode(p.Mode.CURRENT), push)
        b.estop.publish(Bool(data=True))
        assert b.drive_until(mode(p.Mode.DISABLED), push)
        b.drive(0.5, push)  # commands keep coming: still disabled
        assert emu.snapshot()['mode'] == p.Mode.DISABLED
        assert b.fresh_diag('commands')['emergency stop'] == 'True'
        b.estop.publish(Bool(data=False))
        assert b.drive_until(mode(p.Mode.CURRENT), push)

        # Live parameter changes: a valid one reaches the MCU without stopping the wheels, an
        # invalid one is refused with the parameter's name.
        res = b.set_param('current_limit', 1.5)
        assert res.successful
        assert b.drive_until(lambda: emu.snapshot()['current_limit_ma'] == 1500, push)
        assert emu.snapshot()['mode'] == p.Mode.CURRENT
        res = b.set_param('watchdog_timeout', 0.01)
        assert not res.successful and 'watchdog_timeout' in res.reason
        res = b.set_param('telemetry_timeout', 0.012)
        assert not res.successful and 'telemetry_timeout' in res.reason
        assert emu.snapshot()['watchdog_ms'] == 250

        # Ctrl-C while driving: clean exit and motors disabled by the driver (no watchdog).
        rc = node.stop()
        assert rc == 0, node.output
        snap = emu.snapshot()
        assert snap['mode'] == p.Mode.DISABLED and not snap['watchdog_tripped']
    finally:
        node.stop()


def test_odometry_matches_true_pose_over_a_long_drive(ros_node, emu):
    b = Bench(ros_node, emu)
    angles0 = emu.snapshot()['wheel_angle']
    node = b.start()
    try:
        js0 = b.js[-1]
        x0 = odom_pose(b.odom[-1])

        def profile(t):  # ~19 s: straight, left arc, straight, right arc, spin, reverse arc
            for end, speeds in ((3, (8, 8)), (7, (9, 4)), (9, (8, 8)), (13, (4, 9)),
                                (15, (5, -5)), (18.5, (-6, -3))):
                if t < end:
                    return speeds
            return (0.0, 0.0)
        b.drive(19.0, speed_controller(profile))
        wait_stationary(b)
        truth = emu.true_pose()
        x, y, yaw = odom_pose(b.odom[-1])
        hist = emu.history()
        path = sum(math.hypot(h1[1] - h0[1], h1[2] - h0[2]) for h0, h1 in zip(hist, hist[1:]))
        assert path > 4.0  # metres driven by the axle midpoint
        print(f'path {path:.2f} m, odom error {math.hypot(x - truth[0], y - truth[1]):.4f} m, '
              f'{wrap(yaw - truth[2]):.5f} rad')
        assert abs(truth[2]) > 1.0 and math.hypot(*truth[:2]) > 0.5  # it really turned
        # Tolerance: the emulator's true pose integrates 1 ms steps, the driver 10 ms exact arcs
        # of quantised counts (0.52 mrad); without slip the difference is a few mm at most
        # (measured: < 0.1 mm and < 1e-4 rad after 5 m).
        assert math.hypot(x - truth[0], y - truth[1]) < 0.005
        assert abs(wrap(yaw - truth[2])) < 0.002
        assert x0 == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
        # Joint angles follow the true wheel angles to within one count, across the int32 wrap.
        angles1 = emu.snapshot()['wheel_angle']
        count = 2 * math.pi / emu.motor.counts_per_rev
        for i in (0, 1):
            moved = b.js[-1].position[i] - js0.position[i]
            assert moved == pytest.approx(angles1[i] - angles0[i], abs=2 * count)
        # Covariance: propagated, positive, grown with the distance.
        cov = b.odom[-1].pose.covariance
        assert cov[0] > 0 and cov[7] > 0 and cov[35] > 0 and cov[0] > b.odom[5].pose.covariance[0]
        # Stamps are monotonic (taken from the MCU clock, across its uint32 wrap).
        stamps = [stamp_to_sec(m.header.stamp) for m in b.odom]
        assert all(t1 > t0 for t0, t1 in zip(stamps, stamps[1:]))
    finally:
        assert node.stop() == 0


def test_corrupted_link_and_replug(ros_node, emu):
    b = Bench(ros_node, emu)
    node = b.start()
    try:
        # ~7 % of telemetry frames and ~2 % of commands damaged, plus drops and line noise.
        emu.set_faults(corrupt_rate=0.002, rx_corrupt_rate=0.002, garbage_rate=0.05,
                       drop_rate=0.02, truncate_rate=0.01)

        def profile(t):
            if t < 2.5:
                return (8, 5)
            if t < 6.0:
                return (7, 7)  # straight: the replug happens here
            return (4, 8)
        law = speed_controller(profile)
        b.drive(3.5, law)
        emu.unplug()
        b.drive(0.6, law)
        emu.replug()
        b.drive(2.0, law)
        # A CRC-valid frame with absurd counts (a firmware glitch): rejected, never integrated.
        # On a clean line: with the faults on, a truncated frame or line noise before it can
        # take the forged frame down with it (one CRC error more, nothing left to reject).
        emu.clear_faults()
        b.drive(0.3, law)
        emu.inject(emu.forged_telemetry(1_000_000))
        b.drive(2.0, law)
        wait_stationary(b, 6.0)
        assert node.running(), node.output
        link = b.fresh_diag('link')
        motors = b.diag_values('motors')
        assert int(link['crc_errors']) + int(link['cobs_errors']) > 0
        assert int(link['garbage_bytes']) > 0 and int(link['frames_lost']) > 0
        assert int(link['reconnects']) >= 1 and link['connected'] == 'True'
        assert int(motors['watchdog trips']) >= 1  # the MCU stopped itself while unplugged
        assert int(b.diag_values('odometry')['rejected samples']) >= 1
        truth = emu.true_pose()
        x, y, yaw = odom_pose(b.odom[-1])
        print(f'odom error {math.hypot(x - truth[0], y - truth[1]):.4f} m, '
              f'{wrap(yaw - truth[2]):.5f} rad; link {link}')
        # Lost frames only lengthen the integration arcs; the outage (straight driving, then
        # braking) is one arc. No slip in the emulator, so the match stays within a cm.
        assert math.hypot(x - truth[0], y - truth[1]) < 0.01
        assert abs(wrap(yaw - truth[2])) < 0.005
        # Never a jump: consecutive odometry poses are at most one outage's travel apart.
        steps = [math.hypot(odom_pose(m1)[0] - odom_pose(m0)[0],
                            odom_pose(m1)[1] - odom_pose(m0)[1])
                 for m0, m1 in zip(b.odom, b.odom[1:])]
        assert max(steps) < 0.5
        # After the replug the robot is driven again.
        assert max(abs(v) for m in b.js[-300:] for v in m.velocity) > 1.0
    finally:
        assert node.stop() == 0


def test_mcu_watchdog_stops_wheels_when_the_host_dies(ros_node, emu):
    b = Bench(ros_node, emu)
    node = b.start()
    try:
        b.drive(0.5, lambda t, js: [0.05, 0.04])
        assert b.drive_until(lambda: emu.snapshot()['mode'] == p.Mode.CURRENT,
                             lambda t, js: [0.05, 0.04]), (node.output, b.diag_values('commands'))
    finally:
        node.stop(sig=signal.SIGKILL)  # no shutdown handler runs
    t0 = time.monotonic()
    while not emu.snapshot()['watchdog_tripped'] and time.monotonic() - t0 < 2.0:
        time.sleep(0.01)
    snap = emu.snapshot()
    assert snap['watchdog_tripped'] and snap['mode'] == p.Mode.DISABLED
    t0 = time.monotonic()
    while max(abs(w) for w in emu.snapshot()['wheel_omega']) > 1e-3 and \
            time.monotonic() - t0 < 4.0:
        time.sleep(0.05)
    assert max(abs(w) for w in emu.snapshot()['wheel_omega']) <= 1e-3


def test_mcu_reset_is_detected_without_an_odometry_jump(ros_node, emu):
    b = Bench(ros_node, emu)
    node = b.start()
    try:
        b.drive(1.5, speed_controller(lambda t: (6, 3)))
        wait_stationary(b)
        before = odom_pose(b.odom[-1])
        angles = list(b.js[-1].position)
        assert min(angles) > 1e6  # the MCU's count, started near 2**31 by the fixture
        emu.reset_mcu()  # counters restart at 0, MCU unconfigured and disabled
        n = len(b.odom)
        assert b.n.spin_until(lambda: b.diag_values('motors').get('MCU resets') == '1', 5.0)
        assert b.n.spin_until(lambda: len(b.odom) > n + 20, 3.0)
        after = odom_pose(b.odom[-1])
        assert after == pytest.approx(before, abs=1e-9)  # re-based, not jumped
        # The joint angles continue too (protocol doc §11.1): no jump to the MCU's new count.
        assert list(b.js[-1].position) == pytest.approx(angles, abs=1e-6)
        # The driver configured the new MCU again and drives it.
        assert b.drive_until(lambda: emu.snapshot()['mode'] == p.Mode.CURRENT,
                             speed_controller(lambda t: (5, 5)))
        b.drive(1.0, speed_controller(lambda t: (5, 5)))
        wait_stationary(b)
        truth = emu.true_pose()
        x, y, yaw = odom_pose(b.odom[-1])
        assert math.hypot(x - truth[0], y - truth[1]) < 0.005
        assert abs(wrap(yaw - truth[2])) < 0.002
        assert emu.snapshot()['configured']
    finally:
        assert node.stop() == 0


@pytest.mark.parametrize('arg, name', [('wheel_radius:=-0.1', 'wheel_radius'),
                                       ('joints:=[a]', 'joints'),
                                       ('directions:=[1.0, 0.5]', 'directions'),
                                       ('command_timeout:=.nan', 'command_timeout'),
                                       ('telemetry_timeout:=0.015', 'telemetry_timeout')])
def test_bad_parameter_exits_non_zero(arg, name):
    node = NodeProcess('wheel_base_driver', params_files=[str(CONFIG)],
                       extra_args=[], params={'port': '/nonexistent'})
    node.args += ['-p', arg]
    node.start()
    rc = node.wait(20.0)
    assert rc != 0
    assert f"'{name}'" in node.output
