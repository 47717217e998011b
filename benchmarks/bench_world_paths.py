"""
End-effector accuracy in the world on paths that turn, with and without the world pose source.

Paths (start: the seed's start pose, the robot at the origin facing +x): the seed's straight
path; an L (2 m ahead, then 1.5 m to the left); a 1 m sideways move; a 2 m square back to the
start; a path whose first waypoint is behind the platform (the approach turns it in place); and
the square and the seed path on a slippery floor (wheel-ground friction 0.15: the wheels slip
and the odometry drifts). Each runs on the faithful
plant (actuator models, this robot's loop timing, quantised sensors, wheel slip as pybullet's
contacts give it) in the in-process batch runner (lockstep, 15 ms; the same run as the DDS
stack), once with the default world pose source (``/localization/odom``: ground truth at 30 Hz,
1 mm / 1 mrad noise, 30 ms latency) and once odometry only (``world_correction: false``). The EE
error is against the simulator's ground truth, after the first 5 s.
Run: ``.venv/bin/python benchmarks/bench_world_paths.py [--workers 2]``.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import os

from scenario_runs import machine, results_dir

from vdc_mm_control.tools.batch import run_batch

Z = 0.42
PATHS = {
    'seed (7.7 m straight)': ([0.14, -0.02, 0.4214, 7.8, -0.28, 0.4759], 40.0, 'spline'),
    'L (2 m, then 1.5 m left)': ([0.14, -0.02, Z, 2.0, -0.02, Z, 2.0, 1.5, Z], 30.0, 'lines'),
    'sideways 1 m': ([0.14, -0.02, Z, 0.14, 0.98, Z], 20.0, 'lines'),
    'square 2 m, back to start': ([0.14, -0.02, Z, 2.14, -0.02, Z, 2.14, 1.98, Z, 0.14, 1.98, Z,
                                   0.14, -0.02, Z], 60.0, 'lines'),
    'first waypoint behind the platform': ([-0.25, -0.02, Z, -2.0, 0.3, Z], 30.0, 'spline'),
}
#: Extra plant variants of a path (label, path, simulator overrides).
VARIANTS = {
    'square 2 m, slippery floor (wheel friction 0.15)': (
        'square 2 m, back to start', ['pybullet_sim.wheel_friction=0.15']),
    'seed, slippery floor (wheel friction 0.15)': (
        'seed (7.7 m straight)', ['pybullet_sim.wheel_friction=0.15']),
}
SOURCES = {'world pose (default)': [], 'odometry only': ['vdc_controller.world_correction=false']}


def _one(job):
    out, name, overrides = job
    try:
        m = run_batch(os.path.join(out, name), overrides, figures=False, keep_bag=False)
        return name, m, None
    except Exception as exc:  # noqa: B902 - report the reason in the table
        return name, None, f'{type(exc).__name__}: {exc}'


def main() -> None:
    """Run every path with both pose sources and print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args()
    out = results_dir('world_paths')
    jobs = []
    rows = {label: (label, []) for label in PATHS}
    rows.update(VARIANTS)
    for i, (label, (path, plant)) in enumerate(rows.items()):
        wps, duration, shape = PATHS[path]
        base = [f'trajectory_node.waypoints={wps}', f'trajectory_node.duration={duration}',
                f'trajectory_node.path_shape={shape}'] + plant
        for j, extra in enumerate(SOURCES.values()):
            jobs.append((out, f'path{i}_source{j}', base + extra))
    with ProcessPoolExecutor(args.workers) as pool:
        results = {name: (m, err) for name, m, err in pool.map(_one, jobs)}
    print('\nFaithful plant, lockstep 15 ms, batch runner; EE error against ground truth after '
          '5 s [mm] (RMS / max); platform drift = final odometry error against ground truth')
    print('| path | ' + ' | '.join(SOURCES) + ' | platform drift, odometry only [mm] |')
    print('|---|' + '---|' * (len(SOURCES) + 1))
    for i, label in enumerate(rows):
        cells = []
        for j in range(len(SOURCES)):
            m, err = results[f'path{i}_source{j}']
            cells.append(f'{m["ee_rms_error_m"] * 1e3:.2f} / {m["ee_max_error_m"] * 1e3:.2f}'
                         if m else f'failed: {err}')
        m, _ = results[f'path{i}_source{len(SOURCES) - 1}']
        drift = m.get('odom_final_drift_m') if m else None
        cells.append(f'{drift * 1e3:.1f}' if drift is not None else '-')
        print(f'| {label} | ' + ' | '.join(cells) + ' |')
    print(f'\nrun folders: {out}; {machine()} at the end'
          ' (the lockstep figures do not depend on it; the rates do)')


if __name__ == '__main__':
    main()
