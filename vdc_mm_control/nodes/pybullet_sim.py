"""
The ``pybullet_sim`` node: the simulated robot, with the topics of both hardware drivers.

Publishes, per state (one stamp, the simulated time t): ``/clock``, ``/odom`` (wheel-encoder
odometry), ``/ground_truth/odom``, ``/ground_truth/end_effector``, then ``/joint_states`` last
(all joints, position, velocity and effort = the applied, clamped command). Subscribes
``/wheel_base_controller/commands`` and ``/arm_controller/commands`` (Float64MultiArray in the
order of ``wheel_joints``/``arm_joints``) and the latched ``/emergency_stop``.

``lockstep: true``: after publishing the state at t, wait for one new valid message on each
command topic, apply them for one control period, publish the state at t + period. Without a
complete pair within ``lockstep_timeout`` wall seconds, the same state is published again with
the same stamp and time does not advance. ``lockstep: false``: a steady-clock timer steps at real
time; commands older than ``command_timeout`` give zero effort. docs/simulation.md has details.
"""

from __future__ import annotations

import copy
import math
import os
import struct
import time
from typing import Dict, List, Optional

from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray

from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import diagnostics as diag
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.errors import MessageError, ParameterError
from vdc_mm_control.ros_common.messages import make_odometry, parse_command, sec_to_stamp
from vdc_mm_control.ros_common.node_main import main_for, shutdown_requested
from vdc_mm_control.ros_common.params import ParameterSet, ParamSpec
from vdc_mm_control.sim import sensors
from vdc_mm_control.sim.pybullet_robot import PybulletRobot, SimConfig, SimState

_S = Parameter.Type.STRING_ARRAY
_D = Parameter.Type.DOUBLE_ARRAY

WHEELS = ['wheel_right_joint', 'wheel_left_joint']
ARM = ['arm_joint_1', 'arm_joint_2', 'arm_joint_3']


def _file_exists(path: str) -> Optional[str]:
    if path and not os.path.isfile(path):
        return f'no such file: {path!r}'
    return None


def _display_available(gui: bool) -> Optional[str]:
    # pybullet's GUI connect() exits the process when there is no X server: check first.
    if gui and not (os.environ.get('DISPLAY') or os.environ.get('WAYLAND_DISPLAY')):
        return 'needs a display, but $DISPLAY is not set'
    return None


SPECS = (
    ParamSpec('robot_description_file', '', 'URDF path (empty: the package URDF)',
              read_only=True, check=_file_exists),
    ParamSpec('wheel_joints', WHEELS, 'wheel joints (right, left); [] for a fixed base',
              type=_S, read_only=True),
    ParamSpec('arm_joints', ARM, 'arm joints in chain order', read_only=True, min_length=1),
    ParamSpec('joints', [], 'the joints the sim owns ([] = wheel_joints + arm_joints)', type=_S,
              read_only=True),
    ParamSpec('physics_rate', 1000.0, 'physics steps per simulated second [Hz]', min=50.0,
              max=20000.0, read_only=True),
    ParamSpec('control_period', 0.015, 'commands are held this long [s]; a whole number of '
              'physics steps', min=1e-4, max=1.0, read_only=True),
    ParamSpec('lockstep', True, 'advance only when the commands for the current state arrived',
              read_only=True),
    ParamSpec('lockstep_loop', 'waitset', 'lockstep: waitset (wait on the command topics '
              'directly, fastest) or executor (step in the command callback)',
              choices=('waitset', 'executor'), read_only=True),
    ParamSpec('lockstep_timeout', 0.25, 'lockstep: republish the same state after this many '
              'wall seconds without a complete command pair [s]', min=0.005, max=60.0),
    ParamSpec('command_timeout', 0.5, 'real time: commands older than this give zero effort '
              '[s, wall]', min=0.001, max=60.0),
    ParamSpec('gui', False, 'open the pybullet window (needs a display)', read_only=True,
              check=_display_available),
    ParamSpec('fixed_base', False, 'weld the base to the world (arm-only studies)',
              read_only=True),
    ParamSpec('payload_mass', 0.0, 'unmodelled mass rigidly fixed at payload_link [kg]',
              min=0.0, max=20.0, read_only=True),
    ParamSpec('payload_link', 'ee_link', 'link that carries the payload', read_only=True),
    ParamSpec('initial_joint_positions', [], 'initial joint angles, wheels first [rad] '
              '([] = zeros)', type=_D, read_only=True),
    ParamSpec('initial_base_pose', [0.0, 0.0, 0.0], 'initial base_link [x, y, yaw] in the world '
              '(= odom) frame [m, m, rad]', length=3, read_only=True),
    ParamSpec('wheel_friction', 1.0, 'wheel-ground friction coefficient', min=0.0, max=10.0,
              read_only=True),
    ParamSpec('caster_friction', 0.01, 'caster-ground friction coefficient', min=0.0,
              max=10.0, read_only=True),
    ParamSpec('caster_links', ['caster_link'], 'links that are passive low-friction casters',
              type=_S, read_only=True),
    ParamSpec('wheel_contact', 'sphere', 'wheel collision shape in pybullet (see docs)',
              choices=('sphere', 'cylinder'), read_only=True),
    ParamSpec('joint_friction', True, 'apply the URDF <dynamics friction> (Coulomb)',
              read_only=True),
    ParamSpec('joint_damping', True, 'apply the URDF <dynamics damping>', read_only=True),
    ParamSpec('sensor_quantization', True, 'quantise encoders (12,000/turn) and MX-64 '
              'position (4096/turn) and velocity (0.229 rpm)', read_only=True),
    ParamSpec('wheel_encoder_cpr', sensors.WHEEL_ENCODER_CPR, 'wheel encoder counts per wheel '
              'turn', min=1, read_only=True),
    ParamSpec('arm_position_cpr', sensors.MX64_POSITION_CPR, 'servo position counts per turn',
              min=1, read_only=True),
    ParamSpec('arm_velocity_unit_rpm', sensors.MX64_VELOCITY_UNIT_RPM, 'servo velocity unit '
              '[rpm]', min=1e-6, read_only=True),
    ParamSpec('encoder_velocity_window', 0.01, 'wheel velocity = counts over this window [s]',
              min=1e-4, max=1.0, read_only=True),
    ParamSpec('sensor_noise', False, 'add Gaussian noise to joint positions and velocities',
              read_only=True),
    ParamSpec('position_noise_std', 0.0, 'position noise std [rad] (sensor_noise)', min=0.0,
              read_only=True),
    ParamSpec('velocity_noise_std', 0.0, 'velocity noise std [rad/s] (sensor_noise)', min=0.0,
              read_only=True),
    ParamSpec('noise_seed', 0, 'seed of the sensor noise', min=0, read_only=True),
    ParamSpec('publish_clock', True, 'publish /clock (sim time source)', read_only=True),
    ParamSpec('publish_ground_truth_ee', True, 'publish /ground_truth/end_effector (the true '
              'position of ee_link in the world frame)', read_only=True),
    ParamSpec('ee_link', 'ee_link', 'tool link for /ground_truth/end_effector', read_only=True),
    ParamSpec('serialized_publish', True, 'publish pre-serialised state messages (same bytes, '
              'a fraction of the CPU)', read_only=True),
    ParamSpec('odom_frame', 'odom', 'frame of /odom', read_only=True),
    ParamSpec('world_frame', 'world', 'frame of /ground_truth/odom (coincides with odom at '
              'start)', read_only=True),
    ParamSpec('base_frame', 'base_link', 'child frame of both odometries', read_only=True),
)


def _cross_check(v: dict):
    joints = list(v['wheel_joints']) + list(v['arm_joints'])
    if len(v['wheel_joints']) not in (0, 2):
        return 'wheel_joints', f"must name 0 or 2 joints (right, left), got {v['wheel_joints']}"
    if len(set(joints)) != len(joints):
        return 'arm_joints', f'joint names must be unique, got {joints}'
    if v['joints'] and sorted(v['joints']) != sorted(joints):
        return 'joints', f'must be wheel_joints + arm_joints ({joints}) or [], got {v["joints"]}'
    q0 = v['initial_joint_positions']
    if q0 and len(q0) != len(joints):
        return ('initial_joint_positions',
                f'must have one value per joint, wheels first ({len(joints)}), got {len(q0)}')
    steps = v['control_period'] * v['physics_rate']
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        return 'control_period', ('must be a whole number of physics steps of '
                                  f"{1.0 / v['physics_rate']} s, got {v['control_period']}")
    return None


def _param_of_error(message: str, values: dict) -> str:
    """Name the parameter a PybulletRobot ValueError is about (for the start-up error)."""
    for key, name in (('initial', 'initial_joint_positions'), ('caster', 'caster_links'),
                      ('payload', 'payload_link'), ('control_period', 'control_period'),
                      ('wheel', 'wheel_joints')):
        if key in message:
            return name
    if 'not in the URDF' in message:
        return 'wheel_joints' if any(j in message for j in values['wheel_joints']) \
            else 'arm_joints'
    return 'robot_description_file'


class _CdrTemplate:
    """
    A message serialised once; each publication patches numbers into a copy of the bytes.

    rclpy spends most of a publish converting the Python message (an Odometry: ~50 us of which
    ~45 us conversion); publishing pre-serialised bytes skips that. ``fields`` are attribute
    paths of float64 fields (``'pose.pose.position.x'``, ``'position[2]'``) plus the header
    stamp; everything else (frame ids, names, array lengths) is fixed at construction. The
    offsets are found by serialising marker values, and the template is verified by a round
    trip; if anything does not match, ``ok`` is False and the caller publishes messages.
    """

    def __init__(self, prototype, fields: List[str]) -> None:
        from rclpy.serialization import deserialize_message, serialize_message
        self._type = type(prototype)
        self._fields = list(fields)
        self.ok = False
        self._offsets: List[int] = []
        msg = copy.deepcopy(prototype)
        markers = [float.fromhex(f'0x1.5a5a5a5a5{i:03x}p+77') for i in range(len(fields))]
        for path, value in zip(self._fields, markers):
            _set_path(msg, path, value)
        msg.header.stamp.sec = 0x5A5A5A5A
        msg.header.stamp.nanosec = 0x3A5A5A5B
        raw = serialize_message(msg)
        try:
            for value in markers:
                self._offsets.append(_unique_offset(raw, struct.pack('<d', value)))
            self._sec = _unique_offset(raw, struct.pack('<i', 0x5A5A5A5A))
            self._nsec = _unique_offset(raw, struct.pack('<I', 0x3A5A5A5B))
        except ValueError:
            return
        self._raw = raw
        # round trip with other values
        values = [0.125 * (i + 1) - 3.0 for i in range(len(fields))]
        for path, value in zip(self._fields, values):
            _set_path(msg, path, value)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
        back = deserialize_message(self.pack(12, 345, values), self._type)
        self.ok = back == msg

    def pack(self, sec: int, nanosec: int, values) -> bytes:
        """Return the serialised message with the stamp and the field values."""
        buf = bytearray(self._raw)
        struct.pack_into('<i', buf, self._sec, sec)
        struct.pack_into('<I', buf, self._nsec, nanosec)
        for off, value in zip(self._offsets, values):
            struct.pack_into('<d', buf, off, value)
        return bytes(buf)


def _set_path(msg, path: str, value: float) -> None:
    obj = msg
    parts = path.split('.')
    for part in parts[:-1]:
        obj = getattr(obj, part)
    last = parts[-1]
    if last.endswith(']'):
        name, index = last[:-1].split('[')
        getattr(obj, name)[int(index)] = value
    else:
        setattr(obj, last, value)


def _unique_offset(raw: bytes, pattern: bytes) -> int:
    first = raw.find(pattern)
    if first < 0 or raw.find(pattern, first + 1) >= 0:
        raise ValueError('marker not found exactly once')
    return first


class PybulletSim(Node):
    """The simulated robot node (thin: physics and sensors live in vdc_mm_control.sim)."""

    def __init__(self) -> None:
        super().__init__('pybullet_sim')
        if self.get_parameter('use_sim_time').value:
            # The sim is the time source: it would only receive its own /clock.
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, False)])
            self.get_logger().info('use_sim_time ignored: pybullet_sim publishes /clock')
        self.params = ParameterSet(self, SPECS, cross_check=_cross_check)
        v = self.params.values
        self.wheel_joints: List[str] = list(v['wheel_joints'])
        self.arm_joints: List[str] = list(v['arm_joints'])
        self.lockstep: bool = v['lockstep']
        config = SimConfig(
            urdf_path=v['robot_description_file'] or default_urdf(),
            wheel_joints=self.wheel_joints, arm_joints=self.arm_joints,
            physics_rate=v['physics_rate'], control_period=v['control_period'],
            initial_joint_positions=v['initial_joint_positions'] or None,
            initial_base_pose=v['initial_base_pose'], payload_mass=v['payload_mass'],
            payload_link=v['payload_link'], ee_link=v['ee_link'],
            caster_links=v['caster_links'], gui=v['gui'],
            fixed_base=v['fixed_base'], wheel_friction=v['wheel_friction'],
            caster_friction=v['caster_friction'], wheel_contact=v['wheel_contact'],
            joint_friction=v['joint_friction'], joint_damping=v['joint_damping'],
            quantize_sensors=v['sensor_quantization'],
            wheel_encoder_cpr=v['wheel_encoder_cpr'], arm_position_cpr=v['arm_position_cpr'],
            arm_velocity_unit_rpm=v['arm_velocity_unit_rpm'],
            encoder_velocity_window=v['encoder_velocity_window'],
            position_noise_std=v['position_noise_std'] if v['sensor_noise'] else 0.0,
            velocity_noise_std=v['velocity_noise_std'] if v['sensor_noise'] else 0.0,
            noise_seed=v['noise_seed'])
        try:
            self.robot = PybulletRobot(config)
        except ValueError as exc:
            raise ParameterError(_param_of_error(str(exc), v), str(exc)) from exc
        self.names = self.robot.names
        self.nw = len(self.wheel_joints)
        self._frames = (v['odom_frame'], v['world_frame'], v['base_frame'])

        self.pub_clock = (self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
                          if v['publish_clock'] else None)
        self.pub_odom = self.create_publisher(Odometry, '/odom', qos.STATE_PUB)
        self.pub_truth = self.create_publisher(Odometry, '/ground_truth/odom', qos.STATE_PUB)
        self.pub_ee = None
        if v['publish_ground_truth_ee']:
            if self.robot.ee_index is None:
                raise ParameterError('ee_link', f"{v['ee_link']!r} is not a link of the URDF")
            self.pub_ee = self.create_publisher(PointStamped, '/ground_truth/end_effector',
                                                qos.STATE_PUB)
        self.pub_joints = self.create_publisher(JointState, '/joint_states', qos.STATE_PUB)

        # Latest valid command per group: (efforts, wall receive time); in lockstep only those
        # received since the first publication of the current state count.
        self._cmd: Dict[str, Optional[np.ndarray]] = {'wheel': None, 'arm': None}
        self._cmd_wall: Dict[str, float] = {'wheel': -math.inf, 'arm': -math.inf}
        self._sizes = {'wheel': self.nw, 'arm': len(self.arm_joints)}
        self.rejects = {'wheel': diag.RejectLog(self, '/wheel_base_controller/commands'),
                        'arm': diag.RejectLog(self, '/arm_controller/commands')}
        self.estop = False
        self.republished = 0
        self.steps = 0
        self.stale_steps = 0
        self.extra_commands = 0
        self._warned_other = False
        self._wall_start = time.monotonic()
        self._last_pub_wall = -math.inf
        # In the wait-set lockstep loop (see run()) the command subscriptions live on a private
        # node that no executor spins: run() waits on them directly.
        self._fast = self.lockstep and v['lockstep_loop'] == 'waitset'
        self._cmd_node = Node('_pybullet_sim_commands', context=self.context,
                              start_parameter_services=False) if self._fast else self
        self._cmd_subs = []
        for group, topic in (('wheel', '/wheel_base_controller/commands'),
                             ('arm', '/arm_controller/commands')):
            if self._sizes[group]:
                sub = self._cmd_node.create_subscription(
                    Float64MultiArray, topic, lambda m, g=group: self._on_command(g, m),
                    qos.COMMAND)
                self._cmd_subs.append((group, sub))
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            period = min(max(v['lockstep_timeout'] / 4.0, 0.005), 0.25)
            self.timer = self.create_timer(period, self._watchdog, clock=steady)
        else:
            self.timer = self.create_timer(self.robot.control_period, self._realtime_step,
                                           clock=steady)
        self.diagnostics = diag.Diagnostics(self, hardware_id='pybullet')
        self.diagnostics.add_task('simulation', self._diag_sim)
        self.diagnostics.add_task('commands', self._diag_commands)
        self._make_messages()
        self._publish(self.robot.state())
        self.get_logger().info(
            f"pybullet_sim ready: {len(self.names)} joints, physics {v['physics_rate']:g} Hz, "
            f'control period {self.robot.control_period:g} s, '
            f"{'lockstep' if self.lockstep else 'real time'}, payload {v['payload_mass']:g} kg")

    # ------------------------------------------------------------------ inputs
    def _on_command(self, group: str, msg: Float64MultiArray) -> None:
        try:
            efforts = parse_command(msg, self._sizes[group])
        except MessageError as exc:
            self.rejects[group].reject(str(exc))
            return
        if self.lockstep and self._cmd[group] is not None:
            self.extra_commands += 1
        self._cmd[group] = efforts
        self._cmd_wall[group] = time.monotonic()
        if self.lockstep and all(c is not None for g, c in self._cmd.items()
                                 if self._sizes[g] > 0):
            self._advance(self._efforts())

    def _on_estop(self, msg: Bool) -> None:
        if bool(msg.data) != self.estop:
            self.estop = bool(msg.data)
            if self.estop:
                self.get_logger().warn('emergency stop ENGAGED: zero effort')
            else:
                self.get_logger().info('emergency stop released')

    # ------------------------------------------------------------------ stepping
    def _efforts(self) -> np.ndarray:
        out = np.zeros(len(self.names))
        if self.estop:
            return out
        if self.nw and self._cmd['wheel'] is not None:
            out[:self.nw] = self._cmd['wheel']
        if self._cmd['arm'] is not None:
            out[self.nw:] = self._cmd['arm']
        return out

    def _advance(self, efforts: np.ndarray) -> None:
        state = self.robot.step(efforts)
        self.steps += 1
        if self.lockstep:
            self._cmd['wheel'] = None
            self._cmd['arm'] = None
        self._publish(state)

    def _watchdog(self) -> None:
        if time.monotonic() - self._last_pub_wall >= self.params['lockstep_timeout']:
            self.republished += 1
            self._publish(self.robot.state())

    def _realtime_step(self) -> None:
        now = time.monotonic()
        timeout = self.params['command_timeout']
        stale = False
        for group in ('wheel', 'arm'):
            if self._sizes[group] and now - self._cmd_wall[group] > timeout:
                self._cmd[group] = None
                stale = True
        if stale:
            self.stale_steps += 1
        self._advance(self._efforts())

    # ------------------------------------------------------------------ outputs
    _ODOM_FIELDS = ['pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z',
                    'pose.pose.orientation.w', 'twist.twist.linear.x', 'twist.twist.angular.z']
    _TRUTH_FIELDS = ['pose.pose.position.' + c for c in 'xyz'] + \
        ['pose.pose.orientation.' + c for c in 'xyzw'] + \
        ['twist.twist.linear.' + c for c in 'xyz'] + ['twist.twist.angular.' + c for c in 'xyz']

    _EE_FIELDS = ['point.x', 'point.y', 'point.z']

    def _make_messages(self) -> None:
        """Allocate the outgoing messages once, and their serialised templates."""
        odom_frame, world_frame, base_frame = self._frames
        n = len(self.names)
        self._msg_clock = ClockMsg()
        self._msg_odom = make_odometry(sec_to_stamp(0.0), 0.0, 0.0, 0.0, 0.0, 0.0,
                                       frame_id=odom_frame, child_frame_id=base_frame)
        self._msg_truth = Odometry()
        self._msg_truth.header.frame_id = world_frame
        self._msg_truth.child_frame_id = base_frame
        self._msg_ee = PointStamped()
        self._msg_ee.header.frame_id = world_frame
        self._msg_joints = JointState()
        self._msg_joints.name = list(self.names)
        self._msg_joints.position = [0.0] * n
        self._msg_joints.velocity = [0.0] * n
        self._msg_joints.effort = [0.0] * n
        joint_fields = [f'{a}[{i}]' for a in ('position', 'velocity', 'effort') for i in range(n)]
        self._cdr = None
        if self.params['serialized_publish']:
            templates = (_CdrTemplate(self._msg_odom, self._ODOM_FIELDS),
                         _CdrTemplate(self._msg_truth, self._TRUTH_FIELDS),
                         _CdrTemplate(self._msg_joints, joint_fields),
                         _CdrTemplate(self._msg_ee, self._EE_FIELDS))
            if all(t.ok for t in templates):
                self._cdr = templates
            else:
                self.get_logger().warn('serialised message templates failed their round trip: '
                                       'publishing messages')

    def _publish(self, s: SimState) -> None:
        stamp = sec_to_stamp(s.time)
        if self.pub_clock is not None:
            self._msg_clock.clock = stamp
            self.pub_clock.publish(self._msg_clock)
        x, y, yaw, v, w = s.odom.tolist()
        odom = [x, y, math.sin(0.5 * yaw), math.cos(0.5 * yaw), v, w]
        truth = (s.base_position.tolist() + s.base_orientation.tolist()
                 + s.base_linear_velocity.tolist() + s.base_angular_velocity.tolist())
        joints = s.position.tolist() + s.velocity.tolist() + s.effort.tolist()
        if self._cdr is not None:
            sec, nsec = stamp.sec, stamp.nanosec
            self.pub_odom.publish(self._cdr[0].pack(sec, nsec, odom))
            self.pub_truth.publish(self._cdr[1].pack(sec, nsec, truth))
            if self.pub_ee is not None:
                self.pub_ee.publish(self._cdr[3].pack(sec, nsec, s.ee_position.tolist()))
            self.pub_joints.publish(self._cdr[2].pack(sec, nsec, joints))
        else:
            for msg, fields, values, pub in (
                    (self._msg_odom, self._ODOM_FIELDS, odom, self.pub_odom),
                    (self._msg_truth, self._TRUTH_FIELDS, truth, self.pub_truth)):
                msg.header.stamp = stamp
                for path, value in zip(fields, values):
                    _set_path(msg, path, value)
                pub.publish(msg)
            if self.pub_ee is not None:
                m = self._msg_ee
                m.header.stamp = stamp
                m.point.x, m.point.y, m.point.z = s.ee_position.tolist()
                self.pub_ee.publish(m)
            m = self._msg_joints
            m.header.stamp = stamp
            n = len(self.names)
            m.position, m.velocity, m.effort = joints[:n], joints[n:2 * n], joints[2 * n:]
            self.pub_joints.publish(m)
        self._last_pub_wall = time.monotonic()

    # ------------------------------------------------------------------ diagnostics
    def _diag_sim(self):
        wall = max(time.monotonic() - self._wall_start, 1e-9)
        t = self.robot.time
        level = diag.OK
        if self.estop:
            level, message = diag.WARN, 'emergency stop: zero effort'
        elif self.lockstep:
            waiting = [g for g, c in self._cmd.items() if self._sizes[g] and c is None]
            message = f'lockstep, t = {t:.3f} s'
            if waiting and time.monotonic() - self._last_pub_wall >= \
                    self.params['lockstep_timeout']:
                message += ', waiting for ' + ' and '.join(waiting) + ' commands'
        else:
            message = f'real time, t = {t:.3f} s'
            if self.stale_steps:
                level = diag.WARN
                message += f', {self.stale_steps} steps with stale commands (zero effort)'
        values = {'sim_time': t, 'control_steps': self.steps,
                  'control_steps_per_s': self.steps / wall, 'real_time_factor': t / wall,
                  'lockstep': self.lockstep, 'republished_states': self.republished,
                  'extra_commands': self.extra_commands, 'stale_steps': self.stale_steps,
                  'emergency_stop': self.estop}
        others = self.count_publishers('/joint_states') - 1
        values['other /joint_states publishers'] = others
        if others > 0:
            # e.g. a sim left over from an earlier run on the same ROS_DOMAIN_ID
            level = diag.ERROR
            message += f', {others} other node(s) publish /joint_states: states get mixed'
            if not self._warned_other:
                self._warned_other = True
                self.get_logger().error(
                    f'{others} other publisher(s) of /joint_states on this domain: the '
                    'controller will mix their states with ours (a leftover simulator?)')
        for name, count in zip(self.names, self.robot.clamp_counts):
            values[f'{name} clamped'] = int(count)
        if self.robot.clamp_counts.any() and level == diag.OK:
            level = diag.WARN
            message += ', efforts clamped to the URDF limits'
        return level, message, values

    def _diag_commands(self):
        values: Dict[str, object] = {}
        level = diag.OK
        for log in self.rejects.values():
            values.update(log.values())
            if log.count:
                level = diag.WARN
        total = sum(log.count for log in self.rejects.values())
        message = f'{total} commands rejected' if total else 'commands OK'
        return level, message, values

    def run(self, executor) -> None:
        """
        Spin (called by run_node).

        Lockstep with ``lockstep_loop: waitset``: wait directly on the two command subscriptions
        (an rclpy wait set with nothing else in it: a fraction of an executor's per-wake cost),
        take and handle the commands (which steps the physics and publishes), and give the
        executor a non-blocking turn every 10 ms for timers, parameters and the e-stop.
        Otherwise: the executor alone, the step happening inside the command callback.
        """
        import rclpy
        if not self._fast:
            while rclpy.ok() and not shutdown_requested():
                executor.spin_once(timeout_sec=0.05)
            return
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        subs = self._cmd_subs
        wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, self.context.handle)
        service_period = 0.01
        next_service = 0.0
        while rclpy.ok() and not shutdown_requested():
            wait_set.clear_entities()
            for _, sub in subs:
                wait_set.add_subscription(sub.handle)
            wait_set.wait(int(service_period * 1e9))
            ready = wait_set.get_ready_entities('subscription')
            for group, sub in subs:
                if sub.handle.pointer in ready:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                    if taken is not None:
                        self._on_command(group, taken[0])
            now = time.monotonic()
            if now >= next_service:
                next_service = now + service_period
                executor.spin_once(timeout_sec=0.0)

    def shutdown_safely(self) -> None:
        """Stop stepping and close the physics client."""
        self.timer.cancel()
        if self._cmd_node is not self:
            self._cmd_node.destroy_node()
        self.robot.close()


main = main_for(PybulletSim)

if __name__ == '__main__':
    main()
