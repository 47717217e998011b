"""
The control loop from the ``vdc_controller`` parameters (the node's values, as a dict).

One place turns the resolved parameters (:func:`vdc_mm_control.params.resolver.resolve`, or the
node's ``ParameterSet.values``) into the robot model, the controller's (possibly perturbed)
nominal model and the :class:`~vdc_mm_control.control.loop.ControlLoop`: the ``vdc_controller``
node and the in-process batch runner (:mod:`vdc_mm_control.tools.batch`) both call
:func:`build_loop`, so the two cannot configure the controller differently. No ROS imports.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from vdc_mm_control.control.loop import ControlLoop, LoopSettings
from vdc_mm_control.control.reference import BlendSettings
from vdc_mm_control.control.wheel_velocity import WheelVelocityObserver
from vdc_mm_control.control.world_correction import WorldCorrectionSettings
from vdc_mm_control.core.controllers import build_controller, ControllerConfig
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.urdf import description_source, is_urdf_text, locked_joint_map
from vdc_mm_control.errors import GainError, ModelError, ParameterError, StartupError
from vdc_mm_control.logs import LogFn
from vdc_mm_control.planning.kinematics import MobileManipulatorKinematics
from vdc_mm_control.resources import default_urdf

#: The parameters that change the control law (a live change rebuilds the controller).
GAIN_PARAMS = ('controller_type', 'gain_set', 'bandwidth', 'lambda', 'body_gain',
               'platform_gain', 'actuator_gain', 'adaptation_rate', 'actuator_adaptation_rate',
               'adaptation_dead_zone', 'wheel_adaptation_dead_zone', 'arm_adaptation_dead_zone',
               'pd_kp', 'pd_kd', 'pd_gravity_compensation', 'pd_friction_compensation',
               'ct_kp', 'ct_kd', 'effort_limits')


@dataclass
class ControllerSetup:
    """What :func:`build_loop` returns: the models, the kinematics and the loop."""

    model: RobotModel
    nominal: RobotModel
    kin: MobileManipulatorKinematics
    loop: ControlLoop


def check_gain_lengths(values: dict, n: int) -> Optional[Tuple[str, str]]:
    """Return (parameter, reason) when a gain list has the wrong length for n joints."""
    for name, allowed in (('lambda', (0, n)), ('body_gain', (0, 1, 6)),
                          ('platform_gain', (0, 1, 6)), ('actuator_gain', (0, 1, n)),
                          ('adaptation_rate', (0, 1, 13)),
                          ('actuator_adaptation_rate', (0, 1, 4)),
                          ('adaptation_dead_zone', (0, 2)), ('pd_kp', (0, 1, n)),
                          ('pd_kd', (0, 1, n)), ('ct_kp', (0, 1, n)), ('ct_kd', (0, 1, n)),
                          ('effort_limits', (0, n))):
        if len(values[name]) not in allowed:
            return name, (f'must have {" or ".join(map(str, allowed))} values '
                          f'(joints: {n}), got {len(values[name])}')
    zone = values['adaptation_dead_zone']
    if len(zone) == 2 and (zone[0] > 0) != (zone[1] > 0):
        return 'adaptation_dead_zone', (f'[linear m/s, angular rad/s] must be both > 0 or both 0 '
                                        f'(none), got {list(zone)}')
    if values['gain_set'] == 'seed' and not values['lambda'] and n != 5:
        return 'gain_set', f"'seed' gains are for 2 wheels + 3 arm joints, this robot has {n}"
    return None


def robot_source(values: dict) -> Tuple[str, dict]:
    """Return (the URDF text or path to load, the locked joints) of a node's parameters."""
    source = description_source(values['robot_description'], values['robot_description_file'],
                                default_urdf())
    try:
        locked = locked_joint_map(values['locked_joints'], values['locked_joint_positions'])
    except ModelError as exc:
        raise ParameterError(exc.param, str(exc)) from exc
    return source, locked


def _label(source: str) -> str:
    return 'robot_description' if is_urdf_text(source) else repr(source)


def robot_model(values: dict) -> Tuple[RobotModel, str, dict]:
    """Return (the robot model with its actuators, its source, the locked joints)."""
    source, locked = robot_source(values)
    wheels = values['wheel_joints'] if values['base'] == 'differential_drive' else []
    actuators = None if values['ideal_actuators'] else (values['actuator_file'] or 'auto')
    try:
        model = RobotModel.from_urdf(source, base=values['base'], wheel_joints=wheels,
                                     arm_joints=values['arm_joints'],
                                     ee_frame=values['ee_frame'], actuators=actuators,
                                     wheel_radius=values['wheel_radius'] or None,
                                     locked_joints=locked)
    except ModelError as exc:
        raise ParameterError(exc.param, f'cannot build the robot model from '
                             f'{_label(source)}: {exc}') from exc
    except (OSError, ValueError) as exc:
        raise StartupError(f'cannot build the robot model from {_label(source)}: '
                           f'{exc}') from exc
    return model, source, locked


def loop_settings(values: dict) -> LoopSettings:
    """Return the loop's settings (timing, staleness, blending, world correction)."""
    gains = values['world_gains']
    return LoopSettings(
        control_period=1.0 / values['control_rate'], input_timeout=values['input_timeout'],
        future_tolerance=values['future_tolerance'],
        hold_before_trajectory=values['control_mode'] == 'timer',
        blend=BlendSettings(values['blend_time'], values['blend_velocity']),
        limit_margin=values['limit_margin'], predict_states=values['predict_states'],
        wall_clock_staleness=values['control_mode'] == 'timer',
        world=WorldCorrectionSettings(
            enabled=values['world_correction'], timeout=values['world_pose_timeout'],
            filter_time=values['world_filter_time'], k_x=gains[0], k_y=gains[1],
            k_theta=gains[2], max_arm_correction=values['max_arm_correction']))


def wheel_observer(values: dict, nominal: RobotModel) -> Optional[WheelVelocityObserver]:
    """
    Return the wheels' velocity observer, or None (``wheel_velocity_bandwidth`` 0, no wheels).

    Its W is the wheel block of the inverse of the nominal model's joint-space mass matrix with
    the armature, M = S^T M_rb S + diag(J_m), at the arm posture q = 0 clipped to the limits;
    its friction is the nominal actuators' viscous and Coulomb columns, with VDC's tanh width
    (``friction_eps``), and its drive torque g(u, v) the nominal actuator models' (k_t / k_c
    and the load-dependent friction mu; g = u for a joint without a model);
    a sample further than the wheels' velocity limits allow re-initialises it.
    """
    bandwidth = values['wheel_velocity_bandwidth']
    nw = nominal.n_wheels
    if bandwidth <= 0.0 or nw == 0:
        return None
    n = nominal.n_joints
    q0 = np.clip(np.zeros(n), nominal.position_lower, nominal.position_upper)
    theta = np.array([nominal.actuator_theta(k) for k in range(n)])    # [J_m, f_v, f_c, f_0]
    mass, _ = nominal.reduced_dynamics(q0, np.zeros(n))
    mass = mass + np.diag(theta[:, 0])
    drives = [nominal.actuators.get(name) for name in nominal.joint_names[:nw]]
    return WheelVelocityObserver(
        np.linalg.inv(mass)[:nw, :nw], bandwidth, values['input_timeout'], theta[:nw, 1],
        theta[:nw, 2], values['friction_eps'], nominal.velocity_limits[:nw],
        [d.torque_constant / d.command_torque_constant if d else 1.0 for d in drives],
        [d.load_friction if d else 0.0 for d in drives])


def effort_limits(values: dict, model: RobotModel) -> np.ndarray:
    """Return the saturation per joint [N m]: ``effort_limits`` or the URDF's."""
    if values['effort_limits']:
        return np.asarray(values['effort_limits'], dtype=float)
    return np.asarray(model.effort_limits, dtype=float)


def controller_config(values: dict, model: RobotModel) -> ControllerConfig:
    """Return the ControllerConfig the parameters select."""
    return ControllerConfig(
        controller_type=values['controller_type'], gain_set=values['gain_set'],
        lam=values['lambda'], body_gain=values['body_gain'],
        platform_gain=values['platform_gain'], actuator_gain=values['actuator_gain'],
        adaptation_rate=values['adaptation_rate'],
        actuator_adaptation_rate=values['actuator_adaptation_rate'],
        adaptation_enabled=values['adaptation_enabled'], bandwidth=values['bandwidth'],
        friction_eps=values['friction_eps'],
        adaptation_dead_zone=values['adaptation_dead_zone'],
        wheel_adaptation_dead_zone=values['wheel_adaptation_dead_zone'],
        arm_adaptation_dead_zone=values['arm_adaptation_dead_zone'],
        parameter_bounds=values['parameter_bounds'], max_payload=values['max_payload'],
        pd_kp=values['pd_kp'], pd_kd=values['pd_kd'],
        pd_gravity_compensation=values['pd_gravity_compensation'],
        pd_friction_compensation=values['pd_friction_compensation'],
        ct_kp=values['ct_kp'], ct_kd=values['ct_kd'],
        effort_limits=effort_limits(values, model))


def make_controller(values: dict, model: RobotModel, nominal: RobotModel):
    """Return the control law; ParameterError when the gains do not fit the robot."""
    try:
        return build_controller(controller_config(values, model), model, nominal)
    except (GainError, ValueError) as exc:
        raise ParameterError('controller_type', f'cannot build the controller: {exc}') from exc


def build_loop(values: dict, log: Optional[LogFn] = None) -> ControllerSetup:
    """Return the models and the ControlLoop; ParameterError naming what is wrong."""
    model, source, locked = robot_model(values)
    problem = check_gain_lengths(values, model.n_joints)
    if problem:
        raise ParameterError(*problem)
    nominal = (model.perturbed(values['model_error_scale'], values['model_error_seed'])
               if values['model_error_scale'] > 0 else model)
    wheels = values['wheel_joints'] if values['base'] == 'differential_drive' else []
    kin = MobileManipulatorKinematics(source, wheels, values['arm_joints'], values['ee_frame'],
                                      wheel_radius=values['wheel_radius'] or None,
                                      locked_joints=locked)
    loop = ControlLoop(model.joint_names, model.n_wheels, make_controller(values, model, nominal),
                       effort_limits(values, model), model.position_lower,
                       model.position_upper, model.velocity_limits, loop_settings(values),
                       log=log, kin=kin, wheel_observer=wheel_observer(values, nominal))
    return ControllerSetup(model, nominal, kin, loop)
