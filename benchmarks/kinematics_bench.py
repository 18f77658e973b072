"""Kinematics and solver benchmarks: step and solve times per library robot, batch forward
kinematics throughput, scaling with chain length, and (when the `bench` extra is installed)
roboticstoolbox and ikpy on the same Panda targets; see docs/benchmarks.md.

    .venv/bin/python benchmarks/kinematics_bench.py [--quick]

Targets on the 2-core reference machine: Panda step <= 25 us median, MiniDelta step <= 60 us,
full Panda solve median <= 0.3 ms.
"""

from __future__ import annotations

import glob
import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app import load_raff  # noqa: E402
from cinegen_app.engine.prepare import prepare  # noqa: E402
from cinegen_app.kinematics import Kinematics, Solver  # noqa: E402
from cinegen_app.kinematics.analysis import mobility  # noqa: E402
from cinegen_app.kinematics.transforms import so3_log  # noqa: E402
from cinegen_app.model import Link, Robot  # noqa: E402

GOALS_US = {"panda": ("step", 25.0), "minidelta": ("step", 60.0)}
PANDA_SOLVE_GOAL_MS = 0.3


def _timed(fn, n):
    ts = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        ts[i] = time.perf_counter() - t0
    return ts


def drag_node(kin: Kinematics) -> int:
    """The node a user would drag: the first sensor-constrained node, else the deepest one."""
    for sc in kin.robot.sensor_constraints:
        if sc.node in kin.index:
            return sc.node
    return max(kin.nodes, key=lambda nid: (len(kin.path(nid)), nid))


def target_kind(kin: Kinematics, q) -> str:
    return "pose" if mobility(kin, q) >= 6 else "position"


def make_target(pose: np.ndarray, kind: str):
    return pose.copy() if kind == "pose" else pose[:3, 3].copy()


def bench_step(kin: Kinematics, n: int):
    """A drag: the target circles 10 mm around the home pose, 0.5 mm per tick."""
    solver = Solver(kin)
    q = kin.home()
    node = drag_node(kin)
    kind = target_kind(kin, q)
    home_pose = kin.forward(q)[node]
    state = {"q": q}

    def tick(i):
        a = i * 0.05
        T = home_pose.copy()
        T[:3, 3] += 0.01 * np.array([math.cos(a) - 1.0, math.sin(a), 0.3 * math.sin(2 * a)])
        res = solver.step(state["q"], {node: make_target(T, kind)})
        state["q"] = res.q
    _timed(tick, 50)  # warm
    ts = _timed(tick, n)
    return node, kind, ts


def bench_sparse_step(kin: Kinematics, n: int, gap: float = 0.016, tick: float = 0.002):
    """The same drag with one new target every `gap` s, as in the running app (a gizmo update per
    display frame): (median step us without, with `Solver.rehearse()` every `tick` s between)."""
    node = drag_node(kin)
    q0 = kin.home()
    kind = target_kind(kin, q0)
    home_pose = kin.forward(q0)[node]
    medians = []
    for rehearse in (False, True):
        solver = Solver(kin)
        q = q0
        ts = np.empty(n)
        for i in range(n + 5):
            a = i * 0.05
            T = home_pose.copy()
            T[:3, 3] += 0.01 * np.array([math.cos(a) - 1.0, math.sin(a), 0.3 * math.sin(2 * a)])
            target = make_target(T, kind)
            waited = 0.0
            while waited < gap:
                time.sleep(tick)
                waited += tick
                if rehearse:
                    solver.rehearse()
            t0 = time.perf_counter()
            q = solver.step(q, {node: target}).q
            if i >= 5:
                ts[i - 5] = time.perf_counter() - t0
        medians.append(float(np.median(ts)) * 1e6)
    return medians


def reachable_targets(kin: Kinematics, node: int, kind: str, count: int, rng):
    """Targets from forward kinematics of random feasible configurations (reachable by construction)."""
    q0 = kin.home()
    goals = []
    if not kin.loops:
        lo = np.where(np.isfinite(kin.limits[:, 0]), kin.limits[:, 0], q0 - np.where(kin.revolute, np.pi, 0.1))
        hi = np.where(np.isfinite(kin.limits[:, 1]), kin.limits[:, 1], q0 + np.where(kin.revolute, np.pi, 0.1))
        for _ in range(count):
            goals.append(make_target(kin.forward(rng.uniform(lo, hi))[node], kind))
        return goals
    # closed loops: drive the actuated joints (or all) a little, close the loops, take the pose
    solver = Solver(kin)
    drive = kin.actuated or kin.joints
    while len(goals) < count:
        locked = {}
        for j in drive:
            c = kin.joint_index[j]
            locked[j] = q0[c] + rng.uniform(-1, 1) * (0.15 if kin.revolute[c] else 0.01)
        res = solver.solve(q0, locked=locked)
        if res.converged:
            goals.append(make_target(kin.forward(res.q)[node], kind))
    return goals


def bench_solve(kin: Kinematics, count: int, seed: int = 0, restarts: int = 0):
    solver = Solver(kin)
    rng = np.random.default_rng(seed)
    q0 = kin.home()
    node = drag_node(kin)
    kind = target_kind(kin, q0)
    goals = reachable_targets(kin, node, kind, count, rng)
    times, iters, ok = [], [], 0
    for g in goals:
        t0 = time.perf_counter()
        res = solver.solve(q0, {node: g}, restarts=restarts, seed=int(rng.integers(1 << 30)))
        times.append(time.perf_counter() - t0)
        iters.append(res.iterations)
        X = kin.forward(res.q)[node]
        if kind == "pose":
            good = (np.linalg.norm(X[:3, 3] - g[:3, 3]) <= 1e-6
                    and np.linalg.norm(so3_log(g[:3, :3] @ X[:3, :3].T)) <= 1e-6)
        else:
            good = np.linalg.norm(X[:3, 3] - g) <= 1e-6
        ok += bool(good and res.loop_error <= 1e-9)
    return np.array(times), np.array(iters), ok / len(goals), goals, node


def kind_of(goals) -> str:
    return "pose" if goals and np.shape(goals[0]) == (4, 4) else "position"


def serial_chain(n: int, seed: int = 0) -> Robot:
    rng = np.random.default_rng(seed)
    links = {i: Link(id=i, pred=i - 1, alpha=float(rng.uniform(-1.5, 1.5)), d=1.0 / n, r=0.2 / n,
                     theta=float(rng.uniform(-0.5, 0.5))) for i in range(1, n + 1)}
    return Robot(name=f"chain{n}", links=links)


def tree_robot(branches: int, links: int, seed: int = 0) -> Robot:
    """`branches` serial branches of `links` random Kleinfinger links each, from the base."""
    rng = np.random.default_rng(seed)
    out, nid = {}, 0
    for b in range(branches):
        pred = 0
        for k in range(links):
            nid += 1
            out[nid] = Link(id=nid, pred=pred, gamma=2 * math.pi * b / branches if k == 0 else 0.0,
                            alpha=float(rng.uniform(-1.5, 1.5)), d=1.0 / links, r=0.2 / links,
                            theta=float(rng.uniform(-0.5, 0.5)))
            pred = nid
    return Robot(name=f"tree{branches}x{links}", links=out)


def bench_multi_step(kin: Kinematics, nodes, n: int):
    """`bench_step` with a full-pose target on each of `nodes`, all circling at once."""
    solver = Solver(kin)
    q = kin.home()
    home = kin.forward(q)
    state = {"q": q}

    def tick(i):
        a = i * 0.05
        targets = {}
        for node in nodes:
            T = home[node].copy()
            T[:3, 3] += 0.01 * np.array([math.cos(a) - 1.0, math.sin(a), 0.3 * math.sin(2 * a)])
            targets[node] = T
        state["q"] = solver.step(state["q"], targets).q
    _timed(tick, 50)
    return _timed(tick, n)


# --- other libraries on the same Panda targets (optional `bench` extra) -------------------------

#: The published Franka modified-DH (Craig) table, (a_{i-1} m, alpha_{i-1} rad, d_i m); theta_i = q_i.
#: Flange: d = 0.107 m beyond joint 7.  Written here independently of robots/panda.raff; the frames
#: are checked against cinegen's node 8 (and rtb's own DH.Panda) before anything is timed.
PANDA_MDH = [(0.0, 0.0, 0.333), (0.0, -math.pi / 2, 0.0), (0.0, math.pi / 2, 0.316),
             (0.0825, math.pi / 2, 0.0), (-0.0825, -math.pi / 2, 0.384), (0.0, math.pi / 2, 0.0),
             (0.088, math.pi / 2, 0.0)]
PANDA_FLANGE_D = 0.107
PANDA_FLANGE_NODE = 8
COMPARE_RESTARTS = 20
#: rtb's C++ solvers stop when E = 0.5 |e|^2 < tol, e = (dp, angle-axis dR): E < 5e-13 means
#: |e| < 1e-6, i.e. both |dp| <= 1e-6 m and |dR| <= 1e-6 rad (rtb's default tol 1e-6 is |e| ~ 1.4 mm).
RTB_TOL = 5e-13
RTB_ILIMIT = 30  # rtb's default iterations per search


def pose_ok(kin: Kinematics, q, goal: np.ndarray, node: int = PANDA_FLANGE_NODE) -> bool:
    """The common success test: within cinegen's joint limits, and cinegen's forward kinematics of
    node within 1e-6 m and 1e-6 rad of the goal."""
    q = np.asarray(q, dtype=float)
    if not (np.all(np.isfinite(q)) and np.all(q >= kin.limits[:, 0]) and np.all(q <= kin.limits[:, 1])):
        return False
    X = kin.forward(q)[node]
    return bool(np.linalg.norm(X[:3, 3] - goal[:3, 3]) <= 1e-6
                and np.linalg.norm(so3_log(goal[:3, :3] @ X[:3, :3].T)) <= 1e-6)


def _row(label, restarts, times, iters, ok, note=""):
    t = np.asarray(times)
    it = np.asarray(iters, dtype=float)
    return {"label": label, "restarts": restarts, "med": float(np.median(t)), "p90": float(np.percentile(t, 90)),
            "mean": float(np.mean(t)), "iters": float(np.median(it)) if it.size else float("nan"),
            "us_per_iter": float(t.sum() / it.sum() * 1e6) if it.size and it.sum() > 0 else float("nan"),
            "success": ok / len(t), "note": note}


def _cinegen_rows(kin, goals, q_ready):
    solver = Solver(kin)
    for g in goals[:5]:  # warm
        solver.solve(q_ready, {PANDA_FLANGE_NODE: g})
    rows = []
    for restarts in (0, COMPARE_RESTARTS):
        rng = np.random.default_rng(7)
        ts, its, ok = [], [], 0
        for g in goals:
            seed = int(rng.integers(1 << 30))
            t0 = time.perf_counter()
            res = solver.solve(q_ready, {PANDA_FLANGE_NODE: g}, restarts=restarts, seed=seed)
            ts.append(time.perf_counter() - t0)
            its.append(res.iterations)
            ok += pose_ok(kin, res.q, g)
        rows.append(_row("cinegen Solver.solve", restarts, ts, its, ok))
    return rows


def _frame_check(kin, fk, count=5, seed=3) -> float:
    """Max |T_other(q) - T_cinegen(q)[node 8]| over a few random configurations in the limits."""
    rng = np.random.default_rng(seed)
    err = 0.0
    for _ in range(count):
        q = rng.uniform(kin.limits[:, 0], kin.limits[:, 1])
        err = max(err, float(np.abs(np.asarray(fk(q), dtype=float) - kin.forward(q)[PANDA_FLANGE_NODE]).max()))
    return err


def _rtb_rows(kin, goals, q_ready, notes):
    import roboticstoolbox as rtb
    from spatialmath import SE3

    # the Panda as an ETS built from the modified-DH table, with cinegen's joint limits
    ets = rtb.ETS()
    for i, (a, alpha, d) in enumerate(PANDA_MDH):
        if alpha:
            ets = ets * rtb.ET.Rx(alpha)
        if a:
            ets = ets * rtb.ET.tx(a)
        if d:
            ets = ets * rtb.ET.tz(d)
        ets = ets * rtb.ET.Rz(qlim=kin.limits[i])
    ets = ets * rtb.ET.tz(PANDA_FLANGE_D)
    err_ets = _frame_check(kin, lambda q: ets.fkine(q).A)
    # rtb's own model: DH.Panda() carries a tool (hand, 0.103 m, -45 deg about z); without it
    # its end frame is the flange.  Its tool vs the RAFF hand TCP (node 9, 0.1034 m) for the record.
    model = rtb.models.DH.Panda()
    tool = np.array(model.tool.A)
    model.tool = SE3()
    err_model = _frame_check(kin, lambda q: model.fkine(q).A)
    hand = kin.forward(q_ready)
    tcp_diff = float(np.linalg.norm((hand[PANDA_FLANGE_NODE] @ tool)[:3, 3] - hand[9][:3, 3]))
    notes.append(f"frames: rtb ETS from the table vs cinegen node 8: max |dT| {err_ets:.1e}; rtb "
                 f"models.DH.Panda() without its tool vs node 8: {err_model:.1e}; (its tool, z {tool[2, 3]:.4f} m, "
                 f"puts the TCP {tcp_diff * 1e3:.2f} mm from the RAFF hand TCP node 9, so the flange is compared)")
    if max(err_ets, err_model) > 1e-9:
        raise RuntimeError(f"rtb Panda frames disagree with cinegen node 8 ({err_ets:.2e}, {err_model:.2e})")
    notes.append(f"rtb settings: C++ ets.ik_*, q0 = ready pose, tol = {RTB_TOL:g} (E = 0.5|e|^2, so |e| < 1e-6), "
                 f"ilimit = {RTB_ILIMIT} (default), joint_limits = True, slimit = 1 (no restart) or "
                 f"{COMPARE_RESTARTS + 1} (up to {COMPARE_RESTARTS} restarts from uniform random q in the limits, "
                 "rtb's own unseeded C++ rand); ik_LM method chan k = 1; ik_NR / ik_GN pinv = True, no damping")
    rows = []
    for name, kw in (("ik_LM", {"method": "chan", "k": 1.0}), ("ik_NR", {"pinv": True}),
                     ("ik_GN", {"pinv": True})):
        fn = getattr(ets, name)
        for g in goals[:5]:  # warm
            fn(g, q0=q_ready, ilimit=RTB_ILIMIT, slimit=1, tol=RTB_TOL, **kw)
        for restarts in (0, COMPARE_RESTARTS):
            ts, its, ok, claimed = [], [], 0, 0
            for g in goals:
                t0 = time.perf_counter()
                sol = fn(g, q0=q_ready, ilimit=RTB_ILIMIT, slimit=restarts + 1, tol=RTB_TOL, **kw)
                ts.append(time.perf_counter() - t0)
                its.append(sol.iterations)
                ok += pose_ok(kin, sol.q, g)
                claimed += bool(sol.success)
            note = "" if claimed == ok else f"(rtb claims {claimed / len(goals) * 100:.1f}%)"
            rows.append(_row(f"roboticstoolbox {rtb.__version__} ets.{name}", restarts, ts, its, ok, note))
    return rows


class _CountLeastSquares:
    """Wraps scipy.optimize.least_squares while ikpy runs, to read nfev / njev of each solve
    (ikpy returns only the joint values).  Restored on exit."""

    def __enter__(self):
        import scipy.optimize
        self.mod, self.orig, self.last = scipy.optimize, scipy.optimize.least_squares, []

        def wrapped(*a, **k):
            res = self.orig(*a, **k)
            self.last.append((int(res.nfev), int(res.njev or 0)))
            return res
        self.mod.least_squares = wrapped
        return self

    def __exit__(self, *exc):
        self.mod.least_squares = self.orig
        return False


def _ikpy_rows(kin, goals, q_ready, notes, restarts_max):
    import warnings

    import ikpy
    from ikpy.chain import Chain
    from ikpy.link import DHLink, OriginLink

    links = [OriginLink()]
    for i, (a, alpha, d) in enumerate(PANDA_MDH):
        links.append(DHLink(name=f"joint{i + 1}", a=a, alpha=alpha, d=d, bounds=tuple(kin.limits[i]),
                            convention="modified"))
    links.append(DHLink(name="flange", d=PANDA_FLANGE_D, convention="modified"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = Chain(links, active_links_mask=[False] + [True] * 7 + [False], name="panda")
    full = lambda q: np.r_[0.0, q, 0.0]  # noqa: E731
    err = _frame_check(kin, lambda q: chain.forward_kinematics(full(q)))
    notes.append(f"frames: ikpy Chain of DHLink(convention='modified') vs cinegen node 8: max |dT| {err:.1e}")
    if err > 1e-9:
        raise RuntimeError(f"ikpy Panda frames disagree with cinegen node 8 ({err:.2e})")
    version = getattr(ikpy, "__version__", "")
    notes.append(f"ikpy {version} settings: chain.inverse_kinematics_frame(target, initial_position=ready, "
                 "orientation_mode='all'), numpy backend = scipy least_squares 'trf', 2-point finite-difference "
                 "Jacobian, default tolerances (tol 1e-10 / 1e-14 gave the same success on 40 targets in a trial); restarts: up to "
                 f"{restarts_max} from uniform random q in the limits (seeded) while the 1e-6 test fails; "
                 "iters = scipy njev (Jacobian evaluations, each 7 extra FK calls)")
    rng = np.random.default_rng(11)

    def solve(g, q0):
        return np.asarray(chain.inverse_kinematics_frame(g, initial_position=full(q0), orientation_mode="all"))[1:8]

    rows = []
    with warnings.catch_warnings(), _CountLeastSquares() as counter:
        warnings.simplefilter("ignore")
        for g in goals[:3]:  # warm
            solve(g, q_ready)
        for restarts in (0, restarts_max):
            ts, its, ok = [], [], 0
            for g in goals:
                counter.last.clear()
                t0 = time.perf_counter()
                q = solve(g, q_ready)
                good = pose_ok(kin, q, g)
                tries = 0
                while not good and tries < restarts:
                    tries += 1
                    q = solve(g, rng.uniform(kin.limits[:, 0], kin.limits[:, 1]))
                    good = pose_ok(kin, q, g)
                ts.append(time.perf_counter() - t0)
                its.append(sum(nj for _, nj in counter.last))
                ok += good
            rows.append(_row(f"ikpy {version} inverse_kinematics_frame", restarts, ts, its, ok,
                             "(success checked inside the timed loop)" if restarts else ""))
    return rows


def compare_libraries(kin: Kinematics, goals, quick: bool = False) -> list[str]:
    """cinegen, roboticstoolbox and ikpy on the same Panda flange targets from the ready pose."""
    q_ready = kin.home()
    out = [f"other libraries on the same {len(goals)} Panda flange targets (node {PANDA_FLANGE_NODE}), from the ready "
           "pose (optional `bench` extra); success = within cinegen's limits and |dp| <= 1e-6 m, |dR| <= 1e-6 rad "
           "by cinegen's forward kinematics; ratio = median solve / cinegen's median solve with the same restarts "
           "(< 1: faster than cinegen)"]
    notes: list[str] = []
    rows = _cinegen_rows(kin, goals, q_ready)
    missing = []
    for mod, builder in (("roboticstoolbox", _rtb_rows), ("ikpy", _ikpy_rows)):
        if importlib.util.find_spec(mod) is None:
            missing.append(f"  {mod}: not installed")
            continue
        try:
            if mod == "ikpy":
                rows += builder(kin, goals, q_ready, notes, 5 if quick else COMPARE_RESTARTS)
            else:
                rows += builder(kin, goals, q_ready, notes)
        except Exception as exc:  # an optional library must not hide the rest of the bench
            missing.append(f"  {mod}: FAILED: {type(exc).__name__}: {exc}")
    base = {r["restarts"]: r["med"] for r in rows if r["label"].startswith("cinegen")}
    out.append(f"  {'library / solver':<44} {'restarts':>8} | {'med ms':>8} {'p90 ms':>8} {'mean ms':>8} | "
               f"{'iters':>5} {'us/iter':>7} | {'success':>7} | {'ratio':>7}")
    for r in rows:
        ref = base.get(r["restarts"], base.get(0))
        it = "-" if math.isnan(r["iters"]) else f"{r['iters']:.0f}"
        upi = "-" if math.isnan(r["us_per_iter"]) else f"{r['us_per_iter']:.1f}"
        out.append(f"  {r['label']:<44} {r['restarts']:>8} | {r['med'] * 1e3:>8.3f} {r['p90'] * 1e3:>8.3f} "
                   f"{r['mean'] * 1e3:>8.3f} | {it:>5} {upi:>7} | {r['success'] * 100:>6.1f}% | "
                   f"{r['med'] / ref:>6.2f}x {r['note']}".rstrip())
    out += missing
    out += [f"  {n}" for n in notes]
    out.append("  (restarts = retries allowed, used only while a solve fails; us/iter = total time / total "
               "iterations, all tries included)")
    return out


def run(quick: bool = False) -> str:
    prepare()
    n_step = 300 if quick else 3000
    n_solve = 20 if quick else 50
    out = []
    robots = []
    for path in sorted(glob.glob(str(REPO / "robots" / "*.raff"))):
        doc = load_raff(path)
        stem = Path(path).stem
        if len(doc.robots) > 3:  # a cell of copies (fourarm: four RV-M1): engine_bench runs it
            continue
        for name, robot in doc.robots.items():
            # label by file: two files may hold the same robot (rv-m1, rv-m1-spaceball)
            robots.append((name, robot, stem if len(doc.robots) == 1 else f"{stem}:{name}"))

    out.append("step: one real-time tick while dragging (circle of 10 mm); solve: random reachable targets from "
               "home, success at 1e-6 m / 1e-6 rad (first try, and with up to 10 restarts)")
    out.append(f"{'robot (file)':<16} {'n':>3} {'loops':>5} {'node':>5} {'task':>8} | {'step med us':>11} {'p99 us':>8} "
               f"| {'solve med ms':>12} {'p90 ms':>7} {'iters':>5} {'success':>8} {'w/restarts':>10} | goal")
    panda_goals = None
    for name, robot, label in robots:
        kin = Kinematics(robot)
        node, kind, ts = bench_step(kin, n_step)
        count = 200 if name == "panda" else n_solve
        st, it, rate, goals, gnode = bench_solve(kin, count)
        rate_r = bench_solve(kin, count, restarts=10)[2] if rate < 1 else rate
        if name == "panda":  # the comparison needs full-pose flange targets
            panda_goals = goals if gnode == PANDA_FLANGE_NODE and kind_of(goals) == "pose" else \
                reachable_targets(kin, PANDA_FLANGE_NODE, "pose", count, np.random.default_rng(0))
        goal = ""
        if name in GOALS_US:
            lim = GOALS_US[name][1]
            goal = f"step <= {lim:.0f} us: {'ok' if np.median(ts) * 1e6 <= lim else 'MISSED'}"
        if name == "panda":
            goal += f"; solve <= {PANDA_SOLVE_GOAL_MS} ms: {'ok' if np.median(st) * 1e3 <= PANDA_SOLVE_GOAL_MS else 'MISSED'}"
        out.append(f"{label:<16} {kin.n:>3} {len(kin.loops):>5} {node:>5} {kind:>8} | {np.median(ts) * 1e6:>11.1f} "
                   f"{np.percentile(ts, 99) * 1e6:>8.1f} | {np.median(st) * 1e3:>12.3f} {np.percentile(st, 90) * 1e3:>7.3f} "
                   f"{int(np.median(it)):>5} {rate * 100:>7.1f}% {rate_r * 100:>9.1f}% | {goal}")
    # sparse steps, as inside the running app
    out.append("sparse steps: one new target every 16 ms (a gizmo drag in the app); the caches go cold "
               "between steps unless Solver.rehearse() runs every 2 ms tick")
    out.append(f"  {'robot':<10} | {'back to back us':>15} {'sparse us':>10} {'ratio':>6} | "
               f"{'rehearsed us':>12} {'ratio':>6}")
    for name, robot, label in robots:
        if name not in ("panda", "minidelta"):
            continue
        kin = Kinematics(robot)
        hot = float(np.median(bench_step(kin, n_step)[2])) * 1e6
        cold, warm = bench_sparse_step(kin, 40 if quick else 150)
        out.append(f"  {label:<10} | {hot:>15.1f} {cold:>10.1f} {cold / hot:>5.1f}x | {warm:>12.1f} "
                   f"{warm / hot:>5.1f}x")
    # Panda with restarts (the IK test's protocol)
    panda = {n: r for n, r, _ in robots}.get("panda")
    if panda is not None:
        kin = Kinematics(panda)
        st, it, rate, _, _ = bench_solve(kin, 200, seed=1, restarts=20)
        out.append(f"panda, 200 targets with up to 20 restarts: success {rate * 100:.1f}%, "
                   f"median {np.median(st) * 1e3:.3f} ms, mean {np.mean(st) * 1e3:.3f} ms")

        # batch forward kinematics
        B = 10_000 if quick else 100_000
        Q = np.random.default_rng(0).uniform(kin.limits[:, 0], kin.limits[:, 1], (B, kin.n))
        kin.forward_batch(Q)  # warm (first touch of the output memory)
        dt = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            kin.forward_batch(Q)
            dt = min(dt, time.perf_counter() - t0)
        t0 = time.perf_counter()
        for i in range(2000):
            kin.forward_array(Q[i])
        dt1 = (time.perf_counter() - t0) / 2000
        out.append(f"batch FK (numpy, vectorised): {B} Panda configurations in {dt * 1e3:.1f} ms = "
                   f"{B / dt:,.0f} configurations/s (all {len(kin.nodes)} nodes); single forward_array "
                   f"{dt1 * 1e6:.1f} us")

    # scaling with chain length
    out.append("serial chains (random Kleinfinger parameters, full-pose drag of the tip), a tree and the Stewart "
               "platform (joints):")
    out.append(f"  {'links':>6} | {'step med us':>11} {'p99 us':>8}")
    for n in (6, 24, 96, 384):
        kin = Kinematics(serial_chain(n))
        _, _, ts = bench_step(kin, max(100, n_step // (1 + n // 24)))
        out.append(f"  {n:>6} | {np.median(ts) * 1e6:>11.1f} {np.percentile(ts, 99) * 1e6:>8.1f}")
    tree = Kinematics(tree_robot(4, 24))
    tips = [24 * (b + 1) for b in range(4)]
    ts = bench_multi_step(tree, tips, max(100, n_step // 5))
    out.append(f"  {'96':>6} | {np.median(ts) * 1e6:>11.1f} {np.percentile(ts, 99) * 1e6:>8.1f}   tree: 4 branches x 24 "
               "links, a full-pose target on each of the 4 tips")
    stewart = next((r for n, r, _ in robots if n == "stewart"), None)
    if stewart is not None:
        kin = Kinematics(stewart)
        node, kind, ts = bench_step(kin, max(100, n_step // 4))
        out.append(f"  {kin.n:>6} | {np.median(ts) * 1e6:>11.1f} {np.percentile(ts, 99) * 1e6:>8.1f}   Stewart "
                   f"platform: {len(kin.loops)} loops, {kind} target on node {node}")

    # other libraries
    if panda_goals is not None:
        out += compare_libraries(Kinematics(panda), panda_goals[:50] if quick else panda_goals, quick)
    return "\n".join(out)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
