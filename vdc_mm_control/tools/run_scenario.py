"""
``vdc_run_scenario``: the main job. Run the simulated stack on a scenario and keep the evidence.

It starts the stack described by ``--stack`` (default ``config/sim_stack.yaml``: pybullet_sim,
vdc_controller, trajectory_node) with the scenario file (default the seed paper's), records every
topic of the contract into a rosbag2 (MCAP) folder, stops the stack when the trajectory is over,
and writes ``metrics.json`` and the figures into ``results/<name>/``::

    vdc_run_scenario                                  # VDC on the seed's scenario
    vdc_run_scenario --controller-type pd --name pd   # a baseline
    vdc_run_scenario --set vdc_controller.gain_set=seed --set pybullet_sim.payload_mass=0.5
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from typing import Dict, Optional, Sequence

from vdc_mm_control.tools.stack import (add_stack_arguments, check_stack_arguments,
                                        StackProcesses, write_overrides)
from vdc_mm_control.tools.stack_description import load_stack, merged_parameters, NodeEntry

WHEELS = ['wheel_right_joint', 'wheel_left_joint']
#: Per node, the topics whose publishers the recorder must have matched before the run starts.
GATE_TOPICS = {
    'pybullet_sim': ('/joint_states', '/odom', '/ground_truth/odom', '/ground_truth/end_effector',
                     '/clock'),
    'vdc_controller': ('/wheel_base_controller/commands', '/arm_controller/commands',
                       '/vdc_controller/commanded_efforts', '/vdc_controller/tracking_error',
                       '/vdc_controller/end_effector/desired',
                       '/vdc_controller/end_effector/actual',
                       '/vdc_controller/parameter_estimates'),
}
ARM = ['arm_joint_1', 'arm_joint_2', 'arm_joint_3']
#: Simulated seconds the stack keeps running after the evaluation window [s].
STOP_MARGIN = 0.5


def _entry(entries: Sequence[NodeEntry], name: str) -> Optional[NodeEntry]:
    return next((e for e in entries if e.executable == name), None)


def record_run(entries: Sequence[NodeEntry], bag_dir: str, log_dir: str, settle: float,
               timeout: float, plan_timeout: float = 60.0,
               single_process: bool = False) -> Dict[str, object]:
    """
    Start the stack, record until the trajectory is over (+ settle), stop; return run info.

    ``single_process``: the nodes run in this process on the recorder's executor
    (:mod:`vdc_mm_control.tools.in_process`) instead of one process each.
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from trajectory_msgs.msg import JointTrajectory

    from vdc_mm_control.ros_common import qos
    from vdc_mm_control.tools.recorder import BagRecorder

    in_nodes: list = []
    if single_process:
        from vdc_mm_control.tools import in_process
        in_process.register_sources(entries)
        ctx = rclpy.get_default_context()
        rclpy.init(args=in_process.ros_arguments(entries), context=ctx)
    else:
        ctx = Context()
        rclpy.init(args=[], context=ctx)
    node = Node('vdc_run_scenario', context=ctx,
                parameter_overrides=[Parameter('use_sim_time', value=True)])
    executor = EventsExecutor(context=ctx)  # the recorder must keep up with the lockstep loop
    executor.add_node(node)
    recorder = BagRecorder(node, bag_dir)
    state = {'clock': 0.0, 'end': math.inf, 'first_wall': None, 'last_wall': None,
             'first_clock': None, 'duration': None}

    def on_clock(msg: Clock) -> None:
        t = msg.clock.sec + 1e-9 * msg.clock.nanosec
        now = time.monotonic()
        if t > 0.0 and state['first_wall'] is None:
            state['first_wall'], state['first_clock'] = now, t
        if t > state['clock']:
            state['last_wall'] = now
        state['clock'] = max(state['clock'], t)

    def on_traj(msg: JointTrajectory) -> None:
        if msg.points:
            last = msg.points[-1].time_from_start
            start = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            start = start if start > 0 else state['clock']
            state['duration'] = last.sec + 1e-9 * last.nanosec
            # run past the evaluation window, so that every sample inside it is recorded
            # whatever the wall-clock timing of the stop (the window is cut by stamps)
            state['end'] = start + state['duration'] + settle + STOP_MARGIN

    stop = {'requested': False}

    def on_signal(signum, frame):  # noqa: ARG001 - signal handler signature
        stop['requested'] = True   # checked by the loop: the stack is always stopped
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node.create_subscription(Clock, '/clock', on_clock, qos.CLOCK)
    node.create_subscription(JointTrajectory, '/vdc_controller/joint_trajectory', on_traj,
                             qos.LATCHED)
    stack = StackProcesses([] if single_process else entries, log_dir=log_dir)

    def start(entries_now: Sequence[NodeEntry]) -> None:
        if single_process:
            for n in in_process.create_nodes(entries_now):
                in_nodes.append(n)
                executor.add_node(n)
        else:
            stack.start(len(entries_now))
    names = [e.executable for e in entries]
    wall0 = time.monotonic()
    failed: list = []
    try:
        # Everything but the planner first; the simulation cannot step before the controller
        # has a trajectory, so once the recorder has matched every publisher, starting the
        # planner starts a run that is recorded from its first step.
        planner = names.index('trajectory_node') if 'trajectory_node' in names \
            else len(entries)
        start(entries[:planner])
        gate = [t for name in names for t in GATE_TOPICS.get(name, ())]
        deadline = time.monotonic() + 60.0
        # matched (not merely discovered) publishers: a volatile message sent before the
        # match would never reach the bag
        while any(recorder.matched(t) == 0 for t in gate) and not stack.failed():
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                failed = [f'no publishers after 60 s on '
                          f'{[t for t in gate if recorder.matched(t) == 0]}']
                break
        t_settle = time.monotonic() + 0.5
        while time.monotonic() < t_settle:
            executor.spin_once(timeout_sec=0.05)
        start(entries[planner:])
        planned_by = time.monotonic() + plan_timeout
        while not failed and state['clock'] < state['end']:
            executor.spin_once(timeout_sec=0.05)
            failed = stack.failed()
            if stop['requested']:
                failed = failed or ['interrupted']
            elif state['duration'] is None and time.monotonic() > planned_by:
                failed = [f'no trajectory within {plan_timeout:.0f} s (see '
                          f'{os.path.join(log_dir, "trajectory_node.log")})']
            elif time.monotonic() - wall0 > timeout:
                failed = [f'timeout after {timeout:.0f} s wall (sim time {state["clock"]:.2f} s)']
    finally:
        if single_process:
            in_process.stop_nodes(in_nodes)
            codes = [0] * len(entries)
        else:
            codes = stack.stop()
        # let the last messages in, then close the bag
        t_end = time.monotonic() + 0.3
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
        recorder.close()
        executor.shutdown()        # its callbacks torn down before the nodes' entities go
        if single_process:
            in_process.destroy_nodes(in_nodes)
            in_process.use_startup_sources(None)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    run_wall = None
    if state['first_wall'] is not None and state['last_wall'] is not None:
        run_wall = state['last_wall'] - state['first_wall']
    return {'exit_codes': dict(zip(names, codes)), 'single_process': single_process,
            'failed': failed, 'sim_time_s': state['clock'],
            'trajectory_duration_s': state['duration'], 'settle_s': settle,
            'wall_time_s': time.monotonic() - wall0, 'run_wall_time_s': run_wall,
            'recorded': recorder.counts,
            'sim_time_stepped_s': (state['clock'] - state['first_clock']
                                   if state['first_clock'] is not None else 0.0)}


def analyse(bag_dir: str, out_dir: str, entries: Sequence[NodeEntry], info: Dict[str, object],
            title: str, figures: bool = True) -> Dict[str, object]:
    """Compute metrics from the bag, write metrics.json (and the figures); return the metrics."""
    from vdc_mm_control.tools.analysis import align, metrics, odometry_drift, read_run
    from vdc_mm_control.tools.plots import plot_run

    ctrl = _entry(entries, 'vdc_controller')
    cparams = merged_parameters(ctrl) if ctrl else {}
    sim = _entry(entries, 'pybullet_sim')
    sparams = merged_parameters(sim) if sim else {}
    wheels = cparams.get('wheel_joints', WHEELS)
    arm = cparams.get('arm_joints', ARM)
    data = read_run(bag_dir)
    window = None
    if info.get('trajectory_duration_s') is not None:
        window = info['trajectory_duration_s'] + info['settle_s']
    series = align(data, window)
    planner = _entry(entries, 'trajectory_node')
    waypoints = merged_parameters(planner).get('waypoints') if planner else None
    out = metrics(series, joint_names=wheels + arm,
                  path_start=waypoints[:3] if waypoints else None)
    out['odom_final_drift_m'] = odometry_drift(data, window)
    # Everything above is a function of the stamped samples in the window (identical for two
    # runs of a lockstep stack, however loaded the machine); what depends on the wall clock is
    # kept apart under 'timing'.
    first = min(data.ee_desired) if data.ee_desired else 0
    steps = sum(1 for stamp in data.joint_stamps if stamp >= first)   # one per simulated state
    run_wall = info.get('run_wall_time_s') or info['wall_time_s']
    out.update({
        'controller_type': cparams.get('controller_type', 'vdc'),
        'gain_set': cparams.get('gain_set', 'default'),
        'adaptation_enabled': cparams.get('adaptation_enabled', True),
        'model_error_scale': cparams.get('model_error_scale', 0.0),
        'model_error_seed': cparams.get('model_error_seed', 0),
        'payload_mass_kg': sparams.get('payload_mass', 0.0),
        'control_period_s': sparams.get('control_period'),
        'lockstep': sparams.get('lockstep'),
        'control_steps': out['samples'],
        'node_exit_codes': info['exit_codes'],
        'timing': {
            'wall_time_s': info['wall_time_s'],
            'single_process': info.get('single_process', False),
            'control_steps_run': steps,
            'control_steps_per_second': steps / run_wall if run_wall else None,
            'sim_time_s': info['sim_time_s'],
            'real_time_factor': (info['sim_time_stepped_s'] / run_wall) if run_wall else None,
            'recorded_messages': info['recorded'],
        },
    })
    with open(os.path.join(out_dir, 'metrics.json'), 'w') as f:
        json.dump(out, f, indent=2)
    out['figures'] = plot_run(series, out_dir, title) if figures else []
    return out


def _errors(log_dir: str) -> list:
    """Return the ERROR/FATAL lines of the node logs (what to show when a run fails)."""
    lines = []
    for name in sorted(os.listdir(log_dir)) if os.path.isdir(log_dir) else []:
        with open(os.path.join(log_dir, name)) as f:
            lines += [f'{name}: {ln.strip()}' for ln in f if 'ERROR' in ln or 'FATAL' in ln]
    return lines


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Run the main job."""
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_stack_arguments(parser)
    parser.add_argument('--controller-type', choices=('vdc', 'pd', 'computed_torque'),
                        help='shortcut for --set vdc_controller.controller_type=...')
    parser.add_argument('--name', help='run folder name (default: <controller>_<time>)')
    parser.add_argument('--results', default='results', help='parent folder of run folders')
    parser.add_argument('--settle', type=float, default=2.0,
                        help='simulated seconds to keep running after the trajectory ends')
    parser.add_argument('--timeout', type=float, default=900.0, help='wall-clock limit [s]')
    parser.add_argument('--plan-timeout', type=float, default=60.0,
                        help='wall seconds to wait for the trajectory before giving up')
    parser.add_argument('--single-process', action='store_true',
                        help='run the nodes in this process on one executor (as a component '
                        'container would) instead of one process each')
    args = parser.parse_args(argv)
    overrides = list(args.overrides)
    if args.controller_type:
        overrides.append(f'vdc_controller.controller_type={args.controller_type}')
    check_stack_arguments(args, 'vdc_run_scenario')      # before any folder is made
    name = args.name or f"{args.controller_type or 'vdc'}_{time.strftime('%Y%m%d_%H%M%S')}"
    out_dir = os.path.abspath(os.path.join(args.results, name))
    bag_dir = os.path.join(out_dir, 'bag')
    if os.path.exists(bag_dir):
        sys.exit(f'vdc_run_scenario: {bag_dir} exists; choose another --name')
    os.makedirs(out_dir, exist_ok=True)
    override_file = write_overrides(overrides, out_dir)
    entries = load_stack(args.stack, args.scenario, override_file, args.params_files)
    print(f'vdc_run_scenario: {[e.executable for e in entries]} on {args.scenario} '
          f'{overrides or ""} -> {out_dir}', flush=True)
    info = record_run(entries, bag_dir, os.path.join(out_dir, 'logs'), args.settle,
                      args.timeout, args.plan_timeout, single_process=args.single_process)
    if info['failed']:
        print(f'vdc_run_scenario: FAILED: {info["failed"]}; node logs in {out_dir}/logs',
              file=sys.stderr)
        for line in _errors(os.path.join(out_dir, 'logs')):
            print(f'  {line}', file=sys.stderr)
        sys.exit(1)
    result = analyse(bag_dir, out_dir, entries, info, title=name)
    bad = {k: v for k, v in info['exit_codes'].items() if v != 0}
    print(f"vdc_run_scenario: {result['controller_type']}: EE RMS error after "
          f"{result['settle_time_s']:.0f} s {result['ee_rms_error_m'] * 1e3:.2f} mm, max "
          f"{result['ee_max_error_m'] * 1e3:.2f} mm, final {result['ee_final_error_m'] * 1e3:.2f}"
          f" mm; {result['control_steps']} steps, "
          f"{result['timing']['control_steps_per_second'] or 0:.0f} steps/s, "
          f"wall {result['timing']['wall_time_s']:.1f} s")
    print(f'vdc_run_scenario: results in {out_dir}: metrics.json, bag/ (MCAP), '
          + ', '.join(os.path.basename(p) for p in result['figures']) + ', logs/')
    if bad:
        print(f'vdc_run_scenario: nodes exited with errors: {bad}', file=sys.stderr)
        sys.exit(1)


if __name__ == '__main__':
    main()
