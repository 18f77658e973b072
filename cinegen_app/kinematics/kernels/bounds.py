"""Compiled per-joint bounds of a step: clipping into the limits, the uniform scale that keeps every joint's motion within its bound."""

from __future__ import annotations

from .layout import kernel


@kernel
def clip(q, lo, hi):
    """Clip q into [lo, hi] in place."""
    for j in range(q.shape[0]):
        if q[j] < lo[j]:
            q[j] = lo[j]
        elif q[j] > hi[j]:
            q[j] = hi[j]


@kernel
def step_scale(dq, dqn, revolute, max_step_rad, max_step_m):
    """Largest factor <= 1 keeping every |dq + dqn| within its per-joint bound."""
    srad = 0.0
    sm = 0.0
    for j in range(dq.shape[0]):
        a = abs(dq[j] + dqn[j])
        if revolute[j]:
            if a > srad:
                srad = a
        elif a > sm:
            sm = a
    scale = 1.0
    if srad > max_step_rad:
        scale = max_step_rad / srad
    if sm > max_step_m and max_step_m / sm < scale:
        scale = max_step_m / sm
    return scale


@kernel
def clamp_at_limits(q, dq, dqn, scale, free, freef, fixed_dq, hit, lo, hi):
    """Joints still free (freef 1) whose motion q + scale (dq + dqn) would cross a limit are fixed
    onto it: freef 0, fixed_dq = the motion onto the limit, hit marked. Returns whether any was
    (the caller re-solves without them)."""
    violated = False
    for j in range(q.shape[0]):
        if freef[j] > 0.0:
            nq = q[j] + scale * (dq[j] + dqn[j])
            if nq > hi[j]:
                fixed_dq[j] = hi[j] - q[j]
            elif nq < lo[j]:
                fixed_dq[j] = lo[j] - q[j]
            else:
                continue
            freef[j] = 0.0
            hit[j] = True
            violated = True
    return violated


@kernel
def minus_fixed(J, v, fixed_dq, out):
    """out = v - J fixed_dq: what the rows still ask of the free joints once the fixed ones moved."""
    for i in range(J.shape[0]):
        acc = v[i]
        for j in range(J.shape[1]):
            acc -= J[i, j] * fixed_dq[j]
        out[i] = acc


@kernel
def apply_fixed(dq, dqn, free, freef, fixed_dq):
    """The fixed joints (unlocked but clamped, freef 0) move by fixed_dq, without null motion."""
    for j in range(dq.shape[0]):
        if freef[j] == 0.0 and free[j]:
            dq[j] = fixed_dq[j]
            dqn[j] = 0.0
