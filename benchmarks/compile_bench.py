"""Cold compilation of the kernels: per preparation phase, per kernel, in all, and side by side.

Every figure is a new interpreter with a fresh, empty kernel cache (CINEGEN_CACHE_DIR in a new
temporary directory), as on a machine that never ran CINEGEN:

- each phase of `engine.prepare` alone (forward kinematics, task analysis, constraint rows,
  task-priority solve, solver step and solve, one-level solve, collision): what a process compiles for it (a phase compiles the kernels it calls, the forward
  kinematics included);
- every phase in one process, with the ten kernels that took longest (numba's compile events:
  the time inside a kernel's own compilation, its callees' compilations left out) and their
  count;
- as `cinegen serve` prepares, for a robot without obstacles and one with collision shapes: the
  app (forward kinematics; the analysis and the collision kernels it loads), a helper process
  (the task-priority solve, the analysis, and the one-level solve or the collision kernels
  when wanted: it takes their locks first) and the
  engine process (the rows and the step first, then what the others have not taken: the phase
  locks of `engine.prepare`) side by side: when the engine's step is compiled (a drag then runs
  compiled) and when everything is;
- every phase again from the warm cache (loading, not compiling).

    .venv/bin/python benchmarks/compile_bench.py [--quick]   (--quick: leaves out the per-phase runs)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, sys, time
from numba.core import event as ev
excl, stack = {}, []
class Listener(ev.Listener):
    def on_start(self, event):
        stack.append([event.data["dispatcher"].py_func.__qualname__, time.perf_counter(), 0.0])
    def on_end(self, event):
        name, t, child = stack.pop()
        d = time.perf_counter() - t
        excl[name] = excl.get(name, 0.0) + d - child
        if stack:
            stack[-1][2] += d
ev.register("numba:compile", Listener())
t0 = time.perf_counter()
from cinegen_app.engine.prepare import hold, prepare
ends = {}
if sys.argv[2:] == ["held"]:  # a helper process: its phases' locks first, then a line saying so
    hold(tuple(sys.argv[1].split(",")))
    print("held", flush=True)
prepare(phases=tuple(sys.argv[1].split(",")), finished=lambda name: ends.setdefault(name, time.perf_counter() - t0))
print(json.dumps({"seconds": time.perf_counter() - t0, "kernels": excl, "ends": ends}))
"""


def _child(phases, cache: str, held: bool = False) -> subprocess.Popen:
    env = dict(os.environ, CINEGEN_CACHE_DIR=cache, PYTHONPATH=str(REPO))
    return subprocess.Popen([sys.executable, "-c", _CHILD, ",".join(phases), *(["held"] if held else [])],
                            cwd=str(REPO), env=env, stdout=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, _ = proc.communicate()
    if proc.returncode != 0:
        raise RuntimeError(f"the preparation exited with {proc.returncode}")
    return json.loads(out.strip().splitlines()[-1])


def run(quick: bool = False) -> str:
    from cinegen_app.engine.prepare import APP_ORDER, ENGINE_PHASES, PHASES, helper_phases
    out = ["cold compilation of the kernels (a new interpreter and an empty kernel cache each), s"]
    if not quick:
        for name, (label, _) in PHASES.items():
            with tempfile.TemporaryDirectory(prefix="cinegen-cold-") as cache:
                r = _result(_child((name,), cache))
            out.append(f"  phase {name:<10} alone ({label}): {r['seconds']:6.1f}")
    with tempfile.TemporaryDirectory(prefix="cinegen-cold-") as cache:
        everything = _result(_child(tuple(PHASES), cache))
        out.append(f"  every phase in one process: {everything['seconds']:6.1f}")
        t0 = time.perf_counter()
        warm = _result(_child(tuple(PHASES), cache))
        out.append(f"  every phase again, warm cache (loading): {warm['seconds']:6.1f} "
                   f"(wall {time.perf_counter() - t0:.1f} with the interpreter's start)")
    kernels = sorted(everything["kernels"].items(), key=lambda kv: -kv[1])
    out.append(f"  the kernels that took longest (own compilation, callees left out; {len(kernels)} "
               f"compilations in all, numba's own helpers included):")
    out += [f"    {name:<36} {s:6.1f}" for name, s in kernels[:10]]
    app_phases = tuple(p for p in APP_ORDER if PHASES[p][1] != "solver")  # `cinegen serve`, engine processes
    for label, app in (("a robot without obstacles", tuple(p for p in app_phases if p != "collision")),
                       ("a robot with collision shapes", app_phases)):
        engine = ENGINE_PHASES + (("collision",) if "collision" in app else ())
        helped = helper_phases("collision" in app)
        with tempfile.TemporaryDirectory(prefix="cinegen-cold-") as cache:
            # as `cinegen serve`: the engine process and the helper start together; the app
            # prepares once the helper holds its phases (it then loads those, compiling none)
            t0 = time.perf_counter()
            helper, eng = _child(helped, cache, held=True), _child(engine, cache)
            helper.stdout.readline()
            a, h, e = (_result(proc) for proc in (_child(app, cache), helper, eng))
            wall = time.perf_counter() - t0
        out.append(f"  as served, {label}: the app ({', '.join(app)}), a helper ({', '.join(helped)}) "
                   f"and the engine process ({', '.join(engine)}) side by side: the engine's step compiled at "
                   f"{e['ends'].get('step', float('nan')):.1f}, everything at {wall:.1f} wall (app {a['seconds']:.1f}, "
                   f"helper {h['seconds']:.1f}, engine {e['seconds']:.1f})")
    return "\n".join(out)


if __name__ == "__main__":
    print(run(quick="--quick" in sys.argv))
