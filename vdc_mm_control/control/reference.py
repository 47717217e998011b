"""
The desired joint motion the controller tracks: a hold setpoint or a trajectory blended in.

Two kinds of reference, both sampled on the control loop's clock t [s]:

* :class:`HoldReference`: the arm held at the pose it had when the hold began (zero velocity
  and acceleration); the wheels follow the measured angles with zero rate (their effort is zeroed
  by the loop anyway).
* :class:`TrajectoryReference`: a joint trajectory whose first point rarely equals where the
  robot is when it arrives (it was planned from an older state, or the robot was moving). It is
  blended in: with the offset d = r(t_s) - q_traj(t_s) between the reference the loop tracked at
  the switch instant t_s and the trajectory there (and the offsets of their rates), the tracked
  reference is q_traj(t) + d(t), with d(t) a quintic from (d, d', d'') at t_s to (e, 0, 0) at
  t_s + T. The arm's end offset e is 0 (it joins the planned motion); a wheel's end offset is
  its angle offset (wheel angles are relative: shifting them moves nothing, pulling them back would
  drive the platform off its path). T = max(blend_time, 1.875 max|d_arm| / blend_velocity), so
  the blend's own joint speed never exceeds ``blend_velocity`` (1.875 is the peak of the quintic
  rest-to-rest profile's velocity times T).

All arrays are in the controller's joint order (wheels first, then the arm).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from vdc_mm_control.planning.joint_trajectory import JointTrajectorySampler

Sample = Tuple[np.ndarray, np.ndarray, np.ndarray]

#: Peak velocity of the quintic rest-to-rest blend, times T / |offset|.
QUINTIC_PEAK_VELOCITY = 1.875


def quintic_to_rest(d0: np.ndarray, v0: np.ndarray, a0: np.ndarray, duration: float,
                    t: float) -> Sample:
    """
    Return p(t), p'(t), p''(t) of the quintic with p(0) = d0, p'(0) = v0, p''(0) = a0, rest at T.

    p(t) = d0 h0(s) + v0 T h1(s) + a0 T^2 h2(s), s = t / T clipped to [0, 1], with the quintic
    Hermite basis h0 = 1 - 10 s^3 + 15 s^4 - 6 s^5, h1 = s - 6 s^3 + 8 s^4 - 3 s^5,
    h2 = s^2 / 2 - 3 s^3 / 2 + 3 s^4 / 2 - s^5 / 2; p, p', p'' are 0 from T on.
    """
    if duration <= 0.0 or t >= duration:
        z = np.zeros_like(d0)
        return z, z.copy(), z.copy()
    T = duration
    s = max(t, 0.0) / T
    s2, s3, s4, s5 = s * s, s ** 3, s ** 4, s ** 5
    h0 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h1 = s - 6 * s3 + 8 * s4 - 3 * s5
    h2 = 0.5 * s2 - 1.5 * s3 + 1.5 * s4 - 0.5 * s5
    dh0 = (-30 * s2 + 60 * s3 - 30 * s4) / T
    dh1 = (1 - 18 * s2 + 32 * s3 - 15 * s4) / T
    dh2 = (s - 4.5 * s2 + 6 * s3 - 2.5 * s4) / T
    ddh0 = (-60 * s + 180 * s2 - 120 * s3) / T ** 2
    ddh1 = (-36 * s + 96 * s2 - 60 * s3) / T ** 2
    ddh2 = (1 - 9 * s + 18 * s2 - 10 * s3) / T ** 2
    vt, at = v0 * T, a0 * T * T
    return (d0 * h0 + vt * h1 + at * h2, d0 * dh0 + vt * dh1 + at * dh2,
            d0 * ddh0 + vt * ddh1 + at * ddh2)


@dataclass(frozen=True)
class BlendSettings:
    """Minimum blend time [s] and the largest joint speed the blend itself may ask for [rad/s]."""

    blend_time: float = 1.0
    blend_velocity: float = 0.5


class HoldReference:
    """Hold the arm at ``q_hold`` (captured when the hold began); wheels follow the measurement."""

    def __init__(self, q_hold: np.ndarray, n_wheels: int) -> None:
        """Hold the arm part of ``q_hold``."""
        self.q_hold = np.array(q_hold, dtype=float)
        self.n_wheels = n_wheels

    def sample(self, t: float, q_measured: np.ndarray) -> Sample:
        """Return (q_d, qd_d, qdd_d): the held arm pose, the measured wheel angles, rest."""
        q_d = self.q_hold.copy()
        q_d[:self.n_wheels] = q_measured[:self.n_wheels]
        z = np.zeros_like(q_d)
        return q_d, z, z.copy()


class TrajectoryReference:
    """A joint trajectory on the loop's clock, blended in from the reference tracked before."""

    def __init__(self, sampler: JointTrajectorySampler, start_time: float, switch_time: float,
                 previous: Sample, n_wheels: int, settings: BlendSettings = BlendSettings()
                 ) -> None:
        """
        Start the trajectory's time 0 at ``start_time`` [s]; blend in from ``previous``.

        ``previous`` is (q, qd, qdd) of the reference (or the measured state) at ``switch_time``.
        """
        self.sampler = sampler
        self.start_time = float(start_time)
        self.switch_time = float(switch_time)
        q_t, v_t, a_t = sampler.sample(self.switch_time - self.start_time)
        d0 = np.asarray(previous[0], dtype=float) - q_t
        v0 = np.asarray(previous[1], dtype=float) - v_t
        a0 = np.asarray(previous[2], dtype=float) - a_t
        nw = n_wheels
        arm_offset = float(np.max(np.abs(d0[nw:]))) if d0.size > nw else 0.0
        self.duration = max(settings.blend_time,
                            QUINTIC_PEAK_VELOCITY * arm_offset / settings.blend_velocity)
        if not (np.any(np.abs(d0) > 1e-12) or np.any(np.abs(v0) > 1e-12)
                or np.any(np.abs(a0) > 1e-12)):
            self.duration = 0.0
        self.end_offset = np.zeros_like(d0)
        self.end_offset[:nw] = d0[:nw] + 0.5 * v0[:nw] * self.duration
        self._d0, self._v0, self._a0 = d0 - self.end_offset, v0, a0
        self.initial_offset = d0

    @property
    def end_time(self) -> float:
        """Time [s] of the trajectory's last point on the loop's clock."""
        return self.start_time + self.sampler.duration

    def blend_remaining(self, t: float) -> float:
        """Seconds of blending left at time t (0 once the reference is the trajectory)."""
        return max(0.0, self.switch_time + self.duration - t)

    def sample(self, t: float, q_measured: Optional[np.ndarray] = None) -> Sample:  # noqa: ARG002
        """Return (q_d, qd_d, qdd_d) at loop time t [s]: the trajectory plus the blend offset."""
        q, v, a = self.sampler.sample(t - self.start_time)
        d, dv, da = quintic_to_rest(self._d0, self._v0, self._a0, self.duration,
                                    t - self.switch_time)
        return q + d + self.end_offset, v + dv, a + da


def validate_trajectory(names: Sequence[str], joint_names: Sequence[str], times: np.ndarray,
                        positions: np.ndarray, velocities, accelerations,
                        lower: np.ndarray, upper: np.ndarray, velocity_limits: np.ndarray,
                        bound: float = 1.0e6) -> JointTrajectorySampler:
    """
    Check an incoming joint trajectory and return its sampler in ``joint_names`` order.

    Refused (ValueError naming the problem): duplicate or unknown names, missing joints, no
    points, non-finite or absurd (|x| > ``bound``) numbers, times not strictly increasing from
    >= 0, positions outside the joint limits, rates beyond the velocity limits (5 % margin).
    ``velocities``/``accelerations`` may be None (then the sampler interpolates C1 / linearly).
    """
    names = list(names)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f'joint names listed twice: {dup}')
    unknown = [n for n in names if n not in joint_names]
    missing = [n for n in joint_names if n not in names]
    if unknown or missing:
        raise ValueError(f'joint names do not match: unknown {unknown}, missing {missing}')
    t = np.asarray(times, dtype=float)
    if t.size == 0:
        raise ValueError('no points')
    order = [names.index(n) for n in joint_names]
    arrays = {'positions': positions, 'velocities': velocities, 'accelerations': accelerations}
    out = {}
    for key, arr in arrays.items():
        if arr is None:
            out[key] = None
            continue
        a = np.asarray(arr, dtype=float)
        if a.shape != (t.size, len(names)):
            raise ValueError(f'{key}: expected {t.size} x {len(names)} values, got {a.shape}')
        bad = ~np.isfinite(a) | (np.abs(a) > bound)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise ValueError(f'{key} of {names[j]!r} at point {k} is {a[k, j]!r} '
                             f'(non-finite or beyond {bound:g})')
        out[key] = a[:, order]
    if not np.all(np.isfinite(t)) or t[0] < 0.0 or np.any(np.diff(t) <= 0.0):
        raise ValueError('time_from_start must be finite, >= 0 and strictly increasing')
    pos = out['positions']
    for j, name in enumerate(joint_names):
        lo, hi = lower[j], upper[j]
        if np.any(pos[:, j] < lo - 1e-6) or np.any(pos[:, j] > hi + 1e-6):
            worst = pos[np.argmax(np.maximum(lo - pos[:, j], pos[:, j] - hi)), j]
            raise ValueError(f'position {worst:.4g} of {name!r} is outside its limits '
                             f'[{lo:.4g}, {hi:.4g}]')
        vel = out['velocities']
        if vel is not None and math.isfinite(velocity_limits[j]):
            peak = float(np.max(np.abs(vel[:, j])))
            if peak > 1.05 * velocity_limits[j]:
                raise ValueError(f'velocity {peak:.4g} of {name!r} is beyond its limit '
                                 f'{velocity_limits[j]:.4g}')
    return JointTrajectorySampler(t, pos, out['velocities'], out['accelerations'],
                                  names=list(joint_names))
