"""Velocity scaling near singularities, applied to the drag increment along the singular direction.

Like MoveIt Servo (moveit_servo, utils/common.cpp `velocityScalingFactorForSingularity`;
https://moveit.picknik.ai/main/doc/examples/realtime_servo/realtime_servo_tutorial.html):
between a lower threshold and a hard threshold the motion is scaled down, and only when the
motion approaches the singularity. Here the measure is the task Jacobian's smallest singular
value sigma_min (lower > hard > 0, the same units as the solver's singular threshold), and
only the increment's component along the singular direction is scaled, and only when that
component approaches, so motion along the other directions goes on. Which direction: the
approach direction of `lookahead.Prediction` (the task-space direction lowering sigma_min
fastest). u_min itself is the direction that becomes unreachable; it is the right one for a
stretched arm (there both coincide) but not for a wrist singularity, where the motion that
reaches it is nearly orthogonal to u_min. Modes (GUI labels):

- "slow down": the factor falls linearly from 1 at `lower` to `min_factor` at `hard` and stays
  there below: the motion goes on, slowly;
- "stop at the threshold": the factor falls linearly from 1 at `lower` to 0 at `hard`: the
  approach stops there (moving away is never scaled). The scaling holds to first order; the
  motion along the other directions can still drift sigma_min down (second order), so the
  caller also rejects a step that ends below `hard` with a smaller sigma_min (`accept_step`);
- "pass through (damped)": no scaling (factor 1); the solver's singular-value damping (Maciejewski
  & Klein) carries the arm through, `pass_through_damping` gives the damping to use.
"""

from __future__ import annotations

import numpy as np

__all__ = ["MODES", "scale_factor", "scale_increment", "accept_step", "pass_through_damping"]

MODES = ("slow down", "stop at the threshold", "pass through (damped)")


def _check(lower: float, hard: float, mode: str) -> None:
    if mode not in MODES:
        raise ValueError(f"singularity mode must be one of {MODES}, not {mode!r}")
    if not (0.0 <= hard < lower):
        raise ValueError(f"singularity thresholds: need 0 <= hard ({hard:g}) < lower ({lower:g})")


def scale_factor(sigma: float, lower: float, hard: float, mode: str = "slow down",
                 min_factor: float = 0.1) -> float:
    """The factor in [0, 1] applied to an approaching motion at sigma_min = sigma."""
    _check(lower, hard, mode)
    if mode == "pass through (damped)" or sigma >= lower:
        return 1.0
    floor = min(max(min_factor, 0.0), 1.0) if mode == "slow down" else 0.0
    if sigma <= hard:
        return floor
    return floor + (1.0 - floor) * (sigma - hard) / (lower - hard)


def scale_increment(dx, direction, sigma: float, lower: float, hard: float, mode: str = "slow down",
                    approaching: bool = True, min_factor: float = 0.1):
    """(scaled increment, factor): dx with its component along the unit `direction` (the
    approach direction) multiplied by the factor when `approaching` and that component is
    positive (moving towards the singularity); unchanged otherwise."""
    dx = np.asarray(dx, dtype=float)
    u = np.asarray(direction, dtype=float)
    nu = float(np.linalg.norm(u))
    f = scale_factor(sigma, lower, hard, mode, min_factor) if approaching else 1.0
    if f == 1.0 or nu == 0.0:
        return dx.copy(), 1.0 if f == 1.0 else f
    u = u / nu
    c = float(u @ dx)
    if c <= 0.0:  # this increment moves away along the direction: never slowed
        return dx.copy(), 1.0
    return dx + (f - 1.0) * c * u, f


def pass_through_damping(sigma: float, lower: float, max_damping: float) -> float:
    """Damping lambda for "pass through (damped)": 0 above `lower`, growing as
    max_damping * (1 - (sigma / lower)^2) below it (Maciejewski & Klein's schedule)."""
    if sigma >= lower:
        return 0.0
    return float(max_damping * (1.0 - (max(sigma, 0.0) / lower) ** 2))


def accept_step(sigma_before: float, sigma_after: float, hard: float, mode: str) -> bool:
    """In "stop at the threshold", False for a step ending below `hard` with a smaller
    sigma_min than it started with (hold the previous configuration); True otherwise."""
    if mode != "stop at the threshold":
        return True
    return not (sigma_after < hard and sigma_after < sigma_before)
