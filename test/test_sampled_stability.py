"""
The sampled-data stability analysis against closed forms and against the nonlinear timed loop.

Closed forms: the zero-order-hold double integrator with state feedback, with and without one
period of command delay, and the first-order velocity loop's boundary k T / m = 2. Oracle: the
growth rate the analysis predicts for an unstable gain set on a random arm equals the one
measured when the real loop-timing model (:class:`TimedLoop`) drives the nonlinear Pinocchio
plant (:class:`ReducedPlant`) with the real controller; on a generated mobile manipulator, with
the real wheel velocity observer in the loop, too.
"""

import math

import numpy as np
import pytest

from urdf_factory import mobile_urdf, serial_arm_urdf, write_urdf
from vdc_mm_control.core.controllers import build_controller, ControllerConfig
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.plant import ReducedPlant
from vdc_mm_control.core.sampled_stability import (analyse, discretise, expm, LoopDelays,
                                                   monodromy, SLIDE_VELOCITY)
from vdc_mm_control.sim.loop_timing import (GroupTiming, LoopTiming, SensorConfig, TimedLoop,
                                            Truth)


def _radius(matrix: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


def test_expm_of_a_rotation_generator_and_a_nilpotent_matrix():
    w = 3.7
    rot = expm(np.array([[0.0, -w], [w, 0.0]]) * 2.0)
    assert rot == pytest.approx(np.array([[math.cos(2 * w), -math.sin(2 * w)],
                                          [math.sin(2 * w), math.cos(2 * w)]]), abs=1e-12)
    assert expm(np.array([[0.0, 5.0], [0.0, 0.0]])) == pytest.approx(
        np.array([[1.0, 5.0], [0.0, 1.0]]), abs=1e-14)


def _double_integrator(m: float, period: float):
    phi = np.array([[1.0, period], [0.0, 1.0]])
    gamma = np.array([[period ** 2 / (2 * m)], [period / m]])
    return phi, gamma


@pytest.mark.parametrize('k, lam', [(0.05, 5.0), (0.4, 20.0), (1.0, 60.0)])
def test_ideal_loop_is_the_closed_form_zoh_double_integrator(k, lam):
    m, h, steps = 0.02, 0.001, 15
    period = h * steps
    phi, gamma = _double_integrator(m, period)
    expected = _radius(phi - gamma @ np.array([[k * lam, k]]))
    mono, cycles = monodromy(np.array([[m]]), np.zeros((1, 1)), np.zeros((1, 1)),
                             np.array([[-k * lam]]), np.array([[-k]]),
                             LoopDelays.ideal(h, steps, 1))
    assert cycles == 1
    assert _radius(mono) == pytest.approx(expected, rel=1e-9)


def test_one_period_of_command_delay_is_the_closed_form_augmented_loop():
    m, h, steps, k, lam = 0.02, 0.001, 10, 0.3, 10.0
    phi, gamma = _double_integrator(m, h * steps)
    gain = np.array([[k * lam, k]])
    # x_{k+1} = phi x_k + gamma c_{k-1},  c_k = -gain x_k
    augmented = np.block([[phi, gamma], [-gain, np.zeros((1, 1))]])
    delays = LoopDelays(h, steps, (1,), (0,), (steps,), False)
    mono, _ = monodromy(np.array([[m]]), np.zeros((1, 1)), np.zeros((1, 1)),
                        np.array([[-k * lam]]), np.array([[-k]]), delays)
    assert _radius(mono) == pytest.approx(_radius(augmented), rel=1e-9)


def test_one_period_old_state_is_the_closed_form_augmented_loop():
    m, h, steps, k, lam = 0.02, 0.001, 10, 0.3, 10.0
    phi, gamma = _double_integrator(m, h * steps)
    gain = np.array([[k * lam, k]])
    # x_{k+1} = phi x_k - gamma gain x_{k-1}
    augmented = np.block([[phi, -gamma @ gain], [np.eye(2), np.zeros((2, 2))]])
    delays = LoopDelays(h, steps, (steps,), (steps,), (0,), False)
    mono, _ = monodromy(np.array([[m]]), np.zeros((1, 1)), np.zeros((1, 1)),
                        np.array([[-k * lam]]), np.array([[-k]]), delays)
    assert _radius(mono) == pytest.approx(_radius(augmented), rel=1e-9)


@pytest.mark.parametrize('ratio, stable', [(1.9, True), (2.1, False)])
def test_velocity_loop_boundary_is_k_t_over_m_of_two(ratio, stable):
    m, h, steps = 0.01, 0.001, 15
    k = ratio * m / (h * steps)
    mono, _ = monodromy(np.array([[m]]), np.zeros((1, 1)), np.zeros((1, 1)),
                        np.zeros((1, 1)), np.array([[-k]]), LoopDelays.ideal(h, steps, 1))
    values = np.linalg.eigvals(mono)
    # the velocity mode is 1 - k T / m; the position (no position feedback) stays at 1
    velocity_mode = values[np.argmin(np.abs(values - (1.0 - ratio)))]
    assert velocity_mode == pytest.approx(1.0 - ratio, abs=1e-9)
    assert (abs(velocity_mode) < 1.0) == stable


def test_exact_discretisation_of_a_damped_oscillator():
    a = np.array([[0.0, 1.0], [-40.0, -3.0]])
    b = np.array([[0.0], [2.0]])
    phi, gamma = discretise(a, b, 0.01)
    # fine explicit integration of the same system with the input held
    x = np.zeros((2, 3))
    x[:, :2] = np.eye(2)
    u = np.array([0.0, 0.0, 1.0])
    for _ in range(100000):
        x = x + 1e-7 * (a @ x + b * u)
    assert np.hstack([phi, gamma]) == pytest.approx(x, abs=1e-5)


@pytest.fixture(scope='module')
def arm():
    path = write_urdf(serial_arm_urdf(n=3, seed=11, axes=('z', 'y', 'y'), zero_mass=(),
                                      non_dh=True, dynamics=True))
    return RobotModel.from_urdf(path, base='fixed', wheel_joints=[],
                                arm_joints=['arm_joint_1', 'arm_joint_2', 'arm_joint_3'],
                                ee_frame='ee_link')


def test_pd_linearisation_is_minus_its_gains(arm):
    kp, kd = [3.0, 2.0, 1.0], [0.1, 0.2, 0.3]
    ctrl = build_controller(ControllerConfig(controller_type='pd', pd_kp=kp, pd_kd=kd,
                                             pd_gravity_compensation=False), arm)
    res = analyse(arm, ctrl.update, LoopDelays.ideal(0.001, 10, 3), [0.1, 0.4, -0.5])
    assert res.kq == pytest.approx(-np.diag(kp), abs=1e-6)
    assert res.kv == pytest.approx(-np.diag(kd), abs=1e-6)


class _Physics:
    """The Pinocchio plant as the timed loop's physics."""

    def __init__(self, plant: ReducedPlant) -> None:
        self.plant = plant
        self.dt = plant.dt

    def physics_step(self, efforts):
        self.plant.step(efforts, self.dt)
        return list(efforts)

    def joints(self):
        return self.plant.state()

    def truth(self):
        q, qd = self.plant.state()
        return Truth(position=q, velocity=qd)


def _run(model, ctrl, q0, timing, period, duration, kick):
    """Slide every joint at SLIDE_VELOCITY from q0 + kick; return (times, true positions)."""
    n = model.n_joints
    v0 = np.full(n, SLIDE_VELOCITY)
    plant = ReducedPlant(model, q0=np.asarray(q0) + kick, qd0=v0, dt=0.001)
    loop = TimedLoop(_Physics(plant), model.joint_names, 0, period, timing=timing,
                     sensor_config=SensorConfig(quantize_sensors=False))
    times, positions = [], []
    state = loop.state()
    while state.time < duration - 1e-9:
        t = state.time
        tau = ctrl.update(state.position + v0 * (t - state.sample_times['arm']),
                          state.velocity, np.asarray(q0) + v0 * t, v0, np.zeros(n), period)
        state = loop.step(tau)
        times.append(state.time)
        positions.append(plant.state()[0])
    return np.array(times), np.array(positions)


def _measured_rate(model, ctrl, q0, timing, period, duration, kick=1e-6):
    """
    Return (growth rate of a kick [1/s], its size over time).

    The kick's response is the difference between a kicked and an unkicked run (what the
    linearisation describes, without the unkicked run's own small tracking error); the rate is
    fitted to its envelope, the largest value in each 0.1 s window (a few periods of the mode).
    """
    times, base = _run(model, ctrl, q0, timing, period, duration, 0.0)
    _, kicked = _run(model, ctrl, q0, timing, period, duration, kick)
    size = np.linalg.norm(kicked - base, axis=1)
    edges = np.arange(duration / 3, duration + 1e-9, 0.1)
    peaks = []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (times >= a) & (times < b)
        k = int(np.argmax(size[sel]))
        peaks.append((times[sel][k], size[sel][k]))
    t_peak, e_peak = np.array(peaks).T
    return np.polyfit(t_peak, np.log(e_peak), 1)[0], size


def test_predicted_growth_rate_matches_the_nonlinear_timed_loop(arm):
    q0 = [0.2, 0.5, -0.7]
    period, h = 0.015, 0.001
    timing = LoopTiming(wheel=GroupTiming(0.01), arm=GroupTiming(0.005, 0.002, 0.002))
    steps = timing.steps(h)
    delays = LoopDelays.of_groups(h, 15, 0, 3, steps['wheel'], steps['arm'], predict=True)
    mred, _ = arm.reduced_dynamics(np.array(q0), np.zeros(3))
    # k_a T / m_eff = 1.5 with m_eff = 1 / (M^-1)_jj: a 20 Hz mode growing at ~11 1/s
    ka = list(1.5 / np.diag(np.linalg.inv(mred)) / period)
    cfg = ControllerConfig(adaptation_enabled=False, lam=[3.0] * 3, actuator_gain=ka,
                           body_gain=[0.0], platform_gain=[0.0])
    # friction_eps 0.05 rad/s (the first version's), not the shipped 0.3: the loop is unstable,
    # so the unkicked run leaves the slide too, and where it runs on the Coulomb column's tanh
    # changes the kick's growth (measured 10.4 with 0.3, 13.1 with 0.01 against the predicted
    # 11.3). With 0.05 the nonlinear loop stays within 1 % of the linear prediction.
    from dataclasses import replace
    from vdc_mm_control.core.vdc import VdcController
    ctrl = VdcController(arm, gains=replace(cfg.vdc_gains(), friction_eps=0.05),
                         adaptation_enabled=False)
    predicted = analyse(arm, ctrl.update, delays, q0)
    assert not predicted.stable and predicted.rate > 5.0
    measured, errors = _measured_rate(arm, ctrl, q0, timing, period, duration=0.6)
    assert errors[-1] > 10 * errors[0]
    assert measured == pytest.approx(predicted.rate, rel=0.05)


def test_predicted_stable_loop_settles_in_the_nonlinear_timed_loop(arm):
    q0 = [0.2, 0.5, -0.7]
    period, h = 0.015, 0.001
    timing = LoopTiming(wheel=GroupTiming(0.01), arm=GroupTiming(0.005, 0.002, 0.002))
    steps = timing.steps(h)
    delays = LoopDelays.of_groups(h, 15, 0, 3, steps['wheel'], steps['arm'], predict=True)
    ctrl = build_controller(ControllerConfig(adaptation_enabled=False), arm)
    predicted = analyse(arm, ctrl.update, delays, q0)
    assert predicted.stable
    measured, errors = _measured_rate(arm, ctrl, q0, timing, period, duration=1.5)
    assert errors[-1] < 0.5 * errors[0]
    assert measured < 0.0


def test_the_coulomb_column_is_stable_at_rest_with_the_robots_latencies():
    """
    At a standstill of qd_r the Coulomb column's slope f_c / eps is a position gain.

    With eps = 0.05 rad/s (the first version) the package robot's arm had a 9-11 Hz mode at
    rest that the robot's loop latencies make unstable: the oscillation test_realtime_safety
    caught in real time. The slide linearisation (tanh saturated) cannot see it; at rest
    (slide 0) the shipped eps must be stable, at the adaptation's upper bound of f_c too.
    """
    from dataclasses import replace
    from vdc_mm_control.core.gains import DEFAULT_GAINS
    from vdc_mm_control.core.vdc import VdcController
    from vdc_mm_control.resources import default_urdf
    model = RobotModel.from_urdf(default_urdf(), actuators='auto')
    steps = LoopTiming.robot().steps(0.001)
    delays = LoopDelays.of_groups(0.001, 15, model.n_wheels, model.n_joints, steps['wheel'],
                                  steps['arm'])
    postures = ([0.0, 0.0, 0.0, 0.4, 1.73], [0.0, 0.0, -0.15, -0.2, 1.95])

    def worst(eps, coulomb_scale=1.0):
        ctrl = VdcController(model, gains=replace(DEFAULT_GAINS, friction_eps=eps),
                             adaptation_enabled=False)
        ctrl.scale_estimates('/f_c', coulomb_scale)
        return max((analyse(model, ctrl.update, delays, q, slide=0.0) for q in postures),
                   key=lambda r: r.radius)

    old = worst(0.05)
    assert not old.stable and 7.0 < old.frequency < 13.0
    assert model.joint_names[old.joint].startswith('arm_joint')
    assert worst(DEFAULT_GAINS.friction_eps).stable
    assert worst(DEFAULT_GAINS.friction_eps, coulomb_scale=1.5).stable


def _run_mobile(model, ctrl, observer, q0, timing, period, duration, kick):
    """
    Run the node's loop on a mobile robot: wheel velocities from ``observer`` (or sampled).

    Every joint slides at SLIDE_VELOCITY from q0 + kick (the platform rolls); each joint's
    sample is carried to the control instant with its sampled velocity, the wheels' rates by the
    observer's model, as the ControlLoop does (predict_states). Returns (times, true joint
    positions).
    """
    n, nw = model.n_joints, model.n_wheels
    v0 = np.full(n, SLIDE_VELOCITY)
    plant = ReducedPlant(model, q0=np.asarray(q0) + kick, qd0=v0, dt=0.001,
                         ideal_actuators=True)
    loop = TimedLoop(_Physics(plant), model.joint_names, nw, period, timing=timing,
                     sensor_config=SensorConfig(quantize_sensors=False), odometry=model.drive)
    if observer is not None:
        observer.reset()
    times, positions, fused = [], [], None
    state = loop.state()
    while state.time < duration - 1e-9:
        t, st = state.time, state.sample_times
        vel = np.array(state.velocity, dtype=float)
        if observer is not None:
            if st['wheel'] != fused:
                for j in range(nw):
                    observer.update(j, st['wheel'], state.position[j], state.velocity[j])
                fused = st['wheel']
            vel[:nw] = [observer.estimate(j)[1] for j in range(nw)]
        age = np.array([t - st['wheel']] * nw + [t - st['arm']] * (n - nw))
        pos = np.asarray(state.position) + vel * age
        if observer is not None:
            vel[:nw] = [observer.predict(j, t) for j in range(nw)]
        tau = ctrl.update(pos, vel, np.asarray(q0) + v0 * t, v0, np.zeros(n), period)
        if observer is not None:
            observer.command(t, tau[:nw])
        state = loop.step(tau)
        times.append(state.time)
        positions.append(plant.state()[0])
    return np.array(times), np.array(positions)


def test_the_wheel_velocity_observer_in_the_analysis_matches_the_timed_loop(tmp_path):
    from vdc_mm_control.control.factory import wheel_observer
    from vdc_mm_control.params import resolve
    model = RobotModel.from_urdf(write_urdf(mobile_urdf(seed=4), str(tmp_path)),
                                 wheel_joints=['wheel_right_joint', 'wheel_left_joint'],
                                 arm_joints=['arm_joint_1', 'arm_joint_2', 'arm_joint_3'],
                                 ee_frame='arm_ee_link')
    q0 = [0.0, 0.0, 0.3, 0.5, -0.6]
    period, h = 0.015, 0.001
    timing = LoopTiming.robot()
    steps = timing.steps(h)
    delays = LoopDelays.of_groups(h, 15, 2, 5, steps['wheel'], steps['arm'])
    ctrl = build_controller(ControllerConfig(adaptation_enabled=False), model)
    observer = wheel_observer(dict(resolve('vdc_controller', []),
                                   wheel_velocity_bandwidth=15.0), model)
    with_observer = analyse(model, ctrl.update, delays, q0, observer=observer)
    sampled = analyse(model, ctrl.update, delays, q0)
    # the observer adds a slow mode that the sampled loop does not have
    assert with_observer.stable and with_observer.rate > 1.3 * sampled.rate

    def run(kick):
        return _run_mobile(model, ctrl, observer, q0, timing, period, 2.0, kick)

    times, base = run(0.0)
    _, kicked = run(1e-6)
    size = np.linalg.norm(kicked - base, axis=1)
    late = times > 2.0 / 3
    measured = np.polyfit(times[late], np.log(size[late]), 1)[0]
    assert size[-1] < 0.05 * size[0]
    assert measured == pytest.approx(with_observer.rate, rel=0.1), (measured, with_observer.rate)
