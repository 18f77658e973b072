"""Plots benchmark: the engine's rate and step times with the Plots panel on and off, and what
one chart sample / push costs the plot thread.

In-process: the app on a viser server (127.0.0.1, free port), one headless client that keeps the
gizmo moving in a 20 mm circle (a new pose every 16 ms, viser's display cadence) and receives
everything the server sends (charts included). For each mode ("off": every chart off, "all": every
chart on) the engine statistics are reset, the drag runs `--seconds`, and the figures printed are
the engine's own: rate, solver step median / p99, missed deadlines. Output, not an assertion.

    .venv/bin/python benchmarks/plots_bench.py [robots/panda.raff] [--seconds 8]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import viser  # noqa: E402

from cinegen_app import load_raff  # noqa: E402
from cinegen_app.client import Client  # noqa: E402
from cinegen_app.scene.app import App, Source  # noqa: E402
from cinegen_app.scene.charts.plots import CHARTS  # noqa: E402


def drag_for(c: Client, giz: str, seconds: float) -> None:
    start = c.pose(giz)
    c.drag_start(giz)
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < seconds:
            a = 2 * math.pi * (time.monotonic() - t0) / 2.0
            T = start.copy()
            T[:3, 3] += 0.02 * np.array([math.cos(a) - 1.0, math.sin(a), 0.0])
            c.drag_update(giz, T, strict=False)
            time.sleep(0.016)
    finally:
        c.drag_end(giz)


def plot_costs(plots, n: int = 200) -> tuple[float, float]:
    """Median µs of one sample() and one push() (all charts on), timed in this thread."""
    ts, tp = [], []
    for _ in range(n):
        t = time.perf_counter()
        plots.sample()
        ts.append(time.perf_counter() - t)
        t = time.perf_counter()
        plots.push()
        tp.append(time.perf_counter() - t)
    return float(np.median(ts) * 1e6), float(np.median(tp) * 1e6)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", nargs="?", default=str(REPO / "robots" / "panda.raff"))
    ap.add_argument("--seconds", type=float, default=8.0)
    args = ap.parse_args(argv)
    path = Path(args.robot)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source(path.name, path, load_raff(path))], rate=500, watch=False)
    try:
        v = app.robots[0]
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as c:
            c.wait_for_scene()
            giz = f"/robots/{v.name}/gizmos/{sorted(v.constraints)[-1]}"
            for mode in ("off", "all", "off", "all"):
                for name in CHARTS:
                    app.plots.set_enabled(name, mode == "all")
                time.sleep(0.5)
                v.engine.reset_stats()
                pushes0 = app.plots.pushes
                drag_for(c, giz, args.seconds)
                st = v.engine.stats
                print(f"plots {mode:3s}: engine {st.rate_hz:.0f} / {st.target_rate_hz:.0f} Hz · solver step "
                      f"median {st.solve_median_us:.0f} µs · p99 {st.solve_p99_us:.0f} µs · tick p99 "
                      f"{st.step_p99_us:.0f} µs · missed deadlines {st.missed} · chart pushes "
                      f"{app.plots.pushes - pushes0}")
            s_us, p_us = plot_costs(app.plots)
            print(f"plot thread (all charts, {len(v.joints)} joints): sample {s_us:.0f} µs, push {p_us:.0f} µs "
                  f"(median; {app.plots.sample_hz:.0f} samples and {app.plots.push_hz:.0f} pushes a second)")
    finally:
        app.close()
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
