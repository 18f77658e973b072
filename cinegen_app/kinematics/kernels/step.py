"""Compiled step and solve drivers: secondary objective, limit clamping, step acceptance, iteration."""

from __future__ import annotations

import math

import numpy as np

from .bounds import apply_fixed, clamp_at_limits, clip, minus_fixed, step_scale
from .fk import sync_mimic
from .layout import (E_LOOP, E_LOOP_M, E_LOOP_RAD, E_MERIT, E_TERR_M, E_TERR_RAD, E_WORST_LOOP,
                     I_ACCEPTED, I_BAD_Q, I_BAD_TARGET, I_ITER, I_LOOP_ERR, I_LOOP_ERR_M, I_LOOP_ERR_RAD,
                     I_MERIT, I_NSV, I_STATUS, I_STEP_FRAC, I_TERR_M, I_TERR_RAD, I_WORST_LOOP,
                     O_CLAMP_M, O_DAMP_EPS, O_DAMP_MAX, O_ERR_DAMP, O_LIMIT_GAIN, O_LIMIT_MARGIN, O_LOOP_DAMP_MAX,
                     O_LOOP_TOL, O_MAX_CORRECTIONS, O_MAX_HALVINGS, O_MAX_ITERATIONS, O_MAX_STEP_M,
                     O_MAX_STEP_RAD, O_NULL_GAIN, O_RANK_TOL, O_STALL_RATIO, O_STALL_WINDOW,
                     O_LEAN_SOLVE, O_TARGET_CLIP_M, O_TOL_M, O_TOL_RAD, S_CONVERGED, S_DIVERGED, S_LIMITED,
                     S_MAX_ITER, S_STALLED, V_DQ, V_DQC, V_DQCN, V_DQN, V_FIXED_DQ, V_FREEC, V_FREEF,
                     V_QT, V_Z, V_Z0, inlined, kernel)
from .linalg import priority_solve, priority_solve_levels
from .rows import evaluate, validate


@inlined
def secondary_objective(rb, q, free, home, opts, z):
    """z: the null-space motion back toward home and out of the limit margins, bounded per joint."""
    gain = opts[O_NULL_GAIN]
    margin = opts[O_LIMIT_MARGIN]
    lgain = opts[O_LIMIT_GAIN]
    lo, hi = rb.lo, rb.hi
    for j in range(q.shape[0]):
        z[j] = 0.0
        if free[j]:
            z[j] = gain * (home[j] - q[j])
            span = hi[j] - lo[j]
            if span < 1e300:
                band = margin * span
                if q[j] < lo[j] + band:
                    z[j] += lgain * (lo[j] + band - q[j])
                elif q[j] > hi[j] - band:
                    z[j] -= lgain * (q[j] - hi[j] + band)
            lim = opts[O_MAX_STEP_RAD] if rb.revolute[j] else opts[O_MAX_STEP_M]
            if z[j] > lim:
                z[j] = lim
            elif z[j] < -lim:
                z[j] = -lim


@inlined
def clamp_limits(rb, ws, q, free, opts):
    """The step direction (dq, dqn in ws.vec) with hard limits: joints that would cross a limit
    are clamped onto it and the rest re-solved without them, then the per-joint step bound is
    applied by uniform scaling. Marks ws.hit; returns (number of singular values, any hit)."""
    n = q.shape[0]
    m2 = ws.J2.shape[0]
    J1, v1, J2, v2, v1e, v2e, hit = ws.J1, ws.v1, ws.J2, ws.v2, ws.v1e, ws.v2e, ws.hit
    lo, hi = rb.lo, rb.hi
    freef = ws.vec[V_FREEF]
    fixed_dq = ws.vec[V_FIXED_DQ]
    dq = ws.vec[V_DQ]
    dqn = ws.vec[V_DQN]
    z = ws.vec[V_Z]
    for j in range(n):
        freef[j] = 1.0 if free[j] else 0.0
        hit[j] = False
        fixed_dq[j] = 0.0
    max_step_rad = opts[O_MAX_STEP_RAD]
    max_step_m = opts[O_MAX_STEP_M]
    # Levenberg-Marquardt damping on the error the step aims at (the clamped target rows)
    lam_err2 = 0.0
    if opts[O_ERR_DAMP] > 0.0:
        for i in range(m2):
            lam_err2 += v2[i] * v2[i]
        lam_err2 *= opts[O_ERR_DAMP]
    nsv = 0
    any_hit = False
    for it in range(n + 1):
        minus_fixed(J1, v1, fixed_dq, v1e)
        minus_fixed(J2, v2, fixed_dq, v2e)
        nsv = priority_solve_levels(J1, v1e, J2, v2e, ws.rlev, ws.lm.shape[0], freef, z, opts[O_RANK_TOL],
                                    opts[O_DAMP_EPS], opts[O_LOOP_DAMP_MAX], opts[O_DAMP_MAX], dq, dqn,
                                    ws.sv, lam_err2)
        apply_fixed(dq, dqn, free, freef, fixed_dq)
        # the per-joint step bound first (uniform scaling keeps the direction), then the limits
        scale = step_scale(dq, dqn, rb.revolute, max_step_rad, max_step_m)
        if not clamp_at_limits(q, dq, dqn, scale, free, freef, fixed_dq, hit, lo, hi):
            break
        any_hit = True
    apply_fixed(dq, dqn, free, freef, fixed_dq)
    scale = step_scale(dq, dqn, rb.revolute, max_step_rad, max_step_m)
    for j in range(n):
        dq[j] *= scale
        dqn[j] *= scale
    return nsv, any_hit


@kernel
def grown_level(lm, lm0, floor):
    """The per-level target merits lm against the step start's lm0, compared in priority order:
    the first level that grew (beyond max(lm0, floor)), or -1 when none did before a level that
    clearly fell (that accepts whatever the levels below do; an unchanged level hands over to
    the next one). One level: -1 when its merit did not grow, else 0."""
    for lv in range(lm.shape[0]):
        allowed = max(lm0[lv], floor)
        if lm[lv] > allowed * (1.0 + 1e-12):
            return lv
        if lm[lv] < allowed * (1.0 - 1e-9):
            return -1
    return -1


@inlined
def accept_step(rb, lp, tg, ws, q, free, opts, use_null):
    """Try q + s (dq + dqn), halving s, re-closing loops by Newton corrections, until the loop error
    (first) and the target merits (then, level by level: `grown_level`) do not grow; the trial ends
    in ws.vec[V_QT] and its summary in ws.ev. Returns whether a step was accepted."""
    n = q.shape[0]
    m1 = ws.J1.shape[0]
    ev0, ev = ws.ev0, ws.ev
    lo, hi = rb.lo, rb.hi
    dq = ws.vec[V_DQ]
    dqn = ws.vec[V_DQN]
    qt = ws.vec[V_QT]
    freec = ws.vec[V_FREEC]  # the corrector may move every unlocked joint
    z0 = ws.vec[V_Z0]
    dqc = ws.vec[V_DQC]
    dqcn = ws.vec[V_DQCN]
    for j in range(n):
        freec[j] = 1.0 if free[j] else 0.0
        z0[j] = 0.0
    rank_tol = opts[O_RANK_TOL]
    eps = opts[O_DAMP_EPS]
    lam = opts[O_DAMP_MAX]
    lam1 = opts[O_LOOP_DAMP_MAX]
    loop_allowed = max(ev0[E_LOOP], opts[O_LOOP_TOL])
    small = min(opts[O_TOL_M], opts[O_TOL_RAD])
    floor = 0.25 * small * small  # a merit below this counts as met
    max_corr = int(opts[O_MAX_CORRECTIONS])
    max_halv = int(opts[O_MAX_HALVINGS])
    J0 = ws.J1[:0]  # no second block in the corrections
    v0 = ws.v1[:0]
    with_null = use_null
    nlev = ws.lm.shape[0]
    s = 1.0
    attempts = 0
    while attempts <= max_halv + 1:
        attempts += 1
        for j in range(n):
            qt[j] = q[j] + s * dq[j] + (s * dqn[j] if with_null else 0.0)
        clip(qt, lo, hi)
        evaluate(rb, lp, tg, opts, qt, ws, m1 > 0, bool(False), ev)
        c = 0
        while m1 > 0 and ev[E_LOOP] > loop_allowed and ev[E_LOOP] > 1e-15 and c < max_corr:
            priority_solve(ws.J1, ws.v1, J0, v0, freec, z0, rank_tol, eps, lam1, lam, dqc, dqcn, ws.svc, 0.0)
            for j in range(n):
                qt[j] += dqc[j]
            clip(qt, lo, hi)
            evaluate(rb, lp, tg, opts, qt, ws, bool(True), bool(False), ev)
            c += 1
        bad = grown_level(ws.lm, ws.lm0, floor)
        nc = 0
        while (((with_null and nc == 0) or (nlev > 1 and nc < max_corr))
               and ev[E_LOOP] <= loop_allowed * (1.0 + 1e-12) and bad >= 0):
            # the null-space motion (or a lower level's motion: a pin's view of the dragged
            # target) drifted the targets (second order): a Newton correction of the levels
            # down to the one that grew (the levels below are left out of it); one level: one
            # correction, several: up to max_corrections
            evaluate(rb, lp, tg, opts, qt, ws, bool(True), bool(True), ev)
            priority_solve_levels(ws.J1, ws.v1, ws.J2, ws.v2, ws.rlev, bad + 1, freec, z0, rank_tol,
                                  eps, lam1, lam, dqc, dqcn, ws.svc, 0.0)
            for j in range(n):
                qt[j] += dqc[j]
            clip(qt, lo, hi)
            evaluate(rb, lp, tg, opts, qt, ws, m1 > 0, bool(False), ev)
            bad = grown_level(ws.lm, ws.lm0, floor)
            nc += 1
        finite = True
        for j in range(n):
            if not math.isfinite(qt[j]):
                finite = False
        if (finite and ev[E_LOOP] <= loop_allowed * (1.0 + 1e-12)
                and grown_level(ws.lm, ws.lm0, floor) < 0):
            return True
        if with_null:
            with_null = False
        else:
            s *= 0.5
    return False


@inlined
def step_status(accepted, any_hit, frac, evv, opts):
    """The S_* status of a step from its outcome and its final evaluation summary."""
    loop_tol = opts[O_LOOP_TOL]
    if evv[E_LOOP] <= loop_tol and evv[E_TERR_M] <= opts[O_TOL_M] and evv[E_TERR_RAD] <= opts[O_TOL_RAD]:
        return S_CONVERGED
    if not accepted:
        if evv[E_LOOP] > loop_tol:
            return S_DIVERGED
        return S_LIMITED if any_hit else S_STALLED
    if any_hit:
        return S_LIMITED
    if frac == 0.0:  # accepted, but nothing can move: no progress possible
        return S_DIVERGED if evv[E_LOOP] > loop_tol else S_STALLED
    return S_MAX_ITER


@inlined
def one_step(rb, lp, tg, ws, q_in, free, home, opts, use_null):
    """One bounded, never-worse step from q_in (validated) into ws.q_out, ws.info, ws.sv, ws.hit."""
    info = ws.info
    n = q_in.shape[0]
    q = ws.q
    for j in range(n):
        q[j] = q_in[j]
    clip(q, rb.lo, rb.hi)
    sync_mimic(rb, q)
    evaluate(rb, lp, tg, opts, q, ws, bool(True), bool(True), ws.ev0)
    for lv in range(ws.lm.shape[0]):
        ws.lm0[lv] = ws.lm[lv]
    if use_null:
        secondary_objective(rb, q, free, home, opts, ws.vec[V_Z])
    else:
        ws.vec[V_Z][:] = 0.0
    nsv, any_hit = clamp_limits(rb, ws, q, free, opts)
    accepted = accept_step(rb, lp, tg, ws, q, free, opts, use_null)
    q_out = ws.q_out
    frac = 0.0
    if accepted:
        qt = ws.vec[V_QT]
        for j in range(n):
            q_out[j] = qt[j]
            bound = opts[O_MAX_STEP_RAD] if rb.revolute[j] else opts[O_MAX_STEP_M]
            f = abs(qt[j] - q[j]) / bound
            if f > frac:
                frac = f
        evv = ws.ev
    else:
        for j in range(n):
            q_out[j] = q[j]
        evv = ws.ev0
    sync_mimic(rb, q_out)
    info[I_STATUS] = step_status(accepted, any_hit, frac, evv, opts)
    info[I_LOOP_ERR] = evv[E_LOOP]
    info[I_TERR_M] = evv[E_TERR_M]
    info[I_TERR_RAD] = evv[E_TERR_RAD]
    info[I_NSV] = nsv
    info[I_MERIT] = evv[E_MERIT]
    info[I_ITER] = 1
    info[I_ACCEPTED] = 1.0 if accepted else 0.0
    info[I_LOOP_ERR_M] = evv[E_LOOP_M]
    info[I_LOOP_ERR_RAD] = evv[E_LOOP_RAD]
    info[I_WORST_LOOP] = evv[E_WORST_LOOP]
    info[I_STEP_FRAC] = frac


@kernel
def step_kernel(rb, lp, tg, ws, q_in, free, home, opts, use_null, iterate):
    """iterate False: one bounded, never-worse step from q_in (see `Solver.step`) into ws.q_out,
    ws.info, ws.sv, ws.hit. iterate True: the solve, steps from q_in until converged, stuck
    (stalled / limited / diverged) or out of iterations; results in ws like a step (hit: any
    joint clamped in any step). The stall test: merit (loop error, then target error norm)
    improved by less than the stall ratio over the stall window, while not moving at (near) full
    speed. q_in and the targets are validated first (info[I_BAD_Q] / info[I_BAD_TARGET] != 0:
    nothing else is done).

    One compiled function for the step and the solve, the step compiled into it once: numba
    finalises every kernel with all it calls linked in (LLVM optimisation and machine code), so
    a solve kernel calling a step kernel would cost the step's whole call tree twice. The
    one-level solve is a kernel of its own (`lean_solve`), which `Solver.solve` calls instead
    where it applies."""
    if not validate(tg, ws, q_in, opts):
        return
    n = q_in.shape[0]
    info = ws.info
    q = q_in
    max_it = 1
    if iterate:  # the solve's own state (none for a step: a step allocates nothing)
        q = q_in.copy()
        clip(q, rb.lo, rb.hi)
        max_it = int(opts[O_MAX_ITERATIONS])
        window = max(int(opts[O_STALL_WINDOW]), 1)
        ratio = opts[O_STALL_RATIO]
        loop_tol = opts[O_LOOP_TOL]
        hist_l = np.zeros(max_it + 1)
        hist_t = np.zeros(max_it + 1)
        hist_s = np.zeros(max_it + 1)
        hit_any = np.zeros(n, dtype=np.bool_)
    status = S_MAX_ITER
    it = 0
    while it < max_it:
        one_step(rb, lp, tg, ws, q, free, home, opts, use_null)
        if not iterate:
            return
        it += 1
        for j in range(n):
            q[j] = ws.q_out[j]
            if ws.hit[j]:
                hit_any[j] = True
        st = int(info[I_STATUS])
        hist_l[it] = info[I_LOOP_ERR]
        hist_t[it] = info[I_MERIT]
        hist_s[it] = info[I_STEP_FRAC]
        if st == S_CONVERGED:
            status = st
            break
        if info[I_ACCEPTED] == 0.0 or st == S_STALLED or st == S_DIVERGED:
            status = st
            break
        if it > window:
            lo_old = hist_l[it - window]
            t_old = hist_t[it - window]
            # stuck: the error norm fell by less than (1 - ratio) of itself (or of the error
            # clamp, for far targets) over the window
            if hist_l[it] > loop_tol:
                stuck = lo_old - hist_l[it] < (1.0 - ratio) * min(lo_old, opts[O_CLAMP_M])
            else:
                e_old = math.sqrt(t_old)
                stuck = e_old - math.sqrt(hist_t[it]) < (1.0 - ratio) * min(e_old, opts[O_CLAMP_M])
            if stuck:  # not stuck while still moving at (near) full speed
                moving = 0.0
                for k in range(it - window + 1, it + 1):
                    moving = max(moving, hist_s[k])
                if moving > 0.5:
                    stuck = False
            if stuck:
                if hist_l[it] > loop_tol:
                    status = S_DIVERGED
                elif st == S_LIMITED:
                    status = S_LIMITED
                else:
                    status = S_STALLED
                break
    for j in range(n):
        ws.q_out[j] = q[j]
        ws.hit[j] = hit_any[j]
    info[I_STATUS] = status
    info[I_ITER] = it
