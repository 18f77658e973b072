"""The engine process: one robot's `Engine` in an interpreter of its own, driven over a socket by `remote`.

`python -m cinegen_app.engine.host FD` is started by `remote.ProcessEngine` with one end
of a socket pair as FD. The first message is (robot, rate); the host builds the kinematics, the
solver and the `Engine` from it, answers ("hello",), then applies the commands it receives in
order (`(seq, name, args)`, see `COMMANDS`) and sends back, batched by one sender thread:

- ("step", applied, q, result, targets, passive, moved_at, locks) after every stored solver step
  (the engine's step listener: it only enqueues), `applied` being the last command seq applied;
- ("state", applied, q, None, targets, ...) after every command, so the app's copy ends where
  the engine is;
- ("stats", record, rate_now, running) every STATS_EVERY_S (the engine's timing record, which the
  app summarises); ("reply", call_id, value) to a call (warm-up, tick, the timing record).

Sensors stay in the app: a reading it forwards ("readings") is pushed into the `Relay` sensor
standing for that sensor here, and the engine reads it at its next tick. The host ignores Ctrl-C
and SIGTERM (the app stops it); it ends when the socket closes, so it never outlives the app.
Keeping the fixed-rate thread away from the app's interpreter lock (viser's event loop, the
publisher, the GUI) is the reason for the process.
"""

from __future__ import annotations

import dataclasses
import logging
import queue
import signal
import sys
import threading
import time
from multiprocessing.connection import Connection

from .core import Engine
from .protocol import FORWARDED, Call, Command, Reply
from .stats import settle_gc
from ..collision.limit import collision_model, solver_for  # imported before the robot comes: a spare
# host is ready sooner
from ..kinematics.tree import Kinematics
from ..sensors.base import Sensor

log = logging.getLogger("cinegen.engine.host")

#: The engine's timing record is sent this often, s (the app also asks for it: `stats`).
STATS_EVERY_S = 1.0


class Relay(Sensor):
    """The engine's side of an app sensor: a mailbox the forwarded readings are pushed into, with
    the app sensor's name and drag state."""

    device = "relay"

    def __init__(self, key: int, name: str):
        super().__init__(key, name=name)
        self.dragging = False


def lite(result):
    """A solver result to send: the worst loop's constraint object is left out (the app does not
    read it, and it would carry the whole robot model)."""
    if result is None or getattr(result, "worst_loop", None) is None:
        return result
    try:
        return dataclasses.replace(result, worst_loop=None)
    except TypeError:  # not a dataclass (a test's solver): sent as it is
        return result


class Host:
    """The engine of one robot and the commands that drive it (see the module)."""

    def __init__(self, conn: Connection, robot, rate: float):
        self.conn = conn
        self.kin = Kinematics(robot)
        self.solver = solver_for(self.kin)  # the collision limit, as the app's solver
        self.engine = Engine(self.kin, self.solver, rate=rate)
        self.engine.on_step = self._on_step
        self.relays: dict[int, Relay] = {}
        self.applied = 0  # seq of the last command applied
        self.guard = None
        self.out: queue.SimpleQueue = queue.SimpleQueue()
        self._sender = threading.Thread(target=self._send_loop, name="cinegen-engine-sender", daemon=True)
        self._sender.start()

    # -- to the app ---------------------------------------------------------------------------
    def _send_loop(self) -> None:
        while True:
            item = self.out.get()
            if item is None:
                return
            batch = [item]
            while True:
                try:
                    nxt = self.out.get_nowait()
                except queue.Empty:
                    break
                if nxt is None:
                    self._send(batch)
                    return
                batch.append(nxt)
            self._send(batch)

    def _send(self, batch: list) -> None:
        try:
            self.conn.send(batch)
        except (OSError, ValueError):  # the app is gone: the main loop ends on EOF
            pass

    def _on_step(self, q, result, atts) -> None:
        """The engine's step listener (engine thread): enqueue the step, nothing more."""
        self.out.put((Reply.STEP.value, self.applied, q, lite(result), *self._targets(atts), self.engine.locks))

    @staticmethod
    def _targets(atts, copy: bool = True) -> tuple[dict, dict, dict]:
        return ({n: a.target.copy() if copy else a.target for n, a in atts.items()},
                {n: a.passive for n, a in atts.items()}, {n: a.moved_at for n, a in atts.items()})

    def _state(self) -> None:
        q, atts, locks = self.engine.snapshot()  # copies already
        self.out.put((Reply.STATE.value, self.applied, q, None, *self._targets(atts, copy=False), locks))

    # -- from the app -------------------------------------------------------------------------
    def serve(self) -> None:
        next_stats = time.monotonic()
        while True:
            timeout = max(0.0, next_stats - time.monotonic())
            try:
                ready = self.conn.poll(timeout)
                msg = self.conn.recv() if ready else None
            except (EOFError, OSError):
                break
            if msg is not None:
                if msg[1] == Command.EXIT:
                    break
                self.handle(*msg)
            if time.monotonic() >= next_stats:
                next_stats = time.monotonic() + STATS_EVERY_S
                self.out.put((Reply.STATS.value, *self.engine.timing()))
        self.engine.stop()
        self.out.put(None)
        self._sender.join(1.0)

    def handle(self, seq: int, name: str, args: tuple) -> None:
        """Apply one command; an error is counted in the engine's statistics, never raised."""
        try:
            COMMANDS[name](self, *args)
        except Exception as exc:
            self.engine.record_error(exc, f"command {name}")
        if name == Command.CALL:
            return
        self.applied = max(self.applied, seq)
        if name != Command.READINGS:
            self._state()

    # the commands (args as sent by remote.ProcessEngine)
    def c_readings(self, items: dict) -> None:
        for key, (reading, dragging) in items.items():
            relay = self.relays.get(key)
            if relay is None:
                continue
            relay.dragging = bool(dragging)
            if reading is not None:
                relay.push(reading)
        self.engine.wake()

    def c_attach(self, node: int, key: int, name: str, translation: int, rotation: int) -> None:
        relay = self.relays.get(key)
        if relay is None:
            relay = self.relays[key] = Relay(key, name)
        self.engine.attach(node, relay, translation, rotation)

    def c_detach(self, node: int) -> None:
        self.engine.detach(node)
        used = {id(s) for s, _, _ in self.engine.attachments().values()}
        for key in [k for k, r in self.relays.items() if id(r) not in used]:
            del self.relays[key]

    def c_restore(self, node: int, target, passive: bool) -> None:
        """An attachment's target and passive flag as the app has them (a restarted host)."""
        self.engine.set_target(node, target)
        if passive:
            self.engine.set_passive(node, True)

    def c_guard(self, spec: dict | None) -> None:
        if spec is None:
            self.guard = None
        else:
            from ..safety.guard import SingularityGuard
            self.guard = SingularityGuard(self.kin, self.solver, **spec)
        self.engine.set_step_guard(self.guard)

    def c_guard_state(self, mode: str, state) -> None:
        if self.guard is not None:
            self.guard.mode = mode
            self.guard.restore(state)

    def c_option(self, name: str, value) -> None:
        setattr(self.solver.options, name, value)
        self.engine.set_step_options()  # the next tick steps with it

    def c_obstacles(self, obstacles: list) -> None:
        collision_model(self.solver).set_obstacles(obstacles)
        self.engine.wake()

    def c_call(self, call_id: int, what: str) -> None:
        try:
            if what == Call.STATS:
                value = self.engine.timing()
            else:
                value = lite(self.engine.warmup() if what == Call.WARMUP else self.engine.tick())
        except Exception as exc:  # the engine's own methods do not raise; say so if one did
            value = exc
        if what == Call.WARMUP:
            settle_gc()
        self.out.put((Reply.REPLY.value, call_id, value))


def _forward(method: str):
    return lambda host, *args: getattr(host.engine, method)(*args)


COMMANDS = {
    Command.READINGS: Host.c_readings, Command.ATTACH: Host.c_attach, Command.DETACH: Host.c_detach,
    Command.RESTORE: Host.c_restore, Command.GUARD: Host.c_guard, Command.GUARD_STATE: Host.c_guard_state,
    Command.OPTION: Host.c_option, Command.OBSTACLES: Host.c_obstacles, Command.CALL: Host.c_call,
    Command.STEP_OPTIONS: lambda host, options: host.engine.set_step_options(**options),
    **{command: _forward(command.value) for command in FORWARDED},
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    for sig in (signal.SIGINT, signal.SIGTERM):  # the app stops the host: closing the socket
        signal.signal(sig, signal.SIG_IGN)
    logging.basicConfig(level=logging.WARNING, format="engine process: %(levelname)s %(name)s: %(message)s")
    conn = Connection(int(argv[0]))
    # the kernels load (or compile, side by side with the app: engine.prepare) while this
    # process waits for its robot; the engine runs them as plain Python until then
    from .prepare import prepare_in_background
    prepare_in_background()
    try:
        robot, rate = conn.recv()
        host = Host(conn, robot, rate)
    except (EOFError, OSError):
        return 0
    except Exception as exc:  # the app reports it and keeps its last q
        try:
            conn.send([(Reply.FAILED.value, f"{type(exc).__name__}: {exc}")])
        except OSError:
            pass
        return 1
    host.out.put((Reply.HELLO.value,))
    host.serve()
    return 0


if __name__ == "__main__":
    sys.exit(main())
