"""Where a gizmo update's round trip goes: the stages inside the server, timed on its own clock.

Serves the robot with probes on each stage (this module run as the server: `--serve`, the app's
functions wrapped, nothing of the app changed), drives it like `roundtrip_bench` (updates back to
back, then at the browser's cadence), and prints, per stage, the median and p95 time from the
gizmo callback receiving the update (`GizmoSensor.push_pose`) to the first time that stage is
reached after it:

- readings sent:   `ProcessEngine` sends the reading to the engine process;
- host received:   the engine process's main thread applies the readings command;
- host tick:       its engine thread starts the tick that takes the reading;
- host step done:  the step (and the singularity guard before it) is done;
- host sent:       its sender thread sends the step back;
- step applied:    the engine process's step is back in the app (`ProcessEngine._apply`);
- publish start:   the publisher thread starts its batch;
- sources done:    every source (links, gizmos, ghosts...) has queued its poses;
- flushed:         `server.flush()` returned (viser's event loop sends from here);

beside the client's own round trip (update sent → first pose received). The rest of the client's
figure is outside these stages: the websocket, viser's event loop and thread pool, both ways.
Output, not an assertion.

    .venv/bin/python benchmarks/roundtrip_stages.py [robots/panda.raff] [--n 100]
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

STAGES = ("readings sent", "host received", "host tick", "host step done", "host sent", "step applied",
          "publish start", "sources done", "flushed")


def _probe_host(argv: list[str], out: str) -> int:
    """An engine process with marks on its stages (perf_counter is CLOCK_MONOTONIC on Linux: one
    clock for both processes), written to `out` at exit."""
    marks: list[tuple[str, float]] = []
    from cinegen_app.engine import core, host
    from cinegen_app.engine.protocol import Command, Reply

    readings = host.COMMANDS[Command.READINGS]

    def c_readings(h, *args):
        marks.append(("host received", time.perf_counter()))
        return readings(h, *args)
    host.COMMANDS[Command.READINGS] = c_readings
    tick, on_step, send = core.Engine._tick_inner, host.Host._on_step, host.Host._send

    def tick_inner(self):
        marks.append(("host tick", time.perf_counter()))
        return tick(self)

    def step_done(self, *args):
        marks.append(("host step done", time.perf_counter()))
        return on_step(self, *args)

    def sent(self, batch):
        if any(item and item[0] == Reply.STEP.value for item in batch):
            marks.append(("host sent", time.perf_counter()))
        return send(self, batch)
    core.Engine._tick_inner, host.Host._on_step, host.Host._send = tick_inner, step_done, sent
    atexit.register(lambda: Path(out).write_text(json.dumps(marks)))
    return host.main(argv)


def _probe_and_serve(argv: list[str], out: str) -> int:
    """The server side: wrap the stage functions, then `cinegen serve`; the marks go to `out` at exit."""
    marks: list[tuple[str, float]] = []

    def wrap(cls, name, stage, when=None):
        original = getattr(cls, name)

        def probed(self, *args, **kwargs):
            if when is None or when(args):
                marks.append((stage, time.perf_counter()))
            return original(self, *args, **kwargs)
        setattr(cls, name, probed)

    from cinegen_app.engine.protocol import Command
    from cinegen_app.engine.remote import ProcessEngine
    from cinegen_app.scene.drawing import publisher
    from cinegen_app.sensors.gizmo import GizmoSensor

    wrap(GizmoSensor, "push_pose", "push")
    import subprocess

    from cinegen_app.engine import remote

    class ProbedHosts:  # remote's `subprocess`, starting probed engine processes
        def __getattr__(self, name):
            return getattr(subprocess, name)

        def Popen(self, args, *rest, **kwargs):  # noqa: N802 - subprocess's name
            if "cinegen_app.engine.host" in args:
                i = list(args).index("-m")
                args = [*args[:i], str(Path(__file__).resolve()), "--host", out + f".host{len(hosts)}", *args[i + 2:]]
                hosts.append(args[i + 2])
            return subprocess.Popen(args, *rest, **kwargs)
    hosts: list[str] = []
    remote.subprocess = ProbedHosts()
    wrap(ProcessEngine, "_send", "readings sent", when=lambda a: a and a[0] == Command.READINGS)
    wrap(ProcessEngine, "_apply", "step applied")

    wrap(publisher.Publisher, "publish_once", "publish start")
    import viser

    flush = viser.ViserServer.flush

    def flushed(self, *args, **kwargs):  # the publisher flushes once its sources have queued
        marks.append(("sources done", time.perf_counter()))
        out = flush(self, *args, **kwargs)
        marks.append(("flushed", time.perf_counter()))
        return out
    viser.ViserServer.flush = flushed

    atexit.register(lambda: Path(out).write_text(json.dumps(marks)))
    from cinegen_app.cli import main
    return int(main(argv) or 0)


def stage_times(marks: list[tuple[str, float]], horizon_s: float = 0.05) -> dict[str, list[float]]:
    """Per stage, ms from each push to the first mark of that stage after it (within `horizon_s`)."""
    by_stage: dict[str, list[float]] = {s: [] for s in STAGES}
    marks = sorted(marks, key=lambda m: m[1])
    pushes = [t for s, t in marks if s == "push"]
    for stage in STAGES:
        times = [t for s, t in marks if s == stage]
        j = 0
        for tp in pushes:
            while j < len(times) and times[j] < tp:
                j += 1
            if j < len(times) and times[j] - tp < horizon_s:
                by_stage[stage].append((times[j] - tp) * 1e3)
    return by_stage


def measure(robot: str, n: int) -> str:
    import numpy as np

    import roundtrip_bench
    from cinegen_app.testing import ServerProcess

    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "marks.json")
        program = [sys.executable, str(Path(__file__).resolve()), "--serve", out]
        with ServerProcess([robot], cwd=REPO, program=program) as srv:
            client = [roundtrip_bench.measure(srv.url, count, gap=gap) for gap, count in ((0.005, n), (0.050, max(20, n // 2)))]
        deadline = time.monotonic() + 60
        while not os.path.exists(out) and time.monotonic() < deadline:
            time.sleep(0.1)
        marks = json.loads(Path(out).read_text()) if os.path.exists(out) else []
        for extra in Path(tmp).glob("marks.json.host*"):  # the engine processes' own marks
            marks += json.loads(extra.read_text())
    lines = [f"round trip stages ({Path(robot).stem}, engine process, {len(marks)} marks): ms after the gizmo callback"]
    for stage, values in stage_times(marks).items():
        if values:
            lines.append(f"  {stage:<14} median {np.median(values):6.2f}  p95 {np.percentile(values, 95):6.2f}  (n={len(values)})")
    for res in client:
        lines.append(f"  client round trip, updates ~{res['gap_ms']:.0f} ms apart: median {res['first_median_ms']:.2f}, "
                     f"p95 {res['first_p95_ms']:.2f}")
    return "\n".join(lines)


def run(quick: bool = False) -> str:
    """`make bench` entry: the Panda and the MiniDelta."""
    n = 40 if quick else 100
    return "\n".join(measure(str(REPO / "robots" / r), n) for r in ("panda.raff", "minidelta.raff"))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--serve"]:
        return _probe_and_serve(argv[2:], argv[1])
    if argv[:1] == ["--host"]:
        return _probe_host(argv[2:], argv[1])
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robot", nargs="?", default=str(REPO / "robots" / "panda.raff"))
    ap.add_argument("--n", type=int, default=100)
    args = ap.parse_args(argv)
    print(measure(args.robot, args.n))
    return 0


if __name__ == "__main__":
    sys.exit(main())
