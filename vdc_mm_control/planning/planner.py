"""Waypoints + measured state -> joint trajectory: the whole planning pipeline, ROS-free."""

from dataclasses import dataclass
import time
from typing import Optional, Sequence

import numpy as np

from vdc_mm_control.planning.errors import PlanningError
from vdc_mm_control.planning.joint_trajectory import from_ik_solution, JointTrajectory
from vdc_mm_control.planning.kinematics import MobileManipulatorKinematics
from vdc_mm_control.planning.mobile_ik import IkSettings, IkSolution, MobileIk, RobotState
from vdc_mm_control.planning.paths import WorkspaceTrajectory


@dataclass
class PlanResult:
    """A planned trajectory with what it was planned from."""

    trajectory: JointTrajectory
    workspace: WorkspaceTrajectory
    ik: IkSolution
    start: RobotState          # q_d(0)
    measured: RobotState       # the state it was planned from
    planning_time: float       # s (wall clock)


class TrajectoryPlanner:
    """Plan joint trajectories for one robot (kinematics + IK settings)."""

    def __init__(self, kin: MobileManipulatorKinematics,
                 settings: Optional[IkSettings] = None) -> None:
        """Bind the kinematics and the IK settings."""
        self.kin = kin
        self.ik = MobileIk(kin, settings)

    def plan(self, waypoints: Sequence, duration: float, measured: RobotState,
             sample_period: float) -> PlanResult:
        """
        Plan from the measured state through the waypoints (world frame, m) in ``duration`` s.

        Raises InvalidWaypointsError, UnreachableWaypointError or JointLimitError (all
        PlanningError) instead of returning a wrong trajectory.
        """
        t0 = time.perf_counter()
        if not (np.isfinite(sample_period) and sample_period > 0.0):
            raise PlanningError(f'sample_period must be > 0, got {sample_period}')
        pose = np.asarray(measured.pose, dtype=float).reshape(3)
        joints = np.asarray(measured.joints, dtype=float).reshape(self.kin.n)
        if not (np.isfinite(pose).all() and np.isfinite(joints).all()):
            raise PlanningError('measured state has NaN/inf values')
        measured = RobotState(pose, joints)
        workspace = WorkspaceTrajectory.from_waypoints(waypoints, duration)
        start = self.ik.solve_start(measured, workspace.path.waypoints[0])
        self.ik.check_reachable(workspace, start)
        solution = self.ik.solve(workspace, start, sample_period)
        traj = from_ik_solution(solution, self.kin.joint_names)
        return PlanResult(traj, workspace, solution, start, measured,
                          time.perf_counter() - t0)


def replay_end_effector(kin: MobileManipulatorKinematics, traj: JointTrajectory,
                        start_pose: Sequence[float]) -> np.ndarray:
    """Tool points (N, 3) of the knots, the platform re-integrated from the wheel angles."""
    pose = np.asarray(start_pose, dtype=float)
    out = np.empty((len(traj), 3))
    nw = kin.n_wheels
    for k in range(len(traj)):
        if k > 0 and kin.base is not None:
            pose = kin.base.integrate(pose, traj.positions[k, :nw] - traj.positions[k - 1, :nw])
        out[k] = kin.ee_position(pose, traj.positions[k, nw:])
    return out
