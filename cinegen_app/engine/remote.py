"""The app's side of an engine process: `ProcessEngine`, an `Engine` whose fixed-rate thread runs in `host`.

In the served app the engine thread shared one interpreter lock with viser's event loop, the
publisher and the GUI; a tick woken on time then often waited for the lock and missed its 2 ms
deadline. `ProcessEngine` keeps the same API and contracts as `Engine` (it is one) but runs the
solver, its fixed-rate thread, the singularity guard's filter and collision avoidance in a
process of its own (`python -m cinegen_app.engine.host`), over a socket pair:

- Every method that changes the state (attach, set_target, set_lock, set_joint, set_q, reset,
  ...) is applied here at once, as `Engine` does (so a caller reads its effect back at once, and
  errors are raised here), then sent to the process, which applies it to its own engine.
- The process sends every stored step (q, result, targets, locks) and, after each command, its
  state. They replace the copy here unless a newer command is still on its way (`applied` below
  the seq of the last command sent): q listeners, q sinks (a robot link) and `on_step` (the
  recorder) are called here, on the receiving thread, as the engine thread calls them.
- Sensors stay here. `wake()` (a gizmo's new pose) and a poller every POLL_S (serial devices)
  read them and send the readings; the process pushes them into stand-in sensors.
- `solver` is a local `Solver` (with the collision limit: `collision.limit.solver_for`) for what
  the app reads (options, the collision model's shapes); setting an option (the solver's or a
  limit's) or the obstacles through it (`solver.limit(name).model.set_obstacles`) reaches the
  process too. A step guard given to
  `set_step_guard` is rebuilt in the process and its GUI state (`update`) copied there.
- If the process ends unexpectedly, the error is counted, the robot holds (no new q), and a new
  process is started with the state kept here (q, attachments and targets, locks, options,
  obstacles, guard) after RESTART_DELAY_S.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import socket
import subprocess
import sys
import threading
import time
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from .core import Engine
from .protocol import Call, Command, Reply
from .stats import EngineStats, TickRecord
from ..sensors.base import Sensor

log = logging.getLogger(__name__)

#: Sensors that do not call `wake()` (serial devices) are read this often, s.
POLL_S = 0.004
#: With only sensors that do (`Sensor.wakes_engine`: gizmos), the poller runs this often, s (for
#: the drag state and the guard's state).
IDLE_POLL_S = 0.05
#: A process that ended unexpectedly is restarted after this long, s.
RESTART_DELAY_S = 0.5
#: A spare engine process taken by a robot is replaced this long after, s.
SPARE_DELAY_S = 5.0
#: How long `warmup()` waits for a new process (imports, loading or compiling the kernels), s.
START_TIMEOUT_S = 300.0
#: How long `tick()` waits for the process's answer, s.
CALL_TIMEOUT_S = 30.0
#: The name of the thread receiving a process's steps (it calls the listeners).
RECEIVER = "cinegen-engine-receiver"
#: How long `stats` waits for the process's answer before it gives the latest it sent, s.
STATS_TIMEOUT_S = 1.0


_spares: list[tuple[subprocess.Popen, Connection]] = []  # started hosts waiting for a robot
_spares_lock = threading.Lock()
_keep_spare = False


def _start_host() -> tuple[subprocess.Popen, Connection]:
    """An engine process (`host`) and our end of its socket; it imports and waits for a robot."""
    ours, theirs = socket.socketpair()
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parent.parent)  # cinegen_app importable from anywhere
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen([sys.executable, "-m", "cinegen_app.engine.host", str(theirs.fileno())],
                            pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL, env=env)
    theirs.close()
    return proc, Connection(ours.detach())


def prestart(keep: bool = True) -> None:
    """Start an engine process now, to be given the next robot: its imports (over a second) run
    while the app starts. keep: after one is taken, start the next spare (robots loaded later)."""
    global _keep_spare
    with _spares_lock:
        _keep_spare = keep
        _spares.append(_start_host())


def _take_host() -> tuple[subprocess.Popen, Connection]:
    with _spares_lock:
        while _spares:
            proc, conn = _spares.pop(0)
            if proc.poll() is None:
                if _keep_spare:  # later: its imports would compete with the first drags
                    timer = threading.Timer(SPARE_DELAY_S, _replace_spare)
                    timer.daemon = True
                    timer.start()
                return proc, conn
            conn.close()
    return _start_host()


def _replace_spare() -> None:
    with _spares_lock:
        if _keep_spare and not _spares:
            _spares.append(_start_host())


def _end(proc: subprocess.Popen, timeout: float) -> int:
    """Wait `timeout` s for an engine process to end (it ends on end of file), then kill it; its status."""
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def close_spares() -> None:
    """End the spare engine processes (the app is closing)."""
    global _keep_spare
    with _spares_lock:
        _keep_spare = False
        spares = list(_spares)
        _spares.clear()
    for proc, conn in spares:
        conn.close()  # the host ends on end of file
        _end(proc, 2.0)


class SolverRelay:
    """The app's solver: reads go to a local `Solver`; `options.X = v`, a limit's options and its
    model's `set_obstacles` (the collision limit's) also reach the engine process."""

    def __init__(self, local, engine: "ProcessEngine"):
        self._local = local
        self._engine = engine
        self.options = _OptionsRelay(local.options, engine)

    def limit(self, name: str):
        limit = self._local.limit(name)
        return None if limit is None else _LimitRelay(limit, self._engine)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._local, name)


class _OptionsRelay:
    def __init__(self, options, engine: "ProcessEngine"):
        object.__setattr__(self, "_options", options)
        object.__setattr__(self, "_engine", engine)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._options, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._options, name, value)
        self._engine._set_option(name, value)


class _LimitRelay:
    def __init__(self, limit, engine: "ProcessEngine"):
        self._limit = limit
        self._engine = engine

    @property
    def options(self):
        return _OptionsRelay(self._limit.options, self._engine)  # the host routes the name alike

    @property
    def model(self):
        return _ModelRelay(self._limit.model, self._engine)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._limit, name)


class _ModelRelay:
    def __init__(self, model, engine: "ProcessEngine"):
        self._model = model
        self._engine = engine

    def set_obstacles(self, obstacles) -> None:
        obstacles = list(obstacles)
        self._model.set_obstacles(obstacles)
        self._engine._set_obstacles(obstacles)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)


class ProcessEngine(Engine):
    """An `Engine` for `robot` (its model, as `Kinematics(robot)` takes it) whose thread runs in
    an engine process (see the module). `kin` is the app's own kinematics of the same robot."""

    def __init__(self, kin, robot, rate: float = 500.0, solver=None):
        from ..collision.limit import solver_for
        super().__init__(kin, solver if solver is not None else solver_for(kin), rate)
        self.solver = SolverRelay(self.solver, self)
        self._robot = robot
        self._send_lock = threading.RLock()  # seq order == send order; a restart's replay is whole
        self._seq = 0
        self._mirror_seq = 0  # seq of the last command that changed q, targets or locks
        self._conn: Connection | None = None
        self._proc: subprocess.Popen | None = None
        self._hello = threading.Event()
        self._failed: str | None = None
        self._child_record: TickRecord | None = None  # the process's timing record (`stats`)
        self._calls = threading.Condition()
        self._call_id = 0
        self._replies: dict[int, Any] = {}
        self._started = False
        self._closing = False
        self.restarts = 0  # processes started after one ended unexpectedly
        self._fwd_lock = threading.Lock()
        self._sensors_dragging: dict[int, bool] = {}
        self._fresh = False  # a reading was sent since the last step came back
        self._options: dict[str, Any] = {}
        self._obstacles: list | None = None
        self._guard_spec: dict | None = None
        self._guard_sent: tuple | None = None
        self._poll_stop = threading.Event()
        self._poller: threading.Thread | None = None
        self._spawn()

    # -- the process ----------------------------------------------------------------------------
    def _spawn(self) -> None:
        """Start an engine process (a spare one when `prestart` left one) and its receiving
        thread; the robot goes first."""
        proc, conn = _take_host()
        self._hello.clear()
        self._failed = None
        self._closing = False
        self._conn, self._proc = conn, proc
        conn.send((self._robot, self.rate))
        threading.Thread(target=self._receive, args=(conn, proc), name=RECEIVER, daemon=True).start()

    def _send(self, command: Command, *args: Any, mirror: bool = False) -> int:
        """Send one command; `mirror`: it changes q, targets or locks (see `_apply`)."""
        with self._send_lock:
            self._seq += 1
            if mirror:
                self._mirror_seq = self._seq
            conn = self._conn
            if conn is not None:
                try:
                    conn.send((self._seq, command.value, args))
                except (OSError, ValueError):  # the process ended: a restart replays the state
                    pass
            return self._seq

    def _receive(self, conn: Connection, proc: subprocess.Popen) -> None:
        while True:
            try:
                batch = conn.recv()
            except (EOFError, OSError):
                break
            except Exception as exc:  # a message that does not unpickle: counted, the link stays
                self._record_error(exc, "engine process message")
                continue
            for msg in batch:
                try:
                    self._dispatch(msg)
                except Exception as exc:
                    self._record_error(exc, f"engine process message {msg[0]!r}")
        code = _end(proc, 2.0)
        with self._calls:
            self._calls.notify_all()
        if self._closing or conn is not self._conn:
            return
        self._record_error(RuntimeError(f"the engine process ended (exit status {code}); the robot holds "
                                        f"and a new one starts"), "engine process")
        self._hello.set()  # whoever waits for this process stops waiting
        time.sleep(RESTART_DELAY_S)
        if not self._closing and conn is self._conn:
            self._restart()

    def _restart(self) -> None:
        """A new process with the state kept here (see the module)."""
        with self._send_lock:
            self.restarts += 1
            self._renew()
            if self._started:
                self._send(Command.CALL, -1, Call.WARMUP.value)
                self._send(Command.START)

    def _renew(self) -> None:  # caller holds self._send_lock
        """A new process given the state kept here."""
        self._spawn()
        self._replay()

    def _replay(self) -> None:  # caller holds self._send_lock
        q, atts, locks = self.snapshot()
        self._send(Command.SET_Q, q, False, mirror=True)
        for name, value in self._options.items():
            self._send(Command.OPTION, name, value)
        if self._obstacles is not None:
            self._send(Command.OBSTACLES, self._obstacles)
        self._send(Command.STEP_OPTIONS, dict(self._step_kwargs))
        self._send(Command.GUARD, self._guard_spec)
        self._guard_sent = None
        self._sync_guard()
        for n, a in atts.items():
            self._send(Command.ATTACH, n, id(a.sensor), a.sensor.name, a.translation, a.rotation, mirror=True)
            self._send(Command.RESTORE, n, a.target, a.passive, mirror=True)
        for j, v in locks.items():
            self._send(Command.SET_LOCK, j, v, mirror=True)

    def _dispatch(self, msg: tuple) -> None:
        kind = msg[0]
        if kind in (Reply.STEP, Reply.STATE):
            self._apply(*msg[1:])
        elif kind == Reply.STATS:
            self._timing(msg[1:])
        elif kind == Reply.REPLY:
            with self._calls:
                self._replies[msg[1]] = msg[2]
                self._calls.notify_all()
        elif kind == Reply.HELLO:
            self._hello.set()
        elif kind == Reply.FAILED:
            self._failed = msg[1]
            self._record_error(RuntimeError(msg[1]), "engine process start")
            self._closing = True  # the same robot would fail again: no restart
            self._hello.set()

    def _apply(self, applied: int, q: np.ndarray, result, targets: dict, passive: dict, moved_at: dict,
               locks: dict) -> None:
        """A step or state of the process: stored unless a newer command is on its way."""
        listener = atts = None
        with self._lock:
            if result is not None:
                self._last_result = result
            if applied >= self._mirror_seq:
                for n, T in targets.items():
                    att = self._attachments.get(n)
                    if att is not None:
                        att.target, att.passive, att.moved_at = T, passive[n], moved_at[n]
                self._locks = dict(locks)
                if not np.array_equal(q, self._q):
                    self._q = q
                    self._q_serial += 1
                    fresh, self._fresh = self._fresh and result is not None, False
                    self._notify(fresh)
            if result is not None and self.on_step is not None:
                listener = self.on_step
                atts = {n: dataclasses.replace(a, target=targets.get(n, a.target), passive=passive.get(n, a.passive))
                        for n, a in self._attachments.items()}
        if listener is not None:
            try:
                listener(q.copy(), result, atts)
            except Exception as exc:  # a listener must not stop the engine
                self._record_error(exc, "step listener")

    def _call(self, what: Call, timeout: float) -> Any:
        with self._calls:
            self._call_id += 1
            cid = self._call_id
        proc = self._proc
        self._send(Command.CALL, cid, what.value)
        with self._calls:
            self._calls.wait_for(lambda: cid in self._replies or proc is None or proc.poll() is not None,
                                 timeout)
            return self._replies.pop(cid, None)

    # -- sensors ----------------------------------------------------------------------------------
    def _forward(self) -> None:
        """Read every attached sensor once and send what changed (readings, drag state)."""
        with self._fwd_lock:
            with self._lock:
                sensors = list({id(a.sensor): a.sensor for a in self._attachments.values()}.items())
                version = self._version
            items = {}
            for key, sensor in sensors:
                try:
                    rd = sensor.read()
                except Exception as exc:
                    rd = None
                    self._record_error(exc, f"sensor {getattr(sensor, 'name', '?')}")
                dragging = getattr(sensor, "dragging", False) is True
                if rd is not None or dragging != self._sensors_dragging.get(key, False):
                    items[key] = (rd, dragging)
                    self._sensors_dragging[key] = dragging
            if not items:
                return
            with self._send_lock:  # checked and sent before a command writing q goes out
                if self._version != version:  # read before q was written here: superseded
                    items = {key: (None, dragging) for key, (_, dragging) in items.items()}
                if any(rd is not None for rd, _ in items.values()):
                    self._fresh = True
                self._send(Command.READINGS, items)

    def _poll(self) -> None:
        period = POLL_S
        while not self._poll_stop.wait(period):
            with self._lock:
                quiet = all(getattr(a.sensor, "wakes_engine", False) for a in self._attachments.values())
            period = IDLE_POLL_S if quiet else POLL_S
            try:
                self._forward()
                self._sync_guard()
            except Exception as exc:  # the poller must never die
                self._record_error(exc, "sensor poll")

    def _sync_guard(self) -> None:
        guard = self._guard
        if guard is None or self._guard_spec is None:
            return
        key = (guard.revision, guard.mode)
        if key != self._guard_sent:
            self._guard_sent = key
            self._send(Command.GUARD_STATE, guard.mode, guard.snapshot())

    def wake(self) -> None:
        """A sensor has a new reading: it is sent now (the process then ticks at once)."""
        try:
            self._forward()
        except Exception as exc:
            self._record_error(exc, "sensor forward")

    # -- lifecycle ----------------------------------------------------------------------------
    def warmup(self):
        """The process's warm-up tick (waits for the process to start); its result."""
        if not self._hello.wait(START_TIMEOUT_S) or self._failed is not None:
            raise RuntimeError(f"the engine process did not start: {self._failed or 'timed out'}")
        return self._call(Call.WARMUP, START_TIMEOUT_S)

    def tick(self):
        """One synchronous tick in the process (readings and the guard's state sent first); its result."""
        self._forward()
        self._sync_guard()
        out = self._call(Call.TICK, CALL_TIMEOUT_S)
        return None if isinstance(out, BaseException) else out

    def start(self) -> None:
        with self._send_lock:
            if self._proc is None or self._proc.poll() is not None:
                self._renew()
            self._started = True
            self._send(Command.START)
        if self._poller is None or not self._poller.is_alive():
            self._poll_stop.clear()
            self._poller = threading.Thread(target=self._poll, name="cinegen-engine-poll", daemon=True)
            self._poller.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the process (the state here is kept: `start()` starts a new one with it)."""
        self._poll_stop.set()
        with self._send_lock:
            self._closing = True
            self._started = False
            conn, proc = self._conn, self._proc
            self._send(Command.EXIT)
        if proc is not None:
            _end(proc, timeout)
        if conn is not None:
            conn.close()
        with self._calls:
            self._calls.notify_all()

    @property
    def running(self) -> bool:
        proc = self._proc
        return self._started and proc is not None and proc.poll() is None

    @property
    def process_id(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def stats(self) -> EngineStats:
        """The process's statistics, with the errors counted here (sensors, listeners, the process):
        its timing record, asked of the running process (so its step counter matches the steps
        received here; else the latest it sent), summarised here."""
        # (not on the receiving thread, a listener's: the answer would wait behind it)
        if self.running and self._hello.is_set() and threading.current_thread().name != RECEIVER:
            fresh = self._call(Call.STATS, STATS_TIMEOUT_S)
            if isinstance(fresh, tuple):
                self._timing(fresh)
        with self._lock:
            local = self._record.copy()
        theirs = self._child_record
        running = self.running
        if theirs is None:
            return local.summary(rate=self.rate, rate_now=self.rate_now, result=self.last_result, running=running)
        st = theirs.summary(rate=self.rate, rate_now=self.rate_now, result=self.last_result, running=running)
        return dataclasses.replace(st, errors=st.errors + local.errors, last_error=local.last_error or st.last_error)

    def _timing(self, timing: tuple) -> None:
        record, rate_now, _ = timing
        self._child_record = record
        self.rate_now = rate_now

    def reset_stats(self) -> None:
        super().reset_stats()
        self._send(Command.RESET_STATS)

    # -- the state: applied here, then sent ---------------------------------------------------
    def attach(self, node: int, sensor: Sensor, translation: int = 3, rotation: int = 3) -> None:
        super().attach(node, sensor, translation, rotation)
        self._send(Command.ATTACH, node, id(sensor), sensor.name, int(translation), int(rotation), mirror=True)

    def detach(self, node: int) -> Sensor | None:
        out = super().detach(node)
        self._send(Command.DETACH, node, mirror=True)
        return out

    def set_target(self, node: int, base_T_target: np.ndarray) -> None:
        super().set_target(node, base_T_target)
        self._send(Command.SET_TARGET, node, np.array(base_T_target, dtype=float), mirror=True)

    def rezero(self, node: int | None = None) -> None:
        super().rezero(node)
        self._send(Command.REZERO, node, mirror=True)

    def set_passive(self, node: int | None, passive: bool) -> None:
        super().set_passive(node, passive)
        self._send(Command.SET_PASSIVE, node, bool(passive), mirror=True)

    def set_lock(self, joint: int, value: float) -> None:
        super().set_lock(joint, value)
        self._send(Command.SET_LOCK, joint, float(value), mirror=True)

    def release_lock(self, joint: int | None = None) -> None:
        super().release_lock(joint)
        self._send(Command.RELEASE_LOCK, joint, mirror=True)

    def set_joint(self, joint: int, value: float, rezero: bool = True) -> None:
        super().set_joint(joint, value, rezero)
        self._send(Command.SET_JOINT, joint, float(value), bool(rezero), mirror=True)

    def set_q(self, q: np.ndarray, rezero: bool = True) -> None:
        super().set_q(q, rezero)
        self._send(Command.SET_Q, np.asarray(q, dtype=float).reshape(-1), bool(rezero), mirror=True)

    def reset(self) -> None:
        super().reset()
        self._send(Command.RESET, mirror=True)

    def set_step_options(self, **options: Any) -> None:
        super().set_step_options(**options)
        self._send(Command.STEP_OPTIONS, options)

    def set_step_guard(self, guard: Any) -> None:
        super().set_step_guard(guard)
        spec = None
        if guard is not None:
            spec = {"lower": guard.lower, "hard": guard.hard, "mode": guard.mode, "warn_time": guard.warn_time,
                    "period": guard.period}
        with self._send_lock:
            self._guard_spec = spec
            self._guard_sent = None
            self._send(Command.GUARD, spec)
            self._sync_guard()

    def _set_option(self, name: str, value: Any) -> None:
        with self._send_lock:
            self._options[name] = value
            self._send(Command.OPTION, name, value)

    def _set_obstacles(self, obstacles: list) -> None:
        with self._send_lock:
            self._obstacles = list(obstacles)
            self._send(Command.OBSTACLES, self._obstacles)
