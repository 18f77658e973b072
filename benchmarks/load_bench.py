"""A shared session under load: 10 viewers + 1 operator on `cinegen serve --token`, then a flooding client.

Starts `cinegen serve ROBOT --token T` on a free loopback port, connects 10 headless viewers
(no token) and 1 operator (token), and for `--minutes` (default 1) measures:

- engine rate and missed-deadline rate (from the app's engine status text, read by the operator);
- operator round trip: one gizmo update (+-1 mm, alternating) -> the first published pose of
  its link that moved toward it (client clock), median / p95;
- display frames per second each viewer receives (min / median over the viewers);
- server RSS (from /proc) every 5 s.

Then `--flood-seconds` (default 20) with one more client flooding: 10,000 gizmo updates a second,
then huge GUI values, then malformed messages (reconnecting whenever the server disconnects it),
the same figures measured meanwhile. Output, not an assertion.

    .venv/bin/python benchmarks/load_bench.py [robots/panda.raff] [--minutes 5] [--flood-seconds 20]
"""

from __future__ import annotations

import argparse
import re
import sys
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from cinegen_app.client import Client, ClientError  # noqa: E402
from cinegen_app.testing import ServerProcess  # noqa: E402

TOKEN = "load-bench-operator-token"
VIEWERS = 10
FLOOD_RATE = 10_000


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def engine_figures(c: Client) -> tuple[float, int] | None:
    """(engine rate Hz, missed deadlines so far) from the status text."""
    for t in c.gui_texts():
        m = re.search(r"\*\*Engine\*\*\s*([\d.]+)\s*/\s*[\d.]+\s*Hz", t)
        k = re.search(r"missed deadlines[^·]*·\s*(\d+) since start", t)
        if m and k:
            return float(m.group(1)), int(k.group(1))
    return None


class Operator:
    """Round trips of one-gizmo-update -> first moved link pose, continuously, in a thread."""

    def __init__(self, url: str):
        self.c = Client.connect(url, token=TOKEN)
        self.c.wait_for_scene()
        robot = self.c.robots()[0]
        gid = self.c.gizmos(robot)[-1]
        self.gizmo, self.link = f"/robots/{robot}/gizmos/{gid}", f"/robots/{robot}/links/{gid}"
        self.samples: list[tuple[float, float]] = []  # (time, round trip s)
        self.misses = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        c = self.c
        time.sleep(0.3)
        base = c.pose(self.gizmo)
        c.drag_start(self.gizmo)
        i = 0
        while not self.stop.is_set():
            target = base.copy()
            target[0, 3] += 0.001 if i % 2 == 0 else 0.0
            i += 1
            before = c.pose(self.link)[:3, 3]
            d = target[:3, 3] - before
            k0 = c.pose_updates(self.link)
            t0 = time.perf_counter()
            try:
                c.drag_update(self.gizmo, target)
                c.wait_for(lambda: c.pose_updates(self.link) > k0
                           and float(np.dot(c.pose(self.link)[:3, 3] - before, d)) > 1e-7, timeout=1.0)
                self.samples.append((time.monotonic(), c.node(self.link).pose_time - t0))
            except ClientError:
                self.misses += 1
            time.sleep(0.02)
        c.drag_end(self.gizmo)


def viewers(url: str, n: int) -> list[Client]:
    out = []
    for _ in range(n):
        c = Client.connect(url)
        c.wait_for_scene()
        out.append(c)
    return out


def flooder(url: str, stop: threading.Event, kind: str, gizmo: str, stats: dict) -> None:
    """Flood until `stop`: reconnect whenever the server closes the socket."""
    big = "x" * 500_000
    while not stop.is_set():
        try:
            c = Client.connect(url)
        except ClientError:
            time.sleep(0.1)
            continue
        stats["connections"] += 1
        try:
            t_next = time.perf_counter()
            while not stop.is_set():
                if kind == "gizmo":  # 10,000 a second in batches of 100
                    for _ in range(100):
                        c.send({"type": "TransformControlsUpdateMessage", "name": gizmo, "wxyz": [1.0, 0.0, 0.0, 0.0],
                                "position": [0.3, 0.3, 0.3], "owner": ""})
                    stats["sent"] += 100
                    t_next += 100 / FLOOD_RATE
                elif kind == "huge":
                    c.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"value": big}})
                    stats["sent"] += 1
                    t_next += 0.01
                else:  # malformed: an unknown field, a wrong type
                    c.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"label": "hacked"}})
                    c.send({"type": "TransformControlsUpdateMessage", "name": gizmo, "nonsense": 1})
                    stats["sent"] += 2
                    t_next += 0.001
                wait = t_next - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
        except ClientError:
            stats["disconnects"] += 1
        finally:
            c.close()


def phase(name: str, seconds: float, srv: ServerProcess, op: Operator, views: list[Client]) -> dict:
    t0 = time.monotonic()
    n0 = len(op.samples)
    f0 = [v.frames for v in views]
    e0 = engine_figures(op.c)
    rss = []
    rates = []
    while time.monotonic() - t0 < seconds:
        time.sleep(min(5.0, max(0.1, seconds - (time.monotonic() - t0))))
        rss.append((time.monotonic() - t0, rss_mb(srv.proc.pid)))
        e = engine_figures(op.c)
        if e:
            rates.append(e[0])
    dt = time.monotonic() - t0
    e1 = engine_figures(op.c)
    rt = np.array([s for _, s in op.samples[n0:]]) * 1e3
    fps = [(v.frames - a) / dt for v, a in zip(views, f0)]
    rate = float(np.median(rates)) if rates else float("nan")
    missed = (e1[1] - e0[1]) if (e0 and e1) else -1
    return {"name": name, "seconds": dt, "rate": rate, "missed": missed,
            "missed_pct": 100.0 * missed / max(1.0, rate * dt), "rt_n": rt.size,
            "rt_median": float(np.median(rt)) if rt.size else float("nan"),
            "rt_p95": float(np.percentile(rt, 95)) if rt.size else float("nan"),
            "fps_min": min(fps) if fps else 0.0, "fps_median": float(np.median(fps)) if fps else 0.0,
            "rss": rss}


def fmt(r: dict) -> str:
    rss = " ".join(f"{t:.0f}s:{m:.0f}" for t, m in r["rss"])
    return (f"{r['name']:<18} {r['seconds']:5.0f} s  engine {r['rate']:6.1f} Hz  missed {r['missed']:5d} "
            f"({r['missed_pct']:.2f} %)  operator rt median {r['rt_median']:5.2f} ms p95 {r['rt_p95']:5.2f} ms "
            f"(n={r['rt_n']})  viewer fps min {r['fps_min']:4.1f} median {r['fps_median']:4.1f}\n"
            f"{'':<18} server RSS MB {rss}")


def run(quick: bool = False, robot: str = "robots/panda.raff", minutes: float = 1.0, flood_seconds: float = 20.0,
        n_viewers: int = VIEWERS) -> str:
    if quick:
        minutes, flood_seconds = 0.25, 9.0
    lines = []
    with ServerProcess([REPO / robot], extra_args=["--token", TOKEN], cwd=REPO) as srv:
        views = viewers(srv.url, n_viewers)
        op = Operator(srv.url)
        op.c.wait_for(lambda: engine_figures(op.c) is not None, 10, "the engine status text")
        op.thread.start()
        try:
            lines.append(fmt(phase(f"{n_viewers} viewers + 1 op", 60.0 * minutes, srv, op, views)))
            for kind in ("gizmo", "huge", "malformed"):
                stop = threading.Event()
                stats = {"connections": 0, "disconnects": 0, "sent": 0}
                t = threading.Thread(target=flooder, args=(srv.url, stop, kind, op.gizmo, stats), daemon=True)
                t.start()
                r = phase(f"flood {kind}", flood_seconds / 3.0, srv, op, views)
                stop.set()
                t.join(10)
                lines.append(fmt(r))
                lines.append(f"{'':<18} flooder: {stats['sent']} messages sent "
                             f"({stats['sent'] / r['seconds']:.0f}/s), {stats['connections']} connections, "
                             f"{stats['disconnects']} disconnected by the server")
            lines.append(fmt(phase("after the floods", 10.0, srv, op, views)))
        finally:
            op.stop.set()
            op.thread.join(5)
            op.c.close()
            for v in views:
                v.close()
        lines.append(f"operator round trips missed (no pose within 1 s): {op.misses}")
    return f"== load_bench ({n_viewers} viewers + 1 operator, cinegen serve --token)\n" + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", nargs="?", default="robots/panda.raff")
    ap.add_argument("--minutes", type=float, default=1.0, help="load phase length (default 1; 5 for memory)")
    ap.add_argument("--flood-seconds", type=float, default=20.0, help="flood phases, in all (default 20)")
    ap.add_argument("--viewers", type=int, default=VIEWERS, help=f"headless viewers (default {VIEWERS})")
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    print(run(a.quick, a.robot, a.minutes, a.flood_seconds, a.viewers), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
