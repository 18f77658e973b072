"""`SerialDeviceSensor`: a Spaceball or Magellan/SpaceMouse on a serial port, as a Sensor.

One daemon thread per sensor owns the port: it opens it with the device's line settings, runs
the device's init script, reads, decodes, maps counts to motion (`DeviceMapping`) and pushes
`Reading`s. Everything device-specific (line settings, decoder, init script, heartbeat, goodbye)
comes from the device's `DeviceProtocol` (protocols.py; the protocol facts are in
docs/serial-devices-protocol.md). It survives the faults of a serial link:

- unplugged adapter / vanished pty: the read or write raises (pyserial `SerialException`,
  `OSError` EIO) -> the port is closed, `status = "disconnected"` (logged once), and the
  thread retries with exponential back-off (`Timing.retry_initial` .. `retry_max` s) until the
  path exists and opens again; then init runs again and `status = "ok"`;
- silent cable: after `heartbeat_interval` s without a byte the thread sends the protocol's
  heartbeat (Spaceball `%ping\\r`, echoed; Magellan `mQ\\r`, answered `m<mode>`); no byte within
  `heartbeat_timeout` s -> treated as lost. A device that did not answer the heartbeat probe
  at init (e.g. a 2003 without `%`) is watched by read errors only (logged);
- device reset (`@` greeting; a Magellan answering `mQ` with another mode): init re-runs;
- stuck XOFF: writes have a `Timing.write_timeout`;
- RTS/CTS on a pseudo-terminal may stall writes: it is never enabled on a pty.

`status`: "connecting" (port open, init running), "ok", "disconnected". `model` is the
detected model (None until known). `close()` stops the thread (joined within ~1 s) and
closes the port.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import re
import threading
import time
from dataclasses import dataclass
from typing import Callable

import serial

from .base import Sensor, SensorInfo
from .events import Reply
from .mapping import DeviceMapping
from .protocols import PROTOCOLS, DeviceOptions, LineSettings

log = logging.getLogger(__name__)

DEVICES = tuple(PROTOCOLS)


@dataclass(frozen=True)
class Timing:
    """How long the sensor waits (s): reconnect back-off from `retry_initial` doubling up to
    `retry_max`; heartbeat after `heartbeat_interval` of silence, lost after `heartbeat_timeout`
    more; a command's reply (`reply_timeout`), the reset greeting (`reset_timeout`), a write
    blocked by flow control (`write_timeout`)."""

    retry_initial: float = 0.1
    retry_max: float = 2.0
    heartbeat_interval: float = 1.0
    heartbeat_timeout: float = 1.0
    reply_timeout: float = 0.5
    reset_timeout: float = 3.0
    write_timeout: float = 0.5


_PTY_RE = re.compile(r"^/dev/(pts/\d+|ptmx|ttys\d+|tty[p-za-e][0-9a-f])$")


def is_pty(path: str) -> bool:
    """True when `path` (or what its symlinks point to) is a pseudo-terminal slave."""
    return bool(_PTY_RE.match(os.path.realpath(path)))


class _Lost(Exception):
    """The device stopped answering or the port went away."""


class SerialDeviceSensor(Sensor):
    """A serial 6-dof device as a `Sensor`.

    SerialDeviceSensor(sensor_id, port, device="spaceball"|"magellan", baud=None,
    translation=3, rotation=3, mapping=None, name=None, *, line=None, timing=Timing(),
    options=DeviceOptions(), on_event=None, on_status=None, autostart=False)

    `line` (a `LineSettings`) replaces the device's line settings; `baud` overrides only the
    baud rate. `timing` (a `Timing`) and `options` (a `DeviceOptions`: compressed, beep) group
    the rest. `mapping` (a `DeviceMapping`, default one for the device) gets the sensor's
    translation / rotation limits. `on_event(event)` is called from the reader thread for
    every decoded event (the monitor uses it), `on_status(status)` on every status change.
    """

    def __init__(self, sensor_id: int, port: str, device: str = "spaceball", baud: int | None = None,
                 translation: int = 3, rotation: int = 3, mapping: DeviceMapping | None = None,
                 name: str | None = None, *, line: LineSettings | None = None,
                 timing: Timing = Timing(), options: DeviceOptions = DeviceOptions(),
                 on_event: Callable | None = None, on_status: Callable[[str], None] | None = None,
                 autostart: bool = False):
        if device not in PROTOCOLS:
            raise ValueError(f"device must be one of {DEVICES}, not {device!r}")
        self.device = device
        self.protocol = PROTOCOLS[device]
        super().__init__(sensor_id, translation, rotation, name)
        self.port = str(port)
        line = line or self.protocol.line
        self.line = dataclasses.replace(line, baudrate=int(baud)) if baud else line
        self.timing = timing
        self.options = options
        self.mapping = mapping or DeviceMapping(device)
        self.mapping.translation = translation
        self.mapping.rotation = rotation
        self.on_event = on_event
        self.on_status = on_status
        self.status = "disconnected"
        self.model: str | None = None
        self.last_error: str | None = None
        self.last_problem: str | None = None  # latest bad input, with its byte offset
        self._problem_logged = -1e9
        self.connects = 0  # successful (re)connections
        self.heartbeat_supported: bool | None = None
        self.decoder = self.protocol.new_decoder()
        self._bad_prev = [0, 0, 0]  # bad_bytes, bad_packets, packets of previous connections
        self._ser: serial.Serial | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._initialising = False
        self._need_init = False
        if autostart:
            self.start()

    # -- public ---------------------------------------------------------------------------
    @property
    def bad_bytes(self) -> int:
        return self._bad_prev[0] + self.decoder.bad_bytes

    @property
    def bad_packets(self) -> int:
        return self._bad_prev[1] + self.decoder.bad_packets

    @property
    def packets(self) -> int:
        return self._bad_prev[2] + self.decoder.packets

    def set_camera(self, R, convention: str = "opengl") -> None:
        """base_R_camera of the viewer for frame "camera" (see DeviceMapping.set_camera)."""
        self.mapping.set_camera(R, convention)

    def info(self) -> SensorInfo:
        return SensorInfo(self.id, self.name, self.device, self.status, self.translation, self.rotation,
                          extra=dict(port=self.port, model=self.model, mode=self.mapping.mode,
                                     frame=self.mapping.frame, packets=self.packets,
                                     bad_bytes=self.bad_bytes, bad_packets=self.bad_packets,
                                     last_error=self.last_error, last_problem=self.last_problem))

    def start(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"serial-{self.device}-{self.id}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=1.0)
        if t is None or not t.is_alive():
            self._close_port()
        self._thread = None

    # -- thread ---------------------------------------------------------------------------
    def _set_status(self, status: str) -> None:
        if status != self.status:
            self.status = status
            if self.on_status is not None:
                try:
                    self.on_status(status)
                except Exception:  # a monitor's print must not kill the reader
                    log.exception("on_status callback failed")

    def _run(self) -> None:
        delay = self.timing.retry_initial
        reported = False
        while not self._stop.is_set():
            try:
                self._open()
                self._set_status("connecting")
                self._initialise()
                self._set_status("ok")
                self.connects += 1
                reported = False
                delay = self.timing.retry_initial
                log.info("%s: %s connected (%s)", self.name, self.port, self.model or "model unknown")
                self._serve()
            except (_Lost, serial.SerialException, OSError, ValueError) as exc:
                self.last_error = str(exc) or type(exc).__name__
                if not reported and not self._stop.is_set():
                    log.warning("%s: %s disconnected (%s); retrying", self.name, self.port, self.last_error)
                    reported = True
            except Exception as exc:  # a bug must not kill the reader: log it, reconnect
                self.last_error = f"{type(exc).__name__}: {exc}"
                log.exception("%s: %s: unexpected error; reconnecting", self.name, self.port)
            finally:
                if self._stop.is_set():
                    self._goodbye()
                self._close_port()
            if self._stop.is_set():
                break
            self._set_status("disconnected")
            self._stop.wait(delay)
            delay = min(delay * 2.0, self.timing.retry_max)
        self._set_status("disconnected")

    def _open(self) -> None:
        if not os.path.exists(self.port):
            raise _Lost("port not found")
        s = self.line.pyserial()
        if is_pty(self.port):
            s["rtscts"] = False  # nothing drives CTS on a pty: writes could stall
        ser = serial.Serial(timeout=0.05, write_timeout=self.timing.write_timeout, **s)
        ser.port = self.port
        ser.open()
        self._ser = ser
        self._rtscts = s["rtscts"]
        # a fresh decoder per connection (another model may have been plugged in)
        d = self.decoder
        self._bad_prev = [self._bad_prev[0] + d.bad_bytes, self._bad_prev[1] + d.bad_packets,
                          self._bad_prev[2] + d.packets]
        self.decoder = self.protocol.new_decoder()
        self.model = None
        self.mapping.reset_state()

    def _close_port(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except Exception:  # already dead
                pass

    def _goodbye(self) -> None:
        """On shutdown: the protocol's goodbye (Spaceball: ball data off), best effort."""
        goodbye = self.protocol.goodbye
        if self._ser is not None and goodbye is not None and self.status == "ok":
            try:
                self._ser.write(goodbye)
                self._ser.flush()
            except Exception:
                pass

    # -- the Link an init script uses (protocols.Link) ------------------------------------
    def write(self, data: bytes) -> None:
        """Send bytes to the device (`_Lost` when the port is closed or the sensor is closing)."""
        ser = self._ser
        if ser is None:
            raise _Lost("port closed")
        if self._stop.is_set():  # closing: send nothing more (each write may block, stuck XOFF)
            raise _Lost("closing")
        try:
            if self.protocol.paced_without_cts and not self._rtscts:
                for i in range(len(data)):  # without CTS: at most one byte per ms
                    ser.write(data[i:i + 1])
                    time.sleep(0.001)
            else:
                ser.write(data)
        except serial.SerialTimeoutException:
            log.debug("%s: write timed out (XOFF?)", self.name)

    def _read(self) -> bytes:
        ser = self._ser
        if ser is None:
            raise _Lost("port closed")
        return ser.read(max(1, ser.in_waiting))

    def _handle(self, data: bytes) -> list:
        dec = self.decoder
        seen = getattr(dec, "problem_count", 0)
        events = dec.feed(data)
        if getattr(dec, "problem_count", 0) != seen:
            problem = f"{dec.last_problem} (since connect)"
            now = time.monotonic()
            if now - self._problem_logged >= 1.0:  # at most one line a second
                self._problem_logged = now
                log.warning("%s on %s: %s; %d bad bytes in all", self.name, self.port,
                            problem, self.bad_bytes)
            self.last_problem = problem  # after the log line: whoever sees it can find the line
        self.model = self.decoder.model
        for ev in events:
            if self.on_event is not None:
                try:
                    self.on_event(ev)
                except Exception:
                    log.exception("on_event callback failed")
            if not self._initialising:
                reason = self.protocol.reinit_reason(ev)
                if reason is not None:
                    log.info("%s: %s; re-initialising", self.name, reason)
                    self._need_init = True
            reading = self.mapping.process(ev)
            if reading is not None:
                self.push(reading)
        return events

    def wait(self, match: Callable, timeout: float | None = None):
        """Read and handle until an event satisfies `match` (returned) or `timeout` s (default:
        the reply timeout) pass (None)."""
        deadline = time.monotonic() + (self.timing.reply_timeout if timeout is None else timeout)
        while not self._stop.is_set() and time.monotonic() < deadline:
            data = self._read()
            if data:
                self._got_bytes = True
                for ev in self._handle(data):
                    if match(ev):
                        return ev
        return None

    def command(self, cmd: bytes, header: str | None, timeout: float | None = None):
        """Send `cmd`; return the first reply with `header` (None: none in time, or no header)."""
        self.write(cmd)
        if header is None:
            return None
        return self.wait(lambda ev: isinstance(ev, Reply) and ev.header == header, timeout)

    def _initialise(self, after_reset: bool = False) -> None:
        """Run the protocol's init script and the heartbeat probe (after a device reset the
        reset command is skipped)."""
        self._initialising = True
        self._need_init = False
        self._got_bytes = False
        try:
            if not after_reset:
                self._ser.reset_input_buffer()
                self.decoder.reset()
            self.mapping.reset_state()
            p = self.protocol
            p.init_script(self, after_reset, self.options, self.timing.reset_timeout)
            self.heartbeat_supported = self.command(p.heartbeat, p.heartbeat_reply) is not None
            if not self.heartbeat_supported:
                log.info("%s: no answer to %s; silent-cable detection off", self.name,
                         p.heartbeat.decode("ascii").strip())
            if not self._got_bytes:
                raise _Lost("no answer from the device")
        finally:
            self._initialising = False
        self.model = self.decoder.model

    def _serve(self) -> None:
        last_rx = time.monotonic()
        ping_sent: float | None = None
        ping = self.protocol.heartbeat
        while not self._stop.is_set():
            data = self._read()
            now = time.monotonic()
            if data:
                last_rx, ping_sent = now, None
                self._handle(data)
            if self._need_init:
                self._set_status("connecting")
                self._initialise(after_reset=True)
                self._set_status("ok")
                last_rx, ping_sent = time.monotonic(), None
                continue
            if not self.heartbeat_supported:
                continue
            if ping_sent is None:
                if now - last_rx > self.timing.heartbeat_interval:
                    self.write(ping)
                    ping_sent = now
            elif now - ping_sent > self.timing.heartbeat_timeout:
                raise _Lost("no answer to the heartbeat")
