"""Collision benchmarks: distance-kernel cost per pair, and the Panda's full pair set with three
obstacles per solver step (rows + projection) against the plain step; see docs/collision.md.

    .venv/bin/python benchmarks/collision_bench.py [--quick]

Goal: Panda step with self-collision and three obstacles <= 2x the step without.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app.collision import allowed_collision_matrix, node_shapes, pack  # noqa: E402
from cinegen_app.collision.limit import collision_model, solver_for  # noqa: E402
from cinegen_app.collision.distance import point_box, segment_box, segment_segment  # noqa: E402
from cinegen_app.collision.projection import project_step  # noqa: E402
from cinegen_app.collision.rows import collision_rows  # noqa: E402
from cinegen_app.collision.step import avoid_step  # noqa: E402
from cinegen_app.kinematics import Kinematics, Solver  # noqa: E402
from cinegen_app.model import Obstacle  # noqa: E402
from cinegen_app.raff.parser import load_raff  # noqa: E402

OBSTACLES = [Obstacle(1, "box", (0.3, 0.4, 0.3), (0.45, 0.0, 0.15)),
             Obstacle(2, "sphere", (0.08,), (0.3, 0.35, 0.6)),
             Obstacle(3, "capsule", (0.4, 0.05), (0.3, -0.4, 0.5), (1.0, 0.0, 0.0))]


@njit(cache=False)
def _loop_ss(P, r, out):
    acc = 0.0
    for k in range(P.shape[0]):
        acc += segment_segment(P[k, 0], P[k, 1], r, P[k, 2], P[k, 3], r, out)
    return acc


@njit(cache=False)
def _loop_sb(P, r, pose, half, out):
    acc = 0.0
    for k in range(P.shape[0]):
        acc += segment_box(P[k, 0], P[k, 1], r, pose, half, out)
    return acc


@njit(cache=False)
def _loop_pb(P, r, pose, half, out):
    acc = 0.0
    for k in range(P.shape[0]):
        acc += point_box(P[k, 0], pose, half, r, out)
    return acc


def _best_per_call(fn, reps, count):
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, (time.perf_counter() - t0) / count)
    return best


def _median(fn, n):
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts))


def run(quick: bool = False) -> str:
    lines = ["## Collision", ""]
    rng = np.random.default_rng(0)
    K = 20_000 if quick else 100_000
    P = rng.uniform(-1, 1, size=(K, 4, 3))
    out = np.zeros(9)
    pose = np.zeros((3, 4))
    pose[:, :3] = np.eye(3)
    half = np.array([0.2, 0.3, 0.1])
    for f, args in ((_loop_ss, (P, 0.05, out)), (_loop_sb, (P, 0.05, pose, half, out)),
                    (_loop_pb, (P, 0.05, pose, half, out))):
        f(P[:10], *args[1:])  # compile
    reps = 3 if quick else 7
    lines += ["| distance kernel | ns per pair |", "|---|---|"]
    lines.append(f"| segment-segment (capsule-capsule, capsule-sphere) | "
                 f"{_best_per_call(lambda: _loop_ss(P, 0.05, out), reps, K) * 1e9:.0f} |")
    lines.append(f"| segment-box (capsule-box, exact) | "
                 f"{_best_per_call(lambda: _loop_sb(P, 0.05, pose, half, out), reps, K) * 1e9:.0f} |")
    lines.append(f"| point-box (sphere-box) | "
                 f"{_best_per_call(lambda: _loop_pb(P, 0.05, pose, half, out), reps, K) * 1e9:.0f} |")

    robot = load_raff(REPO / "robots" / "panda.raff").robots["panda"]
    kin = Kinematics(robot)
    shapes = node_shapes(robot)
    acm = allowed_collision_matrix(kin, shapes, samples=300 if quick else 1000)
    arrays = pack(kin, shapes, OBSTACLES, acm.checked)
    solver = Solver(kin)
    q = kin.home()
    hand = kin.forward(q)[9][:3, 3]
    n_step = 300 if quick else 2000
    targets = [{9: hand + 0.02 * np.array([np.cos(i / 50), np.sin(i / 50), -0.5])} for i in range(n_step)]
    solver.step(q, targets[0])
    t_step = _median(lambda i: solver.step(q, targets[i]), n_step)

    T = np.ascontiguousarray(kin.forward_array(q)[:, :3, :])
    Pn = arrays.n_pairs
    A = np.zeros((Pn, kin.n))
    b = np.zeros(Pn)
    dist = np.zeros(Pn)
    wit = np.zeros((Pn, 9))
    active = np.zeros(Pn, dtype=np.int64)
    a = (T, kin.arrays.parent, kin.arrays.jtype, kin.arrays.qidx, arrays.snode, arrays.sp, arrays.srad, arrays.okind,
         arrays.opose, arrays.osize, arrays.pa, arrays.pb, arrays.ptype, 0.05, 0.01, 0.02)
    m_all = collision_rows(*a, np.inf, A, b, dist, wit, active)
    t_rows_all = _median(lambda i: collision_rows(*a, np.inf, A, b, dist, wit, active), n_step)
    m_inf = collision_rows(*a, 0.1, A, b, dist, wit, active)
    t_rows_inf = _median(lambda i: collision_rows(*a, 0.1, A, b, dist, wit, active), n_step)
    dq = solver.step(q, targets[1]).q - q
    lo, hi = kin.limits[:, 0] - q, kin.limits[:, 1] - q
    Bn = np.zeros((0, kin.n))
    free = np.ones(kin.n)
    o = np.zeros(kin.n)
    project_step(A, b, m_inf, dq, Bn, 0, free, lo, hi, o)
    t_proj_inf = _median(lambda i: project_step(A, b, m_inf, dq, Bn, 0, free, lo, hi, o), n_step)
    collision_rows(*a, np.inf, A, b, dist, wit, active)
    project_step(A, b, m_all, dq, Bn, 0, free, lo, hi, o)
    t_proj = _median(lambda i: project_step(A, b, m_all, dq, Bn, 0, free, lo, hi, o), n_step)
    avoiding = solver_for(kin)  # the integrated path: Solver.step(..., avoid=True), cutoff 100 mm
    collision_model(avoiding).set_obstacles(OBSTACLES)
    # two drags side by side, each step from its previous q (the check's rows serve the next
    # step), interleaved step by step so that the machine's load weighs on both alike
    n_drag = 1000 if quick else 5000
    drag_t = [{9: hand + 0.02 * np.array([np.cos(i / 50), np.sin(i / 50), -0.5])} for i in range(n_drag)]
    qa = qb = q
    for i in range(20):
        qa = solver.step(qa, drag_t[i]).q
        qb = avoiding.step(qb, drag_t[i], avoid=True).q
    qa = qb = q
    ta, tb = np.empty(n_drag), np.empty(n_drag)
    clock = time.perf_counter
    for i in range(n_drag):
        t0 = clock()
        qa = solver.step(qa, drag_t[i]).q
        t1 = clock()
        qb = avoiding.step(qb, drag_t[i], avoid=True).q
        ta[i], tb[i] = t1 - t0, clock() - t1
    t_drag_plain, t_drag_avoid = float(np.median(ta)), float(np.median(tb))
    n_py = 100 if quick else 400
    avoid_step(solver, arrays, q, targets[0])
    t_py = _median(lambda i: avoid_step(solver, arrays, q, targets[i]), n_py)
    lines += ["", f"Panda: {len(acm.checked)} self-collision node pairs checked ({int((arrays.ptype == 0).sum())} "
              f"shape pairs) + {len(OBSTACLES)} obstacles x {int((arrays.ptype == 1).sum()) // len(OBSTACLES)} moving "
              f"shapes = {Pn} pairs", "",
              "| per step | us (median) | x plain step |", "|---|---|---|",
              f"| Solver.step (no collision) | {t_step * 1e6:.1f} | 1.00 |",
              f"| collision_rows, every pair ({m_all} rows) | {t_rows_all * 1e6:.1f} | {t_rows_all / t_step:.2f} |",
              f"| project_step ({m_all} rows + limits) | {t_proj * 1e6:.1f} | {t_proj / t_step:.2f} |",
              f"| step + rows + projection, every pair | "
              f"{(t_step + t_rows_all + t_proj) * 1e6:.1f} | {(t_step + t_rows_all + t_proj) / t_step:.2f} |",
              f"| collision_rows, cutoff 100 mm ({m_inf} rows at home; farther pairs culled by bounding "
              f"spheres) | {t_rows_inf * 1e6:.1f} | {t_rows_inf / t_step:.2f} |",
              f"| project_step ({m_inf} rows + limits) | {t_proj_inf * 1e6:.1f} | {t_proj_inf / t_step:.2f} |",
              f"| step + rows + projection, cutoff 100 mm | {(t_step + t_rows_inf + t_proj_inf) * 1e6:.1f} | "
              f"{(t_step + t_rows_inf + t_proj_inf) / t_step:.2f} |",
              f"| avoid_step (Python reference, with the second-order check) | {t_py * 1e6:.1f} | "
              f"{t_py / t_step:.2f} |",
              "", "Drag (each step from the previous q), the integrated solver path:", "",
              "| per step | us (median) | x plain step |", "|---|---|---|",
              f"| Solver.step (no collision) | {t_drag_plain * 1e6:.1f} | 1.00 |",
              f"| Solver.step(avoid=True): {len(acm.checked)} self pairs + {len(OBSTACLES)} obstacles, "
              f"cutoff 100 mm | {t_drag_avoid * 1e6:.1f} | {t_drag_avoid / t_drag_plain:.2f} |"]
    return "\n".join(lines)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
