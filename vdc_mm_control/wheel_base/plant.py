"""
Physics of the emulated base: two 12 V DC gear motors on a differential-drive robot.

The motor values are those of the wheel actuator type in the package's actuator file
(``urdf/vdc_mobile_manipulator.actuators.yaml``, docs/actuators.md; :func:`default_motor`):
estimates consistent with the only known data (12 V, 200 rpm, 30:1): at 12 V without load the
wheel turns at ~20.9 rad/s (200 rpm) drawing ~0.1 A. Model per motor: the armature
``L di/dt = V - R i - Ke N w``, integrated exactly for a constant voltage over a step by the
package's one DC motor model (:func:`vdc_mm_control.core.actuators.rl_current_step`); wheel torque
``N eta Kt i`` (Kt = Ke, eta applied in both directions), gearbox friction at the wheel
``tc tanh(w / 0.05) + b w``. The base rolls without slip; rigid-body dynamics with the axle
midpoint at the centre of mass::

    M [dw_r, dw_l] = [tau_r, tau_l],  M = [[Jw + m r^2/4 + I r^2/B^2, m r^2/4 - I r^2/B^2], sym]

where Jw = wheel inertia + N^2 J_rotor. PWM is modelled by its average voltage duty * Vbat; duty 0
in DISABLED shorts the motor (brake). Battery: Vbat = V_oc - R_bat * |supply current|.
"""

from dataclasses import dataclass
import math
from typing import Tuple

from vdc_mm_control.core.actuators import ActuatorParams, rl_current_step
from vdc_mm_control.core.diff_drive import arc_step


@dataclass(frozen=True)
class MotorParams:
    """One wheel drive (the actuator file's wheel type, see :meth:`from_actuator`)."""

    resistance: float = 4.0          # armature R [ohm] (I_stall = 3 A at 12 V)
    inductance: float = 1.5e-3       # armature L [H] (tau_e = 0.375 ms)
    ke: float = 0.0185               # back-EMF constant = Kt at the motor [V s/rad = N m/A]
    gear_ratio: float = 30.0         # N
    efficiency: float = 0.75         # eta of the gearbox
    rotor_inertia: float = 1.0e-6    # J_rotor [kg m^2] (reflected: N^2 J = 9e-4 at the wheel)
    coulomb_friction: float = 0.02   # tc at the wheel [N m]
    viscous_friction: float = 1.0e-3  # b at the wheel [N m s/rad]
    encoder_cpr: int = 100           # encoder lines (E4P-100), x4 decoding
    current_sense_resolution: float = 10.0 / 1024  # MCU ADC step [A] (10 bit over +-5 A)
    pwm_frequency: float = 15625.0   # [Hz] (16 MHz, 10-bit fast PWM)
    current_samples: int = 4         # ADC conversions averaged per tick

    @property
    def torque_constant(self) -> float:
        """Wheel torque per motor current, N eta Kt [N m/A] (0.416)."""
        return self.gear_ratio * self.efficiency * self.ke

    @classmethod
    def from_actuator(cls, p: ActuatorParams, encoder_cpr: int = 100) -> 'MotorParams':
        """
        Return the drive of an actuator-file ``dc_motor`` type (output-side values).

        Ke = k_t / N, eta = 1 - load_friction, J_rotor = armature / N^2, tc = coulomb,
        b = viscous; the current measurement as it is.
        """
        n = p.gear_ratio
        return cls(resistance=p.resistance, inductance=p.inductance,
                   ke=p.torque_constant / n, gear_ratio=n, efficiency=1.0 - p.load_friction,
                   rotor_inertia=p.armature / (n * n), coulomb_friction=p.coulomb,
                   viscous_friction=p.viscous, encoder_cpr=encoder_cpr,
                   current_sense_resolution=p.current_sense_resolution,
                   pwm_frequency=p.pwm_frequency, current_samples=int(p.current_samples))

    @property
    def counts_per_rev(self) -> int:
        """Return the encoder counts per wheel turn (4 x CPR x N = 12,000)."""
        return int(4 * self.encoder_cpr * self.gear_ratio)


@dataclass(frozen=True)
class BaseParams:
    """
    Robot geometry and inertia, from urdf/vdc_mobile_manipulator.urdf (rounded).

    Simplification: the centre of mass is put on the axle midpoint (the URDF's platform CoM is
    0.06 m behind it); the caster is frictionless.
    """

    wheel_radius: float = 0.05       # r [m]
    wheel_separation: float = 0.25   # B [m]
    mass: float = 4.0                # m, whole robot with the arm [kg]
    yaw_inertia: float = 0.08        # I about the vertical through the axle midpoint [kg m^2]
    wheel_inertia: float = 1.875e-4  # each wheel about its axle, without the rotor [kg m^2]
    battery_voltage: float = 12.0    # V_oc [V]
    battery_resistance: float = 0.1  # R_bat [ohm]


class BasePlant:
    """State: wheel angles/speeds (forward positive), motor currents, true pose of the axle."""

    FRICTION_SMOOTHING = 0.05  # rad/s

    def __init__(self, motor: MotorParams = MotorParams(), base: BaseParams = BaseParams()):
        self.motor = motor
        self.base = base
        self.angle = [0.0, 0.0]   # right, left [rad]
        self.omega = [0.0, 0.0]   # [rad/s]
        self.current = [0.0, 0.0]  # [A]
        self.x = 0.0
        self.y = 0.0
        self.yaw = 0.0
        self.vbat = base.battery_voltage
        r, bsep = base.wheel_radius, base.wheel_separation
        jw = base.wheel_inertia + motor.gear_ratio ** 2 * motor.rotor_inertia
        a = jw + base.mass * r * r / 4 + base.yaw_inertia * r * r / bsep ** 2
        c = base.mass * r * r / 4 - base.yaw_inertia * r * r / bsep ** 2
        det = a * a - c * c
        self._minv = ((a / det, -c / det), (-c / det, a / det))

    @property
    def straight_inertia(self) -> float:
        """Inertia seen by each wheel when both get the same torque, Jw + m r^2 / 2."""
        m, b = self.motor, self.base
        return (b.wheel_inertia + m.gear_ratio ** 2 * m.rotor_inertia
                + b.mass * b.wheel_radius ** 2 / 2)

    def friction(self, omega: float) -> float:
        """Gearbox friction torque at the wheel [N m]."""
        m = self.motor
        return (m.coulomb_friction * math.tanh(omega / self.FRICTION_SMOOTHING)
                + m.viscous_friction * omega)

    def step(self, dt: float, duty: Tuple[float, float]) -> None:
        """Advance by ``dt`` [s] with PWM duties in [-1, 1] (0 = brake)."""
        m = self.motor
        n = m.gear_ratio
        e = math.exp(-dt * m.resistance / m.inductance)
        tau = [0.0, 0.0]
        for k in (0, 1):
            v = max(-1.0, min(1.0, duty[k])) * self.vbat
            self.current[k], i_avg = rl_current_step(self.current[k], v, m.ke * n * self.omega[k],
                                                     m.resistance, m.inductance, dt, e)
            tau[k] = m.torque_constant * i_avg - self.friction(self.omega[k])
        supply = abs(duty[0] * self.current[0]) + abs(duty[1] * self.current[1])
        self.vbat = self.base.battery_voltage - self.base.battery_resistance * supply
        mi = self._minv
        acc = (mi[0][0] * tau[0] + mi[0][1] * tau[1], mi[1][0] * tau[0] + mi[1][1] * tau[1])
        for k in (0, 1):
            self.omega[k] += acc[k] * dt
        d_r = self.omega[0] * dt
        d_l = self.omega[1] * dt
        self.angle[0] += d_r
        self.angle[1] += d_l
        r, bsep = self.base.wheel_radius, self.base.wheel_separation
        ds = 0.5 * r * (d_r + d_l)
        dth = r * (d_r - d_l) / bsep
        self.x, self.y = arc_step(self.x, self.y, self.yaw, ds, dth)
        self.yaw += dth


def default_motor() -> MotorParams:
    """
    Return the wheel drive of the package's actuator file (``wheel_right_joint``'s type).

    Falls back to the :class:`MotorParams` defaults (the same values) if the file is missing.
    """
    import os
    from vdc_mm_control.core.actuators import default_actuator_file, load_actuator_file
    from vdc_mm_control.resources import default_urdf
    path = default_actuator_file(default_urdf())
    if not os.path.isfile(path):
        return MotorParams()
    return MotorParams.from_actuator(load_actuator_file(path).joints['wheel_right_joint'])
