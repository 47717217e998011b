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
* pybullet's default linear/angular body damping (0.04) is set to 0: it is not physics.
* Efforts are clamped to the URDF effort limits (counted), applied with ``TORQUE_CONTROL`` before
  every physics step (pybullet forgets a torque after one step) and held over the control period.
  pybullet reports 0 applied torque in that mode, so :class:`SimState` reports the applied
  (clamped) command itself.
* Ground: an infinite plane collision shape created here (no pybullet_data). Friction is the
  product of the two bodies' coefficients (Bullet's rule); the plane has 1.0, so the wheels'
  and the caster's coefficients are the effective ones. The caster is a low-friction sphere on a
  fixed joint: it carries weight, barely resists sliding in any direction, so the nonholonomic
  constraint comes from the wheels' friction alone and wheels can slip.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
import tempfile
from typing import Dict, List, Optional, Sequence

import numpy as np
import pybullet as pb

from vdc_mm_control.sim import sensors
from vdc_mm_control.sim.urdf_prep import prepare_urdf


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
    solver_iterations: int = 50
    quantize_sensors: bool = True
    wheel_encoder_cpr: int = sensors.WHEEL_ENCODER_CPR
    arm_position_cpr: int = sensors.MX64_POSITION_CPR
    arm_velocity_unit_rpm: float = sensors.MX64_VELOCITY_UNIT_RPM
    encoder_velocity_window: float = 0.01
    position_noise_std: float = 0.0
    velocity_noise_std: float = 0.0
    noise_seed: int = 0


@dataclass
class SimState:
    """
    One sample of the simulated robot, at ``time`` seconds of simulated time.

    ``position``/``velocity`` are what the sensors report (quantised/noisy if enabled),
    ``true_position``/``true_velocity`` the physics. ``effort`` is the effort applied over the
    control period that ended at ``time`` (clamped; zero at t=0). ``odom`` is (x, y, yaw, v, w)
    from the wheel encoders; ``base_position`` (xyz), ``base_orientation`` (quaternion xyzw),
    ``base_linear_velocity`` and ``base_angular_velocity`` (in base_link axes) are ground truth
    of the base_link frame. ``wheel_slip`` is (longitudinal, lateral) slip speed per wheel [m/s].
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
    wheel_slip: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def _rot(quat: Sequence[float]) -> np.ndarray:
    return np.array(pb.getMatrixFromQuaternion(quat)).reshape(3, 3)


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


class PybulletRobot:
    """
    The robot in its own pybullet physics client; see the module docstring.

    Deterministic: the same configuration and the same sequence of :meth:`step` calls give
    bit-identical states (a fresh client per instance, deterministic overlapping pairs).
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = c = config
        if c.physics_rate <= 0.0 or not math.isfinite(c.physics_rate):
            raise ValueError(f'physics_rate must be positive, got {c.physics_rate}')
        self.dt = 1.0 / c.physics_rate
        k = int(round(c.control_period * c.physics_rate))
        if k < 1 or abs(k * self.dt - c.control_period) > 1e-9:
            raise ValueError(f'control_period {c.control_period} s must be a whole number of '
                             f'physics steps of {self.dt} s')
        self.substeps = k
        self.control_period = k * self.dt
        self.names = list(c.wheel_joints) + list(c.arm_joints)
        self.n_wheels = len(c.wheel_joints)
        n = len(self.names)
        if len(set(self.names)) != n or n == 0:
            raise ValueError(f'joint names must be unique and non-empty: {self.names}')
        if self.n_wheels not in (0, 2):
            raise ValueError('wheel_joints must name 0 or 2 joints (right, left)')
        q0 = np.zeros(n) if c.initial_joint_positions is None else np.array(
            c.initial_joint_positions, dtype=float)
        if q0.shape != (n,) or not np.all(np.isfinite(q0)):
            raise ValueError(f'initial_joint_positions must be {n} finite values, got {q0}')
        if len(c.initial_base_pose) != 3 or not np.all(np.isfinite(c.initial_base_pose)):
            raise ValueError('initial_base_pose must be 3 finite values [x, y, yaw]')
        self._rng = np.random.default_rng(c.noise_seed)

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
                                     numSolverIterations=c.solver_iterations,
                                     deterministicOverlappingPairs=1, physicsClientId=cid)
        pb.setGravity(0.0, 0.0, -c.gravity, physicsClientId=cid)
        plane_shape = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        self.plane = pb.createMultiBody(0.0, plane_shape, physicsClientId=cid)
        pb.changeDynamics(self.plane, -1, lateralFriction=1.0, physicsClientId=cid)

        if c.wheel_contact not in ('sphere', 'cylinder'):
            raise ValueError("wheel_contact must be 'sphere' or 'cylinder', "
                             f'not {c.wheel_contact!r}')
        spheres = list(c.wheel_joints) if c.wheel_contact == 'sphere' else []
        text = prepare_urdf(c.urdf_path, c.payload_mass, c.payload_link, spheres)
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
            raise ValueError(f'joints not in the URDF: {missing}')
        self.idx = [self._joint_index[nm] for nm in self.names]
        infos = [pb.getJointInfo(b, j, physicsClientId=cid) for j in self.idx]
        for nm, info in zip(self.names, infos):
            if info[2] not in (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC):
                raise ValueError(f'joint {nm!r} is not an actuated (revolute/continuous) joint')
        self.damping = np.array([info[6] for info in infos])
        self.friction = np.array([info[7] for info in infos])
        limits = np.array([info[10] for info in infos], dtype=float)
        self.effort_limits = np.where(limits > 0.0, limits, np.inf)
        self._limits = self.effort_limits.tolist()
        self.lower = np.array([info[8] if info[9] > info[8] else -np.inf for info in infos])
        self.upper = np.array([info[9] if info[9] > info[8] else np.inf for info in infos])
        for nm, q, lo, hi in zip(self.names, q0, self.lower, self.upper):
            if not lo <= q <= hi:
                raise ValueError(f'initial position {q} of {nm!r} is outside [{lo}, {hi}]')
        for nm in c.caster_links:
            if nm not in self._link_index:
                raise ValueError(f'caster link {nm!r} is not in the URDF')
        self.ee_index = self._link_index.get(c.ee_link)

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
        pb.setJointMotorControlArray(b, self.idx, pb.VELOCITY_CONTROL,
                                     targetVelocities=[0.0] * len(self.idx),
                                     forces=list(self.applied_friction), physicsClientId=cid)
        for j in self.idx[:self.n_wheels]:
            pb.changeDynamics(b, j, lateralFriction=c.wheel_friction, rollingFriction=0.0,
                              spinningFriction=0.0, physicsClientId=cid)
        for nm in c.caster_links:
            pb.changeDynamics(b, self._link_index[nm], lateralFriction=c.caster_friction,
                              rollingFriction=0.0, spinningFriction=0.0, physicsClientId=cid)

        # Base frame <-> pybullet's base (inertial) frame.
        dyn = pb.getDynamicsInfo(b, -1, physicsClientId=cid)
        self._inertial = (dyn[3], dyn[4])
        self._inv_inertial = _invert(dyn[3], dyn[4])
        self._wheel_geometry()
        z0 = self._base_height()
        pb.resetBasePositionAndOrientation(
            b, *self._inertial_from_link([x, y, z0], pb.getQuaternionFromEuler([0.0, 0.0, yaw])),
            physicsClientId=cid)
        for j, q in zip(self.idx, q0):
            pb.resetJointState(b, j, float(q), 0.0, physicsClientId=cid)

        nw = self.n_wheels
        self._pos_res = np.array([sensors.TWO_PI / c.wheel_encoder_cpr] * nw
                                 + [sensors.TWO_PI / c.arm_position_cpr] * (len(self.idx) - nw))
        self._pos_list = self._pos_res.tolist()
        self._vel_res = sensors.rpm_to_rad_s(c.arm_velocity_unit_rpm)
        self._steps = 0
        self.clamp_counts = np.zeros(len(self.idx), dtype=np.int64)
        self._effort = np.zeros(len(self.idx))
        self._wheel_vel = sensors.EncoderVelocity(self.n_wheels, c.encoder_velocity_window,
                                                  self.control_period)
        self._odom = None
        if self.n_wheels == 2:
            self._odom = sensors.EncoderOdometry(self.wheel_radius, self.track, self.wheel_signs)
        self._state = self._read(initial=True)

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
        """Wheel radius (collision cylinder/sphere), track, axle height and roll signs."""
        self.wheel_radius = float('nan')
        self.track = float('nan')
        self.wheel_signs = (1.0, 1.0)
        self._wheel_z = 0.0
        if self.n_wheels == 0:
            return
        cid, b = self.cid, self.body
        bpos, born = self._base_link_pose()
        inv = _invert(bpos, born)
        radii, ys, zs, signs = [], [], [], []
        for nm, j in zip(self.names[:2], self.idx[:2]):
            shapes = pb.getCollisionShapeData(b, j, physicsClientId=cid)
            if not shapes or shapes[0][2] not in (pb.GEOM_CYLINDER, pb.GEOM_SPHERE):
                raise ValueError(f'wheel {nm!r} needs a cylinder or sphere collision shape')
            dims = shapes[0][3]
            radii.append(dims[1] if shapes[0][2] == pb.GEOM_CYLINDER else dims[0])
            p_rel, q_rel = _compose(inv[0], inv[1], *self._link_pose(j))
            axis = _rot(q_rel) @ np.array(pb.getJointInfo(b, j, physicsClientId=cid)[13])
            ys.append(p_rel[1])
            zs.append(p_rel[2])
            signs.append(1.0 if axis[1] > 0.0 else -1.0)
        self.wheel_radius = float(np.mean(radii))
        self.track = float(abs(ys[1] - ys[0]))
        self.wheel_signs = (signs[0], signs[1])
        self._wheel_z = float(np.mean(zs))

    def _base_height(self) -> float:
        """Height of base_link that puts the wheels (if any) on the ground."""
        if self.n_wheels == 0:
            return 0.0
        return self.wheel_radius - self._wheel_z

    # ------------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Return the simulated time [s]."""
        return self._steps * self.dt

    def state(self) -> SimState:
        """Return the state after the last step (or at load time)."""
        return self._state

    def clamp(self, efforts: Sequence[float]) -> np.ndarray:
        """Return efforts clamped to the effort limits (no counting)."""
        return np.clip(np.asarray(efforts, dtype=float), -self.effort_limits, self.effort_limits)

    def step(self, efforts: Sequence[float]) -> SimState:
        """
        Apply ``efforts`` [N·m] (wheels then arm) for one control period; return the state.

        Non-finite or wrong-length efforts raise ValueError and nothing is applied.
        """
        tau = [float(x) for x in efforts]
        n = len(self.idx)
        if len(tau) != n or not all(math.isfinite(x) for x in tau):
            raise ValueError(f'expected {n} finite efforts, got {efforts!r}')
        forces = [min(max(x, -lim), lim) for x, lim in zip(tau, self._limits)]
        for i in range(n):
            if forces[i] != tau[i]:
                self.clamp_counts[i] += 1
        b, cid, idx = self.body, self.cid, self.idx
        for _ in range(self.substeps):
            pb.setJointMotorControlArray(b, idx, pb.TORQUE_CONTROL, forces=forces,
                                         physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
        self._steps += self.substeps
        self._effort = np.array(forces)
        self._state = self._read()
        return self._state

    # -------------------------------------------------------------- sensing
    def _read(self, initial: bool = False) -> SimState:
        # Plain Python on these 2-5 element vectors: numpy's per-call overhead would dominate.
        c, cid, b = self.config, self.cid, self.body
        js = pb.getJointStates(b, self.idx, physicsClientId=cid)
        q = [s[0] for s in js]
        qd = [s[1] for s in js]
        t = self.time
        nw = self.n_wheels
        q_meas = list(q)
        qd_meas = list(qd)
        if c.position_noise_std > 0.0:
            q_meas = (np.array(q_meas)
                      + self._rng.normal(0.0, c.position_noise_std, len(q))).tolist()
        if c.velocity_noise_std > 0.0:
            qd_meas = (np.array(qd_meas)
                       + self._rng.normal(0.0, c.velocity_noise_std, len(qd))).tolist()
        if c.quantize_sensors:
            q_meas = [sensors.quantize_scalar(x, res) for x, res in zip(q_meas, self._pos_list)]
            vres = self._vel_res
            qd_meas[nw:] = [sensors.quantize_scalar(x, vres) for x in qd_meas[nw:]]
            if initial:
                self._wheel_vel.reset(t, q_meas[:nw])
                qd_meas[:nw] = [0.0] * nw
            else:
                qd_meas[:nw] = self._wheel_vel.update(t, q_meas[:nw]).tolist()

        com, _ = pb.getBasePositionAndOrientation(b, physicsClientId=cid)
        pos, orn = self._base_link_pose()
        r = pb.getMatrixFromQuaternion(orn)  # row-major 3x3
        lin, ang = pb.getBaseVelocity(b, physicsClientId=cid)
        d = (pos[0] - com[0], pos[1] - com[1], pos[2] - com[2])
        v = (lin[0] + ang[1] * d[2] - ang[2] * d[1],
             lin[1] + ang[2] * d[0] - ang[0] * d[2],
             lin[2] + ang[0] * d[1] - ang[1] * d[0])

        slip = np.zeros((nw, 2))
        if self._odom is not None:
            o = self._odom
            if initial:
                x0, y0, yaw0 = (float(val) for val in c.initial_base_pose)
                o.reset(q_meas[0], q_meas[1], x0, y0, yaw0)
            else:
                o.update(q_meas[0], q_meas[1], qd_meas[0], qd_meas[1])
            odom = np.array((o.x, o.y, o.yaw, o.v, o.w))
            for i, j in enumerate(self.idx[:nw]):
                ls = pb.getLinkState(b, j, computeLinkVelocity=1, physicsClientId=cid)
                v_c = _rt_mul(r, ls[6])
                slip[i, 0] = v_c[0] - self.wheel_signs[i] * qd[i] * self.wheel_radius
                slip[i, 1] = v_c[1]
        else:
            odom = np.array(list(c.initial_base_pose) + [0.0, 0.0], dtype=float)
        if self.ee_index is not None:
            ee = np.array(self._link_pose(self.ee_index)[0])
        else:
            ee = np.full(3, np.nan)
        return SimState(time=t, names=self.names, position=np.array(q_meas),
                        velocity=np.array(qd_meas), effort=self._effort.copy(),
                        true_position=np.array(q), true_velocity=np.array(qd), odom=odom,
                        base_position=np.array(pos), base_orientation=np.array(orn),
                        base_linear_velocity=np.array(_rt_mul(r, v)),
                        base_angular_velocity=np.array(_rt_mul(r, ang)),
                        ee_position=ee, wheel_slip=slip)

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
