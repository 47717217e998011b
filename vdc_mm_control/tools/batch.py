"""
``vdc_batch``: the simulated stack in one process, without DDS, with the lockstep semantics.

The same code the nodes run, wired directly: the simulator, the controller and the planner are
built from the same resolved parameters (:func:`vdc_mm_control.params.resolver.resolve` of the
stack's parameter files, the nodes' own resolver) by the same factories
(:mod:`vdc_mm_control.sim.factory`, :mod:`vdc_mm_control.control.factory`,
:mod:`vdc_mm_control.planning.factory`), and they exchange the same ROS message objects, built
and read by the same functions (:class:`~vdc_mm_control.ros_common.sim_messages.StateMessages`,
:class:`~vdc_mm_control.ros_common.controller_messages.ControllerMessages`,
:func:`~vdc_mm_control.ros_common.messages.plan_messages`, ``joint_trajectory_arrays``,
``planar_pose``). What DDS would do in between is done in the order the DDS stack does it:

1. the simulator's state at t = 0 goes to the planner and the controller (its messages in the
   order the simulator publishes them: ``/clock``, ``/localization/odom``, ``/odom``, the ground
   truth, ``/joint_states`` per driver group, the arm last);
2. the planner plans from the first complete state and its ``/odom`` (the trajectory_node's
   rule) and its trajectory goes to the controller;
3. the t = 0 state is delivered again (the simulator republishes a state it has no commands for)
   and from then on, per state, the controller steps on the arm's ``/joint_states`` message and
   its command pair steps the simulator one control period;
4. until the simulated time passes the end of the trajectory + ``settle`` + the main job's stop
   margin.

It writes the main job's run folder: ``metrics.json`` (the same analysis), the rosbag2 (MCAP)
folder with the contract's topics (the messages serialised with rclpy, bag time = the simulated
time) and the figures. ``timing`` in the metrics is this process's wall time. Not reproduced:
``/diagnostics`` (no node publishes them) and the republished lockstep states in the bag (the
DDS bag holds the t = 0 state a wall-time-dependent number of times).

Usage::

    vdc_batch                                   # the seed scenario, results/batch_<time>/
    vdc_batch --set pybullet_sim.payload_mass=0.5 --name payload
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Dict, Optional, Sequence

import numpy as np

from vdc_mm_control.control.factory import build_loop
from vdc_mm_control.control.loop import Mode
from vdc_mm_control.errors import VdcMmError
from vdc_mm_control.params.resolver import resolve
from vdc_mm_control.planning import factory as planning
from vdc_mm_control.planning.mobile_ik import RobotState
from vdc_mm_control.ros_common.controller_messages import (ARM_COMMANDS, ControllerMessages,
                                                           WHEEL_COMMANDS)
from vdc_mm_control.ros_common.messages import (joint_trajectory_arrays, JointStateCache,
                                                plan_messages, planar_pose, stamp_to_sec)
from vdc_mm_control.ros_common.sim_messages import StateMessages
from vdc_mm_control.sim.factory import build_robot
from vdc_mm_control.tools.recorder import BagFile, standard_cdr
from vdc_mm_control.tools.run_scenario import analyse, STOP_MARGIN
from vdc_mm_control.tools.stack import add_stack_arguments, check_stack_arguments, write_overrides
from vdc_mm_control.tools.stack_description import load_stack, NodeEntry

#: The nodes a batch run needs, as the stack names them.
NODES = ('pybullet_sim', 'vdc_controller', 'trajectory_node')


class BatchError(VdcMmError):
    """A batch run could not start or did not finish (the message says why)."""


class _Bag:
    """The run's bag, or nothing (``path`` None): serialises what it is given."""

    def __init__(self, path: Optional[str]) -> None:
        self.file = None
        if path is not None:
            from rclpy.serialization import serialize_message
            self.file = BagFile(path)
            self._serialize = serialize_message
        self.t_ns = 0

    def write(self, topic: str, payload, standard: bool = False) -> None:
        """Write a message (or its bytes); ``standard``: as the wire holds it (slow, rare)."""
        if self.file is not None and payload is not None:
            if isinstance(payload, bytes):
                data = payload
            elif standard:
                data = standard_cdr(payload)
            else:
                data = self._serialize(payload)
            self.file.write(topic, self.t_ns, data)

    def close(self) -> Dict[str, int]:
        if self.file is None:
            return {}
        self.file.close()
        return dict(self.file.counts)


def _values(entries: Sequence[NodeEntry]) -> Dict[str, dict]:
    by_name = {e.executable: e for e in entries}
    missing = [n for n in NODES if n not in by_name]
    if missing:
        raise BatchError(f'the stack has no {missing}: a batch run needs {list(NODES)}')
    return {n: resolve(n, by_name[n].param_files) for n in NODES}


def simulate(values: Dict[str, dict], bag_path: Optional[str], settle: float,
             log=None) -> Dict[str, object]:
    """
    Run the lockstep loop of the three nodes' values; return the run info of the main job.

    ``values``: node name -> its resolved parameters. Raises BatchError when the simulator is
    not in lockstep, the controller not in on_state mode, or the planner cannot plan.
    """
    sim_v, ctrl_v, plan_v = (values[n] for n in NODES)
    if not sim_v['lockstep'] or ctrl_v['control_mode'] != 'on_state':
        raise BatchError('a batch run is lockstep: pybullet_sim.lockstep true and '
                         'vdc_controller.control_mode on_state (the scenario file sets both)')
    wall0 = time.monotonic()
    robot = build_robot(sim_v)
    bag = _Bag(bag_path)
    try:
        setup = build_loop(ctrl_v, log=log)
        loop = setup.loop
        kin = planning.kinematics(plan_v)
        planner = planning.planner(plan_v, kin)
        names = list(robot.names)
        n_wheels = len(sim_v['wheel_joints'])
        frames = (sim_v['odom_frame'], sim_v['world_frame'], sim_v['base_frame'])
        sim_msgs = StateMessages(names, n_wheels, frames, serialized=False)
        # the bag gets the simulator's serialised templates (the bytes pybullet_sim publishes)
        sim_cdr = StateMessages(names, n_wheels, frames, serialized=True) if bag.file else None
        ctrl_msgs = ControllerMessages(setup.model.joint_names, setup.model.n_wheels,
                                       ctrl_v['odom_frame'])
        ctrl_msgs.set_labels(list(getattr(loop.controller, 'parameter_labels', [])))
        topics = sim_msgs.topics
        publish = {'/clock': sim_v['publish_clock'],
                   '/ground_truth/end_effector': sim_v['publish_ground_truth_ee']}
        arm = frozenset(setup.model.arm_joints)
        decimation = ctrl_v['monitor_decimation']
        planner_states = JointStateCache(kin.joint_names)
        mobile = kin.n_wheels > 0
        plan_state = {'odom': None, 'stamp': None}

        def deliver(state, to_planner: bool) -> Optional[object]:
            """Hand a state's messages to the bag, the planner and the controller."""
            bag.t_ns = int(round(state.time * 1e9))
            result = None
            payloads = sim_msgs.build(state)
            raw = sim_cdr.build(state) if sim_cdr is not None else payloads
            for topic, payload, data in zip(topics, payloads, raw):
                if not publish.get(topic, True):
                    continue
                if isinstance(data, list):
                    for msg in data:
                        bag.write(topic, msg)
                else:
                    bag.write(topic, data)
                for msg in payload if isinstance(payload, list) else (payload,):
                    if topic == '/joint_states':
                        if to_planner and planner_states.update(msg):
                            plan_state['stamp'] = stamp_to_sec(msg.header.stamp)
                        t = stamp_to_sec(msg.header.stamp)
                        hits = loop.set_joint_state(msg.name, msg.position, msg.velocity,
                                                    msg.effort, t, time.monotonic())
                        if hits and not arm.isdisjoint(msg.name) and loop.is_new_state(t):
                            result = control(t)
                    elif topic == '/odom':
                        stamp, pose = planar_pose(msg)
                        if to_planner:
                            plan_state['odom'] = np.array(pose)
                        if loop.world is not None:
                            loop.world.add_odometry(stamp, pose)
                    elif topic == '/localization/odom' and loop.world is not None:
                        loop.world.add_world_pose(*planar_pose(msg))
            return result

        def control(t: float):
            res = loop.step(t, time.monotonic())
            if res.mode == Mode.WAITING or not res.publish:
                return None
            wheel, arm_cmd = ctrl_msgs.commands(res.efforts)
            bag.write(WHEEL_COMMANDS, wheel)
            bag.write(ARM_COMMANDS, arm_cmd)
            if res.q_d is not None and loop.steps % decimation == 0:
                ctrl = loop.controller
                theta = ctrl.parameter_vector if hasattr(ctrl, 'parameter_vector') else None
                for topic, payload in ctrl_msgs.monitor(res, theta, loop.end_effector(res)):
                    bag.write('/vdc_controller/' + topic[2:], payload)
            return np.concatenate([wheel.data if wheel is not None else [], arm_cmd.data])

        state = robot.state()
        deliver(state, to_planner=True)
        if not planner_states.complete() or (mobile and plan_state['odom'] is None):
            raise BatchError(f'the planner has no complete state: missing '
                             f'{planner_states.missing() or ["/odom"]}')
        measured = RobotState(plan_state['odom'] if mobile else np.zeros(3),
                              planner_states.position.copy())
        result = planning.plan(planner, plan_v, planning.waypoints(plan_v), measured)
        traj_msg, path_msg = plan_messages(result, plan_state['stamp'] or 0.0,
                                           plan_v['odom_frame'], plan_v['start_delay'])
        bag.write('/vdc_controller/joint_trajectory', traj_msg, standard=True)
        bag.write('/trajectory_node/desired_path', path_msg)
        loop.set_trajectory(*joint_trajectory_arrays(traj_msg))
        duration = stamp_to_sec(traj_msg.points[-1].time_from_start)
        start = stamp_to_sec(traj_msg.header.stamp)
        end = (start if start > 0 else state.time) + duration + settle + STOP_MARGIN
        first_wall = time.monotonic()
        efforts = deliver(state, to_planner=False)       # the republished t = 0 state
        t_first = state.time
        while state.time < end:
            if efforts is None:
                raise BatchError(f'the controller sent no command at t = {state.time:.3f} s '
                                 f'({loop.mode.value}: {loop.reason})')
            state = robot.step(efforts)
            efforts = deliver(state, to_planner=False)
        run_wall = time.monotonic() - first_wall
    finally:
        counts = bag.close()
        robot.close()
    return {'exit_codes': {n: 0 for n in NODES}, 'failed': [], 'sim_time_s': state.time,
            'trajectory_duration_s': duration, 'settle_s': settle,
            'wall_time_s': time.monotonic() - wall0, 'run_wall_time_s': run_wall,
            'recorded': counts, 'sim_time_stepped_s': state.time - t_first}


def run_batch(out_dir: str, overrides: Sequence[str] = (),
              scenario: str = 'paper_scenario.yaml', stack: str = 'sim_stack.yaml',
              bag: bool = True, figures: bool = True, settle: float = 2.0,
              keep_bag: bool = True, title: Optional[str] = None,
              params_files: Sequence[str] = ()) -> Dict[str, object]:
    """
    Run one scenario in process into ``out_dir``; return what metrics.json holds.

    ``overrides``: ``node.param=value`` strings (typed as rcl types them), applied after the
    node-keyed ``params_files`` (applied after the scenario). ``bag`` False skips
    the bag and with it the analysis (the metrics are then the run info only); ``keep_bag``
    False deletes it after the analysis. Raises ParameterError/BatchError (or the planner's
    PlanningError) when the run cannot be made.
    """
    os.makedirs(out_dir, exist_ok=True)
    override_file = write_overrides(list(overrides), out_dir)
    entries = load_stack(stack, scenario, override_file, params_files)
    values = _values(entries)
    bag_dir = os.path.join(out_dir, 'bag')
    if bag and os.path.exists(bag_dir):
        raise BatchError(f'{bag_dir} exists; choose another folder')
    info = simulate(values, bag_dir if bag else None, settle)
    if not bag:
        return info
    metrics = analyse(bag_dir, out_dir, entries, info,
                      title=title or os.path.basename(os.path.abspath(out_dir)), figures=figures)
    if not keep_bag:
        import shutil
        shutil.rmtree(bag_dir)
    return metrics


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Run one scenario in process (``vdc_batch``)."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_stack_arguments(parser)
    parser.add_argument('--name', help='run folder name (default: batch_<time>)')
    parser.add_argument('--results', default='results', help='parent folder of run folders')
    parser.add_argument('--settle', type=float, default=2.0,
                        help='simulated seconds to keep running after the trajectory ends')
    parser.add_argument('--no-figures', action='store_true', help='skip the figures')
    args = parser.parse_args(argv)
    check_stack_arguments(args, 'vdc_batch')
    name = args.name or f"batch_{time.strftime('%Y%m%d_%H%M%S')}"
    out_dir = os.path.abspath(os.path.join(args.results, name))
    try:
        m = run_batch(out_dir, args.overrides, args.scenario, args.stack,
                      figures=not args.no_figures, settle=args.settle, title=name,
                      params_files=args.params_files)
    except VdcMmError as exc:
        sys.exit(f'vdc_batch: {exc}')
    timing = m['timing']
    print(f"vdc_batch: {m['controller_type']}: EE RMS error after {m['settle_time_s']:.0f} s "
          f"{m['ee_rms_error_m'] * 1e3:.2f} mm, max {m['ee_max_error_m'] * 1e3:.2f} mm; "
          f"{m['control_steps']} steps in {timing['wall_time_s']:.1f} s wall "
          f"({timing['control_steps_per_second']:.0f} steps/s); results in {out_dir}")


if __name__ == '__main__':
    main()
