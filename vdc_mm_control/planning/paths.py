"""
End-effector workspace paths through waypoints, with minimum-jerk (quintic) time scaling.

Geometry: a natural cubic spline through the waypoints, parametrised by chord length and then
re-parametrised by arc length s (m), so a straight line results for two (or collinear) points.
Timing: s(t) = L * sigma(t / T) with the quintic sigma(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5, which
has zero velocity and zero acceleration at both ends. Units: m, s.
"""

from typing import Sequence, Tuple

import numpy as np

from vdc_mm_control.planning.errors import InvalidWaypointsError

# 8-point Gauss-Legendre rule on [0, 1].
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
_GL_X = 0.5 * (_GL_X + 1.0)
_GL_W = 0.5 * _GL_W
_SUBDIVISIONS = 32  # arc-length table resolution per spline segment
MIN_SEGMENT = 1e-6  # m; closer consecutive waypoints are rejected
MIN_SPEED = 0.05  # |dp/du| (chord-length parameter, ~1 on average) below this: a cusp


def validate_waypoints(waypoints: Sequence[Sequence[float]]) -> np.ndarray:
    """Return the waypoints as an (n, 3) float array or raise InvalidWaypointsError."""
    try:
        pts = np.asarray(waypoints, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidWaypointsError(f'not numeric: {exc}') from None
    if pts.ndim == 1:
        if pts.size % 3:
            raise InvalidWaypointsError(
                f'{pts.size} values is not a multiple of 3 (x, y, z triples)')
        pts = pts.reshape(-1, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InvalidWaypointsError(f'expected (n, 3) points, got shape {pts.shape}')
    if pts.shape[0] < 2:
        raise InvalidWaypointsError(f'need at least 2 points, got {pts.shape[0]}')
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=1))
    if bad.size:
        raise InvalidWaypointsError('coordinate is NaN or infinite', int(bad[0]))
    gaps = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    close = np.flatnonzero(gaps < MIN_SEGMENT)
    if close.size:
        raise InvalidWaypointsError(
            f'coincides with waypoint {int(close[0])} (closer than {MIN_SEGMENT} m)',
            int(close[0]) + 1)
    return pts


class WaypointPath:
    """Arc-length parametrised smooth curve through 3-D waypoints (m)."""

    def __init__(self, waypoints: Sequence[Sequence[float]]) -> None:
        """Build the spline; raises InvalidWaypointsError for malformed waypoints."""
        self.waypoints = validate_waypoints(waypoints)
        pts = self.waypoints
        n = pts.shape[0]
        self._u = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        h = np.diff(self._u)
        self._h = h
        m = np.zeros((n, 3))
        if n > 2:
            a = np.zeros((n - 2, n - 2))
            rhs = np.zeros((n - 2, 3))
            for i in range(1, n - 1):
                r = i - 1
                a[r, r] = 2.0 * (h[i - 1] + h[i])
                if r > 0:
                    a[r, r - 1] = h[i - 1]
                if r < n - 3:
                    a[r, r + 1] = h[i]
                rhs[r] = 6.0 * ((pts[i + 1] - pts[i]) / h[i] - (pts[i] - pts[i - 1]) / h[i - 1])
            m[1:-1] = np.linalg.solve(a, rhs)
        self._m = m
        self._check_cusps()
        # Arc-length table: _table_u[k], _table_s[k] on _SUBDIVISIONS sub-intervals per segment.
        us = [np.linspace(self._u[i], self._u[i + 1], _SUBDIVISIONS + 1)[:-1]
              for i in range(n - 1)]
        self._table_u = np.concatenate(us + [[self._u[-1]]])
        lengths = self._gl_length(self._table_u[:-1], self._table_u[1:])
        self._table_s = np.concatenate([[0.0], np.cumsum(lengths)])
        self.length = float(self._table_s[-1])
        #: arc length (m) at each waypoint
        self.waypoint_s = self._table_s[::_SUBDIVISIONS].copy()

    def _check_cusps(self) -> None:
        """Reject paths that (nearly) stop and reverse: the tangent would flip at speed."""
        u = np.concatenate([np.linspace(self._u[i], self._u[i + 1], 65)
                            for i in range(len(self._h))])
        speed = np.linalg.norm(self._eval_u(u)[1], axis=1)
        k = int(np.argmin(speed))
        if speed[k] < MIN_SPEED:
            i = int(np.argmin(np.abs(self._u - u[k])))
            raise InvalidWaypointsError(
                'the path turns back on itself near this waypoint (a cusp: the tool would '
                'reverse at speed); add intermediate waypoints around the turn', i)

    # -- spline in the chord-length parameter u --------------------------------------------
    def _segment(self, u: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._u, u, side='right') - 1, 0, len(self._h) - 1)

    def _eval_u(self, u: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return p(u), p'(u), p''(u) for an array of u, each (len(u), 3)."""
        i = self._segment(u)
        h = self._h[i][:, None]
        a = (self._u[i + 1][:, None] - u[:, None])
        b = (u[:, None] - self._u[i][:, None])
        m0, m1 = self._m[i], self._m[i + 1]
        c0 = self.waypoints[i] / h - m0 * h / 6.0
        c1 = self.waypoints[i + 1] / h - m1 * h / 6.0
        p = m0 * a ** 3 / (6 * h) + m1 * b ** 3 / (6 * h) + c0 * a + c1 * b
        dp = -m0 * a ** 2 / (2 * h) + m1 * b ** 2 / (2 * h) - c0 + c1
        ddp = (m0 * a + m1 * b) / h
        return p, dp, ddp

    def _gl_length(self, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
        """Arc length between u0 and u1 (same segment), elementwise."""
        u0 = np.atleast_1d(u0)
        u1 = np.atleast_1d(u1)
        nodes = u0[:, None] + (u1 - u0)[:, None] * _GL_X[None, :]
        _, dp, _ = self._eval_u(nodes.ravel())
        speed = np.linalg.norm(dp, axis=1).reshape(nodes.shape)
        return (speed * _GL_W[None, :]).sum(axis=1) * (u1 - u0)

    def _u_of_s(self, s: np.ndarray) -> np.ndarray:
        s = np.clip(s, 0.0, self.length)
        k = np.clip(np.searchsorted(self._table_s, s, side='right') - 1,
                    0, len(self._table_u) - 2)
        ua, ub = self._table_u[k], self._table_u[k + 1]
        sa, sb = self._table_s[k], self._table_s[k + 1]
        u = ua + (ub - ua) * (s - sa) / np.maximum(sb - sa, 1e-300)
        for _ in range(6):
            _, dp, _ = self._eval_u(u)
            f = sa + self._gl_length(ua, u) - s
            u = np.clip(u - f / np.linalg.norm(dp, axis=1), ua, ub)
        return u

    # -- public, in arc length -------------------------------------------------------------
    def evaluate(self, s) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return point, unit tangent dp/ds and d2p/ds2 at arc length(s) s (m), clamped to [0, L].

        Scalars give (3,) arrays, arrays of n values give (n, 3) arrays.
        """
        scalar = np.ndim(s) == 0
        s_arr = np.atleast_1d(np.asarray(s, dtype=float))
        p, dp, ddp = self._eval_u(self._u_of_s(s_arr))
        speed = np.linalg.norm(dp, axis=1)[:, None]
        t = dp / speed
        curv = (ddp - (ddp * t).sum(axis=1)[:, None] * t) / speed ** 2
        if scalar:
            return p[0], t[0], curv[0]
        return p, t, curv

    def heading_to(self, s: float) -> int:
        """Index of the waypoint the path is heading to at arc length s (1 .. n-1)."""
        i = int(np.searchsorted(self.waypoint_s, s, side='left'))
        return int(min(max(i, 1), len(self.waypoint_s) - 1))


def quintic_scaling(t, duration: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Minimum-jerk time scaling: sigma, dsigma/dt (1/s), d2sigma/dt2 (1/s^2); clamped outside."""
    tau = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    sig = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
    dsig = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / duration
    ddsig = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / duration ** 2
    return sig, dsig, ddsig


class WorkspaceTrajectory:
    """Time-parametrised end-effector trajectory p(t) over [0, duration] along a WaypointPath."""

    def __init__(self, path: WaypointPath, duration: float) -> None:
        """Bind a path (m) and a duration (s, > 0)."""
        if not (np.isfinite(duration) and duration > 0.0):
            raise ValueError(f'duration must be finite and > 0, got {duration}')
        self.path = path
        self.duration = float(duration)

    @classmethod
    def from_waypoints(cls, waypoints, duration: float) -> 'WorkspaceTrajectory':
        """Build the spline through ``waypoints`` ((n, 3) or flat triples) and time it."""
        return cls(WaypointPath(waypoints), duration)

    def arc_length(self, t) -> np.ndarray:
        """Arc length s(t) (m) travelled at time t (s)."""
        return self.path.length * quintic_scaling(t, self.duration)[0]

    def speed_fraction(self, t) -> np.ndarray:
        """Path speed over its peak, in [0, 1]: 16 tau^2 (1 - tau)^2 (C1, 0 at both ends)."""
        tau = np.clip(np.asarray(t, dtype=float) / self.duration, 0.0, 1.0)
        return 16.0 * tau ** 2 * (1.0 - tau) ** 2

    def sample(self, t) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position (m), velocity (m/s), acceleration (m/s^2) at time(s) t (s)."""
        sig, dsig, ddsig = quintic_scaling(t, self.duration)
        length = self.path.length
        p, tan, curv = self.path.evaluate(length * sig)
        sd = np.asarray(length * dsig)
        sdd = np.asarray(length * ddsig)
        if np.ndim(t) == 0:
            return p, tan * sd, curv * sd ** 2 + tan * sdd
        return p, tan * sd[:, None], curv * (sd ** 2)[:, None] + tan * sdd[:, None]

    def heading_to(self, t: float) -> int:
        """Index of the waypoint the trajectory is heading to at time t (s)."""
        return self.path.heading_to(float(self.arc_length(t)))
