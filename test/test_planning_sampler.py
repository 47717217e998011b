"""JointTrajectorySampler: exact at the knots, C1 (C2 for quintic) between, clamped outside."""

import numpy as np
import pytest

from vdc_mm_control.planning.joint_trajectory import JointTrajectorySampler


def _poly(coef, t):
    """Value, first and second derivative of polynomials (columns of coef, low order first)."""
    k = np.arange(coef.shape[0])
    p = (t[:, None, None] ** k[None, :, None] * coef[None]).sum(axis=1)
    d = (np.where(k > 0, k, 0)[None, :, None]
         * t[:, None, None] ** np.maximum(k - 1, 0)[None, :, None] * coef[None]).sum(axis=1)
    dd = ((k * (k - 1))[None, :, None]
          * t[:, None, None] ** np.maximum(k - 2, 0)[None, :, None] * coef[None]).sum(axis=1)
    return p, d, dd


@pytest.fixture
def knots():
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.05, 0.3, 12))
    times -= times[0]
    return times, rng.normal(size=(12, 4)), rng.normal(size=(12, 4)), rng.normal(size=(12, 4))


def test_reproduces_knots_exactly(knots):
    t, p, v, a = knots
    s = JointTrajectorySampler(t, p, v, a, names=['a', 'b', 'c', 'd'])
    assert s.order == 5 and s.duration == t[-1]
    for k in range(len(t)):
        q, qd, qdd = s.sample(float(t[k]))
        np.testing.assert_allclose(q, p[k], rtol=0, atol=1e-13)
        np.testing.assert_allclose(qd, v[k], rtol=0, atol=1e-11)
        np.testing.assert_allclose(qdd, a[k], rtol=0, atol=1e-9)


def test_continuous_across_knots(knots):
    t, p, v, a = knots
    s = JointTrajectorySampler(t, p, v, a)
    eps = 1e-11
    for k in range(1, len(t) - 1):
        left = s.sample(float(t[k]) - eps)
        right = s.sample(float(t[k]) + eps)
        for x, y, tol in zip(left, right, (1e-9, 1e-8, 1e-4)):
            np.testing.assert_allclose(x, y, atol=tol * (1 + np.abs(x).max()))


def test_quintic_polynomial_reproduced_between_knots():
    rng = np.random.default_rng(7)
    coef = rng.normal(size=(6, 3))
    t = np.linspace(0.0, 2.0, 5)
    p, v, a = _poly(coef, t)
    s = JointTrajectorySampler(t, p, v, a)
    tt = np.linspace(0.0, 2.0, 333)
    pe, ve, ae = _poly(coef, tt)
    got = np.array([np.concatenate(s.sample(float(x))) for x in tt])
    np.testing.assert_allclose(got[:, :3], pe, atol=1e-10)
    np.testing.assert_allclose(got[:, 3:6], ve, atol=1e-9)
    np.testing.assert_allclose(got[:, 6:], ae, atol=1e-8)


def test_cubic_and_linear_when_fields_are_missing():
    rng = np.random.default_rng(8)
    coef = np.zeros((6, 2))
    coef[:4] = rng.normal(size=(4, 2))
    t = np.array([0.0, 0.5, 1.5])
    p, v, _ = _poly(coef, t)
    cubic = JointTrajectorySampler(t, p, v)
    assert cubic.order == 3
    tt = np.linspace(0.0, 1.5, 77)
    pe, ve, ae = _poly(coef, tt)
    for x, pp, vv, aa in zip(tt, pe, ve, ae):
        q, qd, qdd = cubic.sample(float(x))
        np.testing.assert_allclose(q, pp, atol=1e-12)
        np.testing.assert_allclose(qd, vv, atol=1e-11)
        np.testing.assert_allclose(qdd, aa, atol=1e-9)
    linear = JointTrajectorySampler(t, p)
    assert linear.order == 1
    q, qd, qdd = linear.sample(1.0)
    np.testing.assert_allclose(q, p[1] + 0.5 * (p[2] - p[1]))
    np.testing.assert_allclose(qd, p[2] - p[1])
    np.testing.assert_allclose(qdd, 0.0)


def test_clamped_outside(knots):
    t, p, v, a = knots
    s = JointTrajectorySampler(t + 1.0, p, v, a)
    for when, row in ((0.0, 0), (-5.0, 0), (t[-1] + 2.0, -1)):
        q, qd, qdd = s.sample(when)
        np.testing.assert_array_equal(q, p[row])
        np.testing.assert_array_equal(qd, 0.0)
        np.testing.assert_array_equal(qdd, 0.0)
    single = JointTrajectorySampler([0.0], p[:1], v[:1], a[:1])
    np.testing.assert_array_equal(single.sample(3.0)[0], p[0])


@pytest.mark.parametrize('kwargs, words', [
    ({'times': [0.0, 1.0, 1.0], 'positions': np.zeros((3, 2))}, 'increase'),
    ({'times': [0.0, 1.0], 'positions': np.zeros((3, 2))}, 'rows'),
    ({'times': [0.0, 1.0], 'positions': [[0.0, np.nan], [0.0, 0.0]]}, 'positions'),
    ({'times': [0.0, 1.0], 'positions': np.zeros((2, 2)),
      'velocities': [[0.0, np.inf], [0.0, 0.0]]}, 'velocities'),
    ({'times': [0.0, 1.0], 'positions': np.zeros((2, 2)),
      'accelerations': np.zeros((2, 2))}, 'without velocities'),
    ({'times': [0.0, 1.0], 'positions': np.zeros((2, 2)), 'names': ['a']}, 'names'),
])
def test_bad_input_rejected(kwargs, words):
    with pytest.raises(ValueError, match=words):
        JointTrajectorySampler(**kwargs)


def test_clamped_spline_rates_reproduce_a_cubic():
    from vdc_mm_control.planning.joint_trajectory import clamped_spline_rates
    rng = np.random.default_rng(11)
    coef = np.zeros((6, 3))
    coef[:4] = rng.normal(size=(4, 3))
    t = np.cumsum(rng.uniform(0.1, 0.4, 9))
    p, v, a = _poly(coef, t)
    vel, acc = clamped_spline_rates(t, p, v[0], v[-1])
    np.testing.assert_allclose(vel, v, atol=1e-10)
    np.testing.assert_allclose(acc, a, atol=1e-9)
    # and the sampler built from them is C2 across the knots
    s = JointTrajectorySampler(t, p, vel, acc)
    for k in range(1, len(t) - 1):
        lo, hi = s.sample(float(t[k]) - 1e-10), s.sample(float(t[k]) + 1e-10)
        np.testing.assert_allclose(lo[2], hi[2], atol=1e-6)


@pytest.mark.parametrize('order', [5, 3, 1])
def test_vectorised_sampling_equals_sampling_one_by_one(knots, order):
    t, p, v, a = knots
    args = {5: (t + 0.5, p, v, a), 3: (t + 0.5, p, v), 1: (t + 0.5, p)}[order]
    s = JointTrajectorySampler(*args)
    rng = np.random.default_rng(5)
    when = np.concatenate([rng.uniform(-1.0, t[-1] + 2.0, 300), t + 0.5, [0.5, t[-1] + 0.5]])
    q, qd, qdd = s.sample_many(when)
    for i, x in enumerate(when):
        eq, eqd, eqdd = s.sample(float(x))
        np.testing.assert_allclose(q[i], eq, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd[i], eqd, rtol=0, atol=1e-10)
        np.testing.assert_allclose(qdd[i], eqdd, rtol=0, atol=1e-8)


def test_knot_rates_rest_at_both_ends():
    """
    The clamped C2 cubic spline's rates, checked by its definition (not by the implementation).

    The cubic Hermite pieces through the knots with the published velocities have equal second
    derivatives on both sides of every interior knot (C2), equal to the published acceleration;
    the ends rest (zero velocity, and zero acceleration as published). Uneven knot spacing.
    """
    from vdc_mm_control.planning.joint_trajectory import knot_rates
    rng = np.random.default_rng(12)
    t = np.cumsum(rng.uniform(0.05, 0.2, size=31)) - 0.05
    p = np.cumsum(rng.normal(size=(31, 2)), axis=0)
    vel, acc = knot_rates(t, p)
    np.testing.assert_array_equal(vel[[0, -1]], 0.0)
    np.testing.assert_array_equal(acc[[0, -1]], 0.0)
    h = np.diff(t)[:, None]
    dp = np.diff(p, axis=0)
    left = 6.0 * dp / h ** 2 - (4.0 * vel[:-1] + 2.0 * vel[1:]) / h     # s'' at t_i+ of piece i
    right = -6.0 * dp / h ** 2 + (2.0 * vel[:-1] + 4.0 * vel[1:]) / h   # s'' at t_i+1- of piece i
    scale = np.abs(left).max()
    np.testing.assert_allclose(right[:-1], left[1:], rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(acc[1:-1], left[1:], rtol=0, atol=1e-9 * scale)
