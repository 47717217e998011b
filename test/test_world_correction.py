"""World-frame correction: planar pose algebra, the drift estimate, the closed kinematic loop."""

import math

import numpy as np
import pytest

from vdc_mm_control.control.world_correction import (compose, inverse, relative,
                                                     WorldCorrection, WorldCorrectionSettings)
from vdc_mm_control.planning.kinematics import MobileManipulatorKinematics
from vdc_mm_control.resources import default_urdf

ARM = ['arm_joint_1', 'arm_joint_2', 'arm_joint_3']
WHEELS = ['wheel_right_joint', 'wheel_left_joint']


@pytest.fixture(scope='module')
def kin():
    return MobileManipulatorKinematics(default_urdf(), WHEELS, ARM, 'ee_link')


def test_planar_pose_algebra():
    rng = np.random.default_rng(3)
    for _ in range(20):
        a, b, c = (np.array([*rng.normal(size=2), rng.uniform(-3, 3)]) for _ in range(3))
        assert np.allclose(compose(a, inverse(a)), 0.0, atol=1e-12)
        assert np.allclose(compose(compose(a, b), c), compose(a, compose(b, c)), atol=1e-12)
        assert np.allclose(compose(b, relative(a, b)), a, atol=1e-12)
        # compose maps points: the origin of b in a's parent frame
        ca, sa = math.cos(a[2]), math.sin(a[2])
        assert np.allclose(compose(a, b)[:2], a[:2] + [ca * b[0] - sa * b[1],
                                                       sa * b[0] + ca * b[1]])


def test_odometry_history_is_interpolated_and_restarts(kin):
    wc = WorldCorrection(kin)
    for k in range(10):
        wc.add_odometry(0.015 * k, (0.1 * k, 0.0, 0.2 * k))
    assert np.allclose(wc.odometry_at(0.0225), [0.15, 0.0, 0.3])
    assert wc.odometry_at(-1.0) is None and wc.odometry_at(1.0) is None
    wc.add_odometry(0.0, (5.0, 5.0, 0.0))          # time went back: a new history
    assert np.allclose(wc.odometry_at(0.0), [5.0, 5.0, 0.0])


def run_loop(kin, drift_fn, duration=8.0, dt=0.015, localization=True, noise=1e-3,
             latency=0.03, rate=30.0, seed=0, dropout=None):
    """
    Run the kinematic closed loop; return the world tool-point errors and the corrector.

    The joints follow the corrected references exactly, the platform slips by ``drift_fn(t)``
    (world = drift ∘ odometry).
    """
    rng = np.random.default_rng(seed)
    wc = WorldCorrection(kin, WorldCorrectionSettings())
    base = kin.base
    q_arm = np.array([-0.14, 0.2, 1.4])
    v = 0.25                                         # m/s forward, constant after 0.5 s
    phi_rate = np.linalg.solve(base.B, [v, 0.1])     # a gentle left curve
    odom = np.zeros(3)
    phi_prev = np.zeros(2)
    reference = object()
    errors = []
    pending = []                                     # (publish time, stamp, world pose)
    next_sample = 0.0
    for k in range(int(duration / dt)):
        t = k * dt
        ramp = min(1.0, t / 0.5)
        phi = phi_rate * (0.5 * t * ramp if t < 0.5 else t - 0.25)
        q_d = np.concatenate([phi, q_arm])
        qd_d = np.concatenate([phi_rate * ramp, np.zeros(3)])
        wc.add_odometry(t, odom)
        while localization and next_sample <= t:
            ts = next_sample
            o_ts = wc.odometry_at(ts)
            if o_ts is not None and not (dropout and dropout[0] <= ts < dropout[1]):
                true = compose(drift_fn(ts), o_ts)
                pending.append((ts + latency, ts, true + rng.normal(0, noise, 3)))
            next_sample += 1.0 / rate
        for item in [p for p in pending if p[0] <= t]:
            wc.add_world_pose(item[1], item[2])
            pending.remove(item)
        qc, _, _ = wc.correct(t, reference, q_d, qd_d, np.zeros(5), wc.odometry_at(t))
        # the joints follow the corrected references exactly (perfect tracking): the wheels
        # are at qc now, and odometry integrates their increments
        odom = base.integrate(odom, qc[:2] - phi_prev)
        phi_prev = qc[:2].copy()
        actual = kin.ee_position(compose(drift_fn(t), odom), qc[2:])
        errors.append(np.linalg.norm(actual - wc.planned_tool_point(q_arm)))
    return np.array(errors), wc


def slip(t):
    """Return the slip of a platform drifting sideways and yawing: 30 mm, 30 mrad over 4 s."""
    f = min(t, 4.0) / 4.0
    return np.array([0.005 * f, 0.03 * f, 0.03 * f])


def test_world_error_converges_with_the_pose_source(kin):
    # 30 mm / 30 mrad of slip in 4 s; the shipped estimate filters over world_filter_time 1 s
    errors, wc = run_loop(kin, slip, duration=10.0)
    k6 = int(6.0 / 0.015)
    assert np.sqrt(np.mean(errors[k6:] ** 2)) < 2e-3, errors[k6:].max()
    assert errors[-1] < 1e-3 and errors[int(4.0 / 0.015)] > 5e-3
    assert np.allclose(wc.transform, slip(10.0), atol=3e-3)
    assert wc.source_state(10.0) == 'ok' and wc.poses > 250


def test_without_a_pose_source_the_drift_stays(kin):
    errors, wc = run_loop(kin, slip, localization=False)
    k5 = int(5.0 / 0.015)
    assert np.min(errors[k5:]) > 0.02          # 30 mm of slip, not observable
    assert wc.source_state(8.0) == 'none' and not np.any(wc.dphi) and not np.any(wc.dq)


def test_a_dropout_falls_back_to_odometry_and_recovers(kin):
    errors, wc = run_loop(kin, slip, dropout=(2.0, 4.5))
    assert wc.source_state(8.0) == 'ok'
    k7 = int(7.0 / 0.015)
    assert np.max(errors[k7:]) < 3e-3
    wc2 = WorldCorrection(kin, WorldCorrectionSettings(timeout=0.5))
    wc2.add_odometry(0.0, (0.0, 0.0, 0.0))
    assert wc2.add_world_pose(0.0, (0.01, 0.0, 0.0)) == ''
    assert wc2.source_state(0.4) == 'ok' and wc2.source_state(0.6) == 'lost'


def test_bad_world_poses_are_refused_naming_why(kin):
    wc = WorldCorrection(kin)
    wc.add_odometry(1.0, (0.0, 0.0, 0.0))
    wc.add_odometry(1.1, (0.1, 0.0, 0.0))
    assert 'non-finite' in wc.add_world_pose(1.05, (math.nan, 0, 0))
    assert 'outside the odometry history' in wc.add_world_pose(0.5, (0, 0, 0))
    assert wc.add_world_pose(1.05, (0.05, 0.01, 0.0)) == ''
    assert 'not after' in wc.add_world_pose(1.05, (0.05, 0.01, 0.0))
    assert np.allclose(wc.transform, [0.0, 0.01, 0.0]) and wc.rejected == 3
