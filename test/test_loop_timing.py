"""
Loop timing (vdc_mm_control/sim/loop_timing.py): latencies and sample grids per joint group.

The plant is an analytic one, not a mock of pybullet: a double integrator per joint
(q'' = tau / m, integrated exactly for efforts held over a physics step), with a no-slip
differential-drive base, so every trajectory is known in closed form. Oracles: the closed-form
step response, the plant's own record of every instant, the datasheet resolutions, and a copy of
the simulator's zero-latency loop (PybulletRobot.step/_read before loop timing) for the ideal
preset.
"""

import math

import numpy as np
import pytest

from vdc_mm_control.errors import ConfigurationError
from vdc_mm_control.sim import sensors
from vdc_mm_control.sim.loop_timing import (CommandPipeline, GroupTiming, LoopTiming,
                                            SensorConfig, TimedLoop, Truth)

DT = 1e-3
NAMES = ['wheel_right_joint', 'wheel_left_joint', 'arm_joint_1', 'arm_joint_2', 'arm_joint_3']
RADIUS, TRACK = 0.05, 0.25
WHEEL_RES = 2.0 * math.pi / 12000
ARM_RES = 2.0 * math.pi / 4096
VEL_RES = 0.229 * 2.0 * math.pi / 60.0
EXACT = SensorConfig(quantize_sensors=False)


class DoubleIntegrator:
    """
    q_j'' = tau_j / m_j per joint, tau clamped to +-limit; the base rolls on the wheels.

    Efforts are constant over a physics step, so q(t + dt) = q + qd dt + a dt^2 / 2 and
    qd(t + dt) = qd + a dt are exact. The base pose follows the wheels without slip (exact arcs).
    ``history[i]`` is (q, qd) at instant i, ``applied[i]`` the efforts of physics step i.
    """

    def __init__(self, n=5, n_wheels=2, masses=None, limits=None, q0=None, pose0=(0.0, 0.0, 0.0),
                 dt=DT):
        self.dt = dt
        self.nw = n_wheels
        self.m = list(masses or [0.01 * (j + 1) for j in range(n)])
        self.lim = list(limits or [1e9] * n)
        self.q = [float(x) for x in (q0 or [0.0] * n)]
        self.qd = [0.0] * n
        self.x, self.y, self.yaw = (float(v) for v in pose0)
        self.v = self.w = 0.0
        self.history = [(tuple(self.q), tuple(self.qd))]
        self.applied = []

    def physics_step(self, efforts):
        tau = [min(max(float(x), -lim), lim) for x, lim in zip(efforts, self.lim)]
        assert len(tau) == len(self.q)
        dt = self.dt
        q_before = list(self.q)
        for j, (t, m) in enumerate(zip(tau, self.m)):
            a = t / m
            self.q[j] += self.qd[j] * dt + 0.5 * a * dt * dt
            self.qd[j] += a * dt
        if self.nw:
            dr = (self.q[0] - q_before[0]) * RADIUS
            dl = (self.q[1] - q_before[1]) * RADIUS
            ds, dth = 0.5 * (dr + dl), (dr - dl) / TRACK
            sinc = 1.0 if dth == 0.0 else math.sin(0.5 * dth) / (0.5 * dth)
            self.x += ds * sinc * math.cos(self.yaw + 0.5 * dth)
            self.y += ds * sinc * math.sin(self.yaw + 0.5 * dth)
            self.yaw += dth
            vr, vl = self.qd[0] * RADIUS, self.qd[1] * RADIUS
            self.v, self.w = 0.5 * (vr + vl), (vr - vl) / TRACK
        self.applied.append(tuple(tau))
        self.history.append((tuple(self.q), tuple(self.qd)))
        return tau

    def joints(self):
        return list(self.q), list(self.qd)

    def truth(self):
        return Truth(list(self.q), list(self.qd), (self.x, self.y, RADIUS),
                     (0.0, 0.0, math.sin(0.5 * self.yaw), math.cos(0.5 * self.yaw)),
                     (self.v, 0.0, 0.0), (0.0, 0.0, self.w), (self.x, self.y, 0.3))


def make_loop(plant, period=0.015, timing=None, config=EXACT, **kw):
    n = len(plant.q)
    names = NAMES[:n] if plant.nw else NAMES[2:2 + n]
    return TimedLoop(plant, names, plant.nw, period, timing, config,
                     odometry=(RADIUS, TRACK, (1.0, 1.0)) if plant.nw else None, **kw)


class ZeroDelayLoop:
    """
    The simulator's loop before loop timing, on any plant (PybulletRobot.step and _read).

    Each command is applied for the K physics steps of the control period, then the sensors are
    read at the control instant: noise, quantisation, the wheel encoder velocity fed at every
    control instant, the encoder odometry.
    """

    def __init__(self, plant, period, c: SensorConfig, pose0=(0.0, 0.0, 0.0)):
        self.plant, self.c, self.pose0 = plant, c, pose0
        self.dt = plant.dt
        self.K = int(round(period / self.dt))
        self.nw = nw = plant.nw
        n = len(plant.q)
        self.rng = np.random.default_rng(c.noise_seed)
        self.pos_res = ([sensors.TWO_PI / c.wheel_encoder_cpr] * nw
                        + [sensors.TWO_PI / c.arm_position_cpr] * (n - nw))
        self.vel_res = sensors.rpm_to_rad_s(c.arm_velocity_unit_rpm)
        self.wheel_vel = sensors.EncoderVelocity(nw, c.encoder_velocity_window, self.K * self.dt)
        self.odom = sensors.EncoderOdometry(RADIUS, TRACK, (1.0, 1.0)) if nw else None
        self.steps = 0
        self.effort = np.zeros(n)
        self.state = self.read(initial=True)

    def step(self, tau):
        forces = None
        for _ in range(self.K):
            forces = self.plant.physics_step(tau)
        self.steps += self.K
        self.effort = np.array(forces)
        self.state = self.read()
        return self.state

    def read(self, initial=False):
        c, nw = self.c, self.nw
        q, qd = self.plant.joints()
        t = self.steps * self.dt
        q_meas, qd_meas = list(q), list(qd)
        if c.position_noise_std > 0.0:
            q_meas = (np.array(q_meas) + self.rng.normal(0.0, c.position_noise_std,
                                                         len(q))).tolist()
        if c.velocity_noise_std > 0.0:
            qd_meas = (np.array(qd_meas) + self.rng.normal(0.0, c.velocity_noise_std,
                                                           len(qd))).tolist()
        if c.quantize_sensors:
            q_meas = [sensors.quantize_scalar(x, r) for x, r in zip(q_meas, self.pos_res)]
            qd_meas[nw:] = [sensors.quantize_scalar(x, self.vel_res) for x in qd_meas[nw:]]
            if initial:
                self.wheel_vel.reset(t, q_meas[:nw])
                qd_meas[:nw] = [0.0] * nw
            else:
                qd_meas[:nw] = self.wheel_vel.update(t, q_meas[:nw]).tolist()
        if self.odom is not None:
            o = self.odom
            if initial:
                o.reset(q_meas[0], q_meas[1], *self.pose0)
            else:
                o.update(q_meas[0], q_meas[1], qd_meas[0], qd_meas[1])
            odom = np.array((o.x, o.y, o.yaw, o.v, o.w))
        else:
            odom = np.array(list(self.pose0) + [0.0, 0.0], dtype=float)
        return {'time': t, 'position': np.array(q_meas), 'velocity': np.array(qd_meas),
                'effort': self.effort.copy(), 'odom': odom, 'true_position': np.array(q)}


def feedback(state, k, n_wheels=2):
    """Return a command from the measured state (so any timing error changes the run)."""
    arm = (-0.8 * state.position[n_wheels:] - 0.05 * state.velocity[n_wheels:]
           + 0.01 * math.cos(0.1 * k)).tolist()
    return [0.02 * math.sin(0.05 * k) + 0.01, 0.015][:n_wheels] + arm


def record(s):
    parts = [np.atleast_1d(s['time'] if isinstance(s, dict) else s.time)]
    for key in ('position', 'velocity', 'effort', 'odom', 'true_position'):
        parts.append(np.asarray(s[key] if isinstance(s, dict) else getattr(s, key)))
    return np.concatenate(parts)


def grid(n, period, latency):
    """Return the newest sample instant delivered by instant n: P floor((n - L) / P)."""
    return period * ((n - latency) // period)


# ------------------------------------------------------------------ timing values
def test_robot_preset_in_physics_steps():
    steps = LoopTiming.robot().steps(1e-3)
    assert (steps['wheel'].sample_period, steps['wheel'].state_latency,
            steps['wheel'].command_latency) == (10, 4, 2)
    assert (steps['arm'].sample_period, steps['arm'].state_latency,
            steps['arm'].command_latency) == (5, 2, 2)
    s2 = LoopTiming.robot().steps(0.5e-3)
    assert s2['wheel'].sample_period == 20 and s2['arm'].state_latency == 4
    p = LoopTiming.robot().params()
    assert p['wheel_sample_period'] == 0.01 and p['arm_command_latency'] == 0.002
    assert LoopTiming.from_params(p) == LoopTiming.robot()


BAD = [('wheel', 'state_latency', 0.0015), ('wheel', 'command_latency', -0.001),
       ('wheel', 'sample_period', 0.0), ('wheel', 'sample_period', 0.0104),
       ('arm', 'sample_period', 1e-4), ('arm', 'state_latency', math.nan),
       ('arm', 'command_latency', math.inf), ('arm', 'command_latency', 0.0025)]


@pytest.mark.parametrize('group,quantity,value', BAD)
def test_bad_timing_is_refused_naming_the_parameter(group, quantity, value):
    params = LoopTiming.robot().params()
    params[f'{group}_{quantity}'] = value
    with pytest.raises(ConfigurationError) as err:
        make_loop(DoubleIntegrator(), timing=LoopTiming.from_params(params))
    assert err.value.param == f'{group}_{quantity}'
    assert f'{group}_{quantity}' in str(err.value)


def test_bad_control_period_and_physics_step_are_refused():
    with pytest.raises(ConfigurationError) as err:
        make_loop(DoubleIntegrator(), period=0.0155)
    assert err.value.param == 'control_period'
    with pytest.raises(ConfigurationError) as err:
        make_loop(DoubleIntegrator(), period=0.0)
    assert err.value.param == 'control_period'
    with pytest.raises(ConfigurationError) as err:
        make_loop(DoubleIntegrator(dt=0.0))
    assert err.value.param == 'physics_rate'
    # the defaults are whole ms: at 300 Hz the 4 ms wheel state latency is refused, by name
    with pytest.raises(ConfigurationError) as err:
        make_loop(DoubleIntegrator(dt=1.0 / 300.0), period=0.02)
    assert err.value.param == 'wheel_state_latency'


def test_bad_efforts_are_refused_and_nothing_is_applied():
    plant = DoubleIntegrator()
    loop = make_loop(plant)
    for bad in ([0.0] * 4, [0.0, 0.0, math.nan, 0.0, 0.0], [0.0, math.inf, 0.0, 0.0, 0.0]):
        with pytest.raises(ValueError):
            loop.step(bad)
    assert plant.applied == [] and loop.time == 0.0


# ------------------------------------------------------------------ command path
@pytest.mark.parametrize('period,wheel_lat,arm_lat', [
    (0.015, 0.002, 0.002), (0.015, 0.0, 0.007), (0.015, 0.015, 0.0), (0.005, 0.012, 0.021),
    (0.001, 0.003, 0.0)])
def test_a_command_acts_exactly_command_latency_steps_after_its_instant(
        period, wheel_lat, arm_lat):
    timing = LoopTiming(GroupTiming(0.01, 0.004, wheel_lat), GroupTiming(0.005, 0.002, arm_lat))
    plant = DoubleIntegrator()
    loop = make_loop(plant, period=period, timing=timing)
    K = int(round(period / DT))
    commands = [[100.0 * k + j + 1.0 for j in range(5)] for k in range(40)]
    for c in commands:
        loop.step(c)
    assert len(plant.applied) == 40 * K
    for group, lo, hi, lat in (('wheel', 0, 2, wheel_lat), ('arm', 2, 5, arm_lat)):
        L = int(round(lat / DT))
        for i, applied in enumerate(plant.applied):
            ks = [k for k in range(40) if k * K + L <= i]
            expected = commands[max(ks)][lo:hi] if ks else [0.0] * (hi - lo)
            assert list(applied[lo:hi]) == expected, (group, i)


# ------------------------------------------------------------------ real-time ticks
@pytest.mark.parametrize('timing,n_wheels,tick', [
    (LoopTiming.robot(), 2, 5), (LoopTiming.ideal(0.015), 2, 15), (LoopTiming.robot(), 0, 5),
    (LoopTiming(GroupTiming(0.004, 0.0, 0.0), GroupTiming(0.006, 0.0, 0.0)), 2, 2),
    (LoopTiming(GroupTiming(0.004, 0.0, 0.0), GroupTiming(0.015, 0.0, 0.0)), 0, 15)])
def test_the_real_time_tick_is_the_finest_sample_period_of_the_groups_present(
        timing, n_wheels, tick):
    plant = DoubleIntegrator(n=5 if n_wheels else 3, n_wheels=n_wheels)
    assert make_loop(plant, timing=timing).tick == tick


def test_ticks_with_the_newest_command_equal_control_periods_bit_for_bit():
    # the real-time simulator hands the newest command in at every tick (5 ms here): while it
    # does not change, the physics and every published sample are those of the lockstep loop
    config = SensorConfig(position_noise_std=1e-3, velocity_noise_std=2e-3, noise_seed=3)
    a_plant, b_plant = DoubleIntegrator(), DoubleIntegrator()
    a = make_loop(a_plant, config=config)
    b = make_loop(b_plant, config=config)
    s = a.state()
    for k in range(60):
        tau = feedback(s, k, 2)
        s = a.step(tau)
        for _ in range(a.substeps // b.tick):
            t = b.step(tau, b.tick)
        assert record(s).tobytes() == record(t).tobytes(), k
    assert a_plant.applied == b_plant.applied and a_plant.history == b_plant.history


def test_a_command_handed_in_at_a_tick_acts_its_latency_after_that_tick():
    # what the drivers do with a command that arrives between two control instants: it goes
    # out at the next bus cycle and acts command_latency later (not a control period later)
    timing = LoopTiming(GroupTiming(0.01, 0.004, 0.002), GroupTiming(0.005, 0.002, 0.003))
    plant = DoubleIntegrator()
    loop = make_loop(plant, timing=timing)
    first, second = [1.0] * 5, [2.0] * 5
    loop.step(first, 5)
    loop.step(second, 5)          # handed in at step 5
    arm = [a[2:] for a in plant.applied]
    wheels = [a[:2] for a in plant.applied]
    assert arm[:3] == [(0.0,) * 3] * 3 and arm[3:8] == [(1.0,) * 3] * 5
    assert arm[8:] == [(2.0,) * 3] * 2                     # 5 + 3: the arm's latency
    assert wheels[:2] == [(0.0,) * 2] * 2 and wheels[2:7] == [(1.0,) * 2] * 5
    assert wheels[7:] == [(2.0,) * 2] * 3                  # 5 + 2: the wheels' latency
    for bad in (0, -5, 2.5):
        with pytest.raises(ValueError):
            loop.step(second, bad)
    assert len(plant.applied) == 10


def test_command_pipeline_answers_which_efforts_act_during_step_i():
    p = CommandPipeline((2, 1), (3, 0), initial=[9.0, 9.0, 9.0])
    p.submit(0, [1.0, 1.0, 1.0])
    assert p.acting(0) == [9.0, 9.0, 1.0]
    assert p.acting(2) == [9.0, 9.0, 1.0]
    p.submit(2, [2.0, 2.0, 2.0])
    assert p.acting(2) == [9.0, 9.0, 2.0]
    assert p.acting(3) == [1.0, 1.0, 2.0]
    assert p.acting(5) == [2.0, 2.0, 2.0]
    with pytest.raises(ValueError):
        p.acting(4)
    with pytest.raises(ValueError):
        p.submit(1, [0.0, 0.0, 0.0])


# ------------------------------------------------------------------ state path
@pytest.mark.parametrize('timing', [
    LoopTiming.robot(),
    LoopTiming(GroupTiming(0.02, 0.013, 0.001), GroupTiming(0.003, 0.0, 0.004)),
    LoopTiming(GroupTiming(0.001, 0.001, 0.0), GroupTiming(0.015, 0.03, 0.0))])
def test_a_delivered_sample_is_the_true_state_state_latency_earlier_on_its_grid(timing):
    plant = DoubleIntegrator()
    loop = make_loop(plant, timing=timing)
    steps = timing.steps(DT)
    s = loop.state()
    for k in range(60):
        n = loop.physics_steps
        for group, lo, hi in (('wheel', 0, 2), ('arm', 2, 5)):
            g = steps[group]
            m = grid(n, g.sample_period, g.state_latency)
            assert m + g.state_latency <= n < m + g.state_latency + g.sample_period
            assert s.sample_times[group] == m * DT
            q, qd = plant.history[max(m, 0)]  # before t = 0: held at the initial state
            assert list(s.position[lo:hi]) == list(q[lo:hi])
            assert list(s.velocity[lo:hi]) == list(qd[lo:hi])
            effort = plant.applied[m - 1][lo:hi] if m > 0 else (0.0,) * (hi - lo)
            assert list(s.effort[lo:hi]) == list(effort)
        assert s.time == n * DT
        assert list(s.true_position) == list(plant.history[n][0])
        s = loop.step(feedback(s, k))


def test_control_instants_are_the_whole_periods_also_when_stepped_in_ticks():
    plant = DoubleIntegrator()
    loop = make_loop(plant)                  # 15 ms = 15 physics steps of 1 ms
    assert loop.substeps == round(0.015 / DT) and loop.at_control_instant
    seen = []
    for _ in range(9):                       # the real-time simulator: 5-step ticks
        loop.step([0.0] * 5, steps=5)
        seen.append((loop.physics_steps, loop.at_control_instant))
    assert [n for n, _ in seen] == list(range(5, 50, 5))
    assert [n for n, ok in seen if ok] == [15, 30, 45]


def test_step_response_seen_by_the_controller_is_the_closed_form_shifted_by_both_latencies():
    # One command step on arm_joint_2 at control instant k0; from rest, q = a (t - t_e)^2 / 2
    # from t_e = (k0 K + Lc) dt on; the controller sees it at the sample instant s.
    K, Lc, Ls, P, k0, tau, mass = 15, 7, 3, 5, 2, 0.4, 0.04
    timing = LoopTiming(GroupTiming(0.01, 0.0, 0.0), GroupTiming(P * DT, Ls * DT, Lc * DT))
    plant = DoubleIntegrator(masses=[1.0, 1.0, 1.0, mass, 1.0])
    loop = make_loop(plant, timing=timing)
    a, e = tau / mass, k0 * K + Lc
    seen = []
    s = loop.state()
    for k in range(12):
        n = loop.physics_steps
        m = grid(n, P, Ls)
        expected = 0.5 * a * (max(0, m - e) * DT) ** 2
        assert s.position[3] == pytest.approx(expected, rel=1e-12, abs=1e-18)
        assert s.velocity[3] == pytest.approx(a * max(0, m - e) * DT, rel=1e-12, abs=1e-18)
        seen.append(s.position[3] > 0.0)
        s = loop.step([0.0, 0.0, 0.0, tau if k >= k0 else 0.0, 0.0])
    # first visible at the first sample instant after the effect: s = 40 (> e = 37), seen at
    # n = 45 (control step 3), one control period after the command at step 2
    assert seen.index(True) == 3


def test_the_stamp_advances_every_period_even_when_a_sample_is_older_than_one_period():
    timing = LoopTiming(GroupTiming(0.02, 0.004, 0.0), GroupTiming(0.005, 0.002, 0.0))
    loop = make_loop(DoubleIntegrator(), period=0.005, timing=timing)
    times, wheel_times = [], []
    for k in range(12):
        s = loop.step([0.01] * 5)
        times.append(s.time)
        wheel_times.append(s.sample_times['wheel'])
    assert all(b > a for a, b in zip(times, times[1:]))
    assert len(set(wheel_times)) < len(wheel_times)   # the same wheel sample, published again


def test_odometry_is_integrated_from_the_delivered_wheel_samples():
    plant = DoubleIntegrator(masses=[0.02, 0.02, 1.0, 1.0, 1.0], pose0=(1.0, -2.0, 0.0))
    loop = make_loop(plant, initial_base_pose=(1.0, -2.0, 0.0))
    s = loop.state()
    assert list(s.odom) == [1.0, -2.0, 0.0, 0.0, 0.0]
    lagging = 0
    for k in range(30):
        s = loop.step([0.03, 0.03, 0.0, 0.0, 0.0])   # straight line: exact for the odometry
        m = int(round(s.sample_times['wheel'] / DT))
        q, qd = plant.history[m]
        x_at_sample = 1.0 + RADIUS * q[0]
        assert s.odom[0] == pytest.approx(x_at_sample, rel=0.0, abs=1e-12)
        assert s.odom[1] == -2.0 and s.odom[2] == 0.0
        assert s.odom[3] == pytest.approx(RADIUS * qd[0], rel=1e-12)
        lagging += s.base_position[0] - s.odom[0] > 1e-6   # the truth is ahead
    assert lagging >= 25


# ------------------------------------------------------------------ sensors
def test_quantisation_and_the_mcu_encoder_velocity_at_its_own_sample_instants():
    for window, P in ((0.01, 10), (0.02, 10), (0.01, 5)):
        timing = LoopTiming(GroupTiming(P * DT, 0.004, 0.002), LoopTiming.robot().arm)
        plant = DoubleIntegrator(q0=[0.1, -0.2, 0.3, -0.4, 0.5])
        loop = make_loop(plant, timing=timing,
                         config=SensorConfig(encoder_velocity_window=window,
                                             wheel_velocity_filter='window'))
        W = P * max(1, int(round(window / (P * DT))))   # counts over >= one sample period
        s = loop.state()
        for k in range(40):
            s = loop.step([0.03 * math.sin(0.2 * k), 0.02, 0.1, -0.2, 0.15 * math.cos(0.3 * k)])
            mw = int(round(s.sample_times['wheel'] / DT))
            ma = int(round(s.sample_times['arm'] / DT))
            qw = np.array(plant.history[max(mw, 0)][0][:2])
            qa, qda = (np.array(v[2:]) for v in plant.history[max(ma, 0)])
            for values, res in ((s.position[:2], WHEEL_RES), (s.position[2:], ARM_RES),
                                (s.velocity[2:], VEL_RES)):
                counts = values / res
                np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)
            assert np.all(np.abs(s.position[:2] - qw) <= WHEEL_RES / 2 + 1e-12)
            assert np.all(np.abs(s.position[2:] - qa) <= ARM_RES / 2 + 1e-12)
            assert np.all(np.abs(s.velocity[2:] - qda) <= VEL_RES / 2 + 1e-12)
            # the MCU's rate: counts between its samples W steps apart, over W steps
            then = np.array(plant.history[max(mw - W, 0)][0][:2])
            expected = (sensors.quantize(qw, WHEEL_RES) - sensors.quantize(then, WHEEL_RES)) \
                / (W * DT)
            np.testing.assert_allclose(s.velocity[:2], expected, rtol=1e-9, atol=1e-9)
            counts = s.velocity[:2] * W * DT / WHEEL_RES
            np.testing.assert_allclose(counts, np.round(counts), atol=1e-6)


def test_wheel_velocity_is_the_reference_firmware_filter_of_the_encoder_counts():
    """The MCU filter (default): the firmware model's telemetry vel for the same counts."""
    from vdc_mm_control.wheel_base.firmware import Firmware
    timing = LoopTiming(GroupTiming(0.01, 0.004, 0.002), LoopTiming.robot().arm)
    plant = DoubleIntegrator(q0=[0.1, -0.2, 0.3, -0.4, 0.5])
    loop = make_loop(plant, timing=timing, config=SensorConfig())
    fw = Firmware()
    telemetry = {}
    for m, (q, _) in enumerate(plant.history):
        counts = tuple(int(math.copysign(math.floor(abs(x / WHEEL_RES) + 0.5), x))
                       for x in q[:2])
        fw.tick(counts, (0, 0), 12000)
        telemetry[m] = [fw.velocity(k) >> 1 for k in (0, 1)]
    checked = 0
    for k in range(60):
        s = loop.step([0.02 * math.sin(0.1 * k), 0.02, 0.0, 0.0, 0.0])
        for m, (q, _) in enumerate(plant.history[len(telemetry):], start=len(telemetry)):
            counts = tuple(int(math.copysign(math.floor(abs(x / WHEEL_RES) + 0.5), x))
                           for x in q[:2])
            fw.tick(counts, (0, 0), 12000)
            telemetry[m] = [fw.velocity(j) >> 1 for j in (0, 1)]
        mw = int(round(s.sample_times['wheel'] / DT))
        if mw > 0:
            expected = np.array(telemetry[mw]) * 2 * WHEEL_RES
            np.testing.assert_array_equal(s.velocity[:2], expected)
            checked += 1
    assert checked > 50 and np.any(s.velocity[:2] != 0.0)


def test_ideal_preset_equals_the_zero_delay_loop_bit_for_bit():
    # the zero-delay loop (the simulator before loop timing) measured the wheel rate by counts
    # over a window
    configs = [SensorConfig(wheel_velocity_filter='window'), EXACT,
               SensorConfig(position_noise_std=1e-3, velocity_noise_std=2e-3, noise_seed=7,
                            wheel_velocity_filter='window')]
    for config in configs:
        for period in (0.015, 0.005, 0.001):
            for n_wheels in (2, 0):
                n = 5 if n_wheels else 3
                pose0 = (0.3, -0.1, 0.4)
                mk = {'n': n, 'n_wheels': n_wheels,
                      'limits': [0.025, 0.02, 0.5, 0.1, 0.5][-n:],
                      'q0': [0.1, -0.2, 0.3, -0.4, 0.5][-n:]}
                ref = ZeroDelayLoop(DoubleIntegrator(**mk), period, config, pose0)
                loop = make_loop(DoubleIntegrator(**mk), period, LoopTiming.ideal(period),
                                 config, initial_base_pose=pose0)
                a, b = [record(ref.state)], [record(loop.state())]
                s = loop.state()
                for k in range(120):
                    tau = feedback(s, k, n_wheels)   # wheel limits 0.02-0.025: clamping
                    a.append(record(ref.step(tau)))
                    s = loop.step(tau)
                    b.append(record(s))
                assert np.array(a).tobytes() == np.array(b).tobytes(), (config, period, n)


def test_two_identical_runs_are_bit_identical():
    def run(timing):
        config = SensorConfig(position_noise_std=1e-3, velocity_noise_std=2e-3, noise_seed=3)
        plant = DoubleIntegrator(q0=[0.0, 0.0, 0.2, -0.3, 0.1])
        loop = make_loop(plant, timing=timing, config=config)
        s, out = loop.state(), []
        for k in range(200):
            s = loop.step(feedback(s, k))
            out.append(np.concatenate([record(s), s.base_position, s.applied_effort,
                                       list(s.sample_times.values())]))
        return np.array(out)
    a, b = run(LoopTiming.robot()), run(LoopTiming.robot())
    assert a.tobytes() == b.tobytes()
    # and the timing matters: the ideal loop gives another run
    c = run(LoopTiming.ideal(0.015))
    assert np.max(np.abs(c[:, 11:16] - a[:, 11:16])) > 1e-3   # the efforts
