"""
trajectory_node: waypoints -> end-effector trajectory -> mobile-manipulator IK -> joint trajectory.

Thin rclpy wrapper over :mod:`vdc_mm_control.planning`. Waits for the measured state
(``/joint_states`` with all its joints and, with a mobile base, ``/odom``), plans once from it and
publishes, latched (transient local), ``/vdc_controller/joint_trajectory`` (wheels first, then the
arm; header.stamp = the stamp of the joint state it planned from) and
``/trajectory_node/desired_path``. The trajectory starts at the measured state (an approach to
the first waypoint, then the path). Re-plans from the latest measured state on a nav_msgs/Path on
``/trajectory_node/path`` (timed by the poses' stamps when they are all set, else by
``duration``), on the ``~/replan`` service and on a live change of ``waypoints`` or ``duration``.
Before publishing, the trajectory is replayed as the controller will follow it (interpolated
between the knots, platform integrated from the measured pose) and must stay within 1 mm of the
desired tool point. A plan that fails (unreachable waypoint, IK failure, joint limit, a sample
period too coarse) is logged as an error and reported on ``/diagnostics``; nothing is published
then.
"""

from __future__ import annotations

import math
from typing import List, Optional

from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from vdc_mm_control.errors import MessageError
from vdc_mm_control.params import specs
from vdc_mm_control.planning import factory, PlanningError, RobotState
from vdc_mm_control.planning.paths import validate_waypoints, waypoint_times_from_stamps
from vdc_mm_control.planning.planner import PlanResult
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import diagnostics as diag, qos
from vdc_mm_control.ros_common.messages import (JointStateCache, plan_messages, planar_pose,
                                                stamp_to_sec)
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet

SPECS = specs('trajectory_node')


class TrajectoryNode(Node):
    """The trajectory_node (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        """Declare and validate parameters, load the robot, set up topics and services."""
        super().__init__('trajectory_node', **kwargs)
        self.params = ParameterSet(self, SPECS, cross_check=factory.cross_check,
                                   on_change=self._on_params)
        p = self.params
        self.kin = factory.kinematics(p.values)
        self.planner = factory.planner(p.values, self.kin)
        for notice in self.kin.notices:
            self.get_logger().info(f'robot description: {notice}')
        if p['plan_on_start']:
            factory.check_heights(self.planner, self.kin, p['waypoints'])
        self.mobile = self.kin.n_wheels > 0
        self.states = JointStateCache(self.kin.joint_names)
        self.js_stamp: Optional[float] = None
        self.odom_pose: Optional[np.ndarray] = None
        # (waypoints (n, 3), waypoint times (s) or None) to plan when the state is complete
        self.pending: Optional[tuple] = self._from_parameter() if p['plan_on_start'] else None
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
        source = ('the robot_description parameter' if p['robot_description']
                  else p['robot_description_file'] or default_urdf())
        self.get_logger().info(
            f'robot {source}: wheels '
            f'{self.kin.wheel_joints}, arm {self.kin.arm_joints}, tool {self.kin.ee_frame}; '
            + ('waiting for the measured state to plan' if self.pending is not None
               else 'waiting for a path or ~/replan'))

    # -- configuration ----------------------------------------------------------------------
    def _from_parameter(self) -> tuple:
        """Return the ``waypoints`` parameter as a pending plan (timed by ``duration``)."""
        return factory.waypoints(self.params.values), None

    def _on_params(self, names: List[str]) -> None:
        if any(n in factory.PLANNER_PARAMS for n in names):
            self.planner = factory.planner(self.params.values, self.kin)
        if 'waypoints' in names or 'duration' in names:
            self.pending = self._from_parameter()
            self._try_plan()

    # -- inputs -----------------------------------------------------------------------------
    def _on_joint_state(self, msg: JointState) -> None:
        t = stamp_to_sec(msg.header.stamp)
        try:
            if self.states.update(msg, on_went_back=lambda t0: self._restarted(t0, t)) == 0:
                return
        except MessageError as exc:
            self.reject_js.reject(str(exc))
            return
        self.js_stamp = stamp_to_sec(msg.header.stamp)
        self._try_plan()

    def _restarted(self, before: float, t: float) -> None:
        """Forget the state of a restarted source (time went back) and plan afresh from it."""
        self.get_logger().warning(
            f'joint states went back in time from {before:.3f} s to {t:.3f} s: their '
            'source restarted' + ('; planning again from the new state'
                                  if self.params['plan_on_start'] else ''))
        self.states.forget()
        self.odom_pose = None
        self.js_stamp = None
        if self.params['plan_on_start']:
            self.pending = self._from_parameter()

    def _on_odom(self, msg: Odometry) -> None:
        try:
            _, pose = planar_pose(msg)
        except MessageError as exc:
            self.reject_odom.reject(str(exc))
            return
        self.odom_pose = np.array(pose)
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
            times = waypoint_times_from_stamps([stamp_to_sec(ps.header.stamp)
                                                for ps in msg.poses])
        except PlanningError as exc:
            self.reject_path.reject(str(exc))
            self._fail(f'path rejected: {exc}')
            return
        timing = (f'timed by its stamps ({times[-1]:.3f} s)' if times is not None
                  else f"over duration {self.params['duration']:g} s")
        self.get_logger().info(f'path with {len(pts)} waypoints received, {timing}: '
                               're-planning')
        self.pending = (pts, times)
        if not self._try_plan():
            self.get_logger().info('waiting for the measured state to plan the path')

    def _srv_replan(self, request, response):  # noqa: ARG002 - Trigger has no request fields
        self.pending = self._from_parameter()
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
        (waypoints, times), self.pending = self.pending, None
        p = self.params
        try:
            result = factory.plan(self.planner, p.values, waypoints, self._measured(), times)
        except PlanningError as exc:
            self._fail(str(exc))
            return False
        self.replay_error = result.max_tool_error
        self._publish(result, self.js_stamp or 0.0)
        self.last, self.last_error = result, None
        self.plan_count += 1
        app = result.approach
        approach = ('no approach (the tool is on the first waypoint)' if app is None else
                    f'approach {app.duration:.2f} s (platform turn {app.turn:+.3f} rad, arm '
                    f'{np.max(np.abs(app.delta[self.kin.n_wheels:])):.3f} rad at most)')
        self.get_logger().info(
            f'planned {len(result.trajectory)} points over {result.trajectory.duration:.2f} s: '
            f'{approach}, then {result.workspace.path.length:.3f} m of {p["path_shape"]} path '
            f'in {result.workspace.duration:.2f} s; in {result.planning_time:.3f} s; max '
            f'tool-point error {self.replay_error:.2e} m (interpolated, replayed from the '
            f'measured pose; {result.verification.max_knot_error:.2e} m at the knots)')
        return True

    def _fail(self, reason: str) -> None:
        self.fail_count += 1
        self.last_error = reason
        self.get_logger().error(f'no trajectory published: {reason}')
        self.diagnostics.publish()

    def _publish(self, result: PlanResult, stamp: float) -> None:
        traj_msg, path_msg = plan_messages(result, stamp, self.params['odom_frame'],
                                           self.params['start_delay'])
        self.pub_traj.publish(traj_msg)
        self.pub_path.publish(path_msg)

    # -- diagnostics ------------------------------------------------------------------------
    def _diag_planning(self) -> diag.TaskResult:
        values = {'plans': self.plan_count, 'failures': self.fail_count,
                  'last error': self.last_error or '-'}
        if self.last is not None:
            values.update({'points': len(self.last.trajectory),
                           'duration [s]': self.last.trajectory.duration,
                           'approach [s]': self.last.path_start,
                           'planning time [s]': self.last.planning_time,
                           'max tool-point error [m]': self.replay_error,
                           'max tool-point error at knots [m]':
                               self.last.verification.max_knot_error})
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
