"""Compiled constraint rows: rotation errors, target validation, loop-closure and target rows, their evaluation."""

from __future__ import annotations

import math

import numpy as np

from .fk import fk, node_jacobian
from .layout import (E_LOOP, E_LOOP_M, E_LOOP_RAD, E_MERIT, E_TERR_M, E_TERR_RAD, E_WORST_LOOP,
                     I_BAD_Q, I_BAD_TARGET, LOOP_REVOLUTE, LOOP_RIGID, LOOP_ROWS, O_CLAMP_M, O_CLAMP_RAD,
                     O_TARGET_CLIP_M, inlined, kernel)
from .linalg import small_svd


@kernel
def _log_rel_t(Ra, Rb):
    """Rotation vector (w0, w1, w2), base frame, of Rb Ra^T: the rotation taking frame a's axes to
    b's. Scalars only (no temporary arrays: this runs several times per solver iteration)."""
    m00 = Rb[0, 0] * Ra[0, 0] + Rb[0, 1] * Ra[0, 1] + Rb[0, 2] * Ra[0, 2]
    m01 = Rb[0, 0] * Ra[1, 0] + Rb[0, 1] * Ra[1, 1] + Rb[0, 2] * Ra[1, 2]
    m02 = Rb[0, 0] * Ra[2, 0] + Rb[0, 1] * Ra[2, 1] + Rb[0, 2] * Ra[2, 2]
    m10 = Rb[1, 0] * Ra[0, 0] + Rb[1, 1] * Ra[0, 1] + Rb[1, 2] * Ra[0, 2]
    m11 = Rb[1, 0] * Ra[1, 0] + Rb[1, 1] * Ra[1, 1] + Rb[1, 2] * Ra[1, 2]
    m12 = Rb[1, 0] * Ra[2, 0] + Rb[1, 1] * Ra[2, 1] + Rb[1, 2] * Ra[2, 2]
    m20 = Rb[2, 0] * Ra[0, 0] + Rb[2, 1] * Ra[0, 1] + Rb[2, 2] * Ra[0, 2]
    m21 = Rb[2, 0] * Ra[1, 0] + Rb[2, 1] * Ra[1, 1] + Rb[2, 2] * Ra[1, 2]
    m22 = Rb[2, 0] * Ra[2, 0] + Rb[2, 1] * Ra[2, 1] + Rb[2, 2] * Ra[2, 2]
    wx = m21 - m12
    wy = m02 - m20
    wz = m10 - m01
    s = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz)
    c = 0.5 * (m00 + m11 + m22 - 1.0)
    ang = math.atan2(s, c)
    if s > 1e-6:
        f = ang / (2.0 * s)
        return wx * f, wy * f, wz * f
    if c > 0:
        return 0.5 * wx, 0.5 * wy, 0.5 * wz
    # near pi: the axis from the largest diagonal entry's column of (M + I) / 2
    if m00 >= m11 and m00 >= m22:
        bv = 0.5 * (m00 + 1.0)
        ax, ay, az = bv, 0.5 * m10, 0.5 * m20
    elif m11 >= m22:
        bv = 0.5 * (m11 + 1.0)
        ax, ay, az = 0.5 * m01, bv, 0.5 * m21
    else:
        bv = 0.5 * (m22 + 1.0)
        ax, ay, az = 0.5 * m02, 0.5 * m12, bv
    den = math.sqrt(max(bv, 1e-300))
    ax /= den
    ay /= den
    az /= den
    nn = math.sqrt(ax * ax + ay * ay + az * az)
    ax /= nn
    ay /= nn
    az /= nn
    if ax * wx + ay * wy + az * wz < 0:
        ax = -ax
        ay = -ay
        az = -az
    return ax * ang, ay * ang, az * ang


@kernel
def _log_rel(Ra, Rb, w):
    """Rotation vector w (base frame) of Rb Ra^T, i.e. the rotation taking frame a's axes to b's."""
    w[0], w[1], w[2] = _log_rel_t(Ra, Rb)


@kernel
def _axis_err_t(za, zb):
    """Rotation vector (w0, w1, w2) turning unit vector za onto zb (shortest arc)."""
    cx = za[1] * zb[2] - za[2] * zb[1]
    cy = za[2] * zb[0] - za[0] * zb[2]
    cz = za[0] * zb[1] - za[1] * zb[0]
    s = math.sqrt(cx * cx + cy * cy + cz * cz)
    c = za[0] * zb[0] + za[1] * zb[1] + za[2] * zb[2]
    ang = math.atan2(s, c)
    if s > 1e-12:
        f = ang / s
        return cx * f, cy * f, cz * f
    if c > 0:
        return cx, cy, cz
    # opposite axes: angle pi about za x (1, 0, 0), or za x (0, 1, 0) when za is along x
    px = 0.0
    py = za[2]
    pz = -za[1]
    if py * py + pz * pz < 1e-12:
        px = -za[2]
        py = 0.0
        pz = za[0]
    nn = math.sqrt(px * px + py * py + pz * pz)
    return px / nn * math.pi, py / nn * math.pi, pz / nn * math.pi


@kernel
def _axis_err(za, zb, w):
    """Rotation vector w turning unit vector za onto zb (shortest arc)."""
    w[0], w[1], w[2] = _axis_err_t(za, zb)


@inlined
def _product3(A, B, out):
    """out = A B for 3 x 3 matrices; returns det(out)."""
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += A[a, c] * B[c, b]
            out[a, b] = acc
    return (out[0, 0] * (out[1, 1] * out[2, 2] - out[1, 2] * out[2, 1])
            - out[0, 1] * (out[1, 0] * out[2, 2] - out[1, 2] * out[2, 0])
            + out[0, 2] * (out[1, 0] * out[2, 1] - out[1, 1] * out[2, 0]))


@kernel
def sanitize_targets(tp, clip_m):
    """Validate target poses in place: 0 if fine, t+1 if target t has NaN, -(t+1) if its rotation is
    not finite / degenerate. Re-orthonormalises a rotation off by more than 1e-9, clips positions
    to +-clip_m and resets the last row."""
    for t in range(tp.shape[0]):
        for a in range(4):
            for b in range(4):
                if math.isnan(tp[t, a, b]):
                    return t + 1
        bad = False
        for a in range(3):
            for b in range(3):
                if not math.isfinite(tp[t, a, b]):
                    bad = True
        if bad:
            return -(t + 1)
        dev = 0.0
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for r in range(3):
                    acc += tp[t, r, a] * tp[t, r, b]
                if a == b:
                    acc -= 1.0
                dev = max(dev, abs(acc))
        R = tp[t, :3, :3]
        det = (R[0, 0] * (R[1, 1] * R[2, 2] - R[1, 2] * R[2, 1])
               - R[0, 1] * (R[1, 0] * R[2, 2] - R[1, 2] * R[2, 0])
               + R[0, 2] * (R[1, 0] * R[2, 1] - R[1, 1] * R[2, 0]))
        if dev > 1e-9 or det < 0:
            # the closest rotation (polar factor U V^T, det +1) by the small Jacobi SVD (LAPACK's
            # would compile numba's svd and matrix product for a 3 x 3)
            M = np.empty((3, 3))
            big = 0.0
            for a in range(3):
                for b in range(3):
                    M[a, b] = R[a, b]
                    big = max(big, abs(R[a, b]))
            if big == 0.0:
                return -(t + 1)
            U, s, Vt = small_svd(M)
            Q = np.empty((3, 3))
            if _product3(U, Vt, Q) < 0:  # a reflection: flip the smallest singular direction
                for r in range(3):
                    U[r, 2] = -U[r, 2]
                _product3(U, Vt, Q)
            for a in range(3):
                for b in range(3):
                    tp[t, a, b] = Q[a, b]
        for a in range(3):
            v = tp[t, a, 3]
            if v > clip_m:
                tp[t, a, 3] = clip_m
            elif v < -clip_m:
                tp[t, a, 3] = -clip_m
        tp[t, 3, 0] = 0.0
        tp[t, 3, 1] = 0.0
        tp[t, 3, 2] = 0.0
        tp[t, 3, 3] = 1.0
    return 0


@kernel
def count_rows(lp, tg):
    """(loop rows, target rows) of these loops and targets (LOOP_ROWS per kind, dof per target)."""
    m1 = 0
    for i in range(lp.kind.shape[0]):
        m1 += LOOP_ROWS[lp.kind[i]]
    m2 = 0
    for i in range(tg.nt.shape[0]):
        m2 += tg.nt[i] + tg.nr[i]
    return m1, m2


@kernel
def loop_rows(rb, T, lp, want_jac, J1, v1, lerr, Ja, Jb):
    """Loop rows: J1 dq = v1 closes the loops to first order (v1 = -residual).

    lerr[L,2] gets each loop's position (m) and rotation (rad) error.
    """
    row = 0
    n = J1.shape[1]
    for l in range(lp.a.shape[0]):
        a = lp.a[l]
        b = lp.b[l]
        kind = lp.kind[l]
        ex = T[b, 0, 3] - T[a, 0, 3]
        ey = T[b, 1, 3] - T[a, 1, 3]
        ez = T[b, 2, 3] - T[a, 2, 3]
        lerr[l, 0] = math.sqrt(ex * ex + ey * ey + ez * ez)
        v1[row] = -ex
        v1[row + 1] = -ey
        v1[row + 2] = -ez
        if want_jac:
            node_jacobian(rb, T, a, Ja)
            node_jacobian(rb, T, b, Jb)
            for r in range(3):
                for c in range(n):
                    J1[row + r, c] = Jb[r, c] - Ja[r, c]
        if kind == LOOP_RIGID:
            w0, w1, w2 = _log_rel_t(T[a], T[b])
            lerr[l, 1] = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            v1[row + 3] = -w0
            v1[row + 4] = -w1
            v1[row + 5] = -w2
            for r in range(3):
                if want_jac:
                    for c in range(n):
                        J1[row + 3 + r, c] = Jb[3 + r, c] - Ja[3 + r, c]
            row += 6
        elif kind == LOOP_REVOLUTE:
            w0, w1, w2 = _axis_err_t(T[a, :, 2], T[b, :, 2])
            lerr[l, 1] = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
            for k in range(2):  # components along x_a and y_a
                v1[row + 3 + k] = -(T[a, 0, k] * w0 + T[a, 1, k] * w1 + T[a, 2, k] * w2)
                if want_jac:
                    for c in range(n):
                        J1[row + 3 + k, c] = (T[a, 0, k] * (Jb[3, c] - Ja[3, c])
                                              + T[a, 1, k] * (Jb[4, c] - Ja[4, c])
                                              + T[a, 2, k] * (Jb[5, c] - Ja[5, c]))
            row += 5
        else:
            lerr[l, 1] = 0.0
            row += 3


@kernel
def target_rows(rb, T, tg, clamp_m, clamp_rad, want_jac, J2, v2, terr, Jn):
    """Target rows: J2 dq = v2 moves the targeted nodes toward their targets.

    Rows are expressed in the target frame and only the declared dof are kept (the first
    `tnt` translation axes of the target frame; rotation 3 = full, 2 = z axis pointing, 1 =
    about the target z). v2 is the error clamped to clamp_m / clamp_rad; terr[K,3] gets the
    unclamped position error (m), rotation error (rad) and sum of squares.
    """
    row = 0
    ti, tp, tnt, tnr = tg.node, tg.pose, tg.nt, tg.nr
    n = J2.shape[1]
    for t in range(ti.shape[0]):
        k = ti[t]
        nt = tnt[t]
        nr = tnr[t]
        if want_jac:
            node_jacobian(rb, T, k, Jn)
        # translation, target frame components
        ex = tp[t, 0, 3] - T[k, 0, 3]
        ey = tp[t, 1, 3] - T[k, 1, 3]
        ez = tp[t, 2, 3] - T[k, 2, 3]
        ss = 0.0
        for r in range(nt):
            er = tp[t, 0, r] * ex + tp[t, 1, r] * ey + tp[t, 2, r] * ez
            ss += er * er
        en = math.sqrt(ss)
        terr[t, 0] = en
        f = 1.0
        if en > clamp_m:
            f = clamp_m / en
        for r in range(nt):
            v2[row + r] = (tp[t, 0, r] * ex + tp[t, 1, r] * ey + tp[t, 2, r] * ez) * f
            if want_jac:
                for c in range(n):
                    J2[row + r, c] = tp[t, 0, r] * Jn[0, c] + tp[t, 1, r] * Jn[1, c] + tp[t, 2, r] * Jn[2, c]
        row += nt
        # rotation: w in the base frame, rows along the target frame's axes axes0 .. axes0 + nr - 1
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        axes0 = 0
        if nr == 3 or nr == 1:
            w0, w1, w2 = _log_rel_t(T[k], tp[t])
            if nr == 1:
                axes0 = 2
        elif nr == 2:
            w0, w1, w2 = _axis_err_t(T[k, :, 2], tp[t, :3, 2])
        rr = 0.0
        for r in range(nr):
            ax = axes0 + r
            er = tp[t, 0, ax] * w0 + tp[t, 1, ax] * w1 + tp[t, 2, ax] * w2
            rr += er * er
        ea = math.sqrt(rr)
        terr[t, 1] = ea
        terr[t, 2] = ss + rr
        f = 1.0
        if ea > clamp_rad:
            f = clamp_rad / ea
        for r in range(nr):
            ax = axes0 + r
            v2[row + r] = (tp[t, 0, ax] * w0 + tp[t, 1, ax] * w1 + tp[t, 2, ax] * w2) * f
            if want_jac:
                for c in range(n):
                    J2[row + r, c] = (tp[t, 0, ax] * Jn[3, c] + tp[t, 1, ax] * Jn[4, c]
                                      + tp[t, 2, ax] * Jn[5, c])
        row += nr


@kernel
def evaluate(rb, lp, tg, opts, q, ws, want_loop_jac, want_target_jac, out):
    """FK at q then the rows into the workspace ws; out (N_EVAL) gets the E_* summary: worst loop
    error (max of m and rad), worst target error m and rad, merit (sum of squares of target
    errors), worst loop m and rad, index of the worst loop; ws.lm gets the merit of each target
    priority level."""
    T, lerr, terr = ws.T, ws.lerr, ws.terr
    fk(rb, q, T)
    loop_rows(rb, T, lp, want_loop_jac, ws.J1, ws.v1, lerr, ws.Ja, ws.Jb)
    target_rows(rb, T, tg, opts[O_CLAMP_M], opts[O_CLAMP_RAD], want_target_jac, ws.J2, ws.v2,
                terr, ws.Ja)
    lw = 0.0
    lwm = 0.0
    lwr = 0.0
    worst = -1.0
    for l in range(lp.a.shape[0]):
        if lerr[l, 0] > lwm:
            lwm = lerr[l, 0]
        if lerr[l, 1] > lwr:
            lwr = lerr[l, 1]
        m = max(lerr[l, 0], lerr[l, 1])
        if m > lw or worst < 0:
            lw = max(m, lw)
            worst = l
    tm = 0.0
    tr = 0.0
    merit = 0.0
    lm = ws.lm
    for lv in range(lm.shape[0]):
        lm[lv] = 0.0
    for t in range(tg.node.shape[0]):
        if terr[t, 0] > tm:
            tm = terr[t, 0]
        if terr[t, 1] > tr:
            tr = terr[t, 1]
        merit += terr[t, 2]
        lm[tg.level[t]] += terr[t, 2]
    out[E_LOOP] = lw
    out[E_TERR_M] = tm
    out[E_TERR_RAD] = tr
    out[E_MERIT] = merit
    out[E_LOOP_M] = lwm
    out[E_LOOP_RAD] = lwr
    out[E_WORST_LOOP] = worst


@inlined
def validate(tg, ws, q_in, opts):
    """Check q_in (info[I_BAD_Q] = 1 on NaN / inf) and sanitize the targets in place
    (info[I_BAD_TARGET] = the `sanitize_targets` code); True when both are fine."""
    info = ws.info
    info[I_BAD_Q] = 0.0
    for j in range(q_in.shape[0]):
        if not math.isfinite(q_in[j]):
            info[I_BAD_Q] = 1.0
            return False
    bad = sanitize_targets(tg.pose, opts[O_TARGET_CLIP_M])
    info[I_BAD_TARGET] = bad
    return bad == 0
