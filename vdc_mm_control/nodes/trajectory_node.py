"""
trajectory_node: waypoints -> end-effector trajectory -> mobile-manipulator IK -> joint trajectory.

Thin rclpy wrapper over :mod:`vdc_mm_control.planning`. Waits for the measured state
(``/joint_states`` with all its joints and, with a mobile base, ``/odom``), plans once from it and
publishes, latched (transient local), ``/vdc_controller/joint_trajectory`` (wheels first, then the
arm; header.stamp = the stamp of the joint state it planned from) and
``/trajectory_node/desired_path``. Re-plans from the latest measured state on a nav_msgs/Path on
``/trajectory_node/path``, on the ``~/replan`` service and on a live change of ``waypoints`` or
``duration``. A plan that fails (unreachable waypoint, IK failure, joint limit) is logged as an
error and reported on ``/diagnostics``; nothing is published then.
"""

from __future__ import annotations

import math
from typing import List, Optional

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from vdc_mm_control.planning import (IkSettings, KinematicsError, MobileManipulatorKinematics,
                                     PlanningError, RobotState, TrajectoryPlanner)
from vdc_mm_control.planning.mobile_ik import START_MODES
from vdc_mm_control.planning.paths import validate_waypoints
from vdc_mm_control.planning.planner import PlanResult, replay_end_effector
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import diagnostics as diag
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.errors import MessageError, ParameterError
from vdc_mm_control.ros_common.messages import (JointStateCache, quaternion_to_yaw,
                                                sec_to_stamp, stamp_to_sec)
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet, ParamSpec

SEED_WAYPOINTS = [0.14, -0.02, 0.4214, 7.8, -0.28, 0.4759]
_D = IkSettings()


def _check_waypoints(value: List[float]) -> Optional[str]:
    """Return why a flat x, y, z list is not a valid set of waypoints, or None."""
    try:
        validate_waypoints(value)
    except PlanningError as exc:
        return str(exc)
    return None


SPECS = (
    ParamSpec('robot_description_file', '', 'URDF path; empty: the package URDF',
              read_only=True),
    ParamSpec('waypoints', SEED_WAYPOINTS,
              'end-effector waypoints, x, y, z triples in the world (odom) frame [m]',
              min_length=6, check=_check_waypoints),
    ParamSpec('duration', 40.0, 'duration of the trajectory [s]', min=0.01, max=1.0e5),
    ParamSpec('wheel_joints', ['wheel_right_joint', 'wheel_left_joint'],
              'driven wheels (right, left); empty for a fixed base',
              type=Parameter.Type.STRING_ARRAY, read_only=True),
    ParamSpec('arm_joints', ['arm_joint_1', 'arm_joint_2', 'arm_joint_3'],
              'arm joints in chain order (base to tip)', read_only=True, min_length=1),
    ParamSpec('ee_frame', 'ee_link', 'URDF frame of the tool point', read_only=True),
    ParamSpec('wheel_radius', 0.0, 'wheel radius [m]; 0: the wheel collision cylinder',
              min=0.0, max=10.0, read_only=True),
    ParamSpec('sample_period', 0.02, 'spacing of the trajectory points [s]', min=0.001,
              max=1.0),
    ParamSpec('start_delay', 0.0, 'added to every time_from_start [s]', min=0.0, max=60.0),
    ParamSpec('comfortable_posture', [], 'arm posture the null-space motion keeps [rad]; '
              'empty: the start posture q_d(0)', type=Parameter.Type.DOUBLE_ARRAY),
    ParamSpec('start_mode', _D.start_mode, 'how q_d(0) reaches the first waypoint from the '
              'measured state: arm only, arm + base yaw, auto (arm, then arm_yaw)',
              choices=START_MODES),
    ParamSpec('position_gain', _D.position_gain, 'CLIK gain on the tool-point error [1/s]',
              min=0.0, max=1000.0),
    ParamSpec('posture_gain', _D.posture_gain, 'null-space gain towards the comfortable '
              'posture [1/s]', min=0.0, max=100.0),
    ParamSpec('arm_weight', _D.arm_weight, 'cost of arm motion relative to the platform [-]',
              min=1e-6, max=1e6),
    ParamSpec('base_weight', _D.base_weight, 'cost of platform motion [-]', min=1e-6,
              max=1e6),
    ParamSpec('damping', _D.damping, 'maximal damping of the damped least squares [-]',
              min=0.0, max=10.0),
    ParamSpec('singular_threshold', _D.singular_threshold,
              'singular value below which damping starts [-]', min=1e-9, max=10.0),
    ParamSpec('limit_margin', _D.limit_margin, 'joint-limit repulsion zone [rad]', min=1e-3,
              max=1.0),
    ParamSpec('limit_gain', _D.limit_gain, 'joint-limit repulsion gain [1/s]', min=0.0,
              max=1000.0),
    ParamSpec('plan_on_start', True, 'plan from the first complete measured state'),
    ParamSpec('odom_frame', 'odom', 'frame of the waypoints, of /odom and of the paths'),
)

_IK_PARAMS = ('position_gain', 'posture_gain', 'arm_weight', 'base_weight', 'damping',
              'singular_threshold', 'limit_margin', 'limit_gain', 'start_mode',
              'comfortable_posture')


def _cross_check(values: dict) -> Optional[tuple]:
    n = len(values['comfortable_posture'])
    if n not in (0, len(values['arm_joints'])):
        return ('comfortable_posture',
                f"needs 0 or {len(values['arm_joints'])} values (one per arm joint), got {n}")
    return None


class TrajectoryNode(Node):
    """The trajectory_node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        """Declare and validate parameters, load the robot, set up topics and services."""
        super().__init__('trajectory_node', **kwargs)
        self.params = ParameterSet(self, SPECS, cross_check=_cross_check,
                                   on_change=self._on_params)
        p = self.params
        urdf = p['robot_description_file'] or default_urdf()
        try:
            self.kin = MobileManipulatorKinematics(
                urdf, p['wheel_joints'], p['arm_joints'], p['ee_frame'],
                wheel_radius=p['wheel_radius'] or None)
        except KinematicsError as exc:
            raise ParameterError(exc.param, str(exc)) from None
        self.planner = TrajectoryPlanner(self.kin, self._ik_settings())
        if p['plan_on_start']:
            self._check_heights(p['waypoints'])
        self.mobile = self.kin.n_wheels > 0
        self.states = JointStateCache(self.kin.joint_names)
        self.js_stamp: Optional[float] = None
        self.odom_pose: Optional[np.ndarray] = None
        self.pending: Optional[np.ndarray] = (
            np.asarray(p['waypoints'], float).reshape(-1, 3) if p['plan_on_start'] else None)
        self.last: Optional[PlanResult] = None
        self.last_error: Optional[str] = None
        self.plan_count = 0
        self.fail_count = 0
        self.replay_error = math.nan

        self.pub_traj = self.create_publisher(JointTrajectory, '/vdc_controller/joint_trajectory',
                                              qos.LATCHED)
        self.pub_path = self.create_publisher(Path, '~/desired_path', qos.LATCHED)
        self.create_subscription(JointState, '/joint_states', self._on_joint_state,
                                 qos.STATE_SUB)
        if self.mobile:
            self.create_subscription(Odometry, '/odom', self._on_odom, qos.STATE_SUB)
        path_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(Path, '~/path', self._on_path, path_qos)
        self.create_service(Trigger, '~/replan', self._srv_replan)
        self.reject_js = diag.RejectLog(self, 'joint_states')
        self.reject_odom = diag.RejectLog(self, 'odom')
        self.reject_path = diag.RejectLog(self, 'path')
        self.diagnostics = diag.Diagnostics(self, 'trajectory_node')
        self.diagnostics.add_task('planning', self._diag_planning)
        self.diagnostics.add_task('inputs', self._diag_inputs)
        self.get_logger().info(
            f'robot {urdf}: wheels {self.kin.wheel_joints}, arm {self.kin.arm_joints}, '
            f'tool {self.kin.ee_frame}; '
            + ('waiting for the measured state to plan' if self.pending is not None
               else 'waiting for a path or ~/replan'))

    # -- configuration ----------------------------------------------------------------------
    def _ik_settings(self) -> IkSettings:
        p = self.params
        posture = p['comfortable_posture']
        return IkSettings(
            position_gain=p['position_gain'], posture_gain=p['posture_gain'],
            arm_weight=p['arm_weight'], base_weight=p['base_weight'], damping=p['damping'],
            singular_threshold=p['singular_threshold'], limit_margin=p['limit_margin'],
            limit_gain=p['limit_gain'], start_mode=p['start_mode'],
            comfortable_posture=list(posture) if posture else None)

    def _check_heights(self, flat: List[float]) -> None:
        """Start-up check of the waypoints against the robot's reach (names the parameter)."""
        if not self.kin.n_wheels:
            return  # fixed base: checked against the arm's reach when planning
        zmin, zmax = self.planner.ik.height_range()
        for i, point in enumerate(np.asarray(flat, float).reshape(-1, 3)):
            if not zmin < point[2] < zmax:
                raise ParameterError(
                    'waypoints', f'waypoint {i} at z = {point[2]:.4f} m is outside the heights '
                    f'the arm can reach on this base, [{zmin:.4f}, {zmax:.4f}] m')

    def _on_params(self, names: List[str]) -> None:
        if any(n in _IK_PARAMS for n in names):
            self.planner = TrajectoryPlanner(self.kin, self._ik_settings())
        if 'waypoints' in names or 'duration' in names:
            self.pending = np.asarray(self.params['waypoints'], float).reshape(-1, 3)
            self._try_plan()

    # -- inputs -----------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            if self.states.update(msg) == 0:
                return
        except MessageError as exc:
            self.reject_js.reject(str(exc))
            return
        self.js_stamp = stamp_to_sec(msg.header.stamp)
        self._try_plan()

    def _on_odom(self, msg: Odometry) -> None:
        p = msg.pose.pose.position
        o = msg.pose.pose.orientation
        values = (p.x, p.y, o.x, o.y, o.z, o.w)
        if not all(math.isfinite(v) for v in values):
            self.reject_odom.reject('non-finite pose')
            return
        if abs(o.x * o.x + o.y * o.y + o.z * o.z + o.w * o.w - 1.0) > 1e-3:
            self.reject_odom.reject('orientation is not a unit quaternion')
            return
        self.odom_pose = np.array([p.x, p.y, quaternion_to_yaw(o.x, o.y, o.z, o.w)])
        self._try_plan()

    def _on_path(self, msg: Path) -> None:
        frame = msg.header.frame_id
        if frame not in ('', self.params['odom_frame']):
            self.reject_path.reject(f"frame '{frame}' is not '{self.params['odom_frame']}'")
            return
        pts = np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z]
                        for ps in msg.poses], dtype=float).reshape(-1, 3)
        try:
            validate_waypoints(pts)
        except PlanningError as exc:
            self.reject_path.reject(str(exc))
            self._fail(f'path rejected: {exc}')
            return
        self.get_logger().info(f'path with {len(pts)} waypoints received: re-planning')
        self.pending = pts
        if not self._try_plan():
            self.get_logger().info('waiting for the measured state to plan the path')

    def _srv_replan(self, request, response):  # noqa: ARG002 - Trigger has no request fields
        self.pending = np.asarray(self.params['waypoints'], float).reshape(-1, 3)
        if not self._state_ready():
            response.success = False
            response.message = 'no complete measured state yet; will plan when it arrives'
            return response
        ok = self._try_plan()
        response.success = ok
        response.message = (f'planned {len(self.last.trajectory)} points' if ok
                            else f'planning failed: {self.last_error}')
        return response

    # -- planning ---------------------------------------------------------------------------
    def _state_ready(self) -> bool:
        return self.states.complete() and (not self.mobile or self.odom_pose is not None)

    def _measured(self) -> RobotState:
        pose = self.odom_pose.copy() if self.mobile else np.zeros(3)
        return RobotState(pose, self.states.position.copy())

    def _try_plan(self) -> bool:
        """Plan the pending waypoints if the measured state is complete; return success."""
        if self.pending is None or not self._state_ready():
            return False
        waypoints, self.pending = self.pending, None
        measured = self._measured()
        try:
            result = self.planner.plan(waypoints, self.params['duration'], measured,
                                       self.params['sample_period'])
        except PlanningError as exc:
            self._fail(str(exc))
            return False
        ee = replay_end_effector(self.kin, result.trajectory, measured.pose)
        self.replay_error = float(np.max(np.linalg.norm(ee - result.ik.ee_desired, axis=1)))
        if not self.replay_error < 1e-3:
            self._fail(f'planned trajectory misses the path by {self.replay_error:.4g} m')
            return False
        self._publish(result, self.js_stamp or 0.0)
        self.last, self.last_error = result, None
        self.plan_count += 1
        self.get_logger().info(
            f'planned {len(result.trajectory)} points over {result.workspace.duration:.2f} s '
            f'({result.workspace.path.length:.3f} m of path) in {result.planning_time:.3f} s; '
            f'max tool-point error {self.replay_error:.2e} m')
        return True

    def _fail(self, reason: str) -> None:
        self.fail_count += 1
        self.last_error = reason
        self.get_logger().error(f'no trajectory published: {reason}')
        self.diagnostics.publish()

    def _publish(self, result: PlanResult, stamp: float) -> None:
        traj = result.trajectory
        msg = JointTrajectory()
        msg.header.stamp = sec_to_stamp(stamp)
        msg.header.frame_id = self.params['odom_frame']
        msg.joint_names = list(traj.names)
        delay = self.params['start_delay']
        points = []
        for k in range(len(traj)):
            pt = JointTrajectoryPoint()
            pt.positions = traj.positions[k].tolist()
            pt.velocities = traj.velocities[k].tolist()
            pt.accelerations = traj.accelerations[k].tolist()
            pt.time_from_start = Duration(nanoseconds=int(round(
                (traj.times[k] + delay) * 1e9))).to_msg()
            points.append(pt)
        msg.points = points
        self.pub_traj.publish(msg)
        path = Path()
        path.header = msg.header
        poses = []
        for k, point in enumerate(result.ik.ee_desired):
            ps = PoseStamped()
            ps.header.frame_id = msg.header.frame_id
            ps.header.stamp = sec_to_stamp(stamp + delay + float(traj.times[k]))
            ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = (
                float(v) for v in point)
            ps.pose.orientation.w = 1.0
            poses.append(ps)
        path.poses = poses
        self.pub_path.publish(path)

    # -- diagnostics ------------------------------------------------------------------------
    def _diag_planning(self) -> diag.TaskResult:
        values = {'plans': self.plan_count, 'failures': self.fail_count,
                  'last error': self.last_error or '-'}
        if self.last is not None:
            values.update({'points': len(self.last.trajectory),
                           'duration [s]': self.last.workspace.duration,
                           'planning time [s]': self.last.planning_time,
                           'max tool-point error [m]': self.replay_error})
        if self.last_error is not None:
            return diag.ERROR, f'planning failed: {self.last_error}', values
        if self.last is None:
            return diag.WARN, 'no trajectory yet', values
        return diag.OK, 'trajectory published', values

    def _diag_inputs(self) -> diag.TaskResult:
        values = {'missing joints': ', '.join(self.states.missing()) or '-',
                  'odom': 'yes' if self.odom_pose is not None else 'no'}
        for log in (self.reject_js, self.reject_odom, self.reject_path):
            values.update(log.values())
        level = max(log.level() for log in (self.reject_js, self.reject_odom, self.reject_path))
        if not self._state_ready():
            return diag.WARN, 'waiting for the measured state', values
        return level, 'inputs OK' if level == diag.OK else 'rejected messages', values


main = main_for(TrajectoryNode)


if __name__ == '__main__':
    main()
