"""
Offline closed-loop plant: the reduced nonholonomic dynamics integrated with Pinocchio.

nu = [phidot_R, phidot_L, qdot_arm] (the controller's joint order), Pinocchio velocity v = S nu
(S = RobotModel.selection: the wheel columns carry the root twist Jw), vdc_math.md section 8.1 #6:

    M_red(q) nudot + h_red(q, nu) + J_m nudot + f_v nu + f_c tanh(nu/eps) = tau
    M_red = S^T M S (crba),  h_red = S^T nle(q, S nu)  (S is constant: Jw is fixed in the root)

integrated with semi-implicit Euler (friction linearised implicitly, so stiff Coulomb smoothing is
stable at 1 ms) and q <- pin.integrate(q, S nu dt). The plant uses its own model's ("true")
parameters. `simulate` runs a controller against it with a zero-order hold.
"""

import math
from typing import Callable, Dict, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from vdc_mm_control.model import RobotModel

TrajectoryFn = Callable[[float], Tuple[np.ndarray, np.ndarray, np.ndarray]]


class ReducedPlant:
    """
    Rigid-body plant in the controller's joint coordinates (wheels, arm), rolling base.

    model_true: the plant's model (its inertias, damping, friction, armature are the truth).
    q0, qd0: initial joint positions/rates; base_pose: initial root pose (mobile only).
    dt: integration step [s]; friction_eps: tanh smoothing of Coulomb friction [rad/s].
    """

    def __init__(self, model_true: RobotModel, q0: Optional[Sequence[float]] = None,
                 qd0: Optional[Sequence[float]] = None, base_pose: Optional[pin.SE3] = None,
                 dt: float = 1e-3, friction_eps: float = 0.05) -> None:
        """Set up the state and the constant actuator terms."""
        self.model = model_true
        n = model_true.n_joints
        self.n = n
        self.dt = float(dt)
        self.eps = float(friction_eps)
        self._pm = model_true.pin_model
        self._data = self._pm.createData()
        self._s = model_true.selection
        act = np.array([model_true.actuator_theta(k) for k in range(n)])
        self._jm, self._fv, self._fc, self._f0 = act.T
        self.q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.qd = np.zeros(n) if qd0 is None else np.array(qd0, dtype=float)
        self._pq = model_true.pin_configuration(self.q, base_pose)
        self.t = 0.0
        self.last_acceleration = np.zeros(n)

    def dynamics(self, tau: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (M_red + diag(J_m), h_red + friction, d friction / d nu) at the state."""
        s = self._s
        mfull = pin.crba(self._pm, self._data, self._pq)
        mfull = np.triu(mfull) + np.triu(mfull, 1).T
        mred = s.T @ mfull @ s + np.diag(self._jm)
        h = s.T @ pin.nonLinearEffects(self._pm, self._data, self._pq, s @ self.qd)
        th = np.tanh(self.qd / self.eps)
        h = h + self._fv * self.qd + self._fc * th + self._f0
        dfric = self._fv + self._fc / self.eps * (1.0 - th * th)
        return mred, h, dfric

    def step(self, tau: Sequence[float], dt: float) -> None:
        """Apply the torques tau [N m] (held constant) for dt [s], in steps of at most self.dt."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise ValueError(f'tau must be {self.n} finite values')
        steps = max(1, int(math.ceil(dt / self.dt - 1e-9)))
        h = dt / steps
        for _ in range(steps):
            mred, hred, dfric = self.dynamics(tau)
            acc = np.linalg.solve(mred + h * np.diag(dfric), tau - hred)
            self.qd = self.qd + h * acc
            self._pq = pin.integrate(self._pm, self._pq, self._s @ self.qd * h)
            self.q = self.q + h * self.qd
            self.last_acceleration = acc
        self.t += dt

    def state(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return (joint positions, joint rates) in the controller's order (wheels unwrapped)."""
        return self.q.copy(), self.qd.copy()

    def pin_configuration(self) -> np.ndarray:
        """Return the full Pinocchio configuration (root pose included)."""
        return self._pq.copy()

    def base_pose(self) -> Tuple[float, float, float]:
        """Return the planar root pose (x [m], y [m], yaw [rad]) in the world (mobile only)."""
        if not self.model.is_mobile:
            return 0.0, 0.0, 0.0
        pose = pin.XYZQUATToSE3(self._pq[0:7])
        rot = pose.rotation
        return float(pose.translation[0]), float(pose.translation[1]), math.atan2(rot[1, 0],
                                                                                  rot[0, 0])

    def ee_position(self) -> np.ndarray:
        """Return the model's ee_frame position in the world [m]."""
        pin.framesForwardKinematics(self._pm, self._data, self._pq)
        return np.array(self._data.oMf[self.model.ee_frame_id].translation)


def simulate(controller, plant: ReducedPlant, trajectory_fn: TrajectoryFn, duration: float,
             control_period: float, effort_limits: Optional[Sequence[float]] = None,
             log_ee: bool = False) -> Dict[str, np.ndarray]:
    """
    Run controller.update against the plant with a zero-order hold; return logged arrays.

    trajectory_fn(t) -> (q_d, qd_d, qdd_d). effort_limits: clip the torque like the node does
    (None = unsaturated). Logged per control step k (t_k = k * control_period): t, q, qd, q_d,
    qd_d, tau (applied), error = q_d - q, base (x, y, yaw of the root; zeros on a fixed base),
    and ee (world tool position) if log_ee.
    """
    steps = int(round(duration / control_period))
    n = plant.n
    log = {k: np.zeros((steps, n)) for k in ('q', 'qd', 'q_d', 'qd_d', 'tau')}
    log['t'] = np.zeros(steps)
    log['base'] = np.zeros((steps, 3))
    if log_ee:
        log['ee'] = np.zeros((steps, 3))
    lim = None if effort_limits is None else np.asarray(effort_limits, dtype=float)
    for k in range(steps):
        t = k * control_period
        q, qd = plant.state()
        q_d, qd_d, qdd_d = trajectory_fn(t)
        tau = np.asarray(controller.update(q, qd, q_d, qd_d, qdd_d, control_period))
        if lim is not None:
            tau = np.clip(tau, -lim, lim)
        log['t'][k] = t
        log['q'][k] = q
        log['qd'][k] = qd
        log['q_d'][k] = q_d
        log['qd_d'][k] = qd_d
        log['tau'][k] = tau
        log['base'][k] = plant.base_pose()
        if log_ee:
            log['ee'][k] = plant.ee_position()
        plant.step(tau, control_period)
    log['error'] = log['q_d'] - log['q']
    return log
