"""The engine: a fixed-rate thread that turns sensor readings into joint motion.

Each tick (default 500 Hz) reads every attached sensor once, turns the readings into targets
(`targets`), runs one bounded `solver.step(q, targets, locked)` (the dragged target below
the pins) and stores the new q under a lock. The engine lowers its own rate to one the machine
can hold (`stats.adapt_rate`), rehearses the latest step on idle ticks of a live drag
(`solver.rehearse`), sleeps on an Event between deadlines (`wake()` ends the wait) and never
dies: a tick's exception is counted and the last good q kept. Every public method is
thread-safe; the solver runs outside the state lock, and a `reset()` / `set_joint()` during a
step wins. Kinematics, solver and clock are injected (`types` protocols, `Engine(clock=...)`):
no viser, no device driver here. The whole story, with the reasons: docs/engine.md.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import threading
import time
from typing import Any

import numpy as np

from .clock import RealClock, clock_parts  # noqa: F401  (RealClock: re-exported)
from .stats import (  # noqa: F401  (re-exported: the engine's public names)
    ADAPT_DOWN, ADAPT_HIGH, ADAPT_LOW, ADAPT_SLOW_TICK, ADAPT_UP, IDLE_AFTER_S, MIN_RATE_HZ, STATS_WINDOW,
    EngineStats, TickRecord, adapt_rate)
from .targets import (  # noqa: F401
    apply_delta, apply_reading, dragged_targets, solver_target, solver_targets)
from .types import (  # noqa: F401
    Attachment, KinematicsModel, StepListener, StepResult, StepSolver)
from ..sensors.base import Reading, Sensor

log = logging.getLogger(__name__)

#: Missed deadlines are not counted during this long after start() (viser, the first
#: client and the GIL make the first second noisy), s.
STARTUP_GRACE_S = 1.0
#: A drag is live while a sensor reading changed a target this recently, s: the ticks without a
#: solver step then rehearse the latest step (`Solver.rehearse`) to keep its caches warm.
REHEARSE_WINDOW_S = 0.25
#: A target is being dragged while its sensor says so (`sensor.dragging`, the gizmo's drag phase)
#: or a reading moved it this recently, s; with none such, the most recently moved one still is.
DRAG_WINDOW_S = 0.5
#: Adaptive rate: the share of missed deadlines is checked this often, s (`adapt_rate` decides).
ADAPT_EVERY_S = 0.5
#: The interpreter's thread switch interval while an engine runs, s (Python's default is 5 ms:
#: an engine thread waking for its 2 ms tick could wait that long for the GIL held by viser's
#: event loop decoding messages, and miss two deadlines). `start` lowers it to this, never raises it.
SWITCH_INTERVAL_S = 0.00025


class Engine:
    """The live state (q, targets, locks) and the fixed-rate thread that moves it.

    `on_step` (a `StepListener` or None) is called on the engine thread after every solver
    step whose q was stored (a recorder); it must only enqueue. An exception in it is
    counted like a step error and the engine goes on. `clock` (`clock_parts`; None: `RealClock`)
    gives every time the engine reads and what its thread waits on."""

    def __init__(self, kin: KinematicsModel, solver: StepSolver | None = None, rate: float = 500.0,
                 clock: Any = None):
        if not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"rate must be a positive number of Hz, got {rate!r}")
        self.kin = kin
        if solver is None:
            from ..collision.limit import solver_for
            solver = solver_for(kin)  # with the collision limit (active for shapes / obstacles)
        self.solver = solver
        self.clock = RealClock if clock is None else clock
        self._now, self._perf, new_event = clock_parts(clock)
        self.rate = float(rate)
        self.period = 1.0 / self.rate
        self.rate_now = self.rate  # the adaptive rate (see ADAPT_*)
        self.joints = list(kin.joints)
        self._index = {j: i for i, j in enumerate(self.joints)}
        self._home = np.array(kin.home(), dtype=float)

        self._lock = threading.RLock()  # guards the state below
        self._tick_lock = threading.Lock()  # one tick at a time (thread or tick())
        self._q = self._home.copy()
        self._version = 0  # bumped whenever q is written from outside a step
        self._attachments: dict[int, Attachment] = {}
        self._dragged: set[int] = set()  # nodes given the dragged level in the latest step
        self._locks: dict[int, float] = {}
        self._dirty = True  # inputs changed since the last converged step
        self._last_result: StepResult | None = None
        self._poses_cache: tuple[int, dict] | None = None
        self._q_serial = 0  # bumped on every q change (cache key)

        self._record = TickRecord()  # timing and counters (under self._lock)
        self._last_reading_at = -1e9  # monotonic time a reading last changed a target
        self._last_error_log = 0.0
        self._grace_until = 0.0  # monotonic time before which missed deadlines are not counted

        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake = new_event()  # set by wake(): tick now instead of at the deadline
        self._listeners: list[tuple[threading.Event, threading.Event | None]] = []
        self.on_step: StepListener | None = None
        self._q_sinks: list = []  # callables given every new q (a robot link's set_target)
        self._step_kwargs: dict[str, Any] = {}  # extra keywords of solver.step (avoid=...)
        self._guard: Any = None  # a step guard (filter / accept), e.g. safety.guard.SingularityGuard

    def set_step_options(self, **options: Any) -> None:
        """Keywords passed to every `solver.step` from now on (e.g. avoid=True); a value of None
        removes the keyword."""
        with self._lock:
            kw = dict(self._step_kwargs)
            for k, v in options.items():
                if v is None:
                    kw.pop(k, None)
                else:
                    kw[k] = v
            self._step_kwargs = kw
            self._dirty = True
        self._wake.set()

    def set_step_guard(self, guard: Any) -> None:
        """A guard around each step (None: none): `guard.filter(q, targets) -> targets` before
        it (another dict when it holds a target back for this tick: a step converged on that
        does not make the engine idle), `guard.accept(q_before, q_after) -> bool` after it
        (False: keep q_before)."""
        with self._lock:
            self._guard = guard
            self._dirty = True

    def subscribe(self, event: threading.Event, urgent: threading.Event | None = None) -> None:
        """`event` is set whenever q changes (the scene's publisher waits on it); `urgent` too,
        before it, when the change answers a new sensor reading (an operator's drag: the
        publisher sends it at once instead of at the next display period)."""
        with self._lock:
            self._listeners.append((event, urgent))

    def add_q_sink(self, sink) -> None:
        """`sink(q)` is called with every new q (after each tick that moved it, and after
        set_joint / set_q / reset / resync), with the engine lock held: it must be quick and
        must not call back into the engine (a robot link's `set_target`)."""
        with self._lock:
            self._q_sinks.append(sink)

    def remove_q_sink(self, sink) -> None:
        with self._lock:
            if sink in self._q_sinks:
                self._q_sinks.remove(sink)

    def _notify(self, fresh: bool = False) -> None:  # caller may hold the lock
        for ev, urgent in self._listeners:
            if fresh and urgent is not None:
                urgent.set()
            ev.set()
        for sink in self._q_sinks:
            try:
                sink(self._q.copy())
            except Exception as exc:  # a sink must not stop the engine
                self._record_error(exc, "q sink")

    def wake(self) -> None:
        """A sensor has a new reading (or an input changed): run the next tick now instead of
        at the next deadline (the schedule restarts from that tick). Cheap, any thread."""
        self._wake.set()

    # -- lifecycle --------------------------------------------------------------------------
    def start(self) -> None:
        """Start the fixed-rate thread (idempotent)."""
        with self._lock:
            if self._thread is not None and self._thread.is_alive():
                return
            self._stop.clear()
            if sys.getswitchinterval() > SWITCH_INTERVAL_S:
                sys.setswitchinterval(SWITCH_INTERVAL_S)
            self._grace_until = self._now() + STARTUP_GRACE_S
            self._thread = threading.Thread(target=self._run, name="cinegen-engine", daemon=True)
            self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        """Stop the thread and wait for it (sensors are not closed: their owner closes them)."""
        self._stop.set()
        self._wake.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)
        self._thread = None

    @property
    def running(self) -> bool:
        t = self._thread
        return t is not None and t.is_alive()

    def reset_stats(self) -> None:
        """Forget the timing statistics (tick and step times, rate, missed deadlines); the
        tick / step / error counters are kept."""
        with self._lock:
            self._record.reset_timing()

    def warmup(self) -> StepResult | None:
        """One tick before start() (compiles the solver kernels on first use), left out of
        the statistics. Returns the solver result."""
        result = self.tick()
        self.reset_stats()
        return result

    def _adapt(self, now: float, counted: int, missed: int) -> None:
        """Lower or raise the tick rate from the share of deadlines missed since the last check."""
        rate = adapt_rate(self.rate_now, self.rate, counted, missed)
        if rate != self.rate_now:
            log.debug("engine: %.0f Hz (requested %.0f Hz, %.1f %% of deadlines missed)", rate, self.rate,
                      100 * missed / counted if counted else 0.0)
            self.rate_now = rate

    def _run(self) -> None:
        clock = self._now
        deadline = clock()
        wake = self._wake
        adapt_at, counted, missed = deadline + STARTUP_GRACE_S + ADAPT_EVERY_S, 0, 0
        while not self._stop.is_set():
            wake.clear()  # a wake() from here on is seen by the wait below
            start = clock()
            if self.tick() is None:
                self._rehearse()
            period = 1.0 / self.rate_now
            deadline += period
            now = clock()
            if now >= self._grace_until:
                late = now > deadline
                slow = now - start > ADAPT_SLOW_TICK * period  # the tick's own work was long
                with self._lock:
                    self._record.deadline(late, woke_late=not slow)
                counted += 1
                missed += late and slow  # the rate's fault
                if now >= adapt_at:
                    self._adapt(now, counted, missed)
                    adapt_at, counted, missed = now + ADAPT_EVERY_S, 0, 0
            if now > deadline:
                # the tick ended after its slot (counted above); when more than a whole
                # period late, restart the schedule from now instead of bursting to catch up
                if now > deadline + period:
                    deadline = now
                time.sleep(0)  # still yield the GIL so viser's threads run
                continue
            delay = deadline - now
            if wake.wait(delay):
                # woken early (new reading): tick now, the next deadline a period after it
                deadline = clock()

    def _rehearse(self) -> None:
        """A tick without a solver step during a live drag: rehearse the latest step (outside the
        lock, not in the statistics; a solver without `rehearse` is left alone)."""
        if self._now() - self._last_reading_at > REHEARSE_WINDOW_S:
            return
        rehearse = getattr(self.solver, "rehearse", None)
        if rehearse is None:
            return
        try:
            if rehearse():
                self._record.rehearsals += 1
        except Exception as exc:  # the thread must never die
            self._record_error(exc, "rehearse")

    # -- sensors and targets ----------------------------------------------------------------
    def attach(self, node: int, sensor: Sensor, translation: int = 3, rotation: int = 3) -> None:
        """Let `sensor` drive `node`; the target starts at the node's current pose.

        translation / rotation: the dof driven (0..3 each); rotation 0 gives a position target.
        """
        if not (0 <= translation <= 3 and 0 <= rotation <= 3):
            raise ValueError("translation and rotation must be 0..3")
        if translation == 0 and rotation == 0:
            raise ValueError("a sensor constraint must drive at least one dof")
        with self._lock:
            pose = self._poses_locked().get(node)
            if pose is None:
                raise KeyError(f"unknown node {node}")
            self._attachments[node] = Attachment(node, sensor, int(translation), int(rotation),
                                                 np.array(pose, dtype=float))
            self._dirty = True

    def detach(self, node: int) -> Sensor | None:
        """Remove the node's sensor constraint (the node becomes free); returns the sensor."""
        with self._lock:
            att = self._attachments.pop(node, None)
            self._dirty = True
            return None if att is None else att.sensor

    def attachments(self) -> dict[int, tuple[Sensor, int, int]]:
        """{node: (sensor, translation, rotation)} of the active sensor constraints."""
        with self._lock:
            return {n: (a.sensor, a.translation, a.rotation) for n, a in self._attachments.items()}

    def target(self, node: int) -> np.ndarray | None:
        """The node's current target (4x4, base frame), None when the node is free."""
        with self._lock:
            att = self._attachments.get(node)
            return None if att is None else att.target.copy()

    def set_target(self, node: int, base_T_target: np.ndarray) -> None:
        """Set an attached node's target directly (scripts); the pose must be finite."""
        T = np.asarray(base_T_target, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError("target must be a finite 4x4 matrix")
        with self._lock:
            att = self._attachments[node]
            att.target = T.copy()
            att.passive = False
            self._dirty = True
        self._wake.set()

    def rezero(self, node: int | None = None) -> None:
        """Snap a node's target (all targets when node is None) to the node's current pose."""
        with self._lock:
            poses = self._poses_locked()
            for n, att in self._attachments.items():
                if node is None or n == node:
                    att.target = np.array(poses[n], dtype=float)
            self._dirty = True

    def set_passive(self, node: int | None, passive: bool) -> None:
        """A passive target follows the mechanism (it is re-snapped to the node after every
        step) until its sensor produces a reading. The scene makes the other constraints
        passive while a motor slider drives the robot. node None: every attachment."""
        with self._lock:
            poses = self._poses_locked()
            for n, att in self._attachments.items():
                if node is None or n == node:
                    att.passive = bool(passive)
                    att.target = np.array(poses[n], dtype=float)
            self._dirty = True

    def is_passive(self, node: int) -> bool:
        with self._lock:
            att = self._attachments.get(node)
            return bool(att and att.passive)

    # -- joints -----------------------------------------------------------------------------
    def set_lock(self, joint: int, value: float) -> None:
        """Hold joint `joint` (an id of kin.joints) at `value` (rad or m) while the rest solves."""
        value = float(value)
        if not np.isfinite(value):
            raise ValueError("lock value must be finite")
        if joint not in self._index:
            raise KeyError(f"unknown joint {joint}")
        with self._lock:
            self._locks[joint] = value
            self._dirty = True
        self._wake.set()

    def release_lock(self, joint: int | None = None) -> None:
        """Release one lock (all locks when joint is None)."""
        with self._lock:
            if joint is None:
                self._locks.clear()
            else:
                self._locks.pop(joint, None)
            self._dirty = True

    @property
    def locks(self) -> dict[int, float]:
        with self._lock:
            return dict(self._locks)

    def set_joint(self, joint: int, value: float, rezero: bool = True) -> None:
        """Set one joint directly (a serial robot's slider), clamped to its limits; attached
        targets are re-snapped so they do not pull the robot back (rezero=True)."""
        value = float(value)
        if not np.isfinite(value):
            raise ValueError("joint value must be finite")
        i = self._index[joint]
        lo, hi = self._limits()[i]
        with self._lock:
            q = self._q.copy()
            q[i] = min(max(value, lo), hi)
            self._write_q(q)
            if rezero:
                poses = self._poses_locked()
                for n, att in self._attachments.items():
                    att.target = np.array(poses[n], dtype=float)

    def set_q(self, q: np.ndarray, rezero: bool = True) -> None:
        """Replace the whole joint vector (finite, clamped to limits)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != self._q.shape or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be {self._q.shape[0]} finite values")
        lim = self._limits()
        q = np.clip(q, lim[:, 0], lim[:, 1])
        with self._lock:
            self._write_q(q)
            if rezero:
                poses = self._poses_locked()
                for n, att in self._attachments.items():
                    att.target = np.array(poses[n], dtype=float)

    def resync(self, q: np.ndarray) -> None:
        """Start from a robot's measured joints (any thread): q = `q` (clamped), targets
        re-snapped onto the links, locks kept; a step running meanwhile is discarded."""
        self.set_q(q, rezero=True)
        self._wake.set()

    def reset(self) -> None:
        """Back to the home configuration: q = home, targets at their home poses, locks released."""
        with self._lock:
            self._locks.clear()
            self._write_q(self._home.copy())
            poses = self._poses_locked()
            for n, att in self._attachments.items():
                att.target = np.array(poses[n], dtype=float)
                att.passive = False

    def _write_q(self, q: np.ndarray) -> None:  # caller holds self._lock
        """q written from outside a step (set_joint, set_q, reset): it supersedes what the
        sensors queued before it, which is dropped (an Undo or a Reset right after a release
        would else be undone by the drag's last reading, read at the next tick)."""
        self._q = q
        self._version += 1
        self._q_serial += 1
        self._dirty = True
        for att in self._attachments.values():
            try:
                att.sensor.read()
            except Exception as exc:
                self._record_error(exc, f"sensor {getattr(att.sensor, 'name', '?')}")
        self._notify()

    def _limits(self) -> np.ndarray:
        lim = getattr(self.kin, "limits", None)
        n = len(self.joints)
        if lim is None:
            return np.tile([-np.inf, np.inf], (n, 1))
        lim = np.array(lim, dtype=float).reshape(n, 2)
        lim = np.where(np.isnan(lim), np.array([-np.inf, np.inf]), lim)
        return lim

    # -- reading the state ------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        with self._lock:
            return self._q.copy()

    @property
    def home(self) -> np.ndarray:
        return self._home.copy()

    def poses(self) -> dict[int, np.ndarray]:
        """{node: base_T_node} at the current q (cached per q change; do not modify). The forward
        kinematics runs outside the state lock (q arrays are replaced, never written in place), so
        the engine thread never waits on a reader computing poses."""
        with self._lock:
            cache, serial, q = self._poses_cache, self._q_serial, self._q
            if cache is not None and cache[0] == serial:
                return dict(cache[1])
        poses = self.kin.forward(q)
        with self._lock:
            if self._q_serial == serial:
                self._poses_cache = (serial, poses)
        return dict(poses)

    def _poses_locked(self) -> dict[int, np.ndarray]:
        cache = self._poses_cache
        if cache is not None and cache[0] == self._q_serial:
            return cache[1]
        poses = self.kin.forward(self._q)
        self._poses_cache = (self._q_serial, poses)
        return poses

    def snapshot(self) -> tuple[np.ndarray, dict[int, Attachment], dict[int, float]]:
        """(q, {node: a copy of its Attachment}, locks), taken together under the state lock."""
        with self._lock:
            atts = {n: dataclasses.replace(a, target=a.target.copy()) for n, a in self._attachments.items()}
            return self._q.copy(), atts, dict(self._locks)

    @property
    def last_result(self) -> StepResult | None:
        with self._lock:
            return self._last_result

    @property
    def stats(self) -> EngineStats:
        with self._lock:
            self._record.compiled = bool(getattr(self.solver, "compiled", True))
            record, result = self._record.copy(), self._last_result
        return record.summary(rate=self.rate, rate_now=self.rate_now, result=result, running=self.running,
                              now=self._now())

    def timing(self) -> tuple[TickRecord, float, bool]:
        """(a copy of the timing record, the adaptive rate, running): what `stats` summarises, for
        an engine process to send (the medians are then computed by the app, not beside the thread)."""
        with self._lock:
            self._record.compiled = bool(getattr(self.solver, "compiled", True))
            return self._record.copy(), self.rate_now, self.running

    # -- one tick ---------------------------------------------------------------------------
    def tick(self) -> StepResult | None:
        """One synchronous step: read sensors, update targets, solve, store q.

        Returns the solver result (None when the step was skipped or failed)."""
        with self._tick_lock:
            perf = self._perf
            t0 = perf()
            result = None
            try:
                result = self._tick_inner()
            except Exception as exc:  # the thread must never die
                self._record_error(exc)
            dt = perf() - t0
            with self._lock:
                self._record.tick(dt, self._now())
            return result

    def _tick_inner(self) -> StepResult | None:
        # 1. sensors: read each distinct sensor once, outside the state lock
        with self._lock:
            atts = list(self._attachments.values())
            version = self._version
        readings: dict[int, Reading | None] = {}
        for att in atts:
            sid = id(att.sensor)
            if sid not in readings:
                try:
                    readings[sid] = att.sensor.read()
                except Exception as exc:
                    readings[sid] = None
                    self._record_error(exc, f"sensor {getattr(att.sensor, 'name', '?')}")

        # 2. readings -> targets
        with self._lock:
            if self._version != version:
                readings = {}  # read before q was written from outside: superseded (_write_q)
            do_reset = False
            fresh = False  # a reading changed a target in this tick
            for att in atts:
                rd = readings.get(id(att.sensor))
                if rd is None or self._attachments.get(att.node) is not att:
                    continue
                if "reset" in rd.events:
                    do_reset = True
                now = self._now()
                if apply_reading(att, rd, lambda node: self._poses_locked()[node], now):
                    self._dirty = True
                    fresh = True
                    self._last_reading_at = now
            if do_reset:
                self.reset()
            if not self._dirty and getattr(self._last_result, "status", None) == "converged":
                return None  # idle: nothing changed since the mechanism converged
            q0 = self._q.copy()
            version = self._version
            targets = self._targets_locked()
            locked = dict(self._locks)
            self._dirty = False

        # 3. one bounded solver step (outside the lock)
        guard, kwargs = self._guard, self._step_kwargs
        wanted = targets
        if guard is not None and targets:
            targets = guard.filter(q0, targets)  # a new dict: a target held back for this tick
        perf = self._perf
        t_solve = perf()
        result = self.solver.step(q0, targets, locked, **kwargs) if kwargs else self.solver.step(q0, targets, locked)
        t_solve = perf() - t_solve
        q_new = np.asarray(result.q, dtype=float).reshape(-1)
        if q_new.shape != q0.shape or not np.all(np.isfinite(q_new)):
            raise FloatingPointError(f"solver returned a non-finite or mis-shaped q ({result.status})")
        if guard is not None and targets and not guard.accept(q0, q_new):
            q_new = q0  # the guard holds the previous configuration

        # 4. store
        with self._lock:
            self._record.solve(t_solve, self._now())
            self._last_result = result
            if self._version != version:
                return result  # reset / set_joint during the step: theirs wins
            moved = not np.array_equal(q_new, self._q)
            self._q = q_new
            if moved:
                self._q_serial += 1
                self._notify(fresh)
            if getattr(result, "status", None) != "converged" or targets is not wanted:
                # keep stepping until converged on the targets wanted, not on the part of the
                # way the guard let through this tick (else the robot stops short of them)
                self._dirty = True
            passive = [a for a in self._attachments.values() if a.passive]
            if passive:
                poses = self._poses_locked()
                for a in passive:
                    a.target = np.array(poses[a.node], dtype=float)
            listener = self.on_step
            atts = dict(self._attachments) if listener is not None else None
        if listener is not None:
            try:
                listener(q_new.copy(), result, atts)
            except Exception as exc:  # a listener must not stop the engine
                self._record_error(exc, "step listener")
        return result

    def dragged_nodes(self) -> set[int]:
        """The active (not passive) targets being dragged: their sensor says so (`dragging`) or a
        reading moved them within DRAG_WINDOW_S; when none is, the most recently moved one
        (released, it still yields to the pins). Empty when no reading ever moved one."""
        with self._lock:
            return self._dragged_locked(self._now())

    def _dragged_locked(self, now: float) -> set[int]:  # caller holds self._lock
        return dragged_targets(self._attachments.values(), now, DRAG_WINDOW_S)

    def _targets_locked(self) -> dict:  # caller holds self._lock
        """The solver's targets (`targets.solver_targets`: pins and the dragged level)."""
        targets, self._dragged = solver_targets(self._attachments, self._dragged,
                                                lambda: self._dragged_locked(self._now()), self._poses_locked)
        return targets

    def record_error(self, exc: BaseException, where: str) -> None:
        """Count an error of `where` in the statistics and log it (at most one traceback a second)."""
        self._record_error(exc, where)

    def _record_error(self, exc: BaseException, where: str = "step") -> None:
        msg = f"{where}: {type(exc).__name__}: {exc}"
        now = self._now()
        with self._lock:
            self._record.error(msg)
            self._dirty = True
            quiet = now - self._last_error_log < 1.0
            if not quiet:
                self._last_error_log = now
        if not quiet:  # at most one traceback a second
            log.error("engine %s", msg, exc_info=(type(exc), exc, exc.__traceback__))

