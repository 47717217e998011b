"""
Adaptation to an unknown payload: bounds that contain it, and the closed loop that learns it.

The tool body's estimates are kept in the set of bodies a payload can make
(:class:`~vdc_mm_control.core.adaptation.PayloadSet`), not merely in the box around that set:
the set against Pinocchio's inertia addition, its projection against the nearest box found by
search, and a closed loop in slow motion on the plant with the actuator models, where the box
let the arm's inertia estimates drift to nearly four times the truth.

The payload is a point mass at the tool frame that the controller's model does not have. Its
effect on the tool body's 13 parameters is computed with Pinocchio (inertia addition) as the
oracle; the closed loop runs in the Pinocchio-integrated plant (no ROS, no pybullet), in the
controller's model class (``ideal_actuators=True``: ideal torque sources with the actuator file's
armature and nominal friction), since what is tested is the adaptation. On the plant with the
actuator models (load-dependent gearbox friction, true torque constant) the hold errors were
7.3e-3 / 7.3e-3 rad for 0 / 0.5 kg, and with 1 kg the arm does not leave its start posture:
docs/actuators.md.
"""

import numpy as np
import pinocchio as pin
import pytest

from vdc_mm_control.core.adaptation import model_bounds, payload_bounds, payload_set
from vdc_mm_control.core.controllers import build_controller, ControllerConfig
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.plant import ReducedPlant
from vdc_mm_control.core.vdc import VdcController
from vdc_mm_control.params.resolver import resolve
from vdc_mm_control.resources import default_urdf

WHEELS = ['wheel_right_joint', 'wheel_left_joint']
ARM = ['arm_joint_1', 'arm_joint_2', 'arm_joint_3']
Q0 = np.array([0.0, 0.0, -0.245, 0.4074, 1.7356])       # the seed's actual start posture
#: the shipped adaptation rate (config/vdc_controller.yaml)
SHIPPED_RATE = tuple(resolve('vdc_controller')['adaptation_rate'])
QD = np.array([0.0, 0.0, -0.1419, -0.0390, 1.8009])     # the seed's desired start posture


def robot(payload: float = 0.0) -> RobotModel:
    model = RobotModel.from_urdf(default_urdf(), wheel_joints=WHEELS, arm_joints=ARM)
    if payload:
        pm = model.pin_model
        frame = pm.frames[pm.getFrameId('ee_link')]
        pm.inertias[frame.parentJoint] = pm.inertias[frame.parentJoint] + pin.Inertia(
            payload, np.array(frame.placement.translation), np.zeros((3, 3)))
    return model


def theta(model: RobotModel) -> np.ndarray:
    return np.concatenate(list(model.nominal_parameters().values()))


def test_bounds_contain_every_payload_up_to_the_limit():
    model = robot()
    nominal = theta(model)
    lo, hi = model_bounds(model, nominal, 0.5)
    lo2, hi2 = payload_bounds(model, nominal, lo, hi, 1.0, 0.5)
    tool = 13 * 5                                   # platform, 2 wheels, arm links 1..3
    for mass in np.linspace(0.0, 1.0, 7):
        truth = theta(robot(mass))
        assert np.all(truth >= lo2 - 1e-12) and np.all(truth <= hi2 + 1e-12), mass
    assert np.all(lo2 <= lo) and np.all(hi2 >= hi)
    assert np.array_equal(lo2[:tool], lo[:tool]) and np.array_equal(hi2[:tool], hi[:tool])
    truth = theta(robot(0.5))
    assert not np.all(truth <= hi)                  # the plain box would not contain it


def hold(payload: float, max_payload: float, adaptation: bool = True, seconds: float = 10.0):
    """Hold the seed's start posture from its initial offset; return the final arm error."""
    config = ControllerConfig(max_payload=max_payload, adaptation_rate=SHIPPED_RATE,
                              adaptation_enabled=adaptation)
    model = robot()
    controller = build_controller(config, model)
    plant = ReducedPlant(robot(payload), q0=Q0, ideal_actuators=True)
    errors = []
    for _ in range(int(seconds / 0.015)):
        q, qd = plant.state()
        tau = controller.update(q, qd, QD, np.zeros(5), np.zeros(5), 0.015)
        plant.step(np.clip(tau, -model.effort_limits, model.effort_limits), 0.015)
        errors.append(np.max(np.abs(QD - q)[2:]))
    return max(errors[-60:])


@pytest.mark.parametrize('payload', [0.0, 0.5, 1.0])
def test_unknown_payload_is_learnt(payload):
    learnt = hold(payload, max_payload=1.0)
    assert learnt < 5e-3, learnt
    if payload:
        assert hold(payload, max_payload=1.0, adaptation=False) > 10 * learnt


def tool_set(max_payload: float = 1.0):
    model = robot()
    nominal = theta(model)
    lo, hi = model_bounds(model, nominal, 0.5)
    return payload_set(model, nominal, lo, hi, max_payload, 0.5), nominal, (lo, hi)


def test_the_payload_set_holds_every_payload_but_not_an_inertia_without_its_mass():
    pset, nominal, _ = tool_set()
    assert pset.start == 13 * 5                     # platform, 2 wheels, arm links 1..3
    tool = slice(pset.start, pset.start + 13)
    for mass in np.linspace(0.0, 1.0, 11):          # the oracle: Pinocchio's inertia addition
        assert pset.contains(theta(robot(mass))[tool]), mass
    assert not pset.contains(theta(robot(3.0))[tool])     # beyond the limit and its margin
    # the tool body with a 1 kg payload's second moments and inertias, but no payload's mass
    # and first moments: inside the box around the set (what the bounds allowed before), out
    # of the set (its gravity would say 0.12 kg, its inertia about joint 3 3x the truth)
    corner = nominal[tool].copy()
    corner[4:] = theta(robot(1.0))[tool][4:]
    h_lo, h_hi = pset.hull
    assert np.all(corner >= h_lo) and np.all(corner <= h_hi)
    assert not pset.contains(corner)
    lo, hi = payload_bounds(robot(), nominal, *model_bounds(robot(), nominal, 0.5), 1.0, 0.5)
    np.testing.assert_array_equal(lo[tool], h_lo)
    np.testing.assert_array_equal(hi[tool], h_hi)
    assert payload_set(robot(), nominal, lo, hi, 0.0, 0.5) is None


def test_the_projection_is_the_nearest_box_and_leaves_an_estimate_inside_alone():
    pset, nominal, _ = tool_set()
    weight = 1.0 / np.asarray(SHIPPED_RATE)
    h_lo, h_hi = pset.hull
    rng = np.random.default_rng(4)
    outside = 0
    for _ in range(40):
        th = rng.uniform(h_lo, h_hi)
        p = pset.project(th, weight)
        assert pset.contains(p)
        costs = [np.sum(weight * (np.clip(th, lo, hi) - th) ** 2)
                 for lo, hi in zip(pset.lower, pset.upper)]
        assert np.sum(weight * (p - th) ** 2) == pytest.approx(min(costs), rel=1e-12, abs=1e-30)
        if pset.contains(th):
            np.testing.assert_array_equal(p, th)
        else:
            outside += 1
    assert outside > 10                             # the hull is mostly not the set
    inside = theta(robot(0.3))[pset.start:pset.start + 13]
    np.testing.assert_array_equal(pset.project(inside, weight), inside)


def joint_inertia(controller, q) -> np.ndarray:
    """Return the arm's M_jj + J_m as the controller's estimates have it [kg m^2]."""
    z = np.zeros(5)
    g = controller.inverse_dynamics(q, z, z)
    return np.array([controller.inverse_dynamics(q, z, np.eye(5)[j])[j] - g[j]
                     for j in range(2, 5)])


def slow_motion(payload_set_on: bool, seconds: float = 9.0, period: float = 0.015) -> float:
    """
    Move joints 2-3 slowly (0.05 rad/s peak) on the plant with the actuator models.

    The MX-64's stiction and load-dependent gearbox friction, which the controller's actuator
    model does not have, are what the adaptation then meets. Returns the largest ratio of the
    estimated to the true M_jj + J_m over the arm's joints and the run.
    """
    model = robot()
    pset, _, (lo, hi) = tool_set()
    params = resolve('vdc_controller')
    config = ControllerConfig(max_payload=1.0, adaptation_rate=SHIPPED_RATE,
                              actuator_adaptation_rate=params['actuator_adaptation_rate'],
                              friction_eps=params['friction_eps'])
    controller = VdcController(model, gains=config.vdc_gains(), bounds=pset.widen(lo, hi),
                               effort_limits=model.effort_limits,
                               payload=pset if payload_set_on else None)
    truth = build_controller(ControllerConfig(adaptation_enabled=False), model)
    start = np.array([0.0, 0.0, -0.1534, -0.0752, 1.7871])   # the real-time test's re-plan
    rate = np.array([0.0, 0.0, -1.0, -1.0, 1.0]) * 0.05
    plant = ReducedPlant(model, q0=start)
    worst = 0.0
    for k in range(int(seconds / period)):
        t = k * period
        q, qd = plant.state()
        q_d = start + rate * (1.0 - np.cos(0.5 * t)) / 0.5
        tau = controller.update(q, qd, q_d, rate * np.sin(0.5 * t),
                                rate * 0.5 * np.cos(0.5 * t), period)
        plant.step(np.clip(tau, -model.effort_limits, model.effort_limits), period)
        if k % 20 == 0:
            worst = max(worst, float(np.max(joint_inertia(controller, q)
                                            / joint_inertia(truth, q))))
    return worst


def test_in_slow_motion_the_inertia_estimates_stay_what_a_payload_can_make():
    kept = slow_motion(True)
    boxed = slow_motion(False)
    # measured: 2.0 in the set, 3.9 with the box (docs/results.md, the real-time limit cycle)
    assert kept < 2.5 < boxed, (kept, boxed)
