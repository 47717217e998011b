"""
A plain numpy reference of the whole VDC recursion, one equation per line (docs/vdc_math.md).

This module is for reading and for testing, not for the control loop: every line is one equation
of docs/vdc_math.md and cites its section, with 6-D numpy vectors and 6x6 matrices and no
optimisation at all. `VdcController` (core/vdc.py) computes the same numbers with inlined float
arithmetic; test/test_vdc_reference.py checks the two against each other to 1e-12, and this
module against Pinocchio's rnea.

It takes what `VdcController` takes: a `RobotModel`, `VdcGains` and the flat parameter vector in
the layout of `RobotModel.parameter_labels()` (the root body if mobile, then the bodies in joint
order, 13 each, then the actuators in joint order, 4 each). Joint order: wheels (right, left),
then the arm joints. Notation as in the docs: V = [v; omega] (linear first), `_r` = required,
`d` = time derivative, g = minus gravity in the body frame.
"""

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from vdc_mm_control.core.adaptation import model_bounds, projection_step
from vdc_mm_control.core.gains import VdcGains
from vdc_mm_control.core.model import JointInfo, RobotModel
from vdc_mm_control.core.regressor import actuator_regressor, body_regressor
from vdc_mm_control.core.spatial import axis_angle, blkdiag_skew, skew, u_matrix
from vdc_mm_control.core.vdc import actuator_adaptation_scale


@dataclass
class BodyMotion:
    """Actual and required motion of one body in its own frame (vdc_math.md section 3)."""

    V: np.ndarray      # noqa: N815 - the docs' symbol; actual velocity (6)
    Vr: np.ndarray     # noqa: N815 - required velocity (6)
    dVr: np.ndarray    # noqa: N815 - d/dt of the required velocity, body components (6)
    g: np.ndarray      # minus gravity (3)


def required_joint_motion(lam: np.ndarray, q: np.ndarray, qd: np.ndarray, q_d: np.ndarray,
                          qd_d: np.ndarray, qdd_d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return (qd_r, qdd_r) for joints and wheels alike (section 3.1)."""
    qd_r = qd_d + lam * (q_d - q)                                   # §3.1
    qdd_r = qdd_d + lam * (qd_d - qd)                               # §3.1
    return qd_r, qdd_r


def joint_placement(joint: JointInfo, q_j: float) -> Tuple[np.ndarray, np.ndarray]:
    """Return (^A R_B, ^A r_AB) of the body moved by `joint` from its parent A (1.1, 3.3)."""
    if joint.kind == 'revolute':
        rot = joint.rotation @ axis_angle(joint.axis, q_j)            # §1.1: R = R_0 R_a(q_j)
        r = joint.translation                                         # §3.3: r = p_0, constant
    else:
        rot = joint.rotation                                          # §3.3 prismatic: R = R_0
        r = joint.translation + joint.rotation @ joint.axis * q_j     # §3.3: r = p_0 + R_0 a q_j
    return rot, r


def u_transpose_rate(joint: JointInfo, rot: np.ndarray, u: np.ndarray,
                     qd_j: float) -> np.ndarray:
    """Return d/dt U^T with the ACTUAL joint rate qd_j (section 3.3)."""
    if joint.kind == 'revolute':
        w = joint.axis * qd_j                                         # §3.3: w = z_omega qd_j
        return -blkdiag_skew(w) @ u.T                                 # §3.3
    r_dot = joint.rotation @ joint.axis * qd_j                        # §3.3: r' = R_0 a qd_j
    out = np.zeros((6, 6))
    out[:3, 3:] = -rot.T @ skew(r_dot)                                # §3.3: [[0, -R^T S(r')], 0]
    return out


def root_motion(model: RobotModel, qd: np.ndarray, qd_r: np.ndarray, qdd_r: np.ndarray,
                g_root: np.ndarray) -> BodyMotion:
    """Return the root's motion: the platform from the wheels (3.2, 6.2), or a fixed base."""
    if not model.is_mobile:
        return BodyMotion(np.zeros(6), np.zeros(6), np.zeros(6), g_root)   # §8.1: fixed base
    jw = model.jw
    v_p = jw @ qd[:2]                                                 # §3.2: V_P = Jw phidot
    v_pr = jw @ qd_r[:2]                                              # §3.2: V_Pr = Jw phidot_r
    dv_pr = jw @ qdd_r[:2]                                            # §3.2: Jw constant
    return BodyMotion(v_p, v_pr, dv_pr, g_root)


def child_motion(joint: JointInfo, parent: BodyMotion, q_j: float, qd_j: float,
                 qd_rj: float, qdd_rj: float) -> Tuple[BodyMotion, np.ndarray]:
    """Return (motion of the child body, ^A U_B) across one joint (section 3.3)."""
    rot, r = joint_placement(joint, q_j)
    u = u_matrix(rot, r)                                              # §1.3: ^A U_B
    z = joint.z6                                                      # §1.4
    u_dot_t = u_transpose_rate(joint, rot, u, qd_j)                   # §3.3
    v = u.T @ parent.V + z * qd_j                                     # §3.3
    v_r = u.T @ parent.Vr + z * qd_rj                                 # §3.3
    dv_r = u.T @ parent.dVr + u_dot_t @ parent.Vr + z * qdd_rj       # §3.3
    g = rot.T @ parent.g                                              # §3.3: ^B g = R^T ^A g
    return BodyMotion(v, v_r, dv_r, g), u


def required_net_force(motion: BodyMotion, theta: np.ndarray,
                       gain: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Return (F*_r, s) of one rigid body (sections 2.3, 4.1, 5.1); gain = diag of K."""
    y = body_regressor(motion.Vr, motion.dVr, motion.V[3:], motion.g)   # §2.3, actual omega
    f_star = y @ theta + gain * (motion.Vr - motion.V)                # §4.1
    s = y.T @ (motion.Vr - motion.V)                                  # §5.1
    return f_star, s


def body_dead_zone_factor(error: np.ndarray, dead_zone: np.ndarray) -> float:
    """Return max(0, 1 - 1 / |(e / delta_v, u / delta_w)|) of V_r - V = (e, u); 1 if no zone."""
    if dead_zone[0] <= 0.0:
        return 1.0
    r = np.linalg.norm(np.concatenate([error[:3] / dead_zone[0], error[3:] / dead_zone[1]]))
    return max(0.0, 1.0 - 1.0 / r) if r > 0.0 else 0.0


def soft_threshold(x: float, delta: float) -> float:
    """Return sgn(x) max(0, |x| - delta): the actuator's error of its dead-zone update."""
    return float(np.sign(x) * max(0.0, abs(x) - delta))


class VdcReference:
    """
    The VDC controller of docs/vdc_math.md written out plainly; same API as `VdcController`.

    gains: VdcGains (None = defaults); theta: flat estimates (None = the model's nominal);
    bounds: (lo, hi) flat arrays (None = adaptation.model_bounds(model, nominal, 0.5), the
    controller's default); effort_limits: per joint, adaptation frozen in a step that exceeds one.
    """

    def __init__(self, model: RobotModel, gains: Optional[VdcGains] = None,
                 theta: Optional[np.ndarray] = None,
                 bounds: Optional[Tuple[np.ndarray, np.ndarray]] = None,
                 effort_limits: Optional[Sequence[float]] = None,
                 adaptation_enabled: bool = True) -> None:
        """Resolve the gains and lay out the parameter vector."""
        self.model = model
        self.gains = (gains if gains is not None else VdcGains()).resolve(model)
        nominal = np.concatenate(list(model.nominal_parameters().values()))
        if bounds is None:
            bounds = model_bounds(model, nominal, 0.5)
        self.lower, self.upper = (np.asarray(b, dtype=float) for b in bounds)
        start = nominal if theta is None else np.asarray(theta, dtype=float)
        self.theta = np.clip(start, self.lower, self.upper)
        self.effort_limits = None if effort_limits is None else np.asarray(effort_limits, float)
        self.adaptation_enabled = adaptation_enabled
        self.g_root = np.array(model.gravity_root, dtype=float)
        self.n_bodies = model.n_joints + (1 if model.is_mobile else 0)
        self.last_step_saturated = False

    # ------------------------------------------------------------------ parameter layout
    def body_theta(self, row: int) -> np.ndarray:
        """Return the 13 estimates of body `row` (0 = root if mobile, then joint order)."""
        return self.theta[13 * row:13 * row + 13]

    def actuator_theta(self, k: int) -> np.ndarray:
        """Return [J_m, f_v, f_c, f_0] of joint k (section 4.4)."""
        off = 13 * self.n_bodies + 4 * k
        return self.theta[off:off + 4]

    def set_base_orientation(self, rot_world_root: np.ndarray) -> None:
        """Set ^P g = ^P R_W [0, 0, 9.81] from the root orientation (section 3.3)."""
        self.g_root = np.asarray(rot_world_root).T @ np.array([0.0, 0.0, 9.81])

    # ------------------------------------------------------------------ the recursion
    def compute(self, q: Sequence[float], qd: Sequence[float], qd_r: Sequence[float],
                qdd_r: Sequence[float]) -> Tuple[np.ndarray, np.ndarray, Dict[str, np.ndarray]]:
        """
        Return (tau, s, record) for given required joint rates (sections 3.2-4.4, 5.1, 6.4).

        record: per body (root first if mobile, then joint order) the 6-D V, V_r, dV_r, the
        3-D g, F*_r and F_r in the body frame, as `VdcController.compute` returns it.
        """
        m = self.model
        gains = self.gains
        q, qd, qd_r, qdd_r = (np.asarray(x, dtype=float) for x in (q, qd, qd_r, qdd_r))
        n = m.n_joints
        mobile = m.is_mobile
        off = 1 if mobile else 0                      # row of joint k's body = k + off
        # ---------------- forward recursion, root to tips (sections 3.2, 3.3, 4.1)
        root = root_motion(m, qd, qd_r, qdd_r, self.g_root)
        motions: List[BodyMotion] = []
        u_mats: List[np.ndarray] = []
        for k, joint in enumerate(m.joints):
            parent = root if joint.parent < 0 else motions[joint.parent]
            motion, u = child_motion(joint, parent, q[k], qd[k], qd_r[k], qdd_r[k])
            motions.append(motion)
            u_mats.append(u)
        rows = ([root] if mobile else []) + motions
        f_star = []
        s_bodies = []
        for row, motion in enumerate(rows):
            gain = gains.platform_gain if (mobile and row == 0) else gains.body_gain[row - off]
            fs, s = required_net_force(motion, self.body_theta(row), gain)   # §4.1, §5.1
            s = s * body_dead_zone_factor(motion.Vr - motion.V, gains.body_dead_zone)
            f_star.append(fs)
            s_bodies.append(s)
        # ---------------- backward recursion, tips to root (section 4.2)
        f_r = [fs.copy() for fs in f_star]            # §4.2: F_r = F*_r + sum U F_r(child)
        f_root = f_r[0] if mobile else np.zeros(6)    # a fixed base is no subsystem
        for k in range(n - 1, -1, -1):
            parent = m.joints[k].parent
            transmitted = u_mats[k] @ f_r[k + off]                     # §1.3: ^A F = ^A U_B ^B F
            if parent < 0:
                f_root += transmitted                                  # §4.2: into P
            else:
                f_r[parent + off] += transmitted                       # §4.2
        # ---------------- joint torques and actuator subsystems (sections 4.3, 4.4, 6.4)
        tau = np.zeros(n)
        s_actuators = []
        for k, joint in enumerate(m.joints):
            dq = qd_r[k] - qd[k]
            y_a = actuator_regressor(qdd_r[k], qd_r[k], gains.friction_eps)     # §4.4
            tau_a = y_a @ self.actuator_theta(k) + gains.actuator_gain[k] * dq  # §4.4
            tau[k] = tau_a + joint.z6 @ f_r[k + off]                            # §4.3
            s_actuators.append(y_a * soft_threshold(dq, gains.actuator_dead_zone[k]))  # s_a
        if mobile:
            tau[:2] += m.jw.T @ f_root                                          # §4.3, §6.4
        s = np.concatenate(s_bodies + s_actuators)
        record = {'V': np.array([b.V for b in rows]), 'Vr': np.array([b.Vr for b in rows]),
                  'dVr': np.array([b.dVr for b in rows]), 'g': np.array([b.g for b in rows]),
                  'Fstar': np.array(f_star), 'F': np.array(f_r)}
        return tau, s, record

    def inverse_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         qdd: Sequence[float]) -> np.ndarray:
        """Return the torques with qd_r = qd, qdd_r = qdd (no feedback, no adaptation)."""
        return self.compute(q, qd, qd, qdd)[0]

    def update(self, q: Sequence[float], qd: Sequence[float], q_d: Sequence[float],
               qd_d: Sequence[float], qdd_d: Sequence[float], dt: float) -> np.ndarray:
        """Run one control step of period dt [s] (sections 3.1 and 5.3); return the torques."""
        q, qd, q_d, qd_d, qdd_d = (np.asarray(x, dtype=float) for x in (q, qd, q_d, qd_d, qdd_d))
        qd_r, qdd_r = required_joint_motion(self.gains.lam, q, qd, q_d, qd_d, qdd_d)
        tau, s, _ = self.compute(q, qd, qd_r, qdd_r)
        if not np.all(np.isfinite(tau)):
            raise ValueError('non-finite torque')
        self.last_step_saturated = (self.effort_limits is not None
                                    and bool(np.any(np.abs(tau) > self.effort_limits)))
        if self.adaptation_enabled and not self.last_step_saturated:
            m, n = self.model, self.model.n_joints
            rate = np.concatenate([np.tile(self.gains.adaptation_rate, self.n_bodies),
                                   np.tile(self.gains.actuator_adaptation_rate, n)])
            first = 13 if m.is_mobile else 0
            rate[first:first + 13 * m.n_wheels] = 0.0                   # wheel bodies: fixed
            m_jj = np.diag(m.reduced_dynamics(q, np.zeros(n))[0]) + np.array(
                [m.actuator_theta(k)[0] for k in range(n)])             # M_jj(q) + J_m
            scale = actuator_adaptation_scale(dt, self.gains.bandwidth)
            for k in range(n):                                          # normalised actuators
                a = slice(13 * self.n_bodies + 4 * k, 13 * self.n_bodies + 4 * k + 4)
                y_a = actuator_regressor(qdd_r[k], qd_r[k], self.gains.friction_eps)
                k_j = np.sum(rate[a] * y_a ** 2)
                rate[a] = rate[a] / (1.0 + k_j * scale / m_jj[k])
            self.theta = projection_step(self.theta, s, rate, dt, self.lower, self.upper)  # §5.3
        return tau
