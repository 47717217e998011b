"""
Baseline controllers with the VDC update signature: joint PD and computed torque.

Both use update(q, qd, q_d, qd_d, qdd_d, dt) -> tau (unsaturated), joint order wheels then arm.
The computed-torque law uses the nominal model through Pinocchio, reduced through the wheel
kinematics exactly like the plant (M_red = S^T M S, h_red = S^T nle), plus the nominal actuator
terms (armature, URDF damping and friction).
"""

from typing import Sequence, Union

import numpy as np
import pinocchio as pin

from vdc_mm_control.core.model import RobotModel

Gain = Union[float, Sequence[float], None]


def reduced_dynamics(model: RobotModel, data: pin.Data, q: np.ndarray, qd: np.ndarray):
    """Return (M_red, h_red) at joint state (q, qd), level root at the origin (nominal model)."""
    return model.reduced_dynamics(q, qd, data)


def _vec(x: Gain, n: int, default: np.ndarray) -> np.ndarray:
    if x is None:
        return default
    arr = np.asarray(x, dtype=float)
    return np.full(n, float(arr)) if arr.ndim == 0 else arr.copy()


class JointPdController:
    """
    tau = Kp (q_d - q) + Kd (qd_d - qd) [+ gravity] [+ friction] of the nominal model.

    Default gains: Kp_i = w^2 M_ii, Kd_i = 2 zeta w M_ii with M the nominal reduced inertia
    (incl. armature) at q = 0, zeta = 1, w = natural_frequency [rad/s] (Kd T / M = 2 w T, keep
    it below ~1 at the control period T). friction_compensation adds the nominal
    f_v qd_d + f_c tanh(qd_d / eps) of the URDF <dynamics>.
    """

    def __init__(self, model: RobotModel, kp: Gain = None, kd: Gain = None,
                 gravity_compensation: bool = False, friction_compensation: bool = False,
                 natural_frequency: float = 20.0, friction_eps: float = 0.05) -> None:
        """Store gains; the compensation terms use the nominal Pinocchio model."""
        self.model = model
        n = model.n_joints
        self._data = model.pin_model.createData()
        mred, _ = reduced_dynamics(model, self._data, np.zeros(n), np.zeros(n))
        act = np.array([model.actuator_theta(k) for k in range(n)])
        diag = np.diag(mred) + act[:, 0]
        w = natural_frequency
        self.kp = _vec(kp, n, w * w * diag)
        self.kd = _vec(kd, n, 2.0 * w * diag)
        self.gravity_compensation = gravity_compensation
        self.friction_compensation = friction_compensation
        self._fv, self._fc = act[:, 1], act[:, 2]
        self.eps = friction_eps

    def static_torque(self, q) -> np.ndarray:
        """Return the nominal gravity torque g_red(q) [N m] (held at rest; no feedback)."""
        q = np.asarray(q, dtype=float)
        return reduced_dynamics(self.model, self._data, q, np.zeros_like(q))[1]

    def update(self, q, qd, q_d, qd_d, qdd_d, dt) -> np.ndarray:
        """Return the PD (+ compensation) torque [N m]."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        qd_d = np.asarray(qd_d, dtype=float)
        tau = self.kp * (np.asarray(q_d) - q) + self.kd * (qd_d - qd)
        if self.gravity_compensation:
            _, g = reduced_dynamics(self.model, self._data, q, np.zeros_like(q))
            tau = tau + g
        if self.friction_compensation:
            tau = tau + self._fv * qd_d + self._fc * np.tanh(qd_d / self.eps)
        return tau


class ComputedTorqueController:
    """
    tau = M_red (qdd_d + Kd e_dot + Kp e) + h_red + nominal actuator terms (nominal model).

    Default gains Kp = w^2, Kd = 2 w with w = 10 rad/s (per joint, scalars broadcast).
    """

    def __init__(self, model: RobotModel, kp: Gain = None, kd: Gain = None,
                 natural_frequency: float = 10.0, friction_eps: float = 0.05) -> None:
        """Store gains and the nominal actuator parameters."""
        self.model = model
        n = model.n_joints
        w = natural_frequency
        self.kp = _vec(kp, n, np.full(n, w * w))
        self.kd = _vec(kd, n, np.full(n, 2.0 * w))
        self._data = model.pin_model.createData()
        act = np.array([model.actuator_theta(k) for k in range(n)])
        self._jm, self._fv, self._fc, self._f0 = act.T
        self.eps = friction_eps

    def static_torque(self, q) -> np.ndarray:
        """Return h_red(q, 0) + the actuators' offsets [N m] of the nominal model (at rest)."""
        q = np.asarray(q, dtype=float)
        return reduced_dynamics(self.model, self._data, q, np.zeros_like(q))[1] + self._f0

    def update(self, q, qd, q_d, qd_d, qdd_d, dt) -> np.ndarray:
        """Return the computed torque [N m]."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        a = (np.asarray(qdd_d) + self.kd * (np.asarray(qd_d) - qd)
             + self.kp * (np.asarray(q_d) - q))
        mred, h = reduced_dynamics(self.model, self._data, q, qd)
        return (mred @ a + h + self._jm * a + self._fv * qd + self._fc * np.tanh(qd / self.eps)
                + self._f0)
