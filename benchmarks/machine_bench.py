"""The machine the figures come from: load, interpreter speed, sleep overshoot and the cost of a
pause (the same Python run back to back and after 2 ms sleeps).

Every other bench's absolute figures scale with these; printed first by `make bench` so that runs
on different machines, or on one machine under different loads, can be compared. Output, not an
assertion.

    .venv/bin/python benchmarks/machine_bench.py
"""

from __future__ import annotations

import os
import platform
import sys
import threading
import time

import numpy as np


def _work() -> int:
    """A few microseconds of plain Python (the size of an engine tick's glue)."""
    acc = 0
    d = {}
    for i in range(200):
        acc += i * i
        d[i & 7] = acc
    return acc + len(d)


def _timed(n: int, pause: float) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        if pause:
            time.sleep(pause)
        t0 = time.perf_counter()
        _work()
        out[i] = time.perf_counter() - t0
    return out


def _sleep_overshoot(n: int, pause: float) -> np.ndarray:
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        time.sleep(pause)
        out[i] = time.perf_counter() - t0 - pause
    return out


def run(quick: bool = False) -> str:
    n = 300 if quick else 1000
    res: dict = {}

    def measure() -> None:  # in a thread of its own, as the engine
        _timed(50, 0.0)
        res["hot"] = _timed(n, 0.0)
        res["paused"] = _timed(n, 0.002)
        res["over"] = _sleep_overshoot(n, 0.002)

    t = threading.Thread(target=measure)
    t.start()
    t.join()
    hot, paused, over = (res[k] * 1e6 for k in ("hot", "paused", "over"))
    load = os.getloadavg()
    return "\n".join([
        f"machine: {os.cpu_count()} CPUs ({platform.processor() or platform.machine()}), Python "
        f"{platform.python_version()}, load {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min)",
        f"the same plain-Python work (~{np.median(hot):.1f} us): back to back median {np.median(hot):.1f} us, "
        f"after each 2 ms sleep median {np.median(paused):.1f} us / p99 {np.percentile(paused, 99):.1f} us "
        f"({np.median(paused) / np.median(hot):.1f}x: what a pause costs the code that follows it)",
        f"a 2 ms sleep overshoots by median {np.median(over):.0f} us / p99 {np.percentile(over, 99):.0f} us / "
        f"max {over.max():.0f} us; over 1.9 ms (a missed 500 Hz deadline by itself): "
        f"{100 * np.mean(over > 1900):.1f} % of sleeps",
    ])


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
