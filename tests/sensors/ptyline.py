"""A serial 6-dof device played on a pseudo-terminal for tests: a symlinked pty answering the init commands."""

from __future__ import annotations

import os
import select
import threading
import time
import tty

import encoders as enc  # tests/sensors/encoders.py (pyproject.toml pythonpath)


class FakeLine:
    """A pty behind a symlink the test controls, whose master side answers like a device.

    `device` is "spaceball" (a Spaceball 2003B: `@` -> the reset banner, `hm` -> the model, `Z`
    -> a zero packet) or "magellan" (a Magellan 5.49: `vQ` -> the version, `mQ` -> `m3`, `b`/`f`
    -> acknowledged); every other command is echoed, as docs/serial-devices-protocol.md says.
    `commands` logs what the host sent; `silent = True` stops the answers (a silent cable);
    `unplug()` closes both ends and removes the link (the port vanishes)."""

    MAGELLAN_VERSION = b"v MAGELLAN Version 5.49 by LOGITECH INC. 10/22/96\r"

    def __init__(self, link, device: str):
        if device not in ("spaceball", "magellan"):
            raise ValueError(f"FakeLine: unknown device {device!r} (spaceball or magellan)")
        self.link, self.device = str(link), device
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        if os.path.lexists(self.link):
            os.unlink(self.link)
        os.symlink(os.ttyname(self.slave), self.link)
        self.commands: list[bytes] = []
        self.silent = False
        self._stop = threading.Event()
        self._buf = bytearray()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _answer(self, cmd: bytes) -> bytes:
        if self.device == "spaceball":
            if cmd == b"@":
                return enc.sb_reset("software", "2.13")
            if cmd == b"hm":
                return b"Hm2003B\r"
            if cmd == b"Z":
                return b"Z" + bytes(12) + b"\r"
            return cmd + b"\r"  # echoes: CB, MSSV, %ping, ...
        if cmd == b"vQ":
            return self.MAGELLAN_VERSION
        if cmd == b"mQ":
            return b"m3\r"
        if cmd[:1] in (b"b", b"f"):
            return cmd[:1] + b"\r"
        return cmd + b"\r"

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self.master], [], [], 0.02)
            if not r:
                continue
            try:
                data = os.read(self.master, 1024)
            except OSError:
                time.sleep(0.02)  # no slave open at the moment
                continue
            for c in data:
                if c != 0x0D:
                    self._buf.append(c)
                    continue
                cmd, self._buf = bytes(self._buf), bytearray()
                if not cmd:
                    continue
                self.commands.append(cmd)
                if not self.silent:
                    try:
                        self.write(self._answer(cmd))
                    except OSError:
                        pass  # the host closed its side meanwhile

    def write(self, data: bytes) -> None:
        """Bytes from the device to the host."""
        os.write(self.master, data)

    def unplug(self) -> None:
        self._stop.set()
        self._t.join(1.0)
        os.close(self.master)
        os.close(self.slave)
        if os.path.lexists(self.link):
            os.unlink(self.link)
