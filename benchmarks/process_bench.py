"""Missed deadlines of the served app's engine beside an engine in a process of its own, at the same time.

`cinegen serve robots/minidelta.raff` runs as a subprocess and a headless client drags its
platform gizmo on a 10 mm circle in the base plane (one update every 16 ms, as `startup_bench`);
meanwhile this process runs a second MiniDelta engine (`engine_bench.drag`: the engine thread at
500 Hz, a gizmo pose every 16 ms along `engine_bench.circle`, the same circle with +-3 mm of
height, no viser) on the same loaded machine. The served drag stays in the plane on purpose:
along `engine_bench.circle` the served app works much harder (both engines then missed 15-26 %,
the machine's two cores saturated), and the comparison would measure that load instead of the
interpreter lock. "served" is the rate the app's GUI engine line shows at the end of the
drag (last 1000 ticks), "own process" the second engine's `stats`; each with the part missed by
short ticks that woke late. The two share the machine's cores but not an interpreter lock: the
difference is what the served app's other threads (viser's event loop, the publisher, the GUI)
cost the engine through that lock.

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


def run(quick: bool = False) -> str:
    seconds = 4.0 if quick else 10.0
    engine_bench.warmup()
    env = dict(os.environ, PYTHONPATH=str(REPO), NUMBA_NUM_THREADS="1")
    out = ["the served app's engine (MiniDelta, a client dragging every 16 ms) and, at the same time on the same "
           "machine, a MiniDelta engine in a process of its own (no viser, engine_bench's drag); missed = share of "
           "the last 1000 ticks at 500 Hz (in brackets: by short ticks that woke late)"]
    with ServerProcess([REPO / "robots" / "minidelta.raff"], startup=600.0, env=env) as srv:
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
                time.sleep(1.0)  # the served engine's window fills with drag ticks first
                own = engine_bench.drag(REPO / "robots" / "minidelta.raff", 30, 3, 0, 0.016, seconds)
                time.sleep(0.6)  # one GUI refresh of the engine line
                served = startup_bench._missed_rate(c)
            finally:
                stop.set()
                mover.join(2.0)
                c.drag_end(GIZMO)
    out.append(f"served app:      missed {served}")
    out.append(f"own process:     missed {own.missed_rate * 100:.2f} % ({own.missed_late_rate * 100:.2f} % woke late), "
               f"{own.rate_hz:.0f} Hz, step median {own.solve_median_us:.0f} us, {own.solve_count} steps")
    return "\n".join(out)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
