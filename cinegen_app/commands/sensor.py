"""`cinegen sensor PORT [--device spaceball|magellan] [--baud N]`: a live terminal monitor.

For a user checking their cable: opens the port exactly as the app does
(`SerialDeviceSensor`: line settings, init, heartbeat, reconnect), then prints the status,
the detected model, every decoded event (raw counts of each data packet, buttons, resets,
device errors, replies) and, every two seconds, the packet and bad-byte counters.
Ctrl-C exits with status 0.
"""

from __future__ import annotations

import sys
import time

from ..sensors.events import Buttons, DeviceError, Motion, Reply, Reset
from ..sensors.serial_port import SerialDeviceSensor


def _key(k):
    return (isinstance(k, str), str(k).zfill(3))


def describe(ev) -> str:
    """One line for one decoder event."""
    if isinstance(ev, Motion):
        t = " ".join(f"{v:6d}" for v in ev.translation)
        r = " ".join(f"{v:6d}" for v in ev.rotation)
        per = "" if ev.period is None else f"  dt {ev.period * 1000:6.1f} ms"
        return f"motion   T {t}   R {r}{per}"
    if isinstance(ev, Buttons):
        keys = ", ".join(str(k) for k in sorted(ev.pressed, key=_key)) or "-"
        return f"buttons  {keys}"
    if isinstance(ev, Reset):
        return f"reset    {ev.text}"
    if isinstance(ev, DeviceError):
        return "error    " + (", ".join(ev.messages) or f"code {ev.code}")
    if isinstance(ev, Reply):
        return f"reply    {ev.header}{ev.payload.decode('latin-1')!r}"
    return repr(ev)


def main(args) -> int:
    out = sys.stdout
    duration = getattr(args, "duration", None)

    def say(line: str) -> None:
        print(line, file=out, flush=True)

    def on_status(status: str) -> None:
        extra = f" (model: {sensor.model or 'unknown'})" if status == "ok" else ""
        if status == "disconnected" and sensor.last_error:
            extra = f" ({sensor.last_error}); retrying"
        say(f"status   {status}{extra}")

    sensor = SerialDeviceSensor(0, args.port, args.device, baud=getattr(args, "baud", None),
                                on_event=lambda ev: say(describe(ev)), on_status=on_status)
    say(f"cinegen sensor: {args.device} on {args.port} ({sensor.line.describe()}); Ctrl-C to quit")
    t0 = last = time.monotonic()
    seen = None
    sensor.start()
    try:
        while duration is None or time.monotonic() - t0 < duration:
            time.sleep(0.1)
            sensor.read()  # keep the mailbox drained
            now = time.monotonic()
            counters = (sensor.packets, sensor.bad_bytes, sensor.bad_packets)
            if now - last >= 2.0 and counters != seen:
                last, seen = now, counters
                say(f"counts   model {sensor.model or 'unknown'}: {counters[0]} packets, "
                    f"{counters[1]} bad bytes, {counters[2]} bad packets, status {sensor.status}"
                    + (f"; last bad input: {sensor.last_problem}" if sensor.last_problem else ""))
    except KeyboardInterrupt:
        pass
    finally:
        sensor.close()
        say(f"done     {sensor.packets} packets, {sensor.bad_bytes} bad bytes, "
            f"{sensor.bad_packets} bad packets")
    return 0
