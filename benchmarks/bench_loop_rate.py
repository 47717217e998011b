"""
Lockstep loop rate: control steps per second, simulator and controller in separate processes.

pybullet_sim and vdc_controller talk over DDS, at the seed's 15 ms period and at 1 ms.

Each case runs the main job on a short trajectory and reports the steps per second of the
recorded run (from the first to the last simulated step, start-up excluded).
Run: ``.venv/bin/python benchmarks/bench_loop_rate.py``.
"""

from scenario_runs import results_dir, run

SHORT = ['trajectory_node.waypoints=[0.14, -0.02, 0.4214, 0.64, -0.06, 0.43]']
CASES = (
    ('15 ms, monitoring every step', 0.015, 8.0, 1),
    ('1 ms, monitoring every step', 0.001, 4.0, 1),
    ('1 ms, monitoring every 10th step', 0.001, 4.0, 10),
)


def main() -> None:
    """Run the cases and print the table."""
    out = results_dir('loop_rate')
    rows = []
    for i, (label, period, duration, decimation) in enumerate(CASES):
        overrides = SHORT + [f'pybullet_sim.control_period={period}',
                             f'vdc_controller.control_rate={1.0 / period}',
                             f'vdc_controller.monitor_decimation={decimation}',
                             f'trajectory_node.duration={duration}',
                             f'trajectory_node.sample_period={max(period, 0.005)}']
        m = run(out, f'case{i}', overrides, extra=['--settle', '0.5'])
        rows.append((label, m))
    print('| case | control steps | steps/s | real-time factor | EE RMS [mm] |')
    print('|---|---|---|---|---|')
    for label, m in rows:
        print(f'| {label} | {m["control_steps"]} | {m["control_steps_per_second"]:.0f} | '
              f'{m["real_time_factor"]:.2f} | {m["ee_rms_error_m"] * 1e3:.2f} |')
    print(f'\nrun folders: {out}')


if __name__ == '__main__':
    main()
