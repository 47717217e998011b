"""
Sampled-data stability of a joint-space control law on a robot, linearised about a slow slide.

The question this answers: does a gain set stay stable when the controller runs every ``T``
seconds on states that are already old and its torques act later still (the loop timing of
docs/loop_timing.md)? The continuous-time argument of docs/vdc_math.md section 7 says nothing
about that; this module computes the answer for the linearised loop.

Plant (posture q0 frozen, every joint sliding at v0 so that Coulomb friction has a constant sign
and drops out of the linearisation; docs/vdc_core.md, "Sampled-data stability")::

    M dv/dt = tau - G dq - D v,   M = M_red(q0) + diag(A),   G = d h / d q,   D = d h / d qd + f_v

with M_red, h the rigid-body reduced dynamics of :class:`~vdc_mm_control.core.model.RobotModel`
and A, f_v the actuators' armature and viscous friction. Controller: any
``update(q, qd, q_d, qd_d, qdd_d, dt)`` (VDC with adaptation off, PD, computed torque),
linearised by central differences about (q0, v0) with the reference q_d = q0, qd_d = v0::

    tau = tau0 + Kq dq_meas + Kv dv_meas

Timing, in physics steps of ``h`` (the model of :mod:`vdc_mm_control.sim.loop_timing`): control
instants n_k = k K; joint j is sampled at the instants s with s mod P_j = 0 and its newest sample
older than its state latency Ls_j is used, sigma_j(n) = P_j floor((n - Ls_j) / P_j), carried to
n_k with its velocity when ``predict`` (dq = q(s) + (n_k - s) h v(s)); the command computed at
n_k acts from n_k + Lc_j on, zero-order held. Over physics steps the plant is discretised exactly
(matrix exponential), so the only approximations are the linearisation and what the loop-timing
model itself leaves out (quantisation, the wheel velocity filter, torque limits).

With a wheel velocity observer (:mod:`vdc_mm_control.control.wheel_velocity`; ``observer``)
the first nw joints' velocities are its estimates: its state [q^, v^, d^] per wheel is part of
the loop's state; at each instant a wheel sample arrives (s = n - Ls_j, s mod P_j = 0) it is
propagated over [s - P_j, s] with the commands in force by the instants they were computed at,
a = W u (exactly, per physics step), its friction linearised about the slide (the slope
f_v + f_c sech^2(v0 / eps) / eps, through W on the estimates), and corrected by q(s) with its
gain L; the command then uses v^ (and, when ``predict``, q(s) + (n - s) h v^ and v^ carried
to n with the commands in force, as the controller's loop does).

The loop is periodic over L control periods (L K a multiple of every P_j); its monodromy matrix
maps the stacked plant-state history and the pending commands at n_0 to those at n_L. The loop
is asymptotically stable iff the spectral radius r of that matrix is < 1; ``rate`` = ln(r) / (L K
h) is the growth (> 0) or decay (< 0) rate of the slowest mode [1/s].
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, NamedTuple, Optional, Sequence, Tuple

import numpy as np

#: Joint speed of the slide the loop is linearised about [rad/s or m/s].
SLIDE_VELOCITY = 0.2
#: Central-difference step of the linearisations.
FD_STEP = 1e-6


@dataclass(frozen=True)
class LoopDelays:
    """
    Loop timing in physics steps of ``h`` [s] (see the module docstring).

    period: control period K [steps]; sample_period, state_latency, command_latency: per joint
    P_j >= 1, Ls_j >= 0, Lc_j >= 0 [steps]; predict: carry samples to the control instant.
    """

    h: float
    period: int
    sample_period: Tuple[int, ...]
    state_latency: Tuple[int, ...]
    command_latency: Tuple[int, ...]
    predict: bool = True

    @classmethod
    def ideal(cls, h: float, period: int, n: int) -> 'LoopDelays':
        """Return the zero-latency loop: the state at the control instant, acting at once."""
        return cls(h, period, (1,) * n, (0,) * n, (0,) * n, False)

    @classmethod
    def of_groups(cls, h: float, period: int, n_wheels: int, n: int, wheel, arm,
                  predict: bool = True) -> 'LoopDelays':
        """
        Return the delays of a loop with a wheel and an arm group.

        ``wheel``/``arm``: anything with ``sample_period``, ``state_latency`` and
        ``command_latency`` in steps (e.g. ``LoopTiming.steps(h)[group]`` of the simulator).
        """
        def per_joint(attr: str) -> Tuple[int, ...]:
            return ((int(getattr(wheel, attr)),) * n_wheels
                    + (int(getattr(arm, attr)),) * (n - n_wheels))
        return cls(h, period, per_joint('sample_period'), per_joint('state_latency'),
                   per_joint('command_latency'), predict)


class ObserverModel(NamedTuple):
    """
    The wheel velocity observer as the analysis sees it (linearised).

    mobility: W (nw x nw) [1/(kg m^2)]; gain: a callable dt [s] -> L (3,); slope: its
    friction's d tau / d v per wheel [N m s/rad] at the slide.
    """

    mobility: np.ndarray
    gain: Callable[[float], np.ndarray]
    slope: np.ndarray

    @classmethod
    def of(cls, observer, slide: float = SLIDE_VELOCITY) -> 'ObserverModel':
        """
        Return the model of a WheelVelocityObserver linearised at the slide [rad/s].

        Anything with its ``mobility``, ``viscous``, ``coulomb``, ``friction_eps`` and
        ``gain(dt)`` will do (the core does not import the control layer).
        """
        eps = observer.friction_eps
        slope = observer.viscous + observer.coulomb * (1.0 - math.tanh(slide / eps) ** 2) / eps
        return cls(np.asarray(observer.mobility, dtype=float),
                   lambda dt: np.asarray(observer.gain(dt)), np.asarray(slope))


@dataclass(frozen=True)
class Stability:
    """
    Result of :func:`analyse`.

    radius: spectral radius per control period; rate: growth (> 0) or decay (< 0) rate of the
    slowest mode [1/s]; frequency: that mode's oscillation frequency [Hz] (the Nyquist frequency
    1 / (2 T) for a mode that flips sign every period); joint: the joint index holding most of
    its kinetic energy; kq, kv, mass: the linearisation.
    """

    radius: float
    rate: float
    frequency: float
    joint: int
    kq: np.ndarray
    kv: np.ndarray
    mass: np.ndarray

    @property
    def stable(self) -> bool:
        """Return whether every mode of the sampled loop decays."""
        return self.radius < 1.0


def expm(a: np.ndarray) -> np.ndarray:
    """Return exp(a) by scaling and squaring with a degree-20 Taylor series."""
    a = np.asarray(a, dtype=float)
    norm = float(np.linalg.norm(a, 1))
    squarings = max(0, int(math.ceil(math.log2(norm))) + 1) if norm > 0.5 else 0
    x = a / (2.0 ** squarings)
    term = np.eye(a.shape[0])
    result = term.copy()
    for k in range(1, 21):
        term = term @ x / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def discretise(a: np.ndarray, b: np.ndarray, h: float) -> Tuple[np.ndarray, np.ndarray]:
    """Return (Phi, Gamma) of dx/dt = a x + b u with u held constant over h [s]."""
    nx, nu = b.shape
    aug = np.zeros((nx + nu, nx + nu))
    aug[:nx, :nx] = a
    aug[:nx, nx:] = b
    e = expm(aug * h)
    return e[:nx, :nx], e[:nx, nx:]


def linearise_controller(update: Callable, q0: np.ndarray, v0: np.ndarray,
                         dt: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (Kq, Kv) = d tau / d q, d tau / d qd of ``update`` at (q0, v0), reference (q0, v0, 0).

    ``update`` must be a static map (adaptation off).
    """
    n = q0.size
    zero = np.zeros(n)
    kq = np.zeros((n, n))
    kv = np.zeros((n, n))
    for j in range(n):
        d = np.zeros(n)
        d[j] = FD_STEP
        kq[:, j] = (np.asarray(update(q0 + d, v0, q0, v0, zero, dt))
                    - np.asarray(update(q0 - d, v0, q0, v0, zero, dt))) / (2 * FD_STEP)
        kv[:, j] = (np.asarray(update(q0, v0 + d, q0, v0, zero, dt))
                    - np.asarray(update(q0, v0 - d, q0, v0, zero, dt))) / (2 * FD_STEP)
    return kq, kv


def linearise_plant(model, q0: np.ndarray,
                    v0: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (M, G, D) of the robot (rigid bodies + armature + viscous friction) at (q0, v0)."""
    n = q0.size
    data = model.pin_model.createData()
    mred, _ = model.reduced_dynamics(q0, v0, data)
    theta = np.array([model.actuator_theta(k) for k in range(n)])
    mass = mred + np.diag(theta[:, 0])
    g = np.zeros((n, n))
    d = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = FD_STEP
        g[:, j] = (model.reduced_dynamics(q0 + e, v0, data)[1]
                   - model.reduced_dynamics(q0 - e, v0, data)[1]) / (2 * FD_STEP)
        d[:, j] = (model.reduced_dynamics(q0, v0 + e, data)[1]
                   - model.reduced_dynamics(q0, v0 - e, data)[1]) / (2 * FD_STEP)
    return mass, g, d + np.diag(theta[:, 1])


def monodromy(mass: np.ndarray, g: np.ndarray, d: np.ndarray, kq: np.ndarray, kv: np.ndarray,
              delays: LoopDelays,
              observer: Optional[ObserverModel] = None) -> Tuple[np.ndarray, int]:
    """
    Return (the monodromy matrix of the sampled loop, L: the control periods it spans).

    State: the plant states [dq, dv] at the instants n_0 - H .. n_0 (H: the oldest sample a
    joint can use), the last m commands (m: the most commands in flight at once, or that an
    observer interval reaches back to) and the observer's states.
    """
    n = mass.shape[0]
    big_k = int(delays.period)
    p = [int(v) for v in delays.sample_period]
    ls = [int(v) for v in delays.state_latency]
    lc = [int(v) for v in delays.command_latency]
    if big_k < 1 or min(p) < 1 or min(ls) < 0 or min(lc) < 0:
        raise ValueError('period and sample periods must be >= 1, latencies >= 0 [steps]')
    cycles = 1
    for pj in p:
        need = pj // math.gcd(pj, big_k)
        cycles = cycles * need // math.gcd(cycles, need)
    hist = max(lj + pj - 1 for lj, pj in zip(ls, p))
    pending = max(lc) // big_k + 1
    nw = 0 if observer is None else observer.mobility.shape[0]
    if nw:
        pending = max(pending, (max(ls[:nw]) + max(p[:nw])) // big_k + 2)
    minv = np.linalg.inv(mass)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ g, -minv @ d]])
    b = np.vstack([np.zeros((n, n)), minv])
    phi, gamma = discretise(a, b, delays.h)
    nz = (hist + 1) * 2 * n + pending * n + 3 * nw
    # every column of the identity is one initial augmented state: simulate them all at once
    states = {}
    eye = np.eye(nz)
    for back in range(hist + 1):          # states[i] for i = -hist .. 0
        states[-back] = eye[back * 2 * n:(back + 1) * 2 * n]
    commands = {}
    off = (hist + 1) * 2 * n
    for back in range(1, pending + 1):    # commands[k] for k = -pending .. -1
        commands[-back] = eye[off + (back - 1) * n:off + back * n]
    obs_off = off + pending * n
    obs = [eye[obs_off + 3 * j:obs_off + 3 * j + 3] for j in range(nw)]    # [q^, v^, d^] rows
    h = delays.h
    cols = np.arange(n)
    for i in range(cycles * big_k):
        for j in range(nw):
            if (i - ls[j]) % p[j] == 0:       # wheel j's sample s arrives: the observer fuses it
                obs[j] = _observe(observer, j, i - ls[j], p[j], h, big_k, states, commands, obs)
        if i % big_k == 0:
            k = i // big_k
            cmd = np.zeros((n, nz))
            for j in range(n):
                s = p[j] * ((i - ls[j]) // p[j])
                x = states[s]
                v = obs[j][1] if j < nw else x[n + j]
                q_meas = x[j] + ((i - s) * h * v if delays.predict else 0.0)
                if j < nw and delays.predict:
                    v = _carried_rate(observer, j, s, i, h, big_k, commands, obs)
                cmd += np.outer(kq[:, j], q_meas) + np.outer(kv[:, j], v)
            commands[k] = cmd
        u = np.vstack([commands[(i - lc[j]) // big_k][j] for j in cols])
        states[i + 1] = phi @ states[i] + gamma @ u
    end = cycles * big_k
    rows = [states[end - back] for back in range(hist + 1)]
    rows += [commands[cycles - back] for back in range(1, pending + 1)]
    rows += [obs[j] for j in range(nw)]
    return np.vstack(rows), cycles


def _carried_rate(observer: ObserverModel, j: int, s: int, n: int, h: float, big_k: int,
                  commands: dict, obs: list) -> np.ndarray:
    """
    Return wheel j's rate row carried from its sample s to the control instant n.

    v^ + (n - s) h (d^ - f) + sum of W u h over the physics steps of [s, n), u the commands held
    by the instants they were computed at (as ``WheelVelocityObserver.predict``).
    """
    w = observer.mobility
    dv = np.zeros_like(obs[j][1])
    for m in range(s, n):
        dv += (w[j] @ commands[m // big_k][:w.shape[0]]) * h
    fric = sum(w[j, k] * observer.slope[k] * obs[k][1] for k in range(w.shape[0]))
    return obs[j][1] + (n - s) * h * (obs[j][2] - fric) + dv


def _observe(observer: ObserverModel, j: int, s: int, period: int, h: float, big_k: int,
             states: dict, commands: dict, obs: list) -> np.ndarray:
    """Return wheel j's observer rows after fusing the sample of instant s (see the module)."""
    dt = period * h
    w = observer.mobility
    dq = np.zeros_like(obs[j][0])
    dv = np.zeros_like(dq)
    for m in range(s - period, s):            # the commands held over physics step m
        a = w[j] @ commands[m // big_k][:w.shape[0]]
        dq += a * (2 * (s - m) - 1) * h * h / 2
        dv += a * h
    fric = sum(w[j, k] * observer.slope[k] * obs[k][1] for k in range(w.shape[0]))
    q_hat, v_hat, d_hat = obs[j]
    q_pred = q_hat + dt * v_hat + 0.5 * dt * dt * (d_hat - fric) + dq
    v_pred = v_hat + dt * (d_hat - fric) + dv
    gain = observer.gain(dt)
    r = states[s][j] - q_pred
    return np.vstack([q_pred + gain[0] * r, v_pred + gain[1] * r, d_hat + gain[2] * r])


def analyse(model, update: Callable, delays: LoopDelays, q0: Sequence[float],
            slide: float = SLIDE_VELOCITY, observer=None) -> Stability:
    """
    Linearise ``update`` on ``model`` at q0 sliding at ``slide`` and return its stability.

    ``observer``: the controller's WheelVelocityObserver (the wheels' velocities are its
    estimates), or None (the sampled velocities).
    """
    q0 = np.asarray(q0, dtype=float)
    v0 = np.full(q0.size, float(slide))
    dt = delays.period * delays.h
    kq, kv = linearise_controller(update, q0, v0, dt)
    mass, g, d = linearise_plant(model, q0, v0)
    obs = None if observer is None else ObserverModel.of(observer, slide)
    mono, cycles = monodromy(mass, g, d, kq, kv, delays, obs)
    values, vectors = np.linalg.eig(mono)
    worst = int(np.argmax(np.abs(values)))
    radius = float(abs(values[worst]))
    r_step = radius ** (1.0 / cycles)
    rate = math.log(max(r_step, 1e-300)) / dt
    frequency = abs(float(np.angle(values[worst]))) / (2 * math.pi * cycles * dt)
    n = q0.size
    velocity = vectors[n:2 * n, worst]       # the mode's joint rates at n_0
    energy = np.abs(velocity) ** 2 * np.diag(mass)
    return Stability(r_step, rate, frequency, int(np.argmax(energy)), kq, kv, mass)
