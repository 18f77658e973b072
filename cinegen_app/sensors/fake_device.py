"""`cinegen fake-device spaceball|magellan`: a serial 6-dof device on a pseudo-terminal.

Creates a pty, prints the slave's path (first line of stdout; `--link PATH` also makes PATH
a symlink to it), answers the host's commands as the real device would (docs/serial-devices-protocol.md
§2.2-2.4 for a Spaceball 4000 FLX, §3.2-3.3 for a Magellan/SpaceMouse Plus) and, once the
host has switched data on, streams a scripted motion: smooth push and twist bumps on one
axis at a time (each followed later by its opposite, so the target comes back), with a
little cross-talk like a real ball, and a press of button 5 (no default action) once a
cycle. Between bumps the device is at rest and, like the real one, silent (one all-zero
packet when it comes to rest).

The encoders here are the fake device's own; the tests decode their output with the
decoders and check the decoders against the fixed vectors of its §7 and a separate test
encoder.
"""

from __future__ import annotations

import math
import struct

CYCLE = 11.8  # s
#: (start s, duration s, axis 0..5 = tx ty tz rx ry rz, sign): every bump is later undone by
#: its opposite, so the target comes back to where it started once a cycle.
SCRIPT = [
    (0.3, 1.2, 0, +1), (1.8, 1.2, 1, +1), (3.3, 1.0, 5, +1), (4.6, 1.0, 4, +1),
    (6.0, 1.2, 0, -1), (7.5, 1.2, 1, -1), (9.0, 1.0, 5, -1), (10.3, 1.0, 4, -1),
]
BUTTON = (5, 5.7, 0.25)  # button, press time in the cycle, hold time


def scripted_axes(t: float, amp_t: float, amp_r: float) -> list[int] | None:
    """Six counts at time t (None when at rest). Raised-cosine bumps + 4 % cross-talk."""
    tc = t % CYCLE
    v = [0.0] * 6
    for start, dur, axis, sign in SCRIPT:
        if start <= tc < start + dur:
            s = math.sin(math.pi * (tc - start) / dur) ** 2
            v[axis] += sign * s * (amp_t if axis < 3 else amp_r)
            v[(axis + 1) % 6] += 0.04 * sign * s * (amp_t if (axis + 1) % 6 < 3 else amp_r)
    if not any(v):
        return None
    return [int(round(x)) for x in v]


def scripted_buttons(t: float) -> frozenset:
    b, at, hold = BUTTON
    return frozenset({b}) if at <= t % CYCLE < at + hold else frozenset()


# -- Spaceball 4000 FLX ------------------------------------------------------------------------
def _sb_quote(body: bytes) -> bytes:
    out = bytearray()
    for c in body:
        if c in (0x0D, 0x11, 0x13, 0x5E):
            out += b"^^" if c == 0x5E else bytes([0x5E, c | 0x40])
        else:
            out.append(c)
    return bytes(out)


class SpaceballEmulator:
    """Answers like a Spaceball 4000 FLX, firmware 2.43, right-handed."""

    model = "Spaceball 4000 FLX"
    FIRMWARE = b"Firmware version 2.43 created on 24-Oct-1997"

    def __init__(self, amp_t: float = 4000.0, amp_r: float = 800.0):
        self.amp_t, self.amp_r = amp_t, amp_r
        self.data_on = False
        self._zero_pending = False
        self._host = bytearray()
        self._last_d: float | None = None
        self._next = 0.0
        self._moving = False
        self._buttons = frozenset()

    def greeting(self, kind: str = "poweron") -> bytes:
        self.data_on = False
        return (b"\x11\r@1 Spaceball alive and well after a " + kind.encode() + b" reset.\r\n"
                b"@2 " + self.FIRMWARE + b".\r\n")

    def _d(self, axes, now: float) -> bytes:
        ticks = 0 if self._last_d is None else min(65535, int(round((now - self._last_d) * 16000)))
        self._last_d = now
        return b"D" + _sb_quote(struct.pack(">H6h", ticks, *axes)) + b"\r"

    def _buttons_packets(self, pressed) -> bytes:
        a, b = 0x40 | 0x20, 0x40  # right-handed
        k_a, k_b = 0x40, 0x40
        for n in pressed:
            if n >= 8:
                a |= 1 << (n - 8)
            elif n == 7:
                b |= 0x80
            else:
                b |= 1 << (n - 1)
            if n <= 4:
                k_b |= 1 << (n - 1)
            elif n <= 7:
                k_a |= 1 << (n - 5)
            elif n == 8:
                k_a |= 0x10
        return b"K" + _sb_quote(bytes([k_a, k_b])) + b"\r." + _sb_quote(bytes([a, b])) + b"\r"

    def receive(self, data: bytes, now: float) -> bytes:
        out = bytearray()
        for c in data:
            if c in (0x11, 0x13):
                continue
            if c != 0x0D:
                self._host.append(c)
                continue
            cmd, self._host = bytes(self._host), bytearray()
            out += self._answer(cmd, now)
        return bytes(out)

    def _answer(self, cmd: bytes, now: float) -> bytes:
        if not cmd or cmd[:1] in (b" ", b"\t"):
            return b""
        h = cmd[:1]
        if h == b"@":
            return self.greeting("software")
        if h == b"h":
            return b"Hv" + self.FIRMWARE + b"\r"
        if h == b'"':
            return (b'"1 Spaceball 4000 FLX\r"2 B:12 R PnP:0 Az:1 Sns:S 0FA0 0005\r'
                    b'"3 V2.43 created on Oct-24-1997\r"4 Copyright(C) 1997 Spacetec IMC Corporation\r')
        if h == b"M":
            first = not self.data_on
            self.data_on = True
            return b"M\r" + (self._d((0,) * 6, now) if first else b"")
        if h == b"-":
            self.data_on = False
            return b"-\r"
        if h == b"Z":
            return b"Z" + bytes(12) + b"\r"
        if h == b"k":
            return self._buttons_packets(self._buttons)
        if h in (b"%", b"Y", b"S", b"B", b"A"):
            return _sb_quote(cmd) + b"\r"
        return b"E" + bytes([0x44, 0x40]) + b"\r"  # command unrecognised

    def stream(self, t: float, now: float) -> bytes:
        """Packets due at script time t (call often; sends every 50 ms while loaded)."""
        if not self.data_on:
            return b""
        out = bytearray()
        pressed = scripted_buttons(t)
        if pressed != self._buttons:
            self._buttons = pressed
            out += self._buttons_packets(pressed)
        if now >= self._next:
            self._next = now + 0.05
            axes = scripted_axes(t, self.amp_t, self.amp_r)
            if axes is not None:
                self._moving = True
                out += self._d(axes, now)
            elif self._moving:
                self._moving = False
                out += self._d((0,) * 6, now)
        return bytes(out)


# -- Magellan / SpaceMouse Plus --------------------------------------------------------------
_NIB = b"0AB3D56GH9:K<MN?"
_NIB_VAL = {c: i for i, c in enumerate(_NIB)}


def _six(v: int) -> int:
    if v in (28, 32, 62):
        return {28: 0xDC, 32: 0xE0, 62: 0x3E}[v]
    return v | (0x40 if bin(v).count("1") & 1 else 0x80)


class MagellanEmulator:
    """Answers like a Magellan/SpaceMouse Plus (MAGELLAN Version 5.49)."""

    model = "Magellan/SpaceMouse"
    VERSION = b"v MAGELLAN Version 5.49 by LOGITECH INC. 10/22/96\r"

    def __init__(self, amp_t: float = 200.0, amp_r: float = 200.0):
        self.amp_t, self.amp_r = amp_t, amp_r
        self.active = False  # 3D mode after the first valid command
        self.mode = 3
        self.c2 = 0  # bit0 compressed, bit1 extkey, bit2 quicktip
        self.p = (1, 1)  # (max, min) period codes
        self.q = (0, 0)
        self.n = 8
        self.leds = (0, 0, 0)
        self._host = bytearray()
        self._next = 0.0
        self._moving = False
        self._buttons = frozenset()

    def _data(self, axes) -> bytes:
        if self.c2 & 1:
            body = bytearray()
            for x in axes:
                u = max(0, min(4095, x + 2048))
                body += bytes([_six(u >> 6), _six(u & 63)])
            cs = sum(body)
            return b"d" + bytes(body) + bytes([_six(cs >> 6 & 63), _six(cs & 63)]) + b"\r"
        out = bytearray(b"d")
        for x in axes:
            u = max(0, min(65535, x + 32768))
            out += bytes(_NIB[(u >> s) & 15] for s in (12, 8, 4, 0))
        return bytes(out) + b"\r"

    def _keys(self, pressed) -> bytes:
        n = [0, 0, 0]
        for k in pressed:
            if isinstance(k, int) and k <= 4:
                n[0] |= 1 << (k - 1)
            elif isinstance(k, int):
                n[1] |= 1 << (k - 5)
        return b"k" + bytes(_NIB[x] for x in n) + b"\r"

    def receive(self, data: bytes, now: float) -> bytes:
        out = bytearray()
        for c in data:
            if c != 0x0D:
                self._host.append(c)
                continue
            cmd, self._host = bytes(self._host), bytearray()
            if cmd:
                out += self._answer(cmd)
        return bytes(out)

    def _answer(self, cmd: bytes) -> bytes:
        h, arg = cmd[:1], cmd[1:]
        q = arg == b"Q"
        vals = [_NIB_VAL.get(c) for c in arg]
        ok = None not in vals
        reply = None
        if h == b"v" and q:
            reply = self.VERSION
        elif h == b"m" and (q or (ok and len(vals) == 1)):
            if not q:
                self.mode = vals[0]
            reply = b"m" + bytes([_NIB[self.mode]]) + b"\r"
        elif h == b"c" and (q or (ok and len(vals) == 2)):
            if not q:
                self.mode, self.c2 = vals
            reply = b"c" + bytes([_NIB[self.mode], _NIB[self.c2]]) + b"\r"
        elif h == b"p" and (q or (ok and len(vals) == 2)):
            if not q:
                self.p = tuple(vals)
            reply = b"p" + bytes(_NIB[x] for x in self.p) + b"\r"
        elif h == b"q" and (q or (ok and len(vals) == 2)):
            if not q:
                self.q = tuple(vals)
            reply = b"q" + bytes(_NIB[x] for x in self.q) + b"\r"
        elif h == b"n" and (q or (ok and len(vals) == 1)):
            if not q:
                self.n = vals[0]
            reply = b"n" + bytes([_NIB[self.n]]) + b"\r"
        elif h == b"l" and (q or (ok and len(vals) == 3)):
            if not q:
                self.leds = tuple(vals)
            reply = b"l" + bytes(_NIB[x] for x in self.leds) + b"\r"
        elif h == b"z" and not arg:
            reply = b"z\r"
        elif h in (b"b", b"f") and ok and len(vals) == 1:
            reply = h + b"\r"
        elif h == b"k" and q:
            reply = self._keys(self._buttons)
        elif h == b"d" and q:
            reply = self._data([0] * 6)
        if reply is None:
            bad = cmd[0]
            return b"eA" + bytes([_NIB[bad >> 4], _NIB[bad & 15]]) + b"\r"
        self.active = True
        return reply

    def stream(self, t: float, now: float) -> bytes:
        if not self.active or not self.mode & 3:
            return b""
        out = bytearray()
        pressed = scripted_buttons(t)
        if pressed != self._buttons:
            self._buttons = pressed
            out += self._keys(pressed)
        if now >= self._next:
            self._next = now + max(0.04, (self.p[1] + 1) * 0.02)
            axes = scripted_axes(t, self.amp_t, self.amp_r)
            if axes is not None:
                if not self.mode & 2:
                    axes[:3] = [0, 0, 0]
                if not self.mode & 1:
                    axes[3:] = [0, 0, 0]
                self._moving = True
                out += self._data([axes[0], axes[1], -axes[2], axes[3], axes[4], -axes[5]])
            elif self._moving:
                self._moving = False
                out += self._data([0] * 6)
        return bytes(out)


EMULATORS = {"spaceball": SpaceballEmulator, "magellan": MagellanEmulator}
