"""
The messages the simulated robot publishes for one state, in the order it publishes them.

Used by the ``pybullet_sim`` node (which publishes them) and by the in-process batch runner
(which hands them to the controller and the planner and writes them to its bag), so both see
the same values. Per state, all with the publish instant as stamp unless said otherwise:
``/clock``; ``/localization/odom`` (the world poses delivered by now, each stamped with its
measurement time); ``/odom`` (the encoder odometry of the wheel sample, stamped with that
sample's time); ``/ground_truth/odom``; ``/ground_truth/end_effector``; ``/joint_states`` once
per driver group, the wheels first and the arm last, each stamped with its sample time (a
sample from before t = 0 is of the initial state, held since: stamped 0).

With ``serialized`` the state messages are pre-serialised CDR templates with the numbers
patched in (the same bytes, a fraction of the CPU: rclpy spends most of a publish converting the
Python message); otherwise message objects.
"""

from __future__ import annotations

import copy
import math
import struct
from typing import List, Sequence, Tuple

from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from vdc_mm_control.ros_common.messages import make_odometry, sec_to_stamp

ODOM_FIELDS = ['pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.z',
               'pose.pose.orientation.w', 'twist.twist.linear.x', 'twist.twist.angular.z']
TRUTH_FIELDS = (['pose.pose.position.' + c for c in 'xyz']
                + ['pose.pose.orientation.' + c for c in 'xyzw']
                + ['twist.twist.linear.' + c for c in 'xyz']
                + ['twist.twist.angular.' + c for c in 'xyz'])
EE_FIELDS = ['point.x', 'point.y', 'point.z']


class StateMessages:
    """
    Builds the messages of a simulated state (see the module docstring).

    ``names``: the joints, ``n_wheels`` wheels first; ``frames``: (odom, world, base) frame ids.
    :meth:`build` returns one payload per entry of :attr:`topics` (a topic may repeat).
    """

    def __init__(self, names: Sequence[str], n_wheels: int, frames: Tuple[str, str, str],
                 serialized: bool = True) -> None:
        """Allocate the prototypes (and the serialised templates if ``serialized``)."""
        self.names = list(names)
        self.n_wheels = nw = int(n_wheels)
        odom_frame, world_frame, base_frame = self.frames = tuple(frames)
        n = len(self.names)
        spans = (('wheel', 0, nw), ('arm', nw, n))
        self.groups = [(g, lo, hi) for g, lo, hi in spans if hi > lo]
        self._odom = make_odometry(sec_to_stamp(0.0), 0.0, 0.0, 0.0, 0.0, 0.0,
                                   frame_id=odom_frame, child_frame_id=base_frame)
        self._truth = Odometry()
        self._truth.header.frame_id = world_frame
        self._truth.child_frame_id = base_frame
        self._ee = PointStamped()
        self._ee.header.frame_id = world_frame
        self._joints = {}
        for g, lo, hi in self.groups:
            m = JointState()
            m.name = self.names[lo:hi]
            m.position = m.velocity = m.effort = [0.0] * (hi - lo)
            self._joints[g] = m
        self._cdr = None
        if serialized:
            templates = {'odom': CdrTemplate(self._odom, ODOM_FIELDS),
                         'truth': CdrTemplate(self._truth, TRUTH_FIELDS),
                         'ee': CdrTemplate(self._ee, EE_FIELDS)}
            for g, lo, hi in self.groups:
                templates[g] = CdrTemplate(self._joints[g], [
                    f'{a}[{i}]' for a in ('position', 'velocity', 'effort')
                    for i in range(hi - lo)])
            if all(t.ok for t in templates.values()):
                self._cdr = templates

    @property
    def serialized(self) -> bool:
        """Return whether the state messages are pre-serialised."""
        return self._cdr is not None

    @property
    def topics(self) -> List[str]:
        """Return the topic of each payload :meth:`build` returns, in order (world poses: one)."""
        return (['/clock', '/localization/odom', '/odom', '/ground_truth/odom',
                 '/ground_truth/end_effector'] + ['/joint_states'] * len(self.groups))

    def build(self, s) -> list:
        """
        Return the payloads of state ``s`` (a LoopState) in the order of :attr:`topics`.

        The world-pose entry is a list of messages (possibly empty); every other entry is one
        message object or one serialised message (bytes).
        """
        stamp = sec_to_stamp(s.time)
        clock = ClockMsg(clock=stamp)
        world = [make_odometry(sec_to_stamp(t), x, y, yaw, 0.0, 0.0, frame_id=self.frames[1],
                               child_frame_id=self.frames[2], z=float(s.base_position[2]))
                 for t, (x, y, yaw) in s.localization]
        x, y, yaw, v, w = s.odom.tolist()
        odom = [x, y, math.sin(0.5 * yaw), math.cos(0.5 * yaw), v, w]
        truth = (s.base_position.tolist() + s.base_orientation.tolist()
                 + s.base_linear_velocity.tolist() + s.base_angular_velocity.tolist())
        odom_stamp = sec_to_stamp(max(0.0, s.sample_times.get('wheel', s.time)))
        groups = [(g, sec_to_stamp(max(0.0, s.sample_times[g])),
                   s.position[lo:hi].tolist() + s.velocity[lo:hi].tolist()
                   + s.effort[lo:hi].tolist()) for g, lo, hi in self.groups]
        ee = s.ee_position.tolist()
        cdr = self._cdr
        if cdr is not None:
            out = [clock, world, cdr['odom'].pack(odom_stamp.sec, odom_stamp.nanosec, odom),
                   cdr['truth'].pack(stamp.sec, stamp.nanosec, truth),
                   cdr['ee'].pack(stamp.sec, stamp.nanosec, ee)]
            out += [cdr[g].pack(st.sec, st.nanosec, values) for g, st, values in groups]
            return out
        out = [clock, world, _filled(self._odom, ODOM_FIELDS, odom, odom_stamp),
               _filled(self._truth, TRUTH_FIELDS, truth, stamp),
               _filled(self._ee, EE_FIELDS, ee, stamp)]
        for g, st, values in groups:
            proto = self._joints[g]
            m = copy.copy(proto)      # shallow: the header must be its own, not the prototype's
            m.header = Header(stamp=st, frame_id=proto.header.frame_id)
            k = len(m.name)
            m.position, m.velocity, m.effort = values[:k], values[k:2 * k], values[2 * k:]
            out.append(m)
        return out


def _clone(prototype):
    """Return a copy of a prototype message (Odometry, PointStamped: 30x faster than deepcopy)."""
    if isinstance(prototype, Odometry):
        msg = Odometry()
        msg.header.frame_id = prototype.header.frame_id
        msg.child_frame_id = prototype.child_frame_id
        msg.pose.covariance = prototype.pose.covariance.copy()
        msg.twist.covariance = prototype.twist.covariance.copy()
        return msg
    if isinstance(prototype, PointStamped):
        msg = PointStamped()
        msg.header.frame_id = prototype.header.frame_id
        return msg
    return copy.deepcopy(prototype)


def _filled(prototype, fields: Sequence[str], values: Sequence[float], stamp):
    msg = _clone(prototype)
    msg.header.stamp = stamp
    for path, value in zip(fields, values):
        set_path(msg, path, value)
    return msg


class CdrTemplate:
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
            set_path(msg, path, value)
        msg.header.stamp.sec = 0x5A5A5A5A
        msg.header.stamp.nanosec = 0x3A5A5A5B
        raw = serialize_message(msg)
        try:
            for value in markers:
                self._offsets.append(unique_offset(raw, struct.pack('<d', value)))
            self._sec = unique_offset(raw, struct.pack('<i', 0x5A5A5A5A))
            self._nsec = unique_offset(raw, struct.pack('<I', 0x3A5A5A5B))
        except ValueError:
            return
        self._raw = raw
        # round trip with other values
        values = [0.125 * (i + 1) - 3.0 for i in range(len(fields))]
        for path, value in zip(self._fields, values):
            set_path(msg, path, value)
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


def set_path(msg, path: str, value: float) -> None:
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


def unique_offset(raw: bytes, pattern: bytes) -> int:
    first = raw.find(pattern)
    if first < 0 or raw.find(pattern, first + 1) >= 0:
        raise ValueError('marker not found exactly once')
    return first
