"""`cinegen fake-device DEVICE`: a Spaceball or Magellan emulated on a pseudo-terminal (for demos and tests)."""

from __future__ import annotations

import os
import select
import signal
import sys
import time
import tty

from ..sensors.fake_device import EMULATORS


def main(args) -> int:
    device = args.device
    link = getattr(args, "link", None)
    duration = getattr(args, "duration", None)
    emu = EMULATORS[device]()
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo / line editing before the app configures the port
    os.set_blocking(master, False)
    path = os.ttyname(slave)
    if link:
        if os.path.islink(link):
            os.unlink(link)
        os.symlink(path, link)
    print(path, flush=True)
    print(f"fake {device} ({emu.model}) on {path}" + (f" (link {link})" if link else "")
          + "; Ctrl-C to stop", flush=True)

    def _term(*_):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    t0 = time.monotonic()
    pending = bytearray()
    if device == "spaceball":
        pending += emu.greeting("poweron")
    try:
        while True:
            now = time.monotonic()
            if duration is not None and now - t0 >= duration:
                break
            r, _, _ = select.select([master], [], [], 0.01)
            if r:
                try:
                    data = os.read(master, 4096)
                except (BlockingIOError, InterruptedError):
                    data = b""
                except OSError:
                    data = b""
                    time.sleep(0.01)
                if data:
                    pending += emu.receive(data, now)
            pending += emu.stream(now - t0, now)
            if pending:
                try:
                    n = os.write(master, bytes(pending))
                    del pending[:n]
                except BlockingIOError:
                    pass
                if len(pending) > 4096:  # nobody reading: drop, like a real line
                    pending.clear()
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, old)
        if link and os.path.islink(link) and os.readlink(link) == path:
            os.unlink(link)
        os.close(master)
        os.close(slave)
    return 0


if __name__ == "__main__":  # pragma: no cover
    from types import SimpleNamespace

    sys.exit(main(SimpleNamespace(device=sys.argv[1] if len(sys.argv) > 1 else "spaceball",
                                  link=None, duration=None)))
