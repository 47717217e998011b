"""
Sweep throughput: runs per minute, and per worker, for 1 and 2 workers, local and on Dask.

The same sweep (``--runs`` runs of a short piece of the seed's path, ``model_error_scale`` 0.3
with one ``model_error_seed`` per run) goes through ``vdc_sweep``'s run loop four times: on a
local process pool of 1 and of 2 workers, and on a local Dask cluster (loopback, one thread per
worker process) of 1 and of 2 workers. The wall time is the sweep's, from the first submission to
the last row written (the local pool's process start included; the Dask cluster is started
before). The engine is ``--engine`` (default ``batch``; ``dds``: the main job over DDS, 3 processes
per run).

Run: ``.venv/bin/python benchmarks/bench_sweep.py [--runs 4] [--engine dds]``.
"""

import argparse
import os
import statistics
import sys
import time

from scenario_runs import machine, REPO, results_dir

sys.path.insert(0, REPO)

#: the first 7.5 % of the seed's path at the seed's speed (3 s; 2 s settle)
SHORT = ['trajectory_node.duration=3.0',
         'trajectory_node.waypoints=[0.14, -0.02, 0.4214, 0.7145, -0.0395, 0.4255]']


def sweep_once(runs, out, engine, workers, scheduler):
    """Run the sweep; return (wall [s], rows)."""
    from vdc_mm_control.tools.sweep import run_sweep
    t0 = time.monotonic()
    result = run_sweep(runs, out, engine, {'bag': False, 'timeout_s': 600}, workers=workers,
                       scheduler=scheduler, progress=False)
    return time.monotonic() - t0, result.rows


def main() -> None:
    """Measure and print the table."""
    from vdc_mm_control.tools import engines
    from vdc_mm_control.tools.sweep import Run, typed_value
    from vdc_mm_control.tools.stack_description import parse_overrides
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--runs', type=int, default=4)
    parser.add_argument('--engine', default=engines.DEFAULT_ENGINE)
    args = parser.parse_args()
    base = {f'{n}.{p}': typed_value(f'{n}.{p}', v)
            for n, ps in parse_overrides(SHORT).items() for p, v in ps.items()}
    runs = [Run({**base, 'vdc_controller.model_error_scale': 0.3,
                 'vdc_controller.model_error_seed': i + 1}, i) for i in range(args.runs)]
    plant = engines.plant_description(args.engine, runs[0].strings())
    out = results_dir('sweep')
    start = machine()
    table = []
    from distributed import LocalCluster
    for kind in ('local', 'dask'):
        for workers in (1, 2):
            label = f'{kind}_{workers}'
            if kind == 'dask':
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       host='127.0.0.1', dashboard_address=None)
                try:
                    wall, rows = sweep_once(runs, os.path.join(out, label), args.engine,
                                            workers, cluster.scheduler_address)
                finally:
                    cluster.close()
            else:
                wall, rows = sweep_once(runs, os.path.join(out, label), args.engine, workers,
                                        None)
            ok = sum(1 for r in rows if r['status'] == 'ok')
            run_wall = statistics.mean(float(r['wall_time_s']) for r in rows)
            run_cpu = statistics.mean(float(r['cpu_time_s']) for r in rows)
            table.append((kind, workers, len(rows), ok, wall, 60.0 * len(rows) / wall,
                          60.0 * len(rows) / wall / workers, run_wall, run_cpu,
                          os.getloadavg()[0]))
            print(f'{label}: {wall:.1f} s', flush=True)
    print(f'\nSweep throughput, engine {args.engine}, {args.runs} runs per case; plant: {plant}; '
          f'base: {" ".join(SHORT)}, model_error_scale 0.3; {start} at the start; folders '
          f'under {out}\n')
    print('| executor | workers | runs | ok | sweep wall [s] | runs/min | runs/min per worker '
          '| mean run wall [s] | mean run CPU [s] | load average after |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for kind, w, n, ok, wall, rate, per, rw, rc, la in table:
        print(f'| {kind} | {w} | {n} | {ok} | {wall:.1f} | {rate:.2f} | {per:.2f} | {rw:.1f} '
              f'| {rc:.1f} | {la:.2f} |')


if __name__ == '__main__':
    main()
