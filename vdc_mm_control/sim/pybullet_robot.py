"""
The mobile manipulator in pybullet: torque-controlled joints, wheel-ground contact, sensors.

No ROS here: the node ``vdc_mm_control.nodes.pybullet_sim`` is a thin wrapper. SI units
throughout (m, rad, s, kg, N·m). What pybullet does by itself and what this module adds
(details and the measurements behind them in docs/simulation.md):

* URDF loading with ``URDF_USE_INERTIA_FROM_FILE`` (otherwise pybullet recomputes inertias from
  the collision shapes) and ``URDF_USE_IMPLICIT_CYLINDER`` (otherwise cylinders become faceted
  convex hulls and the wheels bump along). Massless links get mass 0, not pybullet's 1 kg
  (:mod:`vdc_mm_control.sim.urdf_prep`). No self-collision.
* The default velocity motors are replaced by velocity motors with target 0 and a maximum force
  equal to the URDF ``<dynamics friction>``: that is Coulomb (and static) friction, solved as a
  constraint, so it never makes a joint chatter. ``joint_friction=False`` sets that force to 0.
* Joint damping: pybullet applies the URDF ``<dynamics damping>`` itself (tau = -d * qdot,
  explicit, per physics step). It is not added again here. ``joint_damping=False`` zeroes it.
* Actuators (default; docs/actuators.md): the joints' actuator models from the actuator file
  (``<urdf stem>.actuators.yaml`` next to the URDF, or ``actuator_file``) replace the two items
  above for the actuated joints, every physics step (:mod:`vdc_mm_control.sim.actuation`): the
  commanded effort becomes the delivered motor torque (servo voltage envelope, the wheel MCU's
  current PI with PWM saturation), friction is the load-dependent Stribeck capacity of the
  velocity motors plus explicit viscous friction, and each joint gets its rotor armature as a
  geared flywheel body. ``ideal_actuators=True`` (or no actuator file) keeps the idealised
  plant: the effort is the joint torque, the URDF ``<dynamics>`` are the friction.
* pybullet's default linear/angular body damping (0.04) is set to 0: it is not physics.
* Efforts are clamped to the URDF effort limits (counted), applied with ``TORQUE_CONTROL`` before
  every physics step (pybullet forgets a torque after one step) and held over the control period.
  pybullet reports 0 applied torque in that mode, so :class:`SimState` reports the motor torque
  the actuators delivered in the physics step that ends at the sample instant (mean over that
  step; with ideal actuators the clamped command).
* Ground: an infinite plane collision shape created here (no pybullet_data). Friction is the
  product of the two bodies' coefficients (Bullet's rule); the plane has 1.0, so the wheels'
  and the caster's coefficients are the effective ones. The caster is a low-friction sphere on a
  fixed joint: it carries weight, barely resists sliding in any direction, so the nonholonomic
  constraint comes from the wheels' friction alone and wheels can slip.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
import tempfile
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import pybullet as pb

from vdc_mm_control.core.actuators import resolve_actuators
from vdc_mm_control.core.urdf import DEFAULT_EE_FRAME, load_description
from vdc_mm_control.dynamixel.control_table import hold_current, model as servo_model
from vdc_mm_control.errors import ConfigurationError
from vdc_mm_control.sim.actuation import Actuation
from vdc_mm_control.sim.localization import LocalizationSettings, LocalizationSource
from vdc_mm_control.sim.loop_timing import LoopState, LoopTiming, SensorConfig, TimedLoop, Truth
from vdc_mm_control.sim.urdf_prep import prepare

#: The servo the ideal-actuator hold takes its torque constant and current limit from.
MX64 = servo_model('MX-64', 2.0)

#: One published state of the simulated robot (docs/loop_timing.md): the sensors' samples as the
#: controller receives them, and the ground truth at the publish instant.
SimState = LoopState

#: pybullet's solverResidualThreshold and numSolverIterations with actuator models (pybullet's
#: defaults: 1e-7 and 50, kept for ideal actuators), see docs/actuators.md: the rotor flywheels'
#: gear constraints and the load-dependent friction need a converged solve.
ACTUATED_RESIDUAL_THRESHOLD = 1e-7
ACTUATED_SOLVER_ITERATIONS = 200
IDEAL_SOLVER_ITERATIONS = 50


@dataclass
class SimConfig:
    """
    Configuration of :class:`PybulletRobot` (SI units).

    ``initial_joint_positions`` is ordered wheels first, then the arm joints (None: zeros).
    ``initial_base_pose`` is [x, y, yaw] of base_link in the world frame; base_link's height is
    chosen so that the wheels touch the ground. The encoder odometry starts at the same pose
    (the odom frame coincides with the world frame). ``wheel_contact='sphere'`` (default)
    gives the wheels spherical collision shapes of the URDF cylinder's radius (see
    :mod:`vdc_mm_control.sim.urdf_prep` for why); ``'cylinder'`` keeps the URDF's cylinders.
    Friction coefficients are Bullet lateral friction coefficients against a 1.0 ground.
    ``actuator_file``: '' = ``<urdf stem>.actuators.yaml`` next to the URDF if it exists (else
    ideal actuators), a path = that file; ``ideal_actuators=True`` ignores any actuator file.
    ``solver_residual_threshold`` and ``solver_iterations``: pybullet's; None =
    ``ACTUATED_RESIDUAL_THRESHOLD`` / ``ACTUATED_SOLVER_ITERATIONS`` with actuator models,
    pybullet's defaults without. ``initial_joint_velocities`` [rad/s], wheels
    first (None: zeros). ``loop_timing``: ``'robot'`` (default: this robot's bus and link rates
    and latencies, :meth:`LoopTiming.robot`), ``'ideal'`` (the state at the control instant, the
    command acting at once) or a :class:`LoopTiming`. ``localization``: a simulated world pose
    source (:class:`LocalizationSettings`; None: none). ``sensors``: quantisation, the wheel
    velocity filter and noise (:class:`~vdc_mm_control.sim.loop_timing.SensorConfig`).
    ``urdf_path``: a path or the URDF text,
    loaded by :func:`vdc_mm_control.core.urdf.load_description` like the controller's model:
    movable joints that are not in ``wheel_joints``/``arm_joints`` become fixed joints at their
    ``locked_joints`` position (default 0; pybullet then holds them exactly), wheel axes from
    rounded rpy are squared up, the default ``ee_link``/``payload_link`` 'ee_link' fall back to
    the last arm link; every mesh must exist (``missing_meshes='primitive'``: visuals dropped,
    collision meshes replaced by the box of the link's inertia). ``PybulletRobot.notices`` lists
    what was changed.
    """

    urdf_path: str
    wheel_joints: Sequence[str] = ('wheel_right_joint', 'wheel_left_joint')
    arm_joints: Sequence[str] = ('arm_joint_1', 'arm_joint_2', 'arm_joint_3')
    physics_rate: float = 1000.0
    control_period: float = 0.015
    initial_joint_positions: Optional[Sequence[float]] = None
    initial_base_pose: Sequence[float] = (0.0, 0.0, 0.0)
    payload_mass: float = 0.0
    payload_link: str = 'ee_link'
    ee_link: str = 'ee_link'
    caster_links: Sequence[str] = ('caster_link',)
    wheel_contact: str = 'sphere'
    gui: bool = False
    fixed_base: bool = False
    gravity: float = 9.81
    wheel_friction: float = 1.0
    caster_friction: float = 0.01
    joint_friction: bool = True
    joint_damping: bool = True
    solver_iterations: Optional[int] = None
    actuator_file: str = ''
    ideal_actuators: bool = False
    solver_residual_threshold: Optional[float] = None
    initial_joint_velocities: Optional[Sequence[float]] = None
    sensors: SensorConfig = SensorConfig()
    loop_timing: Union[str, LoopTiming] = 'robot'
    localization: Optional[LocalizationSettings] = None
    locked_joints: Optional[Dict[str, float]] = None
    missing_meshes: str = 'error'


def _quat_mul(a: Sequence[float], b: Sequence[float]):
    """Hamilton product of quaternions (x, y, z, w), in double precision."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _compose(pos, orn, lpos, lorn):
    """(pos, orn) * (lpos, lorn) in double precision (pybullet's multiplyTransforms is float32)."""
    r = pb.getMatrixFromQuaternion(orn)
    p = (pos[0] + r[0] * lpos[0] + r[1] * lpos[1] + r[2] * lpos[2],
         pos[1] + r[3] * lpos[0] + r[4] * lpos[1] + r[5] * lpos[2],
         pos[2] + r[6] * lpos[0] + r[7] * lpos[1] + r[8] * lpos[2])
    return p, _quat_mul(orn, lorn)


def _invert(pos, orn):
    """Inverse of a transform (pos, orn), in double precision."""
    conj = (-orn[0], -orn[1], -orn[2], orn[3])
    r = pb.getMatrixFromQuaternion(conj)
    return (-(r[0] * pos[0] + r[1] * pos[1] + r[2] * pos[2]),
            -(r[3] * pos[0] + r[4] * pos[1] + r[5] * pos[2]),
            -(r[6] * pos[0] + r[7] * pos[1] + r[8] * pos[2])), conj


def _rt_mul(r: Sequence[float], v: Sequence[float]):
    """R^T v for a row-major 3x3 ``r`` (world vector -> body axes), without numpy overhead."""
    return (r[0] * v[0] + r[3] * v[1] + r[6] * v[2],
            r[1] * v[0] + r[4] * v[1] + r[7] * v[2],
            r[2] * v[0] + r[5] * v[1] + r[8] * v[2])


def _joint_vector(value: Optional[Sequence[float]], n: int, param: str) -> np.ndarray:
    """Return ``value`` as n finite floats (None: zeros); ConfigurationError naming ``param``."""
    v = np.zeros(n) if value is None else np.array(value, dtype=float)
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ConfigurationError(f'{param} must be {n} finite values, got {v}', param=param)
    return v


class PybulletRobot:
    """
    The robot in its own pybullet physics client; see the module docstring.

    Deterministic: the same configuration and the same sequence of :meth:`step` calls give
    bit-identical states (a fresh client per instance, deterministic overlapping pairs).
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = c = config
        if c.physics_rate <= 0.0 or not math.isfinite(c.physics_rate):
            raise ConfigurationError(
                f'physics_rate must be positive, got {c.physics_rate}',
                param='physics_rate')
        self.dt = 1.0 / c.physics_rate
        k = int(round(c.control_period * c.physics_rate))
        if k < 1 or abs(k * self.dt - c.control_period) > 1e-9:
            raise ConfigurationError(f'control_period {c.control_period} s must be a whole number '
                                     f'of physics steps of {self.dt} s', param='control_period')
        self.substeps = k
        self.control_period = k * self.dt
        self.names = list(c.wheel_joints) + list(c.arm_joints)
        self.n_wheels = len(c.wheel_joints)
        n = len(self.names)
        if len(set(self.names)) != n or n == 0:
            raise ConfigurationError(
                f'joint names must be unique and non-empty: {self.names}',
                param='arm_joints')
        if self.n_wheels not in (0, 2):
            raise ConfigurationError(
                'wheel_joints must name 0 or 2 joints (right, left)',
                param='wheel_joints')
        q0 = _joint_vector(c.initial_joint_positions, n, 'initial_joint_positions')
        if len(c.initial_base_pose) != 3 or not np.all(np.isfinite(c.initial_base_pose)):
            raise ConfigurationError(
                'initial_base_pose must be 3 finite values [x, y, yaw]',
                param='initial_base_pose')
        self._qd0 = _joint_vector(c.initial_joint_velocities, n, 'initial_joint_velocities')

        self.cid = pb.connect(pb.GUI if c.gui else pb.DIRECT)
        if self.cid < 0:
            raise RuntimeError('cannot connect to pybullet')
        try:
            self._setup(q0)
        except Exception:
            pb.disconnect(self.cid)
            raise

    # ---------------------------------------------------------------- set-up
    def _setup(self, q0: np.ndarray) -> None:
        c = self.config
        cid = self.cid
        pb.resetSimulation(physicsClientId=cid)
        pb.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSubSteps=0,
                                     deterministicOverlappingPairs=1, physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -c.gravity, physicsClientId=cid)
        plane_shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        self.plane = pb.createMultiBody(0.0, plane_shape, physicsClientId=cid)
        pb.changeDynamics(self.plane, -1, lateralFriction=1.0, physicsClientId=cid)

        if c.wheel_contact not in ('sphere', 'cylinder'):
            raise ConfigurationError("wheel_contact must be 'sphere' or 'cylinder', "
                                     f'not {c.wheel_contact!r}', param='wheel_contact')
        spheres = list(c.wheel_joints) if c.wheel_contact == 'sphere' else []
        desc = load_description(c.urdf_path, c.wheel_joints, c.arm_joints, c.ee_link,
                                c.locked_joints, check_meshes=True,
                                missing_meshes=c.missing_meshes)
        #: the platform geometry (None without wheels), as the controller's model reads it
        self.drive = desc.drive
        #: unlisted movable joints held fixed: name -> position [rad or m]
        self.locked_joints = dict(desc.locked)
        #: what the URDF loader changed (locked joints, squared axes, tool frame, meshes)
        self.notices = list(desc.notices)
        payload_link = c.payload_link
        if payload_link == DEFAULT_EE_FRAME and payload_link not in desc.links:
            payload_link = desc.ee_frame
        prep = prepare(desc, c.payload_mass, payload_link, spheres, reroot=not c.fixed_base)
        text = prep.text
        fd, tmp = tempfile.mkstemp(suffix='.urdf', prefix='vdc_sim_')
        try:
            with os.fdopen(fd, 'w') as f:
                f.write(text)
            flags = pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_USE_IMPLICIT_CYLINDER
            x, y, yaw = (float(v) for v in c.initial_base_pose)
            # Load at the origin first to read the geometry, then place it.
            self.body = pb.loadURDF(tmp, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], flags=flags,
                                    useFixedBase=c.fixed_base, physicsClientId=cid)
        finally:
            os.unlink(tmp)
        b = self.body
        self._joint_index: Dict[str, int] = {}
        self._link_index: Dict[str, int] = {}
        for j in range(pb.getNumJoints(b, physicsClientId=cid)):
            info = pb.getJointInfo(b, j, physicsClientId=cid)
            self._joint_index[info[1].decode()] = j
            self._link_index[info[12].decode()] = j
        missing = [nm for nm in self.names if nm not in self._joint_index]
        if missing:
            raise ConfigurationError(
                f'joints not in the URDF: {missing}',
                param='wheel_joints' if missing[0] in c.wheel_joints else 'arm_joints')
        self.idx = [self._joint_index[nm] for nm in self.names]
        infos = [pb.getJointInfo(b, j, physicsClientId=cid) for j in self.idx]
        for nm, info in zip(self.names, infos):
            if info[2] not in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                raise ConfigurationError(
                    f'joint {nm!r} is not an actuated (revolute/continuous) joint',
                    param='wheel_joints' if nm in c.wheel_joints else 'arm_joints')
        self.damping = np.array([info[6] for info in infos])
        self.friction = np.array([info[7] for info in infos])
        limits = np.array([info[10] for info in infos], dtype=float)
        self.effort_limits = np.where(limits > 0.0, limits, np.inf)
        self._limits = self.effort_limits.tolist()
        self.lower = np.array([info[8] if info[9] > info[8] else -np.inf for info in infos])
        self.upper = np.array([info[9] if info[9] > info[8] else np.inf for info in infos])
        for nm, q, lo, hi in zip(self.names, q0, self.lower, self.upper):
            if not lo <= q <= hi:
                raise ConfigurationError(
                    f'initial position {q} of {nm!r} is outside [{lo}, {hi}]',
                    param='initial_joint_positions')
        for nm in c.caster_links:
            if nm not in self._link_index:
                raise ConfigurationError(
                    f'caster link {nm!r} is not in the URDF',
                    param='caster_links')
        self.ee_index = self._link_index.get(desc.ee_frame)

        # Dynamics: no artificial body damping; joint damping from the URDF (applied by
        # pybullet) or none; Coulomb friction as a velocity motor with target 0.
        pb.changeDynamics(b, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        for j in range(pb.getNumJoints(b, physicsClientId=cid)):
            pb.changeDynamics(b, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        if not c.joint_damping:
            for j in self.idx:
                pb.changeDynamics(b, j, jointDamping=0.0, physicsClientId=cid)
            self.damping = np.zeros(len(self.idx))
        self.applied_friction = self.friction if c.joint_friction else np.zeros(len(self.idx))
        for j in range(pb.getNumJoints(b, physicsClientId=cid)):
            pb.setJointMotorControl2(b, j, pb.VELOCITY_CONTROL, targetVelocity=0.0, force=0.0,
                                     physicsClientId=cid)
        # Actuator models (or the idealised URDF <dynamics> above).
        acts = None
        if not c.ideal_actuators:
            acts = resolve_actuators(desc.path, c.actuator_file)
        params = acts.for_joints(self.names) if acts is not None else None
        self.actuation: Optional[Actuation] = None
        self.actuator_source = 'ideal (ideal_actuators)' if c.ideal_actuators else \
            'ideal (no actuator file next to the URDF)'
        if acts is not None:
            self.actuation = Actuation(cid, b, self.idx, params)
            self.actuator_source = acts.path
            self.damping = np.array(self.actuation.viscous)
            self.applied_friction = np.zeros(len(self.idx))
        threshold = c.solver_residual_threshold
        iterations = c.solver_iterations
        if self.actuation is not None:
            threshold = ACTUATED_RESIDUAL_THRESHOLD if threshold is None else threshold
            iterations = ACTUATED_SOLVER_ITERATIONS if iterations is None else iterations
        iterations = IDEAL_SOLVER_ITERATIONS if iterations is None else iterations
        if int(iterations) < 1:
            raise ConfigurationError(
                f'solver_iterations must be >= 1, got {iterations}',
                param='solver_iterations')
        pb.setPhysicsEngineParameter(numSolverIterations=int(iterations), physicsClientId=cid)
        if threshold is not None:
            pb.setPhysicsEngineParameter(solverResidualThreshold=float(threshold),
                                         physicsClientId=cid)
        self.solver_iterations = int(iterations)
        self.solver_residual_threshold = threshold
        pb.setJointMotorControlArray(b, self.idx, pb.VELOCITY_CONTROL,
                                     targetVelocities=[0.0] * len(self.idx),
                                     forces=list(self.applied_friction), physicsClientId=cid)
        for j in self.idx[:self.n_wheels]:
            pb.changeDynamics(b, j, lateralFriction=c.wheel_friction, rollingFriction=0.0,
                              spinningFriction=0.0, physicsClientId=cid)
        for nm in c.caster_links:
            pb.changeDynamics(b, self._link_index[nm], lateralFriction=c.caster_friction,
                              rollingFriction=0.0, spinningFriction=0.0, physicsClientId=cid)

        # The URDF root frame <-> pybullet's base (inertial) frame (pybullet's base link is the
        # URDF root, or the first link with mass below a massless root: urdf_prep.prepare).
        dyn = pb.getDynamicsInfo(b, -1, physicsClientId=cid)
        self._inertial = _compose(*prep.base_offset, dyn[3], dyn[4])
        self._inv_inertial = _invert(*self._inertial)
        self._wheel_geometry()
        z0 = self._base_height()
        pb.resetBasePositionAndOrientation(
            b, *self._inertial_from_link([x, y, z0], pb.getQuaternionFromEuler([0.0, 0.0, yaw])),
            physicsClientId=cid)
        for j, q, qd in zip(self.idx, q0, self._qd0):
            pb.resetJointState(b, j, float(q), float(qd), physicsClientId=cid)
        if self.actuation is not None:
            self.actuation.reset(self._qd0.tolist())

        self.clamp_counts = np.zeros(len(self.idx), dtype=np.int64)
        self._applied = [0.0] * len(self.idx)
        self._hold_goal: Optional[List[float]] = None
        # per joint: the driver's torque constant [N m/A] and the current limit [A] of the hold
        self._hold_limits = [
            (params[j].command_torque_constant, params[j].current_limit) if params is not None
            else (MX64.torque_constant, min(MX64.max_current, self.effort_limits[j]
                                            / MX64.torque_constant))
            for j in range(len(self.idx))]
        timing = c.loop_timing
        if isinstance(timing, str):
            if timing not in ('robot', 'ideal'):
                raise ConfigurationError("loop_timing must be 'robot', 'ideal' or a LoopTiming, "
                                         f'got {timing!r}', param='loop_timing')
            timing = LoopTiming.robot() if timing == 'robot' else LoopTiming.ideal(
                self.control_period)
        self.localization = (LocalizationSource(c.localization, self.dt)
                             if c.localization is not None else None)
        self.loop = TimedLoop(
            self, self.names, self.n_wheels, self.control_period, timing,
            c.sensors,
            odometry=self.drive if self.n_wheels == 2 else None,
            initial_base_pose=c.initial_base_pose, localization=self.localization)

    def _inertial_from_link(self, pos, orn):
        return _compose(pos, orn, *self._inertial)

    def _base_link_pose(self):
        pos, orn = pb.getBasePositionAndOrientation(self.body, physicsClientId=self.cid)
        return _compose(pos, orn, *self._inv_inertial)

    def _link_pose(self, j: int):
        """World pose of link ``j``'s URDF frame, in double precision."""
        ls = pb.getLinkState(self.body, j, physicsClientId=self.cid)
        return _compose(ls[0], ls[1], *_invert(ls[2], ls[3]))

    def _wheel_geometry(self) -> None:
        """Wheel radius, track, roll signs and base height: the URDF's (``self.drive``)."""
        d = self.drive
        self.wheel_radius = d.wheel_radius if d else float('nan')
        self.track = d.track if d else float('nan')
        self.wheel_signs = d.signs if d else (1.0, 1.0)
        self._forward = (math.cos(d.heading), math.sin(d.heading)) if d else (1.0, 0.0)
        self._wheel_z = d.wheel_radius - d.base_height if d else 0.0

    def _base_height(self) -> float:
        """Height of base_link that puts the wheels (if any) on the ground."""
        if self.n_wheels == 0:
            return 0.0
        return self.wheel_radius - self._wheel_z

    # ------------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Return the simulated time [s]."""
        return self.loop.time

    @property
    def timing(self) -> LoopTiming:
        """Return the loop timing in use."""
        return self.loop.timing

    def state(self) -> SimState:
        """Return the state published at the current control instant (or at load time)."""
        return self.loop.state()

    def clamp(self, efforts: Sequence[float]) -> np.ndarray:
        """Return efforts clamped to the effort limits (no counting)."""
        return np.clip(np.asarray(efforts, dtype=float), -self.effort_limits, self.effort_limits)

    def step(self, efforts: Sequence[float], steps: Optional[int] = None) -> SimState:
        """
        Take the command [N·m] (wheels then arm) for the current state; run one control period.

        The command is clamped to the effort limits (counted per joint and call) and acts from
        its group's command latency on (``loop_timing``). ``steps``: that many physics steps
        instead (the real-time tick, :attr:`realtime_tick`). Non-finite or wrong-length efforts
        raise ValueError and nothing is applied.
        """
        tau = [float(x) for x in efforts]
        n = len(self.idx)
        if len(tau) != n or not all(math.isfinite(x) for x in tau):
            raise ValueError(f'expected {n} finite efforts, got {efforts!r}')
        forces = [min(max(x, -lim), lim) for x, lim in zip(tau, self._limits)]
        for i in range(n):
            if forces[i] != tau[i]:
                self.clamp_counts[i] += 1
        return self.loop.step(forces, steps)

    @property
    def realtime_tick(self) -> int:
        """Return the real-time granularity [physics steps]: the finest bus or link cycle."""
        return self.loop.tick

    def hold_arm(self, engaged: bool) -> None:
        """
        Let the arm's servos hold their present positions themselves (or stop holding).

        What the Dynamixel driver does on a command timeout (``on_command_timeout: hold``): the
        servo's own position loop, I = clamp(HOLD_KP (q_goal - q) - HOLD_KD qd, +-I_max), every
        physics step, instead of the commanded efforts; q_goal is the position when the hold
        began.
        """
        if not engaged:
            self._hold_goal = None
        elif self._hold_goal is None:
            self._hold_goal = self.joints()[0][self.n_wheels:]

    @property
    def holding(self) -> bool:
        """Return whether the arm's servos hold their positions themselves."""
        return self._hold_goal is not None

    def _hold_efforts(self, efforts: Sequence[float], q: Sequence[float],
                      qd: Sequence[float]) -> List[float]:
        out = list(efforts)
        nw = self.n_wheels
        for k, goal in enumerate(self._hold_goal):
            j = nw + k
            kc, i_max = self._hold_limits[j]
            out[j] = kc * hold_current(goal, q[j], qd[j], i_max)
        return out

    # ------------------------------------------ the Physics protocol of TimedLoop
    def physics_step(self, efforts: Sequence[float]) -> List[float]:
        """
        Advance one physics step with the (clamped) efforts; return the delivered torques.

        With actuator models the efforts are commands (goal currents via the driver's torque
        constant, the wheel MCU's current setpoints) and the return value is the motor torque
        the actuators delivered; with ideal actuators it is the efforts themselves.
        """
        b, cid, idx = self.body, self.cid, self.idx
        act = self.actuation
        if self._hold_goal is not None:
            q, qd = self.joints()
            efforts = self._hold_efforts(efforts, q, qd)
        if act is None:
            pb.setJointMotorControlArray(b, idx, pb.TORQUE_CONTROL, forces=efforts,
                                         physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
            self._applied = list(efforts)
        else:
            qd = [s[1] for s in pb.getJointStates(b, idx, physicsClientId=cid)]
            act.step_torques(efforts, qd, self.dt)
            pb.stepSimulation(physicsClientId=cid)
            self._applied = list(act.motor_torque)
        return self._applied

    def joints(self) -> Tuple[List[float], List[float]]:
        """Return the true joint positions and velocities now."""
        js = pb.getJointStates(self.body, self.idx, physicsClientId=self.cid)
        return [s[0] for s in js], [s[1] for s in js]

    def truth(self) -> Truth:
        """Return the physics now: joints, base_link pose and twist (base axes), tool, slip."""
        # Plain Python on these 2-5 element vectors: numpy's per-call overhead would dominate.
        cid, b = self.cid, self.body
        q, qd = self.joints()
        com, _ = pb.getBasePositionAndOrientation(b, physicsClientId=cid)
        pos, orn = self._base_link_pose()
        r = pb.getMatrixFromQuaternion(orn)  # row-major 3x3
        lin, ang = pb.getBaseVelocity(b, physicsClientId=cid)
        d = (pos[0] - com[0], pos[1] - com[1], pos[2] - com[2])
        v = (lin[0] + ang[1] * d[2] - ang[2] * d[1],
             lin[1] + ang[2] * d[0] - ang[0] * d[2],
             lin[2] + ang[0] * d[1] - ang[1] * d[0])
        nw = self.n_wheels
        slip = [[0.0, 0.0] for _ in range(nw)]
        radii = self.drive.radii if nw else ()
        for i, j in enumerate(self.idx[:nw]):
            ls = pb.getLinkState(b, j, computeLinkVelocity=1, physicsClientId=cid)
            v_c = _rt_mul(r, ls[6])
            fx, fy = self._forward
            slip[i][0] = fx * v_c[0] + fy * v_c[1] - self.wheel_signs[i] * qd[i] * radii[i]
            slip[i][1] = fx * v_c[1] - fy * v_c[0]
        ee = (self._link_pose(self.ee_index)[0] if self.ee_index is not None
              else (math.nan, math.nan, math.nan))
        return Truth(q, qd, pos, orn, _rt_mul(r, v), _rt_mul(r, ang), ee, slip)

    # ------------------------------------------------------------ lifecycle
    def contact_normal_forces(self) -> Dict[str, float]:
        """Return the normal force [N] of each robot link touching the ground, by link name."""
        names = {j: nm for nm, j in self._link_index.items()}
        names[-1] = 'base'
        out: Dict[str, float] = {}
        for cp in pb.getContactPoints(self.body, self.plane, physicsClientId=self.cid):
            nm = names.get(cp[3], str(cp[3]))
            out[nm] = out.get(nm, 0.0) + cp[9]
        return out

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self.cid is not None and self.cid >= 0:
            try:
                pb.disconnect(self.cid)
            except pb.error:
                pass
            self.cid = -1

    def __enter__(self) -> 'PybulletRobot':
        return self

    def __exit__(self, *exc) -> None:
        self.close()
