"""
The ``wheel_base_driver`` node: the serial link to the base MCU (docs/wheel_base_protocol.md).

Inputs: ``/wheel_base_controller/commands`` (std_msgs/Float64MultiArray, wheel torques [N m] in
the order of ``joints``) and ``/emergency_stop`` (std_msgs/Bool, latched). Outputs:
``/joint_states`` (the two wheel joints; angle from the unwrapped encoder counts, continuous
across MCU resets (protocol doc §11.1), velocity from the MCU's filtered velocity, effort =
torque_constant x measured current; stamped at the telemetry sample), ``/odom`` (odom ->
base_link, exact-arc dead reckoning with covariances) and ``/diagnostics``.

This file only wires parameters, topics, the command-rate timer and diagnostics to the ROS-free
:class:`~vdc_mm_control.wheel_base.session.WheelBaseSession` (handshake, configuration, modes,
setpoints, MCU resets, samples) over a :class:`~vdc_mm_control.wheel_base.link.SerialLink`. The
serial I/O runs in the link's reader thread, which wakes the executor through a guard condition;
everything else runs in the executor thread.
"""

from __future__ import annotations

import math
from typing import Dict, List, Optional, Tuple

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from vdc_mm_control.errors import MessageError
from vdc_mm_control.params import specs
from vdc_mm_control.ros_common import diagnostics as diag, qos
from vdc_mm_control.ros_common.log import node_logger
from vdc_mm_control.ros_common.messages import make_joint_state, parse_command, sec_to_stamp
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet
from vdc_mm_control.wheel_base.link import SerialLink
from vdc_mm_control.wheel_base.session import (Level, SessionSettings, Status, WheelBaseSample,
                                               WheelBaseSession)


SPECS = specs('wheel_base_driver')

_LEVELS = {Level.OK: diag.OK, Level.WARN: diag.WARN, Level.ERROR: diag.ERROR,
           Level.STALE: diag.STALE}


class WheelBaseDriver(Node):
    """The base MCU driver node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('wheel_base_driver', **kwargs)
        self.real_time = True                # thread_priority applies (ros_common/node_main.py)
        self._log = node_logger(self)
        self.params = ParameterSet(self, SPECS, cross_check=_cross_check,
                                   on_change=self._on_params)
        prm = self.params
        self.joints: List[str] = list(prm['joints'])
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wake = self.create_guard_condition(self._process)
        self.rejects = diag.RejectLog(self, 'wheel commands')
        self.pub_js = self.create_publisher(JointState, '/joint_states', qos.STATE_PUB)
        self.pub_odom = self.create_publisher(Odometry, '/odom', qos.STATE_PUB)
        self.create_subscription(Float64MultiArray, '/wheel_base_controller/commands',
                                 self._on_command, qos.COMMAND)
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)
        link = SerialLink(prm['port'], prm['baudrate'],
                          telemetry_timeout=prm['telemetry_timeout'],
                          reconnect_period=prm['reconnect_period'], stamp_clock=self._ros_now)
        self.session = WheelBaseSession(SessionSettings.from_mapping(prm), link,
                                        on_sample=self._publish, log=self._log,
                                        wake=self._trigger)
        self.link = link
        self.diagnostics = diag.Diagnostics(self, hardware_id=f'wheel_base_mcu@{prm["port"]}')
        s = self.session
        self.diagnostics.add_task('link', lambda: self._status(s.link_status()))
        self.diagnostics.add_task('motors', lambda: self._status(s.motor_status()))
        self.diagnostics.add_task('commands', self._diag_commands)
        self.diagnostics.add_task('odometry', lambda: self._status(s.odometry_status()))
        self._timer = self.create_timer(1.0 / prm['command_rate'], self.session.service,
                                        clock=self._steady)
        self.session.start()
        self.get_logger().info(
            f'wheel_base_driver: port {prm["port"]} at {prm["baudrate"]} baud, joints '
            f'{self.joints}, r={prm["wheel_radius"]} m, B={prm["wheel_separation"]} m')

    # ------------------------------------------------------------------ wiring
    def _ros_now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _trigger(self) -> None:
        """Wake the executor (called from the link thread)."""
        self._wake.trigger()

    def _process(self) -> None:
        self.session.process()

    def _on_params(self, names: List[str]) -> None:
        prm = self.params
        self.session.update_settings(SessionSettings.from_mapping(prm), names)
        if 'telemetry_timeout' in names:
            self.link.telemetry_timeout = prm['telemetry_timeout']
        if 'command_rate' in names:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / prm['command_rate'], self.session.service,
                                            clock=self._steady)

    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            efforts = parse_command(msg, len(self.joints))
        except MessageError as exc:
            self.rejects.reject(str(exc))
            return
        self.session.command(efforts)

    def _on_estop(self, msg: Bool) -> None:
        self.session.set_estop(bool(msg.data))

    def _publish(self, s: WheelBaseSample) -> None:
        prm = self.params
        stamp = sec_to_stamp(s.stamp)
        self.pub_js.publish(make_joint_state(self.joints, s.position, s.velocity, s.effort,
                                             stamp))
        st = s.odometry
        msg = Odometry()
        msg.header.stamp = stamp
        msg.header.frame_id = prm['odom_frame_id']
        msg.child_frame_id = prm['base_frame_id']
        msg.pose.pose.position.x = st.x
        msg.pose.pose.position.y = st.y
        msg.pose.pose.orientation.z = math.sin(0.5 * st.yaw)
        msg.pose.pose.orientation.w = math.cos(0.5 * st.yaw)
        msg.twist.twist.linear.x = st.vx
        msg.twist.twist.linear.y = st.vy
        msg.twist.twist.angular.z = st.wz
        msg.pose.covariance = _cov6(st.pose_cov, prm['planar_variance'])
        msg.twist.covariance = _cov6(st.twist_cov, prm['planar_variance'])
        self.pub_odom.publish(msg)

    # ------------------------------------------------------------------ diagnostics
    @staticmethod
    def _status(status: Status) -> diag.TaskResult:
        level, message, values = status
        return _LEVELS[level], message, values

    def _diag_commands(self) -> diag.TaskResult:
        level, message, values = self.session.command_status()
        values = {**self.rejects.values(), **values}
        level = max(level, Level.WARN if self.rejects.count else Level.OK)
        return _LEVELS[level], message, values

    # ------------------------------------------------------------------ shutdown
    def shutdown_safely(self) -> None:
        """Disable the motors (three times, in case a frame is lost) and close the port."""
        self.session.shutdown()
        self.get_logger().info('motors disabled, port closed')


def _cross_check(v: Dict[str, object]) -> Optional[Tuple[str, str]]:
    period, timeout = v['telemetry_period'], v['telemetry_timeout']
    if timeout < 2.0 * period:
        return 'telemetry_timeout', (f'must be at least twice telemetry_period ({period} s), '
                                     f'got {timeout}')
    need = 3.0 / v['command_rate']
    if v['watchdog_timeout'] < need:
        return 'watchdog_timeout', (f'must cover three command periods (3 / command_rate = '
                                    f'{need:.3f} s), got {v["watchdog_timeout"]}')
    return None


def _cov6(c3, planar: float) -> List[float]:
    """Embed a 3x3 covariance over (x, y, yaw) into a 6x6 row-major (x, y, z, r, p, yaw)."""
    idx = (0, 1, 5)
    out = [0.0] * 36
    for i in (2, 3, 4):
        out[7 * i] = planar
    for a in range(3):
        for b in range(3):
            out[6 * idx[a] + idx[b]] = float(c3[a][b])
    return out


main = main_for(WheelBaseDriver)

if __name__ == '__main__':
    main()
