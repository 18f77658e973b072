"""Round trip on loopback: one gizmo update from a websocket client -> the first published link pose
that reflects it.

Starts `cinegen serve ROBOT` as a subprocess on a free port, connects the headless client, grabs a
gizmo, and repeatedly moves it by +-1 mm along x (alternating, so the robot stays where it is). For
each update it times, on the client's clock (time.perf_counter, stamped by the reader thread when the
frame arrives):

- first:  the first published pose of the gizmo's link that moved toward the new target;
- settle: the first published pose within 0.1 mm of the new target.

Prints median and p95 of both (target: first <= 5 ms). Output, not an assertion.

    .venv/bin/python benchmarks/roundtrip_bench.py [robots/panda.raff] [--n 200] [--json] [--record] [--plots all|off]

--plots all turns every chart of the Plots panel on ("Plot joints" ... "Plot engine"), --plots off
turns them all off (the default leaves the app's default charts on).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app.client import Client, ClientError  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402


PLOT_CHECKBOXES = ("Plot joints", "Plot velocities", "Plot errors", "Plot σ_min", "Plot engine")


def set_plots(c: Client, mode: str | None) -> None:
    """All charts on ("all") or off ("off"); None leaves the app's defaults."""
    if mode is None:
        return
    for label in PLOT_CHECKBOXES:
        c.set_value(label, mode == "all")


def measure(url: str, n: int = 200, robot: str | None = None, gizmo: str | None = None, step: float = 0.001,
            gap: float = 0.005, plots: str | None = None) -> dict:
    """Time `n` updates sent `gap` s (plus jitter) after the previous one settled."""
    with Client.connect(url) as c:
        c.wait_for_scene()
        set_plots(c, plots)
        robot = robot or c.robots()[0]
        gid = gizmo or c.gizmos(robot)[-1]
        gname = f"/robots/{robot}/gizmos/{gid}"
        lname = f"/robots/{robot}/links/{gid}"
        if not c.has_node(lname):
            raise ClientError(f"gizmo {gname} has no link node {lname}")
        time.sleep(0.3)  # let the robot settle at home
        base = c.pose(gname)
        first, settle, misses = [], [], 0
        c.drag_start(gname)
        try:
            for i in range(n + 10):
                target = base.copy()
                target[0, 3] += step if i % 2 == 0 else 0.0
                before = c.pose(lname)[:3, 3]
                direction = target[:3, 3] - before
                k0 = c.pose_updates(lname)
                t0 = time.perf_counter()
                c.drag_update(gname, target)
                try:
                    c.wait_for(
                        lambda: c.pose_updates(lname) > k0 and float(np.dot(c.pose(lname)[:3, 3] - before, direction)) > 1e-7,
                        timeout=1.0,
                    )
                    t1 = c.node(lname).pose_time
                    c.wait_for(lambda: np.linalg.norm(c.pose(lname)[:3, 3] - target[:3, 3]) < 1e-4, timeout=1.0)
                    t2 = c.node(lname).pose_time
                except ClientError:
                    misses += 1
                    continue
                if i >= 10:  # warm-up
                    first.append((t1 - t0) * 1e3)
                    settle.append((t2 - t0) * 1e3)
                time.sleep(gap * (0.5 + np.random.default_rng(i).random()))  # jitter: desynchronise from the server clocks
        finally:
            c.drag_end(gname)
    f, s = np.array(first), np.array(settle)
    return {
        "robot": robot,
        "gizmo": gname,
        "gap_ms": gap * 1e3,
        "plots": plots or "default",
        "samples": int(f.size),
        "misses": misses,
        "first_median_ms": float(np.median(f)) if f.size else float("nan"),
        "first_p95_ms": float(np.percentile(f, 95)) if f.size else float("nan"),
        "settle_median_ms": float(np.median(s)) if s.size else float("nan"),
        "settle_p95_ms": float(np.percentile(s, 95)) if s.size else float("nan"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", nargs="?", default=str(REPO / "robots" / "panda.raff"))
    ap.add_argument("--n", type=int, default=200, help="timed updates (default 200)")
    ap.add_argument("--url", default=None, help="measure a server that is already running instead")
    ap.add_argument("--json", action="store_true", help="print one JSON line per cadence")
    ap.add_argument("--record", action="store_true",
                    help="measure while the server records the session (cinegen serve --record DIR)")
    ap.add_argument("--plots", choices=("all", "off"), default=None, help="every chart on, or every chart off")
    ap.add_argument("--engine", choices=("process", "thread"), default="process", help="cinegen serve --engine")
    args = ap.parse_args(argv)
    # two cadences: updates back to back (a script), and the browser's (it throttles gizmo updates to 50 ms)
    cadences = [(0.005, args.n), (0.050, max(20, args.n // 2))]
    if args.url:
        results = [measure(args.url, n, gap=gap, plots=args.plots) for gap, n in cadences]
    else:
        with recording_server(args.robot, args.record, args.engine) as srv:
            results = [measure(srv.url, n, gap=gap, plots=args.plots) for gap, n in cadences]
    for res in results:
        res["record"] = args.record
        report(res, args.json)
    return 0


@contextlib.contextmanager
def recording_server(robot: str, record: bool, engine: str = "process"):
    """`cinegen serve ROBOT --engine ENGINE`, with `--record TMPDIR` when `record` (the file is thrown away)."""
    with tempfile.TemporaryDirectory() as tmp:
        extra = (["--record", tmp] if record else []) + ["--engine", engine]
        with ServerProcess([robot], cwd=REPO, extra_args=extra) as srv:
            yield srv


def run(quick: bool = False) -> str:
    """`make bench` entry: Panda and MiniDelta, browser cadence and back-to-back; the MiniDelta
    back-to-back again while recording."""
    n = 40 if quick else 200
    lines = []
    for robot, record in (("panda.raff", False), ("minidelta.raff", False), ("minidelta.raff", True)):
        with recording_server(str(REPO / "robots" / robot), record) as srv:
            cadences = ((0.005, n),) if record else ((0.050, max(20, n // 2)), (0.005, n))
            for gap, count in cadences:
                res = measure(srv.url, count, gap=gap)
                res["record"] = record
                lines.append(format_result(res))
    return "\n".join(lines)


def format_result(res: dict) -> str:
    rec = ", recording" if res.get("record") else ""
    return (f"round trip gizmo update -> published pose ({res['robot']}, {res['gizmo']}, updates ~{res['gap_ms']:.0f} ms "
            f"apart, {res['samples']} samples, {res['misses']} missed{rec}, plots {res.get('plots', 'default')})\n"
            f"  first pose that reflects it: median {res['first_median_ms']:.2f} ms, p95 {res['first_p95_ms']:.2f} ms "
            f"(target <= 5 ms)\n"
            f"  pose within 0.1 mm of target: median {res['settle_median_ms']:.2f} ms, p95 {res['settle_p95_ms']:.2f} ms")


def report(res: dict, as_json: bool = False) -> None:
    print(json.dumps(res) if as_json else format_result(res))


if __name__ == "__main__":
    sys.exit(main())
