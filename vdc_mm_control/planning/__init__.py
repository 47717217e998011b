"""
Trajectory planning for the mobile manipulator (ROS-free).

Workspace path through waypoints (paths), inverse kinematics of the nonholonomic mobile
manipulator (kinematics, mobile_ik), joint trajectories and their interpolation
(joint_trajectory), the pipeline (planner). See docs/trajectory_and_ik.md.
"""

from vdc_mm_control.planning.errors import (  # noqa: F401
    InvalidWaypointsError, JointLimitError, PlanningError, UnreachableWaypointError)
from vdc_mm_control.planning.joint_trajectory import (  # noqa: F401
    JointTrajectory, JointTrajectorySampler)
from vdc_mm_control.planning.kinematics import (  # noqa: F401
    KinematicsError, MobileManipulatorKinematics)
from vdc_mm_control.planning.mobile_ik import IkSettings, MobileIk, RobotState  # noqa: F401
from vdc_mm_control.planning.paths import WaypointPath, WorkspaceTrajectory  # noqa: F401
from vdc_mm_control.planning.planner import PlanResult, TrajectoryPlanner  # noqa: F401
