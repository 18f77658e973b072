"""The inverse-kinematics solver: task-priority, SVD-based damped least squares.

    solver = Solver(kin)
    res = solver.solve(q0, targets={7: pose_4x4, 9: (x, y, z), 5: Target(pose, 3, 0)}, locked={11: 0.3})
    res = solver.step(q, targets, locked)   # one real-time tick: bounded motion, never worse
    solver = Solver(kin, limits=[limit])    # inequalities kept on every step (`limits.Limit`)

Each step stacks rows by priority:
1. loop closures (a mechanism never comes apart),
2. locked joints (held exactly: removed from the variables),
3. targets (full pose or only the declared dof; several at once), level by level: a target with
   `Target(..., priority=p)` moves only in the null space of every target with a smaller p
   (pins first, the dragged target in what is left; all on one level by default),
4. a secondary objective in the remaining null space (back toward home, away from limits).
Lower priorities act in the null space of higher ones. Singular values are damped one by one,
damping growing as a singular value falls below `singular_threshold` (Maciejewski & Klein):
one arm's singular direction never damps another's. Joint limits are hard (clamp and re-solve
without the clamped joints); each step bounds per-joint motion and is rejected (then halved)
if it makes the loop error, then the target error (level by level), grow. Loops are re-closed after each step by
a few Newton corrections.

`solve` on one priority level without loops or secondary objective (every serial arm's and tree's
default) takes the same damped least squares on the normal equations instead of an SVD per
iteration (`kernels/lean.py`, `solve_normal_equations`), with Levenberg-Marquardt damping on the
error (`solve_error_damping`).

Limits (`limits.Limit`: collision avoidance is one, `collision.limit.CollisionLimit`) are given
to the solver, never built by it: `step` and `solve` with `avoid` hand each plain step to them
(`_limited_step`); with no limit the solver is the plain one.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import replace
from typing import Iterable

import numpy as np

from . import kernels
from .constraints import (_EYE4, Target, check_priority, pack_loops, priority_ranks,
                          raise_bad_target, target_entry)
from .kernels import layout
from .kernels.layout import TargetArrays
from .limits import Limit
from .results import _NO_ROUTES, _OWN, SolveResult, SolverOptions  # noqa: F401  (SolverOptions, SolveResult: the solver's names)
from .tree import Kinematics

__all__ = ["Solver", "SolverOptions", "SolveResult"]


class Solver:
    """Inverse kinematics for one `Kinematics` (serial, tree or closed-loop)."""

    def __init__(self, kin: Kinematics, options: SolverOptions | None = None, limits: Iterable[Limit] = (),
                 **overrides):
        """overrides: options by name, the solver's own (`SolverOptions`) or its limits'."""
        self.kin = kin
        self.options = replace(options or SolverOptions(), **{k: v for k, v in overrides.items() if k in _OWN})
        self._limits: tuple = ()
        self._no_reports: dict = {}  # {limit name: None}: a result's reports before any limit applies
        for limit in limits:
            self.add_limit(limit)
        routed = self.options.__dict__.get("_routes", _NO_ROUTES)
        for k, v in overrides.items():
            if k not in _OWN:
                if k not in routed:
                    raise TypeError(f"unknown solver option {k!r}")
                setattr(self.options, k, v)
        self.loops = pack_loops(kin)
        self._opts_cache: dict = {}
        self._home = None
        self._free_all = ~kin.mimic_columns  # mimic joints follow their masters: never free
        self._free_f = self._free_all.astype(float)
        self._names = layout.STATUS_NAMES
        # `step` reuses its packed target arrays and its workspace while the target layout
        # (nodes, dof, kind) stays the same (a drag: one new pose per tick); one caller at a
        # time, others pack afresh (the arrays are written in place).
        self._pack_lock = threading.Lock()
        self._pack_key: tuple | None = None
        self._pack: tuple[TargetArrays, layout.Workspace] | None = None
        self._last_step: tuple | None = None  # (q, targets, locked) of the latest step, for rehearse()
        self._mimic = bool(kin.mimic)
        self._lo, self._hi = kin.arrays.lo, kin.arrays.hi

    # ------------------------------------------------------------------ limits
    @property
    def limits(self) -> tuple:
        """The limits given to the solver, in the order they project a step."""
        return self._limits

    def add_limit(self, limit: Limit) -> Limit:
        """Keep `limit` on the steps from now on (after the others); its options are read and set
        through `options` by name. Returns it."""
        name = limit.name
        if not isinstance(name, str) or not name.isidentifier():
            raise ValueError(f"a limit's name must be an identifier, not {name!r}")
        if self.limit(name) is not None:
            raise ValueError(f"the solver already has a limit named {name!r}")
        if hasattr(SolveResult, name):
            raise ValueError(f"limit name {name!r} is already a SolveResult attribute")
        self.options._route(limit.options)
        self._limits = (*self._limits, limit)
        self._no_reports = {**self._no_reports, name: None}
        return limit

    def limit(self, name: str):
        """The limit of that name, None when the solver has none."""
        for limit in self._limits:
            if limit.name == name:
                return limit
        return None

    def _applied(self, avoid) -> tuple:
        """The limits a step applies: avoid None those active by default, True all, False none."""
        limits = self._limits
        if not limits:
            return limits
        if avoid is None:
            if len(limits) == 1:  # the app's solvers (the collision limit): no generator per step
                return limits if limits[0].active(self) else ()
            return tuple(limit for limit in limits if limit.active(self))
        return limits if avoid else ()

    def _clip(self, q: np.ndarray) -> np.ndarray:
        """q within the joint limits (mimic joints from their masters): `Kinematics.clip`, cheaper."""
        if self._mimic:
            return np.ascontiguousarray(self.kin.clip(q))
        return np.minimum(np.maximum(q, self._lo), self._hi)

    # ------------------------------------------------------------------ helpers
    def _options(self, for_solve: bool) -> np.ndarray:
        """The option vector, rebuilt only when an option changed."""
        o = self.options
        cached = self._opts_cache.get(for_solve)
        if cached is None or cached[0] is not o or cached[1] != o._version:
            cached = (o, o._version, o.vector(for_solve))
            self._opts_cache[for_solve] = cached
        return cached[2]

    def _home_q(self) -> np.ndarray:
        if self._home is None:
            kin = self.kin
            self._home = kin._home.copy() if kin._home is not None else kin.clip(kin.q_file)
        return self._home

    def set_rest(self, q) -> None:
        """The configuration the secondary objective pulls toward (default: kin.home())."""
        self._home = self.kin.clip(self.kin._check_q(q))

    def _workspace(self, targets: TargetArrays) -> layout.Workspace:
        return layout.make_workspace(len(self.kin.nodes), self.kin.n, self.loops, targets)

    def _pack_step(self, targets, reuse: bool) -> tuple[TargetArrays, layout.Workspace]:
        """Target arrays and a workspace for `step`, validated by the kernel (`sanitize_targets`).
        With reuse (caller holds self._pack_lock) both are kept while the layout is unchanged."""
        kin = self.kin
        index = kin.index
        key = []
        poses = []
        for node, value in (targets.items() if targets else ()):
            if type(value) is np.ndarray and node in index:  # the common case, checked cheaply
                shape = value.shape
                if shape == (4, 4):
                    key.append((index[node], 3, 3, 0))
                    poses.append(value)
                    continue
                if shape == (3,):
                    key.append((index[node], 3, -1, 0))
                    poses.append(value)
                    continue
            idx, pose, nt, nr = target_entry(kin, index, node, value)
            prio = check_priority(value.priority, node) if isinstance(value, Target) else 0
            shape = pose.shape
            if shape == (3,):
                nr = -1  # position: rotation rows 0, identity rotation
            elif shape != (4, 4):
                raise ValueError(f"a target must be a 4x4 pose or a 3-vector position, not shape {shape}")
            key.append((idx, nt, nr, prio))
            poses.append(pose)
        key = tuple(key)
        if not reuse or key != self._pack_key:
            n_t = len(key)
            tg = TargetArrays(np.array([k[0] for k in key], dtype=np.int64),
                              np.empty((n_t, 4, 4)),
                              np.array([k[1] for k in key], dtype=np.int64),
                              np.array([max(k[2], 0) for k in key], dtype=np.int64),
                              np.array(priority_ranks([k[3] for k in key]), dtype=np.int64))
            tg.pose[:] = _EYE4
            pack = (tg, self._workspace(tg))
            if not reuse:
                return self._fill(pack, key, poses)
            self._pack = pack
            self._pack_key = key
        return self._fill(self._pack, key, poses)

    @staticmethod
    def _fill(pack, key, poses):
        tp = pack[0].pose
        for t, pose in enumerate(poses):
            if key[t][2] < 0:
                tp[t, :3, 3] = pose  # rotation stays identity (sanitize keeps it), last row too
            else:
                tp[t] = pose
        return pack

    def _prepare_q(self, q, locked):
        kin = self.kin
        q = np.array(q, dtype=float)  # a fresh writable C array: the bound kernels rely on its type
        if q.shape != (kin.n,):
            raise ValueError(f"q must have shape ({kin.n},) for robot {kin.name!r}, not {q.shape}")
        if locked:
            lo, hi = kin.arrays.lo, kin.arrays.hi
            free = self._free_all.copy()
            for j, value in locked.items():
                c = kin.joint_index.get(j)
                if c is None:
                    raise ValueError(f"cannot lock {j!r}: not a movable joint (joints: {kin.joints})")
                if j in kin.mimic:
                    raise ValueError(f"cannot lock joint {j}: it follows joint {kin.mimic[j][0]} (mimic); "
                                     "lock its master")
                value = float(value)
                if not math.isfinite(value):
                    raise ValueError(f"locked value of joint {j} is not finite: {value!r}")
                q[c] = min(max(value, lo[c]), hi[c])
                free[c] = False
        else:
            free = self._free_all
        return q, free

    def _result(self, q_out, info, sv, hit, restarts=0) -> SolveResult:
        kin = self.kin
        inf = info.tolist()
        worst = int(inf[layout.I_WORST_LOOP])
        h = hit.tolist()
        limited = [kin.joints[c] for c in range(len(h)) if h[c]] if True in h else []
        return SolveResult(
            q_out, self._names[int(inf[layout.I_STATUS])], inf[layout.I_LOOP_ERR],
            max(inf[layout.I_TERR_M], inf[layout.I_TERR_RAD]), sv[:int(inf[layout.I_NSV])].copy(),
            int(inf[layout.I_ITER]),
            inf[layout.I_TERR_M], inf[layout.I_TERR_RAD], inf[layout.I_LOOP_ERR_M], inf[layout.I_LOOP_ERR_RAD],
            limited, kin.loops[worst] if 0 <= worst < len(kin.loops) else None, restarts,
            {**self._no_reports} if self._no_reports else {},
        )

    def _run(self, iterate, q, free, tg, ws, opts, use_null, targets, rb=None):
        """One step (iterate False) or a solve; returns copies of (q_out, info, sv, hit). A solve on
        one priority level without loops or null-space objective takes the normal equations
        (`kernels.lean_solve`) when the options ask for them (`O_LEAN_SOLVE`). rb: the robot's
        arrays (None: `kin.arrays`)."""
        rb = self.kin.arrays if rb is None else rb
        if (iterate and opts[layout.O_LEAN_SOLVE] > 0.0 and self.loops.a.shape[0] == 0
                and ws.lm.shape[0] == 1 and not use_null):
            kernels.call_bound(kernels.lean_solve, rb, tg, ws, q, free, opts)
        else:
            kernels.call_bound(kernels.step_kernel, rb, self.loops, tg, ws, q, free, self._home_q(), opts,
                               use_null, iterate)
        info = ws.info
        if info[layout.I_BAD_Q] != 0.0 or info[layout.I_BAD_TARGET] != 0.0:
            _raise_bad_input(info, targets)
        return ws.q_out.copy(), info.copy(), ws.sv, ws.hit.copy()

    # ------------------------------------------------------------------ public
    def step(self, q, targets=None, locked=None, *, avoid: bool | None = None) -> SolveResult:
        """One real-time tick from q (`_plain_step`), kept within the solver's limits
        (`_limited_step`): avoid None those active by default (`Limit.active`: collision
        avoidance when the robot declares shapes or has obstacles), True every limit, False none.
        The result's `reports` hold each limit's report (`res.collision`)."""
        limits = self._applied(avoid)
        if not limits:
            return self._plain_step(q, targets, locked)
        return self._limited_step(limits, q, targets, locked)

    def _limited_step(self, limits: tuple, q, targets, locked) -> SolveResult:
        """The plain step from q (within the joint limits), then each limit's projection of it in
        turn (`Limit.project`); a step a limit changed is never "converged" (held off its target)."""
        q0, free = self._prepare_q(q, locked)
        q0 = self._clip(q0)
        res = self._plain_step(q0, targets, locked)
        f = self._free_f if free is self._free_all else free.astype(float)
        q_new, reports, changed = res.q, res.reports, False
        for limit in limits:
            q_new, reports[limit.name], moved = limit.project(self, q0, f, locked, q_new)
            changed = changed or moved
        res.q = q_new
        if changed and res.status == "converged":
            res.status = "max_iterations"
        return res

    def _plain_step(self, q, targets=None, locked=None) -> SolveResult:
        """One real-time tick from q: bounded joint motion (max_step_rad / max_step_m), loop error
        then target error never grow, limits never exceeded."""
        self._last_step = (q, targets, locked)
        opts = self._options(False)
        use_null = bool(self.options.secondary)
        if not self._pack_lock.acquire(blocking=False):  # another thread is stepping
            q, free = self._prepare_q(q, locked)
            tg, ws = self._pack_step(targets, reuse=False)
            return self._result(*self._run(False, q, free, tg, ws, opts, use_null, targets))
        try:
            q, free = self._prepare_q(q, locked)
            tg, ws = self._pack_step(targets, reuse=True)
            kernels.call_bound(kernels.step_kernel, self.kin.arrays, self.loops, tg, ws, q, free, self._home_q(),
                               opts, use_null, False)
            info = ws.info
            if info[layout.I_BAD_TARGET] != 0.0 or info[layout.I_BAD_Q] != 0.0:
                self._pack_key = None  # the arrays are rebuilt from scratch next time
                _raise_bad_input(info, targets)
            return self._result(ws.q_out.copy(), info, ws.sv, ws.hit)
        finally:
            self._pack_lock.release()

    def compile_part(self, part: str, q, targets) -> None:
        """Compile (or load) one part of the solver's kernels on its own, for the argument types the
        step and the solve pass it, and run it once from q (the result is dropped): "lean" the
        one-level solve (`kernels.lean_solve`), "rows" the constraint rows (`kernels.evaluate`,
        `kernels.sanitize_targets`), "linalg" the task-priority solve
        (`kernels.priority_solve_levels`). The kernels calling it then load it instead of
        compiling it (`engine.prepare`'s phases of those names)."""
        q0, free = self._prepare_q(q, None)
        q0 = self._clip(q0)
        tg, ws = self._pack_step(targets, reuse=False)
        rb, opts = self.kin.arrays, self._options(part == "lean")
        if part == "lean":
            kernels.lean_solve(rb, tg, ws, q0, free, opts)
            return
        ws.q[:] = q0
        if part == "rows":
            kernels.sanitize_targets(tg.pose, opts[layout.O_TARGET_CLIP_M])
            kernels.evaluate(rb, self.loops, tg, opts, ws.q, ws, True, True, ws.ev0)
            return
        if part != "linalg":
            raise ValueError(f"unknown kernel part {part!r}: lean, rows or linalg")
        # the rows to solve, by the plain twin (the rows may not be compiled in this process)
        kernels.plain.plain(kernels.evaluate)(rb, self.loops, tg, opts, ws.q, ws, True, True, ws.ev0)
        vec = ws.vec
        vec[layout.V_FREEF][:] = 1.0
        vec[layout.V_Z][:] = 0.0
        kernels.priority_solve_levels(ws.J1, ws.v1, ws.J2, ws.v2, ws.rlev, ws.lm.shape[0], vec[layout.V_FREEF],
                                      vec[layout.V_Z], opts[layout.O_RANK_TOL], opts[layout.O_DAMP_EPS],
                                      opts[layout.O_LOOP_DAMP_MAX], opts[layout.O_DAMP_MAX], vec[layout.V_DQ],
                                      vec[layout.V_DQN], ws.sv, 0.0)

    @property
    def compiled(self) -> bool:
        """Whether the steps run compiled here (False: as plain Python while the kernels compile
        in the background, `kernels.plain`; the same results, slower). The step kernel is taken
        as soon as it is compiled, before the rest of its group; with a limit active by default
        (collision avoidance) its group too ("collision")."""
        plain = kernels.plain
        solver = plain.is_ready("solver") or (
            plain.switches_early() and bool(getattr(kernels.step_kernel, "overloads", None)))
        if not solver or not self._applied(None):
            return solver
        return plain.is_ready("collision")

    def rehearse(self) -> bool:
        """Repeat the latest `step` and discard its result: keeps the step's code and data in the
        CPU caches between sparse steps (a drag sends a new target every ~16 ms; a step after such
        an idle gap costs several times a back-to-back one). Returns False when there was no step
        yet or another thread is stepping (nothing done); never raises."""
        last = self._last_step
        if last is None or self._pack_lock.locked() or not self.compiled:
            return False
        try:
            self._plain_step(*last)
        except Exception:  # the real step reports the error
            return False
        return True

    def solve(self, q0, targets=None, locked=None, *, tolerance_m: float | None = None,
              tolerance_rad: float | None = None, max_iterations: int | None = None,
              max_step_rad: float | None = None, max_step_m: float | None = None,
              secondary: bool | None = None, restarts: int = 0, seed=None,
              avoid: bool | None = None) -> SolveResult:
        """Iterate steps from q0 until converged or stuck.

        avoid (None: as `step`): with limits applied, the iterations are limited `step`s from q0
        (the whole path keeps the limits: every pair outside its margin), until converged, stuck
        or max_iterations; restarts then start from random seeds every limit admits
        (`_limited_solve`).

        restarts: when a solve is not converged, retry this many times, keeping the best result:
        first from the solution found without revolute limits wrapped by 2 pi into the limits,
        then from random configurations (uniform in the central 70 % of finite limits, home +- pi
        / 0.1 m otherwise). secondary: use the null-space objective (default options.solve_secondary).
        """
        limits = self._applied(avoid)
        if limits:
            return self._limited_solve(limits, q0, targets, locked, max_iterations, restarts, seed)
        q, free = self._prepare_q(q0, locked)
        # the step's packed targets and workspace when no step runs (the kernel validates the
        # targets), else arrays of its own: solves may run in several threads
        reuse = self._pack_lock.acquire(blocking=False)
        try:
            tg, ws = self._pack_step(targets, reuse=reuse)
            return self._solve(q, free, tg, ws, targets, tolerance_m, tolerance_rad, max_iterations,
                               max_step_rad, max_step_m, secondary, restarts, seed)
        except ValueError:
            if reuse:
                self._pack_key = None  # refused input: the kept arrays are rebuilt next time
            raise
        finally:
            if reuse:
                self._pack_lock.release()

    def _solve(self, q, free, tg, ws, targets, tolerance_m, tolerance_rad, max_iterations, max_step_rad,
               max_step_m, secondary, restarts, seed) -> SolveResult:
        opts = self._options(True)
        if not (tolerance_m is None and tolerance_rad is None and max_iterations is None
                and max_step_rad is None and max_step_m is None):
            opts = opts.copy()  # the cached vector stays the options' own
            for index, value in ((layout.O_TOL_M, tolerance_m), (layout.O_TOL_RAD, tolerance_rad),
                                 (layout.O_MAX_ITERATIONS, max_iterations), (layout.O_MAX_STEP_RAD, max_step_rad),
                                 (layout.O_MAX_STEP_M, max_step_m)):
                if value is not None:
                    opts[index] = value
        use_null = bool(self.options.solve_secondary if secondary is None else secondary)
        if not restarts:  # the common case, without the bookkeeping of restarts
            return self._result(*self._run(True, q, free, tg, ws, opts, use_null, targets))
        run = functools.partial(self._run, True, free=free, tg=tg, ws=ws, opts=opts,
                                use_null=use_null, targets=targets)
        best = _copy_sv(run(q))
        tries = 0
        total_iter = int(best[1][layout.I_ITER])
        if restarts and int(best[1][layout.I_STATUS]) != layout.S_CONVERGED:
            rng = np.random.default_rng(seed)
            ra = self.kin.arrays
            lo, hi = self._seed_box()
            while tries < restarts:
                tries += 1
                if tries == 1 and np.isfinite(ra.lo[ra.revolute]).any():
                    qr = self._wrapped_seed(q, run)
                else:
                    qr = rng.uniform(lo, hi)
                qr[~free] = q[~free]
                out = _copy_sv(run(qr))
                total_iter += int(out[1][layout.I_ITER])
                if _better(out[1], best[1]):
                    best = out
                if int(best[1][layout.I_STATUS]) == layout.S_CONVERGED:
                    break
        best[1][layout.I_ITER] = total_iter
        return self._result(*best, restarts=tries)

    def _seed_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Where restarts draw their seeds: the central 70 % of each limited joint's range, home
        +- pi (0.1 m) otherwise."""
        ra = self.kin.arrays
        mid = np.where(np.isfinite(ra.lo + ra.hi), 0.5 * (ra.lo + ra.hi), self._home_q())
        half = np.where(np.isfinite(ra.hi - ra.lo), 0.35 * (ra.hi - ra.lo), np.where(ra.revolute, np.pi, 0.1))
        return mid - half, mid + half

    def _limited_solve(self, limits: tuple, q0, targets, locked, max_iterations, restarts=0, seed=None
                       ) -> SolveResult:
        """`solve` with limits: limited steps until converged or stuck; when not converged, up to
        `restarts` more descents from random seeds (`_seed_box`) every limit admits (a seed in
        collision is drawn again, up to 20 draws a restart), the best result kept (converged,
        else the smallest target error)."""
        best = self._limited_descent(limits, q0, targets, locked, max_iterations)
        if not restarts or best.status == "converged":
            return best
        q_start, free = self._prepare_q(q0, locked)
        rng = np.random.default_rng(seed)
        lo, hi = self._seed_box()
        total, tries = best.iterations, 0
        for _ in range(20 * int(restarts)):
            qr = rng.uniform(lo, hi)
            qr[~free] = q_start[~free]
            qr = self._clip(qr)
            if not all(limit.admits(self, qr) for limit in limits):
                continue  # the seed itself breaks a limit (in collision): draw another
            tries += 1
            out = self._limited_descent(limits, qr, targets, locked, max_iterations)
            total += out.iterations
            if out.status == "converged" or (best.status != "converged" and out.target_error < best.target_error):
                best = out
            if best.status == "converged" or tries >= restarts:
                break
        best.iterations, best.restarts = total, tries
        return best

    def _limited_descent(self, limits: tuple, q0, targets, locked, max_iterations) -> SolveResult:
        """Limited steps from q0 until converged or no joint moves."""
        q = np.array(q0, dtype=float)
        res = None
        for it in range(int(max_iterations or self.options.max_iterations)):
            res = self._limited_step(limits, q, targets, locked)
            moved = float(np.max(np.abs(res.q - q))) if q.size else 0.0
            q = res.q
            if res.status == "converged" or moved < 1e-12:
                break
        res.iterations = it + 1
        if res.status == "max_iterations" and moved < 1e-12:
            res.status = "stalled"
        return res

    def _wrapped_seed(self, q, run) -> np.ndarray:
        """A seed from the solve without revolute limits, angles wrapped by 2 pi into their
        range where they fit (revolute joints are 2 pi periodic), then clipped."""
        ra = self.kin.arrays
        unlimited = ra._replace(lo=np.where(ra.revolute, -np.inf, ra.lo),
                                hi=np.where(ra.revolute, np.inf, ra.hi))
        qu = run(q, rb=unlimited)[0]
        lim = ra.revolute & np.isfinite(ra.lo)
        wrapped = np.where(lim, ra.lo + np.mod(qu - ra.lo, 2 * np.pi), qu)
        return self.kin.clip(wrapped)

    def analyse(self, q, targets, locked=None) -> dict:
        """Per target: singular values, manipulability, condition number, nearest-singular
        directions (`analysis.TaskAnalysis`), for the GUI at display rate (numpy)."""
        from .analysis import analyse
        return analyse(self.kin, self.kin.clip(self.kin._check_q(q)), targets, locked)


def _raise_bad_input(info, targets) -> None:
    """The ValueError of a kernel that refused its input (non-finite q, bad target)."""
    if info[layout.I_BAD_Q] != 0.0:
        raise ValueError("q contains NaN or inf")
    if info[layout.I_BAD_TARGET] != 0.0:
        raise_bad_target(info[layout.I_BAD_TARGET], targets)


def _copy_sv(out):
    q, info, sv, hit = out
    return q, info, sv.copy(), hit


def _better(a, b) -> bool:
    """Is solve info a better than b (converged first, then loop error, then target merit)."""
    ca, cb = a[layout.I_STATUS] == layout.S_CONVERGED, b[layout.I_STATUS] == layout.S_CONVERGED
    if ca != cb:
        return bool(ca)
    if abs(a[layout.I_LOOP_ERR] - b[layout.I_LOOP_ERR]) > 1e-12:
        return bool(a[layout.I_LOOP_ERR] < b[layout.I_LOOP_ERR])
    return bool(a[layout.I_MERIT] < b[layout.I_MERIT])
