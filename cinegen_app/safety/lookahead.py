"""Look-ahead to the next singular configuration along the current drag motion.

With J(q) the task Jacobian, J = U S V^T, sigma_min its smallest singular value (of the first
min(m, n)), u_min / v_min the matching left (task space) and right (joint space) vectors, and
the drag velocity xdot (task space), the joints move as qdot = J^+ xdot (damped pseudo-inverse).

1. Rate: the derivative of a simple singular value is d sigma = u^T dJ v (first-order
   perturbation), with dJ/dt estimated by a central finite difference of J along qdot:
   rate = u_min^T (J(q + h qdot) - J(q - h qdot)) / (2 h) v_min.
   First-order time to the threshold: (sigma_min - threshold) / -rate when rate < 0.
2. Confirmation: a short forward simulation (midpoint steps of qdot = J^+ xdot, each joint
   step bounded) over `horizon` seconds, watching sigma_min; the crossing time is interpolated
   linearly between the two samples around it.

The simulation's crossing is returned when found; otherwise the first-order time when it lies
beyond the horizon (unconfirmed), else none (infinite): the motion turns away before it.
distance = |xdot| x time (how far the drag goes before the singular configuration).

The approach direction (the task-space direction lowering sigma_min fastest, minus the
gradient d sigma_min / dq_k = u^T (dJ/dq_k) v mapped through the damped pseudo-inverse) is
returned too: it is the one velocity scaling slows (`scaling.py`); u_min, the direction that
becomes unreachable, is the one drawn as the arrow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = ["Prediction", "predict_singularity", "sigma_min", "damped_pinv_apply"]


@dataclass
class Prediction:
    """time (s) and distance (task units) to sigma_min < threshold along the motion (inf when
    not approaching); direction: task-space u_min (unit) for the arrow; joint_direction: v_min;
    sigma_min now; rate: d sigma_min / dt now (< 0 approaching); confirmed: the forward
    simulation crossed the threshold; first_order_time: the rate's estimate; approach_direction:
    the unit task-space direction along which a motion lowers sigma_min fastest (minus the
    gradient of sigma_min through qdot = J^+ xdot): the one to slow down (`scaling`). It differs
    from u_min: near a wrist singularity the motion that reaches it is not along u_min."""

    time: float
    distance: float
    direction: np.ndarray
    joint_direction: np.ndarray
    sigma_min: float
    rate: float
    confirmed: bool
    first_order_time: float
    approach_direction: np.ndarray  # unit task-space direction that lowers sigma_min fastest

    @property
    def approaching(self) -> bool:
        return self.rate < 0.0


def _svd(J):
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    return U, s, Vt


def sigma_min(J) -> float:
    """Smallest of the first min(m, n) singular values of J."""
    J = np.asarray(J, dtype=float)
    if J.size == 0:
        return 0.0
    return float(np.linalg.svd(J, compute_uv=False)[-1])


def damped_pinv_apply(J, x, damping: float) -> np.ndarray:
    """J^+ x with each singular value s inverted as s / (s^2 + damping^2)."""
    U, s, Vt = _svd(J)
    return Vt.T @ ((s / (s * s + damping * damping)) * (U.T @ x))


def predict_singularity(jacobian: Callable[[np.ndarray], np.ndarray], q, xdot, threshold: float,
                        horizon: float = 1.0, steps: int = 25, damping: float = 1e-3,
                        h: float = 1e-6, max_joint_step: float = 0.2,
                        correct: Callable[[np.ndarray], np.ndarray] | None = None) -> Prediction:
    """Time, distance and direction of the next singular configuration along xdot.

    jacobian(q) -> (m, n) task Jacobian; xdot (m,) task velocity; threshold on sigma_min;
    horizon (s) and steps of the confirming simulation; correct(q) -> q (optional, e.g. a loop
    re-closure of a parallel robot after each simulated step)."""
    q = np.asarray(q, dtype=float).copy()
    xdot = np.asarray(xdot, dtype=float)
    J = np.asarray(jacobian(q), dtype=float)
    if J.ndim != 2 or J.shape[0] != xdot.shape[0] or not np.isfinite(J).all() or not np.isfinite(xdot).all():
        raise ValueError(f"need a finite (m, n) Jacobian and an (m,) velocity, got {J.shape} and {xdot.shape}")
    U, s, Vt = _svd(J)
    sig = float(s[-1])
    u = U[:, -1].copy()
    v = Vt[-1].copy()
    if float(u @ xdot) < 0.0:  # the arrow points along the motion (u, v flip together)
        u, v = -u, -v
    speed = float(np.linalg.norm(xdot))
    qd = damped_pinv_apply(J, xdot, damping)
    approach = _approach_direction(jacobian, q, J, u, v, damping, h)
    if speed == 0.0 or not np.any(qd):
        return Prediction(math.inf, math.inf, u, v, sig, 0.0, False, math.inf, approach)
    dJ = (np.asarray(jacobian(q + h * qd)) - np.asarray(jacobian(q - h * qd))) / (2 * h)
    rate = float(u @ dJ @ v)
    if sig <= threshold:
        return Prediction(0.0, 0.0, u, v, sig, rate, True, 0.0, approach)
    t1 = (sig - threshold) / -rate if rate < 0.0 else math.inf

    dt = horizon / max(int(steps), 1)
    t = 0.0
    prev = sig
    qs = q.copy()
    crossing = math.inf
    for _ in range(max(int(steps), 0)):
        k1 = damped_pinv_apply(np.asarray(jacobian(qs)), xdot, damping)
        mid = qs + 0.5 * dt * _bounded(k1, dt, max_joint_step)
        k2 = damped_pinv_apply(np.asarray(jacobian(mid)), xdot, damping)
        qs = qs + dt * _bounded(k2, dt, max_joint_step)
        if correct is not None:
            qs = np.asarray(correct(qs), dtype=float)
        t += dt
        cur = sigma_min(jacobian(qs))
        if cur < threshold:
            crossing = t - dt + dt * (prev - threshold) / max(prev - cur, 1e-300)
            break
        prev = cur
    if math.isfinite(crossing):
        time, confirmed = crossing, True
    elif t1 > horizon:
        time, confirmed = t1, False
    else:
        time, confirmed = math.inf, False
    return Prediction(time, speed * time, u, v, sig, rate, confirmed, t1, approach)


def _approach_direction(jacobian, q, J, u, v, damping, h):
    """-(J^+)^T grad_q sigma_min, normalised: d sigma / dq_k = u^T (dJ / dq_k) v by central
    differences, mapped to task space through the damped pseudo-inverse."""
    n = q.size
    grad = np.empty(n)
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        grad[k] = float(u @ ((np.asarray(jacobian(q + e)) - np.asarray(jacobian(q - e))) / (2 * h)) @ v)
    U, s, Vt = _svd(J)
    g = U @ ((s / (s * s + damping * damping)) * (Vt @ grad))
    norm = float(np.linalg.norm(g))
    return -g / norm if norm > 0.0 else np.zeros_like(u)


def _bounded(qd, dt, max_step):
    """qd scaled so that no joint moves more than max_step in dt."""
    m = float(np.max(np.abs(qd))) * dt if qd.size else 0.0
    return qd * (max_step / m) if m > max_step else qd
