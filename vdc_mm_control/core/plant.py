"""
Offline closed-loop plant: the reduced nonholonomic dynamics integrated with Pinocchio.

nu = [phidot_R, phidot_L, qdot_arm] (the controller's joint order), Pinocchio velocity v = S nu
(S = RobotModel.selection: the wheel columns carry the root twist Jw), vdc_math.md section 8.1 #6:

    M_red(q) nudot + h_red(q, nu) = tau_m - f_v nu - F_c
    M_red = S^T M S (crba, which includes the rotor armature A on the diagonal),
    h_red = S^T nle(q, S nu)  (S is constant: Jw is fixed in the root)

integrated with semi-implicit Euler, q <- pin.integrate(q, S nu dt). The plant uses its own
model's ("true") parameters. Two actuator models:

* With actuator models (``RobotModel.actuators``, docs/actuators.md; the default robot): the
  commanded effort goes through the same runtime models as the simulator
  (:mod:`vdc_mm_control.core.actuators`: the servos' voltage envelope, the wheels' MCU current
  PI and PWM saturation), giving the motor torque tau_m. Viscous friction is implicit; the
  Coulomb-type friction is a velocity-level constraint per joint, as in pybullet: impulses
  lambda_i in [-dt C_i, dt C_i] (C_i the capacity of the load-dependent Stribeck model) with
  nu+ = nu_free + W lambda, W = (M_red + dt diag(f_v))^-1, solved by projected Gauss-Seidel: a
  joint sticks when the capacity suffices, else slides against -C_i sign(nu_i).
* Without (``ideal_actuators=True`` or a model without actuator data): tau_m = tau and today's
  idealised friction f_v nu + f_c tanh(nu / eps) + f_0 (linearised implicitly, so stiff Coulomb
  smoothing is stable at 1 ms).

`simulate` runs a controller against it with a zero-order hold.
"""

import math
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from vdc_mm_control.core.actuators import make_drives
from vdc_mm_control.core.model import RobotModel

TrajectoryFn = Callable[[float], Tuple[np.ndarray, np.ndarray, np.ndarray]]


class ReducedPlant:
    """
    Rigid-body plant in the controller's joint coordinates (wheels, arm), rolling base.

    model_true: the plant's model (its inertias, armature, actuator models are the truth).
    q0, qd0: initial joint positions/rates; base_pose: initial root pose (mobile only).
    dt: integration step [s] (1 ms = the wheel MCU's tick); friction_eps: tanh smoothing of
    Coulomb friction in the idealised model [rad/s]. ideal_actuators: ignore the actuator
    models (ideal torque sources, the URDF <dynamics>). ``motor_torque`` is the mean delivered
    torque of the last :meth:`step` (= tau when ideal).
    """

    #: projected Gauss-Seidel: iterations and tolerance on the friction impulses [N m s]
    PGS_ITERATIONS = 200
    PGS_TOLERANCE = 1e-15

    def __init__(self, model_true: RobotModel, q0: Optional[Sequence[float]] = None,
                 qd0: Optional[Sequence[float]] = None, base_pose: Optional[pin.SE3] = None,
                 dt: float = 1e-3, friction_eps: float = 0.05,
                 ideal_actuators: bool = False) -> None:
        """Set up the state and the actuator terms."""
        self.model = model_true
        n = model_true.n_joints
        self.n = n
        self.dt = float(dt)
        self.eps = float(friction_eps)
        self._pm = model_true.pin_model
        self._data = self._pm.createData()
        self._s = model_true.selection
        act = np.array([model_true.actuator_theta(k) for k in range(n)])
        _, self._fv, self._fc, self._f0 = act.T      # J_m: in crba's armature
        self.drives = None
        if model_true.actuators and not ideal_actuators:
            self.drives = make_drives([model_true.actuators[j] for j in model_true.joint_names])
            self._fv = np.array([d.viscous for d in self.drives])
        self.q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        self.qd = np.zeros(n) if qd0 is None else np.array(qd0, dtype=float)
        self._pq = model_true.pin_configuration(self.q, base_pose)
        self.t = 0.0
        self.last_acceleration = np.zeros(n)
        self.motor_torque = np.zeros(n)

    def _mass_and_bias(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return (M_red incl. armature, h_red) at the state."""
        s = self._s
        mfull = pin.crba(self._pm, self._data, self._pq)
        mfull = np.triu(mfull) + np.triu(mfull, 1).T
        h = s.T @ pin.nonLinearEffects(self._pm, self._data, self._pq, s @ self.qd)
        return s.T @ mfull @ s, h

    def dynamics(self, tau: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (M_red + armature, h_red + friction, d friction / d nu), idealised friction."""
        mred, h = self._mass_and_bias()
        th = np.tanh(self.qd / self.eps)
        h = h + self._fv * self.qd + self._fc * th + self._f0
        dfric = self._fv + self._fc / self.eps * (1.0 - th * th)
        return mred, h, dfric

    def _actuated_step(self, tau: np.ndarray, h: float) -> Tuple[np.ndarray, np.ndarray]:
        """Return (nu+, tau_m) for one step of h [s] with the actuator models."""
        qd = self.qd
        n = self.n
        tau_m = np.empty(n)
        cap = [0.0] * n
        for i, d in enumerate(self.drives):
            v = float(qd[i])
            tm = d.torque(float(tau[i]), v, h)
            tau_m[i] = tm
            cap[i] = h * d.friction_capacity(v, tm)
        mred, hred = self._mass_and_bias()
        w = np.linalg.inv(mred + h * np.diag(self._fv))
        v_free = qd + w @ (h * (tau_m - hred - self._fv * qd))
        return self._friction_impulses(w, v_free, cap), tau_m

    def _friction_impulses(self, w: np.ndarray, v_free: np.ndarray,
                           bound: List[float]) -> np.ndarray:
        """
        Return nu+ = v_free + W lambda with lambda the box-constrained friction impulses.

        lambda minimises 1/2 lambda^T W lambda + lambda^T v_free over |lambda_i| <= bound_i
        (projected Gauss-Seidel): nu+_i = 0 where |lambda_i| < bound_i (stuck), else lambda_i =
        -bound_i sign(nu+_i) (sliding against the full capacity).
        """
        n = len(bound)
        active = [i for i in range(n) if bound[i] > 0.0]
        if not active:
            return v_free
        wl = w.tolist()
        v = v_free.tolist()
        lam = [0.0] * n
        for _ in range(self.PGS_ITERATIONS):
            change = 0.0
            for i in active:
                row = wl[i]
                new = lam[i] - v[i] / row[i]
                b = bound[i]
                new = b if new > b else -b if new < -b else new
                dl = new - lam[i]
                if dl != 0.0:
                    lam[i] = new
                    for k in range(n):
                        v[k] += wl[k][i] * dl
                    change = max(change, abs(dl))
            if change <= self.PGS_TOLERANCE:
                break
        return np.array(v)

    def step(self, tau: Sequence[float], dt: float) -> None:
        """Apply the efforts tau [N m] (held constant) for dt [s], in steps of at most self.dt."""
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.n,) or not np.all(np.isfinite(tau)):
            raise ValueError(f'tau must be {self.n} finite values')
        steps = max(1, int(math.ceil(dt / self.dt - 1e-9)))
        h = dt / steps
        tm_sum = np.zeros(self.n)
        for _ in range(steps):
            if self.drives is not None:
                qd_new, tau_m = self._actuated_step(tau, h)
                acc = (qd_new - self.qd) / h
            else:
                mred, hred, dfric = self.dynamics(tau)
                acc = np.linalg.solve(mred + h * np.diag(dfric), tau - hred)
                qd_new = self.qd + h * acc
                tau_m = tau
            tm_sum += tau_m
            self.qd = qd_new
            self._pq = pin.integrate(self._pm, self._pq, self._s @ self.qd * h)
            self.q = self.q + h * self.qd
            self.last_acceleration = acc
        self.motor_torque = tm_sum / steps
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
    qd_d, tau (applied), tau_motor (the plant's delivered motor torque over the following
    period), error = q_d - q, base (x, y, yaw of the root; zeros on a fixed base), and ee (world
    tool position) if log_ee.
    """
    steps = int(round(duration / control_period))
    n = plant.n
    log = {k: np.zeros((steps, n)) for k in ('q', 'qd', 'q_d', 'qd_d', 'tau', 'tau_motor')}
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
        log['tau_motor'][k] = plant.motor_torque
    log['error'] = log['q_d'] - log['q']
    return log
