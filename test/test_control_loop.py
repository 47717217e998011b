"""The ROS-free control loop: hold, blending, staleness, e-stop, restarts, frozen adaptation."""

import math

import numpy as np
import pytest

from vdc_mm_control.control.loop import ControlLoop, LoopSettings, Mode
from vdc_mm_control.control.reference import (BlendSettings, quintic_to_rest,
                                              TrajectoryReference)
from vdc_mm_control.core.baselines import reduced_dynamics
from vdc_mm_control.core.controllers import build_controller, ControllerConfig
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.errors import MessageError
from vdc_mm_control.planning.joint_trajectory import JointTrajectorySampler
from vdc_mm_control.resources import default_urdf

Q0 = np.array([0.3, -0.2, -0.14, -0.04, 1.2])
T = 0.015


@pytest.fixture(scope='module')
def model():
    return RobotModel.from_urdf(default_urdf())


def make_loop(model, hold=True, blend_time=1.0, blend_velocity=0.5, **settings):
    log = []
    ctrl = build_controller(ControllerConfig(max_payload=0.0), model)
    loop = ControlLoop(model.joint_names, model.n_wheels, ctrl, model.effort_limits,
                       model.position_lower, model.position_upper, model.velocity_limits,
                       LoopSettings(control_period=T, hold_before_trajectory=hold,
                                    blend=BlendSettings(blend_time, blend_velocity), **settings),
                       log=lambda level, msg: log.append((level, msg)))
    return loop, log


def feed(loop, t, q=Q0, qd=None, wall=None, names=None):
    qd = np.zeros(len(q)) if qd is None else qd
    loop.set_joint_state(names or loop.names, q, qd, [], t, t if wall is None else wall)


def gravity(model, q):
    """Pinocchio's gravity torque reduced through the wheel kinematics (the oracle)."""
    _, h = reduced_dynamics(model, model.pin_model.createData(), np.asarray(q), np.zeros(5))
    return h


def ramp(q0, rate, duration=4.0, n=41):
    """Knots of q0 + rate t (positions, velocities, accelerations)."""
    t = np.linspace(0.0, duration, n)
    pos = q0[None, :] + t[:, None] * rate[None, :]
    return t, pos, np.tile(rate, (n, 1)), np.zeros_like(pos)


def test_holds_with_gravity_compensation_before_a_trajectory(model):
    loop, log = make_loop(model)
    res = loop.step(0.0, 0.0)
    assert res.mode == Mode.WAITING and res.publish and not np.any(res.efforts)
    feed(loop, 0.0)
    res = loop.step(0.0, 0.0)
    assert res.mode == Mode.HOLD
    g = gravity(model, Q0)
    assert np.allclose(res.efforts[2:], g[2:], atol=1e-9)   # desired = measured at rest
    assert np.all(res.efforts[:2] == 0.0)                    # wheels: zero effort
    theta = loop.controller.parameter_vector
    for k in range(1, 30):          # sagging by 0.05 rad: the hold pulls back, nothing adapts
        feed(loop, k * T, q=Q0 + np.array([0, 0, 0, 0.05, -0.05]))
        res = loop.step(k * T, k * T)
    assert res.mode == Mode.HOLD and res.adaptation_frozen == 'holding'
    assert res.efforts[3] < g[3] - 1e-3 and res.efforts[4] > g[4] + 1e-3
    assert np.array_equal(loop.controller.parameter_vector, theta)
    assert any('holding' in msg for _, msg in log)


def test_lockstep_waits_silently_without_a_trajectory(model):
    loop, _ = make_loop(model, hold=False)
    feed(loop, 0.0)
    res = loop.step(0.0, 0.0)
    assert res.mode == Mode.WAITING and not res.publish


def test_quintic_to_rest_meets_its_boundary_conditions():
    d0, v0, a0, dur = np.array([0.4, -1.0]), np.array([0.3, 2.0]), np.array([-5.0, 1.0]), 1.7
    p, v, a = quintic_to_rest(d0, v0, a0, dur, 0.0)
    assert np.allclose(p, d0) and np.allclose(v, v0) and np.allclose(a, a0)
    for t in (dur, dur + 1.0):
        p, v, a = quintic_to_rest(d0, v0, a0, dur, t)
        assert not np.any(p) and not np.any(v) and not np.any(a)
    h = 1e-5
    for t in (0.2, 0.9, 1.5):        # p' and p'' are the derivatives of p (central differences)
        pm, vm, _ = quintic_to_rest(d0, v0, a0, dur, t - h)
        pp, vp, _ = quintic_to_rest(d0, v0, a0, dur, t + h)
        _, v, a = quintic_to_rest(d0, v0, a0, dur, t)
        assert np.allclose((pp - pm) / (2 * h), v, atol=1e-6)
        assert np.allclose((vp - vm) / (2 * h), a, atol=1e-5)


def test_a_trajectory_far_from_the_measured_state_is_blended_in(model):
    loop, _ = make_loop(model, blend_velocity=0.5, blend_time=0.5)
    feed(loop, 0.0)
    loop.step(0.0, 0.0)                                      # hold
    start = Q0 + np.array([1.0, -1.0, 0.6, -0.8, 0.5])       # 0.8 rad away on the arm
    rate = np.array([2.0, 2.0, 0.1, 0.0, -0.1])
    loop.set_trajectory(model.joint_names, *ramp(start, rate), stamp=0.0)
    feed(loop, T)
    res = loop.step(T, T)
    ref = loop.reference
    assert isinstance(ref, TrajectoryReference) and res.mode == Mode.TRACKING
    assert np.allclose(res.q_d[2:], Q0[2:], atol=1e-12)      # no step: the hold pose
    assert np.allclose(res.qd_d[2:], 0.0, atol=1e-12)
    assert math.isclose(ref.duration, 1.875 * 0.8 / 0.5)     # limited by blend_velocity
    ts = np.arange(T, T + ref.duration, 0.005)
    samples = [ref.sample(t) for t in ts]
    blend_speed = np.array([s[1][2:] - rate[2:] for s in samples])
    assert np.max(np.abs(blend_speed)) <= 0.5 * (1 + 1e-9)
    # after the blend: the arm on the trajectory; the wheels shifted by their start offset
    q, v, _ = ref.sample(T + ref.duration + 0.1)
    t_rel = ref.duration + 0.1                               # stamp 0: it started at t = T
    assert np.allclose(q[2:], start[2:] + rate[2:] * t_rel, atol=1e-12)
    assert np.allclose(q[:2] - (start[:2] + rate[:2] * t_rel), Q0[:2] - start[:2]
                       + 0.5 * (0.0 - rate[:2]) * ref.duration, atol=1e-12)
    assert np.allclose(v, rate, atol=1e-12)


def test_a_new_trajectory_mid_motion_continues_the_reference(model):
    loop, _ = make_loop(model)
    feed(loop, 0.0)
    loop.step(0.0, 0.0)
    rate = np.array([1.0, 1.0, 0.2, -0.1, 0.1])
    loop.set_trajectory(model.joint_names, *ramp(Q0, rate), stamp=0.0)
    feed(loop, T)
    loop.step(T, T)
    t = 40 * T
    before = loop.reference.sample(t)
    loop.set_trajectory(model.joint_names, *ramp(Q0 + 0.3, -rate), stamp=0.0)
    feed(loop, t)
    loop.step(t, t)
    after = loop.reference.sample(t)
    for a, b in zip(before, after):
        assert np.allclose(a, b, atol=1e-12)


def test_stale_states_by_stamp_wall_clock_and_future_stamps(model):
    """Stale: zero wheel effort, the arm at Pinocchio's gravity of its pose when it went stale."""
    loop, log = make_loop(model, input_timeout=0.1, future_tolerance=0.02)
    feed(loop, 0.0)
    assert loop.step(0.0, 0.0).mode == Mode.HOLD
    res = loop.step(0.5, 0.05)                              # stamps 0.5 s old
    assert res.mode == Mode.STALE and 'old' in res.reason and res.publish
    assert np.all(res.efforts[:2] == 0.0)
    assert np.allclose(res.efforts[2:], gravity(model, Q0)[2:], atol=1e-9)
    q1 = Q0 + np.array([0.0, 0.0, 0.3, -0.4, 0.2])
    feed(loop, 1.0, q=q1, wall=1.0)
    assert loop.step(1.0, 1.0).mode == Mode.HOLD
    res = loop.step(1.01, 1.5)                              # dead source, clock still running
    assert res.mode == Mode.STALE and 'wall clock' in res.reason
    assert np.allclose(res.efforts[2:], gravity(model, q1)[2:], atol=1e-9)
    feed(loop, 1.02, q=Q0, wall=1.51)                       # a late state, still stale
    res = loop.step(1.6, 1.6)
    assert res.mode == Mode.STALE                            # the hold stays where it began
    assert np.allclose(res.efforts[2:], gravity(model, q1)[2:], atol=1e-9)
    assert sum('held against gravity' in msg for _, msg in log) == 2   # once per stale spell
    loop.set_estop(True)                                    # e-stop while stale: nothing at all
    res = loop.step(1.7, 1.7)
    assert res.mode == Mode.STALE and 'emergency stop' in res.reason
    assert not np.any(res.efforts)
    loop.set_estop(False)
    feed(loop, 4.0, wall=2.0)                               # stamped 2 s in the future
    res = loop.step(2.0, 2.0)
    assert res.mode == Mode.STALE and 'future' in res.reason and np.all(res.efforts[:2] == 0.0)
    assert np.allclose(res.efforts[2:], gravity(model, q1)[2:], atol=1e-9)


def test_stale_without_a_static_torque_is_zero_effort(model):
    """A controller that cannot say what holds the arm (no static_torque) gets zero effort."""
    class Pd:
        def update(self, q, qd, q_d, qd_d, qdd_d, dt):
            return 10.0 * (np.asarray(q_d) - q)
    loop = ControlLoop(model.joint_names, model.n_wheels, Pd(), model.effort_limits,
                       model.position_lower, model.position_upper, model.velocity_limits,
                       LoopSettings(control_period=T, input_timeout=0.1))
    feed(loop, 0.0)
    assert loop.step(0.0, 0.0).mode == Mode.HOLD
    res = loop.step(0.5, 0.5)
    assert res.mode == Mode.STALE and not np.any(res.efforts)


def test_stale_before_every_joint_was_received_holds_at_the_first_complete_pose(model):
    """The watchdog's stop with a joint never received: zero effort, then the hold at the pose."""
    loop, log = make_loop(model, input_timeout=0.1)
    feed(loop, 0.0, q=Q0[2:], names=model.joint_names[2:])     # the arm only, no wheels yet
    tau = loop.stop_for_stale_inputs('no control step for 0.2 s')
    assert loop.mode == Mode.STALE and 'incomplete' in loop.reason and not np.any(tau)
    q1 = Q0 + np.array([0.0, 0.0, 0.2, -0.3, 0.1])
    feed(loop, 0.01, q=q1)                                     # every joint now
    tau = loop.stop_for_stale_inputs('no control step for 0.3 s')
    assert np.all(tau[:2] == 0.0)
    assert np.allclose(tau[2:], gravity(model, q1)[2:], atol=1e-9)
    assert sum('held against gravity' in msg for _, msg in log) == 1


def test_stale_wheels_hold_the_arm_and_recovery_holds(model):
    loop, log = make_loop(model, input_timeout=0.1)
    feed(loop, 0.0)
    loop.step(0.0, 0.0)
    loop.set_trajectory(model.joint_names, *ramp(Q0, np.full(5, 0.1)), stamp=0.0)
    for k in range(1, 5):
        feed(loop, k * T)
        assert loop.step(k * T, k * T).mode == Mode.TRACKING
    arm = model.joint_names[2:]
    for k in range(5, 30):                                  # only the arm keeps coming
        feed(loop, k * T, q=Q0[2:], qd=np.zeros(3), names=arm)
        res = loop.step(k * T, k * T)
    assert res.mode == Mode.HOLD and np.all(res.efforts[:2] == 0.0) and np.any(res.efforts[2:])
    assert any('wheel states' in msg for _, msg in log)
    for k in range(30, 35):                                 # wheels back: still holding
        feed(loop, k * T)
        res = loop.step(k * T, k * T)
    assert res.mode == Mode.HOLD


def test_estop_release_holds_and_refuses_trajectories_meanwhile(model):
    loop, _ = make_loop(model)
    feed(loop, 0.0)
    loop.step(0.0, 0.0)
    loop.set_trajectory(model.joint_names, *ramp(Q0, np.full(5, 0.1)), stamp=0.0)
    feed(loop, T)
    assert loop.step(T, T).mode == Mode.TRACKING
    loop.set_estop(True)
    feed(loop, 2 * T)
    res = loop.step(2 * T, 2 * T)
    assert res.mode == Mode.ESTOP and not np.any(res.efforts) and res.publish
    with pytest.raises(MessageError, match='emergency stop'):
        loop.set_trajectory(model.joint_names, *ramp(Q0, np.full(5, 0.1)), stamp=0.0)
    loop.set_estop(False)
    q_now = Q0 + np.array([0.0, 0.0, 0.02, 0.03, -0.02])
    feed(loop, 3 * T, q=q_now)
    res = loop.step(3 * T, 3 * T)
    assert res.mode == Mode.HOLD and np.allclose(res.q_d[2:], q_now[2:])
    loop.set_enabled(False)
    assert loop.step(4 * T, 4 * T).mode == Mode.DISABLED
    loop.set_enabled(True)
    feed(loop, 5 * T)
    assert loop.step(5 * T, 5 * T).mode == Mode.HOLD


def running_loop(model):
    """Return a loop with five states from t = 10 s on and a trajectory accepted (pending)."""
    loop, log = make_loop(model)
    for k in range(5):
        feed(loop, 10.0 + k * T)
        loop.step(10.0 + k * T, k * T)
    loop.set_trajectory(model.joint_names, *ramp(Q0, np.full(5, 0.1)), stamp=10.0)
    return loop, log


def test_a_source_restart_starts_over(model):
    loop, log = running_loop(model)
    feed(loop, 0.0, wall=1.0)                               # the simulation restarted
    assert loop.restarts == 1 and loop.pending is None
    res = loop.step(0.0, 1.0)
    assert res.mode == Mode.HOLD
    assert any('went back in time' in msg for _, msg in log)


def test_the_clock_going_back_starts_over(model):
    """A restarted simulation's clock: the old states are not judged on the new time line."""
    loop, log = running_loop(model)
    loop.step(loop.states.stamp.max() + 0.5, 5.0)           # stale: the arm's static hold
    assert loop.mode == Mode.STALE
    loop.clock_went_back(9.0)
    assert loop.restarts == 1 and loop.pending is None and not loop.states.complete()
    res = loop.step(1.0, 5.1)                               # no state on the new time line yet
    assert res.mode == Mode.WAITING and not np.any(res.efforts)
    assert any('went back in time' in msg for _, msg in log)
    feed(loop, 1.0, wall=5.1)
    assert loop.step(1.0, 5.1).mode == Mode.HOLD             # then held, as after any restart


def test_a_malformed_state_from_the_past_is_refused_without_a_restart(model):
    """Bad input loses nothing: a refused sample does not restart the loop first."""
    loop, log = running_loop(model)
    stamps = loop.states.stamp.copy()
    with pytest.raises(MessageError, match='non-finite'):
        feed(loop, 0.0, q=np.where(np.arange(5) == 3, np.nan, Q0), wall=1.0)
    assert loop.restarts == 0 and loop.pending is not None
    assert np.array_equal(loop.states.stamp, stamps)
    assert not any('went back in time' in msg for _, msg in log)
    feed(loop, 0.0, wall=1.0)                               # the same, well formed: a restart
    assert loop.restarts == 1 and loop.pending is None


@pytest.mark.parametrize('change, match', [
    (lambda n, t, p, v, a: (n[:4] + [n[0]], t, p, v, a), 'listed twice'),
    (lambda n, t, p, v, a: (n, t, np.where(np.arange(5) == 2, 1e308, p), v, a), 'beyond'),
    (lambda n, t, p, v, a: (n, t, p, v * np.nan, a), 'non-finite'),
    (lambda n, t, p, v, a: (n, t[::-1], p, v, a), 'increasing'),
    (lambda n, t, p, v, a: (n, t, p + np.array([0, 0, 0, 3.0, 0]), v, a), 'limits'),
    (lambda n, t, p, v, a: (n, t, p, v + np.array([0, 0, 50.0, 0, 0]), a), 'velocity'),
    (lambda n, t, p, v, a: (n[:4] + ['bogus'], t, p, v, a), 'unknown'),
])
def test_bad_trajectories_are_refused_naming_why(model, change, match):
    loop, _ = make_loop(model)
    feed(loop, 0.0)
    loop.step(0.0, 0.0)
    args = change(list(model.joint_names), *ramp(Q0, np.full(5, 0.1)))
    with pytest.raises(MessageError, match=match):
        loop.set_trajectory(*args, stamp=0.0)
    assert loop.pending is None and loop.step(T, T).mode in (Mode.HOLD, Mode.STALE)


def test_adaptation_frozen_at_a_joint_limit_and_learning_otherwise(model):
    loop, _ = make_loop(model, limit_margin=0.02)
    q = Q0.copy()
    q[4] = model.position_upper[4] - 0.01                    # arm_joint_3 at its limit
    feed(loop, 0.0, q=q)
    loop.step(0.0, 0.0)
    pos = np.tile(q, (2, 1))
    loop.set_trajectory(model.joint_names, [0.0, 5.0], pos, np.zeros_like(pos),
                        np.zeros_like(pos), stamp=0.0)
    theta = loop.controller.parameter_vector
    for k in range(1, 20):
        feed(loop, k * T, q=q + 0.01 * np.sin(k) * np.array([1, 1, 1, 1, 0]))
        res = loop.step(k * T, k * T)
    assert res.mode == Mode.TRACKING and 'arm_joint_3' in res.adaptation_frozen
    assert np.array_equal(loop.controller.parameter_vector, theta)
    loop2, _ = make_loop(model)
    feed(loop2, 0.0)
    loop2.step(0.0, 0.0)
    loop2.set_trajectory(model.joint_names, *ramp(Q0, np.full(5, 0.2)), stamp=0.0)
    theta = loop2.controller.parameter_vector
    for k in range(1, 20):
        feed(loop2, k * T, q=Q0 + 0.01 * k)
        res = loop2.step(k * T, k * T)
    assert res.adaptation_frozen == '' and not np.array_equal(
        loop2.controller.parameter_vector, theta)
    lo, hi = loop2.controller.lower, loop2.controller.upper
    assert np.all(loop2.controller.parameter_vector >= lo)
    assert np.all(loop2.controller.parameter_vector <= hi)


def test_reference_sampler_shape(model):
    sampler = JointTrajectorySampler(*ramp(Q0, np.zeros(5))[:2])
    ref = TrajectoryReference(sampler, 0.0, 0.0, (Q0, np.zeros(5), np.zeros(5)), 2,
                              BlendSettings())
    assert ref.duration == 0.0 and np.allclose(ref.sample(1.0)[0], Q0)


def test_samples_are_carried_to_the_loop_time_with_their_velocity(model):
    qd = np.array([2.0, -1.0, 0.5, 0.3, -0.2])
    out = {}
    for predict in (True, False):
        loop, _ = make_loop(model, predict_states=predict, input_timeout=0.1)
        loop.set_joint_state(model.joint_names[:2], Q0[:2], qd[:2], [], 0.990, 1.0)  # 10 ms
        loop.set_joint_state(model.joint_names[2:], Q0[2:], qd[2:], [], 0.998, 1.0)  # 2 ms
        out[predict] = loop.step(1.0, 1.0)
    ages = np.array([0.010, 0.010, 0.002, 0.002, 0.002])
    np.testing.assert_allclose(out[True].q, Q0 + qd * ages, atol=1e-15)
    np.testing.assert_array_equal(out[False].q, Q0)
    np.testing.assert_array_equal(out[True].qd, qd)


def test_samples_are_never_carried_backwards_nor_beyond_one_period(model):
    """A sample newer than the loop's clock is used as it is; an old one is carried T at most."""
    qd = np.array([2.0, -1.0, 0.5, 0.3, -0.2])
    loop, _ = make_loop(model, predict_states=True, input_timeout=0.1)
    loop.set_joint_state(model.joint_names[:2], Q0[:2], qd[:2], [], 0.950, 1.0)  # 50 ms old
    loop.set_joint_state(model.joint_names[2:], Q0[2:], qd[2:], [], 1.010, 1.0)  # 10 ms ahead
    res = loop.step(1.0, 1.0)
    np.testing.assert_allclose(res.q[:2], Q0[:2] + qd[:2] * T, atol=1e-15)
    np.testing.assert_array_equal(res.q[2:], Q0[2:])


def test_lockstep_loop_ignores_the_wall_clock(model):
    """on_state: the stamps alone judge staleness (a paused process changes nothing)."""
    loop, _ = make_loop(model, input_timeout=0.1, wall_clock_staleness=False)
    feed(loop, 1.0, wall=1.0)
    assert loop.step(1.0, 1.0).mode == Mode.HOLD
    assert loop.step(1.01, 100.0).mode == Mode.HOLD          # 99 s of wall time: not stale
    assert loop.step(1.5, 1.0).mode == Mode.STALE            # the stamps still count


def test_factory_judges_by_wall_clock_only_in_timer_mode():
    from vdc_mm_control.control.factory import loop_settings
    from vdc_mm_control.params.resolver import resolve
    values = resolve('vdc_controller')
    assert loop_settings(dict(values, control_mode='timer')).wall_clock_staleness
    assert not loop_settings(dict(values, control_mode='on_state')).wall_clock_staleness


def test_live_settings_reach_the_world_correction_and_the_wheel_observer():
    """What the node does on a live parameter change: loop.settings = loop_settings(values)."""
    from vdc_mm_control.control.factory import build_loop, loop_settings
    from vdc_mm_control.params.resolver import resolve
    values = resolve('vdc_controller')
    loop = build_loop(values).loop
    assert loop.world.settings.enabled and loop.wheel_observer.max_gap == values['input_timeout']
    names = loop.names
    feed(loop, 1.0, names=names)
    feed(loop, 1.04, q=Q0 + 0.001, qd=np.full(5, 0.3), names=names)
    assert loop.states.velocity[0] != 0.3                 # 40 ms apart: the observer's estimate
    live = dict(values, input_timeout=0.03, world_correction=False, world_gains=[1.0, 5.0, 2.0],
                world_filter_time=0.5)
    loop.settings = loop_settings(live)
    world = loop.world.settings
    assert (world.enabled, world.k_x, world.k_y, world.k_theta, world.filter_time) == (
        False, 1.0, 5.0, 2.0, 0.5)
    assert loop.wheel_observer.max_gap == 0.03
    feed(loop, 1.08, q=Q0 + 0.002, qd=np.full(5, 0.7), names=names)
    assert loop.states.velocity[0] == 0.7                 # 40 ms > the new gap: started over


def test_friction_eps_reaches_the_vdc_column_and_the_wheel_observer():
    from vdc_mm_control.control.factory import build_loop
    from vdc_mm_control.core.gains import VdcGains
    from vdc_mm_control.params.resolver import resolve
    values = resolve('vdc_controller')
    assert values['friction_eps'] == VdcGains().friction_eps     # the spec's default
    for eps in (values['friction_eps'], 0.6):
        loop = build_loop(dict(values, friction_eps=eps)).loop
        assert loop.controller.gains.friction_eps == eps
        assert loop.wheel_observer.friction_eps == eps
    seed = build_loop(dict(values, gain_set='seed', friction_eps=0.45)).loop
    assert seed.controller.gains.friction_eps == 0.45
    # the column itself: at qd_r = eps (qd = 0) the adaptation's Coulomb entry is
    # tanh(qd_r / eps) (qd_r - qd) = tanh(1) eps
    for eps in (0.3, 0.6):
        ctrl = build_loop(dict(values, friction_eps=eps)).loop.controller
        q = np.array([0.0, 0.0, 0.0, 0.4, 1.2])
        qd_r = np.array([0.0, 0.0, 0.0, eps, 0.0])
        _, s, _ = ctrl.compute(q, np.zeros(5), qd_r, np.zeros(5))
        k = [i for i, lab in enumerate(ctrl.parameter_labels) if lab == 'actuator/arm_joint_2/f_c']
        assert s[k[0]] == pytest.approx(math.tanh(1.0) * eps, rel=1e-12)


def test_a_trajectory_planned_from_an_old_state_starts_from_its_first_point(model):
    """Planned at t = 0.5 s, runnable only at 3 s (no states before): not 2.5 s into it."""
    rate = np.array([0.0, 0.0, 0.0, 0.1, 0.0])
    times, pos, vel, acc = ramp(Q0, rate)
    for stamp, first_state, expect_start in ((0.5, 3.0, 3.0), (2.95, 3.0, 2.95)):
        loop, log = make_loop(model)
        loop.set_trajectory(loop.names, times, pos, vel, acc, stamp)
        assert loop.step(first_state - T, first_state - T).mode == Mode.WAITING
        feed(loop, first_state)
        res = loop.step(first_state, first_state)
        assert res.mode == Mode.TRACKING
        assert loop.reference.start_time == expect_start     # the plan is sampled at t - start
        assert np.allclose(loop.reference.initial_offset, -rate * (first_state - expect_start),
                           atol=1e-12)                         # blended from the measured state
        late = [msg for _, msg in log if 'started now from its first point' in msg]
        assert bool(late) == (expect_start != stamp)
