"""
Build the controller a configuration asks for: adaptive VDC or one of the baselines.

Shared by the ``vdc_controller`` node, the offline simulations and the benchmarks so that every
path builds the same controller from the same settings.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Optional, Sequence

import numpy as np

from vdc_mm_control.core.gains import DEFAULT_GAINS, SEED_GAINS, VdcGains
from vdc_mm_control.core.model import RobotModel

CONTROLLER_TYPES = ('vdc', 'pd', 'computed_torque')
GAIN_SETS = {'default': DEFAULT_GAINS, 'seed': SEED_GAINS}


@dataclass
class ControllerConfig:
    """
    Everything that selects and tunes a controller (the node's parameters, minus ROS).

    Empty sequences mean "take the value from ``gain_set``" (VDC) or the baseline's own default
    (PD: Kp = w^2 M_ii, Kd = 2 w M_ii with w = 20 rad/s; computed torque: Kp = w^2, Kd = 2 w with
    w = 10 rad/s; see :mod:`vdc_mm_control.core.baselines`). ``parameter_bounds`` is the relative
    half-width of the adaptation bounds around the nominal parameters (0.5: nominal x [0.5, 1.5]);
    ``max_payload`` [kg] widens the bounds of the tool body for an unknown payload up to that
    mass at the tool frame, and keeps the tool body's estimates in the set of bodies such a
    payload can make (see :class:`vdc_mm_control.core.adaptation.PayloadSet`).
    ``bandwidth`` (None: the gain set's) is beta of the model-scaled VDC gains,
    ``friction_eps`` (None: the gain set's) the width of VDC's smoothed Coulomb column [rad/s].
    ``adaptation_dead_zone`` ([] or [linear m/s, angular rad/s]) and ``wheel_adaptation_dead_zone``
    / ``arm_adaptation_dead_zone`` (None: the gain set's) are VDC's dead zones of the bodies' and
    the actuators' adaptation (VdcGains body_dead_zone, wheel_dead_zone, arm_dead_zone).
    """

    controller_type: str = 'vdc'
    gain_set: str = 'default'
    lam: Sequence[float] = ()
    body_gain: Sequence[float] = ()
    platform_gain: Sequence[float] = ()
    actuator_gain: Sequence[float] = ()
    adaptation_rate: Sequence[float] = ()
    actuator_adaptation_rate: Sequence[float] = ()
    adaptation_enabled: bool = True
    bandwidth: Optional[float] = None
    friction_eps: Optional[float] = None
    adaptation_dead_zone: Sequence[float] = ()
    wheel_adaptation_dead_zone: Optional[float] = None
    arm_adaptation_dead_zone: Optional[float] = None
    parameter_bounds: float = 0.5
    max_payload: float = 0.0
    pd_kp: Sequence[float] = ()
    pd_kd: Sequence[float] = ()
    pd_gravity_compensation: bool = True
    pd_friction_compensation: bool = False
    ct_kp: Sequence[float] = ()
    ct_kd: Sequence[float] = ()
    effort_limits: Optional[Sequence[float]] = field(default=None)

    def vdc_gains(self) -> VdcGains:
        """Return the VDC gains: the gain set with the explicitly given entries replaced."""
        base = GAIN_SETS[self.gain_set]
        changes = {}
        for name, attr in (('lam', 'lam'), ('body_gain', 'body_gain'),
                           ('platform_gain', 'platform_gain'),
                           ('actuator_gain', 'actuator_gain'),
                           ('adaptation_rate', 'adaptation_rate'),
                           ('actuator_adaptation_rate', 'actuator_adaptation_rate')):
            value = list(getattr(self, name))
            if value:
                changes[attr] = value[0] if len(value) == 1 else tuple(value)
        if self.bandwidth is not None:
            changes['bandwidth'] = float(self.bandwidth)
        if self.friction_eps is not None:
            changes['friction_eps'] = float(self.friction_eps)
        if list(self.adaptation_dead_zone):
            changes['body_dead_zone'] = tuple(float(v) for v in self.adaptation_dead_zone)
        for name, attr in (('wheel_adaptation_dead_zone', 'wheel_dead_zone'),
                           ('arm_adaptation_dead_zone', 'arm_dead_zone')):
            if getattr(self, name) is not None:
                changes[attr] = float(getattr(self, name))
        return replace(base, **changes)


def _per_joint(values: Sequence[float], n: int, name: str) -> Optional[np.ndarray]:
    arr = np.asarray(list(values), dtype=float)
    if arr.size == 0:
        return None  # the baseline's own default
    if arr.size == 1:
        return np.full(n, float(arr[0]))
    if arr.size != n:
        raise ValueError(f'{name}: expected 1 or {n} values, got {arr.size}')
    return arr


def build_controller(config: ControllerConfig, model: RobotModel,
                     nominal: Optional[RobotModel] = None):
    """
    Return a controller with ``update(q, qd, q_d, qd_d, qdd_d, dt) -> tau``.

    ``model`` gives the structure (joints, limits); ``nominal`` (default ``model``) is the
    controller's belief about the robot's parameters, e.g. a ``model.perturbed(...)`` copy.
    """
    belief = nominal if nominal is not None else model
    n = model.n_joints
    limits = (np.asarray(config.effort_limits, dtype=float) if config.effort_limits is not None
              else model.effort_limits)
    if config.controller_type == 'vdc':
        from vdc_mm_control.core.adaptation import model_bounds, payload_set
        from vdc_mm_control.core.vdc import VdcController
        nominal_theta = np.concatenate(list(belief.nominal_parameters().values()))
        lo, hi = model_bounds(belief, nominal_theta, config.parameter_bounds)
        pset = payload_set(belief, nominal_theta, lo, hi, config.max_payload,
                           config.parameter_bounds)
        if pset is not None:
            lo, hi = pset.widen(lo, hi)
        return VdcController(belief, gains=config.vdc_gains(),
                             adaptation_enabled=config.adaptation_enabled, bounds=(lo, hi),
                             effort_limits=limits, payload=pset)
    if config.controller_type == 'pd':
        from vdc_mm_control.core.baselines import JointPdController
        return JointPdController(belief, kp=_per_joint(config.pd_kp, n, 'pd_kp'),
                                 kd=_per_joint(config.pd_kd, n, 'pd_kd'),
                                 gravity_compensation=config.pd_gravity_compensation,
                                 friction_compensation=config.pd_friction_compensation)
    if config.controller_type == 'computed_torque':
        from vdc_mm_control.core.baselines import ComputedTorqueController
        return ComputedTorqueController(belief, kp=_per_joint(config.ct_kp, n, 'ct_kp'),
                                        kd=_per_joint(config.ct_kd, n, 'ct_kd'))
    raise ValueError(f'controller_type must be one of {CONTROLLER_TYPES}, '
                     f'got {config.controller_type!r}')


def saturate(tau: np.ndarray, limits: np.ndarray) -> tuple:
    """Clip torques to +-limits; return (clipped copy, whether any entry was clipped)."""
    clipped = np.clip(tau, -limits, limits)
    return clipped, bool(np.any(clipped != tau))
