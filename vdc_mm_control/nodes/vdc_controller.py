"""
The ``vdc_controller`` node: the adaptive VDC high-level controller (and its baselines).

Inputs: ``/joint_states`` (merged by name), ``/odom`` (for the end-effector monitor),
``/vdc_controller/joint_trajectory``, ``/emergency_stop``. Outputs: the two effort command topics
(forward_command_controller contract) and the monitoring topics of docs/interfaces.

``control_mode``:

* ``on_state`` (simulation, lockstep): one control step per new ``/joint_states`` stamp, exactly
  one command pair per processed state, and nothing is published before a trajectory arrived, so a
  lockstep simulation is deterministic.
* ``timer`` (hardware): a step every 1/``control_rate`` s from the latest states; zero effort when
  there is no trajectory or the states are older than ``input_timeout``.
"""

from __future__ import annotations

from collections import OrderedDict
import math
import time
from typing import List, Optional

from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from vdc_mm_control.controllers import (build_controller, CONTROLLER_TYPES, ControllerConfig,
                                        GAIN_SETS, saturate)
from vdc_mm_control.exceptions import GainError, ModelError
from vdc_mm_control.model import RobotModel
from vdc_mm_control.planning.joint_trajectory import JointTrajectorySampler
from vdc_mm_control.planning.kinematics import MobileManipulatorKinematics
from vdc_mm_control.resources import default_urdf
from vdc_mm_control.ros_common import diagnostics as diag
from vdc_mm_control.ros_common import qos
from vdc_mm_control.ros_common.errors import MessageError, ParameterError, StartupError
from vdc_mm_control.ros_common.messages import (Float64ArrayTemplate, JointStateCache,
                                                make_command, make_joint_state,
                                                quaternion_to_yaw, sec_to_stamp, stamp_to_sec)
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet, ParamSpec
from vdc_mm_control.timing import StepTimer

_S = Parameter.Type.STRING_ARRAY
_D = Parameter.Type.DOUBLE_ARRAY

WHEELS = ['wheel_right_joint', 'wheel_left_joint']
ARM = ['arm_joint_1', 'arm_joint_2', 'arm_joint_3']

SPECS = (
    ParamSpec('robot_description_file', '', 'URDF path (empty: the package URDF)',
              read_only=True),
    ParamSpec('base', 'differential_drive', 'platform model', read_only=True,
              choices=('differential_drive', 'fixed')),
    ParamSpec('wheel_joints', WHEELS, 'wheel joints (right, left); [] with base: fixed',
              type=_S, read_only=True),
    ParamSpec('arm_joints', ARM, 'arm joints in chain order', read_only=True, min_length=1),
    ParamSpec('ee_frame', 'ee_link', 'tool frame for the end-effector monitor', read_only=True),
    ParamSpec('controller_type', 'vdc', 'control law', choices=CONTROLLER_TYPES),
    ParamSpec('control_mode', 'on_state', 'on_state: a step per joint state (lockstep sim); '
              'timer: steps at control_rate (hardware)', read_only=True,
              choices=('on_state', 'timer')),
    ParamSpec('control_rate', 66.6667, 'control rate [Hz]; in on_state mode the nominal rate',
              min=1.0, max=5000.0),
    ParamSpec('gain_set', 'default', 'base gains (default: stable at 15 ms; seed: the paper)',
              choices=tuple(GAIN_SETS)),
    ParamSpec('lambda', [], 'Lambda per joint [1/s] (the seed Kp); [] = gain_set', type=_D,
              min=1e-6),
    ParamSpec('body_gain', [], 'K of every arm/wheel body: 1 or 6 values; [] = gain_set',
              type=_D, min=0.0),
    ParamSpec('platform_gain', [], 'K of the platform: 1 or 6 values; [] = gain_set', type=_D,
              min=0.0),
    ParamSpec('actuator_gain', [], 'k_a per joint: 1 or one per joint; [] = gain_set', type=_D,
              min=0.0),
    ParamSpec('adaptation_rate', [], 'rho of the 13 inertial parameters: 1 or 13 values',
              type=_D, min=0.0),
    ParamSpec('actuator_adaptation_rate', [], 'rho of [J_m, f_v, f_c, f_0]: 1 or 4 values',
              type=_D, min=0.0),
    ParamSpec('adaptation_enabled', True, 'adapt the parameter estimates'),
    ParamSpec('parameter_bounds', 0.5, 'relative half-width of the estimate bounds',
              min=0.01, max=0.99, read_only=True),
    ParamSpec('max_payload', 0.0, 'unknown payload at the tool the adaptation bounds allow [kg]',
              min=0.0, max=100.0, read_only=True),
    ParamSpec('pd_kp', [], 'pd: stiffness [N m/rad], 1 or one per joint; [] = w^2 M_ii, w = 20',
              type=_D, min=0.0),
    ParamSpec('pd_kd', [], 'pd: damping [N m s/rad], 1 or one per joint; [] = 2 w M_ii',
              type=_D, min=0.0),
    ParamSpec('pd_gravity_compensation', True, 'pd: add the nominal gravity torque'),
    ParamSpec('pd_friction_compensation', False, 'pd: add the nominal joint friction torque'),
    ParamSpec('ct_kp', [], 'computed_torque: Kp [1/s^2], 1 or one per joint; [] = 100',
              type=_D, min=0.0),
    ParamSpec('ct_kd', [], 'computed_torque: Kd [1/s], 1 or one per joint; [] = 20', type=_D,
              min=0.0),
    ParamSpec('effort_limits', [], 'saturation per joint [N m]; [] = URDF limits', type=_D,
              min=0.0),
    ParamSpec('input_timeout', 0.1, 'states older than this [s] give zero effort', min=1e-3,
              max=10.0),
    ParamSpec('model_error_scale', 0.0, "perturb the controller's nominal model by up to this "
              'relative amount (studies)', min=0.0, max=0.9, read_only=True),
    ParamSpec('model_error_seed', 0, 'seed of the model perturbation', min=0, read_only=True),
    ParamSpec('monitor_decimation', 1, 'publish monitoring topics every N steps', min=1,
              max=100000),
)

_GAIN_PARAMS = ('controller_type', 'gain_set', 'lambda', 'body_gain', 'platform_gain',
                'actuator_gain', 'adaptation_rate', 'actuator_adaptation_rate', 'pd_kp', 'pd_kd',
                'pd_gravity_compensation', 'pd_friction_compensation', 'ct_kp', 'ct_kd',
                'effort_limits')


def _lengths_ok(values: dict, n: int) -> Optional[tuple]:
    for name, allowed in (('lambda', (0, n)), ('body_gain', (0, 1, 6)),
                          ('platform_gain', (0, 1, 6)), ('actuator_gain', (0, 1, n)),
                          ('adaptation_rate', (0, 1, 13)),
                          ('actuator_adaptation_rate', (0, 1, 4)), ('pd_kp', (0, 1, n)),
                          ('pd_kd', (0, 1, n)), ('ct_kp', (0, 1, n)), ('ct_kd', (0, 1, n)),
                          ('effort_limits', (0, n))):
        if len(values[name]) not in allowed:
            return name, f'must have {" or ".join(map(str, allowed))} values ' \
                         f'(joints: {n}), got {len(values[name])}'
    if values['gain_set'] == 'seed' and not values['lambda'] and n != 5:
        return 'gain_set', f"'seed' gains are for 2 wheels + 3 arm joints, this robot has {n}"
    return None


def _remember(history: 'OrderedDict[int, np.ndarray]', stamp, value: np.ndarray,
              size: int = 2000) -> None:
    """Keep ``value`` under ``stamp`` [ns] in a bounded history (oldest dropped)."""
    history[stamp.sec * 1_000_000_000 + stamp.nanosec] = np.array(value, dtype=float)
    while len(history) > size:
        history.popitem(last=False)


class VdcControllerNode(Node):
    """Thin ROS wrapper around :mod:`vdc_mm_control.vdc` and the baselines."""

    def __init__(self) -> None:
        super().__init__('vdc_controller')
        self._n_expected: Optional[int] = None
        self.params = ParameterSet(self, SPECS, cross_check=self._cross_check,
                                   on_change=self._on_params)
        p = self.params
        path = p['robot_description_file'] or default_urdf()
        wheels = p['wheel_joints'] if p['base'] == 'differential_drive' else []
        try:
            self.model = RobotModel.from_urdf(path, base=p['base'], wheel_joints=wheels,
                                              arm_joints=p['arm_joints'], ee_frame=p['ee_frame'])
        except (ModelError, OSError, ValueError) as exc:
            raise StartupError(f'cannot build the robot model from {path!r}: {exc}') from exc
        self.names = self.model.joint_names
        self.n = len(self.names)
        self.n_wheels = self.model.n_wheels
        problem = _lengths_ok(p.values, self.n)
        if problem:
            raise ParameterError(*problem)
        self._n_expected = self.n
        self.nominal = (self.model.perturbed(p['model_error_scale'], p['model_error_seed'])
                        if p['model_error_scale'] > 0 else self.model)
        self.kin = MobileManipulatorKinematics(path, wheels, p['arm_joints'], p['ee_frame'])
        self.controller = self._build(p.values)
        self.limits = self._limits(p.values)

        self.states = JointStateCache(self.names)
        self.sampler: Optional[JointTrajectorySampler] = None
        self.traj_names: List[str] = []
        self.traj_stamp = 0.0
        self.traj_start: Optional[float] = None
        self.traj_pose0: Optional[np.ndarray] = None
        self.odom_pose: Optional[np.ndarray] = None
        self.odom_by_stamp: 'OrderedDict[int, np.ndarray]' = OrderedDict()
        self.wheels_by_stamp: 'OrderedDict[int, np.ndarray]' = OrderedDict()
        self.estop = False
        self.enabled = True
        self.last_t: Optional[float] = None
        self.steps = 0
        self.saturated_steps = 0
        self.fault: Optional[str] = None
        self.output_reason = 'waiting for joint states'
        self.timer_stats = StepTimer()

        self.reject_js = diag.RejectLog(self, '/joint_states')
        self.reject_traj = diag.RejectLog(self, 'joint_trajectory')

        self.pub_wheel = self.create_publisher(Float64MultiArray,
                                               '/wheel_base_controller/commands', qos.COMMAND)
        self.pub_arm = self.create_publisher(Float64MultiArray, '/arm_controller/commands',
                                             qos.COMMAND)
        self.pub_effort = self.create_publisher(JointState, '~/commanded_efforts', qos.MONITOR)
        self.pub_error = self.create_publisher(JointState, '~/tracking_error', qos.MONITOR)
        self.pub_ee_des = self.create_publisher(PointStamped, '~/end_effector/desired',
                                                qos.MONITOR)
        self.pub_ee_act = self.create_publisher(PointStamped, '~/end_effector/actual',
                                                qos.MONITOR)
        self.pub_theta = self.create_publisher(Float64MultiArray, '~/parameter_estimates',
                                               qos.MONITOR)
        self._theta_msg = self._estimates_template()
        self._theta_cdr = Float64ArrayTemplate(self._theta_msg, len(self._theta_msg.layout.dim))

        state_qos = qos.STATE_PUB  # reliable: a lockstep step must not be lost
        self.create_subscription(JointState, '/joint_states', self._on_joint_state, state_qos)
        self.create_subscription(Odometry, '/odom', self._on_odom, state_qos)
        self.create_subscription(JointTrajectory, '~/joint_trajectory', self._on_trajectory,
                                 qos.LATCHED)
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)
        self.create_service(Trigger, '~/reset_adaptation', self._srv_reset)
        self.create_service(SetBool, '~/enable', self._srv_enable)

        self.diagnostics = diag.Diagnostics(self, hardware_id='vdc_controller')
        self.diagnostics.add_task('control loop', self._diag_loop)
        self.diagnostics.add_task('inputs', self._diag_inputs)
        self.diagnostics.add_task('output', self._diag_output)

        self.timer = None
        if p['control_mode'] == 'timer':
            self.timer = self.create_timer(1.0 / p['control_rate'], self._on_timer)
        self.get_logger().info(
            f"{p['controller_type']} controller for {self.names} "
            f"({p['control_mode']} mode, {p['control_rate']:.4g} Hz nominal, "
            f"model error {p['model_error_scale']:.0%})")

    # ------------------------------------------------------------------ configuration
    def _cross_check(self, values: dict) -> Optional[tuple]:
        if self._n_expected is None:
            return None
        return _lengths_ok(values, self._n_expected)

    def _config(self, values: dict) -> ControllerConfig:
        return ControllerConfig(
            controller_type=values['controller_type'], gain_set=values['gain_set'],
            lam=values['lambda'], body_gain=values['body_gain'],
            platform_gain=values['platform_gain'], actuator_gain=values['actuator_gain'],
            adaptation_rate=values['adaptation_rate'],
            actuator_adaptation_rate=values['actuator_adaptation_rate'],
            adaptation_enabled=values['adaptation_enabled'],
            parameter_bounds=values['parameter_bounds'], max_payload=values['max_payload'],
            pd_kp=values['pd_kp'],
            pd_kd=values['pd_kd'], pd_gravity_compensation=values['pd_gravity_compensation'],
            pd_friction_compensation=values['pd_friction_compensation'],
            ct_kp=values['ct_kp'], ct_kd=values['ct_kd'],
            effort_limits=self._limits(values))

    def _limits(self, values: dict) -> np.ndarray:
        if values['effort_limits']:
            return np.asarray(values['effort_limits'], dtype=float)
        return np.asarray(self.model.effort_limits, dtype=float)

    def _build(self, values: dict):
        try:
            return build_controller(self._config(values), self.model, self.nominal)
        except (GainError, ValueError) as exc:
            raise ParameterError('controller_type', f'cannot build the controller: {exc}')

    def _on_params(self, changed: List[str]) -> None:
        values = self.params.values
        self.limits = self._limits(values)
        if any(name in _GAIN_PARAMS for name in changed):
            old = self.controller
            try:
                new = self._build(values)
            except ParameterError as exc:
                self.get_logger().error(f'gains not applied: {exc}')
                return
            if hasattr(old, 'parameter_vector') and hasattr(new, 'set_parameter_vector'):
                new.set_parameter_vector(old.parameter_vector)  # retuning keeps what was learnt
            self.controller = new
            self.get_logger().info(f'controller rebuilt after changing {changed}')
        if 'adaptation_enabled' in changed and hasattr(self.controller, 'adaptation_enabled'):
            self.controller.adaptation_enabled = values['adaptation_enabled']

    def _estimates_template(self) -> Float64MultiArray:
        msg = Float64MultiArray()
        labels = list(getattr(self.controller, 'parameter_labels', []))
        msg.layout.dim = [MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels]
        return msg

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            hits = self.states.update(msg)
        except MessageError as exc:
            self.reject_js.reject(str(exc))
            return
        if hits and self.n_wheels:
            _remember(self.wheels_by_stamp, msg.header.stamp, self.states.position[:self.n_wheels])
        if hits and self.params['control_mode'] == 'on_state':
            self._step_on_state(stamp_to_sec(msg.header.stamp))

    def _on_odom(self, msg: Odometry) -> None:
        p = msg.pose.pose
        o = p.orientation
        pose = np.array([p.position.x, p.position.y, quaternion_to_yaw(o.x, o.y, o.z, o.w)])
        if np.all(np.isfinite(pose)):
            self.odom_pose = pose
            # a short history by stamp, so the monitor pairs each joint state with the odometry
            # of the same instant whatever order DDS delivers them in (lockstep determinism)
            _remember(self.odom_by_stamp, msg.header.stamp, pose)

    def _odom_at(self, t_ns: int) -> Optional[np.ndarray]:
        """Return the odometry pose stamped ``t_ns``, else the latest one (None: none yet)."""
        return self.odom_by_stamp.get(t_ns, self.odom_pose)

    def _on_estop(self, msg: Bool) -> None:
        if bool(msg.data) != self.estop:
            self.estop = bool(msg.data)
            if self.estop:
                self.get_logger().warn('emergency stop engaged: zero effort')
            else:
                self.get_logger().info('emergency stop released')

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            sampler = self._sampler_from(msg)
        except (MessageError, ValueError) as exc:
            self.reject_traj.reject(str(exc))
            return
        self.sampler = sampler
        self.traj_stamp = stamp_to_sec(msg.header.stamp)
        self.traj_start = self.traj_stamp if self.traj_stamp > 0.0 else None
        self.traj_pose0 = None
        self.get_logger().info(f'trajectory: {len(msg.points)} points, '
                               f'{sampler.duration:.2f} s')

    def _sampler_from(self, msg: JointTrajectory) -> JointTrajectorySampler:
        names = list(msg.joint_names)
        unknown = [n for n in names if n not in self.names]
        missing = [n for n in self.names if n not in names]
        if unknown or missing:
            raise MessageError(f'joint names do not match: unknown {unknown}, missing {missing}')
        if len(msg.points) == 0:
            raise MessageError('no points')
        order = [names.index(n) for n in self.names]
        k = len(names)
        t = np.array([pt.time_from_start.sec + 1e-9 * pt.time_from_start.nanosec
                      for pt in msg.points])

        def field(attr: str, required: bool) -> Optional[np.ndarray]:
            rows = [getattr(pt, attr) for pt in msg.points]
            if all(len(r) == 0 for r in rows) and not required:
                return None
            if any(len(r) != k for r in rows):
                raise MessageError(f'every point needs {k} {attr}')
            return np.array(rows, dtype=float)[:, order]
        pos = field('positions', True)
        vel = field('velocities', False)
        acc = field('accelerations', False) if vel is not None else None
        return JointTrajectorySampler(t, pos, vel, acc, names=self.names)

    # ------------------------------------------------------------------ control
    def _step_on_state(self, t: float) -> None:
        if not self.states.complete():
            self.output_reason = f'waiting for joint states {self.states.missing()}'
            return
        if self.last_t is not None and t <= self.last_t:
            return  # this stamp was processed already (a republished lockstep state)
        if self.sampler is None:
            self.output_reason = 'waiting for a trajectory'
            return  # lockstep: nothing before the trajectory, so the run is deterministic
        if self.pub_arm.get_subscription_count() == 0 or (
                self.n_wheels and self.pub_wheel.get_subscription_count() == 0):
            # an answer nobody receives would be lost, and this stamp never answered again
            self.output_reason = 'waiting for subscribers of the command topics'
            return
        age = t - self.states.oldest_stamp()
        self._control(t, age)

    def _on_timer(self) -> None:
        t = self.get_clock().now().nanoseconds * 1e-9
        if not self.states.complete():
            self.output_reason = f'waiting for joint states {self.states.missing()}'
            self._publish(np.zeros(self.n))
            return
        age = t - self.states.oldest_stamp()
        if self.sampler is None:
            self.output_reason = 'no trajectory: zero effort'
            self._publish(np.zeros(self.n))
            return
        self._control(t, age)

    def _control(self, t: float, age: float) -> None:
        t0 = time.perf_counter()
        if self.traj_start is None:
            self.traj_start = t
        nominal_dt = 1.0 / self.params['control_rate']
        dt = nominal_dt if self.last_t is None else t - self.last_t
        if not (0.0 < dt < 10.0 * nominal_dt):
            dt = nominal_dt
        self.last_t = t
        q = self.states.position
        qd = self.states.velocity
        q_d, qd_d, qdd_d = self.sampler.sample(t - self.traj_start)
        tau = np.zeros(self.n)
        if self.estop:
            self.output_reason = 'emergency stop: zero effort'
        elif not self.enabled:
            self.output_reason = 'output disabled (~/enable): zero effort'
        elif age > self.params['input_timeout']:
            self.output_reason = f'joint states {age:.3f} s old: zero effort'
        else:
            try:
                raw = self.controller.update(q, qd, q_d, qd_d, qdd_d, dt)
                if not np.all(np.isfinite(raw)):
                    raise ValueError('non-finite torque')
                tau, sat = saturate(np.asarray(raw, dtype=float), self.limits)
                self.saturated_steps += int(sat)
                self.output_reason = 'tracking'
                self.fault = None
            except ValueError as exc:
                self.fault = str(exc)
                self.output_reason = f'controller fault ({exc}): zero effort'
                self.get_logger().error(self.output_reason, throttle_duration_sec=1.0)
                tau = np.zeros(self.n)
        self._publish(tau)
        self.timer_stats.add(time.perf_counter() - t0, dt, nominal_dt)
        self.steps += 1
        if self.steps % self.params['monitor_decimation'] == 0:
            self._publish_monitor(t, q, qd, q_d, qd_d, tau)

    def _publish(self, tau: np.ndarray) -> None:
        nw = self.n_wheels
        if nw:
            self.pub_wheel.publish(make_command(tau[:nw]))
        self.pub_arm.publish(make_command(tau[nw:]))

    def _publish_monitor(self, t, q, qd, q_d, qd_d, tau) -> None:
        stamp = sec_to_stamp(t)
        zeros = np.zeros(self.n)
        self.pub_effort.publish(make_joint_state(self.names, q, qd, tau, stamp))
        self.pub_error.publish(make_joint_state(self.names, q_d - q, qd_d - qd, zeros, stamp))
        if hasattr(self.controller, 'parameter_vector'):
            theta = self.controller.parameter_vector
            if self._theta_cdr.ok and theta.size == self._theta_cdr.size:
                self.pub_theta.publish(self._theta_cdr.pack(theta))  # the layout pre-serialised
            else:
                self._theta_msg.data = theta.tolist()
                self.pub_theta.publish(self._theta_msg)
        nw = self.n_wheels
        pose_now = self._odom_at(stamp.sec * 1_000_000_000 + stamp.nanosec) if nw \
            else np.zeros(3)
        if pose_now is None:
            return
        actual = self.kin.ee_position(pose_now, q[nw:])
        desired = self.kin.ee_position(self._desired_pose(q_d), q_d[nw:])
        for pub, p in ((self.pub_ee_des, desired), (self.pub_ee_act, actual)):
            msg = PointStamped()
            msg.header.stamp = stamp
            msg.header.frame_id = 'odom'
            msg.point.x, msg.point.y, msg.point.z = (float(v) for v in p)
            pub.publish(msg)

    def _desired_pose(self, q_d: np.ndarray) -> np.ndarray:
        """Return the platform pose the desired wheel angles lead to from the start pose."""
        if not self.n_wheels:
            return np.zeros(3)
        if self.traj_pose0 is None:
            # trajectory_node plans from the measured state and stamps the trajectory with that
            # state's time: integrate the desired wheel angles from the odometry of that instant.
            # The planned path starts at the measured wheel angles of that instant (q_d(0) may
            # already include a turn in place when the planner had to turn the base first).
            t_ns = int(round(self.traj_stamp * 1e9))
            self.traj_pose0 = self._odom_at(t_ns).copy()
            self._pose_d = self.traj_pose0.copy()
            self._phi_d = self.wheels_by_stamp.get(
                t_ns, np.array(self.sampler.sample(0.0)[0][:self.n_wheels])).copy()
        phi = np.asarray(q_d[:self.n_wheels])
        self._pose_d = self.kin.base.integrate(self._pose_d, phi - self._phi_d)
        self._phi_d = phi.copy()
        return self._pose_d

    # ------------------------------------------------------------------ services, shutdown
    def _srv_reset(self, request, response):
        if hasattr(self.controller, 'reset_adaptation'):
            self.controller.reset_adaptation()
            response.success, response.message = True, 'estimates reset to the nominal model'
        else:
            response.success = False
            response.message = f"{self.params['controller_type']} does not adapt"
        return response

    def _srv_enable(self, request, response):
        self.enabled = bool(request.data)
        response.success = True
        response.message = 'output enabled' if self.enabled else 'output disabled: zero effort'
        self.get_logger().info(response.message)
        return response

    def shutdown_safely(self) -> None:
        """Publish zero efforts once before the node goes away."""
        try:
            self._publish(np.zeros(self.n))
        except Exception:  # noqa: B902 - context may already be gone
            pass

    # ------------------------------------------------------------------ diagnostics
    def _diag_loop(self):
        s = self.timer_stats.summary()
        level = diag.WARN if s['deadline_misses'] else diag.OK
        if self.fault:
            level = diag.ERROR
        return level, f"{self.params['controller_type']}: {self.steps} steps", {
            'mode': self.params['control_mode'], 'steps': self.steps,
            'saturated steps': self.saturated_steps, **s}

    def _diag_inputs(self):
        age = math.inf
        if self.states.complete():
            now = self.last_t if self.params['control_mode'] == 'on_state' \
                else self.get_clock().now().nanoseconds * 1e-9
            age = (now or 0.0) - self.states.oldest_stamp()
        values = {'joint state age [s]': age, 'missing joints': self.states.missing() or '-',
                  'trajectory': 'yes' if self.sampler is not None else 'no',
                  **self.reject_js.values(), **self.reject_traj.values()}
        level = max(self.reject_js.level(), self.reject_traj.level())
        if not self.states.complete():
            level = diag.WARN
        return level, 'inputs', values

    def _diag_output(self):
        level = diag.OK if self.output_reason == 'tracking' else diag.WARN
        if self.fault:
            level = diag.ERROR
        return level, self.output_reason, {'enabled': self.enabled, 'emergency stop': self.estop}


main = main_for(VdcControllerNode)

if __name__ == '__main__':
    main()
