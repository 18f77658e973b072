"""The kernels' data contract: the robot, loop, target and workspace bundles, option/info indices, row counts."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _cache

CACHE_DIR = _cache.configure()  # before numba compiles or loads anything

try:  # numba is a dependency; this fallback only keeps the package importable without it
    from numba import njit as _numba_njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False
    _numba_njit = None


def kernel(f):
    """Compile `f` with numba (cached on disk in CACHE_DIR when there is one); `f.py_func` stays
    the plain-Python function."""
    if _numba_njit is None:  # pragma: no cover
        f.py_func = f
        return f
    return _numba_njit(cache=CACHE_DIR is not None)(f)


def inlined(f):
    """`kernel`, compiled into each kernel that calls it (numba `inline="always"`, at numba's IR
    level) rather than on its own: for a kernel with one call site. numba finalizes every kernel
    it compiles (LLVM optimisation and machine code of it and of everything it calls), then does
    that again in each caller: a kernel compiled into its caller skips its own round."""
    if _numba_njit is None:  # pragma: no cover
        f.py_func = f
        return f
    return _numba_njit(cache=CACHE_DIR is not None, inline="always")(f)


class RobotArrays(NamedTuple):
    """A robot as flat arrays, N nodes in tree order (parent index < index), n joint columns.

    parent[N]  int64, -1 for the base (index 0)
    C[N,3,4]   constant part Rz(gamma) Tz(epsilon) Rx(alpha) Tx(d) (3x4 affine); for fixed
               nodes the whole transform (theta and r included)
    jtype[N]   JOINT_FIXED, JOINT_REVOLUTE, JOINT_PRISMATIC
    qidx[N]    column of q driving the node's joint (a mimic joint: its master's), -1 if fixed
    qmul[N], qoff[N]  joint value = qmul * q[qidx] + qoff (1, 0 unless the joint is a mimic)
    th0[N], r0[N]     the non-variable theta (prismatic) and r (revolute)
    lo[n], hi[n]      joint limits (+-inf when unlimited; a master's include its mimics' limits)
    revolute[n]       bool per column: revolute (True) or prismatic
    mimic_of[n]       column of the master of a mimic column, -1 for a free column
    mimic_mul[n], mimic_off[n]  q[c] = mimic_mul * q[mimic_of] + mimic_off for a mimic column
    """

    parent: np.ndarray
    C: np.ndarray
    jtype: np.ndarray
    qidx: np.ndarray
    qmul: np.ndarray
    qoff: np.ndarray
    th0: np.ndarray
    r0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    revolute: np.ndarray
    mimic_of: np.ndarray
    mimic_mul: np.ndarray
    mimic_off: np.ndarray


class LoopArrays(NamedTuple):
    """Cut loops: node indices a[L], b[L] and kind[L] (LOOP_RIGID, LOOP_REVOLUTE, LOOP_SPHERICAL)."""

    a: np.ndarray
    b: np.ndarray
    kind: np.ndarray


class TargetArrays(NamedTuple):
    """Targets: node index node[K], pose[K,4,4] (base frame), translation dof nt[K], rotation dof
    nr[K] (3 full, 2 z axis pointing, 1 about the target z, 0 none), priority level[K] (0 first;
    the levels in use are 0..NL-1 without gaps: level l moves only in the null space of the loops
    and of every level below l)."""

    node: np.ndarray
    pose: np.ndarray
    nt: np.ndarray
    nr: np.ndarray
    level: np.ndarray


class Workspace(NamedTuple):
    """Every buffer one step needs, allocated once per (robot, loop and target layout) and reused;
    q_out, info, sv, hit are the step's outputs."""

    T: np.ndarray  # (N,3,4) poses
    J1: np.ndarray  # (m1,n) loop rows
    v1: np.ndarray
    J2: np.ndarray  # (m2,n) target rows
    v2: np.ndarray
    lerr: np.ndarray  # (L,2)
    terr: np.ndarray  # (K,3)
    Ja: np.ndarray  # (6,n) node Jacobians
    Jb: np.ndarray
    ev0: np.ndarray  # (N_EVAL,) evaluation summaries
    ev: np.ndarray
    vec: np.ndarray  # (N_VEC, n) joint-sized scratch vectors
    v1e: np.ndarray
    v2e: np.ndarray
    svc: np.ndarray
    q: np.ndarray  # (n,) the step's start (clipped copy of the caller's q)
    q_out: np.ndarray
    info: np.ndarray
    sv: np.ndarray
    hit: np.ndarray
    rlev: np.ndarray  # (m2,) int64 priority level of each target row (fixed by the layout)
    lm: np.ndarray  # (NL,) target merit per level of the latest `evaluate`
    lm0: np.ndarray  # (NL,) the same at the step's start (accept_step's reference)


# ---- constant arguments of kernels called by kernels ------------------------------------------
# numba types a constant argument (`True`, `1`, a module-level name) as a literal of its own and
# compiles the callee once more for it. A kernel calling a kernel passes `bool(True)`, `int(1)`:
# typed bool, int64, as the callee's other callers pass, so each callee compiles once.

# ---- joint and loop codes -------------------------------------------------------------------
JOINT_FIXED = 0
JOINT_REVOLUTE = 1
JOINT_PRISMATIC = 2
JOINT_CODES = {"fixed": JOINT_FIXED, "revolute": JOINT_REVOLUTE, "prismatic": JOINT_PRISMATIC}

LOOP_RIGID = 0
LOOP_REVOLUTE = 1
LOOP_SPHERICAL = 2
LOOP_KIND_CODES = {"rigid": LOOP_RIGID, "revolute": LOOP_REVOLUTE, "spherical": LOOP_SPHERICAL}
#: constraint rows per loop kind, indexed by the kind code (the one definition)
LOOP_ROWS = (6, 5, 3)
LOOP_ROW_COUNT = {name: LOOP_ROWS[code] for name, code in LOOP_KIND_CODES.items()}

# ---- option vector layout (float64 array `opts`) ---------------------------------------------
O_MAX_STEP_RAD = 0
O_MAX_STEP_M = 1
O_TOL_M = 2
O_TOL_RAD = 3
O_LOOP_TOL = 4
O_CLAMP_M = 5
O_CLAMP_RAD = 6
O_RANK_TOL = 7
O_DAMP_EPS = 8
O_DAMP_MAX = 9
O_LOOP_DAMP_MAX = 10
O_NULL_GAIN = 11
O_LIMIT_MARGIN = 12
O_STALL_RATIO = 13
O_MAX_HALVINGS = 14
O_MAX_CORRECTIONS = 15
O_MAX_ITERATIONS = 16
O_STALL_WINDOW = 17
O_TARGET_CLIP_M = 18
O_LIMIT_GAIN = 19
O_ERR_DAMP = 20  # lambda^2 per unit of the squared (clamped) target error norm, see priority_solve
O_LEAN_SOLVE = 21  # 1: `solve` on one level without loops takes the normal equations (lean.py)
N_OPTS = 22

# ---- info vector layout (float64 array `info`) -----------------------------------------------
I_STATUS = 0
I_LOOP_ERR = 1
I_TERR_M = 2
I_TERR_RAD = 3
I_NSV = 4
I_MERIT = 5
I_ITER = 6
I_ACCEPTED = 7
I_LOOP_ERR_M = 8
I_LOOP_ERR_RAD = 9
I_WORST_LOOP = 10
I_STEP_FRAC = 11
I_BAD_TARGET = 12  # sanitize code: 0 fine, t+1 NaN in target t, -(t+1) degenerate rotation
I_BAD_Q = 13  # 1 when the start q has a NaN or inf entry (nothing else is done)
N_INFO = 14

# ---- evaluation summary layout (`evaluate`'s out vector) -------------------------------------
E_LOOP = 0  # worst loop error, max of m and rad
E_TERR_M = 1
E_TERR_RAD = 2
E_MERIT = 3  # sum of squares of the target errors
E_LOOP_M = 4
E_LOOP_RAD = 5
E_WORST_LOOP = 6
N_EVAL = 7

# ---- joint-sized scratch rows of Workspace.vec -----------------------------------------------
V_Z, V_FREEF, V_FIXED_DQ, V_DQ, V_DQN, V_QT, V_FREEC, V_Z0, V_DQC, V_DQCN = range(10)
N_VEC = 10

S_CONVERGED = 0
S_STALLED = 1
S_LIMITED = 2
S_DIVERGED = 3
S_MAX_ITER = 4
STATUS_NAMES = ("converged", "stalled", "limited", "diverged", "max_iterations")


def loop_row_count(kinds) -> int:
    """Rows of the loop block for loop kind codes `kinds`."""
    return sum(LOOP_ROWS[int(k)] for k in kinds)


def target_row_count(nt, nr) -> int:
    """Rows of the target block for per-target translation / rotation dof."""
    return int(np.sum(nt)) + int(np.sum(nr))


def level_count(level) -> int:
    """Priority levels in use (1 without targets: the merit arrays are never empty)."""
    return int(np.max(level)) + 1 if len(level) else 1


def row_levels(targets: TargetArrays) -> np.ndarray:
    """The priority level of every target row, in `target_rows`' order."""
    dof = np.asarray(targets.nt, dtype=np.int64) + np.asarray(targets.nr, dtype=np.int64)
    return np.repeat(np.asarray(targets.level, dtype=np.int64), dof)


def make_workspace(N: int, n: int, loops: LoopArrays, targets: TargetArrays) -> Workspace:
    """Buffers for one step of a robot with N nodes, n columns, these loops and targets."""
    m1 = loop_row_count(loops.kind)
    m2 = target_row_count(targets.nt, targets.nr)
    L, K = loops.a.shape[0], targets.node.shape[0]
    rlev = row_levels(targets)
    NL = level_count(targets.level)
    # singular values: each level's block has min(rows, n) of them
    nsv = sum(min(int(np.sum(rlev == lv)), n) for lv in range(NL)) if m2 else 0
    return Workspace(
        np.empty((N, 3, 4)), np.zeros((m1, n)), np.zeros(m1), np.zeros((m2, n)), np.zeros(m2),
        np.zeros((L, 2)), np.zeros((K, 3)), np.zeros((6, n)), np.zeros((6, n)),
        np.zeros(N_EVAL), np.zeros(N_EVAL), np.zeros((N_VEC, n)), np.zeros(m1), np.zeros(m2),
        np.zeros(max(min(m1, n), 1) + max(nsv, 1)),
        np.zeros(n), np.zeros(n), np.zeros(N_INFO), np.zeros(max(nsv, 1)),
        np.zeros(n, dtype=np.bool_), rlev, np.zeros(NL), np.zeros(NL))
