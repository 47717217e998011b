"""
VDC gain sets (vdc_math.md sections 3.1, 4.1, 4.4, 5, 7.3 and 9.9).

Conventions: joint order = wheels (right, left) then arm joints in chain order; 6-D gains are
diagonals [linear x, y, z, angular x, y, z] in the body frame.

Default gains are scaled to the model (docs/vdc_core.md): the sampled-data condition of
vdc_math 7.3 is k_eff T / m_eff <~ 0.5 per joint, and the velocity-loop stiffness k_eff grows
with the body gains of the outboard bodies. With K_A = beta diag(m, m, m, I_O) (I_O: inertia
about the body origin) and k_a = beta M_red,jj the loop bandwidth is ~ 2 beta for every joint,
whatever the link sizes. The fixed numbers of vdc_math 7.3 (SPEC_GAINS) were stable for the
robot of its check [6], but diverge within 0.1 s on the default robot here (arm_link_3 has
~1e-3 kg m^2 about its joint: k_eff T / m_eff ~ 9).
"""

from dataclasses import dataclass
import math
from typing import Sequence, Union

import numpy as np

from vdc_mm_control.errors import GainError

Gain = Union[None, float, Sequence]


@dataclass
class VdcGains:
    """
    Gains of the adaptive VDC controller (None = scaled to the model by `bandwidth`).

    lam: Lambda per joint [1/s] (the seed's K_p); None = 4 for wheels, 15 for arm joints.
    body_gain: K_A of every arm/wheel body: scalar, 6 diagonal entries, or one 6-row per body
        (joint order) [N s/m, N m s/rad]; None = bandwidth * diag(m, m, m, I_O,xx, I_O,yy, I_O,zz).
    platform_gain: K_P of the platform body (scalar or 6), only Jw^T K_P Jw matters; None =
        bandwidth * diag(m, m, m, I_O) of the platform.
    actuator_gain: k_a per joint (scalar or per joint) [N m s/rad]; None = bandwidth * M_red,jj
        at q = 0 (nominal reduced inertia incl. armature).
    adaptation_rate: rho of the 13 inertial parameters (scalar or 13), every body but the
        wheels (not adapted, see VdcController).
    actuator_adaptation_rate: rho of [J_m, f_v, f_c, f_0] (scalar or 4), all actuators.
    friction_eps: smoothing of sgn(x) = tanh(x / eps) in the Coulomb column [rad/s]. Near a
        standstill of the required rate x = qd_r its slope f_c / eps acts through
        qd_r = qd_d + lambda (q_d - q) as a position gain f_c lambda / eps: with the MX-64's f_c
        (0.12 N m, 0.18 at its adaptation bound), lambda 15 1/s and eps 0.05 rad/s that is
        37-55 N m/rad, a 9-11 Hz mode that the robot's loop latencies make unstable at rest
        (docs/vdc_core.md, "Sampled-data stability"); 0.3 rad/s keeps it stable.
    bandwidth: beta [1/s] of the scaled defaults.
    body_dead_zone: (delta_v [m/s], delta_w [rad/s]) of the bodies' adaptation, both > 0 or both
        0 (none): a body's update is scaled by max(0, 1 - 1 / |(e / delta_v, u / delta_w)|), e/u
        the linear/angular part of its V_r - V, so it is zero while the velocity error is inside
        the ellipsoid the sensor noise fills (a continuous dead zone, docs/vdc_core.md,
        "Adaptation dead zone").
    wheel_dead_zone, arm_dead_zone: delta [rad/s or m/s] of the actuators' adaptation: an
        actuator's update is scaled by max(0, 1 - delta / |qd_r - qd|); 0 = none.
    """

    lam: Gain = None
    body_gain: Gain = None
    platform_gain: Gain = None
    actuator_gain: Gain = None
    adaptation_rate: Union[float, Sequence[float]] = 0.1
    actuator_adaptation_rate: Union[float, Sequence[float]] = 0.1
    friction_eps: float = 0.3
    bandwidth: float = 10.0
    wheel_lambda: float = 4.0
    arm_lambda: float = 15.0
    body_dead_zone: Sequence[float] = (0.0, 0.0)
    wheel_dead_zone: float = 0.0
    arm_dead_zone: float = 0.0

    def resolve(self, model) -> 'ResolvedGains':
        """Expand to per-joint/per-body arrays for a RobotModel, checking lengths and signs."""
        n_wheels = model.n_wheels
        n = model.n_joints
        beta = float(self.bandwidth)
        if not (math.isfinite(beta) and beta > 0):
            raise GainError(f'bandwidth must be > 0, got {self.bandwidth}')
        if self.lam is None:
            lam = np.array([self.wheel_lambda] * n_wheels + [self.arm_lambda] * (n - n_wheels))
        else:
            lam = _per_joint('lambda', self.lam, n)
        if self.body_gain is None:
            body = beta * np.array([model.body_inertia_diagonal(j.pin_id) for j in model.joints])
        else:
            body = np.asarray(self.body_gain, dtype=float)
            if body.ndim == 0:
                body = np.full((n, 6), float(body))
            elif body.shape == (6,):
                body = np.tile(body, (n, 1))
            elif body.shape != (n, 6):
                raise GainError(f'body_gain: expected a scalar, 6 values or {n}x6, '
                                f'got {body.shape}')
        if self.platform_gain is None:
            plat = (beta * model.body_inertia_diagonal(1) if model.is_mobile else np.zeros(6))
        else:
            plat = np.asarray(self.platform_gain, dtype=float)
            if plat.ndim == 0:
                plat = np.full(6, float(plat))
            if plat.shape != (6,):
                raise GainError(f'platform_gain: expected a scalar or 6 values, got {plat.shape}')
        if self.actuator_gain is None:
            mred, _ = model.reduced_dynamics(np.zeros(n), np.zeros(n))
            jm = np.array([model.actuator_theta(k)[0] for k in range(n)])
            ka = beta * (np.diag(mred) + jm)
        else:
            ka = _per_joint('actuator_gain', self.actuator_gain, n)
        rho = _fixed_len('adaptation_rate', self.adaptation_rate, 13)
        rho_a = _fixed_len('actuator_adaptation_rate', self.actuator_adaptation_rate, 4)
        for name, arr, strict in (('lambda', lam, True), ('body_gain', body, False),
                                  ('platform_gain', plat, False), ('actuator_gain', ka, False),
                                  ('adaptation_rate', rho, False),
                                  ('actuator_adaptation_rate', rho_a, False)):
            if not np.all(np.isfinite(arr)) or np.any(arr < 0) or (strict and np.any(arr <= 0)):
                raise GainError(f'{name}: values must be finite and '
                                f'{"> 0" if strict else ">= 0"}, got {arr.tolist()}')
        if not (math.isfinite(self.friction_eps) and self.friction_eps > 0):
            raise GainError(f'friction_eps must be > 0, got {self.friction_eps}')
        body_dz = np.asarray(self.body_dead_zone, dtype=float)
        if (body_dz.shape != (2,) or not np.all(np.isfinite(body_dz)) or np.any(body_dz < 0)
                or (body_dz[0] > 0) != (body_dz[1] > 0)):
            raise GainError('body_dead_zone: expected [linear m/s, angular rad/s], both > 0 or '
                            f'both 0 (none), got {body_dz.tolist()}')
        for name in ('wheel_dead_zone', 'arm_dead_zone'):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise GainError(f'{name} must be finite and >= 0, got {value}')
        act_dz = np.array([float(self.wheel_dead_zone)] * n_wheels
                          + [float(self.arm_dead_zone)] * (n - n_wheels))
        return ResolvedGains(lam, body, plat, ka, rho, rho_a, float(self.friction_eps), beta,
                             body_dz, act_dz)


@dataclass
class ResolvedGains:
    """Gains expanded to arrays (see VdcGains)."""

    lam: np.ndarray
    body_gain: np.ndarray
    platform_gain: np.ndarray
    actuator_gain: np.ndarray
    adaptation_rate: np.ndarray
    actuator_adaptation_rate: np.ndarray
    friction_eps: float
    bandwidth: float
    body_dead_zone: np.ndarray
    actuator_dead_zone: np.ndarray


def _per_joint(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise GainError(f'{name}: expected a scalar or {n} values (one per joint), '
                        f'got {arr.shape}')
    return arr.copy()


def _fixed_len(name: str, value, n: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise GainError(f'{name}: expected a scalar or {n} values, got {arr.shape}')
    return arr.copy()


#: Default gains: scaled to the model (bandwidth 10 1/s), lambda 4 (wheels) / 15 (arm); the
#: sampled-data analysis of docs/vdc_core.md and benchmarks/bench_sampled_stability.py.
DEFAULT_GAINS = VdcGains()

#: The fixed numbers of vdc_math.md section 7.3 (robot of its check [6]); unstable here.
SPEC_GAINS = VdcGains(body_gain=(5.0, 5.0, 5.0, 0.3, 0.3, 0.3),
                      platform_gain=(100.0, 100.0, 100.0, 5.0, 5.0, 5.0), actuator_gain=0.3,
                      adaptation_rate=5.0)

#: The seed paper's gains, K_p = (21.2, 8, 130, 3.7, 3.7), K_v = 0.8, K_Bj = 0.7, K_aj = 0.8.
#: Joint assignment (vdc_math.md section 9.9): the equal pair 3.7, 3.7 are the wheels, the first
#: three are arm joints 1, 2, 3; in our order (wheels first): (3.7, 3.7, 21.2, 8, 130).
#: K_Bj = 0.7 I6 for every arm/wheel body, K_v = 0.8 I6 for the platform. The paper gives no
#: adaptation rates; the defaults are kept. Only valid for a 2-wheel + 3-joint robot.
SEED_GAINS = VdcGains(lam=(3.7, 3.7, 21.2, 8.0, 130.0), body_gain=0.7, platform_gain=0.8,
                      actuator_gain=0.8)
