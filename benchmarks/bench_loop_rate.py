"""
Lockstep loop rate: control steps per second, simulator and controller in separate processes.

pybullet_sim (lockstep) and vdc_controller (on_state) talk over DDS, at the seed's 15 ms period
and at 1 ms. Two measurements per case:

* bare: only the stack (sim, controller, planner); the rate is read from the controller's own
  step counter on ``/diagnostics`` (one message per second, so the probe adds no load);
* main job: the same through ``vdc_run_scenario``, which also records every topic into the bag.

Run: ``.venv/bin/python benchmarks/bench_loop_rate.py [--seconds 6]``.
"""

import argparse
import os
import sys
import time

from scenario_runs import machine, REPO, results_dir, run

sys.path.insert(0, REPO)

SHORT = ['trajectory_node.waypoints=[0.14, -0.02, 0.4214, 0.64, -0.06, 0.43]']
CASES = (  # label, control period [s], trajectory duration [s], monitor decimation, executor
    ('15 ms, EventsExecutor', 0.015, 20.0, 1, 'events'),
    ('15 ms, SingleThreadedExecutor', 0.015, 20.0, 1, 'single'),
    ('1 ms, EventsExecutor', 0.001, 20.0, 1, 'events'),
    ('1 ms, EventsExecutor, monitor every 10th step', 0.001, 20.0, 10, 'events'),
    ('1 ms, SingleThreadedExecutor', 0.001, 20.0, 1, 'single'),
)


def overrides(period, duration, decimation, executor):
    """Return the parameter overrides of one case."""
    return SHORT + [f'pybullet_sim.control_period={period}',
                    f'vdc_controller.control_rate={1.0 / period}',
                    f'vdc_controller.monitor_decimation={decimation}',
                    f'trajectory_node.duration={duration}',
                    f'trajectory_node.sample_period={max(period, 0.005)}',
                    f'/**.executor={executor}']


def bare_rate(items, seconds: float) -> float:
    """Start the stack without a recorder; return controller steps/s over ``seconds``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from diagnostic_msgs.msg import DiagnosticArray

    from vdc_mm_control.tools.stack import StackProcesses, write_overrides
    from vdc_mm_control.tools.stack_description import load_stack

    path = write_overrides(items)
    stack = StackProcesses(load_stack('sim_stack.yaml', 'paper_scenario.yaml', path),
                           log_dir=os.path.join(REPO, 'results', 'benchmarks', 'bare_logs'))
    ctx = Context()
    rclpy.init(args=[], context=ctx)
    node = Node('loop_rate_probe', context=ctx)
    samples = []

    def on_diag(msg):
        for st in msg.status:
            if st.name == 'vdc_controller: control loop':
                values = {kv.key: kv.value for kv in st.values}
                samples.append((time.monotonic(), int(values['steps'])))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 10)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stack.start()
    try:
        deadline = time.monotonic() + 60.0
        while (not samples or samples[-1][1] < 50) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)     # wait until the loop runs
        start = len(samples)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.1)
    finally:
        stack.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        os.unlink(path)
    window = samples[start - 1:]
    if len(window) < 2:
        return float('nan')
    (t0, s0), (t1, s1) = window[0], window[-1]
    return (s1 - s0) / (t1 - t0)


def main() -> None:
    """Run the cases and print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--seconds', type=float, default=6.0, help='bare measurement window')
    args = parser.parse_args()
    out = results_dir('loop_rate')
    rows = []
    for i, (label, period, duration, decimation, executor) in enumerate(CASES):
        items = overrides(period, duration / (10 if period < 0.005 else 1), decimation,
                          executor)
        bare = bare_rate(items, args.seconds)
        m = run(out, f'case{i}', items, extra=['--settle', '0.5'])
        rows.append((label, bare, m))
        print(f'.. {label}: bare {bare:.0f} steps/s', flush=True)
    print('\n| case | bare: steps/s | main job (recording): steps/s | real-time factor | '
          'EE final error [mm] |')
    print('|---|---|---|---|---|')
    for label, bare, m in rows:
        print(f'| {label} | {bare:.0f} | {m["timing"]["control_steps_per_second"]:.0f} | '
              f'{m["timing"]["real_time_factor"]:.2f} | {m["ee_final_error_m"] * 1e3:.2f} |')
    print(f'\nrun folders: {out}; {machine()} at the end')


if __name__ == '__main__':
    main()
