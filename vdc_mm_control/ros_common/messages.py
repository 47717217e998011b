"""Checking incoming messages and building outgoing ones (JointState, Odometry, commands)."""

from __future__ import annotations

import math
from typing import Optional, Sequence

from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from vdc_mm_control.ros_common.errors import MessageError


def stamp_to_sec(stamp: Time) -> float:
    """Return a builtin_interfaces/Time as float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def sec_to_stamp(t: float) -> Time:
    """Return float seconds as builtin_interfaces/Time (rounded to the nanosecond)."""
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def parse_command(msg: Float64MultiArray, n: int) -> np.ndarray:
    """
    Return the efforts of a forward_command_controller-style command, or raise MessageError.

    The command must hold exactly ``n`` finite values (in the receiver's joint order).
    """
    data = msg.data
    if len(data) != n:
        raise MessageError(f'expected {n} values, got {len(data)}')
    out = np.array(data, dtype=float)
    if not np.all(np.isfinite(out)):
        raise MessageError(f'non-finite value in {list(out)}')
    return out


def make_command(values: Sequence[float], labels: Optional[Sequence[str]] = None
                 ) -> Float64MultiArray:
    """Build a Float64MultiArray command; optional ``labels`` name the one dimension."""
    msg = Float64MultiArray()
    msg.data = [float(v) for v in values]
    if labels is not None:
        msg.layout.dim = [MultiArrayDimension(label=','.join(labels), size=len(msg.data),
                                              stride=len(msg.data))]
    return msg


class JointStateCache:
    """
    The latest position/velocity/effort of a fixed list of joints, merged by name.

    Messages may carry any subset of the joints, in any order, plus joints of others (ignored);
    ``/joint_states`` on hardware comes from two drivers. A message whose arrays have
    inconsistent lengths, or with a non-finite position/velocity for one of our joints, is
    rejected whole (MessageError) and nothing is updated.
    """

    def __init__(self, names: Sequence[str]) -> None:
        self.names = list(names)
        self._index = {n: i for i, n in enumerate(self.names)}
        n = len(self.names)
        self.position = np.zeros(n)
        self.velocity = np.zeros(n)
        self.effort = np.zeros(n)
        self.stamp = np.full(n, -math.inf)  # per joint, seconds of the message header

    def update(self, msg: JointState) -> int:
        """Merge ``msg``; return how many of our joints it carried, raise MessageError if bad."""
        names = msg.name
        k = len(names)
        if len(msg.position) != k or len(msg.velocity) != k:
            raise MessageError(
                f'{k} names but {len(msg.position)} positions and {len(msg.velocity)} velocities')
        if len(msg.effort) not in (0, k):
            raise MessageError(f'{k} names but {len(msg.effort)} efforts')
        hits = []
        for j, name in enumerate(names):
            i = self._index.get(name)
            if i is not None:
                p, v = msg.position[j], msg.velocity[j]
                if not (math.isfinite(p) and math.isfinite(v)):
                    raise MessageError(f'non-finite state for joint {name!r}')
                hits.append((i, j))
        if not hits:
            return 0
        t = stamp_to_sec(msg.header.stamp)
        has_effort = len(msg.effort) == k
        for i, j in hits:
            self.position[i] = msg.position[j]
            self.velocity[i] = msg.velocity[j]
            e = msg.effort[j] if has_effort else 0.0
            self.effort[i] = e if math.isfinite(e) else 0.0
            self.stamp[i] = t
        return len(hits)

    def complete(self) -> bool:
        """Return whether every joint has been received at least once."""
        return bool(np.all(np.isfinite(self.stamp)))

    def oldest_stamp(self) -> float:
        """Return the stamp of the least recently updated joint (-inf if one is missing)."""
        return float(np.min(self.stamp)) if len(self.stamp) else math.inf

    def missing(self) -> list:
        """Return the names of joints never received."""
        return [n for n, s in zip(self.names, self.stamp) if not math.isfinite(s)]


def make_joint_state(names: Sequence[str], position: Sequence[float],
                     velocity: Sequence[float], effort: Sequence[float],
                     stamp: Time, frame_id: str = '') -> JointState:
    """Build a JointState with all three arrays filled (rosbag-safe, see conventions §5)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(x) for x in position]
    msg.velocity = [float(x) for x in velocity]
    msg.effort = [float(x) for x in effort]
    return msg


def yaw_to_quaternion(yaw: float):
    """Return (x, y, z, w) of a rotation about z by ``yaw``."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw angle of a quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def make_odometry(stamp: Time, x: float, y: float, yaw: float, v: float, w: float,
                  frame_id: str = 'odom', child_frame_id: str = 'base_link',
                  pose_cov_diag: Sequence[float] = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2),
                  twist_cov_diag: Sequence[float] = (1e-3, 1e6, 1e6, 1e6, 1e6, 1e-2),
                  z: float = 0.0) -> Odometry:
    """Build a planar nav_msgs/Odometry (REP-105: pose in ``odom``, twist in ``base_link``)."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    p = msg.pose.pose.position
    p.x, p.y, p.z = float(x), float(y), float(z)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = yaw_to_quaternion(yaw)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(w)
    pc = [0.0] * 36
    tc = [0.0] * 36
    for i in range(6):
        pc[7 * i] = float(pose_cov_diag[i])
        tc[7 * i] = float(twist_cov_diag[i])
    msg.pose.covariance = pc
    msg.twist.covariance = tc
    return msg


class Float64ArrayTemplate:
    """
    A Float64MultiArray with a fixed layout, serialised once; each publication appends new data.

    Converting a message with many labelled ``layout.dim`` entries costs rclpy ~80 us per
    publish (98 estimates); with the layout serialised once only the doubles are written. The
    template is verified by a round trip at construction (``ok``); publish ``pack(values)`` with
    ``publisher.publish(bytes)``.
    """

    def __init__(self, prototype: Float64MultiArray, size: int) -> None:
        from rclpy.serialization import deserialize_message, serialize_message
        msg = Float64MultiArray()
        msg.layout = prototype.layout
        msg.data = [0.0] * size
        raw = serialize_message(msg)
        self.size = size
        self._head = raw[:len(raw) - 8 * size]
        probe = np.arange(size, dtype=float) * 0.5 - 1.0
        back = deserialize_message(self.pack(probe), Float64MultiArray)
        self.ok = list(back.data) == probe.tolist() and back.layout == msg.layout

    def pack(self, values) -> bytes:
        """Return the serialised message holding ``values`` (little-endian CDR doubles)."""
        return self._head + np.asarray(values, dtype='<f8').tobytes()
