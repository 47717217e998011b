"""
The seed scenario three ways: a process per node, one process over DDS, in process without DDS.

The DDS stack (a process per node), the DDS stack in one process (the nodes on one executor)
and the in-process batch runner (no DDS) run the same code on the same faithful plant
(actuator models at 1 kHz physics, this robot's loop timing, quantised sensors, the degraded
localization), lockstep at 15 ms, 42 s of simulated time, and write the same run folder; their
joint states and commands are the same (test/test_batch.py). Prints wall time, control steps
per wall second and the real-time factor, plus where the batch runner's time goes (cProfile
of one more batch run).
Run: ``.venv/bin/python benchmarks/bench_batch.py [--repeat N]``.
"""

import argparse
import cProfile
import os
import pstats
import time

from scenario_runs import machine, results_dir, run

from vdc_mm_control.tools.batch import run_batch


def main() -> None:
    """Run the three ways and print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--repeat', type=int, default=1)
    args = parser.parse_args()
    out = results_dir('batch')
    rows = []
    for k in range(args.repeat):
        for label, fn in (
                ('DDS, a process per node (vdc_run_scenario)',
                 lambda n: run(out, n)),
                ('DDS, one process, one executor (--single-process)',
                 lambda n: run(out, n, extra=['--single-process'])),
                ('in process, no DDS (vdc_batch)',
                 lambda n: run_batch(os.path.join(out, n), figures=True))):
            t0 = time.monotonic()
            m = fn(f'{label.split(",")[0].split()[0].lower()}_{len(rows)}')
            wall = time.monotonic() - t0
            t = m['timing']
            rows.append((label, wall, t['wall_time_s'], t['control_steps_per_second'],
                         t['real_time_factor'], m['ee_rms_error_m']))
            print(f'.. {label}: {wall:.1f} s', flush=True)
    prof = cProfile.Profile()
    prof.enable()
    run_batch(os.path.join(out, 'profiled'), figures=False)
    prof.disable()
    print(f'\nSeed scenario (42 s simulated, 15 ms lockstep), faithful plant; this machine: '
          f'{machine()} at the end')
    print('| how | whole job [s] | run [s] | control steps / s | real-time factor | EE RMS [mm] |')
    print('|---|---|---|---|---|---|')
    for label, wall, run_wall, sps, rtf, rms in rows:
        print(f'| {label} | {wall:.1f} | {run_wall:.1f} | {sps:.0f} | {rtf:.1f} | '
              f'{rms * 1e3:.2f} |')
    stats = pstats.Stats(prof)
    total = stats.total_tt
    print(f'\nWhere the batch runner spends its time (cProfile, {total:.1f} s with profiling):')
    print('| function | own time [s] | share |')
    print('|---|---|---|')
    entries = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:8]
    for (path, line, name), (_, _, tt, _, _) in entries:
        print(f'| {os.path.basename(path)}:{name} | {tt:.2f} | {tt / total:.0%} |')


if __name__ == '__main__':
    main()
