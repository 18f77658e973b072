"""Memory of one served robot: the proportional set size of the app and its engine processes.

`cinegen serve ROBOT` as a subprocess; once its solver is compiled a headless client connects,
drags the last gizmo for two seconds (one update every 16 ms) and stays connected; then each
process of the server (the app and its children: the engine processes) is read from
/proc/PID/smaps_rollup. PSS shares each page among the processes that map it (numpy's and numba's
libraries count once in the sum); RSS counts them in each. Output, not an assertion (target:
<= 300 MB in all for one robot).

    .venv/bin/python benchmarks/memory_bench.py [robots/minidelta.raff ...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app.client import Client  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402


def rollup(pid: int) -> dict[str, int]:
    """{"Pss": kB, "Rss": kB, ...} of one process."""
    out = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
        key, value = line.split(":", 1)
        out[key] = int(value.split()[0])
    return out


def children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        path = task / "children"
        if path.exists():
            kids += [int(k) for k in path.read_text().split()]
    return kids


def label(pid: int) -> str:
    cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    text = " ".join(c.decode(errors="replace") for c in cmd if c)
    return "engine process" if "cinegen_app.engine.host" in text else "app"


def measure(robot: str) -> str:
    with ServerProcess([robot], cwd=REPO) as srv, Client.connect(srv.url) as c:
        c.wait_for_scene()
        name = c.robots()[0]
        gizmo = f"/robots/{name}/gizmos/{c.gizmos(name)[-1]}"
        start = c.pose(gizmo)
        c.drag_start(gizmo)
        for i in range(125):
            target = start.copy()
            a = 2 * np.pi * i / 125
            target[:3, 3] += 0.01 * np.array([np.cos(a) - 1.0, np.sin(a), 0.0])
            c.drag_update(gizmo, target)
            time.sleep(0.016)
        c.drag_end(gizmo)
        time.sleep(1.0)
        pids = [srv.proc.pid, *children(srv.proc.pid)]
        rows = [(pid, label(pid), rollup(pid)) for pid in pids]
    total = sum(r["Pss"] for _, _, r in rows) / 1024
    lines = [f"memory of {Path(robot).name} served, a client connected after a drag: {total:.0f} MB PSS in all "
             f"(target <= 300 MB)"]
    for pid, what, r in rows:
        lines.append(f"  {what:<15} PSS {r['Pss'] / 1024:6.0f} MB   RSS {r['Rss'] / 1024:6.0f} MB   "
                     f"private {(r.get('Private_Clean', 0) + r.get('Private_Dirty', 0)) / 1024:6.0f} MB")
    return "\n".join(lines)


def run(quick: bool = False) -> str:
    """`make bench` entry: the MiniDelta and the Panda."""
    return "\n".join(measure(str(REPO / "robots" / r)) for r in ("minidelta.raff", "panda.raff"))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    for robot in argv or [str(REPO / "robots" / "minidelta.raff")]:
        print(measure(robot))
    return 0


if __name__ == "__main__":
    sys.exit(main())
