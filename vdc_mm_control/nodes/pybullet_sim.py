"""
The ``pybullet_sim`` node: the simulated robot, with the topics of both hardware drivers.

Publishes, per state, the messages of :mod:`vdc_mm_control.ros_common.sim_messages` in its
order: ``/clock``, ``/localization/odom``, ``/odom`` (wheel-encoder odometry, stamped with the
wheel sample's time), ``/ground_truth/odom``, ``/ground_truth/end_effector``, then
``/joint_states`` once per driver group (wheels, then arm), each stamped with its sample time
(effort: the delivered motor torque, or the clamped command with ideal actuators). Subscribes
``/wheel_base_controller/commands`` and ``/arm_controller/commands`` (Float64MultiArray in the
order of ``wheel_joints``/``arm_joints``) and the latched ``/emergency_stop``.

``lockstep: true``: after publishing the state at t, wait for one new valid message on each
command topic, apply them for one control period, publish the state at t + period. Without a
complete pair within ``lockstep_timeout`` wall seconds, the same state is published again with
the same stamp and time does not advance. ``lockstep: false``: a steady-clock timer steps at real
time, one bus cycle per tick (the finest sample period of ``loop_timing``: 5 ms, the arm's bus,
with this robot's), with the newest command, as the drivers write it at each cycle; each group's
``/joint_states`` (and ``/odom`` with the wheels') is published when it has a new sample, the
other topics once per control period; commands older than ``command_timeout`` give zero
effort. docs/simulation.md has details.
"""

from __future__ import annotations

import math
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

from vdc_mm_control.errors import MessageError
from vdc_mm_control.params import specs
from vdc_mm_control.ros_common import diagnostics as diag, qos
from vdc_mm_control.ros_common.messages import parse_command
from vdc_mm_control.ros_common.node_main import main_for, shutdown_requested
from vdc_mm_control.ros_common.params import ParameterSet
from vdc_mm_control.ros_common.sim_messages import StateMessages
from vdc_mm_control.sim.factory import build_robot, cross_check
from vdc_mm_control.sim.pybullet_robot import SimState


SPECS = specs('pybullet_sim')


class PybulletSim(Node):
    """The simulated robot node (thin: physics and sensors live in vdc_mm_control.sim)."""

    def __init__(self) -> None:
        super().__init__('pybullet_sim')
        if self.get_parameter('use_sim_time').value:
            # The sim is the time source: it would only receive its own /clock.
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, False)])
            self.get_logger().info('use_sim_time ignored: pybullet_sim publishes /clock')
        self.params = ParameterSet(self, SPECS, cross_check=cross_check)
        v = self.params.values
        self.wheel_joints: List[str] = list(v['wheel_joints'])
        self.arm_joints: List[str] = list(v['arm_joints'])
        self.lockstep: bool = v['lockstep']
        self.real_time = not self.lockstep   # thread_priority applies (ros_common/node_main.py)
        self.robot = build_robot(v)
        for notice in self.robot.notices:
            self.get_logger().info(f'robot description: {notice}')
        self.names = self.robot.names
        self.nw = len(self.wheel_joints)
        self._frames = (v['odom_frame'], v['world_frame'], v['base_frame'])

        self.pub_clock = (self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
                          if v['publish_clock'] else None)
        self.pub_odom = self.create_publisher(Odometry, '/odom', qos.STATE_PUB)
        self.pub_truth = self.create_publisher(Odometry, '/ground_truth/odom', qos.STATE_PUB)
        self.pub_ee = (self.create_publisher(PointStamped, '/ground_truth/end_effector',
                                             qos.STATE_PUB)
                       if v['publish_ground_truth_ee'] else None)
        self.pub_joints = self.create_publisher(JointState, '/joint_states', qos.STATE_PUB)
        self.pub_world = (self.create_publisher(Odometry, '/localization/odom', qos.STATE_PUB)
                          if self.robot.localization is not None
                          and self.robot.localization.enabled else None)

        # Latest valid command per group: (efforts, wall receive time); in lockstep only those
        # received since the first publication of the current state count.
        self._cmd: Dict[str, Optional[np.ndarray]] = {'wheel': None, 'arm': None}
        self._cmd_wall: Dict[str, float] = {'wheel': -math.inf, 'arm': -math.inf}
        self._sizes = {'wheel': self.nw, 'arm': len(self.arm_joints)}
        self.rejects = {'wheel': diag.RejectLog(self, '/wheel_base_controller/commands'),
                        'arm': diag.RejectLog(self, '/arm_controller/commands')}
        self.estop = False
        self.republished = 0
        self._stopped = False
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
            self.timer = self.create_timer(self.robot.realtime_tick * self.robot.dt,
                                           self._realtime_step, clock=steady)
        # real time: the sample time of each group's /joint_states last published (a group
        # sampled every other tick is published every other tick, as its driver does)
        self._published_samples: Dict[str, float] = {}
        self.diagnostics = diag.Diagnostics(self, hardware_id='pybullet')
        self.diagnostics.add_task('simulation', self._diag_sim)
        self.diagnostics.add_task('commands', self._diag_commands)
        self._messages = StateMessages(self.names, self.nw, self._frames,
                                       serialized=v['serialized_publish'])
        if v['serialized_publish'] and not self._messages.serialized:
            self.get_logger().warning('serialised message templates failed their round trip: '
                                      'publishing messages')
        self._pub_order = None
        self._publish(self.robot.state())
        self.get_logger().info(
            f"pybullet_sim ready: {len(self.names)} joints, physics {v['physics_rate']:g} Hz, "
            f'control period {self.robot.control_period:g} s, '
            f"{'lockstep' if self.lockstep else 'real time'}, payload {v['payload_mass']:g} kg, "
            f'actuators: {self.robot.actuator_source}')

    # ------------------------------------------------------------------ inputs
    def _on_command(self, group: str, msg: Float64MultiArray) -> None:
        if self._stopped:
            return      # shut down (in a shared process the executor may still deliver)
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

    def _advance(self, efforts: np.ndarray, steps: Optional[int] = None) -> None:
        state = self.robot.step(efforts, steps)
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
        # as the drivers do: no arm command for command_timeout (or none yet) -> the servos
        # hold their positions (on_command_timeout: hold) or go limp; wheels: zero (the MCU's
        # watchdog); an e-stop is torque off
        self.robot.hold_arm(self._cmd['arm'] is None and not self.estop
                            and self.params['on_command_timeout'] == 'hold')
        self._advance(self._efforts(), self.robot.realtime_tick)

    # ------------------------------------------------------------------ outputs
    def _publish(self, s: SimState) -> None:
        skip = () if self.lockstep else self._not_due(s)
        for (topic, pub), payload in zip(self._state_publishers(), self._messages.build(s)):
            if pub is None or topic in skip:
                continue
            for msg in payload if isinstance(payload, list) else (payload,):
                pub.publish(msg)
        self._last_pub_wall = time.monotonic()

    def _state_publishers(self):
        """
        Return (entry, publisher) in the order of ``StateMessages.topics`` (None: not published).

        Entries are the topic names, a group's /joint_states as ``/joint_states:<group>``.
        """
        if self._pub_order is None:
            by_topic = {'/clock': self.pub_clock, '/localization/odom': self.pub_world,
                        '/odom': self.pub_odom, '/ground_truth/odom': self.pub_truth,
                        '/ground_truth/end_effector': self.pub_ee,
                        '/joint_states': self.pub_joints}
            groups = iter(g for g, _, _ in self._messages.groups)
            self._pub_order = [(f'{t}:{next(groups)}' if t == '/joint_states' else t,
                                by_topic[t]) for t in self._messages.topics]
        return self._pub_order

    def _not_due(self, s: SimState) -> set:
        """
        Return the entries (as :meth:`_state_publishers` names them) not to publish this tick.

        In real time: the /joint_states of a group whose sample was published already, and
        /odom with the wheels' (the drivers publish each sample once); /clock and the ground
        truth only at the control instants, as in lockstep (every node on sim time takes each
        /clock: at every 5 ms tick that cost the stack a further tenth of a core).
        """
        skip = (set() if self.robot.loop.at_control_instant else
                {'/clock', '/ground_truth/odom', '/ground_truth/end_effector'})
        for g, t in s.sample_times.items():
            if self._published_samples.get(g) == t:
                skip.add(f'/joint_states:{g}')
                if g == 'wheel':
                    skip.add('/odom')
            self._published_samples[g] = t
        return skip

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
                message += (f', {self.stale_steps} steps with stale commands (zero wheel '
                            'effort, the arm ' + ('held by its servos' if self.robot.holding
                                                  else 'without current') + ')')
        ages = {f'{g} sample age [s]': t - ts
                for g, ts in self.robot.state().sample_times.items()}
        periods = int(round(t / self.robot.control_period))   # = steps in lockstep
        values = {'sim_time': t, 'control_steps': periods, 'loop_timing':
                  self.params['loop_timing'], **ages,
                  'control_steps_per_s': periods / wall, 'real_time_factor': t / wall,
                  'lockstep': self.lockstep, 'republished_states': self.republished,
                  'extra_commands': self.extra_commands, 'stale_steps': self.stale_steps,
                  'arm held by its servos': self.robot.holding,
                  'emergency_stop': self.estop}
        if not self.lockstep:
            values['real_time_tick_s'] = self.robot.realtime_tick * self.robot.dt
            values['ticks'] = self.steps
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
        self._stopped = True
        self.timer.cancel()
        if self._cmd_node is not self:
            self._cmd_node.destroy_node()
        self.robot.close()


main = main_for(PybulletSim)

if __name__ == '__main__':
    main()
