"""
The ``wheel_base_driver`` node: the serial link to the base MCU (docs/wheel_base_protocol.md).

Inputs: ``/wheel_base_controller/commands`` (std_msgs/Float64MultiArray, wheel torques [N m] in
the order of ``joints``) and ``/emergency_stop`` (std_msgs/Bool, latched). Outputs:
``/joint_states`` (the two wheel joints; angle from the unwrapped encoder counts, velocity from
the MCU's filtered velocity, effort = torque_constant x measured current; stamped at the
telemetry sample), ``/odom`` (odom -> base_link, exact-arc dead reckoning with covariances) and
``/diagnostics``.

Torque commands become current setpoints (torque / torque_constant, clamped to effort_limits and
current_limit). The motors are disabled (SET_MODE DISABLED: braking) when no valid command came
for ``command_timeout``, on emergency stop and at shutdown; the MCU's own watchdog
(``watchdog_timeout``) stops them if this node, the adapter or the radio dies. The serial I/O
runs in the link's reader thread; everything else runs in the executor thread.
"""

from __future__ import annotations

from collections import deque
import math
import time
from typing import Deque, Dict, List, Optional, Set, Tuple

from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from vdc_mm_control.ros_common import diagnostics as diag
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.errors import MessageError
from vdc_mm_control.ros_common.messages import make_joint_state, parse_command, sec_to_stamp
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet, ParamSpec
from vdc_mm_control.wheel_base import protocol as p
from vdc_mm_control.wheel_base.link import SerialLink
from vdc_mm_control.wheel_base.odometry import DiffDriveOdometry, EncoderTracker
from vdc_mm_control.wheel_base.timesync import ClockMapper

_S = Parameter.Type.STRING_ARRAY


def _unit_signs(values: List[float]) -> Optional[str]:
    if any(v not in (-1.0, 1.0) for v in values):
        return f'each entry must be 1.0 or -1.0, got {values!r}'
    return None


SPECS = (
    ParamSpec('port', '/tmp/ttyBASE', 'serial device of the base MCU (or emulator symlink)',
              read_only=True),
    ParamSpec('baudrate', 115200, 'serial rate [baud]', min=1200, max=4000000, read_only=True),
    ParamSpec('joints', ['wheel_right_joint', 'wheel_left_joint'],
              'names of the wheel on MCU channel 0 (right) and channel 1 (left); the order of '
              'the effort commands', type=_S, length=2, read_only=True),
    ParamSpec('wheel_radius', 0.05, 'wheel radius [m]', min=1e-3, max=2.0),
    ParamSpec('wheel_separation', 0.25, 'distance between the wheel contact points [m]',
              min=1e-3, max=10.0),
    ParamSpec('encoder_counts_per_rev', 12000, 'encoder counts per wheel turn (x4 decoding)',
              min=1, max=65535, read_only=True),
    ParamSpec('command_timeout', 0.5, 'disable the motors when no valid command came for this '
              'long [s]', min=0.01, max=60.0),
    ParamSpec('torque_constant', 0.41625, 'wheel torque per motor current, N*eta*Kt [N m/A]',
              min=1e-4, max=100.0),
    ParamSpec('current_limit', 2.5, 'motor current limit sent to the MCU [A]', min=0.0,
              max=5.0),
    ParamSpec('effort_limits', [1.0, 1.0], 'torque limit per wheel [N m]', length='joints',
              min=0.0, max=100.0),
    ParamSpec('directions', [1.0, 1.0], 'sign of each joint relative to the MCU forward '
              'direction (1.0 or -1.0)', length='joints', check=_unit_signs),
    ParamSpec('watchdog_timeout', 0.25, 'MCU watchdog timeout [s]', min=0.02, max=5.0),
    ParamSpec('telemetry_period', 0.01, 'MCU telemetry period [s] (1 ms resolution)',
              min=0.002, max=0.1),
    ParamSpec('telemetry_timeout', 0.05, 'telemetry silence counted as a link timeout [s]',
              min=0.005, max=5.0),
    ParamSpec('command_rate', 50.0, 'rate at which setpoints are re-sent to the MCU [Hz]',
              min=1.0, max=500.0),
    ParamSpec('reconnect_period', 0.5, 'retry period to reopen a vanished port [s]', min=0.01,
              max=10.0),
    ParamSpec('current_gains', [0.05, 0.15], 'MCU current PI: kp [permille/mA], ki '
              '[permille/(mA tick)] (sent at connect)', length=2, min=0.0, max=30000.0),
    ParamSpec('odom_frame_id', 'odom', 'frame of the odometry pose'),
    ParamSpec('base_frame_id', 'base_link', 'child frame of the odometry'),
    ParamSpec('axle_position', [0.0, 0.0], 'axle midpoint in base_link (x, y) [m]', length=2,
              min=-10.0, max=10.0, read_only=True),
    ParamSpec('slip_variance', 1e-4, 'variance of a wheel travel per metre travelled [m^2/m]',
              min=0.0, max=1.0),
    ParamSpec('velocity_variance', 1e-3, 'variance of a wheel speed [(rad/s)^2]', min=0.0,
              max=100.0),
    ParamSpec('max_wheel_speed', 60.0, 'faster encoder changes are rejected as bad samples '
              '[rad/s]', min=1.0, max=1000.0),
    ParamSpec('planar_variance', 1e-6, 'covariance of z, roll, pitch (and their rates)',
              min=0.0, max=1e6),
)

HELLO_PERIOD = 0.2
CONFIG_RETRY = 0.1
MODE_RETRY = 0.05


class WheelBaseDriver(Node):
    """The base MCU driver node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__('wheel_base_driver', **kwargs)
        self.params = ParameterSet(self, SPECS, cross_check=_cross_check,
                                   on_change=self._on_params)
        prm = self.params
        self.joints: List[str] = list(prm['joints'])
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._events: Deque[Tuple[str, object, float, float]] = deque()
        self._wake = self.create_guard_condition(self._drain)
        # session state
        self.configured = False
        self.version_error = ''
        self._hello_sent = -math.inf
        # type -> (message, last send time, every seq it was sent with)
        self._config_pending: Dict[int, Tuple[p.Message, float, Set[int]]] = {}
        self._mode_sent = -math.inf
        self._mode_request: Tuple[p.Mode, Optional[int]] = (p.Mode.DISABLED, None)
        self._mcu_mode: Optional[int] = None
        self._faults = 0
        self._last_tel: Optional[p.Telemetry] = None
        self.watchdog_trips = 0
        self.mcu_resets = 0
        self.nacks = 0
        self._last_nack = ''
        self._tel_times: Deque[float] = deque(maxlen=200)
        # commands
        self.estop = False
        self._command_ma = [0, 0]
        self._last_cmd = -math.inf
        self._efforts = [0.0, 0.0]
        self.rejects = diag.RejectLog(self, 'wheel commands')
        self.disable_reason = 'no command yet'
        # odometry
        self.tracker = EncoderTracker(prm['encoder_counts_per_rev'], prm['max_wheel_speed'])
        self.odom = DiffDriveOdometry(prm['wheel_radius'], prm['wheel_separation'],
                                      tuple(prm['axle_position']), prm['slip_variance'],
                                      prm['velocity_variance'])
        self.clock_map = ClockMapper()
        # ROS interfaces
        self.pub_js = self.create_publisher(JointState, '/joint_states', qos.STATE_PUB)
        self.pub_odom = self.create_publisher(Odometry, '/odom', qos.STATE_PUB)
        self.create_subscription(Float64MultiArray, '/wheel_base_controller/commands',
                                 self._on_command, qos.COMMAND)
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)
        self.diagnostics = diag.Diagnostics(self, hardware_id=f'wheel_base_mcu@{prm["port"]}')
        self.diagnostics.add_task('link', self._diag_link)
        self.diagnostics.add_task('motors', self._diag_motors)
        self.diagnostics.add_task('commands', self._diag_commands)
        self.diagnostics.add_task('odometry', self._diag_odometry)
        self.link = SerialLink(prm['port'], prm['baudrate'], on_frame=self._on_frame,
                               telemetry_timeout=prm['telemetry_timeout'],
                               reconnect_period=prm['reconnect_period'],
                               stamp_clock=self._ros_now,
                               on_connect=lambda: self._post('connect', None),
                               on_disconnect=lambda why: self._post('disconnect', why))
        self._timer = self.create_timer(1.0 / prm['command_rate'], self._service,
                                        clock=self._steady)
        self.link.start()
        self.get_logger().info(
            f'wheel_base_driver: port {prm["port"]} at {prm["baudrate"]} baud, joints '
            f'{self.joints}, r={prm["wheel_radius"]} m, B={prm["wheel_separation"]} m')

    # ------------------------------------------------------------------ helpers
    def _ros_now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _mono(self) -> float:
        return time.monotonic()

    def _post(self, kind: str, payload: object, rx: float = 0.0, stamp: float = 0.0) -> None:
        """Queue an event from the link thread and wake the executor."""
        self._events.append((kind, payload, rx, stamp))
        try:
            self._wake.trigger()
        except Exception:  # noqa: B902 - node being destroyed
            pass

    def _on_frame(self, frame: p.Frame, rx: float, stamp: float) -> None:
        self._post('frame', frame, rx, stamp)

    def _on_params(self, names: List[str]) -> None:
        prm = self.params
        if {'wheel_radius', 'wheel_separation', 'slip_variance',
                'velocity_variance'} & set(names):
            self.odom.r = prm['wheel_radius']
            self.odom.b = prm['wheel_separation']
            self.odom.slip_variance = prm['slip_variance']
            self.odom.velocity_variance = prm['velocity_variance']
        if 'max_wheel_speed' in names:
            self.tracker.max_speed = prm['max_wheel_speed']
        if 'telemetry_timeout' in names:
            self.link.telemetry_timeout = prm['telemetry_timeout']
        if {'watchdog_timeout', 'current_limit', 'telemetry_period',
                'current_gains'} & set(names) and self.configured:
            self._queue_config()
        if 'command_rate' in names:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / prm['command_rate'], self._service,
                                            clock=self._steady)

    # ------------------------------------------------------------------ inputs
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            efforts = parse_command(msg, len(self.joints))
        except MessageError as exc:
            self.rejects.reject(str(exc))
            return
        prm = self.params
        k = prm['torque_constant']
        lim_ma = int(prm['current_limit'] * 1000.0)
        ma = []
        applied = []
        for i in range(2):
            lim = prm['effort_limits'][i]
            tau = max(-lim, min(lim, float(efforts[i])))
            i_ma = int(round(prm['directions'][i] * tau / k * 1000.0))
            i_ma = max(-lim_ma, min(lim_ma, i_ma))
            ma.append(i_ma)
            applied.append(prm['directions'][i] * i_ma / 1000.0 * k)
        self._command_ma = ma
        self._efforts = applied
        self._last_cmd = self._mono()
        self._service(immediate=True)

    def _on_estop(self, msg: Bool) -> None:
        active = bool(msg.data)
        if active and not self.estop:
            self.get_logger().warn('emergency stop: motors disabled')
        elif not active and self.estop:
            self.get_logger().info('emergency stop released: waiting for a new command')
        was = self.estop
        self.estop = active
        if active or was:
            # Only a command received after the release may drive again.
            self._last_cmd = -math.inf
            self._command_ma = [0, 0]
        if active:
            self._disable_now()

    # ------------------------------------------------------------------ MCU session
    def _send_mode(self, mode: p.Mode) -> None:
        seq = self.link.send(p.SetMode(mode))
        self._mode_sent = self._mono()
        self._mode_request = (mode, seq)

    def _disable_now(self) -> None:
        self._command_ma = [0, 0]
        if self.link.connected:
            self._send_mode(p.Mode.DISABLED)

    def _queue_config(self) -> None:
        prm = self.params
        gains = prm['current_gains']
        msgs = [p.SetConfig(int(round(prm['watchdog_timeout'] * 1000)),
                            int(round(prm['current_limit'] * 1000)),
                            int(round(prm['telemetry_period'] * 1000))),
                p.SetGains(p.Loop.CURRENT, p.to_q16(gains[0]), p.to_q16(gains[1]))]
        self._config_pending = {m.TYPE: (m, -math.inf, set()) for m in msgs}

    def _wants_enabled(self, now: float) -> bool:
        if not self.configured or self.version_error:
            self.disable_reason = self.version_error or 'MCU not configured'
            return False
        if self.estop:
            self.disable_reason = 'emergency stop'
            return False
        if self._config_pending and self._mcu_mode == p.Mode.DISABLED:
            # Enable only once configured; a live re-configuration does not stop the wheels.
            self.disable_reason = 'configuring MCU'
            return False
        if now - self._last_cmd > self.params['command_timeout']:
            self.disable_reason = ('command timeout' if math.isfinite(self._last_cmd)
                                   else 'no command yet')
            return False
        self.disable_reason = ''
        return True

    def _service(self, immediate: bool = False) -> None:
        """Periodic (command_rate) and on-command: handshake, config, mode, setpoints."""
        now = self._mono()
        if not self.link.connected:
            return
        if not self.configured:
            if now - self._hello_sent >= (1.0 if self.version_error else HELLO_PERIOD):
                self.link.send(p.Hello())
                self._hello_sent = now
            return
        for t, (msg, sent, seqs) in list(self._config_pending.items()):
            if now - sent >= CONFIG_RETRY:
                # Any ACK of any copy counts (a slow round trip must not make us chase seqs).
                seq = self.link.send(msg)
                self._config_pending[t] = (msg, now, seqs | ({seq} if seq is not None else set()))
        if self._wants_enabled(now):
            if self._mcu_mode != p.Mode.CURRENT:
                if now - self._mode_sent >= MODE_RETRY:
                    self._send_mode(p.Mode.CURRENT)
                return
            self.link.send(p.SetCurrent(*self._command_ma))
        else:
            if self.disable_reason == 'command timeout':
                self._command_ma = [0, 0]
            if self._mcu_mode not in (None, p.Mode.DISABLED) and (
                    immediate or now - self._mode_sent >= MODE_RETRY):
                self._send_mode(p.Mode.DISABLED)

    def _drain(self) -> None:
        """Process everything the link thread queued (executor thread)."""
        while self._events:
            kind, payload, rx, stamp = self._events.popleft()
            if kind == 'frame':
                self._handle_frame(payload, rx, stamp)
            elif kind == 'connect':
                self.configured = False
                self._mcu_mode = None
                self._hello_sent = -math.inf
                self.clock_map.reset()
                self.get_logger().info(f'opened {self.link.port}')
                self._service()
            elif kind == 'disconnect':
                self.configured = False
                self._mcu_mode = None
                self.get_logger().warn(f'lost {self.link.port}: {payload}; reconnecting')

    def _handle_frame(self, frame: p.Frame, rx: float, stamp: float) -> None:
        msg = frame.msg
        if isinstance(msg, p.Telemetry):
            self._handle_telemetry(msg, rx, stamp)
        elif isinstance(msg, p.HelloReply):
            cpr = self.params['encoder_counts_per_rev']
            if msg.major != p.PROTOCOL_MAJOR:
                self.version_error = f'MCU speaks protocol {msg.major}.{msg.minor}'
            elif msg.counts_per_rev != cpr:
                self.version_error = (f'MCU reports {msg.counts_per_rev} counts/rev, '
                                      f'encoder_counts_per_rev is {cpr}')
            else:
                self.version_error = ''
            if self.version_error:
                self.get_logger().error(f'refusing to drive: {self.version_error}')
                return
            if not self.configured:
                self.get_logger().info(
                    f'MCU protocol {msg.major}.{msg.minor}, firmware {msg.firmware >> 8}.'
                    f'{msg.firmware & 0xFF}, {msg.counts_per_rev} counts/rev')
            self.configured = True
            self._mcu_mode = p.Mode.DISABLED
            self._queue_config()
            self._service()
        elif isinstance(msg, p.Ack):
            if msg.status == p.AckStatus.VERSION_MISMATCH:
                self.version_error = 'MCU refused protocol version'
            req_mode, req_seq = self._mode_request
            if msg.acked_type == p.SetMode.TYPE and msg.acked_seq == req_seq and \
                    msg.status == p.AckStatus.OK:
                self._mcu_mode = req_mode
                if req_mode == p.Mode.CURRENT:
                    self._service(immediate=True)
            pending = self._config_pending.get(msg.acked_type)
            if pending is not None and msg.acked_seq in pending[2]:
                del self._config_pending[msg.acked_type]
                if msg.status != p.AckStatus.OK:
                    # A refused configuration leaves the MCU in an unknown state: do not drive.
                    self.version_error = (f'MCU refused {type(pending[0]).__name__}: '
                                          f'status {msg.status}')
                    self.get_logger().error(self.version_error)
            if msg.status != p.AckStatus.OK:
                self.nacks += 1
                try:
                    why = p.AckStatus(msg.status).name
                except ValueError:
                    why = str(msg.status)
                self._last_nack = f'type 0x{msg.acked_type:02x}: {why}'

    def _handle_telemetry(self, t: p.Telemetry, rx: float, stamp: float) -> None:
        prev = self._last_tel
        if prev is not None and t.faults & p.Fault.WATCHDOG and \
                not prev.faults & p.Fault.WATCHDOG:
            self.watchdog_trips += 1
            self.get_logger().warn('MCU watchdog tripped: motors were disabled by the MCU')
        if t.faults & p.Fault.NOT_CONFIGURED and self.configured:
            self.mcu_resets += 1
            self.get_logger().warn('MCU reset detected: handshake again, odometry re-based')
            self.configured = False
            self._hello_sent = -math.inf
            self.tracker.reset()
            self.odom.rebaseline()
            self.clock_map.reset()
        self._last_tel = t
        self._mcu_mode = t.mode
        self._faults = t.faults
        self._tel_times.append(rx)
        vel_unit = p.Telemetry.VEL_UNIT
        sample, rebase = self.tracker.update(t.time_us, t.enc_right, t.enc_left,
                                             t.vel_right * vel_unit, t.vel_left * vel_unit)
        if sample is None:
            return  # implausible jump: never published, never integrated
        if rebase:
            self.odom.rebaseline()
        when = self.clock_map.update(sample.time, stamp)
        self.odom.update(sample.angle_right, sample.angle_left)
        self.odom.set_velocity(sample.omega_right, sample.omega_left)
        self._publish(when, sample, t)

    def _publish(self, when: float, s, t: p.Telemetry) -> None:
        prm = self.params
        d = prm['directions']
        k = prm['torque_constant']
        ros_stamp = sec_to_stamp(when)
        pos = [d[0] * s.angle_right, d[1] * s.angle_left]
        vel = [d[0] * s.omega_right, d[1] * s.omega_left]
        eff = [d[0] * t.cur_right * 1e-3 * k, d[1] * t.cur_left * 1e-3 * k]
        self.pub_js.publish(make_joint_state(self.joints, pos, vel, eff, ros_stamp))
        st = self.odom.state()
        msg = Odometry()
        msg.header.stamp = ros_stamp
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
    def telemetry_rate(self) -> float:
        """Telemetry frames per second over the last ~2 s."""
        ts = [t for t in self._tel_times if t > self._mono() - 2.0]
        if len(ts) < 2:
            return 0.0
        return (len(ts) - 1) / (ts[-1] - ts[0]) if ts[-1] > ts[0] else 0.0

    def _diag_link(self):
        s = self.link.snapshot()
        silent = self.link.silence()
        values = dict(s)
        values['telemetry rate [Hz]'] = self.telemetry_rate()
        values['telemetry age [s]'] = silent if self.link.connected else float('nan')
        values['MCU rx_errors (mod 256)'] = self._last_tel.rx_errors if self._last_tel else '-'
        values['reconnects'] = max(0, self.link.counters.connects - 1)
        values['NACKs'] = self.nacks
        values['last NACK'] = self._last_nack or '-'
        if not self.link.connected:
            return diag.ERROR, f'port {self.link.port} not open: {self.link.last_error}', values
        if self.version_error:
            return diag.ERROR, self.version_error, values
        if silent > self.params['telemetry_timeout']:
            return diag.ERROR, f'no telemetry for {silent:.2f} s', values
        if not self.configured:
            return diag.WARN, 'handshake in progress', values
        return diag.OK, 'telemetry streaming', values

    def _diag_motors(self):
        t = self._last_tel
        names = [f.name for f in p.Fault if self._faults & f]
        values = {'mode': p.Mode(t.mode).name if t and t.mode in tuple(p.Mode) else '-',
                  'faults': ','.join(names) or 'none',
                  'watchdog trips': self.watchdog_trips, 'MCU resets': self.mcu_resets,
                  'battery [V]': t.vbat_mv * 1e-3 if t else float('nan'),
                  'current right [A]': t.cur_right * 1e-3 if t else float('nan'),
                  'current left [A]': t.cur_left * 1e-3 if t else float('nan'),
                  'pwm right [permille]': t.pwm_right if t else '-',
                  'pwm left [permille]': t.pwm_left if t else '-',
                  'disabled because': self.disable_reason or '-'}
        if t is None:
            return diag.STALE, 'no telemetry yet', values
        bad = p.Fault.ESTOP_INPUT | p.Fault.UNDERVOLTAGE | p.Fault.WATCHDOG
        if self._faults & bad:
            return diag.ERROR, 'MCU fault: ' + ','.join(names), values
        if self._faults & ~int(p.Fault.NOT_CONFIGURED):
            return diag.WARN, ','.join(names), values
        return diag.OK, values['mode'], values

    def _diag_commands(self):
        age = self._mono() - self._last_cmd
        values = dict(self.rejects.values())
        values['command age [s]'] = age if math.isfinite(age) else 'never'
        values['emergency stop'] = self.estop
        values['current setpoint [mA]'] = str(self._command_ma)
        values['commanded effort after limits [N m]'] = str(self._efforts)
        values['disabled because'] = self.disable_reason or '-'
        level = self.rejects.level()
        if self.estop:
            return diag.WARN, 'emergency stop active', values
        if self.disable_reason:
            return level, f'motors disabled: {self.disable_reason}', values
        return level, 'driving', values

    def _diag_odometry(self):
        st = self.odom.state()
        values = {'x [m]': st.x, 'y [m]': st.y, 'yaw [rad]': st.yaw,
                  'rejected samples': self.tracker.rejected,
                  're-bases': self.tracker.rebaselines,
                  'clock offset [s]': self.clock_map.offset or float('nan')}
        level = diag.WARN if self.tracker.rejected else diag.OK
        return level, 'dead reckoning', values

    # ------------------------------------------------------------------ shutdown
    def shutdown_safely(self) -> None:
        """Disable the motors (three times, in case a frame is lost) and close the port."""
        self._command_ma = [0, 0]
        for _ in range(3):
            if self.link.connected:
                self.link.send(p.SetMode(p.Mode.DISABLED))
            time.sleep(0.01)
        self.link.stop()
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
