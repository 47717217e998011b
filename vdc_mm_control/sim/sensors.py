"""
Simulated sensors: encoder/servo quantisation and wheel-encoder odometry (SI units, no ROS).

Resolutions (hardware.md §2, §5):

* wheel encoder: 100 CPR x4 quadrature x 30:1 gear = 12,000 counts per wheel turn (0.52 mrad);
* MX-64 Present Position: 4096 counts per turn (1.53 mrad);
* MX-64 Present Velocity: 0.229 rpm per unit (0.0240 rad/s).
"""

from __future__ import annotations

from collections import deque
import math
from typing import Deque, Sequence, Tuple

import numpy as np

TWO_PI = 2.0 * math.pi

#: Wheel encoder counts per wheel revolution (100 CPR, x4 decoding, 30:1 gearbox).
WHEEL_ENCODER_CPR = 12000
#: MX-64 position counts per revolution.
MX64_POSITION_CPR = 4096
#: MX-64 velocity unit [rpm].
MX64_VELOCITY_UNIT_RPM = 0.229


def rpm_to_rad_s(rpm: float) -> float:
    """Convert revolutions per minute to rad/s."""
    return rpm * TWO_PI / 60.0


def quantize(value: np.ndarray, resolution: float) -> np.ndarray:
    """
    Round ``value`` to the nearest multiple of ``resolution`` (ties away from zero).

    This is what a counter read out as ``count * resolution`` reports; ``np.round`` is not used
    because its round-half-to-even would make the result depend on the parity of the count.
    """
    x = np.asarray(value, dtype=float) / resolution
    return np.sign(x) * np.floor(np.abs(x) + 0.5) * resolution


def quantize_scalar(value: float, resolution: float) -> float:
    """Return :func:`quantize` of one float (same rounding, without numpy overhead)."""
    x = value / resolution
    return math.copysign(math.floor(abs(x) + 0.5), x) * resolution


class EncoderVelocity:
    """
    Wheel velocity as a base microcontroller measures it: counts over a fixed window.

    ``update(t, q)`` takes the (quantised) wheel angles at each control instant and returns
    (q_now - q_then) / (t_now - t_then) with ``then`` the oldest sample not older than
    ``window`` seconds (at least the previous sample). Until two samples exist the velocity is 0.
    """

    def __init__(self, n: int, window: float, period: float) -> None:
        if window <= 0.0 or period <= 0.0:
            raise ValueError('window and period must be positive')
        self._samples = max(1, int(round(window / period)))
        self._hist: Deque[Tuple[float, np.ndarray]] = deque(maxlen=self._samples + 1)
        self._n = n

    def reset(self, t: float, q: Sequence[float]) -> None:
        """Forget the history and start from angles ``q`` at time ``t``."""
        self._hist.clear()
        self._hist.append((t, np.array(q, dtype=float)))

    def update(self, t: float, q: Sequence[float]) -> np.ndarray:
        """Add a sample and return the windowed velocity [rad/s]."""
        self._hist.append((t, np.array(q, dtype=float)))
        t0, q0 = self._hist[0]
        if len(self._hist) < 2 or t <= t0:
            return np.zeros(self._n)
        return (self._hist[-1][1] - q0) / (t - t0)


class EncoderOdometry:
    """
    Planar differential-drive odometry integrated from wheel angles, as a base driver does.

    Every update uses the change of the two wheel angles since the last update (second-order
    Runge-Kutta: the heading at mid-interval). ``signs`` map each wheel's joint angle to forward
    rolling (+1 if a positive joint rate rolls the robot forward).
    """

    def __init__(self, wheel_radius: float, track: float, signs: Tuple[float, float] = (1.0, 1.0),
                 x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        if wheel_radius <= 0.0 or track <= 0.0:
            raise ValueError('wheel_radius and track must be positive')
        self.r = float(wheel_radius)
        self.b = float(track)
        self.signs = (float(signs[0]), float(signs[1]))
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)
        self.v = 0.0
        self.w = 0.0
        self._last = None

    def reset(self, right: float, left: float, x: float = 0.0, y: float = 0.0,
              yaw: float = 0.0) -> None:
        """Set the pose and the reference wheel angles [rad]."""
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)
        self.v = self.w = 0.0
        self._last = (float(right), float(left))

    def body_rates(self, rate_right: float, rate_left: float) -> Tuple[float, float]:
        """Return (v [m/s], omega [rad/s]) of the base from wheel joint rates [rad/s]."""
        vr = self.signs[0] * rate_right * self.r
        vl = self.signs[1] * rate_left * self.r
        return 0.5 * (vr + vl), (vr - vl) / self.b

    def update(self, right: float, left: float, rate_right: float, rate_left: float) -> None:
        """Integrate the motion since the last call from wheel angles; rates set the twist."""
        if self._last is None:
            self._last = (float(right), float(left))
        d_right = self.signs[0] * (right - self._last[0]) * self.r
        d_left = self.signs[1] * (left - self._last[1]) * self.r
        self._last = (float(right), float(left))
        ds = 0.5 * (d_right + d_left)
        dth = (d_right - d_left) / self.b
        mid = self.yaw + 0.5 * dth
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.yaw = math.atan2(math.sin(self.yaw + dth), math.cos(self.yaw + dth))
        self.v, self.w = self.body_rates(rate_right, rate_left)
