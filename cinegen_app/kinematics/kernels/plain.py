"""Compiled or plain: every kernel runs as plain Python until its group is compiled in this process.

A cold start compiles the kernels for about half a minute on two cores. Meanwhile the app already
draws and drags the robot: a Python caller runs a kernel through `run` / `bind.call_bound`, which
take the kernel's plain-Python twin (`plain`) until `mark_ready(group)` says the compiled code is
loaded here (`engine.prepare` calls it), and the compiled entry point from then on. The two
are the same code (numba compiles `py_func`), so the switch changes the speed, not the result.

A twin is `py_func` with globals in which every numba dispatcher is replaced by its own twin:
`py_func` alone would call the compiled callees (and compile them on the spot). Written by hand:
numba switches its JIT off only for a whole process (NUMBA_DISABLE_JIT, read at import).
"""

from __future__ import annotations

import contextlib
import threading
import types

#: the kernel groups: "core" (forward kinematics, Jacobians, analysis), "solver" (the step and the
#: solve: `kernels.step`, `kernels.lean`), "collision" (collision avoidance). An app whose engines
#: run in processes of their own loads "solver" only when it first solves (a task, a loop to close)
GROUPS = ("core", "solver", "collision")
SOLVER_MODULES = (".kernels.step", ".kernels.lean")

_ready: dict[str, threading.Event] = {g: threading.Event() for g in GROUPS}
for _event in _ready.values():  # compiled on first use, as numba does, unless `defer`red
    _event.set()
_on_demand: dict = {}  # group -> callable starting its compilation in the background (once)
_event_of: dict = {}  # kernel -> its group's readiness
_early = True  # see `defer`
_local = threading.local()  # .compiling: this thread compiles (`compiling()`), never plain
_twins: dict = {}  # py_func -> its plain twin
_globals: dict[int, dict] = {}  # id(a module's globals) -> the twins' globals for that module
_lock = threading.RLock()


def group_of(kernel) -> str:
    """The group a kernel belongs to, from the module that defines it."""
    module = getattr(getattr(kernel, "py_func", kernel), "__module__", "") or ""
    if ".collision" in module:
        return "collision"
    return "solver" if module.endswith(SOLVER_MODULES) else "core"


def is_ready(group: str = "core") -> bool:
    return _ready[group].is_set()


def defer(groups=GROUPS, on_demand: dict | None = None, early: bool = True) -> None:
    """Run these groups' kernels as plain Python until `mark_ready` (a process whose kernels
    compile in the background: `cinegen serve`, an engine process). `on_demand[group]()` is
    called (once) when a kernel of a group that is still deferred is first run. early: a kernel
    already compiled for a call's argument types runs compiled before its group is ready."""
    global _early
    _early = early
    for g in groups:
        _ready[g].clear()
    _on_demand.update(on_demand or {})


def switches_early() -> bool:
    """Whether a compiled kernel is taken before its group is ready (`defer(early=...)`)."""
    return _early


def mark_ready(group: str = "core") -> None:
    """The group's kernels are compiled (or loaded) in this process: callers switch to them."""
    _ready[group].set()


def _is_dispatcher(value) -> bool:
    return hasattr(value, "py_func") and hasattr(value, "overloads")


def plain(kernel):
    """The kernel's plain-Python twin (calls only plain twins); a plain function as it is."""
    f = getattr(kernel, "py_func", None)
    if f is None:
        return kernel
    twin = _twins.get(f)
    if twin is not None:
        return twin
    with _lock:
        twin = _twins.get(f)
        if twin is None:
            g = f.__globals__
            pg = _globals.get(id(g))
            fill = pg is None
            if fill:  # the module's twin globals, shared by every twin of the module's kernels
                pg = _globals[id(g)] = dict(g)
            twin = types.FunctionType(f.__code__, pg, f.__name__, f.__defaults__, f.__closure__)
            twin.__kwdefaults__ = f.__kwdefaults__
            twin.__doc__ = f.__doc__
            _twins[f] = twin  # before the globals are filled: kernels of one module call each other
            if fill:
                for name, value in g.items():
                    if _is_dispatcher(value):
                        pg[name] = plain(value)
    return twin


@contextlib.contextmanager
def compiling():
    """In this thread, every kernel runs compiled (compiling it on first use): `engine.prepare`."""
    before = getattr(_local, "compiling", False)
    _local.compiling = True
    try:
        yield
    finally:
        _local.compiling = before


def compiled_for(kernel, args) -> bool:
    """Whether the kernel is compiled (or loaded) in this process for exactly these argument types."""
    try:
        return tuple(kernel.typeof_pyval(a) for a in args) in kernel.overloads
    except Exception:  # not a numba dispatcher, or a value numba cannot type
        return False


def use_plain(kernel, args=None) -> bool:
    """Whether a caller in this thread runs the kernel's plain twin now: its group is deferred
    and not ready, this thread does not compile (`compiling`), and (with the call's `args`) the
    kernel is not compiled for them yet: the engine takes the step kernel as soon as it is
    there, before the rest of its group. Cheap once ready (a dict look-up and a flag): the
    solver asks before every compiled call."""
    event = _event_of.get(kernel)
    if event is None:
        event = _event_of[kernel] = _ready[group_of(kernel)]
    if event.is_set() or getattr(_local, "compiling", False):
        return False
    if _early and args is not None and compiled_for(kernel, args):
        return False
    start = _on_demand.pop(group_of(kernel), None)
    if start is not None:
        start()
    return True


def run(kernel, *args):
    """`kernel(*args)`, compiled when ready here, else as plain Python."""
    return (plain(kernel) if use_plain(kernel, args) else kernel)(*args)
