"""Compile or load the kernels the app uses, phase by phase, reporting progress.

Each phase runs its kernels once on a tiny robot (a loop, a mimic joint, pose and position
targets), which compiles them or loads them from numba's disk cache. Phases are guarded by one
lock file each in the cache directory: two processes preparing at once (the app and its engine
process) compile different phases side by side, and a process that finds a phase taken waits
for it and then loads what the other compiled, instead of compiling the same kernels twice.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import threading
import time
from collections.abc import Callable, Sequence

Progress = Callable[[int, int, str], None]

#: phase name -> (label shown in the progress, kernel group it completes)
PHASES = {
    "forward": ("forward kinematics", "core"),
    "analysis": ("Jacobians and task analysis", "core"),
    "step": ("solver step", "solver"),
    "solve": ("solver solve", "solver"),
    "collision": ("collision avoidance", "collision"),
}
#: the app's order (it draws first, then analyses; in an engine process's app the step comes
#: last, from that process's cache); an engine process starts with the step: a drag runs compiled
#: once it is there, while the other side compiles the solve
APP_ORDER = ("forward", "analysis", "collision", "solve", "step")
ENGINE_ORDER = ("forward", "step", "analysis", "solve", "collision")


def _tiny_robot():
    from ..model import Link, LoopConstraint, Mimic, Robot
    links = {1: Link(id=1, pred=0, d=0.1), 2: Link(id=2, pred=1, d=0.1),
             3: Link(id=3, pred=0, joint="prismatic", r=0.1),
             4: Link(id=4, pred=2, d=0.05, limits=(-1.0, 1.0)),
             5: Link(id=5, pred=2, d=0.05, mimic=Mimic(4, -1.0, 0.0))}
    return Robot(name="prepare", links=links, loops=[LoopConstraint(2, 3, "spherical")])


def _run_phase(name: str) -> None:
    from ..kinematics.solver import Solver
    from ..kinematics.tree import Kinematics
    kin = Kinematics(_tiny_robot())
    q = kin.clip(kin.q_file)
    if name == "forward":
        kin.forward(q)
    elif name == "analysis":
        from ..kinematics.analysis import task_state
        kin.jacobian(q, 5)
        task_state(kin, q, 5, 3)  # the singularity guard's and look-ahead's
    elif name == "step":
        solver = Solver(kin)
        pose = kin.forward(q)[4]
        solver.step(q, {4: pose[:3, 3].copy()})
        solver.step(q, {4: pose})
    elif name == "solve":
        Solver(kin).solve(q, {4: kin.forward(q)[4][:3, 3] + 0.01}, max_iterations=2)
    elif name == "collision":
        from ..collision import warmup
        warmup()
    else:
        raise ValueError(f"unknown preparation phase {name!r}; phases: {', '.join(PHASES)}")


@contextlib.contextmanager
def _phase_lock(name: str, blocking: bool):
    """An exclusive lock file per phase in the kernels' cache directory (yields False when taken
    and not blocking). No cache directory: nothing is shared, nothing to lock."""
    from ..kinematics.kernels import CACHE_DIR
    if CACHE_DIR is None:
        yield True
        return
    try:
        fd = os.open(os.path.join(str(CACHE_DIR), f".prepare-{name}.lock"), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:  # a read-only cache: compile without the lock
        yield True
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        yield True
    finally:
        os.close(fd)  # releases the lock


def prepare(progress: Progress | None = None, *, phases: Sequence[str] = APP_ORDER,
            finished: Callable[[str], None] | None = None) -> float:
    """Compile (or load from the disk cache) the kernels of `phases`, in that order (a phase that
    another process is compiling comes after the others, then loads its result).
    `progress(done, total, label)` is called before each phase and once at the end (done ==
    total), `finished(name)` after each phase ran here. Each kernel group (`kernels.plain.GROUPS`) is marked ready in this process once all of
    its phases here are done. Returns the seconds spent."""
    from ..kinematics.kernels import plain
    t0 = time.perf_counter()
    pending = list(phases)
    unknown = [p for p in pending if p not in PHASES]
    if unknown:
        raise ValueError(f"unknown preparation phase {unknown[0]!r}; phases: {', '.join(PHASES)}")
    total, done = len(pending), 0

    def finish(name: str) -> None:
        nonlocal done
        pending.remove(name)
        done += 1
        group = PHASES[name][1]
        if not any(PHASES[p][1] == group for p in pending):
            plain.mark_ready(group)
        if finished is not None:
            finished(name)

    for blocking in (False, True):  # first what nobody else compiles, then wait for the rest
        for name in list(pending):
            if progress is not None:
                progress(done, total, PHASES[name][0])
            with _phase_lock(name, blocking) as got:
                if got:
                    with plain.compiling():
                        _run_phase(name)
                    finish(name)
    if progress is not None:
        progress(total, total, "ready")
    return time.perf_counter() - t0


def prepare_in_background(phases: Sequence[str] = ENGINE_ORDER[:4]) -> "threading.Thread":
    """`defer` the kernel groups and `prepare(phases=phases)` in a daemon thread (an engine
    process); the collision group is prepared when first needed. A failure is logged and the
    kernels then compile on first use."""
    import logging

    from ..kinematics.kernels import plain

    def run(which: Sequence[str]) -> None:
        try:
            prepare(phases=which)
        except Exception as exc:
            logging.getLogger(__name__).warning("preparing the kernels failed: %s: %s", type(exc).__name__, exc)
            for group in {PHASES[p][1] for p in which}:
                plain.mark_ready(group)

    def start(which: Sequence[str]) -> threading.Thread:
        thread = threading.Thread(target=run, args=(tuple(which),), name="cinegen-prepare", daemon=True)
        thread.start()
        return thread

    plain.defer(on_demand={"collision": lambda: start(("collision",))})
    return start(phases)


def main() -> int:
    """`make kernels`: compile (or load) every kernel, with a progress line per phase."""
    import sys

    from ..kinematics.kernels import CACHE_DIR

    def show(done: int, total: int, label: str) -> None:
        print(f"compiling the kernels… {done}/{total} {label}" if done < total else
              f"kernels ready in {CACHE_DIR}", file=sys.stderr, flush=True)
    seconds = prepare(show, phases=tuple(PHASES))
    print(f"({seconds:.1f} s)", file=sys.stderr)
    return 0


def warmup() -> None:
    """`prepare()` without progress reports."""
    prepare()
