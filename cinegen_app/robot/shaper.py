"""Command shaper: turns a stream of joint targets into a velocity-, acceleration- and position-limited command."""

from __future__ import annotations

import numpy as np

__all__ = ["Shaper", "braking_speed"]


def braking_speed(distance, amax, dt):
    """Largest speed v for this tick such that moving v*dt now and then braking by amax*dt per tick
    stops within `distance` (exact for the discrete scheme `x += v*dt`; element-wise, distance >= 0).

    Written by hand (no library does discrete 2nd-order braking curves): with u = v/(a dt) and
    E = distance/(a dt^2), the distance travelled is a dt^2 ((m+1) u - m (m+1)/2), m = floor(u);
    solving for the largest u gives m = floor((sqrt(8E+1)-1)/2), u = E/(m+1) + m/2.
    """
    distance = np.maximum(np.asarray(distance, dtype=float), 0.0)
    ah = amax * dt
    E = distance / (ah * dt)
    m = np.floor((np.sqrt(8.0 * E + 1.0) - 1.0) / 2.0)
    return ah * (E / (m + 1.0) + m / 2.0)


class Shaper:
    """Per-joint time-optimal second-order command shaper (bang-bang acceleration, velocity cap).

    Each joint moves independently as fast as its own limits allow (not synchronised: in a large
    transition the joints arrive at different times). Each `step` picks the velocity of the tick
    closest to the one that reaches the target, inside |v| <= vmax, |v - v_prev| <= amax*dt and the
    braking curves of the target and of both position limits, so the command never overshoots a
    target it can still stop at and never leaves the limits. Position advances as x += v*dt, so the
    finite differences of the command equal its velocity field.
    """

    def __init__(self, vmax, amax, lower=None, upper=None, q0=None):
        self.vmax = np.asarray(vmax, dtype=float).copy()
        self.amax = np.asarray(amax, dtype=float).copy()
        n = self.vmax.shape[0]
        if self.vmax.shape != (n,) or self.amax.shape != (n,):
            raise ValueError(f"vmax and amax must be 1-D of one length, not {self.vmax.shape} and {self.amax.shape}")
        for label, arr in (("vmax", self.vmax), ("amax", self.amax)):
            bad = np.flatnonzero(~(np.isfinite(arr) & (arr > 0)))
            if bad.size:
                raise ValueError(f"{label}[{bad[0]}] = {arr[bad[0]]} must be finite and > 0")
        self.lower = np.full(n, -np.inf) if lower is None else np.asarray(lower, dtype=float).copy()
        self.upper = np.full(n, np.inf) if upper is None else np.asarray(upper, dtype=float).copy()
        if self.lower.shape != (n,) or self.upper.shape != (n,) or np.any(self.lower > self.upper):
            raise ValueError("lower/upper must have one value per joint with lower <= upper")
        self.n = n
        # per step: the braking curves of the target and both limits in one call (`step`); an
        # infinite limit gets distance 0 there (no NaN) and no bound
        self._amax3 = np.tile(self.amax, 3)
        self._fin_up = np.isfinite(self.upper)
        self._fin_lo = np.isfinite(self.lower)
        self.position = np.zeros(n) if q0 is None else self._finite(q0, "q0").copy()
        self.velocity = np.zeros(n)
        self.stopping = False
        #: joints whose last target lay outside the position limits (it was clipped)
        self.clipped = np.zeros(n, dtype=bool)

    def _finite(self, q, what: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"{what} must have shape ({self.n},), not {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError(f"{what} contains NaN or inf")
        return q

    @property
    def at_rest(self) -> bool:
        return not np.any(self.velocity)

    def resync(self, q_measured) -> None:
        """Restart from a measured state at standstill: the next command starts exactly there."""
        self.position = self._finite(q_measured, "q_measured").copy()
        self.velocity = np.zeros(self.n)
        self.stopping = False

    def stop(self) -> None:
        """Decelerate to standstill within the acceleration limits; targets are ignored until `release`."""
        self.stopping = True

    def release(self) -> None:
        """Follow targets again after `stop`."""
        self.stopping = False

    def step(self, q_target, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance one tick of `dt` seconds towards q_target; returns (position, velocity) copies."""
        if not (dt > 0 and np.isfinite(dt)):
            raise ValueError(f"dt must be finite and > 0, not {dt}")
        x, v, a = self.position, self.velocity, self.amax
        n = self.n
        if self.stopping or q_target is None:
            e = None
            dist = np.zeros(n)
        else:
            g = self._finite(q_target, "q_target")
            gc = np.minimum(np.maximum(g, self.lower), self.upper)  # np.clip, without its overhead
            self.clipped = gc != g
            e = gc - x
            dist = np.abs(e)
        dist = np.concatenate([dist, np.where(self._fin_up, self.upper - x, 0.0),
                               np.where(self._fin_lo, x - self.lower, 0.0)])
        brake = braking_speed(dist, self._amax3, dt)  # target, upper limit, lower limit
        v_des = np.zeros(n) if e is None else np.sign(e) * np.minimum(self.vmax, brake[:n])
        accel_lo, accel_hi = v - a * dt, v + a * dt
        ub = np.minimum(self.vmax, accel_hi)
        lb = np.maximum(-self.vmax, accel_lo)
        # position limits: never faster towards a limit than the speed that still stops before it
        ub = np.minimum(ub, np.where(self._fin_up, brake[n:2 * n], np.inf))
        lb = np.maximum(lb, np.where(self._fin_lo, -brake[2 * n:], -np.inf))
        # if the bounds cross (state already outside a braking curve), the acceleration limit wins
        crossed = lb > ub
        v_new = np.minimum(np.maximum(v_des, lb), ub)
        v_new = np.where(crossed, np.minimum(np.maximum(0.0, accel_lo), accel_hi), v_new)
        v_new = np.minimum(np.maximum(v_new, np.maximum(accel_lo, -self.vmax)), np.minimum(accel_hi, self.vmax))
        # snap: land exactly on the target (or standstill) instead of a rounding error away
        v_new = np.where(np.abs(v_new) < 1e-15, 0.0, v_new)
        self.velocity = v_new
        self.position = x + v_new * dt
        return self.position.copy(), self.velocity.copy()
