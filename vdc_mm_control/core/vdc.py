"""
Adaptive Virtual Decomposition Control of a serial arm on a differential-drive/fixed base.

Implements vdc_math.md exactly: joint-level required velocities (section 3.1), the platform from
the wheel kinematics V_P = Jw phidot (3.2, 6), the forward recursion of V_r, V_r - V and
d/dt V_r with the actual joint rate in d/dt U^T (3.3), required net forces with Zhu's 13-parameter
regressor Y theta + K (V_r - V) (2.3, 4.1), the backward recursion (4.2), joint torques with the
4-parameter actuator subsystems (4.3, 4.4, wheels: + Jw[:, i]^T F_r(P), 6.4) and the projection
adaptation discretised at the control period (5.3).

The hot path `_kernel` works on plain Python floats (per body: a few hundred multiply-adds),
because for 3-vectors a numpy call costs more than the arithmetic; only the adaptation step (all
parameters at once) uses numpy. Every constant is precomputed at construction. The same equations
written out plainly, one per line, are in vdc_reference.py; test/test_vdc_reference.py checks
this module against it to 1e-12. A generated per-model kernel was tried and retired: it saved
~25 us per step on the default robot and nothing on long chains (docs/vdc_core.md, "Hot path").

Dead zone (optional, VdcGains body_dead_zone / wheel_dead_zone / arm_dead_zone): each
subsystem's s is scaled by a continuous dead zone of its own velocity error, so that sensor noise
alone does not move the estimates (docs/vdc_core.md, "Adaptation dead zone").

Saturation: the core returns the UNSATURATED torque; the node clips it to the effort limits. To
avoid adaptation wind-up the controller takes `effort_limits`: in a step whose torque exceeds a
limit, the adaptation is frozen (estimates unchanged; `last_step_saturated` is set). The box
projection keeps the estimates bounded in any case.
"""

import math
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import pinocchio as pin

from vdc_mm_control.core.adaptation import model_bounds, PayloadSet
from vdc_mm_control.core.gains import VdcGains
from vdc_mm_control.core.model import RobotModel

_tanh = math.tanh

#: Bound c on the discrete-time loop gain of each actuator's adaptation (docs/vdc_core.md,
#: "Adaptation at speed"). The update of actuator j acts on its joint like an integral velocity
#: feedback of gain k_j = sum_i rho_i y_i^2, y = [qdd_r, qd_r, sgn(qd_r), 1]: it grows with the
#: square of the joint speed, and the sampled loop goes unstable at r_j = dt^2 k_j / M_jj ~ 0.2
#: (wheels of the default robot at ~7 rad/s, 15 ms, encoder rate). Long before that the integral
#: action takes the damping out of the velocity loop: its frequency sqrt(k_j / M_jj) passes the
#: loop's own bandwidth beta (a 1-3 Hz wheel torque ripple on the faithful plant). The update is
#: scaled by 1 / (1 + k_j / k_max) with k_max = M_jj min(c / dt^2, beta^2) (a normalised
#: gradient, :func:`actuator_adaptation_scale`): full rate at low speed, and at any speed
#: dt^2 k_j / M_jj < c and sqrt(k_j / M_jj) < beta.
ADAPTATION_LOOP_GAIN = 0.1


def actuator_adaptation_scale(dt: float, bandwidth: float) -> float:
    """
    Return a = M_jj / k_max = max(dt^2 / c, 1 / beta^2) [s^2] of the normalised actuator update.

    dt [s]: the control period; bandwidth beta [1/s]: the gains'. An actuator's update is scaled
    by 1 / (1 + k_j a / M_jj), k_j = sum_i rho_i y_i^2 [N m/rad] its integral gain on the joint's
    velocity error and M_jj [kg m^2] the joint's inertia (see ADAPTATION_LOOP_GAIN).
    """
    return max(dt * dt / ADAPTATION_LOOP_GAIN, 1.0 / (bandwidth * bandwidth))


def _wrench(t, o, vx, vy, vz, rx, ry, rz, ax, ay, az, lx, ly, lz, gx, gy, gz,
            ex, ey, ez, ux, uy, uz, sout):
    """
    Return Y(V_r, dV_r, w, g) theta (6 floats); append s = Y^T (V_r - V) to sout if a list.

    v/r: required linear/angular velocity, a/l: their derivative, g: minus gravity, e/u: linear/
    angular part of V_r - V, all in the body frame; the actual omega is r - u. Table of
    vdc_math.md section 2.3 (structured in the force rows, column sums in the moment rows).
    """
    wx = rx - ux
    wy = ry - uy
    wz = rz - uz
    (m, hx, hy, hz, t5, t6, t7, t8, t9, t10, t11, t12, t13) = t[o:o + 13]
    px = ax + wy * vz - wz * vy + gx
    py = ay + wz * vx - wx * vz + gy
    pz = az + wx * vy - wy * vx + gz
    xx = wx * rx
    xy = wx * ry
    xz = wx * rz
    yx = wy * rx
    yy = wy * ry
    yz = wy * rz
    zx = wz * rx
    zy = wz * ry
    zz = wz * rz
    bx = lx + yz - zy
    by = ly + zx - xz
    bz = lz + xy - yx
    qx = ry * hz - rz * hy
    qy = rz * hx - rx * hz
    qz = rx * hy - ry * hx
    fx = m * px + ly * hz - lz * hy + wy * qz - wz * qy
    fy = m * py + lz * hx - lx * hz + wz * qx - wx * qz
    fz = m * pz + lx * hy - ly * hx + wx * qy - wy * qx
    p1 = ly - xz
    p2 = lz + xy
    p3 = lx + yz
    p4 = lz - yx
    p5 = lx - zy
    p6 = ly + zx
    d1 = zz - yy
    d2 = xx - zz
    d3 = yy - xx
    nx = (hy * pz - hz * py + t6 * p3 + t7 * p5 - t8 * p1 - t9 * p2 + t10 * d1
          + t11 * bx - t12 * zy + t13 * yz)
    ny = (hz * px - hx * pz + t5 * p1 + t7 * p6 - t8 * p3 + t9 * d2 - t10 * p4
          + t11 * zx + t12 * by - t13 * xz)
    nz = (hx * py - hy * px + t5 * p2 + t6 * p4 + t8 * d3 - t9 * p5 - t10 * p6
          - t11 * yx + t12 * xy + t13 * bz)
    if sout is not None:
        re = rx * ex + ry * ey + rz * ez
        wr = xx + yy + zz
        sout.extend((
            px * ex + py * ey + pz * ez,
            ey * lz - ez * ly + wx * re - wr * ex + py * uz - pz * uy,
            ez * lx - ex * lz + wy * re - wr * ey + pz * ux - px * uz,
            ex * ly - ey * lx + wz * re - wr * ez + px * uy - py * ux,
            p1 * uy + p2 * uz,
            p3 * ux + p4 * uz,
            p5 * ux + p6 * uy,
            -p1 * ux - p3 * uy + d3 * uz,
            -p2 * ux + d2 * uy - p5 * uz,
            d1 * ux - p4 * uy - p6 * uz,
            bx * ux + zx * uy - yx * uz,
            -zy * ux + by * uy + xy * uz,
            yz * ux - xz * uy + bz * uz))
    return fx, fy, fz, nx, ny, nz


def _dead_zone(sl: list, wv: float, ww: float, ex, ey, ez, ux, uy, uz) -> bool:
    """
    Scale a body's s (the last 13 entries of sl) by max(0, 1 - 1 / r), in place; True: inside.

    r^2 = |e|^2 / delta_v^2 + |u|^2 / delta_w^2 (wv = 1 / delta_v^2 [s^2/m^2], ww = 1 / delta_w^2
    [s^2/rad^2]), e/u the linear/angular part of the body's V_r - V: no update while the
    velocity error is inside that ellipsoid, the full update far outside it (docs/vdc_core.md,
    "Adaptation dead zone").
    """
    r2 = wv * (ex * ex + ey * ey + ez * ez) + ww * (ux * ux + uy * uy + uz * uz)
    f = 1.0 - 1.0 / math.sqrt(r2) if r2 > 1.0 else 0.0
    for i in range(len(sl) - 13, len(sl)):
        sl[i] *= f
    return f == 0.0


class VdcController:
    """
    Adaptive VDC for a RobotModel (joint order: wheels right, left, then arm chain).

    gains: VdcGains (None = defaults); bounds: None (nominal*[0.5, 1.5] with margins, see
    adaptation.model_bounds), a float factor, or a (lo, hi) pair of flat arrays in the layout of
    `parameter_labels`. initial_parameters: flat vector (default: the model's nominal).
    effort_limits: per-joint [N m]; when given, adaptation is frozen in saturated steps.
    payload: a :class:`~vdc_mm_control.core.adaptation.PayloadSet`, the tool body's estimates
    kept in the set of bodies an unknown payload can make (not merely in the box around it).
    """

    def __init__(self, model: RobotModel, gains: Optional[VdcGains] = None,
                 adaptation_enabled: bool = True,
                 bounds: Union[None, float, Tuple[np.ndarray, np.ndarray]] = None,
                 initial_parameters: Optional[np.ndarray] = None,
                 effort_limits: Optional[Sequence[float]] = None,
                 payload: Optional[PayloadSet] = None) -> None:
        """Precompute all constants of the model (placements, axes, gains, layout)."""
        self.model = model
        self.gains = gains if gains is not None else VdcGains()
        self._g = self.gains.resolve(model)
        self.adaptation_enabled = bool(adaptation_enabled)
        n = model.n_joints
        self.n = n
        self.labels = model.parameter_labels()
        nom = np.concatenate(list(model.nominal_parameters().values()))
        self._nominal = nom.copy()
        self._initial = nom.copy() if initial_parameters is None else np.array(
            initial_parameters, dtype=float)
        if self._initial.shape != nom.shape:
            raise ValueError(f'initial_parameters: expected {nom.size} values, '
                             f'got {self._initial.shape}')
        if bounds is None or isinstance(bounds, (int, float)):
            factor = 0.5 if bounds is None else float(bounds)
            lo, hi = model_bounds(model, nom, factor)
        else:
            lo, hi = (np.array(b, dtype=float) for b in bounds)
            if lo.shape != nom.shape or hi.shape != nom.shape or np.any(lo > hi):
                raise ValueError('bounds: (lo, hi) must have the parameter-vector length and '
                                 'lo <= hi')
        self.lower = lo
        self.upper = hi
        self._initial = np.clip(self._initial, lo, hi)
        self.effort_limits = (None if effort_limits is None
                              else np.asarray(effort_limits, dtype=float).tolist())
        self.last_step_saturated = False
        self._nb = n + (1 if model.is_mobile else 0)
        self._act_off = 13 * self._nb
        rate = np.concatenate([np.tile(self._g.adaptation_rate, self._nb),
                               np.tile(self._g.actuator_adaptation_rate, n)])
        # The wheel bodies are not adapted: their spin inertia is the actuator's J_m column and
        # their mass moves with the platform body; what is left, the imbalance m_c, has gravity
        # rotating at the wheel speed as its regressor, an adaptive loop at the stability limit
        # of the sampled wheel loop (docs/vdc_core.md, "Adaptation at speed").
        first = 13 if model.is_mobile else 0
        rate[first:first + 13 * model.n_wheels] = 0.0
        self._rate = rate
        self._act_rate = rate[self._act_off:].tolist()
        self.payload = payload
        if payload is not None:
            tool = rate[payload.start:payload.start + 13]
            # the adaptation's metric 1 / rho (a body with rho = 0 does not move: any weight)
            self._payload_weight = 1.0 / np.maximum(tool, np.finfo(float).tiny)
        # M_jj = S_j^T M S_j from the upper triangle of Pinocchio's M: (row, column, weight)
        self._pin_data = model.pin_model.createData()
        sel = model.selection
        rows = [np.nonzero(sel[:, j])[0].tolist() for j in range(n)]
        self._inertia_terms = [[(min(a, b), max(a, b), float(sel[a, j] * sel[b, j]))
                                for a in rows[j] for b in rows[j]] for j in range(n)]
        self._rate_dt = rate.copy()
        self._last_dt = None
        self._buf = np.zeros_like(nom)
        self._grav = list(model.gravity_root)
        self._build_constants()
        self.reset_adaptation()

    # ------------------------------------------------------------------ setup
    def _build_constants(self) -> None:
        m = self.model
        g = self._g
        off = 13 if m.is_mobile else 0
        self._bodies = []
        for k, j in enumerate(m.joints):
            a = j.axis
            sa = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            r0 = j.rotation
            if j.kind == 'revolute':
                mats = (r0, r0 @ sa, r0 @ sa @ sa)
                extra = tuple(j.translation.tolist())
            else:
                mats = (r0, np.zeros((3, 3)), np.zeros((3, 3)))
                extra = tuple(j.translation.tolist()) + tuple((r0 @ a).tolist())
            consts = (
                0 if j.kind == 'revolute' else 1, j.parent,
                tuple(mats[0].ravel().tolist()), tuple(mats[1].ravel().tolist()),
                tuple(mats[2].ravel().tolist()), extra, tuple(a.tolist()),
                tuple(g.body_gain[k].tolist()), float(g.actuator_gain[k]),
                off + 13 * k, self._act_off + 4 * k)
            self._bodies.append(consts)
        self._lam = g.lam.tolist()
        self._eps = g.friction_eps
        dv, dw = g.body_dead_zone.tolist()
        self._bdz = (1.0 / (dv * dv), 1.0 / (dw * dw)) if dv > 0.0 else None
        self._adz = g.actuator_dead_zone.tolist()
        # the adapted subsystems with a zone (the wheel bodies are not adapted): for the share
        # of their updates that fell inside it (take_dead_zone_share)
        self._zone_first = m.n_wheels if m.is_mobile else 0
        bodies = m.n_joints - self._zone_first + (1 if m.is_mobile else 0)
        self._zoned = ((bodies if self._bdz is not None else 0)
                       + sum(1 for d in self._adz if d > 0.0))
        self._inside = 0
        self._checked = 0
        self._kp = tuple(g.platform_gain.tolist())
        self._jw = tuple(m.jw.ravel().tolist()) if m.is_mobile else None

    def set_gravity(self, g_root: Sequence[float]) -> None:
        """Set minus gravity in the root frame [m/s^2] (default [0, 0, 9.81], level root)."""
        self._grav = [float(x) for x in g_root]

    def set_base_orientation(self, rot_world_root: np.ndarray) -> None:
        """Set the root orientation (3x3, world from root) for the gravity in the root frame."""
        self.set_gravity(np.asarray(rot_world_root).T @ np.array([0.0, 0.0, 9.81]))

    # ------------------------------------------------------------------ parameters
    @property
    def has_dead_zone(self) -> bool:
        """Whether any adapted subsystem has a dead zone (the gains' body/wheel/arm zones)."""
        return self._zoned > 0

    def take_dead_zone_share(self) -> Optional[float]:
        """
        Return the share of the zoned subsystems' updates that fell inside their zone, and reset.

        Counted over the adapting steps since the last call (a saturated or disabled step is
        none); None if there was none or no subsystem has a zone. For /diagnostics: near 1 at
        rest or on a slow path, lower when the errors outgrow the sensors' noise.
        """
        inside, checked = self._inside, self._checked
        self._inside = self._checked = 0
        return inside / checked if checked else None

    def reset_adaptation(self) -> None:
        """Return the estimates to the initial (nominal) parameters."""
        self._theta = self._initial.copy()
        self._th = self._theta.tolist()

    @property
    def parameter_vector(self) -> np.ndarray:
        """Return a copy of the flat estimate vector (layout of `parameter_labels`)."""
        return self._theta.copy()

    @property
    def parameter_labels(self) -> List[str]:
        """Return one label per estimate ('body/<link>/<param>', 'actuator/<joint>/<param>')."""
        return list(self.labels)

    @property
    def parameter_estimates(self) -> Dict[str, np.ndarray]:
        """Return the current estimates per subsystem name (13 per body, 4 per actuator)."""
        out = {}
        i = 0
        for name in self.model.subsystem_names():
            k = 13 if name.startswith('body/') else 4
            out[name] = self._theta[i:i + k].copy()
            i += k
        return out

    def set_parameter_vector(self, theta: np.ndarray) -> None:
        """Overwrite the estimates (clipped into the bounds); ValueError for a wrong length/NaN."""
        th = np.asarray(theta, dtype=float)
        if th.shape != self._theta.shape:     # checked before clip, which would broadcast
            raise ValueError(f'expected {self._theta.size} parameters, got shape {th.shape}')
        if not np.all(np.isfinite(th)):
            raise ValueError('parameters must be finite')
        th = np.clip(th, self.lower, self.upper)
        self._theta = th
        self._th = th.tolist()

    def scale_estimates(self, label_suffix: str, factor: float) -> None:
        """
        Multiply the estimates whose label ends with ``label_suffix`` by ``factor`` (clipped).

        E.g. ``('/f_c', 1.5)``: the arm actuators' Coulomb estimates at their upper adaptation
        bound (parameter_bounds 0.5), where the adaptation drives them against the plant's
        load-dependent friction; for analyses of the loop at such estimates.
        """
        theta = self.parameter_vector
        for i, label in enumerate(self.labels):
            if label.endswith(label_suffix):
                theta[i] *= factor
        self.set_parameter_vector(theta)

    # ------------------------------------------------------------------ public API
    def inverse_dynamics(self, q: Sequence[float], qd: Sequence[float],
                         qdd: Sequence[float]) -> np.ndarray:
        """
        Return joint torques [N m / N] with the current estimates, qd_r = qd, qdd_r = qdd.

        No feedback, no adaptation, no saturation.
        """
        ql = self._as_list(q, 'q')
        qdl = self._as_list(qd, 'qd')
        qddl = self._as_list(qdd, 'qdd')
        tau, _, _ = self._kernel(ql, qdl, qdl, qddl, None, None)
        return np.array(tau)

    def static_torque(self, q: Sequence[float]) -> np.ndarray:
        """
        Return the torques [N m / N] that hold the robot at rest at ``q``: Y(q, 0, 0) theta-hat.

        Gravity and the actuators' constant offsets with the current estimates (a payload the
        estimates have found included); no feedback. What the loop commands while the arm's
        states are stale.
        """
        zero = [0.0] * self.n
        return self.inverse_dynamics(q, zero, zero)

    def update(self, q: Sequence[float], qd: Sequence[float], q_d: Sequence[float],
               qd_d: Sequence[float], qdd_d: Sequence[float], dt: float) -> np.ndarray:
        """
        Run one control step of period dt [s]; return the unsaturated joint torques.

        q, qd: measured positions/rates; q_d, qd_d, qdd_d: desired. Adapts the estimates if
        enabled (frozen in a saturated step when effort_limits were given). Raises ValueError
        on wrong lengths or a non-finite result (estimates untouched).
        """
        as_list = self._as_list
        ql = as_list(q, 'q')
        qdl = as_list(qd, 'qd')
        qdes = as_list(q_d, 'q_d')
        vdes = as_list(qd_d, 'qd_d')
        acc = as_list(qdd_d, 'qdd_d')
        qdr = [a + lm * (b - c) for a, lm, b, c in zip(vdes, self._lam, qdes, ql)]
        qddr = [a + lm * (b - c) for a, lm, b, c in zip(acc, self._lam, vdes, qdl)]
        sl = [] if self.adaptation_enabled else None
        tau, sl, inside = self._kernel(ql, qdl, qdr, qddr, sl, None)
        if not math.isfinite(sum(tau)):
            raise ValueError('non-finite torque (check the inputs for NaN/inf)')
        sat = False
        lim = self.effort_limits
        if lim is not None:
            for i in range(self.n):
                if abs(tau[i]) > lim[i]:
                    sat = True
                    break
        self.last_step_saturated = sat
        if sl is not None and not sat:
            self._adapt(sl, dt, ql)
            self._inside += inside
            self._checked += self._zoned
        return np.array(tau)

    def compute(self, q: Sequence[float], qd: Sequence[float], qd_r: Sequence[float],
                qdd_r: Sequence[float]) -> Tuple[np.ndarray, np.ndarray, dict]:
        """
        Return (tau, s, record) for given required joint rates (no adaptation; for analysis).

        s is the update's direction, the gains' dead zones applied (the next update moves the
        estimates by dt rho s, the actuators' rates normalised).

        record: per body (root 'root' first if mobile, then joint order) the 6-D V, V_r, dV_r,
        g, F*_r and F_r in the body frame.
        """
        rec = {'V': [], 'Vr': [], 'dVr': [], 'g': [], 'Fstar': [], 'F': []}
        tau, sl, _ = self._kernel(self._as_list(q, 'q'), self._as_list(qd, 'qd'),
                                  self._as_list(qd_r, 'qd_r'), self._as_list(qdd_r, 'qdd_r'),
                                  [], rec)
        return np.array(tau), np.array(sl), {k: np.array(v) for k, v in rec.items()}

    # ------------------------------------------------------------------ internals
    def _as_list(self, x, name: str) -> list:
        lst = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
        if len(lst) != self.n:
            raise ValueError(f'{name}: expected {self.n} values, got {len(lst)}')
        return lst

    def _joint_inertia(self, q: list) -> list:
        """Return M_jj(q) + J_m,j of every joint [kg m^2 or kg] (nominal model, crba)."""
        m = self.model
        full = pin.crba(m.pin_model, self._pin_data, m.pin_configuration(q)).tolist()
        return [sum(w * full[a][b] for a, b, w in terms) for terms in self._inertia_terms]

    def _normalise_actuators(self, sl: list, dt: float, q: list) -> None:
        """
        Scale each actuator's entries of s by 1 / (1 + k_j a / (M_jj(q) + J_m)), in place.

        k_j = sum_i rho_i y_i^2, y = s / dq (the last entry of s is dq), a =
        :func:`actuator_adaptation_scale` (dt, the gains' bandwidth).
        """
        rate = self._act_rate
        m_jj = self._joint_inertia(q)
        scale = actuator_adaptation_scale(dt, self._g.bandwidth)
        for k in range(self.n):
            i = 4 * k
            o = self._act_off + i
            dq = sl[o + 3]
            if dq != 0.0:
                gain = (rate[i] * sl[o] ** 2 + rate[i + 1] * sl[o + 1] ** 2
                        + rate[i + 2] * sl[o + 2] ** 2) / (dq * dq) + rate[i + 3]
                f = 1.0 / (1.0 + scale * gain / m_jj[k])
                for j in range(o, o + 4):
                    sl[j] *= f

    def _adapt(self, sl: list, dt: float, q: list) -> None:
        if dt != self._last_dt:
            if not (dt > 0.0 and math.isfinite(dt)):
                raise ValueError(f'dt must be > 0, got {dt}')
            np.multiply(self._rate, dt, out=self._rate_dt)
            self._last_dt = dt
        self._normalise_actuators(sl, dt, q)
        s = np.array(sl)
        th = self._theta
        np.multiply(s, self._rate_dt, out=s)
        np.add(th, s, out=th)
        np.maximum(th, self.lower, out=th)
        np.minimum(th, self.upper, out=th)
        pset = self.payload
        if pset is not None:
            tool = th[pset.start:pset.start + 13]
            if not pset.contains(tool):
                th[pset.start:pset.start + 13] = pset.project(tool, self._payload_weight)
        self._th = th.tolist()

    def _kernel(self, q, qd, qdr, qddr, sl, rec):
        """
        Forward/backward VDC recursion; return (tau list, s list or None, zoned inside).

        zoned inside: how many adapted subsystems' errors fell inside their dead zone (0
        without s or without zones).
        """
        th = self._th
        n = self.n
        gx, gy, gz = self._grav
        sin = math.sin
        cos = math.cos
        states = [None] * n
        geo = [None] * n
        acc = [None] * n
        bodies = self._bodies
        wrench = _wrench
        bdz = self._bdz
        adz = self._adz
        zone_first = self._zone_first
        inside = 0
        mobile = self._jw is not None
        if mobile:
            (j00, j01, j10, j11, j20, j21, j30, j31, j40, j41, j50, j51) = self._jw
            r0, r1 = qdr[0], qdr[1]
            d0, d1 = r0 - qd[0], r1 - qd[1]
            a0, a1 = qddr[0], qddr[1]
            root = (j00 * r0 + j01 * r1, j10 * r0 + j11 * r1, j20 * r0 + j21 * r1,
                    j30 * r0 + j31 * r1, j40 * r0 + j41 * r1, j50 * r0 + j51 * r1,
                    j00 * d0 + j01 * d1, j10 * d0 + j11 * d1, j20 * d0 + j21 * d1,
                    j30 * d0 + j31 * d1, j40 * d0 + j41 * d1, j50 * d0 + j51 * d1,
                    j00 * a0 + j01 * a1, j10 * a0 + j11 * a1, j20 * a0 + j21 * a1,
                    j30 * a0 + j31 * a1, j40 * a0 + j41 * a1, j50 * a0 + j51 * a1,
                    gx, gy, gz)
            fp = _wrench(th, 0, root[0], root[1], root[2], root[3], root[4], root[5],
                         root[12], root[13], root[14], root[15], root[16], root[17],
                         gx, gy, gz, root[6], root[7], root[8], root[9], root[10], root[11], sl)
            if bdz is not None and sl is not None:
                inside += _dead_zone(sl, bdz[0], bdz[1], root[6], root[7], root[8], root[9],
                                     root[10], root[11])
            kp = self._kp
            facc = [fp[0] + kp[0] * root[6], fp[1] + kp[1] * root[7], fp[2] + kp[2] * root[8],
                    fp[3] + kp[3] * root[9], fp[4] + kp[4] * root[10], fp[5] + kp[5] * root[11]]
            if rec is not None:
                self._record(rec, root, facc)
        else:
            root = (0.0,) * 18 + (gx, gy, gz)
            facc = [0.0] * 6
        # ---------------- forward recursion (parents before children)
        for k in range(n):
            (kind, parent, am, bm, cm, extra, axis, kb, _, o, _) = bodies[k]
            (vx, vy, vz, rx, ry, rz, ex, ey, ez, ux, uy, uz,
             ax, ay, az, lx, ly, lz, pgx, pgy, pgz) = root if parent < 0 else states[parent]
            qk = q[k]
            if kind == 0:
                sq = sin(qk)
                cq = 1.0 - cos(qk)
                (A0, A1, A2, A3, A4, A5, A6, A7, A8) = am
                (B0, B1, B2, B3, B4, B5, B6, B7, B8) = bm
                (C0, C1, C2, C3, C4, C5, C6, C7, C8) = cm
                R00 = A0 + sq * B0 + cq * C0
                R01 = A1 + sq * B1 + cq * C1
                R02 = A2 + sq * B2 + cq * C2
                R10 = A3 + sq * B3 + cq * C3
                R11 = A4 + sq * B4 + cq * C4
                R12 = A5 + sq * B5 + cq * C5
                R20 = A6 + sq * B6 + cq * C6
                R21 = A7 + sq * B7 + cq * C7
                R22 = A8 + sq * B8 + cq * C8
                tx, ty, tz = extra
            else:
                (R00, R01, R02, R10, R11, R12, R20, R21, R22) = am
                px0, py0, pz0, dx, dy, dz = extra
                tx = px0 + dx * qk
                ty = py0 + dy * qk
                tz = pz0 + dz * qk
            # parent quantities moved to the child origin (parent frame)
            x1 = vx + ry * tz - rz * ty
            y1 = vy + rz * tx - rx * tz
            z1 = vz + rx * ty - ry * tx
            x2 = ex + uy * tz - uz * ty
            y2 = ey + uz * tx - ux * tz
            z2 = ez + ux * ty - uy * tx
            x3 = ax + ly * tz - lz * ty
            y3 = ay + lz * tx - lx * tz
            z3 = az + lx * ty - ly * tx
            # rotate into the child frame (R^T x)
            cvx = R00 * x1 + R10 * y1 + R20 * z1
            cvy = R01 * x1 + R11 * y1 + R21 * z1
            cvz = R02 * x1 + R12 * y1 + R22 * z1
            crx = R00 * rx + R10 * ry + R20 * rz
            cry = R01 * rx + R11 * ry + R21 * rz
            crz = R02 * rx + R12 * ry + R22 * rz
            cex = R00 * x2 + R10 * y2 + R20 * z2
            cey = R01 * x2 + R11 * y2 + R21 * z2
            cez = R02 * x2 + R12 * y2 + R22 * z2
            cux = R00 * ux + R10 * uy + R20 * uz
            cuy = R01 * ux + R11 * uy + R21 * uz
            cuz = R02 * ux + R12 * uy + R22 * uz
            cax = R00 * x3 + R10 * y3 + R20 * z3
            cay = R01 * x3 + R11 * y3 + R21 * z3
            caz = R02 * x3 + R12 * y3 + R22 * z3
            clx = R00 * lx + R10 * ly + R20 * lz
            cly = R01 * lx + R11 * ly + R21 * lz
            clz = R02 * lx + R12 * ly + R22 * lz
            cgx = R00 * pgx + R10 * pgy + R20 * pgz
            cgy = R01 * pgx + R11 * pgy + R21 * pgz
            cgz = R02 * pgx + R12 * pgy + R22 * pgz
            zx, zy, zz = axis
            qdk = qd[k]
            qrk = qdr[k]
            dq = qrk - qdk
            qa = qddr[k]
            wx = zx * qdk
            wy = zy * qdk
            wz = zz * qdk
            if kind == 0:
                # d/dt U^T V_r = -blkdiag(S(w), S(w)) U^T V_r, w = z qdot (actual)
                cax += cvy * wz - cvz * wy
                cay += cvz * wx - cvx * wz
                caz += cvx * wy - cvy * wx
                clx += cry * wz - crz * wy + zx * qa
                cly += crz * wx - crx * wz + zy * qa
                clz += crx * wy - cry * wx + zz * qa
                crx += zx * qrk
                cry += zy * qrk
                crz += zz * qrk
                cux += zx * dq
                cuy += zy * dq
                cuz += zz * dq
            else:
                cax += cry * wz - crz * wy + zx * qa
                cay += crz * wx - crx * wz + zy * qa
                caz += crx * wy - cry * wx + zz * qa
                cvx += zx * qrk
                cvy += zy * qrk
                cvz += zz * qrk
                cex += zx * dq
                cey += zy * dq
                cez += zz * dq
            st = (cvx, cvy, cvz, crx, cry, crz, cex, cey, cez, cux, cuy, cuz,
                  cax, cay, caz, clx, cly, clz, cgx, cgy, cgz)
            states[k] = st
            geo[k] = (R00, R01, R02, R10, R11, R12, R20, R21, R22, tx, ty, tz)
            f = wrench(th, o, cvx, cvy, cvz, crx, cry, crz, cax, cay, caz, clx, cly, clz,
                       cgx, cgy, cgz, cex, cey, cez, cux, cuy, cuz, sl)
            if bdz is not None and sl is not None:
                hit = _dead_zone(sl, bdz[0], bdz[1], cex, cey, cez, cux, cuy, cuz)
                if k >= zone_first:
                    inside += hit
            acc[k] = [f[0] + kb[0] * cex, f[1] + kb[1] * cey, f[2] + kb[2] * cez,
                      f[3] + kb[3] * cux, f[4] + kb[4] * cuy, f[5] + kb[5] * cuz]
            if rec is not None:
                self._record(rec, st, acc[k])
        # ---------------- backward recursion (children before parents) and torques
        tau = [0.0] * n
        sa = [] if sl is not None else None
        eps = self._eps
        for k in range(n - 1, -1, -1):
            (kind, parent, _, _, _, _, axis, _, ka, _, oa) = bodies[k]
            fx, fy, fz, mx, my, mz = acc[k]
            zx, zy, zz = axis
            if kind == 0:
                tj = zx * mx + zy * my + zz * mz
            else:
                tj = zx * fx + zy * fy + zz * fz
            jm, fv, fc, f0 = th[oa:oa + 4]
            qrk = qdr[k]
            qa = qddr[k]
            dq = qrk - qd[k]
            sg = _tanh(qrk / eps)
            tau[k] = tj + jm * qa + fv * qrk + fc * sg + f0 + ka * dq
            if sa is not None:
                dz = adz[k]
                # the update's error: dq - delta sgn(dq), 0 inside the dead zone
                if dz <= 0.0:
                    ds = dq
                else:
                    ds = dq - dz if dq > dz else (dq + dz if dq < -dz else 0.0)
                    inside += ds == 0.0
                sa.append((k, qa * ds, qrk * ds, sg * ds, ds))
            (R00, R01, R02, R10, R11, R12, R20, R21, R22, tx, ty, tz) = geo[k]
            Fx = R00 * fx + R01 * fy + R02 * fz
            Fy = R10 * fx + R11 * fy + R12 * fz
            Fz = R20 * fx + R21 * fy + R22 * fz
            pacc = facc if parent < 0 else acc[parent]
            pacc[0] += Fx
            pacc[1] += Fy
            pacc[2] += Fz
            pacc[3] += R00 * mx + R01 * my + R02 * mz + ty * Fz - tz * Fy
            pacc[4] += R10 * mx + R11 * my + R12 * mz + tz * Fx - tx * Fz
            pacc[5] += R20 * mx + R21 * my + R22 * mz + tx * Fy - ty * Fx
        if mobile:
            fx, fy, fz, mx, my, mz = facc
            tau[0] += j00 * fx + j10 * fy + j20 * fz + j30 * mx + j40 * my + j50 * mz
            tau[1] += j01 * fx + j11 * fy + j21 * fz + j31 * mx + j41 * my + j51 * mz
        if rec is not None:
            if mobile:
                rec['F'].append(list(facc))
            rec['F'].extend(acc)
        if sa is not None:
            for item in reversed(sa):
                sl.extend(item[1:])
        return tau, sl, inside

    @staticmethod
    def _record(rec: dict, st: tuple, fstar: list) -> None:
        vr = st[0:6]
        e = st[6:12]
        rec['Vr'].append(list(vr))
        rec['V'].append([vr[i] - e[i] for i in range(6)])
        rec['dVr'].append(list(st[12:18]))
        rec['g'].append(list(st[18:21]))
        rec['Fstar'].append(list(fstar))
