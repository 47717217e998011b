"""Parameter bounds, the discretised projection (vdc_math 5) and the controller's adaptation."""

import os

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from vdc_mm_control.core.adaptation import model_bounds, projection_step
from vdc_mm_control.core.gains import SEED_GAINS, VdcGains
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.regressor import BODY_PARAM_NAMES
from vdc_mm_control.core.vdc import VdcController
from vdc_mm_control.errors import GainError

URDF = os.path.join(os.path.dirname(__file__), '..', 'urdf', 'vdc_mobile_manipulator.urdf')
MODEL = RobotModel.from_urdf(URDF)
NOMINAL = np.concatenate(list(MODEL.nominal_parameters().values()))
LABELS = MODEL.parameter_labels()
NONNEG = {'m', 'm_cx2', 'm_cy2', 'm_cz2', 'I_xx', 'I_yy', 'I_zz', 'J_m', 'f_v', 'f_c'}


def test_bounds_structure():
    lo, hi = model_bounds(MODEL, NOMINAL, 0.5)
    assert np.all(lo <= NOMINAL) and np.all(NOMINAL <= hi)
    for label, nom, a, b in zip(LABELS, NOMINAL, lo, hi):
        pname = label.rsplit('/', 1)[1]
        if pname in NONNEG:
            assert a >= 0.0, label
        if pname == 'f_0':
            assert a == -b and b > 0, label
        elif pname == 'J_m' and nom == 0.0:
            assert a == 0.0 and b > 0.0, label
        elif nom != 0.0 and b - a > 1e-12:
            # nominal*[0.5, 1.5] (swapped for negatives) unless the additive floor is wider
            assert min(a, b) <= min(0.5 * nom, 1.5 * nom) + 1e-15, label
            assert max(a, b) >= max(0.5 * nom, 1.5 * nom) - 1e-15, label
        else:
            assert a < 0.0 < b or (pname in NONNEG and a == 0.0 < b), label
    # masses are far above the floor: exactly nominal*[0.5, 1.5]
    masses = [i for i, lab in enumerate(LABELS) if lab.endswith('/m')]
    assert np.allclose(lo[masses], 0.5 * NOMINAL[masses])
    assert np.allclose(hi[masses], 1.5 * NOMINAL[masses])
    neg = [LABELS.index('body/base_link/m_cx')]
    assert NOMINAL[neg[0]] < 0, 'the platform COM is behind the axle: m_cx < 0'
    assert np.allclose(lo[neg], 1.5 * NOMINAL[neg]) and np.allclose(hi[neg], 0.5 * NOMINAL[neg])


def test_bound_factor_is_configurable():
    lo3, hi3 = model_bounds(MODEL, NOMINAL, 0.3)
    lo5, hi5 = model_bounds(MODEL, NOMINAL, 0.5)
    assert np.all(hi3 - lo3 <= hi5 - lo5 + 1e-15)
    assert np.any(hi3 - lo3 < hi5 - lo5)
    vdc = VdcController(MODEL, bounds=0.3)
    assert np.array_equal(vdc.lower, lo3) and np.array_equal(vdc.upper, hi3)
    with pytest.raises(GainError):
        model_bounds(MODEL, NOMINAL, -1.0)
    with pytest.raises(ValueError):
        VdcController(MODEL, bounds=(hi5, lo5))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(1e-4, 0.1), st.floats(1e-3, 1e6))
def test_projection_never_leaves_bounds(seed, dt, s_scale):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1, 1, 50)
    hi = lo + rng.uniform(0, 2, 50)
    theta = lo + rng.uniform(0, 1, 50) * (hi - lo)
    theta[:5] = lo[:5]                                         # some exactly on a bound
    theta[5:10] = hi[5:10]
    s = rng.normal(size=50) * s_scale
    rate = rng.uniform(0, 10, 50)
    new = projection_step(theta, s, rate, dt, lo, hi)
    assert np.all(new >= lo) and np.all(new <= hi)
    assert np.array_equal(new, np.clip(theta + dt * rate * s, lo, hi))   # = the hot path's
    stuck_lo = (theta <= lo) & (s <= 0)
    stuck_hi = (theta >= hi) & (s >= 0)
    assert np.array_equal(new[stuck_lo], theta[stuck_lo])
    assert np.array_equal(new[stuck_hi], theta[stuck_hi])
    # the projection is non-expansive towards any point of the box
    target = lo + rng.uniform(0, 1, 50) * (hi - lo)
    assert np.linalg.norm(new - target) <= np.linalg.norm(theta + dt * rate * s - target) + 1e-9


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_controller_estimates_stay_in_bounds(seed):
    rng = np.random.default_rng(seed)
    vdc = VdcController(MODEL, gains=VdcGains(adaptation_rate=1e4, actuator_adaptation_rate=1e4))
    for _ in range(20):
        q = rng.uniform(-3, 3, 5)
        qd = rng.uniform(-5, 5, 5)
        vdc.update(q, qd, q + rng.uniform(-1, 1, 5), qd + rng.uniform(-3, 3, 5),
                   rng.uniform(-10, 10, 5), 0.015)
        th = vdc.parameter_vector
        assert np.all(th >= vdc.lower) and np.all(th <= vdc.upper)


def test_one_step_is_rate_times_s():
    """
    Inside the box one update moves theta by exactly dt * rho * s (s from compute()).

    Except: the wheel bodies are not adapted, and each actuator's rate is normalised by
    1 / (1 + k a / M_jj(q)), k = sum rho y_a^2, a = max(dt^2 / 0.1, 1 / beta^2) (oracle:
    Pinocchio's M, the regressor).
    """
    gains = VdcGains(adaptation_rate=1e-3, actuator_adaptation_rate=2e-3)
    vdc = VdcController(MODEL, gains=gains, bounds=0.9)
    vdc.set_parameter_vector(0.5 * (vdc.lower + vdc.upper))
    before = vdc.parameter_vector
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5])
    qd = np.array([1.0, 0.5, -0.3, 0.2, 0.1])
    q_d, qd_d, qdd_d = q + 0.05, qd - 0.1, np.array([0.3, -0.2, 0.1, 0.5, -0.4])
    lam = gains.resolve(MODEL).lam
    qdr = qd_d + lam * (q_d - q)
    qddr = qdd_d + lam * (qd_d - qd)
    tau_c, s, _ = vdc.compute(q, qd, qdr, qddr)
    tau = vdc.update(q, qd, q_d, qd_d, qdd_d, 0.015)
    assert np.allclose(tau, tau_c, rtol=0, atol=1e-13)
    rate = np.concatenate([np.full(13 * 6, 1e-3), np.full(4 * 5, 2e-3)])
    rate[13:39] = 0.0
    m_jj = np.diag(MODEL.reduced_dynamics(q, np.zeros(5))[0]) + [
        MODEL.actuator_theta(k)[0] for k in range(5)]
    for k in range(5):
        y_a = np.array([qddr[k], qdr[k], np.tanh(qdr[k] / gains.friction_eps), 1.0])
        a = max(0.015 ** 2 / 0.1, 1.0 / gains.bandwidth ** 2)
        rate[78 + 4 * k:82 + 4 * k] /= 1.0 + a * 2e-3 * (y_a @ y_a) / m_jj[k]
    assert np.allclose(vdc.parameter_vector - before, 0.015 * rate * s, rtol=1e-9, atol=1e-14)
    assert np.any(s != 0.0)


@pytest.mark.parametrize('speed', [1.0, 10.0, 100.0])
@pytest.mark.parametrize('dt', [0.002, 0.015, 0.05])
def test_actuator_adaptation_loop_gain_is_bounded_at_any_speed(speed, dt):
    """
    The wheel actuators' update is the normalised one: its integral gain is bounded at any speed.

    Integral gain of one actuator's update on its joint: k = sum_i rho_i,eff y_i^2 with
    y = [qdd_r, qd_r, sgn, 1]. It must keep dt^2 k / M_jj below 0.1 (the sampled loop's limit)
    and sqrt(k / M_jj) below the gains' bandwidth beta (the velocity loop keeps its damping),
    while the plain law gives k = rho qd_r^2, unbounded in the speed (docs/vdc_core.md
    "Adaptation at speed").
    """
    gains = VdcGains(actuator_adaptation_rate=0.1)
    vdc = VdcController(MODEL, gains=gains, bounds=0.9)
    mid = 0.5 * (vdc.lower + vdc.upper)
    vdc.set_parameter_vector(mid)
    q = np.array([0.0, 0.0, -0.245, 0.4074, 1.7356])
    qd = np.array([speed, speed, 0.0, 0.0, 0.0])
    qd_d = qd + np.array([1e-3, -1e-3, 0.0, 0.0, 0.0])
    vdc.update(q, qd, q, qd_d, np.zeros(5), dt)
    m_jj = np.diag(MODEL.reduced_dynamics(q, np.zeros(5))[0]) + [
        MODEL.actuator_theta(k)[0] for k in range(5)]
    k_max = min(0.1 / dt ** 2, gains.bandwidth ** 2)
    for k, dq in ((0, 1e-3), (1, -1e-3)):
        step = (vdc.parameter_vector - mid)[78 + 4 * k:82 + 4 * k]
        y_a = step / (dt * dq)                          # = rho_eff * y
        y = np.array([0.0, qd_d[k], np.tanh(qd_d[k] / 0.3), 1.0])
        k_eff = float(y_a @ y) / m_jj[k]                # [1/s^2]
        assert 0.0 < k_eff < k_max
        assert k_eff > 0.5 * min(k_max, 0.1 * (y @ y) / m_jj[k])  # not frozen either


def test_disabled_saturated_and_reset():
    q, qd = np.full(5, 0.2), np.full(5, 0.3)
    args = (q, qd, q + 0.1, qd + 0.2, np.ones(5), 0.015)
    off = VdcController(MODEL, adaptation_enabled=False)
    before = off.parameter_vector
    off.update(*args)
    assert np.array_equal(off.parameter_vector, before)
    sat = VdcController(MODEL, effort_limits=np.full(5, 1e-6))
    sat.update(*args)
    assert sat.last_step_saturated and np.array_equal(sat.parameter_vector, before)
    on = VdcController(MODEL)
    on.update(*args)
    assert not on.last_step_saturated and not np.array_equal(on.parameter_vector, before)
    on.reset_adaptation()
    assert np.array_equal(on.parameter_vector, before)
    with pytest.raises(ValueError):
        on.update(q, qd, q, qd, np.full(5, np.nan), 0.015)
    assert np.array_equal(on.parameter_vector, before)
    with pytest.raises(ValueError):
        on.update(q[:4], qd, q, qd, qd, 0.015)


def test_parameter_accessors():
    vdc = VdcController(MODEL)
    est = vdc.parameter_estimates
    assert list(est) == MODEL.subsystem_names()
    assert est['body/base_link'].shape == (13,) and est['actuator/arm_joint_3'].shape == (4,)
    assert len(vdc.parameter_labels) == vdc.parameter_vector.size == 13 * 6 + 4 * 5
    assert vdc.parameter_labels[0] == 'body/base_link/' + BODY_PARAM_NAMES[0]
    assert np.array_equal(np.concatenate(list(est.values())), vdc.parameter_vector)


def test_gain_validation_and_seed_set():
    g = SEED_GAINS.resolve(MODEL)
    assert g.lam.tolist() == [3.7, 3.7, 21.2, 8.0, 130.0]
    assert np.all(g.body_gain == 0.7) and np.all(g.platform_gain == 0.8)
    assert np.all(g.actuator_gain == 0.8)
    arm = RobotModel.from_urdf(URDF, wheel_radius=0.05)
    arm.n_joints = 4          # a model with another joint count
    with pytest.raises(GainError, match='lambda'):
        SEED_GAINS.resolve(arm)
    with pytest.raises(GainError, match='body_gain'):
        VdcGains(body_gain=[1.0, 2.0]).resolve(MODEL)
    with pytest.raises(GainError, match='actuator_gain'):
        VdcGains(actuator_gain=-1.0).resolve(MODEL)
    with pytest.raises(GainError, match='lambda'):
        VdcGains(lam=0.0).resolve(MODEL)
    d = VdcGains().resolve(MODEL)
    # scaled defaults: K_A = bandwidth * diag(m, m, m, I_O) per body
    assert np.allclose(d.body_gain[2, :3], 10.0 * MODEL.pin_model.inertias[
        MODEL.joints[2].pin_id].mass)
    assert np.all(d.actuator_gain > 0) and np.all(d.lam == [4, 4, 15, 15, 15])


def test_set_parameter_vector_refuses_a_wrong_length_a_scalar_or_nan():
    vdc = VdcController(MODEL)
    before = vdc.parameter_vector
    for bad in (0.0, before[:-1], np.append(before, 1.0), np.full_like(before, np.nan)):
        with pytest.raises(ValueError):
            vdc.set_parameter_vector(bad)
        assert np.array_equal(vdc.parameter_vector, before)   # nothing changed
    vdc.set_parameter_vector(vdc.upper + 1.0)                 # clipped into the bounds
    assert np.array_equal(vdc.parameter_vector, vdc.upper)


def test_scaling_estimates_by_label_moves_only_those_and_stays_in_the_bounds():
    model = RobotModel.from_urdf(URDF, actuators='auto')
    vdc = VdcController(model, bounds=0.5)
    before = vdc.parameter_vector
    fc = np.array([label.endswith('/f_c') for label in vdc.parameter_labels])
    assert fc.sum() == model.n_joints and np.all(before[fc] > 0)
    vdc.scale_estimates('/f_c', 1.2)
    after = vdc.parameter_vector
    assert np.allclose(after[fc], 1.2 * before[fc], rtol=1e-12)
    assert np.array_equal(after[~fc], before[~fc])
    vdc.scale_estimates('/f_c', 10.0)              # far past the bound: clipped onto it
    assert np.array_equal(vdc.parameter_vector[fc], vdc.upper[fc])
    assert np.array_equal(vdc.parameter_vector[~fc], before[~fc])
