"""
The wheel velocity the controller uses: a model-based observer on the encoder angles (no ROS).

Why: the wheel velocity a driver reports is a derivative of encoder counts. The seed's base MCU
differences a 12,000-count-per-turn counter every 1 ms and low-passes it (time constant 15.5 ms,
docs/wheel_base_protocol.md §8.3): about 0.01 rad/s of quantisation noise, concentrated below
10 Hz, where the wheel loop's velocity gain (0.13 N m s/rad on the default robot) and its
closed-loop peak at 3-8 Hz turn it into torque ripple (60 % of the mean wheel torque at speed,
docs/results.md). A filter on the angles alone trades that noise for phase lag the loop cannot
absorb (measured: worse). What the controller knows, though, is the torque it commanded: with
it the velocity follows the command without lag, and the measurement only has to correct what
the model misses (friction, the arm's reaction, model error), which is slow.

Per wheel j, state x = [q, v, d] (angle [rad], rate [rad/s], unmodelled acceleration
[rad/s^2]), input a_j = (W (g(u, v) - f(v)))_j with u the wheel torques in force [N m] and W
the wheel block of the nominal model's inverse mass matrix [1/(kg m^2)] (armature included, the
arm free to move; taken at one posture, what the posture changes goes into d). g is the torque
the drive delivers for a command u, its gearbox's load-dependent friction included::

    g(u, v) = r (u - mu |u| tanh(v / eps))

(r = k_t / k_c: the motor torque per commanded torque, the drive's current being u / k_c; mu:
the load-dependent friction mu |tau_m| that opposes the motion, docs/actuators.md). With the
package's wheel drives (k_c = k_t (1 - mu), mu = 0.25) g = u while driving (u v > 0) and
g = u (1 + mu) / (1 - mu) = 1.67 u while braking: the observer that took g = u braked a turning
wheel 40 % too weakly, the error a slow observer could not follow. f(v) = f_v v + f_c
tanh(v / eps) is the rest of the friction. Between two samples dt apart::

    x- = F x + b,   F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]
    x  = x- + L (y - q-)          (y: the sampled angle)

b: what the torques in force add over the interval, integrated exactly (the commands are held
between the controller's steps: b = [sum a_k ((t - s_k)^2 - (t - e_k)^2) / 2, sum a_k (e_k -
s_k), 0] over the commands a_k = W g(u_k, v) held from s_k to e_k within the interval ending
at t, v and f(v) at the interval's start),
with L placing the three eigenvalues of (I - L [1 0 0]) F at z = exp(-w dt): the estimation
error decays like a triple pole at -w [rad/s] (``bandwidth``) whatever the sample spacing
(Ackermann's formula, cached per dt). A constant d (a constant model error) leaves no steady
error; a d that changes at a rate d' leaves one of about 3 d' / w^2 [rad/s]. Commands carry
the loop's clock, samples the drivers' stamps (both ROS time); the command latency to the
actuator (a few ms) is not modelled.

At a control step the estimate of the last sample is already the state latency plus up to a
sample period old; :meth:`WheelVelocityObserver.predict` carries its rate to the step with the
same model (x- = F x + b over [sample, step], the last command held), which is what the loop
acts on (``predict_states``).

The first sample of a wheel, one after a gap longer than ``max_gap``, one not after the previous
sample, and one further from the prediction than the wheel can turn in the interval at its
``velocity_limit`` (a re-based angle, a glitch: not motion) re-initialise it: q = y, v = the
driver's velocity, d = 0.
"""

from __future__ import annotations

import bisect
import math
from typing import Dict, List, Sequence, Tuple

import numpy as np

#: Samples of command history kept (a few control periods cover any sample interval).
HISTORY = 32
#: Distinct sample spacings whose gains are cached.
GAIN_CACHE = 64


def observer_gain(dt: float, bandwidth: float) -> np.ndarray:
    """
    Return L [1, 1/s, 1/s^2] of the observer for a sample spacing ``dt`` [s].

    Ackermann: L = phi(F) O^-1 e3 with O = [C; C F; C F^2], C = [1 0 0] F, phi(z) = (z - p)^3,
    p = exp(-bandwidth dt); then eig((I - L [1 0 0]) F) = {p, p, p}.
    """
    f = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    c = f[0]
    obs = np.vstack([c, c @ f, c @ f @ f])
    p = math.exp(-bandwidth * dt)
    phi = np.linalg.matrix_power(f - p * np.eye(3), 3)
    return phi @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0]))


class WheelVelocityObserver:
    """The observer of every wheel (see the module docstring)."""

    def __init__(self, mobility: np.ndarray, bandwidth: float, max_gap: float,
                 viscous: Sequence[float] = (), coulomb: Sequence[float] = (),
                 friction_eps: float = 0.3, velocity_limit: Sequence[float] = (),
                 drive_ratio: Sequence[float] = (), load_friction: Sequence[float] = ()) -> None:
        """
        Set up the observer of ``mobility``'s wheels, none of them sampled yet.

        ``mobility``: W (n x n) [1/(kg m^2)]; ``bandwidth`` w > 0 [rad/s]; ``max_gap`` [s];
        ``viscous`` [N m s/rad], ``coulomb`` [N m], ``friction_eps`` [rad/s]: the friction it
        models (none by default); ``velocity_limit`` [rad/s] per wheel (none by default);
        ``drive_ratio`` r = k_t / k_c [-] and ``load_friction`` mu [-] per wheel: the drive's
        torque g(u, v) (1 and 0 by default: g = u).

        Raises ValueError for a W that is not square and finite, a non-positive w or gap, or a
        drive ratio or load friction that is not finite with r > 0 and 0 <= mu < 1.
        """
        w = np.asarray(mobility, dtype=float)
        if w.ndim != 2 or w.shape[0] != w.shape[1] or not np.all(np.isfinite(w)):
            raise ValueError(f'mobility must be a finite square matrix, got {w!r}')
        if not (bandwidth > 0.0 and math.isfinite(bandwidth)):
            raise ValueError(f'bandwidth must be > 0 rad/s, got {bandwidth}')
        if not max_gap > 0.0:
            raise ValueError(f'max_gap must be > 0 s, got {max_gap}')
        self.mobility = w
        self.n = w.shape[0]
        self.viscous = np.zeros(self.n) if not len(viscous) else np.asarray(viscous, float)
        self.coulomb = np.zeros(self.n) if not len(coulomb) else np.asarray(coulomb, float)
        self.friction_eps = float(friction_eps)
        self._w = w.tolist()                       # the hot path's copies, plain floats
        self._fv = self.viscous.tolist()
        self._fc = self.coulomb.tolist()
        self.velocity_limit = (np.full(self.n, math.inf) if not len(velocity_limit)
                               else np.asarray(velocity_limit, dtype=float))
        ratio = [1.0] * self.n if not len(drive_ratio) else [float(r) for r in drive_ratio]
        mu = [0.0] * self.n if not len(load_friction) else [float(m) for m in load_friction]
        if (len(ratio) != self.n or len(mu) != self.n
                or not all(math.isfinite(r) and r > 0.0 for r in ratio)
                or not all(0.0 <= m < 1.0 for m in mu)):
            raise ValueError(f'drive_ratio must be > 0 and load_friction in [0, 1), one per '
                             f'wheel, got {ratio!r} and {mu!r}')
        self.drive_ratio = ratio
        self.load_friction = mu
        self._wr = (w * np.array(ratio)).tolist()          # W_ji r_i
        self._wrm = (w * np.array(ratio) * np.array(mu)).tolist()   # W_ji r_i mu_i
        self._loaded = any(m > 0.0 for m in mu)
        self.bandwidth = float(bandwidth)
        self.max_gap = float(max_gap)
        self._gains: Dict[float, List[float]] = {}
        self.reset()

    def reset(self) -> None:
        """Forget the states and the commands (the source restarted, the loop stopped)."""
        self._x = [[0.0, 0.0, 0.0] for _ in range(self.n)]
        self._t = [-math.inf] * self.n
        self._cmd_t: List[float] = []
        self._cmd_a: List[tuple] = []

    def command(self, t: float, torque: Sequence[float]) -> None:
        """Record the wheel torques [N m] commanded at loop time ``t`` [s]."""
        if self._cmd_t and t < self._cmd_t[-1]:
            self._cmd_t.clear()            # the clock went back: a new run
            self._cmd_a.clear()
        u = [float(x) for x in torque]
        lin = [sum(w * x for w, x in zip(row, u)) for row in self._wr]
        load = ([[w * abs(x) for w, x in zip(row, u)] for row in self._wrm]
                if self._loaded else None)
        self._cmd_t.append(float(t))
        self._cmd_a.append((lin, load))        # a = lin - load s = W g(u, v), s = tanh(v/eps)
        if len(self._cmd_t) > HISTORY:
            del self._cmd_t[0]
            del self._cmd_a[0]

    def _input(self, t0: float, t1: float, j: int, sign: Sequence[float]) -> Tuple[float, float]:
        """
        Return what the commands in force over [t0, t1] add to wheel j's (angle, rate).

        The commands are held from their times on (zero before the first one): with a_k =
        (W g(u_k))_j over [s_k, e_k] (``sign``: tanh(v / eps) of every wheel, for g),
        dq = sum a_k ((t1 - s_k)^2 - (t1 - e_k)^2) / 2, dv = sum a_k (e_k - s_k).
        """
        times, cmds = self._cmd_t, self._cmd_a
        k = bisect.bisect_right(times, t0) - 1
        dq = dv = 0.0
        start = t0
        while start < t1:
            end = times[k + 1] if k + 1 < len(times) and times[k + 1] < t1 else t1
            if k >= 0:
                lin, load = cmds[k]
                a = lin[j] if load is None else lin[j] - sum(
                    c * sv for c, sv in zip(load[j], sign))
                dq += 0.5 * a * ((t1 - start) ** 2 - (t1 - end) ** 2)
                dv += a * (end - start)
            start = end
            k += 1
        return dq, dv

    def _carry(self, j: int, t0: float, t1: float) -> Tuple[float, float]:
        """
        Return wheel j's (angle, rate) carried by the model from its state at t0 to t1 [s].

        x- = F x + b over dt = t1 - t0 (the module docstring), with the friction f(v) of every
        wheel at its current estimate, held over the interval.
        """
        x = self._x[j]
        dt = t1 - t0
        eps = self.friction_eps
        v_all = [xk[1] for xk in self._x]
        sign = [math.tanh(v / eps) for v in v_all]
        dq, dv = self._input(t0, t1, j, sign)
        fric = sum(w * (fv * v + fc * sv) for w, fv, v, fc, sv in
                   zip(self._w[j], self._fv, v_all, self._fc, sign))
        dq -= 0.5 * dt * dt * fric
        dv -= dt * fric
        return x[0] + dt * (x[1] + 0.5 * dt * x[2]) + dq, x[1] + dt * x[2] + dv

    def gain(self, dt: float) -> List[float]:
        """Return the observer's gain L for a sample spacing ``dt`` [s] (cached per 10 us)."""
        key = round(dt, 5)
        gain = self._gains.get(key)
        if gain is None:
            if len(self._gains) >= GAIN_CACHE:
                self._gains.clear()
            gain = observer_gain(key, self.bandwidth).tolist()
            self._gains[key] = gain
        return gain

    def update(self, j: int, stamp: float, position: float, velocity: float) -> float:
        """Fuse wheel ``j``'s sample of ``stamp`` [s]; return its velocity estimate [rad/s]."""
        x = self._x[j]
        dt = stamp - self._t[j]
        self._t[j] = stamp
        if not 0.0 < dt <= self.max_gap:
            x[0], x[1], x[2] = position, velocity, 0.0
            return velocity
        q, v = self._carry(j, stamp - dt, stamp)
        r = position - q
        if abs(r) > self.velocity_limit[j] * dt:      # not a motion the wheel can make
            x[0], x[1], x[2] = position, velocity, 0.0
            return velocity
        g = self.gain(dt)
        x[0], x[1], x[2] = q + g[0] * r, v + g[1] * r, x[2] + g[2] * r
        return x[1]

    def predict(self, j: int, t: float) -> float:
        """
        Return wheel ``j``'s rate at ``t`` [s] from its last fused sample [rad/s].

        The estimate carried by the model over [sample, t] with the commands in force (told with
        :meth:`command`; the last one held to t) and the unmodelled acceleration held: the
        velocity the controller acts on at its step, not the sample's, which is the state latency
        plus up to a sample period old (the loop carries the position, ``predict_states``). A
        ``t`` not after the sample, or more than ``max_gap`` after it: the estimate as it is.
        """
        dt = t - self._t[j]
        if not 0.0 < dt <= self.max_gap:
            return self._x[j][1]
        return self._carry(j, self._t[j], t)[1]

    def estimate(self, j: int) -> tuple:
        """Return wheel ``j``'s (angle [rad], rate [rad/s], unmodelled acceleration [rad/s^2])."""
        return tuple(self._x[j])
