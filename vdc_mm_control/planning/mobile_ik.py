"""
Closed-loop inverse kinematics (CLIK) of a nonholonomic mobile manipulator.

Controls u = joint rates (wheels right/left, then arm) in rad/s. The world end-effector velocity is
p_dot = J(x) u with J = [R J_base B, R J_arm] (see kinematics.py): the platform can only roll and
turn. Rate law (instantaneous), with W = diag(weights):

    u = J#_W (p_dot_d + K e) + sigma(t) (I - J#_W J) z,   J#_W = W^-1 J^T (J W^-1 J^T + lam^2 I)^-1

* weighting W: a wheel costs ``base_weight * r^2`` per (rad/s)^2, an arm joint ``arm_weight * l^2``
  (r wheel radius, l the arm's reach), i.e. both in (m/s)^2 of tool-point motion, then divided
  by arm_weight * l^2 so that the arm columns of J W^-1/2 are J_arm / l (dimensionless); with
  arm_weight >> base_weight the platform does the travelling and the arm the fine/lateral motion.
* damping lam: 0 while the smallest singular value s_min of J W^-1/2 exceeds
  ``singular_threshold``, then lam^2 = damping^2 (1 - (s_min / threshold)^2)^2 (smooth, C1).
  Both are dimensionless (relative to the arm's reach l).
* redundancy criterion: the null-space motion z pulls the arm towards ``comfortable_posture``
  (default: the start posture q_d(0)) and away from its joint limits,
  z_arm = -posture_gain (q - q_c) + limit repulsion, z_wheels = 0; projected on the null space of J
  it moves the wheels to compensate, so the arm stays comfortable while the base carries it.
  sigma(t) is the normalised path speed (0 with zero slope at both ends), so the joint trajectory
  starts and ends at rest.

Discretisation (per knot, step dt): the platform pose is integrated from the wheel increments by
the exact unicycle arc (as the robot's odometry does); a trapezoidal predictor of the increment is
corrected by Newton iterations until the forward kinematics at the next knot hits p_d(t_k+1) to
``tolerance`` (so the solution does not drift). Failure to converge, joint-limit or velocity-limit
violations raise errors that name the waypoint (never a silent wrong trajectory).
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from vdc_mm_control.planning.errors import JointLimitError, UnreachableWaypointError
from vdc_mm_control.planning.kinematics import MobileManipulatorKinematics
from vdc_mm_control.planning.paths import WorkspaceTrajectory

START_MODES = ('auto', 'arm', 'arm_yaw')


@dataclass
class IkSettings:
    """Gains and tolerances of the IK (units in brackets)."""

    position_gain: float = 10.0        # [1/s] CLIK feedback on the tool-point error
    posture_gain: float = 0.5          # [1/s] null-space pull towards the comfortable posture
    limit_margin: float = 0.15         # [rad] joint-limit repulsion starts this far from a limit
    limit_gain: float = 5.0            # [1/s] joint-limit repulsion gain
    base_weight: float = 1.0           # [-] cost of platform motion
    arm_weight: float = 30.0           # [-] cost of arm motion
    damping: float = 0.05              # [-] maximal DLS damping (of J W^-1/2)
    singular_threshold: float = 0.05   # [-] damping starts below this singular value
    comfortable_posture: Optional[Sequence[float]] = None  # [rad] arm; None: start posture
    tolerance: float = 1e-9            # [m] Newton tolerance per knot
    fail_tolerance: float = 1e-6       # [m] residual beyond which a knot is a failure
    max_iterations: int = 25           # Newton iterations per knot
    start_mode: str = 'auto'           # 'arm' | 'arm_yaw' | 'auto' (arm, then arm + base yaw)


@dataclass
class RobotState:
    """Measured (or desired) state: base pose (x, y, yaw) and joint angles (wheels, arm)."""

    pose: np.ndarray
    joints: np.ndarray

    def copy(self) -> 'RobotState':
        """Return a deep copy."""
        return RobotState(self.pose.copy(), self.joints.copy())


@dataclass
class IkSolution:
    """The IK at every knot: times (s), poses (N, 3), joint positions and rates (N, n)."""

    times: np.ndarray
    poses: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    ee_desired: np.ndarray
    ee_reached: np.ndarray
    comfortable_posture: np.ndarray
    newton_iterations: int = 0
    info: dict = field(default_factory=dict)

    @property
    def max_knot_error(self) -> float:
        """Largest tool-point error at the knots (m)."""
        return float(np.max(np.linalg.norm(self.ee_reached - self.ee_desired, axis=1)))


class MobileIk:
    """CLIK solver for a MobileManipulatorKinematics; see the module docstring."""

    def __init__(self, kin: MobileManipulatorKinematics,
                 settings: Optional[IkSettings] = None) -> None:
        """Bind the kinematics and the settings."""
        self.kin = kin
        self.settings = settings or IkSettings()
        if self.settings.start_mode not in START_MODES:
            raise ValueError(f'start_mode must be one of {START_MODES}')
        reach = self._reach()
        # normalised so that the arm columns of J W^-1/2 are J_arm / reach (dimensionless)
        w = np.empty(kin.n)
        if kin.base is not None:
            w[:kin.n_wheels] = (self.settings.base_weight / self.settings.arm_weight
                                * kin.base.wheel_radius ** 2)
        w[kin.n_wheels:] = reach ** 2
        self.weights = w
        self._winv = 1.0 / w
        self._z_range: Optional[Tuple[float, float]] = None

    def _reach(self) -> float:
        m = self.kin.model
        joints = [m.getJointId(n) for n in self.kin.arm_joints]
        total = sum(np.linalg.norm(m.jointPlacements[j].translation) for j in joints[1:])
        total += np.linalg.norm(m.frames[self.kin._fid].placement.translation)
        return float(max(total, 1e-3))

    # -- state helpers ----------------------------------------------------------------------
    def _split(self, joints: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        nw = self.kin.n_wheels
        return joints[:nw], joints[nw:]

    def advance(self, state: RobotState, delta: np.ndarray) -> RobotState:
        """State after joint increments delta (rad): exact arc for the platform."""
        pose = state.pose
        if self.kin.base is not None:
            pose = self.kin.base.integrate(state.pose, delta[:2])
        return RobotState(pose, state.joints + delta)

    def ee(self, state: RobotState) -> np.ndarray:
        """World tool point (m) of a state."""
        return self.kin.ee_position(state.pose, self._split(state.joints)[1])

    # -- pseudo-inverse ---------------------------------------------------------------------
    def weighted_pinv(self, jac: np.ndarray) -> Tuple[np.ndarray, float]:
        """Damped weighted pseudo-inverse J#_W and the smallest singular value of J W^-1/2."""
        st = self.settings
        wjt = self._winv[:, None] * jac.T
        a = jac @ wjt  # = (J W^-1/2)(J W^-1/2)^T, its eigenvalues are the squared singular values
        smin = math.sqrt(max(float(np.linalg.eigvalsh(a)[0]), 0.0))
        if smin < st.singular_threshold:
            lam2 = st.damping ** 2 * (1.0 - (smin / st.singular_threshold) ** 2) ** 2
            a = a + lam2 * np.eye(a.shape[0])
        return np.linalg.solve(a, wjt.T).T, smin

    def _posture_motion(self, q_arm: np.ndarray, q_c: np.ndarray) -> np.ndarray:
        st = self.settings
        z = np.zeros(self.kin.n)
        lo = self.kin.arm_lower + st.limit_margin
        hi = self.kin.arm_upper - st.limit_margin
        rep = (np.where(q_arm < lo, (lo - q_arm) ** 2, 0.0)
               - np.where(q_arm > hi, (q_arm - hi) ** 2, 0.0)) / st.limit_margin
        z[self.kin.n_wheels:] = -st.posture_gain * (q_arm - q_c) + st.limit_gain * rep
        return z

    def rates(self, state: RobotState, p_d: np.ndarray, v_d: np.ndarray, null_scale: float,
              q_c: np.ndarray) -> Tuple[np.ndarray, float, np.ndarray]:
        """Evaluate the rate law: joint velocities (rad/s), smallest singular value, J#_W."""
        q_arm = self._split(state.joints)[1]
        p, jac = self.kin.ee_jacobian(state.pose, q_arm)
        jp, smin = self.weighted_pinv(jac)
        u = jp @ (v_d + self.settings.position_gain * (p_d - p))
        if null_scale > 0.0:
            z = self._posture_motion(q_arm, q_c)
            u += null_scale * (z - jp @ (jac @ z))
        return u, smin, jp

    # -- static solve of the start point ----------------------------------------------------
    def solve_start(self, measured: RobotState, target: np.ndarray) -> RobotState:
        """
        q_d(0): reach ``target`` from the measured state moving the arm (and maybe the yaw).

        Modes: 'arm' (platform fixed), 'arm_yaw' (arm plus a turn in place of the platform),
        'auto' (arm, then arm_yaw). Raises UnreachableWaypointError(0, ...).
        """
        modes = {'auto': ('arm', 'arm_yaw')}.get(self.settings.start_mode,
                                                 (self.settings.start_mode,))
        if self.kin.base is None:
            modes = ('arm',)
        last = ''
        for mode in modes:
            state, residual = self._static_solve(measured, target, mode == 'arm_yaw')
            if residual <= self.settings.fail_tolerance:
                return state
            last = (f'{mode}: closest {residual * 1000:.1f} mm away (out of reach of the arm '
                    f'from the measured platform pose)')
        raise UnreachableWaypointError(0, f'start point not reachable ({last})', target)

    def _static_solve(self, measured: RobotState, target: np.ndarray,
                      use_yaw: bool) -> Tuple[RobotState, float]:
        kin = self.kin
        nw = kin.n_wheels
        state = measured.copy()
        q_arm = state.joints[nw:].copy()
        dyaw = 0.0
        best = np.inf
        for _ in range(200):
            pose = measured.pose.copy()
            if use_yaw:
                pose = kin.base.integrate(measured.pose, kin.base.wheel_increments_for_turn(dyaw))
            p, jac = kin.ee_jacobian(pose, q_arm)
            r = target - p
            best = float(np.linalg.norm(r))
            if best < self.settings.tolerance:
                break
            ja = jac[:, nw:]
            if use_yaw:
                a = kin.base.axle
                c, s = np.cos(pose[2]), np.sin(pose[2])
                ax = pose[0] + c * a[0] - s * a[1]
                ay = pose[1] + s * a[0] + c * a[1]
                ja = np.column_stack([[-(p[1] - ay), p[0] - ax, 0.0], ja])
            lam2 = 1e-6 + 1e-2 * min(best, 0.1) ** 2
            step = ja.T @ np.linalg.solve(ja @ ja.T + lam2 * np.eye(3), r)
            step *= min(1.0, 0.3 / max(np.abs(step).max(), 1e-12))
            if use_yaw:
                dyaw += step[0]
                step = step[1:]
            q_arm = np.clip(q_arm + step, kin.arm_lower, kin.arm_upper)
        joints = measured.joints.copy()
        joints[nw:] = q_arm
        pose = measured.pose.copy()
        if use_yaw:
            inc = kin.base.wheel_increments_for_turn(dyaw)
            joints[:nw] += inc
            pose = kin.base.integrate(measured.pose, inc)
        return RobotState(pose, joints), best

    # -- reachability -----------------------------------------------------------------------
    def height_range(self) -> Tuple[float, float]:
        """World z range (m) the tool point can reach on a mobile base (arm within limits)."""
        if self._z_range is None:
            kin = self.kin
            rng = np.random.default_rng(0)
            lo = np.where(np.isfinite(kin.arm_lower), kin.arm_lower, -np.pi)
            hi = np.where(np.isfinite(kin.arm_upper), kin.arm_upper, np.pi)
            samples = lo + (hi - lo) * rng.random((400, kin.n_arm))
            zs = np.array([kin.arm_fk(q)[2] for q in samples])
            ext = []
            for sign in (1.0, -1.0):
                best = -np.inf
                for q in samples[np.argsort(-sign * zs)[:5]]:
                    step = 0.2
                    for _ in range(200):
                        f, ja = kin.arm_fk_jacobian(q)
                        g = sign * ja[2]
                        qn = np.clip(q + step * g / max(np.linalg.norm(g), 1e-12), lo, hi)
                        if sign * kin.arm_fk(qn)[2] > sign * f[2]:
                            q = qn
                        else:
                            step *= 0.5
                            if step < 1e-7:
                                break
                    best = max(best, sign * kin.arm_fk(q)[2])
                ext.append(sign * best)
            self._z_range = (kin.base_height + ext[1], kin.base_height + ext[0])
        return self._z_range

    def check_reachable(self, traj: WorkspaceTrajectory, start: RobotState) -> None:
        """Raise UnreachableWaypointError for waypoints (or path parts) out of reach."""
        pts = traj.path.waypoints
        if self.kin.base is not None:
            zmin, zmax = self.height_range()
            margin = 1e-3
            for i, p in enumerate(pts):
                if p[2] > zmax - margin:
                    raise UnreachableWaypointError(
                        i, f"above the arm's maximum height {zmax:.4f} m", p)
                if p[2] < zmin + margin:
                    raise UnreachableWaypointError(
                        i, f"below the arm's minimum height {zmin:.4f} m", p)
            s = np.linspace(0.0, traj.path.length, 50 * len(pts))
            dense = traj.path.evaluate(s)[0]
            bad = np.flatnonzero((dense[:, 2] > zmax - margin) | (dense[:, 2] < zmin + margin))
            if bad.size:
                i = traj.path.heading_to(float(s[bad[0]]))
                raise UnreachableWaypointError(
                    i, f'the smoothed path towards it leaves the reachable height band '
                    f'[{zmin:.4f}, {zmax:.4f}] m', dense[bad[0]])
            return
        state = start
        for i, p in enumerate(pts):
            state, residual = self._static_solve(state, p, False)
            if residual > self.settings.fail_tolerance:
                raise UnreachableWaypointError(
                    i, f"out of the fixed arm's reach (closest {residual * 1000:.1f} mm away)",
                    p)

    # -- the trajectory ---------------------------------------------------------------------
    def solve(self, traj: WorkspaceTrajectory, start: RobotState, dt: float) -> IkSolution:
        """Run the CLIK from the start state q_d(0) over ``traj`` with knots every dt (s)."""
        st = self.settings
        kin = self.kin
        nsteps = max(1, int(np.ceil(traj.duration / dt - 1e-9)))
        times = np.linspace(0.0, traj.duration, nsteps + 1)  # uniform, spacing <= dt
        p_all, v_all, _ = traj.sample(times)
        scale = traj.speed_fraction(times)
        q_c = (np.asarray(st.comfortable_posture, dtype=float)
               if st.comfortable_posture is not None else start.joints[kin.n_wheels:].copy())
        if q_c.shape != (kin.n_arm,):
            raise ValueError(f'comfortable_posture needs {kin.n_arm} values, got {q_c.size}')
        n = nsteps + 1
        poses = np.empty((n, 3))
        pos = np.empty((n, kin.n))
        vel = np.empty((n, kin.n))
        reached = np.empty((n, 3))
        state = start.copy()
        total_iter = 0
        smin_min = np.inf
        u, smin, _ = self.rates(state, p_all[0], v_all[0], scale[0], q_c)
        for k in range(n):
            poses[k], pos[k], vel[k] = state.pose, state.joints, u
            reached[k] = self.ee(state)
            smin_min = min(smin_min, smin)
            self._check_limits(k, times[k], state, u, traj)
            if k == n - 1:
                break
            h = times[k + 1] - times[k]
            pred = self.advance(state, h * u)
            u_pred, _, jp = self.rates(pred, p_all[k + 1], v_all[k + 1], scale[k + 1], q_c)
            delta = 0.5 * h * (u + u_pred)
            new = self.advance(state, delta)
            for it in range(st.max_iterations):
                r = p_all[k + 1] - self.ee(new)
                err = float(np.linalg.norm(r))
                if err < st.tolerance:
                    break
                if it == 3:  # slow convergence: refresh the Jacobian (quasi-Newton otherwise)
                    jac = kin.ee_jacobian(new.pose, self._split(new.joints)[1])[1]
                    jp = self.weighted_pinv(jac)[0]
                delta = delta + jp @ r
                new = self.advance(state, delta)
                total_iter += 1
            else:
                if err > st.fail_tolerance:
                    i = traj.heading_to(times[k + 1])
                    raise UnreachableWaypointError(
                        i, f'inverse kinematics failed at t={times[k + 1]:.3f} s '
                        f'(residual {err * 1000:.3f} mm; singular or out of reach)',
                        traj.path.waypoints[i])
            state = new
            u, smin, _ = self.rates(state, p_all[k + 1], v_all[k + 1], scale[k + 1], q_c)
        return IkSolution(times=times, poses=poses, positions=pos, velocities=vel,
                          ee_desired=p_all, ee_reached=reached, comfortable_posture=q_c,
                          newton_iterations=total_iter,
                          info={'min_singular_value': smin_min})

    def _check_limits(self, k: int, t: float, state: RobotState, u: np.ndarray,
                      traj: WorkspaceTrajectory) -> None:
        kin = self.kin
        q_arm = self._split(state.joints)[1]
        for j in range(kin.n_arm):
            name = kin.arm_joints[j]
            if q_arm[j] < kin.arm_lower[j] - 1e-9:
                raise JointLimitError(name, 'position', t, q_arm[j], kin.arm_lower[j],
                                      traj.heading_to(t))
            if q_arm[j] > kin.arm_upper[j] + 1e-9:
                raise JointLimitError(name, 'position', t, q_arm[j], kin.arm_upper[j],
                                      traj.heading_to(t))
        over = np.flatnonzero(np.abs(u) > kin.velocity_limits)
        if over.size:
            j = int(over[0])
            raise JointLimitError(kin.joint_names[j], 'velocity', t, u[j],
                                  float(np.sign(u[j]) * kin.velocity_limits[j]),
                                  traj.heading_to(t))
