"""
Planning time and accuracy of the trajectory planner (vdc_mm_control.planning).

For each path and sample period, from the seed's measured start state (platform at the origin,
arm at (-0.2450, 0.4074, 1.7356), its tool 80 mm from P_ei): wall time of
``TrajectoryPlanner.plan`` (median of ``--repeat`` runs, approach + IK + refinement + check),
the approach's duration, and the largest tool-point error of the trajectory as the controller
follows it, at the knots and everywhere: JointTrajectorySampler at 10 sub-steps per knot
interval and at most 5 ms apart, the platform integrated here from the measured pose along the
interpolated wheel angles (one exact arc per sub-step, DiffDriveGeometry.integrate), Pinocchio
FK of the arm,
against the desired tool point (the approach's planned motion, then the path). A refusal prints
its reason.

Run: ``.venv/bin/python benchmarks/bench_planning.py [--repeat 3] [--periods 0.02 0.2 0.5 1.0]``.
"""

import argparse
import statistics
import time

import numpy as np
from scenario_runs import machine

from vdc_mm_control.errors import PlanningError
from vdc_mm_control.planning import (JointTrajectorySampler, MobileManipulatorKinematics,
                                     RobotState, TrajectoryPlanner)
from vdc_mm_control.resources import default_urdf

P_EI, P_EF = (0.14, -0.02, 0.4214), (7.8, -0.28, 0.4759)
Z = 0.42
L_LEGS = [P_EI, (2.14, -0.02, Z), (2.14, 1.98, Z)]
SQUARE = [P_EI, (2.14, -0.02, Z), (2.14, 1.98, Z), (0.14, 1.98, Z), P_EI]
PATHS = {   # name: (waypoints, duration [s], plan keyword arguments)
    'seed P_ei->P_ef (7.66 m)': ([P_EI, P_EF], 40.0, {}),
    'L 2 m + 2 m, spline': (L_LEGS, 30.0, {}),
    'L 2 m + 2 m, lines r=0.2 m': (L_LEGS, 30.0, {'path_shape': 'lines', 'blend_radius': 0.2}),
    '1 m sideways': ([P_EI, (0.14, 0.98, Z)], 20.0, {}),
    '2 m square, spline': (SQUARE, 60.0, {}),
    '2 m square, lines r=0.2 m': (SQUARE, 60.0, {'path_shape': 'lines', 'blend_radius': 0.2}),
    'first waypoint behind': ([(-0.2, 0.0, 0.40), (-2.2, 0.0, Z)], 20.0, {}),
    'first waypoint beside': ([(0.0, 0.25, 0.40), (0.0, 2.25, Z)], 20.0, {}),
}


def replay_errors(kin, planner, result, step=0.005):
    """Return the max tool-point errors (m) at the knots and along the interpolation."""
    traj = result.trajectory
    sub = max(10, int(np.ceil((traj.times[1] - traj.times[0]) / step - 1e-9)))
    sampler = JointTrajectorySampler(traj.times, traj.positions, traj.velocities,
                                     traj.accelerations)
    times = np.linspace(0.0, traj.duration, (len(traj) - 1) * sub + 1)
    desired = planner.desired(result)(times)
    pose = result.measured.pose.copy()
    prev = sampler.sample(0.0)[0]
    err = np.empty(times.size)
    for i, t in enumerate(times):
        q = sampler.sample(float(t))[0]
        if i:
            pose = kin.base.integrate(pose, q[:2] - prev[:2])
        prev = q
        err[i] = np.linalg.norm(kin.ee_position(pose, q[2:]) - desired[i])
    return float(err[::sub].max()), float(err.max())


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--periods', type=float, nargs='+', default=[0.02, 0.2, 0.5, 1.0])
    args = parser.parse_args()
    kin = MobileManipulatorKinematics(default_urdf(), ['wheel_right_joint', 'wheel_left_joint'],
                                      ['arm_joint_1', 'arm_joint_2', 'arm_joint_3'], 'ee_link')
    measured = RobotState(np.zeros(3), np.array([0.0, 0.0, -0.2450, 0.4074, 1.7356]))
    print(f'this machine: {machine()}')
    print(f'| path | duration [s] | sample period [s] | points | approach [s] | planning time '
          f'[s] (median of {args.repeat}) | max error at knots [m] | max error interpolated '
          f'[m] |')
    print('|---|---|---|---|---|---|---|---|')
    for name, (waypoints, duration, kwargs) in PATHS.items():
        for dt in args.periods:
            times = []
            try:
                for _ in range(args.repeat):
                    planner = TrajectoryPlanner(kin)
                    t0 = time.perf_counter()
                    result = planner.plan(waypoints, duration, measured, dt, **kwargs)
                    times.append(time.perf_counter() - t0)
            except PlanningError as exc:
                print(f'| {name} | {duration:.0f} | {dt} | refused: {exc} ||||')
                continue
            knot_err, cont_err = replay_errors(kin, planner, result)
            print(f'| {name} | {duration:.0f} | {dt} | {len(result.trajectory)} | '
                  f'{result.path_start:.2f} | {statistics.median(times):.3f} | {knot_err:.1e} | '
                  f'{cont_err:.1e} |')


if __name__ == '__main__':
    main()
