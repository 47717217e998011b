"""
The ``dynamixel_arm_driver`` node: MX-64 servos in current (P2) / torque (P1) mode.

Inputs: ``/arm_controller/commands`` (std_msgs/Float64MultiArray, joint torques [N m] in the
order of ``joints``), ``/emergency_stop`` (std_msgs/Bool, latched: true = torque off until
released). Outputs: ``/joint_states`` (position [rad], velocity [rad/s], effort [N m] from the
measured current, stamped right after the read), ``/diagnostics``. Services: ``~/reboot``
(std_srvs/Trigger: the documented hardware-error recovery) and ``~/set_torque``
(std_srvs/SetBool).

The bus belongs to one thread (:class:`BusLoop`, one SYNC/BULK READ plus one SYNC WRITE per
cycle at ``rate``); the executor only hands commands in, publishes and answers services. No
valid command for ``command_timeout`` -> zero current; adapter lost -> report, retry every
``reconnect_period``, re-run the safe start-up sequence, resume.
"""

from __future__ import annotations

from collections import deque
import math
import queue
import signal
import threading
import time
from typing import Callable, Deque, Dict, List, Optional, Tuple

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from vdc_mm_control.dynamixel import control_table as ct
from vdc_mm_control.dynamixel.bus import (BusConfig, BusError, DynamixelBus, PortLost,
                                          ServoMismatch, ServoSample, SUPPORTED_BAUDRATES)
from vdc_mm_control.dynamixel.conversions import JointScaling
from vdc_mm_control.ros_common import diagnostics as diag
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.errors import MessageError, StartupError
from vdc_mm_control.ros_common.messages import make_joint_state, parse_command
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet, ParamSpec

_S = Parameter.Type.STRING_ARRAY
_I = Parameter.Type.INTEGER_ARRAY


def _check_protocol(v: float) -> Optional[str]:
    return None if v in (1.0, 2.0) else f'must be 1.0 or 2.0, got {v!r}'


def _check_baud(v: int) -> Optional[str]:
    return None if v in SUPPORTED_BAUDRATES else \
        f'must be one of the rates dynamixel-sdk accepts {SUPPORTED_BAUDRATES}, got {v}'


def _check_ids(v: List[int]) -> Optional[str]:
    if len(set(v)) != len(v):
        return f'IDs must be unique, got {v}'
    return None


def _check_directions(v: List[int]) -> Optional[str]:
    return None if all(d in (1, -1) for d in v) else f'each entry must be 1 or -1, got {v}'


SPECS = (
    ParamSpec('port', '/dev/ttyUSB0', 'serial device of the U2D2 (or the emulator symlink)',
              read_only=True),
    ParamSpec('baudrate', 1000000, 'bus bit rate [bps] (the servos must already use it)',
              check=_check_baud, read_only=True),
    ParamSpec('protocol_version', 2.0, '1.0 (MX-64T/AT, torque mode) or 2.0 (MX-64(2.0), '
              'current mode)', check=_check_protocol, read_only=True),
    ParamSpec('joints', ['arm_joint_1', 'arm_joint_2', 'arm_joint_3'],
              'joint names, in the order of the effort commands', type=_S, min_length=1,
              read_only=True),
    ParamSpec('ids', [1, 2, 3], 'servo ID of each joint', type=_I, length='joints', min=0,
              max=252, check=_check_ids, read_only=True),
    ParamSpec('torque_constants', [1.463, 1.463, 1.463],
              'output torque per current of each servo [N m/A] (1.41-1.46 from the datasheet; '
              'calibrate)', length='joints', min=0.01, max=20.0),
    ParamSpec('zero_offsets', [0.0, 0.0, 0.0],
              'servo angle at which the joint angle is zero [rad]', length='joints',
              min=-1000.0, max=1000.0),
    ParamSpec('directions', [1, 1, 1], 'joint = direction x servo (CCW positive), 1 or -1',
              type=_I, length='joints', check=_check_directions),
    ParamSpec('effort_limits', [6.0, 6.0, 6.0], 'torque clamp per joint [N m]',
              length='joints', min=0.0, max=100.0),
    ParamSpec('current_limit', 4.0, "current clamp per servo [A] (also capped by the servo's "
              'own Current Limit / Torque Limit)', min=0.0, max=6.6),
    ParamSpec('command_timeout', 0.1, 'zero current when no valid command came for this long '
              '[s]', min=0.001, max=60.0),
    ParamSpec('on_shutdown', 'torque_off', 'at shutdown: torque_off, or hold (position mode '
              'at the present position, torque stays on)', choices=('torque_off', 'hold')),
    ParamSpec('rate', 200.0, 'bus loop rate [Hz] (one read + one write per cycle)', min=1.0,
              max=2000.0),
    ParamSpec('watchdog', 0.1, 'P2 Bus Watchdog [s] (20 ms units, 0 = off): the servos stop '
              'if the bus goes silent', min=0.0, max=2.54, read_only=True),
    ParamSpec('return_delay_time', 0, 'Return Delay Time written at start-up [2 us units]',
              min=0, max=254, read_only=True),
    ParamSpec('reconnect_period', 0.5, 'retry period after the adapter or the servos are lost '
              '[s]', min=0.01, max=60.0),
    ParamSpec('connect_timeout', 5.0, 'keep trying the first connection this long before '
              'failing [s] (0 = fail at once)', min=0.0, max=3600.0, read_only=True),
    ParamSpec('error_budget', 10, 'consecutive cycles without any reply before the bus is '
              'declared lost and re-initialised', min=1, max=100000),
    ParamSpec('packet_timeout_margin', 5.0, 'added to each cyclic reply timeout [ms]',
              min=0.1, max=100.0, read_only=True),
    ParamSpec('fast_sync_read', False, 'P2: use FAST SYNC READ (one reply packet; support on '
              'MX(2.0) firmware unverified, probed at start-up with fallback)', read_only=True),
    ParamSpec('latency_timer', 1.0, 'adapter latency assumed when sysfs does not show it [ms]',
              min=0.0, max=255.0, read_only=True),
)


class _Request:
    """A service request handed to the bus thread."""

    def __init__(self, kind: str, arg: object = None) -> None:
        self.kind = kind
        self.arg = arg
        self.done = threading.Event()
        self.ok = False
        self.message = ''


class BusLoop:
    """
    The bus thread: owns :class:`DynamixelBus`, runs read -> publish -> write at ``rate``.

    Talks to the node only through thread-safe slots: the latest command, the e-stop flag,
    a request queue and a ``publish(stamp_msg, pos, vel, eff)`` callback.
    """

    def __init__(self, node: 'DynamixelArmDriver', bus: DynamixelBus) -> None:
        self.node = node
        self.bus = bus
        self.ids = list(bus.ids)
        self.log = node.get_logger()
        self.lock = threading.Lock()
        self.stop_event = threading.Event()
        self.requests: 'queue.Queue[_Request]' = queue.Queue()
        self.thread: Optional[threading.Thread] = None
        self.connected = bus.is_open
        self.state = 'running' if self.connected else 'disconnected'
        self.last_error = ''
        self.reconnects = 0
        self.next_reconnect = 0.0
        self.cycles = 0
        self.overruns = 0
        self.unpublished = 0
        self.empty_cycles = 0
        self.watchdog_clears = 0
        self.clamped = 0
        self.timed_out = True
        self.cycle_times: Deque[float] = deque(maxlen=1000)
        self.cycle_stamps: Deque[float] = deque(maxlen=1000)
        self.samples: Dict[int, ServoSample] = {i: ServoSample(result='no data') for i in self.ids}
        self.want_torque = True
        self.torque_applied = False
        self.goals: Dict[int, int] = {i: 0 for i in self.ids}
        self.reported_hw: Dict[int, int] = {i: 0 for i in self.ids}

    # --- lifecycle ------------------------------------------------------------------------------
    def start(self) -> None:
        """Start the thread."""
        self.thread = threading.Thread(target=self._run, name='dynamixel-bus', daemon=True)
        self.thread.start()

    def stop(self, timeout: float = 3.0) -> bool:
        """Stop the thread (it applies ``on_shutdown`` on its way out); True if it ended."""
        self.stop_event.set()
        if self.thread is None:
            return True
        self.thread.join(timeout)
        return not self.thread.is_alive()

    def submit(self, req: _Request, timeout: float = 5.0) -> _Request:
        """Queue a request for the bus thread and wait for it."""
        self.requests.put(req)
        if not req.done.wait(timeout):
            req.ok, req.message = False, f'bus thread did not answer within {timeout} s'
        return req

    # --- thread -------------------------------------------------------------------------------
    def _run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self.stop_event.is_set():
                period = 1.0 / self.node.params['rate']
                self._serve_requests()
                if self.connected:
                    t0 = time.perf_counter()
                    self._cycle()
                    self.cycle_times.append(time.perf_counter() - t0)
                    self.cycle_stamps.append(time.monotonic())
                else:
                    self._try_reconnect()
                next_t += period
                delay = next_t - time.monotonic()
                if delay > 0.0:
                    self.stop_event.wait(delay)
                else:
                    if delay < -period:
                        self.overruns += 1
                        next_t = time.monotonic()
        except Exception as exc:  # noqa: B902 - never let the bus thread die silently
            self.log.fatal(f'bus thread crashed: {exc!r}')
            self.state = f'crashed: {exc!r}'
        finally:
            self._shutdown_action()

    def _lost(self, exc: Exception) -> None:
        self.connected = False
        self.torque_applied = False
        self.state = 'disconnected'
        self.last_error = str(exc)
        self.bus.close()
        self.next_reconnect = time.monotonic() + self.node.params['reconnect_period']
        self.log.error(f'Dynamixel bus lost: {exc}; retrying every '
                       f'{self.node.params["reconnect_period"]} s')

    def _try_reconnect(self) -> None:
        if time.monotonic() < self.next_reconnect:
            return
        self.next_reconnect = time.monotonic() + self.node.params['reconnect_period']
        try:
            self.bus.open()
            self.bus.initialise(torque_on=False)
        except (BusError, OSError) as exc:
            self.bus.close()
            if str(exc) != self.last_error:
                self.log.warn(f'reconnect failed: {exc}')
            self.last_error = str(exc)
            return
        self.connected = True
        self.torque_applied = False          # the next cycle switches it on (Goal Current 0)
        self.reconnects += 1
        self.state = 'running'
        self.empty_cycles = 0
        self.node.clear_command()
        self.node.on_connected()
        self.log.info(f'Dynamixel bus re-initialised on {self.bus.cfg.port} '
                      f'(reconnect #{self.reconnects}); zero current until a new command '
                      'arrives')

    def _torque_wanted(self) -> bool:
        return self.want_torque and not self.node.estop

    def _serve_requests(self) -> None:
        while True:
            try:
                req = self.requests.get_nowait()
            except queue.Empty:
                return
            try:
                if req.kind == 'torque':
                    self.want_torque = bool(req.arg)
                    if self.connected:
                        self._apply_torque()
                    req.ok = True
                    req.message = f'torque {"on" if self.want_torque else "off"}'
                    if self.want_torque and self.node.estop:
                        req.ok = False
                        req.message = 'emergency stop active: torque stays off until released'
                elif req.kind == 'reboot':
                    req.ok, req.message = self._reboot()
                else:
                    req.message = f'unknown request {req.kind}'
            except PortLost as exc:
                req.ok, req.message = False, str(exc)
                self._lost(exc)
            except BusError as exc:
                req.ok, req.message = False, str(exc)
            finally:
                req.done.set()

    def _apply_torque(self) -> None:
        want = self._torque_wanted()
        if want == self.torque_applied:
            return
        if want:
            ids = [i for i in self.ids if not self.samples[i].hardware_error]
            self.bus.set_torque(True, ids)
            self.node.clear_command()
            self.log.info('torque on (Goal Current 0 first; zero until a new command)')
        else:
            self.goals = {i: 0 for i in self.ids}
            self.bus.write_goals(self.goals)
            self.bus.set_torque(False)
            self.log.warn('torque off')
        self.torque_applied = want

    def _reboot(self) -> Tuple[bool, str]:
        if not self.connected:
            return False, f'bus not connected: {self.last_error}'
        faulty = [i for i in self.ids if self.samples[i].hardware_error]
        if not faulty:
            return True, 'no servo reports a hardware error; nothing rebooted'
        done = []
        for i in faulty:
            self.bus.recover(i, torque_on=self._torque_wanted())
            self.reported_hw[i] = 0
            self.samples[i] = ServoSample(result='recovered')
            done.append(i)
        self.node.clear_command()
        how = 'REBOOT' if self.bus.p2 else 'Torque Limit re-armed'
        msg = f'recovered servo ID(s) {done} ({how}) and re-ran the safe start-up sequence'
        self.log.info(msg)
        return True, msg

    def _cycle(self) -> None:
        try:
            if self.torque_applied != self._torque_wanted():
                self._apply_torque()
            samples = self.bus.read_all()
            stamp = self.node.get_clock().now().to_msg()
            self.cycles += 1
            self._inspect(samples)
            self.goals = self._goals(samples)
            self.bus.write_goals(self.goals)
        except PortLost as exc:
            self._lost(exc)
            return
        except BusError as exc:
            self.last_error = str(exc)
            self.log.warn(f'bus cycle: {exc}', throttle_duration_sec=1.0)
            return
        if all(s.ok for s in samples.values()):
            self.node.hand_out(stamp, samples)
        else:
            self.unpublished += 1

    def _inspect(self, samples: Dict[int, ServoSample]) -> None:
        answered = 0
        for i, s in samples.items():
            if not s.ok:
                continue
            answered += 1
            self.samples[i] = s
            if s.hardware_error:
                if s.hardware_error != self.reported_hw[i]:
                    bits = ct.P2_HW_ERROR_BITS if self.bus.p2 else ct.P1_ERR_BITS
                    what = ct.decode_bits(s.hardware_error, bits)
                    self.log.error(f'servo ID {i} ({self.node.joint_of(i)}): hardware error '
                                   f'0x{s.hardware_error:02x} ({what}); torque is off; call '
                                   '~/reboot to recover')
                    self.reported_hw[i] = s.hardware_error
                continue
            if self.bus.p2 and s.watchdog == -1:
                self.watchdog_clears += 1
                self.log.warn(f'servo ID {i}: Bus Watchdog tripped; clearing it (Goal Current 0)')
                self.bus.clear_watchdog(i)
                continue
            if self.torque_applied and not s.torque_enabled:
                self.log.warn(f'servo ID {i} ({self.node.joint_of(i)}): torque found off (power '
                              'cycle or reset?); re-running the safe start-up sequence')
                self.bus.counters[i].reinit += 1
                self.bus.initialise_servo(i, torque_on=True)
                self.node.clear_command()
        if answered:
            self.empty_cycles = 0
        else:
            self.empty_cycles += 1
            if self.empty_cycles >= self.node.params['error_budget']:
                raise PortLost(f'no servo answered for {self.empty_cycles} cycles')

    def _goals(self, samples: Dict[int, ServoSample]) -> Dict[int, int]:
        zero = {i: 0 for i in self.ids}
        if not self.torque_applied:
            return zero
        efforts, age = self.node.latest_command()
        if efforts is None or age > self.node.params['command_timeout']:
            if not self.timed_out and efforts is not None:
                self.log.warn(f'no command for {age:.3f} s (> command_timeout): zero current')
            self.timed_out = True
            return zero
        self.timed_out = False
        goals = {}
        scalings = self.node.scalings
        limits = self.node.params['effort_limits']
        for k, i in enumerate(self.ids):
            if samples[i].ok and samples[i].hardware_error:
                goals[i] = 0
                continue
            e = efforts[k]
            lim = limits[k]
            if abs(e) > lim:
                e = math.copysign(lim, e)
                self.clamped += 1
            raw, clamped = scalings[i].effort_to_raw(e)
            self.clamped += int(clamped)
            goals[i] = raw
        return goals

    def _shutdown_action(self) -> None:
        if not self.connected:
            self.bus.close()
            return
        mode = self.node.params['on_shutdown']
        try:
            self.bus.write_goals({i: 0 for i in self.ids})
            if mode == 'hold':
                self.bus.hold_position(self.node.params['current_limit'])
                self.log.info('shutdown: servos hold their present position (torque on)')
            else:
                self.bus.set_torque(False)
                self.log.info('shutdown: torque off')
        except (BusError, OSError) as exc:
            self.log.error(f'shutdown action {mode} failed: {exc}')
        finally:
            self.bus.close()
            self.connected = False


class DynamixelArmDriver(Node):
    """rclpy node for a chain of MX-64 servos (see module docstring)."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, connect to the servos (safe sequence) and start the bus thread."""
        super().__init__('dynamixel_arm_driver', **kwargs)
        self.params = ParameterSet(self, SPECS, on_change=self._on_params)
        p = self.params
        self.joints: List[str] = list(p['joints'])
        self.ids: List[int] = list(p['ids'])
        self._cmd_lock = threading.Lock()
        self._command: Optional[List[float]] = None
        self._command_t = 0.0
        self.estop = False
        self._latest: Optional[Tuple[object, Dict[int, ServoSample]]] = None
        self._latest_lock = threading.Lock()
        self.published = 0
        cfg = BusConfig(port=p['port'], baudrate=p['baudrate'], protocol=p['protocol_version'],
                        ids=self.ids, return_delay_time=p['return_delay_time'],
                        watchdog=p['watchdog'] if p['protocol_version'] >= 2.0 else 0.0,
                        latency_ms=p['latency_timer'],
                        timeout_margin_ms=p['packet_timeout_margin'],
                        fast_sync_read=p['fast_sync_read'])
        self.bus = DynamixelBus(cfg)
        self.scalings: Dict[int, JointScaling] = {}
        self._connect_first(p['connect_timeout'])
        try:
            self._setup_ros(cfg)
        except Exception:
            try:
                self.bus.set_torque(False)
            finally:
                self.bus.close()
            raise

    def _setup_ros(self, cfg: BusConfig) -> None:
        p = self.params
        self._build_scalings()
        self._diag_failures: Dict[int, int] = {i: 0 for i in self.ids}

        self.pub_js = self.create_publisher(JointState, '/joint_states', qos.STATE_PUB)
        self.rejects = diag.RejectLog(self, '/arm_controller/commands')
        self.create_subscription(Float64MultiArray, '/arm_controller/commands', self._on_command,
                                 qos.COMMAND)
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)
        self.create_service(Trigger, '~/reboot', self._on_reboot)
        self.create_service(SetBool, '~/set_torque', self._on_set_torque)
        self._gc = self.create_guard_condition(self._publish_latest)

        self.diagnostics = diag.Diagnostics(self, f'dynamixel:{cfg.port}')
        self.diagnostics.add_task('bus', self._diag_bus)
        self.diagnostics.add_task('command', self._diag_command)
        for j, i in zip(self.joints, self.ids):
            self.diagnostics.add_task(f'servo {j} (ID {i})', self._diag_servo_fn(i))
        self.loop = BusLoop(self, self.bus)
        self._report_latency_timer()
        self.loop.start()
        self.get_logger().info(
            f'{len(self.ids)} MX-64 (protocol {cfg.protocol}) on {cfg.port} at {cfg.baudrate} '
            f'bps, IDs {self.ids} -> {self.joints}; bus loop {p["rate"]} Hz')

    # --- start-up -----------------------------------------------------------------------------
    def _connect_first(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.bus.open()
                # Torque stays off (so the Bus Watchdog does not run) until the bus thread's
                # first cycle switches it on with Goal Current 0.
                self.bus.initialise(torque_on=False)
                return
            except ServoMismatch as exc:
                self.bus.close()
                raise StartupError(str(exc)) from exc
            except (BusError, OSError) as exc:
                self.bus.close()
                if time.monotonic() >= deadline:
                    raise StartupError(f'{exc} (gave up after connect_timeout {timeout} s)') \
                        from exc
                self.get_logger().warn(f'start-up: {exc}; retrying',
                                       throttle_duration_sec=1.0)
                time.sleep(min(0.5, max(0.05, timeout / 10.0)))

    def _build_scalings(self) -> None:
        p = self.params
        out = {}
        for k, i in enumerate(self.ids):
            servo_max = self.bus.info[i].max_current or p['current_limit']
            out[i] = JointScaling(p['protocol_version'], p['torque_constants'][k],
                                  p['zero_offsets'][k], p['directions'][k],
                                  min(p['current_limit'], servo_max))
        self.scalings = out

    def on_connected(self) -> None:
        """Call from the bus thread after a (re)initialisation."""
        self._build_scalings()
        self._report_latency_timer()

    def _report_latency_timer(self) -> None:
        lt = self.bus.latency_timer
        if lt is None:
            return
        if lt > 1:
            self.get_logger().warn(
                f'{self.bus.cfg.port}: USB latency timer is {lt} ms; every read waits up to '
                'that long. Set 1 ms (udev rule in docs/dynamixel_arm_driver.md)')

    def _on_params(self, names: List[str]) -> None:
        if {'torque_constants', 'zero_offsets', 'directions', 'current_limit'} & set(names):
            self._build_scalings()

    def joint_of(self, dxl_id: int) -> str:
        """Name of the joint driven by servo ``dxl_id``."""
        return self.joints[self.ids.index(dxl_id)]

    # --- executor side: inputs ----------------------------------------------------------------
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            efforts = parse_command(msg, len(self.joints))
        except MessageError as exc:
            self.rejects.reject(str(exc))
            return
        with self._cmd_lock:
            self._command = [float(x) for x in efforts]
            self._command_t = time.monotonic()

    def clear_command(self) -> None:
        """Forget the last command (zero current until a new one arrives)."""
        with self._cmd_lock:
            self._command = None

    def latest_command(self) -> Tuple[Optional[List[float]], float]:
        """Return (efforts or None, age in s) of the latest valid command."""
        with self._cmd_lock:
            if self._command is None:
                return None, math.inf
            return self._command, time.monotonic() - self._command_t

    def _on_estop(self, msg: Bool) -> None:
        if bool(msg.data) != self.estop:
            self.get_logger().warn('emergency stop ' + ('ACTIVE: torque off' if msg.data else
                                                        'released: torque back on, zero '
                                                        'current until a new command'))
        self.estop = bool(msg.data)
        if self.estop:
            self.clear_command()

    def _on_reboot(self, request: Trigger.Request, response: Trigger.Response):
        req = self.loop.submit(_Request('reboot'), timeout=10.0)
        response.success, response.message = req.ok, req.message
        return response

    def _on_set_torque(self, request: SetBool.Request, response: SetBool.Response):
        req = self.loop.submit(_Request('torque', bool(request.data)))
        response.success, response.message = req.ok, req.message
        return response

    # --- executor side: outputs ---------------------------------------------------------------
    def hand_out(self, stamp, samples: Dict[int, ServoSample]) -> None:
        """Call from the bus thread: store the cycle's samples and wake the executor."""
        with self._latest_lock:
            self._latest = (stamp, samples)
        self._gc.trigger()

    def _publish_latest(self) -> None:
        with self._latest_lock:
            latest, self._latest = self._latest, None
        if latest is None:
            return
        stamp, samples = latest
        pos, vel, eff = [], [], []
        for i in self.ids:
            s, sc = samples[i], self.scalings[i]
            pos.append(sc.position(s.position))
            vel.append(sc.velocity(s.velocity))
            eff.append(sc.effort(s.current))
        self.pub_js.publish(make_joint_state(self.joints, pos, vel, eff, stamp))
        self.published += 1

    # --- diagnostics --------------------------------------------------------------------------
    def _diag_bus(self):
        lp = self.loop
        times = sorted(lp.cycle_times)
        now = time.monotonic()
        recent = [t for t in lp.cycle_stamps if now - t <= 1.0]
        values = {
            'port': self.bus.cfg.port, 'baudrate': self.bus.cfg.baudrate,
            'protocol': self.bus.cfg.protocol, 'state': lp.state, 'cycles': lp.cycles,
            'rate target [Hz]': self.params['rate'], 'rate achieved [Hz]': len(recent),
            'cycle time median [ms]': 1e3 * times[len(times) // 2] if times else 0.0,
            'cycle time p99 [ms]': 1e3 * times[int(0.99 * (len(times) - 1))] if times else 0.0,
            'cycle time max [ms]': 1e3 * times[-1] if times else 0.0,
            'read time last [ms]': 1e3 * self.bus.last_cycle_read_s,
            'write time last [ms]': 1e3 * self.bus.last_cycle_write_s,
            'overruns': lp.overruns, 'reconnects': lp.reconnects,
            'cycles not published (failed reads)': lp.unpublished,
            'joint_states published': self.published,
            'watchdog clears': lp.watchdog_clears,
            'latency timer [ms]': (self.bus.latency_timer if self.bus.latency_timer is not None
                                   else 'not readable (no USB serial sysfs entry)'),
            'low latency mode': self.bus.low_latency_set,
            'read instruction': ('FAST SYNC READ' if self.bus.fast else
                                 'SYNC READ' if self.bus.p2 else 'BULK READ'),
            'last error': lp.last_error or '-',
        }
        if not lp.connected:
            return diag.ERROR, f'disconnected: {lp.last_error}', values
        lt = self.bus.latency_timer
        if lt is not None and lt > 1:
            return diag.WARN, f'latency timer {lt} ms (set 1 ms)', values
        if lp.overruns:
            return diag.WARN, f'{lp.overruns} cycle overruns', values
        return diag.OK, 'running', values

    def _diag_command(self):
        lp = self.loop
        _efforts, age = self.latest_command()
        values = dict(self.rejects.values())
        values.update({'emergency stop': self.estop, 'torque wanted': lp.want_torque,
                       'torque applied': lp.torque_applied, 'command age [s]': age,
                       'timed out (zero current)': lp.timed_out, 'clamped values': lp.clamped,
                       'goals (raw)': str([lp.goals.get(i, 0) for i in self.ids])})
        if self.estop:
            return diag.WARN, 'emergency stop active: torque off', values
        if self.rejects.count:
            return self.rejects.level(), f'{self.rejects.count} commands rejected', values
        if lp.timed_out:
            return diag.OK, 'no recent command: zero current', values
        return diag.OK, 'commands flowing', values

    def _diag_servo_fn(self, dxl_id: int) -> Callable:
        def task():
            s = self.loop.samples[dxl_id]
            c = self.bus.counters[dxl_id]
            info = self.bus.info[dxl_id]
            bits = ct.P2_HW_ERROR_BITS if self.bus.p2 else ct.P1_ERR_BITS
            values = {
                'id': dxl_id, 'model': info.model, 'firmware': info.firmware,
                'voltage [V]': s.voltage, 'temperature [C]': s.temperature,
                'hardware error': f'0x{s.hardware_error:02x} '
                                  f'{ct.decode_bits(s.hardware_error, bits) or "none"}',
                'status error byte': f'0x{s.status_error:02x}',
                'bus watchdog': s.watchdog, 'torque enabled': s.torque_enabled,
                'current [A]': s.current, 'max current [A]': self.scalings[dxl_id].max_current,
                'reads ok': c.ok, 'timeouts': c.timeout, 'corrupt replies': c.corrupt,
                'status packets with error': c.error_status, 're-initialisations': c.reinit,
            }
            if s.hardware_error:
                return diag.ERROR, (f'hardware error 0x{s.hardware_error:02x} '
                                    f'({ct.decode_bits(s.hardware_error, bits)}): call '
                                    '~/reboot'), values
            if not self.loop.connected:
                return diag.STALE, 'bus disconnected', values
            new_failures = c.failures() - self._diag_failures[dxl_id]
            self._diag_failures[dxl_id] = c.failures()
            if new_failures:
                return diag.WARN, (f'{new_failures} failed reads since the last report ('
                                   f'{c.timeout} timeouts, {c.corrupt} corrupt in total)'), values
            if s.temperature >= 70.0:
                return diag.WARN, f'hot: {s.temperature:.0f} C', values
            return diag.OK, 'OK', values
        return task

    # --- spinning ------------------------------------------------------------------------------
    def run(self, executor) -> None:
        """
        Spin until SIGINT/SIGTERM (the ``run_node`` hook).

        The signals only set a flag here: a KeyboardInterrupt raised from a signal handler is
        swallowed when it lands inside a ``__del__`` (seen with rclpy's ``Future.__del__`` after
        service calls), which left the node running after Ctrl-C.
        """
        stop = threading.Event()

        def handler(signum, frame):  # noqa: ARG001 - signal handler signature
            stop.set()

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)

    # --- shutdown -----------------------------------------------------------------------------
    def shutdown_safely(self) -> None:
        """Stop the bus thread; it applies ``on_shutdown`` (torque off or hold) on its way out."""
        loop = getattr(self, 'loop', None)
        if loop is None:
            self.bus.close()
            return
        if not loop.stop():
            self.get_logger().error('bus thread did not stop; torque state unknown')


main = main_for(DynamixelArmDriver)

if __name__ == '__main__':
    main()
