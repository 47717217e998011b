"""
The wheel velocity observer against an exactly integrated plant it does not know exactly.

Plant: two wheels coupled through a platform (a full 2 x 2 mass matrix), viscous and Coulomb
friction the observer does not model, torques that vary; integrated with RK4 at 0.1 ms. The
drivers' view of it: angles quantised to the seed's 12,000 counts per turn, sampled every
10 ms with a jitter of up to 2 ms, and the velocity the way a driver gets it from counts.
"""

import math

import numpy as np
import pytest

from vdc_mm_control.control.factory import build_loop
from vdc_mm_control.control.wheel_velocity import observer_gain, WheelVelocityObserver
from vdc_mm_control.params import resolve

COUNT = 2 * math.pi / 12000          # [rad] one encoder count
MASS = np.array([[0.012, -0.004], [-0.004, 0.012]])     # [kg m^2]
VISCOUS = 0.02                       # [N m s/rad]
COULOMB = 0.01                       # [N m]
EPS = 0.3                            # [rad/s] Coulomb friction = COULOMB tanh(v / EPS)


def torque(t):
    """Return the wheel torques commanded at t [N m]: a drive with turning and a step."""
    return np.array([0.04 + 0.02 * math.sin(3.0 * t) + (0.02 if t > 1.5 else 0.0),
                     0.04 - 0.02 * math.sin(2.0 * t)])


def run(observer, seconds=3.0, disturbance=0.0, quantise=True, seed=0, period=0.015,
        friction=True, torque=torque, drive=lambda u, v: u, steps=None):
    """
    Return (times, true rates, estimated rates, count-differenced rates) at the samples.

    ``drive(u, v)``: the torque the drives deliver for the commands u at the rates v.
    ``steps``: a list to append (t, true rates, predicted rates, last estimates) to at each
    command instant, before the command (as the controller's loop asks at its step).
    """
    rng = np.random.default_rng(seed)
    h = 1e-4
    inv = np.linalg.inv(MASS)
    viscous, coulomb = (VISCOUS, COULOMB) if friction else (0.0, 0.0)

    def accel(v, u):
        return inv @ (drive(u, v) - viscous * v - coulomb * np.tanh(v / EPS) + disturbance)

    q, v, t = np.zeros(2), np.zeros(2), 0.0
    next_sample, next_command = 0.0, 0.0
    u = np.zeros(2)
    prev = None
    out = []
    while t < seconds:
        if t >= next_command - 1e-12:      # the controller's loop: a command every period
            if steps is not None:
                steps.append((t, v.copy(), [observer.predict(j, t) for j in range(2)],
                              [observer.estimate(j)[1] for j in range(2)]))
            u = torque(t)
            observer.command(t, u)
            next_command += period
        if t >= next_sample - 1e-12:       # the driver's sample
            y = np.round(q / COUNT) * COUNT if quantise else q.copy()
            diff = (y - prev[1]) / (t - prev[0]) if prev is not None else np.zeros(2)
            est = [observer.update(j, t, y[j], diff[j]) for j in range(2)]
            out.append((t, v.copy(), np.array(est), diff))
            prev = (t, y)
            next_sample += 0.01 + rng.uniform(-0.002, 0.002)
        k1 = accel(v, u)
        k2 = accel(v + 0.5 * h * k1, u)
        k3 = accel(v + 0.5 * h * k2, u)
        k4 = accel(v + h * k3, u)
        q = q + h * (v + h / 6 * (k1 + k2 + k3))
        v = v + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    ts = np.array([o[0] for o in out])
    return ts, *(np.array([o[k] for o in out]) for k in (1, 2, 3))


@pytest.mark.parametrize('dt', [0.005, 0.0087, 0.01, 0.013])
@pytest.mark.parametrize('bandwidth', [4.0, 8.0, 40.0])
def test_the_gain_places_a_triple_pole_at_exp_minus_w_dt(dt, bandwidth):
    gain = observer_gain(dt, bandwidth)
    f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    err = (np.eye(3) - np.outer(gain, [1.0, 0.0, 0.0])) @ f
    p = math.exp(-bandwidth * dt)
    np.testing.assert_allclose(np.poly(err), np.poly([p, p, p]), atol=1e-12)


def test_quantisation_reaches_the_estimate_far_weaker_than_the_differenced_counts():
    # the same plant, sample times and commands with exact and with quantised angles: what
    # quantisation adds, to the observer and to the counts differenced over a sample
    def observed(quantise):
        obs = WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1)
        return run(obs, quantise=quantise)

    t, true, est_q, diff_q = observed(True)
    _, _, est_x, diff_x = observed(False)
    settled = t > 0.5
    noise = np.sqrt(np.mean((est_q - est_x)[settled] ** 2))
    noise_counts = np.sqrt(np.mean((diff_q - diff_x)[settled] ** 2))
    assert noise_counts > 0.015     # one count per 10 ms is 0.052 rad/s: RMS 0.021
    assert noise < noise_counts / 10, (noise, noise_counts)


def test_it_follows_the_torque_without_lag_when_the_model_is_right():
    obs = WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1)
    t, true, est, _ = run(obs, quantise=False, friction=False)
    assert np.max(np.abs(est - true)[t > 0.02]) < 1e-9, np.max(np.abs(est - true)[t > 0.02])


def test_with_the_friction_it_knows_the_estimate_stays_close():
    def worst(observer):
        t, true, est, _ = run(observer, quantise=False)
        return np.max(np.abs(est - true)[t > 0.02])

    knows = worst(WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1, [VISCOUS] * 2,
                                        [COULOMB] * 2, EPS))
    ignores = worst(WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1))
    assert knows < 0.01 and knows < ignores / 20, (knows, ignores)   # friction held over dt


def test_a_braking_wheel_is_modelled_with_its_gearbox_load_friction():
    """
    The package's wheel drive: k_c = k_t (1 - mu), so g = u driving, 1.67 u braking (mu 0.25).

    The wheels turn forward throughout; every 0.4 s they brake for 0.08 s. The plant delivers
    r (u - mu |u| tanh(v / eps)) (the sign of v as the observer smooths it, so that only the
    load term differs between the two observers).
    """
    mu, ratio = 0.25, 1.0 / 0.75

    def drive(u, v):
        return ratio * (u - mu * np.abs(u) * np.tanh(v / EPS))

    def brake(t):
        return np.full(2, 0.08 if t < 1.0 or (t - 1.0) % 0.4 < 0.32 else -0.06)

    def worst(observer):
        t, true, est, _ = run(observer, quantise=False, torque=brake, drive=drive)
        assert np.all(true[t > 0.2] > 0.5)          # forward: the brake is a brake
        return np.max(np.abs(est - true)[t > 0.02])

    knows = worst(WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1, [VISCOUS] * 2,
                                        [COULOMB] * 2, EPS, drive_ratio=[ratio] * 2,
                                        load_friction=[mu] * 2))
    ignores = worst(WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1, [VISCOUS] * 2,
                                          [COULOMB] * 2, EPS))
    assert knows < 0.03 and knows < ignores / 10, (knows, ignores)     # 0.020 / 0.285


def _at_steps(observer, **kwargs):
    """Return (times, true rates, predictions, sample estimates) at the command instants."""
    steps = []
    run(observer, steps=steps, **kwargs)
    return (np.array([s[0] for s in steps]), *(np.array([s[k] for s in steps])
                                               for k in (1, 2, 3)))


def test_the_prediction_carries_the_rate_to_the_step_exactly_when_the_model_is_right():
    # samples every 10 +- 2 ms, steps every 15 ms: the sample is 0-12 ms old at a step, and the
    # torques change the rate meanwhile; carried with the commands in force, no error is left
    obs = WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1)
    t, true, pred, sampled = _at_steps(obs, quantise=False, friction=False)
    late = t > 0.05
    assert np.max(np.abs(pred - true)[late]) < 1e-9, np.max(np.abs(pred - true)[late])
    assert np.max(np.abs(sampled - true)[late]) > 1e-3      # the sample's rate is not the step's


def test_the_prediction_is_closer_to_the_step_than_the_sample_on_a_quantised_plant():
    obs = WheelVelocityObserver(np.linalg.inv(MASS), 8.0, 0.1, [VISCOUS] * 2, [COULOMB] * 2,
                                EPS)
    t, true, pred, sampled = _at_steps(obs, seed=3)
    late = t > 0.5
    rms_pred = np.sqrt(np.mean((pred - true)[late] ** 2))
    rms_sampled = np.sqrt(np.mean((sampled - true)[late] ** 2))
    assert rms_pred < 0.5 * rms_sampled, (rms_pred, rms_sampled)


def test_the_prediction_is_the_estimate_before_a_sample_or_beyond_the_gap():
    obs = WheelVelocityObserver(np.eye(2), 8.0, 0.1)
    assert obs.predict(0, 1.0) == 0.0                    # never sampled
    obs.update(0, 1.0, 0.5, 0.7)
    obs.command(1.0, [2.0, 0.0])
    assert obs.predict(0, 1.0) == 0.7                    # at the sample itself
    assert obs.predict(0, 0.99) == 0.7                   # before it
    assert obs.predict(0, 1.2) == 0.7                    # beyond max_gap: not carried
    assert obs.predict(0, 1.05) == pytest.approx(0.7 + 2.0 * 0.05)      # W u dt


def test_a_wrong_model_and_a_constant_disturbance_leave_no_steady_error():
    # W 40 % too large and 0.03 N m nobody modelled, constant torques: the error must vanish
    obs = WheelVelocityObserver(1.4 * np.linalg.inv(MASS), 8.0, 0.1)
    t, true, est, _ = run(obs, seconds=4.0, disturbance=0.03, quantise=False, friction=False,
                          torque=lambda t: np.array([0.04, -0.01]))
    err = np.abs(est - true)
    assert np.max(err[(t > 0.1) & (t < 0.6)]) > 0.05       # it had an error to lose
    assert np.max(err[t > 3.5]) < 0.01 * np.max(err[(t > 0.1) & (t < 0.6)]), np.max(err)


def test_a_gap_or_a_stamp_going_back_starts_the_wheel_over():
    obs = WheelVelocityObserver(np.eye(2), 8.0, 0.1)
    assert obs.update(0, 1.0, 0.5, 0.7) == 0.7          # first sample: the driver's velocity
    assert obs.update(0, 1.01, 0.52, 0.7) > 0.7         # then the estimate
    assert obs.update(0, 1.5, 0.9, 1.2) == 1.2          # after a gap > max_gap
    assert obs.update(0, 1.2, 0.3, -0.4) == -0.4        # stamp back: a restarted source
    assert obs.estimate(0) == (0.3, -0.4, 0.0)
    obs.reset()
    assert obs.update(1, 0.0, 0.0, 0.25) == 0.25
    limited = WheelVelocityObserver(np.eye(2), 8.0, 0.1, velocity_limit=[20.0, 20.0])
    limited.update(0, 0.0, 0.0, 0.0)
    assert limited.update(0, 0.01, 0.15, 0.0) > 0.0     # 15 rad/s: a motion
    assert limited.update(0, 0.02, 50.0, 0.3) == 0.3    # 5000 rad/s: a re-based angle


@pytest.mark.parametrize('mobility, bandwidth, gap', [
    (np.ones(3), 8.0, 0.1), (np.ones((2, 3)), 8.0, 0.1), (np.full((2, 2), np.nan), 8.0, 0.1),
    (np.eye(2), 0.0, 0.1), (np.eye(2), math.inf, 0.1), (np.eye(2), 8.0, 0.0)])
def test_invalid_settings_are_refused(mobility, bandwidth, gap):
    with pytest.raises(ValueError):
        WheelVelocityObserver(mobility, bandwidth, gap)


@pytest.mark.parametrize('ratio, mu', [([0.0, 1.0], [0.0, 0.0]), ([1.0], [0.0, 0.0]),
                                       ([1.0, 1.0], [1.0, 0.0]), ([1.0, math.nan], [0.0, 0.0]),
                                       ([1.0, 1.0], [-0.1, 0.0])])
def test_invalid_drive_models_are_refused(ratio, mu):
    with pytest.raises(ValueError, match='drive_ratio'):
        WheelVelocityObserver(np.eye(2), 8.0, 0.1, drive_ratio=ratio, load_friction=mu)


def test_the_controller_uses_it_for_the_wheels_only():
    values = resolve('vdc_controller', [])
    assert values['wheel_velocity_bandwidth'] > 0.0
    loop = build_loop(values).loop
    w = loop.wheel_observer.mobility
    assert w.shape == (2, 2) and np.allclose(w, w.T) and np.all(np.linalg.eigvalsh(w) > 0)
    # the drive model from the actuator file: k_t / k_c = 0.555 / 0.41625, mu = 0.25
    assert loop.wheel_observer.drive_ratio == pytest.approx([0.555 / 0.41625] * 2)
    assert loop.wheel_observer.load_friction == pytest.approx([0.25] * 2)
    names = loop.names
    for k, stamp in enumerate((1.0, 1.01, 1.02)):
        loop.set_joint_state(names, [0.001 * k] * 5, [5.0] * 5, [], stamp, stamp)
    assert np.all(loop.states.velocity[2:] == 5.0)
    raw = 5.0 - loop.states.velocity[:2]      # the angles move 0.1 rad/s, not 5
    assert np.all(raw > 0.1), loop.states.velocity
    off = build_loop(dict(values, wheel_velocity_bandwidth=0.0)).loop
    assert off.wheel_observer is None


def test_the_loop_acts_on_the_rate_carried_to_its_step():
    """predict_states: the wheels' rates at a step are the observer's prediction (holding here)."""
    values = resolve('vdc_controller', [])
    out = {}
    for predict in (True, False):
        loop = build_loop(dict(values, predict_states=predict)).loop
        obs = loop.wheel_observer
        names = loop.names
        for k in range(20):                     # rolling at 5 rad/s, a wheel torque in force
            t = 1.0 + 0.01 * k
            obs.command(t, [0.05, 0.05])
            loop.set_joint_state(names, [0.05 * k] * 2 + [0.0] * 3, [5.0] * 5, [], t, t)
        step = 1.19 + 0.008                     # 8 ms after the last sample
        out[predict] = (loop.step(step, step), [obs.predict(j, step) for j in range(2)],
                        [obs.estimate(j)[1] for j in range(2)])
    res, pred, sampled = out[True]
    assert pred != pytest.approx(sampled, abs=1e-6)          # the torque changed the rate
    np.testing.assert_allclose(res.qd[:2], pred, atol=1e-12)
    np.testing.assert_allclose(out[False][0].qd[:2], out[False][2], atol=1e-12)
    np.testing.assert_allclose(res.qd[2:], 5.0)             # the arm's: as sampled
