"""
Loop timing of the simulated robot: bus/link sample rates and latencies per joint group.

Pure Python (numpy), no ROS, no pybullet: the simulator node and an in-process batch runner drive
any physics object that implements :class:`Physics` through :class:`TimedLoop`. Deterministic:
all scheduling is integer arithmetic on physics-step indices, no wall clock, and the only
randomness is the seeded sensor noise. docs/loop_timing.md has the model, the defaults and
their derivation.

Time is counted in physics steps of ``dt`` seconds. Physics step ``i`` runs from instant ``i``
to instant ``i + 1`` (t = i·dt); the controller is served at the control instants
``n_k = k·K`` (``K`` = control period in steps). Per joint group g (``wheel``: the wheels behind
the base MCU on the Zigbee link; ``arm``: the arm on the Dynamixel bus), with the sample period
``P_g``, the state latency ``Ls_g`` and the command latency ``Lc_g``, all in whole steps:

* command path: the command of group g computed from the state published at ``n_k`` acts from
  physics step ``n_k + Lc_g`` on; before that the previous command acts (before the first
  command: ``initial_efforts``, zero)::

      u_g(i) = c_g(k*),   k* = max{k : k·K + Lc_g <= i}

* state path: group g is sampled at the instants ``s`` with ``s mod P_g = 0`` (the MCU's
  telemetry ticks, the bus cycles) and a sample reaches the controller ``Ls_g`` later. At a
  publish instant ``n`` the controller receives, per group, the newest delivered sample::

      sigma_g(n) = P_g · floor((n - Ls_g) / P_g)

  Before t = 0 the robot is taken as held at its initial state, so at the first instants the
  delivered samples are of the initial state (with a negative sample time).

A sample holds what the group's sensors report at its instant: positions quantised (wheel
encoders 12,000 counts/turn, MX-64 4096 counts/turn), arm velocities quantised (0.229 rpm), the
wheel velocity as the MCU computes it at its own sample instants (counts over
``encoder_velocity_window``, :class:`~vdc_mm_control.sim.sensors.EncoderVelocity`), seeded
Gaussian noise before quantisation, the effort that acted during the physics step that ended at
the sample instant (what the drivers read back as current), and for the wheels the encoder
odometry integrated from every wheel sample in order, as the host driver integrates each
telemetry frame it receives (samples are delivered in order and none is lost, so integrating at
the sample instant and showing the result at delivery is the same thing).

Stamps: a published state carries one time, the publish instant ``n·dt`` (the simulated time, the
``/clock``); the sample instant of each group is in :attr:`LoopState.sample_times`. With the
:meth:`LoopTiming.ideal` preset both are the same and the loop is exactly the zero-latency loop
(the state at the control instant, the command applied at once).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from typing import Deque, Dict, List, Optional, Protocol, Sequence, Tuple

import numpy as np

from vdc_mm_control.errors import ConfigurationError
from vdc_mm_control.sim import sensors
from vdc_mm_control.wheel_base.firmware import McuVelocityFilter

#: The joint groups, in joint order (wheels first, then the arm).
GROUPS = ('wheel', 'arm')
#: The timing quantities of a group; the node parameter is ``<group>_<quantity>``.
QUANTITIES = ('sample_period', 'state_latency', 'command_latency')
#: Tolerance of "a whole number of physics steps" [steps] (as the node's control_period check).
STEP_TOLERANCE = 1e-6

# --- Defaults: this robot's loop (derivation in docs/loop_timing.md) ---------------------------
#: Base MCU telemetry period [s] (wheel_base_protocol.md §8.1; wheel_base_driver telemetry_period).
MCU_TELEMETRY_PERIOD = 0.010
#: Wheel state latency at 115200 baud [s]: TELEMETRY 37 B x 86.8 us = 3.21 ms on the line, plus
#: the host's read, parse and publish; whole ms. No radio time (not measured).
WHEEL_STATE_LATENCY = 0.004
#: Wheel command latency at 115200 baud [s]: SET_CURRENT 10 B = 0.87 ms, plus the wait for the
#: MCU's next 1 ms tick (a setpoint is used from the next tick on) and the host; whole ms.
WHEEL_COMMAND_LATENCY = 0.002
#: Dynamixel bus cycle [s]: dynamixel_arm_driver ``rate`` 200 Hz, one SYNC READ + one SYNC WRITE.
ARM_BUS_PERIOD = 0.005
#: Arm state latency at 1 Mbps [s]: SYNC READ of 3 servos 1.13 ms on the wire, plus the U2D2's
#: latency timer (<= 1 ms when tuned) and the SDK; whole ms.
ARM_STATE_LATENCY = 0.002
#: Arm command latency at 1 Mbps [s]: the SYNC WRITE of the cycle that starts at the control
#: instant goes out after its read (read + write measured 1.61 ms median); whole ms.
ARM_COMMAND_LATENCY = 0.002


def param_name(group: str, quantity: str) -> str:
    """Return the node parameter of a group's timing quantity, e.g. ``wheel_state_latency``."""
    return f'{group}_{quantity}'


def whole_steps(value: float, dt: float, param: str, minimum: int = 0) -> int:
    """
    Return ``value`` [s] as a whole number of physics steps of ``dt`` [s].

    Refuses (ConfigurationError naming ``param``) a non-finite or negative value, one that is not
    a whole number of steps (within :data:`STEP_TOLERANCE` of a step) and one below ``minimum``
    steps.
    """
    v = float(value)
    if not math.isfinite(v) or v < 0.0:
        raise ConfigurationError(f'{param} must be a finite, non-negative time [s], got {value!r}',
                                 param=param)
    steps = v / dt
    k = int(round(steps))
    if abs(steps - k) > STEP_TOLERANCE:
        raise ConfigurationError(
            f'{param} {v:g} s is not a whole number of physics steps of {dt:g} s '
            f'({steps:.6g} steps)', param=param)
    if k < minimum:
        raise ConfigurationError(
            f'{param} {v:g} s is {k} physics steps of {dt:g} s; at least {minimum} needed',
            param=param)
    return k


def check_dt(dt: float) -> float:
    """Return the physics step ``dt`` [s] as a float; refuse a non-positive or non-finite one."""
    d = float(dt)
    if not math.isfinite(d) or d <= 0.0:
        raise ConfigurationError(f'the physics step must be positive, got {dt!r} s',
                                 param='physics_rate')
    return d


@dataclass(frozen=True)
class GroupTiming:
    """
    Timing of one joint group, in seconds.

    ``sample_period``: the bus/link update period (a sample is taken every period, on a grid that
    starts at t = 0). ``state_latency``: from a sample instant until the controller has the
    sample. ``command_latency``: from the control instant until the command acts on the joints.
    """

    sample_period: float
    state_latency: float = 0.0
    command_latency: float = 0.0

    def steps(self, dt: float, group: str) -> 'GroupSteps':
        """Return the timing in whole physics steps of ``dt``; refusals name the parameter."""
        dt = check_dt(dt)
        return GroupSteps(
            whole_steps(self.sample_period, dt, param_name(group, 'sample_period'), minimum=1),
            whole_steps(self.state_latency, dt, param_name(group, 'state_latency')),
            whole_steps(self.command_latency, dt, param_name(group, 'command_latency')))


@dataclass(frozen=True)
class GroupSteps:
    """Timing of one joint group in physics steps (see :class:`GroupTiming`)."""

    sample_period: int
    state_latency: int
    command_latency: int


@dataclass(frozen=True)
class LoopTiming:
    """The timing of both joint groups; :meth:`robot` is the default, :meth:`ideal` the option."""

    wheel: GroupTiming
    arm: GroupTiming

    @classmethod
    def robot(cls) -> 'LoopTiming':
        """
        Return this robot's loop (docs/loop_timing.md).

        Wheels: MCU telemetry every 10 ms, state 4 ms, command 2 ms (Zigbee link, 115200 baud, no
        radio time). Arm: Dynamixel bus cycle 5 ms (200 Hz), state 2 ms, command 2 ms (1 Mbps).
        """
        return cls(wheel=GroupTiming(MCU_TELEMETRY_PERIOD, WHEEL_STATE_LATENCY,
                                     WHEEL_COMMAND_LATENCY),
                   arm=GroupTiming(ARM_BUS_PERIOD, ARM_STATE_LATENCY, ARM_COMMAND_LATENCY))

    @classmethod
    def ideal(cls, control_period: float) -> 'LoopTiming':
        """
        Return the idealised loop: both groups sampled at every control instant, no latency.

        The state is that of the control instant and the command acts at once (the simulator's
        behaviour before loop timing existed, bit for bit).
        """
        g = GroupTiming(float(control_period), 0.0, 0.0)
        return cls(wheel=g, arm=g)

    @classmethod
    def from_params(cls, values: Dict[str, float]) -> 'LoopTiming':
        """Build from ``{'wheel_sample_period': ..., 'arm_command_latency': ..., ...}`` [s]."""
        return cls(**{g: GroupTiming(*(float(values[param_name(g, q)]) for q in QUANTITIES))
                      for g in GROUPS})

    def params(self) -> Dict[str, float]:
        """Return the node parameters of this timing (inverse of :meth:`from_params`)."""
        return {param_name(g, q): getattr(getattr(self, g), q) for g in GROUPS for q in QUANTITIES}

    def steps(self, dt: float) -> Dict[str, GroupSteps]:
        """Return ``{'wheel': GroupSteps, 'arm': GroupSteps}`` for physics steps of ``dt`` [s]."""
        return {g: getattr(self, g).steps(dt, g) for g in GROUPS}


# ------------------------------------------------------------------------------- commands
class CommandPipeline:
    """
    The commands on their way to the actuators: which efforts act during physics step ``i``.

    ``sizes``: joints per group (in joint order), ``latencies``: each group's command latency in
    physics steps. :meth:`submit` takes the full effort vector computed at control instant
    ``n`` (a physics-step index); group g's part acts from step ``n + latency_g`` until a later
    command of the group takes effect. :meth:`acting` is asked with non-decreasing ``i``.
    """

    def __init__(self, sizes: Sequence[int], latencies: Sequence[int],
                 initial: Optional[Sequence[float]] = None) -> None:
        if len(sizes) != len(latencies) or any(int(x) < 0 for x in list(sizes) + list(latencies)):
            raise ValueError('one non-negative size and latency per group')
        self._bounds: List[Tuple[int, int]] = []
        lo = 0
        for n in sizes:
            self._bounds.append((lo, lo + int(n)))
            lo += int(n)
        self.n = lo
        self.latencies = [int(x) for x in latencies]
        init = [0.0] * self.n if initial is None else [float(x) for x in initial]
        if len(init) != self.n:
            raise ValueError(f'initial efforts: expected {self.n} values, got {len(init)}')
        self._acting = init
        self._pending: List[Deque[Tuple[int, List[float]]]] = [deque() for _ in sizes]
        self._last_submit = -math.inf
        self._last_i = -math.inf

    def submit(self, step: int, efforts: Sequence[float]) -> None:
        """Queue the command computed at control instant ``step`` (non-decreasing)."""
        if step < self._last_submit:
            raise ValueError(f'command at step {step} after one at step {self._last_submit}')
        if len(efforts) != self.n:
            raise ValueError(f'expected {self.n} efforts, got {len(efforts)}')
        self._last_submit = step
        for (lo, hi), lat, queue in zip(self._bounds, self.latencies, self._pending):
            if hi > lo:
                queue.append((step + lat, [float(x) for x in efforts[lo:hi]]))

    def acting(self, i: int) -> List[float]:
        """Return the efforts acting during physics step ``i`` (wheels then arm)."""
        if i < self._last_i:
            raise ValueError(f'physics step {i} asked after step {self._last_i}')
        self._last_i = i
        acting = self._acting
        for (lo, hi), queue in zip(self._bounds, self._pending):
            while queue and queue[0][0] <= i:
                if acting is self._acting:
                    acting = list(acting)  # a new list: a caller may keep the old one
                acting[lo:hi] = queue.popleft()[1]
        self._acting = acting
        return acting


# ------------------------------------------------------------------------------- sensors
@dataclass(frozen=True)
class SensorConfig:
    """
    The sensors (the fields of the same names in ``SimConfig``; SI units).

    ``quantize_sensors`` false reports the true values (the wheel velocity then is the true rate,
    not the encoder's). Noise (standard deviations, seeded by ``noise_seed``) is added before
    quantisation. ``wheel_velocity_filter``: ``'mcu'`` (default) the base MCU's filter of the
    encoder counts, every physics step (= MCU tick, wheel_base_protocol.md §8.3,
    :class:`~vdc_mm_control.wheel_base.firmware.McuVelocityFilter`), reported in its 2 counts/s
    telemetry unit; ``'window'``: counts over ``encoder_velocity_window`` at the sample instants.
    """

    quantize_sensors: bool = True
    wheel_encoder_cpr: int = sensors.WHEEL_ENCODER_CPR
    arm_position_cpr: int = sensors.MX64_POSITION_CPR
    arm_velocity_unit_rpm: float = sensors.MX64_VELOCITY_UNIT_RPM
    encoder_velocity_window: float = 0.01
    wheel_velocity_filter: str = 'mcu'
    position_noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    noise_seed: int = 0


@dataclass(frozen=True)
class Sample:
    """
    One sample of one group: what its sensors report at instant ``step`` (``time`` = step·dt).

    ``effort`` acted during the physics step that ended at the instant. ``odom`` (wheel group
    only): (x, y, yaw, v, w) of the encoder odometry after integrating this sample.
    """

    step: int
    time: float
    position: List[float]
    velocity: List[float]
    effort: List[float]
    odom: Optional[Tuple[float, float, float, float, float]] = None


@dataclass
class _Group:
    name: str
    lo: int
    hi: int
    steps: GroupSteps
    delivered: Deque[Sample] = field(default_factory=deque)
    started: bool = False


class SensorPipeline:
    """
    Samples per group on the group's grid, delivered ``state_latency`` later.

    ``n_wheels`` (0 or 2) wheel joints come first, then ``n_arm`` arm joints. ``q0``/``qd0``/
    ``effort0``: the state at t = 0, which is also taken as the state at every instant before 0,
    so samples of negative time exist from the newest grid instant at or before ``-state_latency``
    (the one delivered at t = 0) on. ``odometry``: the platform's DiffDrive (or
    (wheel_radius [m], track [m], wheel_signs), A at the root origin) for the encoder odometry
    (needed with two wheels), starting at ``initial_base_pose``.
    """

    def __init__(self, n_wheels: int, n_arm: int, steps: Dict[str, GroupSteps], dt: float,
                 config: SensorConfig, q0: Sequence[float], qd0: Sequence[float],
                 effort0: Sequence[float],
                 odometry=None,
                 initial_base_pose: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        if n_wheels not in (0, 2):
            raise ValueError('n_wheels must be 0 or 2 (right, left)')
        self.dt = check_dt(dt)
        self.config = c = config
        self.n_wheels = nw = int(n_wheels)
        self.n = nw + int(n_arm)
        self.groups: List[_Group] = [
            _Group(name, lo, hi, steps[name])
            for name, lo, hi in (('wheel', 0, nw), ('arm', nw, self.n)) if hi > lo]
        self._rng = np.random.default_rng(c.noise_seed)
        self._wheel_res = sensors.TWO_PI / c.wheel_encoder_cpr
        self._arm_res = sensors.TWO_PI / c.arm_position_cpr
        self._vel_res = sensors.rpm_to_rad_s(c.arm_velocity_unit_rpm)
        self.initial_base_pose = tuple(float(v) for v in initial_base_pose)
        self._wheel_vel = None
        self._mcu_filter = None
        self._odom = None
        if c.wheel_velocity_filter not in ('mcu', 'window'):
            raise ConfigurationError(f"must be 'mcu' or 'window', got {c.wheel_velocity_filter!r}",
                                     'wheel_velocity_filter')
        if nw:
            wheel = self.groups[0]
            self._wheel_vel = sensors.EncoderVelocity(nw, c.encoder_velocity_window,
                                                      wheel.steps.sample_period * self.dt)
            if c.quantize_sensors and c.wheel_velocity_filter == 'mcu':
                ticks = 1.0 / self.dt
                if abs(ticks - round(ticks)) > 1e-6:
                    raise ConfigurationError('the MCU velocity filter ticks with the physics: '
                                             'a whole number of steps per second is needed',
                                             'physics_rate')
                self._mcu_filter = McuVelocityFilter(nw, int(round(ticks)))
                self._mcu_filter.update(self._counts(q0[:nw]))
            if odometry is None:
                raise ValueError('two wheels need odometry (a DiffDrive, or '
                                 '(wheel_radius, track, wheel_signs))')
            self._odom = sensors.EncoderOdometry.of(odometry)
        # The samples before t = 0 (of the initial state) and at t = 0, oldest first.
        first = {g.name: -_ceil_div(g.steps.state_latency, g.steps.sample_period)
                 * g.steps.sample_period for g in self.groups}
        instants = sorted({m for g in self.groups
                           for m in range(first[g.name], 1, g.steps.sample_period)})
        for m in instants:
            due = [g for g in self.groups
                   if m >= first[g.name] and m % g.steps.sample_period == 0]
            self._sample(m, due, q0, qd0, effort0)

    @property
    def needs_ticks(self) -> bool:
        """Return whether :meth:`tick` must see the wheel angles at every physics step."""
        return self._mcu_filter is not None

    def _counts(self, angles: Sequence[float]) -> List[int]:
        res = self._wheel_res
        return [int(math.copysign(math.floor(abs(a / res) + 0.5), a)) for a in angles]

    def tick(self, q_wheels: Sequence[float]) -> None:
        """Run the MCU's velocity filter on the true wheel angles of this physics instant."""
        self._mcu_filter.update(self._counts(q_wheels))

    def due(self, m: int) -> bool:
        """Return whether any group samples at instant ``m``."""
        return any(m % g.steps.sample_period == 0 for g in self.groups)

    def sense(self, m: int, q: Sequence[float], qd: Sequence[float],
              effort: Sequence[float]) -> None:
        """
        Sample every group due at instant ``m`` from the true ``q``, ``qd`` and ``effort``.

        Noise is drawn for the joints of the groups sampled now, positions then velocities (with
        both groups due: all joints, as the simulator always did).
        """
        due = [g for g in self.groups if m % g.steps.sample_period == 0]
        if due:
            self._sample(m, due, q, qd, effort)

    def _sample(self, m: int, due: List[_Group], q: Sequence[float], qd: Sequence[float],
                effort: Sequence[float]) -> None:
        c = self.config
        idx = [j for g in due for j in range(g.lo, g.hi)]
        q_meas = [float(q[j]) for j in idx]
        qd_meas = [float(qd[j]) for j in idx]
        if c.position_noise_std > 0.0:
            q_meas = (np.array(q_meas)
                      + self._rng.normal(0.0, c.position_noise_std, len(idx))).tolist()
        if c.velocity_noise_std > 0.0:
            qd_meas = (np.array(qd_meas)
                       + self._rng.normal(0.0, c.velocity_noise_std, len(idx))).tolist()
        t = m * self.dt
        at = 0
        for g in due:
            k = g.hi - g.lo
            pos = q_meas[at:at + k]
            vel = qd_meas[at:at + k]
            at += k
            odom = None
            if g.name == 'wheel':
                if c.quantize_sensors:
                    res = self._wheel_res
                    pos = [sensors.quantize_scalar(x, res) for x in pos]
                    if self._mcu_filter is not None:
                        unit = McuVelocityFilter.TELEMETRY_UNIT * res
                        vel = [self._mcu_filter.telemetry(i) * unit for i in range(k)]
                    elif g.started:
                        vel = self._wheel_vel.update(t, pos).tolist()
                    else:
                        self._wheel_vel.reset(t, pos)
                        vel = [0.0] * k
                o = self._odom
                if g.started:
                    o.update(pos[0], pos[1], vel[0], vel[1])
                else:
                    x0, y0, yaw0 = self.initial_base_pose
                    o.reset(pos[0], pos[1], x0, y0, yaw0)
                odom = (o.x, o.y, o.yaw, o.v, o.w)
            elif c.quantize_sensors:
                pos = [sensors.quantize_scalar(x, self._arm_res) for x in pos]
                vel = [sensors.quantize_scalar(x, self._vel_res) for x in vel]
            g.started = True
            g.delivered.append(Sample(m, t, pos, vel, [float(x) for x in effort[g.lo:g.hi]],
                                      odom))

    def delivered(self, n: int) -> Dict[str, Sample]:
        """Return, per group, the newest sample delivered by instant ``n`` (non-decreasing)."""
        out = {}
        for g in self.groups:
            queue, lat = g.delivered, g.steps.state_latency
            while len(queue) > 1 and queue[1].step + lat <= n:
                queue.popleft()
            if queue[0].step + lat > n:
                raise ValueError(f'no {g.name} sample delivered by step {n}')
            out[g.name] = queue[0]
        return out


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


# ------------------------------------------------------------------------------- the loop
@dataclass
class Truth:
    """
    The physics at one instant (SI units; joints wheels first, then the arm).

    Base pose/twist of base_link (position xyz, quaternion xyzw, velocities in base_link axes),
    the tool point in the world frame (NaN: none), the wheels' (longitudinal, lateral) slip.
    """

    position: Sequence[float]
    velocity: Sequence[float]
    base_position: Sequence[float] = (0.0, 0.0, 0.0)
    base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0)
    base_linear_velocity: Sequence[float] = (0.0, 0.0, 0.0)
    base_angular_velocity: Sequence[float] = (0.0, 0.0, 0.0)
    ee_position: Sequence[float] = (math.nan, math.nan, math.nan)
    wheel_slip: Optional[Sequence[Sequence[float]]] = None


class Physics(Protocol):
    """
    What :class:`TimedLoop` needs from a simulated robot (PybulletRobot, a test plant, ...).

    ``dt``: the physics step [s]. ``physics_step(efforts)``: advance exactly one step with these
    joint efforts [N·m] (wheels then arm) held over it; return the efforts actually applied
    (clamped to the limits, or whatever the actuator model delivered). ``joints()``: the true
    joint positions and velocities now (called at every sample instant, keep it cheap).
    ``truth()``: everything now (called at every publish instant).
    """

    dt: float

    def physics_step(self, efforts: Sequence[float]) -> Sequence[float]:
        """Advance one physics step; return the applied efforts."""

    def joints(self) -> Tuple[Sequence[float], Sequence[float]]:
        """Return the true joint positions and velocities."""

    def truth(self) -> Truth:
        """Return the true state."""


@dataclass
class LoopState:
    """
    What the simulator publishes at instant ``time`` (the publish instant, = the stamp).

    Field names as ``SimState``. ``position``/``velocity``/``effort``: the newest delivered
    sample of each group (joint order); ``odom`` (x, y, yaw, v, w): the encoder odometry of the
    newest delivered wheel sample; ``sample_times``: each group's sample instant [s] (the
    ``true_*`` and ``base_*`` fields and ``ee_position`` are the physics at ``time``).
    ``applied_effort``: what acted during the last physics step.
    """

    time: float
    names: List[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    true_position: np.ndarray
    true_velocity: np.ndarray
    odom: np.ndarray
    base_position: np.ndarray
    base_orientation: np.ndarray
    base_linear_velocity: np.ndarray
    base_angular_velocity: np.ndarray
    ee_position: np.ndarray
    wheel_slip: np.ndarray
    sample_times: Dict[str, float]
    applied_effort: np.ndarray
    localization: List[Tuple[float, np.ndarray]] = field(default_factory=list)


class TimedLoop:
    """
    The lockstep loop of :class:`Physics` with per-group sample rates and latencies.

    ``names``: the joints, ``n_wheels`` (0 or 2) wheels first. ``control_period`` [s] and the
    ``timing`` must be whole numbers of physics steps (ConfigurationError naming the parameter
    otherwise). :meth:`state` is the state published at the current control instant;
    :meth:`step` takes the command pair computed from it, runs one control period (or
    :attr:`tick` steps, the real-time simulator's) and returns the next state. ``odometry``: the
    DiffDrive (or (wheel_radius, track, wheel_signs)), needed with two wheels. :attr:`tick`
    [steps]: the greatest common divisor of the groups' sample periods, the finest bus or link
    cycle (5 ms with this robot's timing: the arm's bus cycle; the control period with
    :meth:`LoopTiming.ideal`).
    ``localization`` (optional): a world pose source
    (:class:`~vdc_mm_control.sim.localization.LocalizationSource`) sampled on the physics grid;
    the samples it delivers by a publish instant are in :attr:`LoopState.localization`.
    """

    def __init__(self, physics: Physics, names: Sequence[str], n_wheels: int,
                 control_period: float, timing: Optional[LoopTiming] = None,
                 sensor_config: SensorConfig = SensorConfig(),
                 odometry=None,
                 initial_base_pose: Sequence[float] = (0.0, 0.0, 0.0),
                 initial_efforts: Optional[Sequence[float]] = None,
                 localization=None) -> None:
        self.physics = physics
        self.dt = dt = check_dt(physics.dt)
        self.names = list(names)
        self.n = n = len(self.names)
        self.n_wheels = nw = int(n_wheels)
        if nw not in (0, 2) or n < nw:
            raise ValueError('n_wheels must be 0 or 2 (right, left), and at most the joints')
        self.substeps = whole_steps(control_period, dt, 'control_period', minimum=1)
        self.control_period = self.substeps * dt
        self.timing = LoopTiming.robot() if timing is None else timing
        self.steps = self.timing.steps(dt)
        present = [g for g, size in zip(GROUPS, (nw, n - nw)) if size]
        self.tick = math.gcd(*(self.steps[g].sample_period for g in present))
        effort0 = [0.0] * n if initial_efforts is None else [float(x) for x in initial_efforts]
        if len(effort0) != n:
            raise ValueError(f'initial_efforts: expected {n} values, got {len(effort0)}')
        self.commands = CommandPipeline(
            (nw, n - nw), (self.steps['wheel'].command_latency,
                           self.steps['arm'].command_latency), effort0)
        q0, qd0 = physics.joints()
        self.sensors = SensorPipeline(nw, n - nw, self.steps, dt, sensor_config, q0, qd0,
                                      effort0, odometry, initial_base_pose)
        self._step = 0
        self._applied = list(effort0)
        self.localization = localization
        self._locate(0)
        self._state = self._publish()

    @property
    def time(self) -> float:
        """Return the simulated time [s] (the current publish instant)."""
        return self._step * self.dt

    @property
    def physics_steps(self) -> int:
        """Return the number of physics steps run so far."""
        return self._step

    @property
    def at_control_instant(self) -> bool:
        """Return whether the current publish instant is a control instant (whole periods)."""
        return self._step % self.substeps == 0

    def state(self) -> LoopState:
        """Return the state published at the current control instant."""
        return self._state

    def step(self, efforts: Sequence[float], steps: Optional[int] = None) -> LoopState:
        """
        Take the command pair [N·m] (wheels then arm) for the current state; run one period.

        ``steps``: run that many physics steps instead of one control period (the real-time
        simulator runs :attr:`tick` steps with the newest command, as the drivers send it at
        each bus cycle; the command acts from its group's command latency after the current
        instant, as any command). Non-finite or wrong-length efforts, or ``steps`` < 1, raise
        ValueError and nothing is applied.
        """
        tau = [float(x) for x in efforts]
        if len(tau) != self.n or not all(math.isfinite(x) for x in tau):
            raise ValueError(f'expected {self.n} finite efforts, got {efforts!r}')
        count = self.substeps if steps is None else int(steps)
        if count < 1 or (steps is not None and count != steps):
            raise ValueError(f'steps must be a whole number >= 1, got {steps!r}')
        physics, commands, sensors_ = self.physics, self.commands, self.sensors
        commands.submit(self._step, tau)
        i = self._step
        applied = self._applied
        ticks, nw = sensors_.needs_ticks, self.n_wheels
        for _ in range(count):
            applied = physics.physics_step(commands.acting(i))
            i += 1
            due = sensors_.due(i)
            if due or ticks:
                q, qd = physics.joints()
                if ticks:
                    sensors_.tick(q[:nw])
                if due:
                    sensors_.sense(i, q, qd, applied)
            self._locate(i)
        self._step = i
        self._applied = applied
        self._state = self._publish()
        return self._state

    def _locate(self, i: int) -> None:
        loc = self.localization
        if loc is not None and loc.due(i):
            tr = self.physics.truth()
            x, y, z, w = tr.base_orientation
            yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            loc.sense(i, (tr.base_position[0], tr.base_position[1], yaw))

    def _publish(self) -> LoopState:
        n = self._step
        samples = self.sensors.delivered(n)
        pos: List[float] = []
        vel: List[float] = []
        eff: List[float] = []
        for g in GROUPS:
            s = samples.get(g)
            if s is not None:
                pos += s.position
                vel += s.velocity
                eff += s.effort
        wheel = samples.get('wheel')
        if wheel is not None:
            odom = np.array(wheel.odom)
        else:
            odom = np.array(list(self.sensors.initial_base_pose) + [0.0, 0.0], dtype=float)
        tr = self.physics.truth()
        slip = (np.zeros((self.n_wheels, 2)) if tr.wheel_slip is None
                else np.array(tr.wheel_slip, dtype=float))
        return LoopState(
            time=n * self.dt, names=self.names, position=np.array(pos), velocity=np.array(vel),
            effort=np.array(eff), true_position=np.array(tr.position, dtype=float),
            true_velocity=np.array(tr.velocity, dtype=float), odom=odom,
            base_position=np.array(tr.base_position, dtype=float),
            base_orientation=np.array(tr.base_orientation, dtype=float),
            base_linear_velocity=np.array(tr.base_linear_velocity, dtype=float),
            base_angular_velocity=np.array(tr.base_angular_velocity, dtype=float),
            ee_position=np.array(tr.ee_position, dtype=float), wheel_slip=slip,
            sample_times={g: s.time for g, s in samples.items()},
            applied_effort=np.array(self._applied, dtype=float),
            localization=([] if self.localization is None
                          else self.localization.delivered(n)))
