"""
Kinematics of a serial arm on a differential-drive (or fixed) base, read from a URDF by Pinocchio.

Platform state: the root link's pose (x, y, yaw) in the world/odom frame (m, rad); the root
origin stays at the constant height ``base_height`` above the ground (planar ground). The
platform geometry (wheel radii and signs, track, the axle point A, the B matrix, exact-arc
integration) is :class:`vdc_mm_control.core.diff_drive.DiffDrive`, ``kin.base``, read from the
URDF by the loader the model and the simulator use (:mod:`vdc_mm_control.core.urdf`: vendor files
as shipped, unlisted joints locked). Wheel i rolls u_i = sign_i * r_i * dphi_i, so

    v = (u_R + u_L) / 2 at A,   omega = (u_R - u_L) / track      i.e.  [v, w] = B phidot.

Nothing here assumes a number of arm joints: the arm is the chain of ``arm_joints`` (chain order,
1-DOF joints), the tool point is the origin of ``ee_frame``.
"""

import math
from typing import Mapping, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from vdc_mm_control.core.diff_drive import check_drive, DiffDrive
from vdc_mm_control.core.urdf import load_description
from vdc_mm_control.errors import ModelError

#: The platform geometry's old name (the class moved to vdc_mm_control.core.diff_drive).
DiffDriveGeometry = DiffDrive


class MobileManipulatorKinematics:
    """
    End-effector kinematics of the whole robot (platform + arm), controls = joint rates.

    Control vector order: wheels (right, left) then the arm joints in chain order; its rates are
    rad/s. A fixed base has no wheels: the world frame is then the URDF root frame.
    """

    def __init__(self, urdf_path: str, wheel_joints: Sequence[str], arm_joints: Sequence[str],
                 ee_frame: str, wheel_radius: Optional[float] = None,
                 locked_joints: Optional[Mapping[str, float]] = None) -> None:
        """
        Load the URDF (a path or the URDF text) with Pinocchio; ModelError names the parameter.

        Movable joints that are not listed are locked at ``locked_joints`` (default 0), the
        default ``ee_frame`` 'ee_link' falls back to the last arm link (``notices`` says so).
        """
        self.wheel_joints = list(wheel_joints)
        self.arm_joints = list(arm_joints)
        if len(self.wheel_joints) not in (0, 2):
            raise ModelError(
                f'wheel_joints: need 2 (right, left) or 0 (fixed base), got {self.wheel_joints}',
                'wheel_joints')
        if not self.arm_joints:
            raise ModelError('arm_joints: empty', 'arm_joints')
        if len(set(self.wheel_joints + self.arm_joints)) != len(self.wheel_joints) + len(
                self.arm_joints):
            raise ModelError('wheel_joints/arm_joints: a joint is listed twice', 'arm_joints')
        desc = load_description(urdf_path, self.wheel_joints, self.arm_joints, ee_frame,
                                locked_joints, wheel_radius)
        #: what the URDF loader changed (locked joints, squared axes, tool frame)
        self.notices = list(desc.notices)
        self.locked_joints = dict(desc.locked)
        self.ee_frame = ee_frame = desc.ee_frame
        try:
            full = pin.buildModelFromXML(desc.text)
        except Exception as exc:  # noqa: B902 - pinocchio raises plain RuntimeError/ValueError
            raise ModelError(f'cannot load URDF {desc.source!r}: {exc}',
                             'robot_description_file') from None
        for name in self.wheel_joints + self.arm_joints:
            param = 'wheel_joints' if name in self.wheel_joints else 'arm_joints'
            if not full.existJointName(name):
                raise ModelError(f'joint {name!r} not in the URDF', param)
            j = full.joints[full.getJointId(name)]
            if j.nv != 1:
                raise ModelError(f'joint {name!r} has {j.nv} DOF; only 1-DOF joints', param)
        if not full.existFrame(ee_frame):
            raise ModelError(f'ee_frame {ee_frame!r} not in the URDF', 'ee_frame')
        self._check_chain(full)
        #: the platform (None for a fixed base); the planner needs it to drive along root x
        self.base: Optional[DiffDrive] = desc.drive
        check_drive(self.base)
        arm_ids = [full.getJointId(n) for n in self.arm_joints]
        lock = [j for j in range(1, full.njoints) if j not in arm_ids]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        self._fid = self.model.getFrameId(ee_frame)
        order = [self.model.getJointId(n) for n in self.arm_joints]
        if order != sorted(order):
            raise ModelError(f'arm_joints must be in chain order (base to tip): '
                             f'{self.arm_joints}', 'arm_joints')
        self._iq = np.array([self.model.joints[j].idx_q for j in order])
        self._iv = np.array([self.model.joints[j].idx_v for j in order])
        self._cont = np.array([self.model.joints[j].nq == 2 for j in order])
        lo, hi = [], []
        for j, cont in zip(order, self._cont):
            jq = self.model.joints[j].idx_q
            if cont:
                lo.append(-np.inf)
                hi.append(np.inf)
            else:
                lo.append(self.model.lowerPositionLimit[jq])
                hi.append(self.model.upperPositionLimit[jq])
        self.arm_lower = np.array(lo)
        self.arm_upper = np.array(hi)
        vel = [full.velocityLimit[full.joints[full.getJointId(n)].idx_v]
               for n in self.wheel_joints + self.arm_joints]
        self.velocity_limits = np.array([v if v > 0 else np.inf for v in vel])
        self.n_wheels = len(self.wheel_joints)
        self.n_arm = len(self.arm_joints)
        self._b = self.base.B if self.base is not None else None
        self.n = self.n_wheels + self.n_arm

    @property
    def joint_names(self):
        """All joints: wheels then arm."""
        return self.wheel_joints + self.arm_joints

    @property
    def base_height(self) -> float:
        """Height of the base_link origin above the world z = 0 (m); 0 for a fixed base."""
        return self.base.base_height if self.base else 0.0

    def _check_chain(self, full: pin.Model) -> None:
        fj = full.frames[full.getFrameId(self.ee_frame)].parentJoint
        ancestors = set()
        j = fj
        while j > 0:
            ancestors.add(full.names[j])
            j = full.parents[j]
        for name in self.arm_joints:
            if name not in ancestors:
                raise ModelError(
                    f'arm joint {name!r} does not move ee_frame {self.ee_frame!r}', 'ee_frame')
        for name in self.wheel_joints:
            if name in ancestors:
                raise ModelError(f'wheel joint {name!r} carries the end effector',
                                 'wheel_joints')
            if full.parents[full.getJointId(name)] != 0:
                raise ModelError(f'wheel joint {name!r} must be attached to the base link',
                                 'wheel_joints')

    # -- arm --------------------------------------------------------------------------------
    def _pin_q(self, q_arm: np.ndarray) -> np.ndarray:
        if not self._cont.any():
            return np.asarray(q_arm, dtype=float)
        q = pin.neutral(self.model)
        for k, (iq, cont) in enumerate(zip(self._iq, self._cont)):
            if cont:
                q[iq], q[iq + 1] = np.cos(q_arm[k]), np.sin(q_arm[k])
            else:
                q[iq] = q_arm[k]
        return q

    def arm_fk(self, q_arm: np.ndarray) -> np.ndarray:
        """Tool point in base_link (m)."""
        q = self._pin_q(q_arm)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self._fid).translation.copy()

    def arm_fk_jacobian(self, q_arm: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Tool point in base_link (m) and its 3 x n_arm Jacobian (m/rad) in base_link axes."""
        q = self._pin_q(q_arm)
        jac = pin.computeFrameJacobian(self.model, self.data, q, self._fid,
                                       pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        pos = pin.updateFramePlacement(self.model, self.data, self._fid).translation.copy()
        return pos, jac[:3, self._iv]

    # -- whole robot ------------------------------------------------------------------------
    def ee_position(self, pose: np.ndarray, q_arm: np.ndarray) -> np.ndarray:
        """World tool point (m) for base pose (x, y, yaw) and arm angles."""
        f = self.arm_fk(q_arm)
        return self.to_world(pose, f)

    def to_world(self, pose: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Return the world point [m] of ``f``, a point in base_link, at base pose (x, y, yaw)."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return np.array([pose[0] + c * f[0] - s * f[1], pose[1] + s * f[0] + c * f[1],
                         self.base_height + f[2]])

    def ee_jacobian(self, pose: np.ndarray, q_arm: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """World tool point (m) and the 3 x n Jacobian w.r.t. the joint rates (wheels, arm)."""
        f, ja = self.arm_fk_jacobian(q_arm)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        jac = np.zeros((3, self.n))
        nw = self.n_wheels
        if self.base is not None:
            ax, ay = self.base.axle
            # tool-point velocity in base axes for unit v (at A): (1, 0); unit omega: z x (f - a)
            wx, wy = -(f[1] - ay), f[0] - ax
            b = self._b
            for i in range(2):
                bx = b[0, i] + wx * b[1, i]
                by = wy * b[1, i]
                jac[0, i] = c * bx - s * by
                jac[1, i] = s * bx + c * by
        jac[0, nw:] = c * ja[0] - s * ja[1]
        jac[1, nw:] = s * ja[0] + c * ja[1]
        jac[2, nw:] = ja[2]
        return self.to_world(pose, f), jac
