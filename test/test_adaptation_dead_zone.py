"""
The dead zone of VDC's adaptation (VdcGains body_dead_zone, wheel_dead_zone, arm_dead_zone).

Oracles: the plain reference (core/vdc_reference.py, numpy norms) equals the fast path to 1e-12
with dead zones on, on every robot of test_vdc_reference.py; on the default robot one update
with a dead zone is, subsystem by subsystem, the update without it times the factor the
record's velocity errors give (bodies: max(0, 1 - 1 / |(e / d_v, u / d_w)|); actuators:
(|dq| - d)+ / |dq|), and nothing moves while every error is inside its zone.
"""

from dataclasses import replace as _replace
import os

import numpy as np
import pytest

from test_vdc_pinocchio import _state
from test_vdc_reference import _close, GAINS, ROBOTS
from vdc_mm_control.control.factory import build_loop
from vdc_mm_control.core.gains import VdcGains
from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.vdc import VdcController
from vdc_mm_control.core.vdc_reference import VdcReference
from vdc_mm_control.errors import GainError, ParameterError
from vdc_mm_control.params import resolve

URDF = os.path.join(os.path.dirname(__file__), '..', 'urdf', 'vdc_mobile_manipulator.urdf')
MODEL = RobotModel.from_urdf(URDF)
#: Zones of the order of the random errors below (|qd_r - qd| up to 1): some steps inside,
#: some outside.
ZONES = {'body_dead_zone': (0.3, 0.6), 'wheel_dead_zone': 0.4, 'arm_dead_zone': 0.25}


@pytest.mark.parametrize('name', list(ROBOTS))
def test_reference_equals_controller_with_dead_zones(name):
    """Twenty steps of torques and estimates; the zones stop some updates and scale others."""
    m = ROBOTS[name]
    gains = _replace(GAINS, **ZONES)
    rng = np.random.default_rng(11)
    vdc = VdcController(m, gains=gains)
    theta = vdc.parameter_vector * rng.uniform(0.6, 1.4, vdc.parameter_vector.size)
    vdc.set_parameter_vector(theta)
    ref = VdcReference(m, gains=gains, theta=vdc.parameter_vector,
                       bounds=(vdc.lower, vdc.upper))
    zeros = 0
    for step in range(20):
        q, qd, qdd, _ = _state(m, rng)
        size = 0.02 if step % 4 == 0 else 1.0     # every fourth step well inside the zones
        qd_r = qd + rng.uniform(-size, size, q.size)
        _, s, _ = vdc.compute(q, qd, qd_r, qdd)
        _close(s, ref.compute(q, qd, qd_r, qdd)[1])
        zeros += int(np.count_nonzero(s == 0.0))
        args = (q, qd, q + rng.uniform(-size, size, q.size) / 15.0,
                qd + rng.uniform(-size, size, q.size), qdd, 0.015)
        _close(vdc.update(*args), ref.update(*args))
        _close(vdc.parameter_vector, ref.theta)
    assert zeros > 0


def _one_update(gains, q, qd, q_d, qd_d, qdd_d):
    vdc = VdcController(MODEL, gains=gains, bounds=0.9)
    vdc.set_parameter_vector(0.5 * (vdc.lower + vdc.upper))
    before = vdc.parameter_vector
    vdc.update(q, qd, q_d, qd_d, qdd_d, 0.015)
    return vdc.parameter_vector - before, vdc


def test_one_update_is_the_plain_update_times_each_subsystem_s_factor():
    """Per body and per actuator: delta theta = factor * delta theta without the zone."""
    plain = VdcGains(adaptation_rate=1e-3, actuator_adaptation_rate=2e-3)
    zoned = _replace(plain, body_dead_zone=(0.02, 0.15), wheel_dead_zone=0.3, arm_dead_zone=0.2)
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5])
    qd = np.array([1.0, 0.5, -0.3, 0.2, 0.1])
    q_d, qd_d, qdd_d = q + np.array([0.02, -0.01, 0.01, -0.03, 0.005]), qd + np.array(
        [0.1, -0.5, 0.05, -0.4, 0.3]), np.array([0.3, -0.2, 0.1, 0.5, -0.4])
    d_plain, vdc = _one_update(plain, q, qd, q_d, qd_d, qdd_d)
    d_zoned, _ = _one_update(zoned, q, qd, q_d, qd_d, qdd_d)
    lam = plain.resolve(MODEL).lam
    qdr = qd_d + lam * (q_d - q)
    qddr = qdd_d + lam * (qd_d - qd)
    _, _, rec = vdc.compute(q, qd, qdr, qddr)
    factors = []
    for row, (vr, v) in enumerate(zip(rec['Vr'], rec['V'])):    # root, then joint order
        e = vr - v
        r = np.hypot(np.linalg.norm(e[:3]) / 0.02, np.linalg.norm(e[3:]) / 0.15)
        f = max(0.0, 1.0 - 1.0 / r)
        factors.append(f)
        sl = slice(13 * row, 13 * row + 13)
        assert np.allclose(d_zoned[sl], f * d_plain[sl], rtol=1e-9, atol=1e-15)
    for k, dq in enumerate(qdr - qd):
        zone = 0.3 if k < 2 else 0.2
        f = max(0.0, abs(dq) - zone) / abs(dq)
        factors.append(f)
        sl = slice(13 * 6 + 4 * k, 13 * 6 + 4 * k + 4)
        assert np.allclose(d_zoned[sl], f * d_plain[sl], rtol=1e-9, atol=1e-15)
    adapted = [f for i, f in enumerate(factors) if i not in (1, 2)]   # wheel bodies: rate 0
    assert min(adapted) == 0.0 and 0.0 < max(adapted) < 1.0       # both kinds exercised


def test_nothing_moves_inside_the_zones_and_the_torque_is_unchanged():
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5])
    qd = np.array([1.0, 0.5, -0.3, 0.2, 0.1])
    args = (q, qd, q + 1e-4, qd + 1e-3, np.zeros(5), 0.015)
    free = VdcController(MODEL)
    held = VdcController(MODEL, gains=VdcGains(**ZONES))
    before = held.parameter_vector
    tau_free = free.update(*args)
    tau_held = held.update(*args)
    assert np.array_equal(tau_free, tau_held)        # the zone acts on the update only
    assert np.array_equal(held.parameter_vector, before)
    assert np.any(free.parameter_vector != before)


@pytest.mark.parametrize('zone, match', [
    ((0.01, 0.0), 'body_dead_zone'), ((-0.01, -0.02), 'body_dead_zone'),
    ((0.01,), 'body_dead_zone'), ((0.01, float('nan')), 'body_dead_zone')])
def test_a_bad_body_zone_is_refused(zone, match):
    with pytest.raises(GainError, match=match):
        VdcGains(body_dead_zone=zone).resolve(MODEL)


@pytest.mark.parametrize('name', ['wheel_dead_zone', 'arm_dead_zone'])
def test_a_bad_actuator_zone_is_refused(name):
    for value in (-0.1, float('inf')):
        with pytest.raises(GainError, match=name):
            VdcGains(**{name: value}).resolve(MODEL)


@pytest.mark.parametrize('zone', [[0.01], [0.01, 0.0], [0.01, 0.02, 0.03]])
def test_the_node_s_parameter_names_itself(zone):
    values = resolve('vdc_controller', overrides={'adaptation_dead_zone': zone})
    with pytest.raises(ParameterError, match='adaptation_dead_zone'):
        build_loop(values)


def test_the_package_parameters_reach_the_controller():
    values = resolve('vdc_controller', overrides={'adaptation_dead_zone': [0.02, 0.04],
                                                  'wheel_adaptation_dead_zone': 0.05,
                                                  'arm_adaptation_dead_zone': 0.01})
    g = build_loop(values).loop.controller.gains.resolve(MODEL)
    assert g.body_dead_zone.tolist() == [0.02, 0.04]
    assert g.actuator_dead_zone.tolist() == [0.05, 0.05, 0.01, 0.01, 0.01]
    none = resolve('vdc_controller', overrides={'adaptation_dead_zone': [],
                                                'wheel_adaptation_dead_zone': 0.0})
    g = build_loop(none).loop.controller.gains.resolve(MODEL)
    assert g.body_dead_zone.tolist() == [0.0, 0.0] and not np.any(g.actuator_dead_zone)


def test_the_share_inside_the_zones_is_counted_per_adapting_step_and_reset_when_taken():
    """/diagnostics' figure: inside at rest, outside on large errors, none when saturated."""
    q = np.array([0.1, -0.2, 0.3, 0.4, -0.5])
    qd = np.array([1.0, 0.5, -0.3, 0.2, 0.1])
    vdc = VdcController(MODEL, gains=VdcGains(**ZONES))
    assert vdc.has_dead_zone and vdc.take_dead_zone_share() is None
    for _ in range(3):
        vdc.update(q, qd, q, qd, np.zeros(5), 0.015)             # no error at all
    assert vdc.take_dead_zone_share() == 1.0
    assert vdc.take_dead_zone_share() is None                   # taken: reset
    far = (q, qd, q + 0.5, qd + 5.0, np.zeros(5), 0.015)        # every error outside
    vdc.update(*far)
    assert vdc.take_dead_zone_share() == 0.0
    vdc.update(q, qd, q, qd, np.zeros(5), 0.015)
    vdc.update(*far)
    assert vdc.take_dead_zone_share() == 0.5
    tight = VdcController(MODEL, gains=VdcGains(**ZONES), effort_limits=[1e-6] * 5)
    tight.update(q, qd, q, qd, np.zeros(5), 0.015)              # saturated: no update
    assert tight.last_step_saturated and tight.take_dead_zone_share() is None
    plain = VdcController(MODEL)
    plain.update(q, qd, q, qd, np.zeros(5), 0.015)
    assert not plain.has_dead_zone and plain.take_dead_zone_share() is None
