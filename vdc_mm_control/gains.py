"""VDC gain sets (vdc_math.md sections 3.1, 4.1, 4.4, 5, 7.3 and 9.9).

Conventions: joint order = wheels (right, left) then arm joints in chain order; 6-D gains are
diagonals [linear x, y, z, angular x, y, z] in the body frame.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence, Union

import numpy as np

from vdc_mm_control.exceptions import GainError

Scalar6 = Union[float, Sequence[float]]


@dataclass
class VdcGains:
    """Gains of the adaptive VDC controller.

    lam: Lambda per joint [1/s] (the seed's K_p), None = 4 for wheels, 6 for arm joints.
    body_gain: K_A of every arm/wheel body: scalar, 6 diagonal entries, or one 6-row per body
        (joint order) [N s/m, N m s/rad].
    platform_gain: K_P of the platform body (scalar or 6); only Jw^T K_P Jw matters.
    actuator_gain: k_a per joint (scalar or per joint) [N m s/rad].
    adaptation_rate: rho of the 13 inertial parameters (scalar or 13), all bodies.
    actuator_adaptation_rate: rho of [J_m, f_v, f_c, f_0] (scalar or 4), all actuators.
    friction_eps: smoothing of sgn(x) = tanh(x / eps) in the Coulomb column [rad/s].
    The defaults are stable at the 15 ms period for the default robot (docs/vdc_core.md).
    """

    lam: Optional[Union[float, Sequence[float]]] = None
    body_gain: Union[float, Sequence] = (5.0, 5.0, 5.0, 0.3, 0.3, 0.3)
    platform_gain: Scalar6 = (100.0, 100.0, 100.0, 5.0, 5.0, 5.0)
    actuator_gain: Union[float, Sequence[float]] = 0.3
    adaptation_rate: Union[float, Sequence[float]] = 5.0
    actuator_adaptation_rate: Union[float, Sequence[float]] = 1.0
    friction_eps: float = 0.05
    wheel_lambda: float = field(default=4.0, repr=False)
    arm_lambda: float = field(default=6.0, repr=False)

    def resolve(self, n_wheels: int, n_arm: int) -> 'ResolvedGains':
        """Expand to per-joint/per-body arrays, checking lengths and positivity."""
        n = n_wheels + n_arm
        if self.lam is None:
            lam = np.array([self.wheel_lambda] * n_wheels + [self.arm_lambda] * n_arm)
        else:
            lam = _per_joint('lambda', self.lam, n)
        body = np.asarray(self.body_gain, dtype=float)
        if body.ndim == 0:
            body = np.full((n, 6), float(body))
        elif body.shape == (6,):
            body = np.tile(body, (n, 1))
        elif body.shape != (n, 6):
            raise GainError(f'body_gain: expected a scalar, 6 values or {n}x6, got {body.shape}')
        plat = np.asarray(self.platform_gain, dtype=float)
        if plat.ndim == 0:
            plat = np.full(6, float(plat))
        if plat.shape != (6,):
            raise GainError(f'platform_gain: expected a scalar or 6 values, got {plat.shape}')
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
        return ResolvedGains(lam, body, plat, ka, rho, rho_a, float(self.friction_eps))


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


#: Default gains (vdc_math.md section 7.3 evidence, verified on the default robot).
DEFAULT_GAINS = VdcGains()

#: The seed paper's gains, K_p = (21.2, 8, 130, 3.7, 3.7), K_v = 0.8, K_Bj = 0.7, K_aj = 0.8.
#: Joint assignment (vdc_math.md section 9.9): the equal pair 3.7, 3.7 are the wheels, the first
#: three are arm joints 1, 2, 3; in our order (wheels first): (3.7, 3.7, 21.2, 8, 130).
#: K_Bj = 0.7 I6 for every arm/wheel body, K_v = 0.8 I6 for the platform. The paper gives no
#: adaptation rates; the defaults are kept. Only valid for a 2-wheel + 3-joint robot.
SEED_GAINS = VdcGains(lam=(3.7, 3.7, 21.2, 8.0, 130.0), body_gain=0.7, platform_gain=0.8,
                      actuator_gain=0.8)
