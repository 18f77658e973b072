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
    "rows": ("constraint rows", "solver"),
    "linalg": ("task-priority solve", "solver"),
    "step": ("solver step and solve", "solver"),
    "lean": ("one-level solve", "solver"),
    "collision": ("collision avoidance", "collision"),
}
#: a phase compiles after these (when they are among the phases prepared): the step (one kernel
#: for the step and the solve) calls the rows and the task-priority solve, compiled into it, so
#: it loads them rather than compiling them a second time beside the process that has them
NEEDS = {"step": ("rows", "linalg")}
#: the app's order (it draws first, then analyses; in an engine process's app the step comes
#: last, from that process's cache); an engine process starts with the rows and the step: a drag
#: runs compiled once the step is there, while the others compile the rest
APP_ORDER = ("forward", "analysis", "collision", "lean", "linalg", "rows", "step")
ENGINE_ORDER = ("forward", "rows", "linalg", "step", "analysis", "lean", "collision")
#: what an engine process prepares at its start (collision avoidance: when first needed)
ENGINE_PHASES = ("forward", "rows", "linalg", "step", "analysis", "lean")
#: what `cinegen serve` has a short-lived helper process compile beside the app and its engine
#: process, which load them (the app itself steps no solver; the helper's memory is returned when
#: it exits): the task-priority solve the engine's step needs, the analysis every engine tick
#: runs, the one-level solve. With the helper, two processes compile side by side on two cores
#: (the engine process the rows and the step, the helper the rest) and the app none but the
#: forward kinematics: a third compiling process would only share the cores
HELPER_PHASES = ("linalg", "analysis", "lean")


def helper_phases(collision: bool = False) -> tuple[str, ...]:
    """What the helper compiles: `HELPER_PHASES`, or for a robot with collision shapes the
    collision kernels in place of the one-level solve, which the engine process then compiles
    after its step (so both processes have about as much to compile: the engine's step with
    avoidance on waits for the collision kernels, nothing waits for the one-level solve)."""
    return tuple(p if p != "lean" else "collision" for p in HELPER_PHASES) if collision else HELPER_PHASES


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
        solver.solve(q, {4: pose[:3, 3] + 0.01}, max_iterations=2)  # the same kernel, iterating
    elif name == "lean":
        Solver(kin).compile_part("lean", q, {4: kin.forward(q)[4][:3, 3] + 0.01})
    elif name in ("rows", "linalg"):
        Solver(kin).compile_part(name, q, {4: kin.forward(q)[4]})
    elif name == "collision":
        from ..collision import warmup
        warmup()
    else:
        raise ValueError(f"unknown preparation phase {name!r}; phases: {', '.join(PHASES)}")


_held: dict[str, int] = {}  # phase -> the open lock file this process holds for it (`hold`)


def _open_lock(name: str) -> int | None:
    """The phase's lock file, opened (None: no cache directory, or a read-only one)."""
    from ..kinematics.kernels import CACHE_DIR
    if CACHE_DIR is None:
        return None
    try:
        return os.open(os.path.join(str(CACHE_DIR), f".prepare-{name}.lock"), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError:
        return None


def hold(phases: Sequence[str]) -> list[str]:
    """Take the lock of each of `phases` that no other process holds, now, before preparing them
    one by one (`prepare` frees each when its phase is done): the others wait for this process's
    results from the start instead of compiling them too. Returns the phases held."""
    got = []
    for name in phases:
        if name in _held:
            got.append(name)
            continue
        fd = _open_lock(name)
        if fd is None:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            continue
        _held[name] = fd
        got.append(name)
    return got


@contextlib.contextmanager
def _phase_lock(name: str, blocking: bool):
    """An exclusive lock file per phase in the kernels' cache directory (yields False when taken
    and not blocking); one taken by `hold` is freed afterwards. No cache directory: nothing is
    shared, nothing to lock."""
    fd = _held.pop(name, None)
    if fd is not None:
        try:
            yield True
        finally:
            os.close(fd)
        return
    fd = _open_lock(name)
    if fd is None:  # no cache, or a read-only one: compile without the lock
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
            finished: Callable[[str], None] | None = None,
            before: dict[str, Callable[[], None]] | None = None) -> float:
    """Compile (or load from the disk cache) the kernels of `phases`, in that order (a phase that
    another process is compiling comes after the others, then loads its result).
    `progress(done, total, label)` is called before each phase and once at the end (done ==
    total), `finished(name)` after each phase ran here, `before[name]()` once before the phase
    first tries its lock (a wait for another process to take it: `wait_held`). Each kernel group (`kernels.plain.GROUPS`) is marked ready in this process once all of
    its phases here are done. Returns the seconds spent."""
    from ..kinematics.kernels import plain
    t0 = time.perf_counter()
    pending = list(phases)
    unknown = [p for p in pending if p not in PHASES]
    if unknown:
        raise ValueError(f"unknown preparation phase {unknown[0]!r}; phases: {', '.join(PHASES)}")
    total, done = len(pending), 0
    before = dict(before or {})

    def finish(name: str) -> None:
        nonlocal done
        pending.remove(name)
        done += 1
        group = PHASES[name][1]
        if not any(PHASES[p][1] == group for p in pending):
            plain.mark_ready(group)
        if finished is not None:
            finished(name)

    shown = None
    while pending:
        # first what nobody else compiles, then wait for the rest (one at a time: a phase waited
        # for may free the phases that need it); a phase waits for those it needs (NEEDS)
        for blocking in (False, True):
            ran = False
            for name in list(pending):
                if any(n in pending for n in NEEDS.get(name, ())):
                    continue
                if progress is not None and (done, name) != shown:
                    shown = (done, name)  # (once while it waits)
                    progress(done, total, PHASES[name][0])
                gate = before.pop(name, None)
                if gate is not None:
                    gate()
                with _phase_lock(name, blocking) as got:
                    if got:
                        with plain.compiling():
                            _run_phase(name)
                        finish(name)
                        ran = True
                if ran and blocking:
                    break
            if ran:
                break
    if progress is not None:
        progress(total, total, "ready")
    return time.perf_counter() - t0


def prepare_in_background(phases: Sequence[str] = ENGINE_PHASES) -> "threading.Thread":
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


def cached(phase: str) -> bool:
    """Whether the kernel cache already holds what `phase` compiles (its last kernel's index
    file: numba writes one per kernel, `<folder>/<module>.<name>-<line>.py<version>.nbi`)."""
    from ..kinematics.kernels import CACHE_DIR
    last = {"lean": "kernels/lean.lean_solve", "step": "kernels/step.step_kernel",
            "rows": "kernels/rows.evaluate", "linalg": "kernels/linalg.priority_solve_levels",
            "analysis": "kernels/task.projected_task_jacobian",
            "collision": "collision/kernel.avoid_kernel"}.get(phase)
    if CACHE_DIR is None or last is None:
        return False
    return any(CACHE_DIR.glob(f"{last}-*.nbi"))


def start_helper(phases: Sequence[str] = HELPER_PHASES) -> "subprocess.Popen | None":
    """A process of its own compiling `phases` into the shared kernel cache, side by side with the
    app and its engine process (which then load them), and exiting; None when every phase is
    cached already or the process cannot start. It takes the phases' locks as it starts and
    then says so on its stdout (`wait_held`). The caller ends it if it is still running when the
    app exits (`end_helper`)."""
    import subprocess
    import sys
    todo = [p for p in phases if not cached(p)]
    if not todo:
        return None
    code = ("import sys; from cinegen_app.engine.prepare import main; "
            "sys.exit(main(sys.argv[1:], quiet=True, held=True))")
    try:
        return subprocess.Popen([sys.executable, "-c", code, *todo], stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    except OSError:
        return None


#: the helper's line once it holds its phases' locks
HELD = b"held"


def wait_held(proc: "subprocess.Popen | None", timeout: float = 30.0) -> bool:
    """Wait until the helper holds its phases' locks (or has exited, or `timeout` s passed, or
    there is none): a process that then prepares one of those phases waits for the helper's
    result instead of compiling it too. True when the helper said so."""
    import select
    if proc is None or proc.stdout is None:
        return False
    said = getattr(proc, "cinegen_held", None)  # asked before: the line is read once
    if said is not None:
        return said
    try:
        ready, _, _ = select.select([proc.stdout], [], [], timeout)
        said = bool(ready) and proc.stdout.readline().strip() == HELD
    except (OSError, ValueError):  # closed meanwhile
        said = False
    proc.cinegen_held = said
    return said


def end_helper(proc: "subprocess.Popen | None") -> None:
    """Stop a helper process still compiling (its phase locks free with it)."""
    if proc is not None and proc.poll() is None:
        proc.kill()
        proc.wait()
    if proc is not None and proc.stdout is not None:
        proc.stdout.close()


def main(argv: Sequence[str] | None = None, quiet: bool = False, held: bool = False) -> int:
    """`make kernels`: compile (or load) every kernel (or the phases named), with a progress line
    per phase (none when quiet). held: take every phase's lock first (`hold`) and print `HELD`
    on stdout (a helper process, `start_helper`)."""
    import sys

    from ..kinematics.kernels import CACHE_DIR

    def show(done: int, total: int, label: str) -> None:
        print(f"compiling the kernels… {done}/{total} {label}" if done < total else
              f"kernels ready in {CACHE_DIR}", file=sys.stderr, flush=True)
    phases = tuple(argv) if argv else tuple(PHASES)
    if held:
        hold(phases)
        sys.stdout.buffer.write(HELD + b"\n")
        sys.stdout.flush()
    seconds = prepare(None if quiet else show, phases=phases)
    if not quiet:
        print(f"({seconds:.1f} s)", file=sys.stderr)
    return 0


def warmup() -> None:
    """`prepare()` without progress reports."""
    prepare()
