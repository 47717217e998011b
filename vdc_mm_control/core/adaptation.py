"""Parameter bounds and Zhu's projection adaptation, discretised (vdc_math.md section 5)."""

import math
from typing import Optional, Tuple

import numpy as np
import pinocchio as pin

from vdc_mm_control.core.model import RobotModel
from vdc_mm_control.core.regressor import theta_from_inertia
from vdc_mm_control.errors import GainError

#: Additive floor of a bound as a fraction of the parameter's natural scale (see body_bounds).
ZERO_MARGIN = 0.2


def body_bounds(theta: np.ndarray, factor: float, mass_scale: float,
                length_scale: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (lo, hi) for one body's theta13.

    theta_nom +- max(factor |theta_nom|, factor * ZERO_MARGIN * scale), scale = m_s, m_s L,
    m_s L^2 for mass, first and second moments; i.e. nominal*[1-f, 1+f] (swapped for a negative
    nominal) with an additive margin for zero/small nominals. Then the sign constraints:
    m >= 0, m c_i^2 >= 0, I_ii >= 0.
    """
    scale = np.array([mass_scale] + [mass_scale * length_scale] * 3
                     + [mass_scale * length_scale ** 2] * 9)
    half = np.maximum(factor * np.abs(theta), factor * ZERO_MARGIN * scale)
    lo, hi = theta - half, theta + half
    nonneg = [0, 4, 5, 6, 10, 11, 12]
    lo[nonneg] = np.maximum(lo[nonneg], 0.0)
    return lo, hi


def actuator_bounds(theta: np.ndarray, factor: float, effort_limit: float,
                    jm_max: float) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (lo, hi) for [J_m, f_v, f_c, f_0].

    J_m in [(1-f) J_nom, max(jm_max, (1+f) J_nom)], f_v and f_c nominal*[1-f, 1+f] with
    additive floors (0.02 N m s/rad, 0.02 N m) and >= 0, f_0 in +-f0max, f0max = 5 % of the
    effort limit (0.2 N m when unlimited).
    """
    jm, fv, fc, _ = (float(x) for x in theta)
    f0max = 0.05 * effort_limit if math.isfinite(effort_limit) else 0.2
    lo = np.array([max(0.0, (1 - factor) * jm), max(0.0, fv - max(factor * fv, 0.02)),
                   max(0.0, fc - max(factor * fc, 0.02)), -f0max])
    hi = np.array([max(jm_max, (1 + factor) * jm), fv + max(factor * fv, 0.02),
                   fc + max(factor * fc, 0.02), f0max])
    return lo, hi


def model_bounds(model: RobotModel, nominal: np.ndarray,
                 factor: float = 0.5) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return flat (lo, hi) for the model's parameter vector (layout of RobotModel labels).

    factor: relative half-width (`parameter_bounds`), > 0. The actuator inertia J_m may grow to
    factor * M_red,jj(q = 0) (the joint's own rigid-body inertia) when its nominal is 0: an
    overestimated J_m acts through qdd_r = ... - Lambda qdot as extra velocity feedback, which
    destabilises the sampled loop if it is large against the joint inertia.
    """
    if not (0.0 < factor and math.isfinite(factor)):
        raise GainError(f'parameter_bounds factor must be > 0, got {factor}')
    nb = model.n_joints + (1 if model.is_mobile else 0)
    masses = [nominal[13 * i] for i in range(nb) if nominal[13 * i] > 0]
    m_ref = 0.1 * float(np.median(masses)) if masses else 0.01
    lo = np.empty_like(nominal)
    hi = np.empty_like(nominal)
    for i in range(nb):
        th = nominal[13 * i: 13 * i + 13]
        m = th[0]
        com = np.linalg.norm(th[1:4]) / m if m > 0 else 0.0
        k = i - (1 if model.is_mobile else 0)
        child = [j for j in model.joints if j.parent == k]
        reach = max([np.linalg.norm(j.translation) for j in child], default=0.0)
        lo[13 * i:13 * i + 13], hi[13 * i:13 * i + 13] = body_bounds(
            th, factor, max(m, m_ref), max(com, reach, 0.05))
    off = 13 * nb
    n = model.n_joints
    mred, _ = model.reduced_dynamics(np.zeros(n), np.zeros(n))
    for k in range(n):
        sl = slice(off + 4 * k, off + 4 * k + 4)
        lo[sl], hi[sl] = actuator_bounds(nominal[sl], factor, model.effort_limits[k],
                                         factor * float(mred[k, k]))
    return lo, hi


def projection_step(theta: np.ndarray, s: np.ndarray, rate: np.ndarray, dt: float,
                    lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """
    Return theta[k+1] = clip(theta + dt rho kappa s, lo, hi), Zhu's P function (section 5.3).

    kappa = 0 where (theta <= lo and s <= 0) or (theta >= hi and s >= 0), else 1. For theta
    inside [lo, hi] this equals clip(theta + dt rho s, lo, hi), which is what the controller's
    hot path computes.
    """
    kappa = ~(((theta <= lo) & (s <= 0.0)) | ((theta >= hi) & (s >= 0.0)))
    return np.clip(theta + dt * rate * kappa * s, lo, hi)


class PayloadSet:
    """
    The tool body's parameters a payload of up to ``max_payload`` can give: a union of boxes.

    The payload is a point mass mu in [0, max_payload] kg at the model's tool frame
    (``ee_frame``). The tool body with the payload lumped in (composite mass, COM and inertia)
    has the parameters theta13(mu); at each of ``samples`` masses mu_k the box B_k is the body's
    own box (:func:`model_bounds`) carried along, [lo_0, hi_0] + theta13(mu_k) - theta13(0),
    widened to theta13(mu_k) +- factor |theta13(mu_k)|, with the sign constraints (m, m c_i^2,
    I_ii >= 0). Every B_k contains the truth with a payload mu_k and the usual model error.

    Why a union and not the one box around all of them (what the bounds were before): that box
    lets each parameter go to its own extreme, e.g. the tool body's second moments to those of
    a full payload while its mass stays at the nominal, an arm 3-4 times as heavy to accelerate
    as any payload makes it, which no gravity torque contradicts. Where the excitation is poor
    (the arm moving slowly, in its stiction) the estimates drifted there in a few seconds in real
    time, and their extra velocity feedback (lambda M-hat) then ran the arm into a 5-7 Hz limit
    cycle (docs/results.md, "The arm's limit cycle: the estimates, not the margin").

    :meth:`project` maps the tool body's 13 estimates into the nearest box (in the adaptation's
    metric, sum (theta - x)^2 / rho); the union is not convex, but neighbouring boxes overlap
    (each is at least the body's own box wide), so it is connected and the truth stays inside.
    """

    def __init__(self, start: int, lower: np.ndarray, upper: np.ndarray) -> None:
        """Hold the boxes (``lower``, ``upper``: samples x 13) of the body at ``start``."""
        self.start = int(start)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self._hint = 0             # the box that held the last estimate (checked first)

    @property
    def hull(self) -> Tuple[np.ndarray, np.ndarray]:
        """Return the smallest box (lo, hi) around every box (13 values each)."""
        return self.lower.min(axis=0), self.upper.max(axis=0)

    def widen(self, lo: np.ndarray, hi: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return copies of the flat bounds (lo, hi) widened to the hull at this body."""
        lo, hi = lo.copy(), hi.copy()
        sl = slice(self.start, self.start + 13)
        h_lo, h_hi = self.hull
        lo[sl] = np.minimum(lo[sl], h_lo)
        hi[sl] = np.maximum(hi[sl], h_hi)
        return lo, hi

    def contains(self, theta13: np.ndarray) -> bool:
        """Return whether the body's parameters lie in one of the boxes."""
        k = self._hint
        if (theta13 >= self.lower[k]).all() and (theta13 <= self.upper[k]).all():
            return True
        inside = np.flatnonzero(np.all((theta13 >= self.lower) & (theta13 <= self.upper), axis=1))
        if inside.size:
            self._hint = int(inside[0])
        return bool(inside.size)

    def project(self, theta13: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """
        Return the body's parameters moved into the nearest box (unchanged when inside one).

        ``weight``: per parameter, 1 / rho (the adaptation's metric); nearest = the smallest
        sum weight (theta - clip(theta, lo_k, hi_k))^2 over the boxes k.
        """
        clipped = np.clip(theta13, self.lower, self.upper)
        cost = ((clipped - theta13) ** 2 * weight).sum(axis=1)
        self._hint = int(np.argmin(cost))
        return clipped[self._hint]


def payload_set(model: RobotModel, nominal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                max_payload: float, factor: float, samples: int = 21) -> Optional[PayloadSet]:
    """
    Return the tool body's :class:`PayloadSet` for a payload up to ``max_payload`` [kg].

    None when ``max_payload`` <= 0. ``lo``, ``hi``: the model's bounds (:func:`model_bounds`);
    ``factor``: their relative half-width. GainError without a tool frame on an arm body.
    """
    if max_payload <= 0.0:
        return None
    if model.ee_frame_id is None:
        raise GainError('max_payload needs a tool frame (ee_frame) in the model')
    pm = model.pin_model
    frame = pm.frames[model.ee_frame_id]
    ids = [j.pin_id for j in model.joints]
    if frame.parentJoint not in ids:
        raise GainError(f'the tool frame {model.ee_frame!r} is not on an actuated arm body')
    k = ids.index(frame.parentJoint)
    start = 13 * (k + (1 if model.is_mobile else 0))
    sl = slice(start, start + 13)
    body = pm.inertias[frame.parentJoint]
    point = np.array(frame.placement.translation)
    base = nominal[sl]
    lower, upper = [], []
    nonneg = np.array([0, 4, 5, 6, 10, 11, 12])
    for mu in np.linspace(0.0, max_payload, samples):
        total = body + pin.Inertia(float(mu), point, np.zeros((3, 3)))
        th = theta_from_inertia(total.mass, np.array(total.lever), np.array(total.inertia))
        half = factor * np.abs(th)
        b_lo = np.minimum(lo[sl] + th - base, th - half)
        b_hi = np.maximum(hi[sl] + th - base, th + half)
        b_lo[nonneg] = np.maximum(b_lo[nonneg], 0.0)
        lower.append(b_lo)
        upper.append(b_hi)
    return PayloadSet(start, np.array(lower), np.array(upper))


def payload_bounds(model: RobotModel, nominal: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   max_payload: float, factor: float,
                   samples: int = 21) -> Tuple[np.ndarray, np.ndarray]:
    """
    Widen (lo, hi) to the box around :func:`payload_set`'s boxes (the tool body's hull).

    The bounds then contain the truth (the condition of the stability proof) for any payload
    up to the limit; the controller keeps the tool body inside the boxes themselves.
    """
    pset = payload_set(model, nominal, lo, hi, max_payload, factor, samples)
    return (lo, hi) if pset is None else pset.widen(lo, hi)
