"""
World-frame correction of the references: the end effector in the world, not in odometry.

A joint-space scheme tracks the planned wheel angles; wheel slip and odometry drift then move the
platform away from where the plan meant it to be, and the controller cannot see it (vdc_math.md
§6.5). With a world pose of the platform from the ROS stack (``/localization/odom``: motion
capture, robot_localization, or the simulator's degraded ground truth), this module corrects the
references so that the end effector's world error converges (planar poses (x [m], y [m], yaw
[rad]); ``a ∘ b`` composes them, ``⊖`` is the relative pose):

1. The drift. Each world pose w(t_m) is paired with the odometry pose o(t_m) of the same instant
   (interpolated in the odometry history, so the source's latency is exact) and gives a
   measurement of the world <- odom transform T = w ∘ o⁻¹, low-pass filtered with time constant
   ``filter_time`` at the measurements; the transform the references use follows that estimate
   continuously (time constant ``SMOOTHING_TIME`` = 0.1 s, every control step), so nothing in
   the references steps when a measurement arrives. Without poses for ``timeout`` s the last
   estimate is kept: odometry alone from there on (reported). Since the trajectory's start at
   t_s the odometry has drifted by D(t) = T(t)⁻¹ ∘ T(t_s).
2. The platform. The plan's platform pose P(t) (odometry frame) is integrated from the planned
   wheel increments from the pose at t_s; the target is D(t) ∘ P(t). The wheel references get an
   offset dphi whose rate is the differential-drive inverse of a Kanayama-type law on the error
   e = target ⊖ R(t) (R: the platform pose the corrected wheel references lead to, in R's frame):
   v = v_d (cos e_θ - 1) + k_x e_x, ω = v_d k_y e_y + k_θ sin e_θ, both clipped to
   ``max_speed``/``max_turn_rate``; dphi_dot = B⁻¹ [v; ω].
3. The arm takes up what the platform cannot do at once (a lateral error needs the platform to
   drive): with p_d the plan's world tool point, the arm references are shifted by dq with
   FK(T(t) ∘ R(t), q_arm + dq) = p_d, by damped least squares on the arm Jacobian (warm-started,
   two iterations per step), the tool-point correction capped at ``max_arm_correction`` m. Its
   rate is the difference quotient of dq.

Without a pose source T stays the identity and nothing is corrected: the drift is simply not
observable, and the diagnostics say so. The accelerations of the corrections are not fed
forward (they are small and noisy); the velocity loop takes them up.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Tuple

import numpy as np

Pose = np.ndarray


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


#: Time constant [s] with which the transform the references use follows the estimate.
SMOOTHING_TIME = 0.1


def _blend(a: Pose, b: Pose, alpha: float) -> Pose:
    """Return a + alpha (b - a), the angle difference wrapped."""
    d = b - a
    d[2] = _wrap(d[2])
    out = a + alpha * d
    out[2] = _wrap(out[2])
    return out


def compose(a: Pose, b: Pose) -> Pose:
    """Return a ∘ b: the pose b given in frame a, expressed in a's parent frame."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], _wrap(a[2] + b[2])])


def inverse(a: Pose) -> Pose:
    """Return a⁻¹."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], -a[2]])


def relative(a: Pose, b: Pose) -> Pose:
    """Return a ⊖ b = b⁻¹ ∘ a: the pose a seen from b."""
    return compose(inverse(b), a)


@dataclass(frozen=True)
class WorldCorrectionSettings:
    """Gains and limits of :class:`WorldCorrection` (SI units)."""

    enabled: bool = True
    timeout: float = 0.5            # [s] no world pose for this long: odometry only
    filter_time: float = 1.0        # [s] time constant of the world <- odom estimate
    k_x: float = 2.0                # [1/s]
    k_y: float = 40.0               # [1/m^2]
    k_theta: float = 3.0            # [1/s]
    max_speed: float = 0.05         # [m/s] of the platform correction
    max_turn_rate: float = 0.3      # [rad/s] of the platform correction
    max_arm_correction: float = 0.05  # [m] of the tool point
    arm_damping: float = 0.02       # [m] damped least squares


class WorldCorrection:
    """The corrector of one controller (see the module docstring); ``kin`` is mobile."""

    def __init__(self, kin, settings: WorldCorrectionSettings = WorldCorrectionSettings(),
                 history: int = 4000) -> None:
        """``kin``: a MobileManipulatorKinematics with a differential-drive base."""
        self.kin = kin
        self.nw = kin.n_wheels
        self.settings = settings
        self._history = history
        self._odom_t: List[float] = []
        self._odom: List[Pose] = []
        self.transform = np.zeros(3)        # T: world <- odom, as the references use it
        self._estimate = np.zeros(3)        # T filtered at the measurements
        self.has_estimate = False
        self.last_pose_time: Optional[float] = None   # stamp of the last accepted world pose
        self.poses = 0
        self.rejected = 0
        self.last_rejection = ''
        self.latency = math.nan               # [s] receive time - stamp of the last pose
        self._anchor = None
        self._reset_state()

    def reset(self) -> None:
        """Forget everything (the odometry source restarted: a new world)."""
        self._odom_t.clear()
        self._odom.clear()
        self.transform = np.zeros(3)
        self._estimate = np.zeros(3)
        self.has_estimate = False
        self.last_pose_time = None
        self._anchor = None
        self._reset_state()

    def _reset_state(self) -> None:
        self._t_prev: Optional[float] = None
        self._anchor_transform = self.transform.copy()
        self._plan_pose: Optional[Pose] = None    # P(t), odometry frame
        self._ref_pose: Optional[Pose] = None     # R(t), odometry frame
        self._phi_plan: Optional[np.ndarray] = None
        self._phi_ref: Optional[np.ndarray] = None
        self.dphi = np.zeros(self.nw)
        self.dphi_rate = np.zeros(self.nw)
        self.dq = np.zeros(self.kin.n_arm)
        self.dq_rate = np.zeros(self.kin.n_arm)
        self.tool_correction = 0.0

    # ------------------------------------------------------------------ inputs
    def add_odometry(self, stamp: float, pose) -> None:
        """Remember the odometry pose (x, y, yaw) of ``stamp`` [s] (increasing stamps)."""
        pose = np.asarray(pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            return
        if self._odom_t and stamp <= self._odom_t[-1]:
            if stamp < self._odom_t[-1]:        # a restarted source: forget the history
                self._odom_t.clear()
                self._odom.clear()
            else:
                return
        self._odom_t.append(float(stamp))
        self._odom.append(pose)
        if len(self._odom_t) > self._history:
            del self._odom_t[:len(self._odom_t) - self._history]
            del self._odom[:len(self._odom) - self._history]

    def odometry_at(self, stamp: float) -> Optional[Pose]:
        """Return the odometry pose at ``stamp``, interpolated (None outside the history)."""
        ts = self._odom_t
        if not ts or stamp < ts[0] - 1e-9 or stamp > ts[-1] + 0.05:
            return None
        k = bisect.bisect_left(ts, stamp)
        if k >= len(ts):
            return self._odom[-1].copy()
        if ts[k] == stamp or k == 0:
            return self._odom[k].copy()
        a, b = self._odom[k - 1], self._odom[k]
        f = (stamp - ts[k - 1]) / (ts[k] - ts[k - 1])
        return np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]),
                         _wrap(a[2] + f * _wrap(b[2] - a[2]))])

    def refuse(self, why: str) -> str:
        """Count a world pose not used (also one refused before it got here); return ``why``."""
        self.rejected += 1
        self.last_rejection = why
        return why

    def add_world_pose(self, stamp: float, pose) -> str:
        """Fuse a world pose of ``stamp`` [s]; return '' or why it was not used."""
        pose = np.asarray(pose, dtype=float)
        why = ''
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            why = 'non-finite pose'
        elif self.last_pose_time is not None and stamp <= self.last_pose_time:
            why = f'stamp {stamp:.3f} s not after the last one ({self.last_pose_time:.3f} s)'
        odom = None if why else self.odometry_at(stamp)
        if not why and odom is None:
            why = (f'stamp {stamp:.3f} s outside the odometry history '
                   f'[{self._odom_t[0] if self._odom_t else math.nan:.3f}, '
                   f'{self._odom_t[-1] if self._odom_t else math.nan:.3f}] s')
        if why:
            return self.refuse(why)
        measured = compose(pose, inverse(odom))
        if not self.has_estimate or self.last_pose_time is None:
            self.transform = measured
            self._estimate = measured.copy()
        else:
            gap = stamp - self.last_pose_time
            alpha = 1.0 - math.exp(-gap / self.settings.filter_time) \
                if self.settings.filter_time > 0 else 1.0
            self._estimate = _blend(self._estimate, measured, alpha)
        self.has_estimate = True
        self.last_pose_time = float(stamp)
        self.poses += 1
        newest = self._odom_t[-1] if self._odom_t else stamp
        self.latency = newest - stamp
        return ''

    def source_state(self, t: float) -> str:
        """Return 'none', 'ok' or 'lost' for the pose source at loop time ``t`` [s]."""
        if self.last_pose_time is None:
            return 'none'
        return 'ok' if t - self.last_pose_time <= self.settings.timeout else 'lost'

    # ------------------------------------------------------------------ the correction
    def correct(self, t: float, reference, q_d: np.ndarray, qd_d: np.ndarray,
                qdd_d: np.ndarray, odom_now: Optional[Pose]
                ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the corrected (q_d, qd_d, qdd_d) of a trajectory reference at time ``t``."""
        nw = self.nw
        if reference is not self._anchor or self._plan_pose is None:
            if odom_now is None:
                return q_d, qd_d, qdd_d
            self._anchor = reference
            self._reset_state()
            self._plan_pose = odom_now.copy()
            self._ref_pose = odom_now.copy()
            self._phi_plan = np.array(q_d[:nw])
            self._phi_ref = np.array(q_d[:nw])
            self._t_prev = t
        dt = t - self._t_prev if self._t_prev is not None else 0.0
        self._t_prev = t
        if self.has_estimate and dt > 0.0:
            # the estimate moves at every measurement; the transform the references use
            # follows it continuously, so that no correction steps at 30 Hz
            self.transform = _blend(self.transform, self._estimate,
                                    1.0 - math.exp(-dt / SMOOTHING_TIME))
        base = self.kin.base
        phi_plan = np.asarray(q_d[:nw], dtype=float)
        self._plan_pose = base.integrate(self._plan_pose, phi_plan - self._phi_plan)
        self._phi_plan = phi_plan.copy()
        st = self.settings
        if not (st.enabled and self.has_estimate) or dt <= 0.0:
            phi_ref = phi_plan + self.dphi
            self._ref_pose = base.integrate(self._ref_pose, phi_ref - self._phi_ref)
            self._phi_ref = phi_ref
            return self._apply(q_d, qd_d, qdd_d)
        drift = compose(inverse(self.transform), self._anchor_transform)
        target = compose(drift, self._plan_pose)
        v_d = float(base.B[0] @ np.asarray(qd_d[:nw], dtype=float))
        e = relative(target, self._ref_pose)
        v = v_d * (math.cos(e[2]) - 1.0) + st.k_x * e[0]
        w = v_d * st.k_y * e[1] + st.k_theta * math.sin(e[2])
        v = max(-st.max_speed, min(st.max_speed, v))
        w = max(-st.max_turn_rate, min(st.max_turn_rate, w))
        self.dphi_rate = np.linalg.solve(base.B, np.array([v, w]))
        self.dphi = self.dphi + dt * self.dphi_rate
        phi_ref = phi_plan + self.dphi
        self._ref_pose = base.integrate(self._ref_pose, phi_ref - self._phi_ref)
        self._phi_ref = phi_ref
        # the arm: reach the plan's world tool point from the reference platform pose
        q_arm = np.asarray(q_d[nw:], dtype=float)
        p_plan = self.kin.arm_fk(q_arm)
        p_goal = self.kin.to_world(compose(self._anchor_transform, self._plan_pose), p_plan)
        pose_w = compose(self.transform, self._ref_pose)
        dq = self.dq.copy()
        c, s = math.cos(pose_w[2]), math.sin(pose_w[2])
        lam2 = st.arm_damping ** 2
        for _ in range(2):
            p, jac = self.kin.arm_fk_jacobian(q_arm + dq)
            world = self.kin.to_world(pose_w, p)
            r = p_goal - world
            r_base = np.array([c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2]])
            dq = dq + jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(3), r_base)
        p_corr = self.kin.arm_fk(q_arm + dq)
        shift = float(np.linalg.norm(p_corr - p_plan))
        if shift > st.max_arm_correction:
            dq = dq * (st.max_arm_correction / shift)
            shift = st.max_arm_correction
        self.dq_rate = (dq - self.dq) / dt
        self.dq = dq
        self.tool_correction = shift
        return self._apply(q_d, qd_d, qdd_d)

    def _apply(self, q_d, qd_d, qdd_d):
        nw = self.nw
        q = np.array(q_d, dtype=float)
        qd = np.array(qd_d, dtype=float)
        q[:nw] += self.dphi
        qd[:nw] += self.dphi_rate
        q[nw:] += self.dq
        qd[nw:] += self.dq_rate
        return q, qd, np.array(qdd_d, dtype=float)

    def planned_tool_point(self, q_arm_planned: np.ndarray) -> Optional[np.ndarray]:
        """Return the plan's tool point in the world frame (None before a trajectory)."""
        if self._plan_pose is None:
            return None
        return self.kin.ee_position(compose(self._anchor_transform, self._plan_pose),
                                    q_arm_planned)

    def status(self, t: float) -> Dict[str, object]:
        """Key-values for the diagnostics."""
        state = self.source_state(t)
        age = (t - self.last_pose_time) if self.last_pose_time is not None else math.inf
        return {'world pose source': state, 'world poses': self.poses,
                'world poses rejected': self.rejected,
                'world pose last rejection': self.last_rejection or '-',
                'world pose age [s]': age, 'world pose latency [s]': self.latency,
                'odometry drift [m]': float(np.hypot(*self.transform[:2])),
                'odometry drift [rad]': float(self.transform[2]),
                'platform correction [rad]': np.round(self.dphi, 5).tolist(),
                'tool correction by the arm [m]': self.tool_correction}
