"""
Joint trajectories: arrays of knots from the IK, and the interpolator the controller samples.

A trajectory is ``names`` (wheels first, then the arm), ``times`` (s from the start) and
``positions``/``velocities``/``accelerations`` (rad, rad/s, rad/s^2), one row per knot, i.e. the
content of a trajectory_msgs/JointTrajectory without ROS.
"""

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from vdc_mm_control.planning.mobile_ik import IkSolution


@dataclass
class JointTrajectory:
    """Knots of a joint trajectory (see the module docstring)."""

    names: list
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def __len__(self) -> int:
        """Return the number of knots."""
        return len(self.times)

    @property
    def duration(self) -> float:
        """Time of the last knot (s)."""
        return float(self.times[-1])


def clamped_spline_rates(times: np.ndarray, positions: np.ndarray, v_start: np.ndarray,
                         v_end: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Knot velocities and accelerations of the C2 cubic spline through ``positions``.

    The spline is clamped: its velocity at the first/last knot is v_start/v_end. Per column
    (joint) of positions (N, n); returns two (N, n) arrays. Consistent with the positions by
    construction: the cubic Hermite segments built from them are the spline itself.
    """
    t = np.asarray(times, dtype=float)
    q = np.asarray(positions, dtype=float)
    n_knots = t.size
    vel = np.empty_like(q)
    vel[0], vel[-1] = v_start, v_end
    h = np.diff(t)
    delta = np.diff(q, axis=0) / h[:, None]
    if n_knots > 2:
        # h_i m_{i-1} + 2 (h_{i-1} + h_i) m_i + h_{i-1} m_{i+1} = 3 (h_i d_{i-1} + h_{i-1} d_i)
        lower = h[1:].copy()           # coefficient of m_{i-1}, i = 1..N-2
        diag = 2.0 * (h[:-1] + h[1:])
        upper = h[:-1].copy()          # coefficient of m_{i+1}
        rhs = 3.0 * (h[1:, None] * delta[:-1] + h[:-1, None] * delta[1:])
        rhs[0] -= lower[0] * vel[0]
        rhs[-1] -= upper[-1] * vel[-1]
        m = n_knots - 2
        c = np.empty(m)
        d = np.empty_like(rhs)
        c[0] = upper[0] / diag[0]
        d[0] = rhs[0] / diag[0]
        for i in range(1, m):      # Thomas algorithm, all joints at once
            den = diag[i] - lower[i] * c[i - 1]
            c[i] = upper[i] / den
            d[i] = (rhs[i] - lower[i] * d[i - 1]) / den
        for i in range(m - 2, -1, -1):
            d[i] -= c[i] * d[i + 1]
        vel[1:-1] = d
    acc = np.empty_like(q)
    hh = h[:, None]
    acc[:-1] = 6.0 * delta / hh - (4.0 * vel[:-1] + 2.0 * vel[1:]) / hh
    acc[-1] = -6.0 * delta[-1] / hh[-1] + (2.0 * vel[-2] + 4.0 * vel[-1]) / hh[-1]
    return vel, acc


def from_ik_solution(solution: IkSolution, names: Sequence[str]) -> JointTrajectory:
    """
    Return the knots of an IK solution as a joint trajectory.

    Positions are the IK positions; velocities and accelerations those of the clamped C2 cubic
    spline through them (end velocities = the IK rates there, zero for a trajectory that starts
    and ends at rest). Near singularities the damped IK rates would not be the derivative of the
    exactly path-following positions; the spline's are, and elsewhere they agree with the IK
    rates to O(dt^3).
    """
    pos = solution.positions
    if len(solution.times) < 2:
        return JointTrajectory(list(names), solution.times.copy(), pos.copy(),
                               np.zeros_like(pos), np.zeros_like(pos))
    vel, acc = clamped_spline_rates(solution.times, pos, solution.velocities[0],
                                    solution.velocities[-1])
    return JointTrajectory(list(names), solution.times.copy(), pos.copy(), vel, acc)


class JointTrajectorySampler:
    """
    Piecewise-polynomial interpolation of trajectory knots, evaluated at any time (s).

    With positions, velocities and accelerations: quintic Hermite per segment (matches all three
    at both knots, so the result is C2); with positions and velocities: cubic Hermite (C1); with
    positions only: linear (the joint_trajectory_controller's rules). Outside [t_0, t_end] it holds
    the first/last position with zero velocity and acceleration. Times must increase strictly.
    """

    def __init__(self, times, positions, velocities=None, accelerations=None,
                 names: Optional[Sequence[str]] = None) -> None:
        """Check the arrays (shapes, finiteness, increasing times) and precompute coefficients."""
        t = np.asarray(times, dtype=float).ravel()
        p = np.atleast_2d(np.asarray(positions, dtype=float))
        if p.shape[0] != t.size or t.size == 0:
            raise ValueError(f'positions: {p.shape[0]} rows for {t.size} times')
        n = p.shape[1]
        v = None if velocities is None or np.size(velocities) == 0 else \
            np.asarray(velocities, dtype=float).reshape(t.size, n)
        a = None if accelerations is None or np.size(accelerations) == 0 else \
            np.asarray(accelerations, dtype=float).reshape(t.size, n)
        if a is not None and v is None:
            raise ValueError('accelerations given without velocities')
        for label, arr in (('times', t), ('positions', p), ('velocities', v),
                           ('accelerations', a)):
            if arr is not None and not np.isfinite(arr).all():
                raise ValueError(f'{label}: NaN or infinite value')
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            raise ValueError('times must increase strictly')
        if names is not None and len(names) != n:
            raise ValueError(f'{len(names)} names for {n} joints')
        self.names = None if names is None else list(names)
        self.times = t
        self.positions = p
        self.order = 5 if a is not None else (3 if v is not None else 1)
        self._coef = self._coefficients(t, p, v, a)

    @staticmethod
    def _coefficients(t, p, v, a) -> np.ndarray:
        """(segments, 6, n) polynomial coefficients in the normalised time tau in [0, 1]."""
        if t.size == 1:
            return np.zeros((0, 6, p.shape[1]))
        h = np.diff(t)[:, None]
        p0, p1 = p[:-1], p[1:]
        dp = p1 - p0
        c = np.zeros((t.size - 1, 6, p.shape[1]))
        c[:, 0] = p0
        if v is None:
            c[:, 1] = dp
            return c
        v0, v1 = v[:-1] * h, v[1:] * h
        if a is None:
            c[:, 1] = v0
            c[:, 2] = 3 * dp - 2 * v0 - v1
            c[:, 3] = -2 * dp + v0 + v1
            return c
        a0, a1 = a[:-1] * h ** 2, a[1:] * h ** 2
        c[:, 1] = v0
        c[:, 2] = 0.5 * a0
        c[:, 3] = 10 * dp - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
        c[:, 4] = -15 * dp + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
        c[:, 5] = 6 * dp - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
        return c

    @property
    def duration(self) -> float:
        """Time of the last knot (s)."""
        return float(self.times[-1])

    def sample(self, t: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d (rad), qd_d (rad/s), qdd_d (rad/s^2) at time t (s, same origin as ``times``)."""
        n = self.positions.shape[1]
        if t <= self.times[0] or self.times.size == 1:
            if self.times.size > 1 and t == self.times[0]:
                return self._eval(0, 0.0)
            return self.positions[0].copy(), np.zeros(n), np.zeros(n)
        if t >= self.times[-1]:
            if t == self.times[-1]:
                return self._eval(self.times.size - 2, 1.0)
            return self.positions[-1].copy(), np.zeros(n), np.zeros(n)
        k = int(np.searchsorted(self.times, t, side='right')) - 1
        h = self.times[k + 1] - self.times[k]
        return self._eval(k, (t - self.times[k]) / h)

    def _eval(self, k: int, tau: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self._coef[k]
        h = self.times[k + 1] - self.times[k]
        powers = tau ** np.arange(6)
        pos = powers @ c
        dpow = np.array([0.0, 1.0, 2 * tau, 3 * tau ** 2, 4 * tau ** 3, 5 * tau ** 4])
        ddpow = np.array([0.0, 0.0, 2.0, 6 * tau, 12 * tau ** 2, 20 * tau ** 3])
        return pos, dpow @ c / h, ddpow @ c / h ** 2
