"""
Kinematics of a serial arm on a differential-drive (or fixed) base, read from a URDF by Pinocchio.

Platform state: base_link pose (x, y, yaw) in the world/odom frame (m, rad); the base_link origin
stays at the constant height ``base_height`` above the ground (planar ground). The unicycle point
is the midpoint A of the two wheel contact points, at ``axle`` (x_a, y_a) in base_link.
Wheel i at lateral position y_i rolls a distance u_i = sign_i * r * dphi_i, so

    v = (u_R + u_L) / 2 at A,   omega = (u_R - u_L) / (y_L - y_R)      i.e.  [v, w] = B phidot.

Nothing here assumes a number of arm joints: the arm is the chain of ``arm_joints`` (chain order,
1-DOF joints), the tool point is the origin of ``ee_frame``.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from vdc_mm_control.planning.errors import PlanningError


class KinematicsError(PlanningError):
    """
    The URDF and the joint/frame names do not describe a supported robot.

    ``param`` names the configuration entry at fault (robot_description_file, wheel_joints,
    arm_joints, ee_frame, wheel_radius).
    """

    def __init__(self, message: str, param: str = 'arm_joints') -> None:
        super().__init__(message)
        self.param = param


@dataclass(frozen=True)
class DiffDriveGeometry:
    """Differential-drive geometry (m); see the module docstring for the conventions."""

    wheel_radius: float
    wheel_y: Tuple[float, float]      # lateral positions (right, left) in base_link
    wheel_sign: Tuple[float, float]   # +1 when a positive joint rate rolls the robot forward
    axle: Tuple[float, float]         # A = wheel midpoint (x, y) in base_link
    base_height: float                # base_link origin above the ground

    @property
    def separation(self) -> float:
        """Distance between the wheel contact points (m)."""
        return self.wheel_y[1] - self.wheel_y[0]

    @property
    def B(self) -> np.ndarray:
        """2x2 map from wheel rates (right, left) in rad/s to (v at A in m/s, omega in rad/s)."""
        r = self.wheel_radius
        sr, sl = self.wheel_sign
        d = self.separation
        return np.array([[0.5 * r * sr, 0.5 * r * sl], [r * sr / d, -r * sl / d]])

    def wheel_increments_for_turn(self, dyaw: float) -> np.ndarray:
        """Wheel angle increments (rad) that turn the platform in place by dyaw (rad) about A."""
        r = self.wheel_radius
        ym = 0.5 * (self.wheel_y[0] + self.wheel_y[1])
        u = np.array([-(self.wheel_y[0] - ym), -(self.wheel_y[1] - ym)]) * dyaw
        return u / (np.array(self.wheel_sign) * r)

    def integrate(self, pose: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        """
        Return the base pose after wheel increments dphi (rad): exact arc of the unicycle.

        The wheel rates are taken constant over the increment (a circular arc of A), which is
        what wheel odometry does on a robot.
        """
        r = self.wheel_radius
        ur = self.wheel_sign[0] * r * float(dphi[0])
        ul = self.wheel_sign[1] * r * float(dphi[1])
        ds = 0.5 * (ur + ul)
        dth = (ur - ul) / self.separation
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        c, s = math.cos(th), math.sin(th)
        ax, ay = self.axle
        px = x + c * ax - s * ay
        py = y + s * ax + c * ay
        half = 0.5 * dth
        # chord = ds sin(half)/half (series near 0)
        chord = ds * (math.sin(half) / half if abs(half) > 1e-4 else 1.0 - half * half / 6.0)
        px += chord * math.cos(th + half)
        py += chord * math.sin(th + half)
        th2 = th + dth
        c2, s2 = math.cos(th2), math.sin(th2)
        return np.array([px - (c2 * ax - s2 * ay), py - (s2 * ax + c2 * ay), th2])


def _joint_axis(jmodel) -> np.ndarray:
    """Rotation axis of a 1-DOF revolute joint in its own frame (from its motion subspace)."""
    jdata = jmodel.createData()
    q = np.zeros(jmodel.nq)
    if jmodel.nq == 2:
        q[0] = 1.0
    jmodel.calc(jdata, q)
    s = np.array(jdata.S).reshape(6, -1)[:, 0]
    return s[3:] / np.linalg.norm(s[3:])


class MobileManipulatorKinematics:
    """
    End-effector kinematics of the whole robot (platform + arm), controls = joint rates.

    Control vector order: wheels (right, left) then the arm joints in chain order; its rates are
    rad/s. A fixed base has no wheels: the world frame is then the URDF root frame.
    """

    def __init__(self, urdf_path: str, wheel_joints: Sequence[str], arm_joints: Sequence[str],
                 ee_frame: str, wheel_radius: Optional[float] = None) -> None:
        """Load the URDF with Pinocchio; raises KinematicsError naming the bad joint/frame."""
        try:
            full = pin.buildModelFromUrdf(urdf_path)
        except Exception as exc:  # noqa: B902 - pinocchio raises plain RuntimeError/ValueError
            raise KinematicsError(f'cannot load URDF {urdf_path!r}: {exc}',
                                  'robot_description_file') from None
        self.wheel_joints = list(wheel_joints)
        self.arm_joints = list(arm_joints)
        self.ee_frame = ee_frame
        if len(self.wheel_joints) not in (0, 2):
            raise KinematicsError(
                f'wheel_joints: need 2 (right, left) or 0 (fixed base), got {self.wheel_joints}',
                'wheel_joints')
        if not self.arm_joints:
            raise KinematicsError('arm_joints: empty')
        for name in self.wheel_joints + self.arm_joints:
            param = 'wheel_joints' if name in self.wheel_joints else 'arm_joints'
            if not full.existJointName(name):
                raise KinematicsError(f'joint {name!r} not in the URDF', param)
            j = full.joints[full.getJointId(name)]
            if j.nv != 1:
                raise KinematicsError(f'joint {name!r} has {j.nv} DOF; only 1-DOF joints', param)
        if len(set(self.wheel_joints + self.arm_joints)) != len(self.wheel_joints) + len(
                self.arm_joints):
            raise KinematicsError('wheel_joints/arm_joints: a joint is listed twice')
        if not full.existFrame(ee_frame):
            raise KinematicsError(f'ee_frame {ee_frame!r} not in the URDF', 'ee_frame')
        self._check_chain(full)
        self.base = self._base_geometry(full, urdf_path, wheel_radius) if self.wheel_joints \
            else None
        arm_ids = [full.getJointId(n) for n in self.arm_joints]
        lock = [j for j in range(1, full.njoints) if j not in arm_ids]
        self.model = pin.buildReducedModel(full, lock, pin.neutral(full))
        self.data = self.model.createData()
        self._fid = self.model.getFrameId(ee_frame)
        order = [self.model.getJointId(n) for n in self.arm_joints]
        if order != sorted(order):
            raise KinematicsError(f'arm_joints must be in chain order (base to tip): '
                                  f'{self.arm_joints}')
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
                raise KinematicsError(
                    f'arm joint {name!r} does not move ee_frame {self.ee_frame!r}')
        for name in self.wheel_joints:
            if name in ancestors:
                raise KinematicsError(f'wheel joint {name!r} carries the end effector',
                                      'wheel_joints')
            if full.parents[full.getJointId(name)] != 0:
                raise KinematicsError(f'wheel joint {name!r} must be attached to the base link',
                                      'wheel_joints')

    def _base_geometry(self, full: pin.Model, path: str,
                       wheel_radius: Optional[float]) -> DiffDriveGeometry:
        radius = wheel_radius
        if radius is None:
            radius = self._cylinder_radius(full, path)
        ys, signs, xs, zs = [], [], [], []
        for name in self.wheel_joints:
            jid = full.getJointId(name)
            placement = full.jointPlacements[jid]
            axis = placement.rotation @ _joint_axis(full.joints[jid])
            if abs(axis[1]) < 0.99:
                raise KinematicsError(f'wheel joint {name!r}: axis {axis} is not lateral (y)',
                                      'wheel_joints')
            # positive rotation about +y rolls forward: (axis x z)_x = axis_y
            signs.append(float(np.sign(axis[1])))
            xs.append(placement.translation[0])
            ys.append(placement.translation[1])
            zs.append(placement.translation[2])
        if not ys[0] < ys[1]:
            raise KinematicsError(
                f'wheel_joints must be (right, left): {self.wheel_joints} have y = {ys}',
                'wheel_joints')
        return DiffDriveGeometry(
            wheel_radius=float(radius), wheel_y=(float(ys[0]), float(ys[1])),
            wheel_sign=(signs[0], signs[1]), axle=(float(np.mean(xs)), float(np.mean(ys))),
            base_height=float(radius - np.mean(zs)))

    def _cylinder_radius(self, full: pin.Model, path: str) -> float:
        try:
            geom = pin.buildGeomFromUrdf(full, path, pin.GeometryType.COLLISION)
        except Exception as exc:  # noqa: B902
            raise KinematicsError(f'cannot read collision geometry: {exc}; set wheel_radius',
                                  'wheel_radius')
        radii = []
        for name in self.wheel_joints:
            jid = full.getJointId(name)
            found = [g.geometry.radius for g in geom.geometryObjects
                     if g.parentJoint == jid and hasattr(g.geometry, 'halfLength')]
            if not found:
                raise KinematicsError(f'wheel joint {name!r}: no collision cylinder; '
                                      f'set wheel_radius', 'wheel_radius')
            radii.append(found[0])
        if abs(radii[0] - radii[1]) > 1e-9:
            raise KinematicsError(f'wheel radii differ: {radii}', 'wheel_radius')
        return float(radii[0])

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
        return self._to_world(pose, f)

    def _to_world(self, pose: np.ndarray, f: np.ndarray) -> np.ndarray:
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
        return self._to_world(pose, f), jac
