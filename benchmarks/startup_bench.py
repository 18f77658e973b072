"""Start-up benchmark: `cinegen serve` to an interactive page, first-drag latency, missed deadlines
during a scripted drag, with a cold (fresh CINEGEN_CACHE_DIR) and a warm kernel cache.

For each cache state: the server is started as a subprocess (`testing.ServerProcess`, MiniDelta);
"page" is the time until it printed its URL and a headless client got a scene with the robot;
"solver ready" is what the server printed when its background preparation ended. A client then
drags the platform gizmo: "first drag" is the first gizmo update to the first platform pose
published back, "later drags" the median of the next updates (one every 16 ms, as viser sends
them while the mouse moves, for `DRAG_S`); "missed" is the rate the GUI's engine line shows at
the end of the drag (share of the last 1000 engine ticks at 500 Hz that missed their deadline).

    .venv/bin/python benchmarks/startup_bench.py [--quick]
    CINEGEN_BENCH_FRESH_CLONE=1 .venv/bin/python benchmarks/startup_bench.py   # + `make run` on a fresh clone

With CINEGEN_BENCH_FRESH_CLONE=1 it also clones this checkout (HEAD) into a temporary directory
and times `make run` there twice (a new .venv from the local package index / pip cache and a
fresh kernel cache, then again): until "CINEGEN serving" is printed (a few minutes: opt-in).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402

ROOT = "/robots/minidelta"
GIZMO = f"{ROOT}/gizmos/30"
PLATFORM = f"{ROOT}/links/30"
DRAG_S = 4.0


def _wait_update(c: Client, n0: int, timeout: float, moved_from=None) -> float:
    """Seconds until the platform pose is published again (and, with moved_from, moved off it
    by more than 0.1 mm: the solver's answer, not an unrelated publish)."""
    t0 = time.perf_counter()
    if moved_from is None:
        pred = lambda: c.pose_updates(PLATFORM) > n0  # noqa: E731
    else:
        pred = lambda: np.linalg.norm(c.pose(PLATFORM)[:3, 3] - moved_from[:3, 3]) > 1e-4  # noqa: E731
    c.wait_for(pred, timeout=timeout, what="a published platform pose")
    return time.perf_counter() - t0


def _settle(c: Client, quiet: float = 0.5, timeout: float = 20.0) -> None:
    """Wait until no platform pose arrived for `quiet` s."""
    t_end = time.monotonic() + timeout
    n, since = c.pose_updates(PLATFORM), time.monotonic()
    while time.monotonic() < t_end and time.monotonic() - since < quiet:
        time.sleep(0.02)
        if c.pose_updates(PLATFORM) != n:
            n, since = c.pose_updates(PLATFORM), time.monotonic()


def _missed_rate(c: Client) -> str:
    """The GUI's missed-deadline rate, with the part missed by short ticks that woke late."""
    for text in c.gui_texts():
        m = re.search(r"missed deadlines ([0-9.]+) % of ticks", str(text))
        if m:
            late = re.search(r"([0-9.]+) % by short ticks that woke late", str(text))
            return f"{float(m.group(1)):.2f} %" + (f" ({float(late.group(1)):.2f} % woke late)" if late else "")
    return "?"


def one_start(cache: str, drag_s: float) -> dict:
    env = dict(os.environ, CINEGEN_CACHE_DIR=cache, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    t0 = time.monotonic()
    with ServerProcess([REPO / "robots" / "minidelta.raff"], startup=600.0, env=env, compiled=False) as srv:
        page = time.monotonic() - t0
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            c.set_camera()
            c.wait_for(lambda: c.has_node(GIZMO) and c.has_node(PLATFORM), timeout=10, what="the gizmo")
            _settle(c)
            start = c.pose(PLATFORM)
            c.drag_start(GIZMO)
            try:
                T = start.copy()
                T[:3, 3] += (0.002, 0.0, 0.0)
                n0 = c.pose_updates(PLATFORM)
                c.drag_update(GIZMO, T)
                first = _wait_update(c, n0, 120.0, moved_from=start)
                first_compiling = not srv.compiled  # answered by the plain-Python solver
                srv.wait_compiled(900.0)
                compiled = time.monotonic() - t0
                later = []
                t_end = time.monotonic() + drag_s
                i = 0
                while time.monotonic() < t_end:
                    i += 1
                    a = 0.05 * i
                    T = start.copy()
                    T[:3, 3] += 0.01 * np.array([np.cos(a) - 1.0, np.sin(a), 0.0]) + (0.002, 0.0, 0.0)
                    n0 = c.pose_updates(PLATFORM)
                    c.drag_update(GIZMO, T)
                    try:
                        later.append(_wait_update(c, n0, 1.0))
                    except Exception:
                        pass
                    time.sleep(0.016)
                time.sleep(0.6)  # one GUI refresh of the engine line
                missed = _missed_rate(c)
            finally:
                c.drag_end(GIZMO)
    return {"page": page, "compiled": compiled, "first": first, "first_compiling": first_compiling,
            "later": float(np.median(later)) if later else float("nan"), "n": len(later), "missed": missed}


def make_run(clone: Path, cache: str, port: int, timeout: float = 900.0) -> tuple[float, float]:
    """`make run` in `clone` until it prints its URL line: (seconds, the solver preparation's)."""
    env = dict(os.environ, CINEGEN_CACHE_DIR=cache)
    env.pop("PYTHONPATH", None)
    t0 = time.monotonic()
    proc = subprocess.Popen(["make", "run", f"PORT={port}"], cwd=clone, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    ready = float("nan")
    try:
        for line in proc.stdout:
            m = re.search(r"solver ready \(([0-9.]+) s\)", line)
            if m:
                ready = float(m.group(1))
            if "CINEGEN serving" in line:
                return time.monotonic() - t0, ready
            if time.monotonic() - t0 > timeout:
                break
        raise RuntimeError(f"`make run` in {clone} printed no URL")
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5)


def fresh_clone() -> list[str]:
    out = []
    with tempfile.TemporaryDirectory(prefix="cinegen-clone-") as tmp:
        clone = Path(tmp) / "cinegen"
        subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
        cache = str(Path(tmp) / "cache")
        for label in ("first (new .venv, cold cache)", "second"):
            seconds, ready = make_run(clone, cache, 18000 + os.getpid() % 1000)
            out.append(f"`make run` on a fresh clone, {label}: URL after {seconds:.1f} s (solver ready {ready:.1f} s)")
    return out


def run(quick: bool = False) -> str:
    drag_s = 2.5 if quick else DRAG_S
    out = ["start-up: `cinegen serve robots/minidelta.raff` (subprocess) to a page with the robot drawn and "
           "draggable; first gizmo update -> first published platform pose (while the kernels compile: the "
           "plain-Python solver); 'compiled' = the server's \"solver compiled\" line, s after start; later updates "
           "every 16 ms, compiled; missed = the GUI's engine line at the end of the drag (last 1000 ticks at 500 Hz; "
           "in brackets the part missed by short ticks that woke late)"]
    out.append(f"{'kernel cache':<14} | {'page s':>7} | {'first drag ms':>13} {'(compiling)':>11} | {'compiled s':>10} | "
               f"{'later drags med ms':>18} {'updates':>7} | {'missed':>7}")
    with tempfile.TemporaryDirectory(prefix="cinegen-cache-") as cache:
        for label in ("cold (fresh)", "warm"):
            r = one_start(cache, drag_s)
            out.append(f"{label:<14} | {r['page']:>7.1f} | {r['first'] * 1e3:>13.1f} {str(r['first_compiling']):>11} | "
                       f"{r['compiled']:>10.1f} | {r['later'] * 1e3:>18.1f} {r['n']:>7} | {r['missed']:>7}")
    if os.environ.get("CINEGEN_BENCH_FRESH_CLONE") == "1":
        out += fresh_clone()
    else:
        out.append("(`make run` on a fresh clone: set CINEGEN_BENCH_FRESH_CLONE=1, a few minutes)")
    return "\n".join(out)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
