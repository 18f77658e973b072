"""Compiled `solve` for one priority level without loops: damped least squares on the normal equations (Cholesky), no SVD per iteration."""

from __future__ import annotations

import math

import numpy as np

from .bounds import apply_fixed, clamp_at_limits, clip, minus_fixed, step_scale
from .fk import fk, sync_mimic
from .layout import (I_ACCEPTED, I_ITER, I_LOOP_ERR, I_LOOP_ERR_M, I_LOOP_ERR_RAD, I_MERIT, I_NSV,
                     I_STATUS, I_STEP_FRAC, I_TERR_M, I_TERR_RAD, I_WORST_LOOP, O_CLAMP_M, O_CLAMP_RAD,
                     O_DAMP_MAX, O_ERR_DAMP, O_MAX_HALVINGS, O_MAX_ITERATIONS, O_MAX_STEP_M,
                     O_MAX_STEP_RAD, O_STALL_RATIO, O_STALL_WINDOW, O_TOL_M, O_TOL_RAD,
                     S_CONVERGED, S_LIMITED, S_MAX_ITER, S_STALLED, V_DQ, V_FIXED_DQ, V_FREEF, V_QT,
                     inlined, kernel)
from .linalg import cholesky_solve, singular_values
from .rows import target_rows, validate


@inlined
def _merit(terr):
    """(worst position error m, worst rotation error rad, sum of squares) over the targets."""
    tm = 0.0
    tr = 0.0
    merit = 0.0
    for t in range(terr.shape[0]):
        if terr[t, 0] > tm:
            tm = terr[t, 0]
        if terr[t, 1] > tr:
            tr = terr[t, 1]
        merit += terr[t, 2]
    return tm, tr, merit


@inlined
def damped_normal_solve(A, v, freef, mu, G, y, dq):
    """dq = argmin |A_f dq - v|^2 + mu |dq|^2, A_f = A with the columns of non-free joints zeroed:
    Cholesky of the smaller Gram matrix, A_f A_f^T + mu I (rows <= columns, then dq = A_f^T y) or
    A_f^T A_f + mu I. The same damped least squares as the SVD form (each singular value s taken
    as s / (s^2 + mu)), for the cost of one small Cholesky. mu > 0. G, y: scratch (>= k x k, k)."""
    m, n = A.shape
    if m <= n:
        for i in range(m):
            for k in range(i + 1):
                acc = 0.0
                for j in range(n):
                    acc += A[i, j] * A[k, j] * freef[j]
                G[i, k] = acc
            G[i, i] += mu
            y[i] = v[i]
        k = m
    else:
        for i in range(n):
            for k in range(i + 1):
                acc = 0.0
                for r in range(m):
                    acc += A[r, i] * A[r, k]
                G[i, k] = acc * freef[i] * freef[k]
            G[i, i] += mu
            acc = 0.0
            for r in range(m):
                acc += A[r, i] * v[r]
            y[i] = acc * freef[i]
        k = n
    cholesky_solve(G, y, int(k))
    if m <= n:
        for j in range(n):
            acc = 0.0
            for i in range(m):
                acc += A[i, j] * y[i]
            dq[j] = acc * freef[j]
    else:
        for j in range(n):
            dq[j] = y[j] * freef[j]


@inlined
def _limited_direction(rb, ws, q, free, mu, G, y, max_step_rad, max_step_m, zero):
    """The damped step dq (ws.vec[V_DQ]) with hard limits: joints that would cross a limit are
    clamped onto it and the rest re-solved without them, then scaled uniformly to the per-joint
    step bound. Marks ws.hit; returns whether a limit clamped a joint. zero: a zero vector (n)."""
    n = q.shape[0]
    J, v, ve, hit = ws.J2, ws.v2, ws.v2e, ws.hit
    lo, hi = rb.lo, rb.hi
    freef = ws.vec[V_FREEF]
    fixed_dq = ws.vec[V_FIXED_DQ]
    dq = ws.vec[V_DQ]
    for j in range(n):
        freef[j] = 1.0 if free[j] else 0.0
        hit[j] = False
        fixed_dq[j] = 0.0
    any_hit = False
    for it in range(n + 1):
        minus_fixed(J, v, fixed_dq, ve)
        damped_normal_solve(J, ve, freef, mu, G, y, dq)
        apply_fixed(dq, zero, free, freef, fixed_dq)
        scale = step_scale(dq, zero, rb.revolute, max_step_rad, max_step_m)
        if not clamp_at_limits(q, dq, zero, scale, free, freef, fixed_dq, hit, lo, hi):
            break
        any_hit = True
    apply_fixed(dq, zero, free, freef, fixed_dq)
    scale = step_scale(dq, zero, rb.revolute, max_step_rad, max_step_m)
    for j in range(n):
        dq[j] *= scale
    return any_hit


@kernel
def _rows_at(rb, tg, ws, q, opts, want_jac):
    """FK at q and the target rows into ws; returns (worst m, worst rad, merit)."""
    fk(rb, q, ws.T)
    target_rows(rb, ws.T, tg, opts[O_CLAMP_M], opts[O_CLAMP_RAD], want_jac, ws.J2, ws.v2, ws.terr, ws.Ja)
    return _merit(ws.terr)


@kernel
def lean_solve(rb, tg, ws, q0, free, opts):
    """The solve of `step_kernel` (iterate True) for targets on one priority level, no loop
    closures and no null-space objective: the same iteration (bounded steps, hard limits, never-worse acceptance with step
    halving, the stall test) with the damped least squares taken on the normal equations
    (`damped_normal_solve`, mu = solve_max_damping^2 + solve_error_damping |e|^2). The singular
    values reported are the final configuration's (one SVD). q0 and the targets are validated first
    (as by `step_kernel`)."""
    if not validate(tg, ws, q0, opts):
        return
    n = q0.shape[0]
    m = ws.J2.shape[0]
    info = ws.info
    lo, hi = rb.lo, rb.hi
    q = ws.q
    for j in range(n):
        q[j] = q0[j]
    clip(q, lo, hi)
    sync_mimic(rb, q)
    kdim = max(min(m, n), 1)  # the smaller Gram matrix: m x m or n x n
    G = np.empty((kdim, kdim))
    y = np.empty(kdim)
    max_it = int(opts[O_MAX_ITERATIONS])
    window = max(int(opts[O_STALL_WINDOW]), 1)
    ratio = opts[O_STALL_RATIO]
    clamp_m = opts[O_CLAMP_M]
    tol_m = opts[O_TOL_M]
    tol_rad = opts[O_TOL_RAD]
    max_step_rad = opts[O_MAX_STEP_RAD]
    max_step_m = opts[O_MAX_STEP_M]
    max_halv = int(opts[O_MAX_HALVINGS])
    lam_floor = opts[O_DAMP_MAX] * opts[O_DAMP_MAX]
    err_damp = opts[O_ERR_DAMP]
    small = min(tol_m, tol_rad)
    floor = 0.25 * small * small
    hist_t = np.zeros(max_it + 1)
    hist_s = np.zeros(max_it + 1)
    hit_any = np.zeros(n, dtype=np.bool_)
    zero = np.zeros(n)
    qt = ws.vec[V_QT]
    dq = ws.vec[V_DQ]
    tm, tr, merit = _rows_at(rb, tg, ws, q, opts, bool(True))
    status = S_MAX_ITER
    accepted = True
    frac = 0.0
    it = 0
    if tm <= tol_m and tr <= tol_rad:
        status = S_CONVERGED
    while status != S_CONVERGED and it < max_it:
        it += 1
        mu = lam_floor
        if err_damp > 0.0:
            e2 = 0.0
            for i in range(m):
                e2 += ws.v2[i] * ws.v2[i]
            mu += err_damp * e2
        if mu < 1e-300:
            mu = 1e-300
        any_hit = _limited_direction(rb, ws, q, free, mu, G, y, max_step_rad, max_step_m, zero)
        for j in range(n):
            if ws.hit[j]:
                hit_any[j] = True
        # never worse: halve the step until the merit does not grow
        allowed = max(merit, floor) * (1.0 + 1e-12)
        s = 1.0
        accepted = False
        for attempt in range(max_halv + 2):
            for j in range(n):
                x = q[j] + s * dq[j]
                qt[j] = lo[j] if x < lo[j] else (hi[j] if x > hi[j] else x)
            sync_mimic(rb, qt)
            # rows with the Jacobian: an accepted trial is the next iteration's start
            tm_t, tr_t, merit_t = _rows_at(rb, tg, ws, qt, opts, bool(True))
            finite = True
            for j in range(n):
                if not math.isfinite(qt[j]):
                    finite = False
            if finite and merit_t <= allowed:
                accepted = True
                break
            s *= 0.5
        if not accepted:
            _rows_at(rb, tg, ws, q, opts, bool(True))  # ws holds q's rows again (the result's)
            status = S_LIMITED if any_hit else S_STALLED
            break
        frac = 0.0
        for j in range(n):
            bound = max_step_rad if rb.revolute[j] else max_step_m
            f = abs(qt[j] - q[j]) / bound
            if f > frac:
                frac = f
            q[j] = qt[j]
        tm, tr, merit = tm_t, tr_t, merit_t
        hist_t[it] = merit
        hist_s[it] = frac
        if tm <= tol_m and tr <= tol_rad:
            status = S_CONVERGED
            break
        if frac == 0.0:  # nothing moved: the next iteration would be this one again
            status = S_LIMITED if any_hit else S_STALLED
            break
        st = S_LIMITED if any_hit else S_MAX_ITER
        if it > window:
            e_old = math.sqrt(hist_t[it - window])
            stuck = e_old - math.sqrt(merit) < (1.0 - ratio) * min(e_old, clamp_m)
            if stuck:  # not stuck while still moving at (near) full speed
                moving = 0.0
                for k in range(it - window + 1, it + 1):
                    moving = max(moving, hist_s[k])
                if moving > 0.5:
                    stuck = False
            if stuck:
                status = S_LIMITED if st == S_LIMITED else S_STALLED
                break
    # singular values of the final configuration's target block (free columns), largest first
    # (ws holds the rows and Jacobian at q: the last accepted trial, or q's own evaluation)
    freef = ws.vec[V_FREEF]
    for j in range(n):
        freef[j] = 1.0 if free[j] else 0.0
    nsv = singular_values(ws.J2, freef, ws.sv) if m > 0 else 0
    for j in range(n):
        ws.q_out[j] = q[j]
        ws.hit[j] = hit_any[j]
    info[I_STATUS] = status
    info[I_LOOP_ERR] = 0.0
    info[I_TERR_M] = tm
    info[I_TERR_RAD] = tr
    info[I_NSV] = nsv
    info[I_MERIT] = merit
    info[I_ITER] = it
    info[I_ACCEPTED] = 1.0 if accepted else 0.0
    info[I_LOOP_ERR_M] = 0.0
    info[I_LOOP_ERR_RAD] = 0.0
    info[I_WORST_LOOP] = -1.0
    info[I_STEP_FRAC] = frac
