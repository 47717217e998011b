"""
Checking incoming messages and building outgoing ones (JointState, Odometry, commands, ...).

The nodes and the in-process batch runner convert between messages and values through these
functions only, so both see the same numbers (stamps rounded to the nanosecond, yaw through the
quaternion).
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.duration import Duration
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vdc_mm_control.control.joint_states import JointStateBuffer
from vdc_mm_control.errors import MessageError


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


class JointStateCache(JointStateBuffer):
    """
    A :class:`~vdc_mm_control.control.joint_states.JointStateBuffer` fed with JointState messages.

    Messages may carry any subset of the joints, in any order, plus joints of others (ignored);
    ``/joint_states`` on hardware comes from two drivers. A malformed message is rejected whole
    (MessageError) and nothing is updated.
    """

    def update(self, msg: JointState, wall: float = math.nan,
               on_went_back: Optional[Callable[[float], None]] = None) -> int:
        """
        Merge ``msg``; return how many of our joints it carried, raise MessageError if bad.

        ``on_went_back``: as in :meth:`JointStateBuffer.merge` (a valid message older than the
        last one of its joints: its source restarted).
        """
        return len(self.merge(msg.name, msg.position, msg.velocity, msg.effort,
                              stamp_to_sec(msg.header.stamp), wall, on_went_back))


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


#: How far |q|^2 of an orientation may be off 1 (an unset orientation is all zeros: |q|^2 = 0).
QUATERNION_TOLERANCE = 1e-3


def planar_pose(msg: Odometry) -> tuple:
    """
    Return (stamp [s], (x [m], y [m], yaw [rad])) of an Odometry message's pose.

    Raises MessageError for a non-finite position or orientation, or an orientation that is not a
    unit quaternion (| |q|^2 - 1 | > QUATERNION_TOLERANCE): its yaw would mean nothing.
    """
    p = msg.pose.pose
    o = p.orientation
    values = (p.position.x, p.position.y, o.x, o.y, o.z, o.w)
    if not all(math.isfinite(v) for v in values):
        raise MessageError('non-finite pose')
    if abs(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w - 1.0) > QUATERNION_TOLERANCE:
        raise MessageError('orientation is not a unit quaternion')
    return (stamp_to_sec(msg.header.stamp),
            (p.position.x, p.position.y, quaternion_to_yaw(o.x, o.y, o.z, o.w)))


def joint_trajectory_message(names: Sequence[str], times: Sequence[float], positions,
                             velocities, accelerations, stamp: float, frame_id: str,
                             delay: float = 0.0) -> JointTrajectory:
    """
    Build a JointTrajectory: one point per knot, ``time_from_start`` = times + delay [s].

    ``stamp`` [s]: when time 0 of the trajectory is (0: start at once). The times are rounded to
    the nanosecond, as the message holds them.
    """
    msg = JointTrajectory()
    msg.header.stamp = sec_to_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.joint_names = list(names)
    points = []
    for k in range(len(times)):
        pt = JointTrajectoryPoint()
        pt.positions = np.asarray(positions[k], dtype=float).tolist()
        pt.velocities = np.asarray(velocities[k], dtype=float).tolist()
        pt.accelerations = np.asarray(accelerations[k], dtype=float).tolist()
        pt.time_from_start = Duration(
            nanoseconds=int(round((float(times[k]) + delay) * 1e9))).to_msg()
        points.append(pt)
    msg.points = points
    return msg


def joint_trajectory_arrays(msg: JointTrajectory) -> tuple:
    """
    Return (names, times [s], positions, velocities or None, accelerations or None, stamp [s]).

    Velocities (and accelerations) may be left empty in every point; otherwise every point needs
    one per joint. Raises MessageError naming the problem (the values are checked further by
    :func:`vdc_mm_control.control.reference.validate_trajectory`).
    """
    k = len(msg.joint_names)

    def field(attr: str, required: bool):
        rows = [getattr(pt, attr) for pt in msg.points]
        if not required and all(len(r) == 0 for r in rows):
            return None
        if any(len(r) != k for r in rows):
            raise MessageError(f'every point needs {k} {attr}')
        return np.array(rows, dtype=float).reshape(len(rows), k)
    positions = field('positions', True)
    velocities = field('velocities', False)
    accelerations = field('accelerations', False) if velocities is not None else None
    times = [pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec for pt in msg.points]
    return (list(msg.joint_names), times, positions, velocities, accelerations,
            stamp_to_sec(msg.header.stamp))


def path_message(points, times: Sequence[float], stamp: float, frame_id: str) -> Path:
    """Build a nav_msgs/Path through ``points`` [m], pose k stamped ``stamp + times[k]``."""
    path = Path()
    path.header.stamp = sec_to_stamp(stamp)
    path.header.frame_id = frame_id
    poses = []
    for point, t in zip(points, times):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = sec_to_stamp(stamp + float(t))
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (float(v) for v in point)
        ps.pose.orientation.w = 1.0
        poses.append(ps)
    path.poses = poses
    return path


def plan_messages(result, stamp: float, frame_id: str, delay: float) -> tuple:
    """
    Return the JointTrajectory and the desired Path of a plan, stamped ``stamp`` [s].

    ``result``: a :class:`~vdc_mm_control.planning.planner.PlanResult`; ``delay`` [s] is added
    to every ``time_from_start`` (the trajectory_node's ``start_delay``).
    """
    traj = result.trajectory
    traj_msg = joint_trajectory_message(traj.names, traj.times, traj.positions, traj.velocities,
                                        traj.accelerations, stamp, frame_id, delay)
    path_msg = path_message(result.ee_desired, [delay + float(t) for t in traj.times], stamp,
                            frame_id)
    return traj_msg, path_msg
