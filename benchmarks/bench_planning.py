"""
Planning time and accuracy of the trajectory planner (vdc_mm_control.planning).

For each path (the seed's P_ei -> P_ef and paths with turns) and sample period: wall time of
``TrajectoryPlanner.plan`` (median of ``--repeat`` runs, from the seed's measured start state),
the largest tool-point error at the knots (platform re-integrated from the wheel angles by exact
arcs, arm by Pinocchio FK) and along the interpolated trajectory (JointTrajectorySampler at 10
sub-steps per knot, the platform integrated along the interpolated wheel angles).

Run: ``.venv/bin/python benchmarks/bench_planning.py [--repeat 3]``.
"""

import argparse
import statistics
import time

import numpy as np

from vdc_mm_control.planning import (JointTrajectorySampler, MobileManipulatorKinematics,
                                     RobotState, TrajectoryPlanner)
from vdc_mm_control.planning.planner import replay_end_effector
from vdc_mm_control.resources import default_urdf

P_EI, P_EF = (0.14, -0.02, 0.4214), (7.8, -0.28, 0.4759)
PATHS = {
    'seed P_ei->P_ef (7.66 m)': ([P_EI, P_EF], 40.0),
    'L (turn 90 deg)': ([P_EI, (1.5, -0.02, 0.42), (1.5, 1.2, 0.45)], 30.0),
    'S (3 turns)': ([P_EI, (1.0, 0.5, 0.40), (2.0, -0.5, 0.45), (3.0, 0.0, 0.42)], 30.0),
}


def continuous_error(kin, result, sub=10):
    """Return the max tool-point error (m) along the interpolated joint trajectory."""
    traj = result.trajectory
    sampler = JointTrajectorySampler(traj.times, traj.positions, traj.velocities,
                                     traj.accelerations)
    times = np.linspace(0.0, traj.duration, (len(traj) - 1) * sub + 1)
    pose = result.measured.pose.copy()
    prev = sampler.sample(0.0)[0]
    worst = 0.0
    desired = result.workspace.sample(times)[0]
    for i, t in enumerate(times):
        q = sampler.sample(float(t))[0]
        if i:
            pose = kin.base.integrate(pose, q[:2] - prev[:2])
        prev = q
        worst = max(worst, float(np.linalg.norm(kin.ee_position(pose, q[2:]) - desired[i])))
    return worst


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args()
    kin = MobileManipulatorKinematics(default_urdf(), ['wheel_right_joint', 'wheel_left_joint'],
                                      ['arm_joint_1', 'arm_joint_2', 'arm_joint_3'], 'ee_link')
    measured = RobotState(np.zeros(3), np.array([0.0, 0.0, -0.2450, 0.4074, 1.7356]))
    print(f'| path | duration [s] | sample period [s] | points | planning time [s] '
          f'(median of {args.repeat}) | max error at knots [m] | max error interpolated [m] |')
    print('|---|---|---|---|---|---|---|')
    for name, (waypoints, duration) in PATHS.items():
        for dt in (0.015, 0.02, 0.05):
            times = []
            for _ in range(args.repeat):
                planner = TrajectoryPlanner(kin)
                t0 = time.perf_counter()
                result = planner.plan(waypoints, duration, measured, dt)
                times.append(time.perf_counter() - t0)
            knots = replay_end_effector(kin, result.trajectory, measured.pose)
            knot_err = float(np.max(np.linalg.norm(knots - result.ik.ee_desired, axis=1)))
            print(f'| {name} | {duration:.0f} | {dt} | {len(result.trajectory)} | '
                  f'{statistics.median(times):.3f} | {knot_err:.1e} | '
                  f'{continuous_error(kin, result):.1e} |')


if __name__ == '__main__':
    main()
