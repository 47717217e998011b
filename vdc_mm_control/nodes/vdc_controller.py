"""
The ``vdc_controller`` node: the adaptive VDC high-level controller (and its baselines).

Inputs: ``/joint_states`` (merged by name), ``/odom`` (for the end-effector monitor),
``~/joint_trajectory``, ``/emergency_stop``. Outputs: the two effort command topics
(forward_command_controller contract) and the monitoring topics of docs/interfaces.md. The loop
itself (modes, hold, blending, staleness, the control step) is the ROS-free
:class:`vdc_mm_control.control.loop.ControlLoop`; this file wires parameters, topics and timers
to it.

``control_mode``:

* ``on_state`` (simulation, lockstep): one control step per new ``/joint_states`` stamp, exactly
  one command pair per processed state, nothing before the first trajectory (the lockstep
  simulation does not advance meanwhile), so every run is deterministic.
* ``timer`` (hardware, real time): a step every 1/``control_rate`` s from the latest states; the
  arm is held before the first trajectory; a steady-clock watchdog stops the control (zero wheel
  effort, the arm at its static torque, no feedback) when no state came or no step ran for
  ``input_timeout`` wall seconds (a stopped ``/clock`` stops the ROS timer). Until
  every joint's state has been received the arm gets no command at all (the drivers and the
  simulator hold it themselves while no command comes; a zero would drop it), the wheels zero.
"""

from __future__ import annotations

import math
import time
from typing import List, Optional

from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock, ClockChange, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from vdc_mm_control.control.factory import (build_loop, check_gain_lengths, effort_limits,
                                            GAIN_PARAMS, loop_settings, make_controller)
from vdc_mm_control.control.loop import Mode
from vdc_mm_control.errors import MessageError, ParameterError
from vdc_mm_control.params import specs
from vdc_mm_control.ros_common import diagnostics as diag, qos
from vdc_mm_control.ros_common.controller_messages import (ARM_COMMANDS, ControllerMessages,
                                                           MONITOR_TOPICS, WHEEL_COMMANDS)
from vdc_mm_control.ros_common.log import node_logger
from vdc_mm_control.ros_common.messages import joint_trajectory_arrays, planar_pose, stamp_to_sec
from vdc_mm_control.ros_common.node_main import main_for
from vdc_mm_control.ros_common.params import ParameterSet
from vdc_mm_control.timing import StepTimer

SPECS = specs('vdc_controller')

#: Period of the wall-clock watchdog in timer mode [s].
WATCHDOG_PERIOD = 0.01


class VdcControllerNode(Node):
    """Thin ROS wrapper around :class:`ControlLoop`, the VDC core and the baselines."""

    def __init__(self) -> None:
        super().__init__('vdc_controller')
        self._log = node_logger(self)
        self._n_expected: Optional[int] = None
        self.params = ParameterSet(self, SPECS, cross_check=self._cross_check,
                                   on_change=self._on_params)
        p = self.params
        setup = build_loop(p.values, log=self._log)
        self.model, self.nominal, self.loop = setup.model, setup.nominal, setup.loop
        self.names = self.model.joint_names
        self._arm_names = frozenset(self.model.arm_joints)
        self.n = len(self.names)
        self.n_wheels = self.model.n_wheels
        self._n_expected = self.n
        for notice in self.model.notices:
            self.get_logger().info(f'robot description: {notice}')
        self.timer_mode = p['control_mode'] == 'timer'
        self.real_time = self.timer_mode     # thread_priority applies (ros_common/node_main.py)
        self.timer_stats = StepTimer()
        self._last_step_wall = time.monotonic()
        self._watchdog_zeroed = False
        self._shut_down = False     # after shutdown_safely nothing but its zero is published

        self.reject_js = diag.RejectLog(self, '/joint_states')
        self.reject_traj = diag.RejectLog(self, 'joint_trajectory')
        self.pub_wheel = self.create_publisher(Float64MultiArray, WHEEL_COMMANDS, qos.COMMAND)
        self.pub_arm = self.create_publisher(Float64MultiArray, ARM_COMMANDS, qos.COMMAND)
        types = {'~/commanded_efforts': JointState, '~/tracking_error': JointState,
                 '~/parameter_estimates': Float64MultiArray,
                 '~/end_effector/actual': PointStamped, '~/end_effector/desired': PointStamped}
        self.pub_monitor = {t: self.create_publisher(types[t], t, qos.MONITOR)
                            for t in MONITOR_TOPICS}
        self.messages = ControllerMessages(self.names, self.n_wheels, p['odom_frame'])
        self._make_estimates_template()

        state_qos = qos.STATE_PUB  # reliable: a lockstep step must not be lost
        self.create_subscription(JointState, '/joint_states', self._on_joint_state, state_qos)
        self.create_subscription(Odometry, '/odom', self._on_odom, state_qos)
        self.reject_world = diag.RejectLog(self, '/localization/odom')
        self.reject_odom = diag.RejectLog(self, '/odom')
        if self.loop.world is not None:
            self.create_subscription(Odometry, '/localization/odom', self._on_world_pose,
                                     state_qos)
        self.create_subscription(JointTrajectory, '~/joint_trajectory', self._on_trajectory,
                                 qos.LATCHED)
        self.create_subscription(Bool, '/emergency_stop', self._on_estop, qos.LATCHED)
        self.create_service(Trigger, '~/reset_adaptation', self._srv_reset)
        self.create_service(SetBool, '~/enable', self._srv_enable)

        self.diagnostics = diag.Diagnostics(self, hardware_id='vdc_controller')
        self.diagnostics.add_task('control loop', self._diag_loop)
        self.diagnostics.add_task('inputs', self._diag_inputs)
        self.diagnostics.add_task('output', self._diag_output)
        if self.loop.world is not None:
            self.diagnostics.add_task('world pose', self._diag_world)

        self.timer = None
        if self.timer_mode:
            self.timer = self.create_timer(1.0 / p['control_rate'], self._on_timer)
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.watchdog = self.create_timer(self._watchdog_period(), self._on_watchdog,
                                              clock=steady)
            # a clock that jumps back (a restarted simulation) must not stall the control timer
            self._jump = self.get_clock().create_jump_callback(
                JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1),
                              on_clock_change=True),
                post_callback=self._on_clock_jump)
        self.get_logger().info(
            f"{p['controller_type']} controller for {self.names} "
            f"({p['control_mode']} mode, {p['control_rate']:.4g} Hz nominal, "
            f"model error {p['model_error_scale']:.0%})")

    # ------------------------------------------------------------------ configuration
    def _cross_check(self, values: dict) -> Optional[tuple]:
        if self._n_expected is None:
            return None
        return check_gain_lengths(values, self._n_expected)

    def _on_params(self, changed: List[str]) -> None:
        values = self.params.values
        loop = self.loop
        loop.effort_limits = effort_limits(values, self.model)
        loop.settings = loop_settings(values)
        if self.timer is not None and 'control_rate' in changed:
            self.timer.timer_period_ns = int(1e9 / values['control_rate'])
        if self.timer is not None and 'input_timeout' in changed:
            self.watchdog.timer_period_ns = int(1e9 * self._watchdog_period())
        if any(name in GAIN_PARAMS for name in changed):
            old = loop.controller
            try:
                new = make_controller(values, self.model, self.nominal)
            except ParameterError as exc:
                self.get_logger().error(f'gains not applied: {exc}')
                return
            if hasattr(old, 'parameter_vector') and hasattr(new, 'set_parameter_vector'):
                new.set_parameter_vector(old.parameter_vector)  # retuning keeps what was learnt
            loop.controller = new
            self._make_estimates_template()
            self.get_logger().info(f'controller rebuilt after changing {changed}')
        if 'adaptation_enabled' in changed and hasattr(loop.controller, 'adaptation_enabled'):
            loop.controller.adaptation_enabled = values['adaptation_enabled']

    def _make_estimates_template(self) -> None:
        """(Re)build the labelled estimates message for the current controller."""
        self.messages.set_labels(list(getattr(self.loop.controller, 'parameter_labels', [])))

    # ------------------------------------------------------------------ inputs
    def _on_joint_state(self, msg: JointState) -> None:
        t = stamp_to_sec(msg.header.stamp)
        try:
            hits = self.loop.set_joint_state(msg.name, msg.position, msg.velocity, msg.effort,
                                             t, time.monotonic())
        except MessageError as exc:
            self.reject_js.reject(str(exc))
            return
        if hits and not self.timer_mode and not self._arm_names.isdisjoint(msg.name):
            # on_state: a step per state of the arm, the group a simulator publishes last
            self._step_on_state(t)

    def _on_odom(self, msg: Odometry) -> None:
        if self.loop.world is not None:
            try:
                self.loop.world.add_odometry(*planar_pose(msg))
            except MessageError as exc:
                self.reject_odom.reject(str(exc))

    def _on_world_pose(self, msg: Odometry) -> None:
        try:
            why = self.loop.world.add_world_pose(*planar_pose(msg))
        except MessageError as exc:
            why = self.loop.world.refuse(str(exc))
        if why:
            self.reject_world.reject(why)

    def _on_estop(self, msg: Bool) -> None:
        self.loop.set_estop(bool(msg.data))

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            self.loop.set_trajectory(*joint_trajectory_arrays(msg))
        except MessageError as exc:
            self.reject_traj.reject(str(exc))
            return
        points = msg.points
        self.get_logger().info(f'trajectory: {len(points)} points, '
                               f'{stamp_to_sec(points[-1].time_from_start):.2f} s')

    # ------------------------------------------------------------------ control
    def _step_on_state(self, t: float) -> None:
        loop = self.loop
        if not loop.is_new_state(t):
            return  # this stamp was processed already (a republished lockstep state)
        if self.pub_arm.get_subscription_count() == 0 or (
                self.n_wheels and self.pub_wheel.get_subscription_count() == 0):
            # an answer nobody receives would be lost, and this stamp never answered again
            loop.reason = 'waiting for subscribers of the command topics'
            return
        self._run_step(t)

    def _on_timer(self) -> None:
        self._run_step(self.get_clock().now().nanoseconds * 1e-9)

    def _run_step(self, t: float) -> None:
        if self._shut_down:
            return
        t0 = time.perf_counter()
        wall = time.monotonic()
        res = self.loop.step(t, wall)
        if res.mode == Mode.WAITING and not self.timer_mode:
            return  # lockstep: nothing before the trajectory (and a complete state)
        if not res.publish:
            return
        # joints never received: no arm command at all, the arm drivers keep their own hold
        self._publish(res.efforts, arm=res.mode != Mode.WAITING)
        nominal = 1.0 / self.params['control_rate']
        period = nominal if self._watchdog_zeroed else wall - self._last_step_wall
        self._last_step_wall = wall
        if res.mode in (Mode.HOLD, Mode.TRACKING):
            self._watchdog_zeroed = False      # controlling again: the watchdog re-arms
        self.timer_stats.add(time.perf_counter() - t0, period, nominal)
        if res.q_d is not None and self.loop.steps % self.params['monitor_decimation'] == 0:
            self._publish_monitor(res)

    def _on_watchdog(self) -> None:
        """
        Stop when the inputs are stale by the wall clock (timer mode, checked every 10 ms).

        The joint states were received, or a control step ran, longer ago than input_timeout
        less one watchdog period (with use_sim_time a stopped /clock stops the control timer,
        which then can no longer judge anything): checked every period, the stop (zero wheel
        effort, the arm's static hold: :meth:`ControlLoop.stop_for_stale_inputs`) is out within
        input_timeout of the last state, not one period after it.
        """
        if self._watchdog_zeroed or self._shut_down:
            return
        wall = time.monotonic()
        timeout = self.params['input_timeout'] - self._watchdog_period()
        idle = wall - self._last_step_wall
        received = wall - self.loop.states.oldest_wall()
        if idle <= timeout and not (self.loop.states.complete() and received > timeout):
            return
        self._watchdog_zeroed = True
        tau = self.loop.stop_for_stale_inputs(
            (f'joint states not received for {received:.3f} s' if received > timeout
             else f'no control step for {idle:.3f} s (has /clock stopped?)') + ' (wall clock)')
        self._publish(tau, arm=self.loop.states.complete())

    def _watchdog_period(self) -> float:
        """Return the wall watchdog's period [s]: 10 ms, at most half of input_timeout."""
        return min(WATCHDOG_PERIOD, 0.5 * self.params['input_timeout'])

    def _on_clock_jump(self, jump) -> None:
        if jump.delta.nanoseconds < 0 and jump.clock_change == ClockChange.ROS_TIME_NO_CHANGE:
            self.loop.clock_went_back(-jump.delta.nanoseconds * 1e-9)   # a new simulation
        if jump.delta.nanoseconds < 0 and self.timer is not None:
            self.timer.reset()

    def _publish(self, tau: np.ndarray, arm: bool = True) -> None:
        wheel, arm_msg = self.messages.commands(tau)
        if wheel is not None:
            self.pub_wheel.publish(wheel)
        if arm:
            self.pub_arm.publish(arm_msg)

    def _publish_monitor(self, res) -> None:
        ctrl = self.loop.controller
        theta = ctrl.parameter_vector if hasattr(ctrl, 'parameter_vector') else None
        for topic, payload in self.messages.monitor(res, theta, self.loop.end_effector(res)):
            self.pub_monitor[topic].publish(payload)

    # ------------------------------------------------------------------ services, shutdown
    def _srv_reset(self, request, response):
        ctrl = self.loop.controller
        if hasattr(ctrl, 'reset_adaptation'):
            ctrl.reset_adaptation()
            response.success, response.message = True, 'estimates reset to the nominal model'
        else:
            response.success = False
            response.message = f"{self.params['controller_type']} does not adapt"
        return response

    def _srv_enable(self, request, response):
        self.loop.set_enabled(bool(request.data))
        response.success = True
        response.message = ('output enabled: holding the arm until a new trajectory'
                            if request.data else 'output disabled: zero effort')
        self.get_logger().info(response.message)
        return response

    def shutdown_safely(self) -> None:
        """Publish zero efforts once before the node goes away; publish nothing after it."""
        self._shut_down = True
        try:
            self._publish(np.zeros(self.n))
        except Exception:  # noqa: B902 - context may already be gone
            pass

    # ------------------------------------------------------------------ diagnostics
    def _diag_loop(self):
        loop = self.loop
        s = self.timer_stats.summary()
        level = diag.WARN if s['deadline_misses'] else diag.OK
        if loop.fault:
            level = diag.ERROR
        return level, f"{self.params['controller_type']}: {loop.steps} steps", {
            'mode': self.params['control_mode'], 'steps': loop.steps,
            'saturated steps': loop.saturated_steps,
            'adaptation frozen steps': loop.frozen_steps, 'source restarts': loop.restarts,
            **s}

    def _diag_inputs(self):
        loop = self.loop
        now = (self.get_clock().now().nanoseconds * 1e-9 if self.timer_mode
               else (loop.last_t or 0.0))
        problem = loop.input_problem(now, time.monotonic())
        st = loop.states
        values = {'joint state age [s]': (now - st.oldest_stamp()) if st.complete()
                  else math.inf,
                  'joint state wall age [s]': (time.monotonic() - st.oldest_wall())
                  if st.complete() else math.inf,
                  'missing joints': st.missing() or '-',
                  'trajectory': 'pending' if loop.pending is not None else (
                      'active' if loop.mode == Mode.TRACKING else 'no'),
                  **self.reject_js.values(), **self.reject_traj.values()}
        level = max(self.reject_js.level(), self.reject_traj.level())
        if problem:
            level = max(level, diag.WARN)
        return level, problem or 'inputs OK', values

    def _diag_output(self):
        loop = self.loop
        level = diag.OK if loop.mode in (Mode.TRACKING, Mode.HOLD) else diag.WARN
        if loop.fault:
            level = diag.ERROR
        ref = loop.reference
        blend = ref.blend_remaining(loop.last_t or 0.0) if hasattr(ref, 'blend_remaining') \
            else 0.0
        if not getattr(loop.controller, 'adaptation_enabled', False):
            adaptation = 'off'
        elif loop.last_frozen:
            adaptation = f'frozen ({loop.last_frozen})'
        elif getattr(loop.controller, 'last_step_saturated', False):
            adaptation = 'frozen (an effort saturated)'
        else:
            adaptation = 'on'
        ctrl = loop.controller
        if not getattr(ctrl, 'has_dead_zone', False):
            zone = 'none'
        else:
            share = ctrl.take_dead_zone_share()
            zone = ('no update' if share is None
                    else f'{100.0 * share:.0f} % of the updates inside')
        return level, loop.reason, {
            'state': loop.mode.value, 'enabled': loop.enabled, 'emergency stop': loop.estop,
            'holding': loop.mode == Mode.HOLD, 'blend remaining [s]': blend,
            'adaptation': adaptation, 'adaptation dead zone': zone,
            'wall watchdog': 'tripped' if self._watchdog_zeroed else 'ok'}

    def _diag_world(self):
        loop = self.loop
        now = (self.get_clock().now().nanoseconds * 1e-9 if self.timer_mode
               else (loop.last_t or 0.0))
        values = {**loop.world.status(now), **self.reject_world.values(),
                  **self.reject_odom.values()}
        state = values['world pose source']
        if state == 'ok':
            level = max(self.reject_world.level(), self.reject_odom.level())
            return level, 'world pose: correcting the references', values
        if state == 'lost':
            return diag.WARN, ('world pose lost: odometry only since '
                               f"{values['world pose age [s]']:.2f} s"), values
        return diag.OK, 'no world pose source: odometry only (drift not observable)', values


main = main_for(VdcControllerNode)

if __name__ == '__main__':
    main()
