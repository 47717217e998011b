"""
Robot model for the VDC core: URDF -> rigid bodies, joints, platform kinematics, nominal params.

The URDF is read by :func:`vdc_mm_control.core.urdf.load_description` (the loader the planner
and the simulator use too: vendor files as shipped, docs/robot_model.md "Vendor URDFs"): movable
joints that are not listed are locked (fixed at their ``locked_joints`` position), wheel axes
from rounded rpy are squared up, the tool frame defaults to the last arm link. Pinocchio parses
the prepared text (it lumps links on fixed joints - caster, payload, tool, locked fingers and
sensor mounts - into their parent body and expresses every inertia in the child joint frame =
URDF link frame); this module adds what VDC needs on top (vdc_math.md sections 1, 3.2, 6): the
body tree in joint order, the joint z vectors, the differential-drive Jacobian Jw of the root body
(:class:`vdc_mm_control.core.diff_drive.DiffDrive`), limits and nominal parameters. The actuator
models (docs/actuators.md) come from ``<urdf stem>.actuators.yaml`` next to the URDF when it
exists: they set ``pin_model.armature``, ``damping`` and ``friction`` (the nominal VDC actuator
parameters) and are kept in ``RobotModel.actuators`` for the plants. No ROS imports.
"""

import copy
from dataclasses import dataclass
import math
from typing import Dict, List, Mapping, Optional, Sequence

import numpy as np
import pinocchio as pin

from vdc_mm_control.core.actuators import ActuatorParams, ActuatorSpec, resolve_actuators
from vdc_mm_control.core.diff_drive import DiffDrive
from vdc_mm_control.core.regressor import (ACTUATOR_PARAM_NAMES, BODY_PARAM_NAMES,
                                           theta_from_inertia)
from vdc_mm_control.core.urdf import DEFAULT_EE_FRAME, load_description
from vdc_mm_control.errors import ModelError

BASES = ('differential_drive', 'fixed')

#: Minus gravity (z-up world) in the root frame when the root is level [m/s^2].
GRAVITY_UP = np.array([0.0, 0.0, 9.81])

_REVOLUTE_TYPES = ('JointModelRX', 'JointModelRY', 'JointModelRZ', 'JointModelRevoluteUnaligned',
                   'JointModelRUBX', 'JointModelRUBY', 'JointModelRUBZ',
                   'JointModelRevoluteUnboundedUnaligned')
_PRISMATIC_TYPES = ('JointModelPX', 'JointModelPY', 'JointModelPZ',
                    'JointModelPrismaticUnaligned')


@dataclass(frozen=True)
class JointInfo:
    """
    One actuated joint and the rigid body (its child link) it moves.

    rotation/translation: placement of the joint frame in the parent body frame at q = 0.
    axis: unit joint axis in the child (joint) frame; z6 = [0; axis] (revolute) or [axis; 0].
    parent: index of the parent body in joint order, -1 for the root (platform or fixed base).
    """

    name: str
    link: str
    kind: str
    continuous: bool
    axis: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    parent: int
    pin_id: int
    idx_q: int
    idx_v: int
    nq: int

    @property
    def z6(self) -> np.ndarray:
        """Return the 6-D joint vector z (linear first)."""
        z = np.zeros(6)
        if self.kind == 'revolute':
            z[3:] = self.axis
        else:
            z[:3] = self.axis
        return z


def _axis_of(jmodel) -> np.ndarray:
    jdata = jmodel.createData()
    q0 = np.zeros(jmodel.nq)
    if jmodel.nq == 2:
        q0[0] = 1.0
    jmodel.calc(jdata, q0)
    return np.array(jdata.S).reshape(6)


def _body_link_name(pmodel: pin.Model, jid: int) -> str:
    for f in pmodel.frames:
        if f.type == pin.FrameType.BODY and f.parentJoint == jid:
            return f.name
    return pmodel.names[jid]


class RobotModel:
    """
    Kinematic/dynamic description of a serial arm on a differential-drive or fixed base.

    Joint order everywhere: wheels (right, left), then arm joints in chain order. Bodies are the
    child links of these joints, in the same order; the root body (platform) is separate.
    """

    def __init__(self, pin_model: pin.Model, base: str, wheel_joints: Sequence[str],
                 arm_joints: Sequence[str], ee_frame: Optional[str],
                 drive: Optional[DiffDrive], limits: Dict[str, dict],
                 urdf_path: str = '', actuators: Optional[Dict[str, ActuatorParams]] = None,
                 actuator_file: str = '', locked: Optional[Mapping[str, float]] = None,
                 notices: Sequence[str] = ()) -> None:
        """Build from a parsed Pinocchio model; use `from_urdf` instead of calling this."""
        self.pin_model = pin_model
        self.base = base
        self.urdf_path = urdf_path
        self.wheel_joints = list(wheel_joints)
        self.arm_joints = list(arm_joints)
        self.joint_names = self.wheel_joints + self.arm_joints
        self.n_joints = len(self.joint_names)
        self.n_wheels = len(self.wheel_joints)
        self.is_mobile = base == 'differential_drive'
        self._limits = limits
        #: the differential drive (None for a fixed base): radii, track, axle, B, Jw
        self.drive = drive if self.is_mobile else None
        #: unlisted movable joints held fixed: name -> position [rad or m]
        self.locked_joints: Dict[str, float] = dict(locked or {})
        #: what the URDF loader changed (locked joints, squared axes, tool frame), one line each
        self.notices: List[str] = list(notices)
        self.ee_frame = ee_frame
        self.joints = self._extract_joints()
        self.root_link = _body_link_name(pin_model, 1 if self.is_mobile else 0)
        self.gravity_root = GRAVITY_UP.copy()
        d = self.drive
        self.wheel_radius: Optional[float] = d.wheel_radius if d else None
        self.wheel_radii: Optional[tuple] = d.radii if d else None
        self.track: Optional[float] = d.track if d else None
        self.jw = d.wheel_jacobian() if d else None
        self.selection = self._selection_matrix()
        self.ee_frame_id = None
        if ee_frame is not None:
            if not pin_model.existFrame(ee_frame):
                raise ModelError(f"ee_frame '{ee_frame}' is not a link/frame of the URDF",
                                 'ee_frame')
            self.ee_frame_id = pin_model.getFrameId(ee_frame)
        #: joint name -> actuator model (empty: the URDF's <dynamics>, ideal torque sources)
        self.actuators: Dict[str, ActuatorParams] = dict(actuators or {})
        #: the actuator file the models came from ('' if none)
        self.actuator_file = actuator_file
        self.effort_limits = np.array([limits[n]['effort'] for n in self.joint_names])
        self.velocity_limits = np.array([limits[n]['velocity'] for n in self.joint_names])
        self.position_lower = np.array([limits[n]['lower'] for n in self.joint_names])
        self.position_upper = np.array([limits[n]['upper'] for n in self.joint_names])

    @property
    def wheel_separation(self) -> Optional[float]:
        """Return the track [m] (old name, kept for callers; use ``track``)."""
        return self.track

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf(cls, path: str, base: str = 'differential_drive',
                  wheel_joints: Optional[Sequence[str]] = None,
                  arm_joints: Sequence[str] = ('arm_joint_1', 'arm_joint_2', 'arm_joint_3'),
                  ee_frame: Optional[str] = DEFAULT_EE_FRAME,
                  wheel_radius: Optional[float] = None,
                  actuators: ActuatorSpec = 'auto',
                  locked_joints: Optional[Mapping[str, float]] = None) -> 'RobotModel':
        """
        Load a URDF (a path or the URDF text). base: 'differential_drive' (2 wheels) or 'fixed'.

        wheel_joints: (right, left); None = ('wheel_right_joint', 'wheel_left_joint') for a
        differential drive, () for a fixed base. wheel_radius [m] overrides the radius of the
        wheel links' collision cylinders. ee_frame: tool frame (None: no tool frame; the default
        'ee_link' falls back to the link of the last arm joint when the URDF has none).
        locked_joints: position [rad or m] of movable joints that are not listed (default 0):
        they are held there, their links lumped into the parent body (``notices`` says which).
        actuators: 'auto' loads ``<urdf stem>.actuators.yaml`` next to the URDF if it exists
        (none for URDF text), a path loads that file, an ActuatorSet is used as is, None loads
        none (the URDF's <dynamics> stay the nominal damping/friction, armature 0). With
        actuators, every joint must have one; its armature, viscous and Coulomb + Stribeck
        friction become ``pin_model.armature/damping/friction`` (the nominal [J_m, f_v, f_c, 0]).
        Raises ModelError naming the offending joint/link and the parameter at fault
        (``param``: wheel_joints, arm_joints, ee_frame, locked_joints, robot_description_file,
        actuator_file).
        """
        if base not in BASES:
            raise ModelError(f'base must be one of {BASES}, got {base!r}', 'base')
        if wheel_joints is None:
            wheel_joints = (('wheel_right_joint', 'wheel_left_joint')
                            if base == 'differential_drive' else ())
        wheel_joints = list(wheel_joints)
        if base == 'fixed' and wheel_joints:
            raise ModelError('base=fixed takes no wheel_joints, got ' + ', '.join(wheel_joints),
                             'wheel_joints')
        if base == 'differential_drive' and len(wheel_joints) != 2:
            raise ModelError(f'differential_drive needs 2 wheel joints (right, left), '
                             f'got {wheel_joints}', 'wheel_joints')
        if not arm_joints and base == 'fixed':
            raise ModelError('a fixed-base model needs at least one arm joint', 'arm_joints')
        names = list(wheel_joints) + list(arm_joints)
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ModelError(f'joint listed twice: {sorted(dup)}',
                             'wheel_joints' if dup & set(wheel_joints) else 'arm_joints')
        desc = load_description(path, wheel_joints, list(arm_joints), ee_frame, locked_joints,
                                wheel_radius)
        try:
            if base == 'differential_drive':
                pmodel = pin.buildModelFromXML(desc.text, pin.JointModelFreeFlyer())
            else:
                pmodel = pin.buildModelFromXML(desc.text)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f'Pinocchio cannot parse {desc.source!r}: {exc}',
                             'robot_description_file') from exc
        act_set = resolve_actuators(desc.path, actuators)
        act: Dict[str, ActuatorParams] = {}
        if act_set is not None:
            act = dict(zip(names, act_set.for_joints(names)))
            armature = np.array(pmodel.armature)
            damping = np.array(pmodel.damping)
            friction = np.array(pmodel.friction)
            for n, prm in act.items():
                if pmodel.existJointName(n):      # not: a fixed joint, refused further down
                    iv = pmodel.joints[pmodel.getJointId(n)].idx_v
                    armature[iv], damping[iv], friction[iv], _ = prm.nominal_vdc_parameters()
            pmodel.armature = armature
            pmodel.damping = damping
            pmodel.friction = friction
        return cls(pmodel, base, wheel_joints, arm_joints, desc.ee_frame, desc.drive,
                   desc.joint_limits(), desc.path, act,
                   act_set.path if act_set is not None else '', desc.locked, desc.notices)

    def _extract_joints(self) -> List[JointInfo]:
        pm = self.pin_model
        root_id = 1 if self.is_mobile else 0
        listed = set(self.joint_names)
        for jid in range(root_id + 1, pm.njoints):
            if pm.names[jid] not in listed:
                raise ModelError(
                    f"movable joint '{pm.names[jid]}' is not listed in wheel_joints/arm_joints "
                    'and was not locked', 'arm_joints')
        pin_ids = {}
        for n in self.joint_names:
            if not pm.existJointName(n):
                kind = self._limits[n]['type']
                raise ModelError(f"joint '{n}' is of type '{kind}', not an actuated 1-DOF joint",
                                 'wheel_joints' if n in self.wheel_joints else 'arm_joints')
            pin_ids[n] = pm.getJointId(n)
        joints = []
        for k, n in enumerate(self.joint_names):
            jid = pin_ids[n]
            jm = pm.joints[jid]
            short = jm.shortname()
            if short in _REVOLUTE_TYPES:
                kind = 'revolute'
            elif short in _PRISMATIC_TYPES:
                kind = 'prismatic'
            else:
                raise ModelError(f"joint '{n}': unsupported joint model {short}",
                                 'wheel_joints' if k < self.n_wheels else 'arm_joints')
            s6 = _axis_of(jm)
            axis = s6[3:] if kind == 'revolute' else s6[:3]
            axis = axis / np.linalg.norm(axis)
            parent_pin = pm.parents[jid]
            if k < self.n_wheels:
                if parent_pin != root_id:
                    raise ModelError(f"wheel joint '{n}' must be attached to the root link "
                                     f"'{_body_link_name(pm, root_id)}'", 'wheel_joints')
                if kind != 'revolute':
                    raise ModelError(f"wheel joint '{n}' must be revolute/continuous",
                                     'wheel_joints')
                parent = -1
            else:
                a = k - self.n_wheels
                if a == 0:
                    want = root_id
                else:
                    want = pin_ids[self.arm_joints[a - 1]]
                if parent_pin != want:
                    raise ModelError(
                        f"arm joint '{n}' is not the child of "
                        f"'{pm.names[want] if a else _body_link_name(pm, root_id)}' "
                        '(arm_joints must form one serial chain from the base, in order; '
                        'branching arms are not supported)', 'arm_joints')
                parent = -1 if a == 0 else k - 1
            pl = pm.jointPlacements[jid]
            joints.append(JointInfo(
                name=n, link=_body_link_name(pm, jid), kind=kind, continuous=jm.nq == 2,
                axis=axis, rotation=np.array(pl.rotation), translation=np.array(pl.translation),
                parent=parent, pin_id=jid, idx_q=jm.idx_q, idx_v=jm.idx_v, nq=jm.nq))
        return joints

    def _selection_matrix(self) -> np.ndarray:
        s = np.zeros((self.pin_model.nv, self.n_joints))
        for k, j in enumerate(self.joints):
            s[j.idx_v, k] = 1.0
        if self.is_mobile:
            s[0:6, 0:2] = self.jw
        return s

    # ------------------------------------------------------------------ Pinocchio helpers
    def pin_configuration(self, q: Sequence[float],
                          base_pose: Optional[pin.SE3] = None) -> np.ndarray:
        """Return Pinocchio's q for joint positions q [rad or m] (and the root pose if mobile)."""
        pq = pin.neutral(self.pin_model)
        if self.is_mobile:
            pose = pin.SE3.Identity() if base_pose is None else base_pose
            pq[0:7] = pin.SE3ToXYZQUAT(pose)
        for k, j in enumerate(self.joints):
            if j.nq == 2:
                pq[j.idx_q] = math.cos(q[k])
                pq[j.idx_q + 1] = math.sin(q[k])
            else:
                pq[j.idx_q] = q[k]
        return pq

    def pin_velocity(self, qd: Sequence[float]) -> np.ndarray:
        """Return Pinocchio's v = S qd for joint rates qd (nonholonomic root twist included)."""
        return self.selection @ np.asarray(qd, dtype=float)

    def ee_position(self, q: Sequence[float], base_pose: Optional[pin.SE3] = None) -> np.ndarray:
        """Return the ee_frame position [m] in the world (mobile) / root (fixed) frame."""
        if self.ee_frame_id is None:
            raise ModelError('no ee_frame configured', 'ee_frame')
        data = self.pin_model.createData()
        pin.framesForwardKinematics(self.pin_model, data, self.pin_configuration(q, base_pose))
        return np.array(data.oMf[self.ee_frame_id].translation)

    def reduced_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         data: Optional[pin.Data] = None):
        """
        Return (S^T M S, S^T nle(q, S qd)) at joint state (q, qd), level root at the origin.

        Rigid-body part only (no armature/friction: Pinocchio's crba adds ``armature`` to the
        diagonal, it is taken off again); Jw is constant in the root, so S-dot = 0.
        """
        data = data if data is not None else self.pin_model.createData()
        pq = self.pin_configuration(q)
        s = self.selection
        m = pin.crba(self.pin_model, data, pq)
        m = np.triu(m) + np.triu(m, 1).T - np.diag(self.pin_model.armature)
        h = s.T @ pin.nonLinearEffects(self.pin_model, data, pq, s @ np.asarray(qd, dtype=float))
        return s.T @ m @ s, h

    def body_inertia_diagonal(self, pin_id: int) -> np.ndarray:
        """Return [m, m, m, diag(I_O)] of a body: mass and inertia about its frame origin."""
        iner = self.pin_model.inertias[pin_id]
        c = np.array(iner.lever)
        i_o = np.array(iner.inertia) + iner.mass * ((c @ c) * np.eye(3) - np.outer(c, c))
        return np.array([iner.mass] * 3 + list(np.diag(i_o)))

    # ------------------------------------------------------------------ parameters
    def body_theta(self, pin_id: int) -> np.ndarray:
        """Return theta13 of Pinocchio body pin_id (lumped inertia, joint frame)."""
        inertia = self.pin_model.inertias[pin_id]
        return theta_from_inertia(inertia.mass, np.array(inertia.lever),
                                  np.array(inertia.inertia))

    def actuator_theta(self, k: int) -> np.ndarray:
        """
        Return the nominal [J_m, f_v, f_c, f_0] of joint k.

        (armature, damping, friction, 0) of the Pinocchio model: from the actuator file
        (armature, viscous, Coulomb + Stribeck) or, without one, (0, URDF damping, URDF friction).
        """
        iv = self.joints[k].idx_v
        pm = self.pin_model
        return np.array([float(pm.armature[iv]), float(pm.damping[iv]),
                         float(pm.friction[iv]), 0.0])

    def subsystem_names(self) -> List[str]:
        """Return subsystem names in parameter-vector order: bodies, then actuators."""
        names = ['body/' + self.root_link] if self.is_mobile else []
        names += ['body/' + j.link for j in self.joints]
        names += ['actuator/' + j.name for j in self.joints]
        return names

    def nominal_parameters(self) -> Dict[str, np.ndarray]:
        """Return nominal parameters per subsystem (13 per body, 4 per actuator)."""
        out = {}
        if self.is_mobile:
            out['body/' + self.root_link] = self.body_theta(1)
        for j in self.joints:
            out['body/' + j.link] = self.body_theta(j.pin_id)
        for k, j in enumerate(self.joints):
            out['actuator/' + j.name] = self.actuator_theta(k)
        return out

    def parameter_labels(self) -> List[str]:
        """Return one label per entry of the flat parameter vector ('<subsystem>/<param>')."""
        labels = []
        for name in self.subsystem_names():
            pnames = BODY_PARAM_NAMES if name.startswith('body/') else ACTUATOR_PARAM_NAMES
            labels += [f'{name}/{p}' for p in pnames]
        return labels

    def perturbed(self, scale: float, seed: int = 0) -> 'RobotModel':
        """
        Return a copy whose bodies and actuators are scaled by random factors in [1-s, 1+s].

        Per body: mass, each COM coordinate and each principal moment of inertia get their own
        factor (the principal axes are kept; the triangle inequality is restored if needed), so
        every perturbed body is physically consistent. Per actuator: armature, damping and
        friction get a factor each (the actuator models in ``actuators`` get the same factors:
        armature; viscous; Coulomb, Stribeck and load-dependent friction). scale = 0 returns an
        identical model.
        """
        if not 0.0 <= scale < 1.0:
            raise ModelError(f'perturbation scale must be in [0, 1), got {scale}')
        rng = np.random.default_rng(seed)
        pm = pin.Model(self.pin_model)
        for jid in range(1, pm.njoints):          # 0 = universe; 1 = root body if mobile
            f = rng.uniform(1.0 - scale, 1.0 + scale, size=7)
            iner = pm.inertias[jid]
            mass = iner.mass * f[0]
            com = np.array(iner.lever) * f[1:4]
            evals, evecs = np.linalg.eigh(np.array(iner.inertia))
            ev = np.maximum(evals, 0.0) * f[4:7]
            for _ in range(3):
                i = int(np.argmax(ev))
                others = ev.sum() - ev[i]
                if ev[i] > others:
                    ev[i] = others
            inertia = evecs @ np.diag(ev) @ evecs.T
            pm.inertias[jid] = pin.Inertia(mass, com, 0.5 * (inertia + inertia.T))
        damping = np.array(pm.damping)
        friction = np.array(pm.friction)
        armature = np.array(pm.armature)
        actuators = dict(self.actuators)
        for j in self.joints:
            f = rng.uniform(1.0 - scale, 1.0 + scale, size=3)
            armature[j.idx_v] *= f[0]
            damping[j.idx_v] *= f[1]
            friction[j.idx_v] *= f[2]
            if j.name in actuators:
                actuators[j.name] = actuators[j.name].scaled(f[0], f[1], f[2])
        pm.damping = damping
        pm.friction = friction
        pm.armature = armature
        return RobotModel(pm, self.base, self.wheel_joints, self.arm_joints, self.ee_frame,
                          self.drive, copy.deepcopy(self._limits), self.urdf_path, actuators,
                          self.actuator_file, self.locked_joints, self.notices)
