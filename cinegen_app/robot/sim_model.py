"""The simulated robot's telemetry: joint effort and a first-order thermal model.

Effort per joint (N·m revolute, N prismatic), a documented simple model of the motion:

    effort = inertia * acceleration + damping * velocity + gravity(q)

with `inertia` 0.5 kg·m² / 5 kg and `damping` 2 N·m·s/rad / 20 N·s/m per joint, and `gravity(q)`
the static load when the robot gives one (`gravity_load`: the joint torques that hold a point
mass of 1 kg at each link's frame origin against gravity along -z of the robot's base; the
robot files carry no inertias, so a unit mass per link stands in for them).

Temperature per joint (°C), first order, heated by the square of the effort:

    dT/dt = (T_ambient + heating * effort² - T) / thermal_time

with T_ambient 25 °C, heating 0.1 °C/(N·m)² (0.001 °C/N² prismatic) and thermal_time 30 s: a
joint held against a load warms up over tens of seconds and cools back when it is unloaded.
Written by hand (no library models a robot joint's heat).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = ["JointTelemetry", "gravity_load", "AMBIENT", "THERMAL_TIME", "GRAVITY"]

AMBIENT = 25.0  # °C
THERMAL_TIME = 30.0  # s
GRAVITY = 9.81  # m/s²
LINK_MASS = 1.0  # kg at each link's frame origin


def gravity_load(kin, index=None, mass: float = LINK_MASS, step: float = 1e-5) -> Callable[[np.ndarray], np.ndarray]:
    """tau(q_joints): dV/dq by central differences of V = sum(mass * g * z of every node origin)
    from `kin.forward_array` (the full q gets the joint values at columns `index`, None: all)."""
    base = np.asarray(kin.home(), dtype=float)
    cols = np.arange(base.size) if index is None else np.asarray(index, dtype=int)

    def potential(qf: np.ndarray) -> float:
        T = np.asarray(kin.forward_array(qf))
        return float(mass * GRAVITY * T[..., 2, 3].sum())

    def tau(qj: np.ndarray) -> np.ndarray:
        qf = base.copy()
        qf[cols] = qj
        out = np.zeros(cols.size)
        for i, c in enumerate(cols):
            qp, qm = qf.copy(), qf.copy()
            qp[c] += step
            qm[c] -= step
            out[i] = (potential(qp) - potential(qm)) / (2 * step)
        return out

    return tau


class JointTelemetry:
    """Effort and temperature of n joints (see the module docstring); `step(q, v, dt)`."""

    def __init__(self, revolute, gravity: Callable[[np.ndarray], np.ndarray] | None = None,
                 thermal_time: float = THERMAL_TIME, ambient: float = AMBIENT):
        if not thermal_time > 0:
            raise ValueError(f"thermal_time must be > 0 s, not {thermal_time}")
        rev = np.asarray(revolute, dtype=bool)
        self.inertia = np.where(rev, 0.5, 5.0)
        self.damping = np.where(rev, 2.0, 20.0)
        self.heating = np.where(rev, 0.1, 0.001)
        self.gravity = gravity
        self.thermal_time = float(thermal_time)
        self.ambient = float(ambient)
        self.effort = np.zeros(rev.size)
        self.temperature = np.full(rev.size, self.ambient)
        self._v: np.ndarray | None = None
        self._g_q: np.ndarray | None = None
        self._g = np.zeros(rev.size)

    def load(self, q: np.ndarray) -> np.ndarray:
        """The static (gravity) part at q, recomputed when q moved by more than 1e-4."""
        if self.gravity is None:
            return self._g
        if self._g_q is None or np.max(np.abs(q - self._g_q)) > 1e-4:
            self._g_q, self._g = q.copy(), np.asarray(self.gravity(q), dtype=float)
        return self._g

    def step(self, q, v, dt: float) -> None:
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        a = np.zeros_like(v) if self._v is None or dt <= 0 else (v - self._v) / dt
        self._v = v.copy()
        self.effort = self.inertia * a + self.damping * v + self.load(q)
        if dt > 0:
            steady = self.ambient + self.heating * self.effort ** 2
            self.temperature = steady + (self.temperature - steady) * math.exp(-dt / self.thermal_time)
