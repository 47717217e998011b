"""
The controller's loop without ROS: inputs, safety modes, the reference, one control step.

The ``vdc_controller`` node (and the in-process batch runner) feed it joint states, trajectories,
the e-stop and the enable switch, and call :meth:`ControlLoop.step` once per control instant; it
returns the efforts to command and why. Modes (:class:`Mode`), in order of precedence:

* ``waiting``: a joint has never been received: zero effort.
* ``stale``: the arm's states are too old, by their stamps or (``wall_clock_staleness``, timer
  mode) by the wall clock, or stamped in the future: zero wheel effort, and the arm, without
  feedback, the static torque (gravity) at the pose it had when its states went stale
  (:meth:`ControlLoop.stop_for_stale_inputs`): it stays there instead of falling. Only the
  wheels' states stale: zero wheel effort and the arm held (with feedback).
* ``estop`` / ``disabled``: zero effort (``/emergency_stop``, ``~/enable``).
* ``hold``: the arm holds the pose it had when the hold began, through the configured control law
  (gravity compensation plus feedback), with zero wheel effort and adaptation frozen. Entered
  before the first trajectory (when ``hold_before_trajectory``), after an e-stop release, after
  ``~/enable`` comes back and after stale inputs recover; the trajectory that was running is
  dropped then (a new one must be sent: nothing moves by itself after a stop).
* ``tracking``: a trajectory, blended in from the reference tracked before
  (:mod:`vdc_mm_control.control.reference`): no step at its start.

Adaptation is frozen while holding, while any joint sits within ``limit_margin`` of a position
limit and (inside :class:`~vdc_mm_control.core.vdc.VdcController`) in a step whose torque exceeds
an effort limit; the projection keeps the estimates in their bounds in any case.

The wheels' velocities are, with a :class:`~vdc_mm_control.control.wheel_velocity.
WheelVelocityObserver` (``wheel_observer``), its estimates from the sampled angles and the
torques this loop commanded, not the drivers' differentiated counts; with ``predict_states``
carried to the step's time by the observer's model.

A joint state stamped earlier than the previous one of the same joint means that its source
restarted (a new simulation, a rebooted driver), and so does the loop's clock jumping back
(:meth:`ControlLoop.clock_went_back`): every state, the reference and the pending trajectory are
forgotten and the loop starts over (``waiting``, then ``hold``).

Times: ``t`` [s] is the loop's clock (the node's ROS clock in timer mode, the state's stamp in
on_state mode); ``wall`` [s] is a monotonic wall clock, so that a dead ``/clock`` cannot hide stale
inputs in timer mode. In on_state (lockstep) mode every step is driven by a state, the plant waits
for the answer, and the wall time between two messages says nothing about the plant: there the
stamps alone judge staleness, so that a run does not depend on how loaded the machine is (a
100 ms pause of the process between two groups' messages would otherwise zero one step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import enum
from typing import Optional, Sequence

import numpy as np

from vdc_mm_control.control.joint_states import JointStateBuffer
from vdc_mm_control.control.reference import (BlendSettings, HoldReference, TrajectoryReference,
                                              validate_trajectory)
from vdc_mm_control.control.wheel_velocity import WheelVelocityObserver
from vdc_mm_control.control.world_correction import (compose, WorldCorrection,
                                                     WorldCorrectionSettings)
from vdc_mm_control.errors import MessageError
from vdc_mm_control.logs import LogFn, no_log


class Mode(str, enum.Enum):
    """What the loop does in a step (see the module docstring)."""

    WAITING = 'waiting'
    STALE = 'stale'
    ESTOP = 'estop'
    DISABLED = 'disabled'
    FAULT = 'fault'
    HOLD = 'hold'
    TRACKING = 'tracking'


@dataclass
class LoopSettings:
    """
    Settings of :class:`ControlLoop` (SI units).

    control_period: nominal period [s] (the dt of the first step, and of steps whose measured dt
    is implausible). input_timeout: states older than this [s] (stamp, or wall clock with
    wall_clock_staleness) are stale. wall_clock_staleness: judge the age by the wall clock too
    (timer mode; off in on_state mode, see the module docstring).
    future_tolerance: a stamp further ahead of the loop's clock than this [s] is stale.
    hold_before_trajectory: hold the arm before the first trajectory (hardware, real time); False
    publishes nothing before it (a lockstep simulation does not advance meanwhile).
    limit_margin: adaptation freezes within this distance [rad or m] of a position limit.
    predict_states: carry each joint's sampled position to the loop's time with its sampled
    velocity, q(t) = q_s + qd_s clip(t - t_s, 0, T) (T = control_period), when
    |t - t_s| <= input_timeout (the drivers sample at their own rates: 100 Hz telemetry against
    a 66.7 Hz loop makes the sample age vary). Never backwards: a sample stamped after the
    loop's clock (a ROS clock that lags the drivers' stamps, e.g. /clock under load) is used
    as it is; carried back it would add that lag to the loop's delay. Never further than one
    period: the prediction acts as extra velocity feedback, lambda (t - t_s) times the velocity
    gain, at most lambda T (0.23 for the shipped arm gains). With a wheel observer the wheels'
    rates are carried too, by its model with the torques in force
    (:meth:`~vdc_mm_control.control.wheel_velocity.WheelVelocityObserver.predict`); the arm's
    rates are the sampled ones.
    """

    control_period: float = 0.015
    input_timeout: float = 0.1
    future_tolerance: float = 0.02
    hold_before_trajectory: bool = True
    blend: BlendSettings = field(default_factory=BlendSettings)
    limit_margin: float = 0.02
    predict_states: bool = True
    wall_clock_staleness: bool = True
    world: WorldCorrectionSettings = field(default_factory=WorldCorrectionSettings)


@dataclass
class StepResult:
    """The outcome of one step: what to command, why, and the signals for monitoring."""

    t: float
    mode: Mode
    reason: str
    publish: bool
    efforts: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_d: Optional[np.ndarray] = None
    qd_d: Optional[np.ndarray] = None
    q_plan: Optional[np.ndarray] = None
    saturated: bool = False
    adaptation_frozen: str = ''
    blend_remaining: float = 0.0


class ControlLoop:
    """
    One controller's loop: joint order of ``names`` (wheels first, then the arm).

    ``controller`` has ``update(q, qd, q_d, qd_d, qdd_d, dt) -> tau`` (VDC or a baseline) and may
    have ``adaptation_enabled``. ``effort_limits`` [N m or N] saturate the output; ``lower``/
    ``upper`` and ``velocity_limits`` are the joint limits trajectories are checked against.
    ``kin`` (a MobileManipulatorKinematics, optional) enables the end-effector monitor and, on a
    differential-drive base, the world-frame correction (:attr:`world`).
    """

    def __init__(self, names: Sequence[str], n_wheels: int, controller,
                 effort_limits: Sequence[float], lower: Sequence[float], upper: Sequence[float],
                 velocity_limits: Sequence[float], settings: LoopSettings = LoopSettings(),
                 log: Optional[LogFn] = None, kin=None,
                 wheel_observer: Optional[WheelVelocityObserver] = None) -> None:
        """Start in ``waiting`` with no trajectory."""
        self.names = list(names)
        self.n = len(self.names)
        self.n_wheels = int(n_wheels)
        self.controller = controller
        self.effort_limits = np.asarray(effort_limits, dtype=float)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.velocity_limits = np.asarray(velocity_limits, dtype=float)
        self._settings = settings
        self._log = log or no_log
        self.states = JointStateBuffer(self.names)
        self.kin = kin
        self.world = (WorldCorrection(kin, settings.world)
                      if kin is not None and self.n_wheels else None)
        self._wheels = list(range(self.n_wheels))
        self.wheel_observer = wheel_observer
        self._arm = list(range(self.n_wheels, self.n))
        self.reference = None
        self.pending = None            # (sampler, stamp): accepted, not yet started
        self.estop = False
        self.enabled = True
        self.last_t: Optional[float] = None
        self.mode = Mode.WAITING
        self.reason = 'waiting for joint states'
        self.steps = 0
        self.saturated_steps = 0
        self.frozen_steps = 0
        self.restarts = 0
        self.fault: Optional[str] = None
        self.last_frozen = ''          # why adaptation was frozen in the last step ('' = not)
        self._must_hold = False        # a stop happened: the next controlled step holds
        self._stale_efforts: Optional[np.ndarray] = None   # the arm's hold while stale
        self._stale_logged = False                         # the stale spell was logged

    @property
    def settings(self) -> LoopSettings:
        """Return the loop's settings; setting them (live parameters) reaches every part."""
        return self._settings

    @settings.setter
    def settings(self, settings: LoopSettings) -> None:
        """Apply new settings: the world correction's and the wheel observer's gap too."""
        self._settings = settings
        if self.world is not None:
            self.world.settings = settings.world
        if self.wheel_observer is not None:
            self.wheel_observer.max_gap = settings.input_timeout

    # ------------------------------------------------------------------ inputs
    def set_joint_state(self, names: Sequence[str], position: Sequence[float],
                        velocity: Sequence[float], effort: Sequence[float], stamp: float,
                        wall: float) -> int:
        """Merge a joint state sample; return how many of our joints it carried."""
        def went_back(before: float) -> None:
            self._restart(f'joint states went back in time from {before:.3f} s to '
                          f'{stamp:.3f} s: their source restarted')
        hits = self.states.merge(names, position, velocity, effort, stamp, wall, went_back)
        obs = self.wheel_observer
        if obs is not None:
            st = self.states
            for i in hits:
                if i < self.n_wheels:
                    st.velocity[i] = obs.update(i, stamp, st.position[i], st.velocity[i])
        return len(hits)

    def clock_went_back(self, seconds: float) -> None:
        """
        Start over: the loop's clock jumped back by ``seconds`` (a restarted simulation).

        As on a restarted state source: the states, stamped on the old time line, would be judged
        against the new one (as stamped in the future) until the new source's first state came.
        """
        self._restart(f'the clock went back in time by {seconds:.3f} s: a restarted simulation')

    def set_trajectory(self, names: Sequence[str], times, positions, velocities, accelerations,
                       stamp: float) -> None:
        """
        Accept a trajectory (replacing any other); it starts at ``stamp`` [s] (0: at once).

        Raises MessageError naming the problem; the active reference is then unchanged. While
        the e-stop is engaged or the output disabled, trajectories are refused (nothing may start
        moving by itself on the release).
        """
        if self.estop or not self.enabled:
            what = 'emergency stop is engaged' if self.estop else 'output is disabled'
            raise MessageError(f'refused while the {what}: send it after the release')
        try:
            sampler = validate_trajectory(names, self.names, times, positions, velocities,
                                          accelerations, self.lower, self.upper,
                                          self.velocity_limits)
        except ValueError as exc:
            raise MessageError(str(exc)) from None
        self.pending = (sampler, float(stamp))

    def set_estop(self, engaged: bool) -> None:
        """Engage (True) or release the emergency stop; a release holds the arm."""
        engaged = bool(engaged)
        if engaged == self.estop:
            return
        self.estop = engaged
        if engaged:
            self._stop('emergency stop engaged: zero effort')
        else:
            self._log('info', 'emergency stop released: holding the arm where it is')

    def set_enabled(self, enabled: bool) -> None:
        """Enable or disable the output (``~/enable``); re-enabling holds the arm."""
        enabled = bool(enabled)
        if enabled == self.enabled:
            return
        self.enabled = enabled
        if not enabled:
            self._stop('output disabled: zero effort')

    def _stop(self, why: str) -> None:
        self._log('warn', why + ('; the trajectory is dropped' if self.reference is not None
                                 and not isinstance(self.reference, HoldReference) else ''))
        self.reference = None
        self.pending = None
        self._must_hold = True

    def _restart(self, why: str) -> None:
        self.restarts += 1
        self._log('warn', why + '; starting over (hold, then a new trajectory)')
        self.states.forget()
        if self.world is not None:
            self.world.reset()
        if self.wheel_observer is not None:
            self.wheel_observer.reset()
        self.reference = None
        self.pending = None
        self.last_t = None
        self._must_hold = True
        self._stale_efforts = None
        self._stale_logged = False

    # ------------------------------------------------------------------ staleness
    def _stale(self, indices: Sequence[int], t: float, wall: float) -> str:
        """Return why the states of ``indices`` are stale at (t, wall), or ''."""
        if not indices:
            return ''
        timeout = self.settings.input_timeout
        age = t - self.states.oldest_stamp(indices)
        ahead = self.states.newest_stamp(indices) - t
        wall_age = wall - self.states.oldest_wall(indices)
        if ahead > self.settings.future_tolerance:
            return f'stamped {ahead:.3f} s in the future'
        if age > timeout:
            return f'{age:.3f} s old'
        if wall_age > timeout and self.settings.wall_clock_staleness:
            return f'not received for {wall_age:.3f} s (wall clock)'
        return ''

    def input_problem(self, t: float, wall: float) -> str:
        """Return why the inputs are not usable at (t, wall), or '' (for the watchdog)."""
        if not self.states.complete():
            return f'waiting for joint states {self.states.missing()}'
        why = self._stale(list(range(self.n)), t, wall)
        return f'joint states {why}' if why else ''

    # ------------------------------------------------------------------ the step
    def is_new_state(self, t: float) -> bool:
        """Return whether a state stamped ``t`` [s] is newer than the last step (lockstep)."""
        return self.last_t is None or t > self.last_t

    def step(self, t: float, wall: float, publish_when_idle: bool = True) -> StepResult:
        """
        Run one control step at loop time ``t`` [s] and wall time ``wall`` [s].

        ``publish_when_idle``: whether zero efforts should be published in the modes that command
        nothing (waiting, stale, e-stop, disabled); the result's ``publish`` says it.
        """
        q = self.states.position.copy()
        qd = self.states.velocity.copy()
        if self.settings.predict_states and self.states.complete():
            age = t - self.states.stamp
            fresh = np.abs(age) <= self.settings.input_timeout
            horizon = self.settings.control_period
            carry = np.clip(age, 0.0, horizon)
            q[fresh] += qd[fresh] * carry[fresh]
            obs = self.wheel_observer
            if obs is not None:         # the wheels' rates carried by the observer's model
                stamps = self.states.stamp
                for i in range(self.n_wheels):
                    if fresh[i]:
                        qd[i] = obs.predict(i, stamps[i] + carry[i])
        if not self.states.complete():
            return self._idle(t, Mode.WAITING, f'waiting for joint states {self.states.missing()}',
                              publish_when_idle, q, qd)
        arm_stale = self._stale(self._arm, t, wall)
        wheels_stale = self._stale(self._wheels, t, wall)
        if arm_stale or (wheels_stale and not self._arm):
            tau = self.stop_for_stale_inputs(f'joint states {arm_stale or wheels_stale}')
            return self._idle(t, self.mode, self.reason, publish_when_idle, q, qd, tau)
        self._stale_efforts = None
        self._stale_logged = False
        if self.estop:
            return self._idle(t, Mode.ESTOP, 'emergency stop: zero effort', publish_when_idle,
                              q, qd)
        if not self.enabled:
            return self._idle(t, Mode.DISABLED, 'output disabled (~/enable): zero effort',
                              publish_when_idle, q, qd)
        if wheels_stale and not isinstance(self.reference, HoldReference):
            self._log('warn', f'wheel states {wheels_stale}: zero wheel effort, holding the arm'
                      + ('; the trajectory is dropped' if self.reference is not None else ''))
            self.reference = HoldReference(q, self.n_wheels)
        if not wheels_stale:
            self._select_reference(t, q, qd)
        if self.reference is None:
            return self._idle(t, Mode.WAITING, 'waiting for a trajectory', False, q, qd)
        holding = isinstance(self.reference, HoldReference)
        q_d, qd_d, qdd_d = self.reference.sample(t, q)
        q_plan = q_d
        if self.world is not None and not holding:
            q_d, qd_d, qdd_d = self.world.correct(t, self.reference, q_d, qd_d, qdd_d,
                                                  self.world.odometry_at(t))
        dt = self._dt(t)
        frozen = 'holding' if holding else self._at_limit(q)
        adapting = getattr(self.controller, 'adaptation_enabled', None)
        try:
            if adapting is not None:
                self.controller.adaptation_enabled = adapting and not frozen
            try:
                raw = np.asarray(self.controller.update(q, qd, q_d, qd_d, qdd_d, dt), dtype=float)
            finally:
                if adapting is not None:
                    self.controller.adaptation_enabled = adapting
            if raw.shape != (self.n,) or not np.all(np.isfinite(raw)):
                raise ValueError(f'non-finite or wrong-sized torque {raw!r}')
        except ValueError as exc:
            self.fault = str(exc)
            self._log('error', f'controller fault ({exc}): zero effort')
            return self._idle(t, Mode.FAULT, f'controller fault ({exc}): zero effort',
                              publish_when_idle, q, qd)
        self.fault = None
        tau = np.clip(raw, -self.effort_limits, self.effort_limits)
        saturated = bool(np.any(tau != raw))
        if holding or wheels_stale:
            tau[:self.n_wheels] = 0.0
        self.steps += 1
        self.saturated_steps += int(saturated)
        self.frozen_steps += int(bool(frozen) and adapting is not None)
        self.last_frozen = frozen if adapting else ''
        if holding:
            mode, reason = Mode.HOLD, ('holding the arm (wheel states ' + wheels_stale + ')'
                                       if wheels_stale else 'holding the arm where it was')
        else:
            mode, reason = Mode.TRACKING, 'tracking'
        self.mode, self.reason = mode, reason
        if self.wheel_observer is not None:
            self.wheel_observer.command(t, tau[:self.n_wheels])
        blend = 0.0 if holding else self.reference.blend_remaining(t)
        return StepResult(t=t, mode=mode, reason=reason, publish=True, efforts=tau, q=q, qd=qd,
                          q_d=q_d, qd_d=qd_d, q_plan=q_plan, saturated=saturated,
                          adaptation_frozen=frozen, blend_remaining=blend)

    def end_effector(self, res: StepResult):
        """
        Return (actual, desired) tool points [m] of a controlled step, or None.

        actual = FK(T ∘ o(t), q_arm), the odometry pose at the step's time corrected by the world
        pose source (T = identity without one); desired = the plan's tool point in the world
        (:meth:`WorldCorrection.planned_tool_point`), or, while holding, FK(T ∘ o(t), q_hold).
        A fixed base has no platform: plain forward kinematics. None without odometry yet.
        """
        if self.kin is None or res.q_d is None:
            return None
        nw = self.n_wheels
        if self.world is None:
            pose = np.zeros(3)
            return (self.kin.ee_position(pose, res.q[nw:]),
                    self.kin.ee_position(pose, res.q_d[nw:]))
        odom = self.world.odometry_at(res.t)
        if odom is None:
            return None
        pose = compose(self.world.transform, odom)
        actual = self.kin.ee_position(pose, res.q[nw:])
        desired = None if res.mode == Mode.HOLD else self.world.planned_tool_point(
            res.q_plan[nw:])
        if desired is None:
            desired = self.kin.ee_position(pose, res.q_d[nw:])
        return actual, desired

    def _idle(self, t: float, mode: Mode, reason: str, publish: bool, q, qd,
              efforts: Optional[np.ndarray] = None) -> StepResult:
        """Return a step without control, ``efforts`` (default zero) told to the observer."""
        tau = np.zeros(self.n) if efforts is None else efforts
        self.mode, self.reason = mode, reason
        if publish and self.wheel_observer is not None:
            self.wheel_observer.command(t, tau[:self.n_wheels])
        return StepResult(t=t, mode=mode, reason=reason, publish=publish, efforts=tau, q=q, qd=qd)

    def stop_for_stale_inputs(self, why: str) -> np.ndarray:
        """
        Enter ``stale`` for the reason ``why``; return the efforts to command while it lasts.

        The trajectory is dropped and the next controlled step holds. Zero wheel effort; the
        arm gets, without feedback, the controller's static torque at the arm pose last measured
        when the inputs went stale (``static_torque``: gravity and the actuators' constant
        offsets of its model and estimates, clipped to the effort limits), so that it stays where
        it was (its gear friction does the rest) instead of falling, as it does with zero effort.
        Zero arm effort as well under the e-stop, when disabled, for a controller without
        ``static_torque``, and while a joint has never been received (the pose is not known; the
        hold is taken at the first complete pose).
        """
        if not self._stale_logged:
            self._stale_logged = True
            self._log('warn', f'{why}: zero wheel effort, the arm held against gravity where it '
                      'was' + ('; the trajectory is dropped' if isinstance(
                          self.reference, TrajectoryReference) else ''))
        if self._stale_efforts is None and self.states.complete():
            self._stale_efforts = self._static_efforts(self.states.position)
        self.reference = None
        self.pending = None
        self._must_hold = True
        self.mode = Mode.STALE
        if self.estop or not self.enabled:
            self.reason = why + ': zero effort (' + (
                'emergency stop' if self.estop else 'output disabled') + ')'
            return np.zeros(self.n)
        if self._stale_efforts is None:
            self.reason = why + ': zero effort (joint states incomplete)'
            return np.zeros(self.n)
        self.reason = why + ': zero wheel effort, the arm held against gravity (no feedback)'
        return self._stale_efforts.copy()

    def _static_efforts(self, q: np.ndarray) -> np.ndarray:
        """Return zero wheel effort and the controller's clipped static arm torque at ``q``."""
        tau = np.zeros(self.n)
        static = getattr(self.controller, 'static_torque', None)
        if static is None or not self._arm:
            return tau
        try:
            raw = np.asarray(static(q), dtype=float)
        except ValueError:
            return tau
        if raw.shape == (self.n,) and np.all(np.isfinite(raw)):
            nw = self.n_wheels
            tau[nw:] = np.clip(raw[nw:], -self.effort_limits[nw:], self.effort_limits[nw:])
        return tau

    def _dt(self, t: float) -> float:
        nominal = self.settings.control_period
        dt = nominal if self.last_t is None else t - self.last_t
        self.last_t = t
        return dt if 0.0 < dt < 10.0 * nominal else nominal

    def _at_limit(self, q: np.ndarray) -> str:
        margin = self.settings.limit_margin
        near = np.flatnonzero((q < self.lower + margin) | (q > self.upper - margin))
        if near.size:
            return f'{self.names[int(near[0])]} at its position limit'
        return ''

    def _select_reference(self, t: float, q: np.ndarray, qd: np.ndarray) -> None:
        """Start a pending trajectory (blended in), or hold, as the situation requires."""
        if self._must_hold and self.pending is None:
            if not isinstance(self.reference, HoldReference):
                self.reference = HoldReference(q, self.n_wheels)
                self._log('info', f'holding the arm at {np.round(q[self.n_wheels:], 4).tolist()}')
            self._must_hold = False
            return
        if self.pending is not None:
            sampler, stamp = self.pending
            self.pending = None
            if self.reference is None:
                previous = (q, qd, np.zeros(self.n))
            else:
                previous = self.reference.sample(t, q)
            start = stamp if stamp > 0.0 else t
            late = t - start
            if late > self.settings.input_timeout:
                # planned from a state older than input_timeout (the controller could not
                # run it before: no states yet, a slow discovery): the robot has been held
                # since, so the plan starts now from its first point, not part-way through
                self._log('warn', f'trajectory stamped {late:.3f} s before its first step '
                          '(more than input_timeout): started now from its first point')
                start = t
            self.reference = TrajectoryReference(sampler, start, t, previous, self.n_wheels,
                                                 self.settings.blend)
            self._must_hold = False
            offset = np.max(np.abs(self.reference.initial_offset[self.n_wheels:]), initial=0.0)
            self._log('info', f'trajectory of {sampler.duration:.2f} s started, blended in over '
                      f'{self.reference.duration:.2f} s (largest arm offset {offset:.3g})')
            return
        if self.reference is None and self.settings.hold_before_trajectory:
            self.reference = HoldReference(q, self.n_wheels)
            self._log('info', 'no trajectory yet: holding the arm where it is')
