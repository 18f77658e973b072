"""Missed deadlines of the served app's engine in a process of its own (the default) and as a thread of the app.

`cinegen serve robots/minidelta.raff --engine process` and then `--engine thread` run as
subprocesses, one after the other; each time a headless client drags the platform gizmo on a
10 mm circle in the base plane (one update every 16 ms, as `startup_bench`) and the figure is
the rate the app's GUI engine line shows at the end of the drag (last 1000 ticks at 500 Hz),
with the part missed by short ticks that woke late. The engine thread in the app's process
shares the interpreter lock with viser's event loop, the publisher and the GUI; in a process of
its own it shares only the machine's cores.

    .venv/bin/python benchmarks/process_bench.py [--quick]
"""

from __future__ import annotations

import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import engine_bench  # noqa: E402
import startup_bench  # noqa: E402

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402

GIZMO, PLATFORM = startup_bench.GIZMO, startup_bench.PLATFORM


def _drag_client(c: Client, start: np.ndarray, stop: threading.Event) -> None:
    """Move the gizmo on a 10 mm circle, one update every 16 ms, until `stop`."""
    i = 0
    while not stop.is_set():
        i += 1
        a = 0.05 * i
        T = start.copy()
        T[:3, 3] += 0.01 * np.array([np.cos(a) - 1.0, np.sin(a), 0.0])
        c.drag_update(GIZMO, T)
        time.sleep(0.016)


def served(engine: str, seconds: float, env: dict) -> str:
    """The GUI's missed-deadline rate after `seconds` of a client's drag, with `--engine engine`."""
    with ServerProcess([REPO / "robots" / "minidelta.raff"], startup=600.0, env=env,
                       extra_args=["--engine", engine]) as srv:
        with Client.connect(srv.url) as c:
            c.wait_for_scene()
            c.set_camera()
            c.wait_for(lambda: c.has_node(GIZMO) and c.has_node(PLATFORM), timeout=10, what="the gizmo")
            startup_bench._settle(c)
            stop = threading.Event()
            c.drag_start(GIZMO)
            mover = threading.Thread(target=_drag_client, args=(c, c.pose(GIZMO), stop), daemon=True)
            mover.start()
            try:
                time.sleep(seconds)
                return startup_bench._missed_rate(c)
            finally:
                stop.set()
                mover.join(2.0)
                c.drag_end(GIZMO)


def run(quick: bool = False) -> str:
    seconds = 4.0 if quick else 10.0
    engine_bench.warmup()
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    out = [f"the served app's engine (MiniDelta at 500 Hz, a client dragging every 16 ms for {seconds:g} s): "
           "missed = share of the last 1000 ticks (in brackets: by short ticks that woke late)"]
    for engine in ("process", "thread"):
        out.append(f"--engine {engine + ':':9s} missed {served(engine, seconds, env)}")
    return "\n".join(out)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
