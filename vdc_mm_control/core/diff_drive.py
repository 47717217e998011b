"""
The differential-drive platform: geometry, wheel Jacobian, B matrix, pose integration (no ROS).

One home for every use of the two driving wheels: the controller's model (the root twist from
the wheel rates, :meth:`DiffDrive.wheel_jacobian`), the planner (:meth:`DiffDrive.B`,
:meth:`DiffDrive.integrate`, :meth:`DiffDrive.integrate_path`), the simulator's encoder odometry
and the wheel-base driver's odometry (:func:`arc_step`, :func:`rk2_step`). The geometry is read
from the URDF once, by :func:`vdc_mm_control.core.urdf.load_description`, which calls
:meth:`DiffDrive.from_wheels` with the wheel centres and axes in the root frame.

Conventions (docs/robot_model.md "The differential drive"), SI units:

* root frame: the URDF root link (``base_link`` or ``base_footprint``), z up;
* A: the axle point, mid-point of the two wheel centres projected on the ground plane, at
  ``axle`` = (x_A, y_A) in the root frame; ``track``: horizontal distance between the centres;
* forward direction x_a = y_a x e_z, y_a the unit vector from the right to the left wheel centre;
  ``heading``: its angle in the root frame (0 for every REP 103 robot: x forward, y left);
* wheel i (right, left) rolls u_i = s_i r_i dphi_i forward (``signs`` s_i = +1 when a positive
  joint rate rolls it forward, ``radii`` r_i);

      v = (u_R + u_L) / 2 (speed of A along x_a),  omega = (u_R - u_L) / track,
      [v, omega]^T = B [phidot_R, phidot_L]^T.

* pose (x, y, yaw): the root origin in the world (odometry) frame; A moves along the direction
  yaw + heading, the root origin follows as a rigid body: p = A - R(yaw) a.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence, Tuple

import numpy as np

from vdc_mm_control.errors import ModelError

#: Wheel axes must be this parallel to the axle (rad) once the URDF loader has squared them up.
AXIS_EXACT = 1e-9


def _sinc_half(half: float) -> float:
    """Return sin(half) / half (its series near 0)."""
    return math.sin(half) / half if abs(half) > 1e-4 else 1.0 - half * half / 6.0


def arc_step(x: float, y: float, direction: float, ds: float,
             dth: float) -> Tuple[float, float]:
    """
    Move point A by an exact arc: travel ``ds`` [m] while its direction turns by ``dth`` [rad].

    Constant wheel rates over the step make A run on a circle: the chord is
    ds sin(dth/2)/(dth/2) along ``direction + dth/2`` (``direction`` [rad]: A's direction of
    travel at the start, in the world). Returns the new (x, y) of A.
    """
    half = 0.5 * dth
    chord = ds * _sinc_half(half)
    return x + chord * math.cos(direction + half), y + chord * math.sin(direction + half)


def rk2_step(x: float, y: float, direction: float, ds: float,
             dth: float) -> Tuple[float, float]:
    """
    Move point A by the second-order Runge-Kutta step: ``ds`` along the mid-step direction.

    x += ds cos(direction + dth/2), y += ds sin(direction + dth/2): the exact arc to second
    order in dth (relative error dth^2/24 of the chord).
    """
    mid = direction + 0.5 * dth
    return x + ds * math.cos(mid), y + ds * math.sin(mid)


STEPS = {'arc': arc_step, 'rk2': rk2_step}


@dataclass(frozen=True)
class DiffDrive:
    """
    Geometry of a two-wheel differential drive; see the module docstring for the conventions.

    radii (right, left) [m]; signs (right, left): +1 when a positive joint rate rolls the wheel
    forward; track [m]; axle: A = (x, y) in the root frame [m]; heading: angle of the forward
    direction in the root frame [rad]; base_height: height of the root origin above the ground
    when both wheels touch it [m]; joints: the wheel joint names (right, left), for messages.
    """

    radii: Tuple[float, float]
    signs: Tuple[float, float]
    track: float
    axle: Tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    base_height: float = 0.0
    joints: Tuple[str, str] = ('right wheel', 'left wheel')

    def __post_init__(self) -> None:
        """Refuse geometry no platform can have (radii, track, signs)."""
        if not (all(r > 0.0 and math.isfinite(r) for r in self.radii)
                and self.track > 0.0 and math.isfinite(self.track)):
            raise ModelError(f'wheel radii {self.radii} and track {self.track} must be positive',
                             'wheel_joints')
        if any(s not in (1.0, -1.0) for s in self.signs):
            raise ModelError(f'wheel signs must be +1 or -1, got {self.signs}', 'wheel_joints')

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_wheels(cls, centres: Sequence[Sequence[float]], axes: Sequence[Sequence[float]],
                    radii: Sequence[float],
                    joints: Tuple[str, str] = ('right wheel', 'left wheel')) -> 'DiffDrive':
        """
        Return the drive of wheels at ``centres`` turning about ``axes`` (root frame, m / unit).

        The axes must be parallel to the axle (the horizontal line through the two centres) to
        ``AXIS_EXACT``; :func:`vdc_mm_control.core.urdf.load_description` squares up axes within
        2 mrad first. Raises ModelError (param 'wheel_joints') naming the joint otherwise.
        """
        ez = np.array([0.0, 0.0, 1.0])
        c = [np.asarray(p, dtype=float).reshape(3) for p in centres]
        a = [np.asarray(v, dtype=float).reshape(3) for v in axes]
        a = [v / np.linalg.norm(v) for v in a]
        d = c[1] - c[0]
        dh = d - (d @ ez) * ez
        track = float(np.linalg.norm(dh))
        if track < 1e-6:
            raise ModelError(f"wheel joints '{joints[0]}' and '{joints[1]}' are at the same "
                             'place', 'wheel_joints')
        ya = dh / track
        signs = []
        for name, v in zip(joints, a):
            tilt = math.acos(min(1.0, abs(float(v @ ya))))
            if tilt > AXIS_EXACT:
                raise ModelError(
                    f"wheel joint '{name}': axis {np.round(v, 6).tolist()} (root frame) is not "
                    f'parallel to the axle {np.round(ya, 6).tolist()} (the line joining the wheel '
                    f'centres): {tilt * 1e3:.3f} mrad off, not a differential drive',
                    'wheel_joints')
            signs.append(1.0 if v @ ya > 0.0 else -1.0)
        xa = np.cross(ya, ez)
        mid = 0.5 * (c[0] + c[1])
        r = tuple(float(x) for x in radii)
        height = float(np.mean([r[i] - c[i][2] for i in range(2)]))
        return cls(radii=r, signs=(signs[0], signs[1]), track=track,
                   axle=(float(mid[0]), float(mid[1])),
                   heading=float(math.atan2(xa[1], xa[0])), base_height=height,
                   joints=(str(joints[0]), str(joints[1])))

    # ------------------------------------------------------------------ rates
    @property
    def wheel_radius(self) -> float:
        """Return the mean wheel radius [m]."""
        return 0.5 * (self.radii[0] + self.radii[1])

    @property
    def B(self) -> np.ndarray:  # noqa: N802 - the matrix's name in the docs
        """Return the 2x2 map wheel rates (right, left) [rad/s] -> (v [m/s], omega [rad/s])."""
        ur = self.signs[0] * self.radii[0]
        ul = self.signs[1] * self.radii[1]
        return np.array([[0.5 * ur, 0.5 * ul], [ur / self.track, -ul / self.track]])

    @property
    def B_inv(self) -> np.ndarray:  # noqa: N802
        """Return B^-1: (v, omega) -> wheel rates (right, left) [rad/s]."""
        ur = self.signs[0] * self.radii[0]
        ul = self.signs[1] * self.radii[1]
        h = 0.5 * self.track
        return np.array([[1.0 / ur, h / ur], [1.0 / ul, -h / ul]])

    def body_rates(self, rate_right: float, rate_left: float) -> Tuple[float, float]:
        """Return (v [m/s], omega [rad/s]) from the wheel joint rates [rad/s] (= B phidot)."""
        ur = self.signs[0] * self.radii[0] * rate_right
        ul = self.signs[1] * self.radii[1] * rate_left
        return 0.5 * (ur + ul), (ur - ul) / self.track

    def wheel_rates(self, v: float, omega: float) -> np.ndarray:
        """Return the wheel joint rates (right, left) [rad/s] for (v [m/s], omega [rad/s])."""
        return self.B_inv @ np.array([float(v), float(omega)])

    def wheel_increments_for_turn(self, dyaw: float) -> np.ndarray:
        """Return the wheel angle increments [rad] that turn the platform by dyaw about A."""
        return self.wheel_rates(0.0, dyaw)

    def root_velocity(self, v: float, omega: float) -> Tuple[float, float, float]:
        """Return (vx, vy, wz) of the root origin in root axes for (v at A, omega)."""
        ax, ay = self.axle
        c, s = math.cos(self.heading), math.sin(self.heading)
        return v * c + omega * ay, v * s - omega * ax, omega

    def wheel_jacobian(self) -> np.ndarray:
        """
        Return Jw (6x2): the root body's twist (linear first, root frame) from the wheel rates.

        Column i: [v_i x_a - omega_i e_z x a; omega_i e_z] with (v_i, omega_i) = B[:, i], the
        velocity of the root origin of a rigid body whose point A moves at v x_a while it turns
        at omega (vdc_math.md section 3.2). Constant in the root frame.
        """
        b = self.B
        jw = np.zeros((6, 2))
        for i in range(2):
            jw[0, i], jw[1, i], jw[5, i] = self.root_velocity(b[0, i], b[1, i])
        return jw

    # ------------------------------------------------------------------ poses
    def axle_point(self, pose: Sequence[float]) -> Tuple[float, float]:
        """Return the world position of A for a root pose (x, y, yaw)."""
        ax, ay = self.axle
        c, s = math.cos(pose[2]), math.sin(pose[2])
        return pose[0] + c * ax - s * ay, pose[1] + s * ax + c * ay

    def pose_from_axle(self, xa: float, ya: float, yaw: float) -> np.ndarray:
        """Return the root pose (x, y, yaw) whose point A is at (xa, ya)."""
        ax, ay = self.axle
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([xa - (c * ax - s * ay), ya - (s * ax + c * ay), yaw])

    def integrate(self, pose: Sequence[float], dphi: Sequence[float],
                  method: str = 'arc') -> np.ndarray:
        """
        Return the root pose after wheel increments dphi (right, left) [rad].

        method 'arc': the wheel rates constant over the increment (an exact circular arc of A,
        what wheel odometry does); 'rk2': the midpoint rule (:func:`rk2_step`). The yaw is not
        wrapped.
        """
        ds, dth = self.body_rates(float(dphi[0]), float(dphi[1]))
        xa, ya = self.axle_point(pose)
        th = float(pose[2])
        xa, ya = STEPS[method](xa, ya, th + self.heading, ds, dth)
        return self.pose_from_axle(xa, ya, th + dth)

    def integrate_path(self, pose: Sequence[float], phi: np.ndarray) -> np.ndarray:
        """
        Return the root poses (m, 3) along wheel-angle samples ``phi`` (m, 2) [rad].

        ``pose`` is the pose at phi[0]; between consecutive samples the wheel rates are taken
        constant (exact arcs, as :meth:`integrate`). Vectorised: the heading is a linear function
        of the wheel angles, so every arc is known before the chords are summed.
        """
        phi = np.asarray(phi, dtype=float)
        dphi = np.diff(phi, axis=0)
        b = self.B
        ds = dphi @ b[0]
        dth = dphi @ b[1]
        th = float(pose[2]) + np.concatenate([[0.0], np.cumsum(dth)])
        chord = ds * np.sinc(dth / (2.0 * math.pi))  # ds sin(dth/2) / (dth/2)
        mid = th[:-1] + self.heading + 0.5 * dth
        a0 = self.axle_point(pose)
        a = np.empty((phi.shape[0], 2))
        a[0] = a0
        a[1:, 0] = a0[0] + np.cumsum(chord * np.cos(mid))
        a[1:, 1] = a0[1] + np.cumsum(chord * np.sin(mid))
        ax, ay = self.axle
        c, s = np.cos(th), np.sin(th)
        return np.column_stack([a[:, 0] - (c * ax - s * ay), a[:, 1] - (s * ax + c * ay), th])


def wrap_angle(angle: float) -> float:
    """Return ``angle`` wrapped to (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def check_drive(drive: Optional[DiffDrive], want_heading: float = 0.0,
                tolerance: float = AXIS_EXACT) -> None:
    """
    Refuse a drive whose forward direction is not ``want_heading`` in the root frame.

    For code written for REP 103 platforms (x forward): a heading of pi means the wheel joints
    were given as (left, right). Raises ModelError (param 'wheel_joints').
    """
    if drive is None:
        return
    err = abs(wrap_angle(drive.heading - want_heading))
    if err <= tolerance:
        return
    if abs(err - math.pi) <= tolerance:
        raise ModelError(f'wheel_joints must be (right, left): {list(drive.joints)} are '
                         '(left, right)', 'wheel_joints')
    raise ModelError(f'the axle of {list(drive.joints)} is turned by {drive.heading:.6f} rad '
                     'in the root frame: the platform must drive along the root x axis',
                     'wheel_joints')
