"""Incremental decoder for the serial Spaceball 2003 / 3003 / 4000 FLX protocol.

Facts from docs/serial-devices-protocol.md, §2 and §5:

- every packet is a printable header byte, a body, and a raw CR (0x0D); inside the body the
  device quotes CR, XON, XOFF and `^` as `^M`, `^Q`, `^S`, `^^`;
- so a raw CR always ends a packet and a raw 0x11 / 0x13 is always flow control: both are
  handled before anything else, wherever they appear;
- framing is "split on raw CR, then unescape, then validate the length" (never a fixed
  length per header, which desynchronises on an unexpected reply);
- an undefined escape, a caret just before CR, a wrong length or a byte that cannot start a
  packet is counted (`bad_packets`, `bad_bytes`) and skipped; nothing raises;
- the packet buffer is capped (`MAX_PACKET` raw bytes): an overlong packet is dropped and
  the decoder resynchronises on the next CR.

`SpaceballDecoder().feed(data) -> list[event]` with the events of `events.py`. The decoder
does no I/O; the serial sensor feeds it whatever `read()` returned.
"""

from __future__ import annotations

import re

from .events import Buttons, DeviceError, Event, Motion, Reply, Reset
from .framing import CRFramedDecoder

__all__ = ["SpaceballDecoder", "Motion", "Buttons", "Reset", "DeviceError", "Reply", "MODELS"]

CR, LF, XON, XOFF, CARET = 0x0D, 0x0A, 0x11, 0x13, 0x5E

#: Bytes that may start a device -> host packet (§2.2 and the command echoes of §2.4).
HEADERS = frozenset(b'DK.E@H"Z?MS-YaACFNP%Bk')

#: Raw bytes a packet may hold before it is dropped as garbage (a `D` with every byte quoted
#: is 29, the longest text line is ~60).
MAX_PACKET = 128

#: The `D` period field counts 1/16 ms.
TICKS_PER_SECOND = 16000.0

#: Model name -> button-map family.
MODELS = {
    "Spaceball 1003": "2003",
    "Spaceball 2003": "2003",
    "Spaceball 2003B": "2003",
    "Spaceball 2003C": "2003",
    "Spaceball 3003": "3003",
    "Spaceball 3003C": "3003",
    "Spaceball 4000 FLX": "4000",
}

#: `@2 Firmware version X.YY` -> model (SND's table, §2.5). 2.42 is used by both the
#: 2003C and the 4000 FLX, so it decides nothing.
FIRMWARE_MODELS = {
    "2.02": "Spaceball 1003",
    "2.13": "Spaceball 2003",
    "2.15": "Spaceball 2003C",
    "2.35": "Spaceball 3003",
    "2.62": "Spaceball 3003C",
    "2.63": "Spaceball 3003C",
    "2.43": "Spaceball 4000 FLX",
    "2.45": "Spaceball 4000 FLX",
}

#: 4000 FLX `E` packet bits (DOC p15): (byte index, bit) -> message; A is sent first.
ERROR_BITS = (
    (0, 0, "packet too long"),
    (0, 1, "packet ignored"),
    (0, 2, "command unrecognised"),
    (1, 0, "Eclipse register"),
    (1, 1, "EEPROM checksum bad"),
    (1, 2, "Eclipse timeout"),
    (1, 3, "transmit timeout"),
    (1, 4, "receive queue overflow"),
    (1, 5, "receive error"),
)

_FIRMWARE_RE = re.compile(rb"[Ff]irmware\s+version\s+(\d+\.\d+)")

# model-detection priority: a later, stronger source may override an earlier one
_RANK_FIRMWARE, _RANK_QUERY, _RANK_DOT = 1, 2, 3


def unescape(body: bytes) -> bytes | None:
    """Undo the device's caret quoting; None for an undefined escape or a trailing caret."""
    if CARET not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        c = body[i]
        if c != CARET:
            out.append(c)
            i += 1
            continue
        if i + 1 >= n:
            return None
        e = body[i + 1]
        if e in (0x4D, 0x51, 0x53):  # M Q S -> CR XON XOFF (clear bit 6)
            out.append(e & ~0x40)
        elif e == CARET:
            out.append(CARET)
        else:
            return None
        i += 2
    return bytes(out)


def _be16(hi: int, lo: int, signed: bool) -> int:
    v = (hi << 8) | lo
    if signed and v >= 0x8000:
        v -= 0x10000
    return v


def _bits(value: int, names) -> set:
    return {name for bit, name in enumerate(names) if name is not None and value >> bit & 1}


# `K` packet maps per family: names for bits 0..5 of byte A (sent first) and byte B.
_K_MAPS = {
    "2003": ((5, 6, 7, 8, "pick", None), (1, 2, 3, 4, None, None)),
    "3003": ((None, None, None, None, "R", "rezero"), (None, None, None, None, "L", "R")),
    "4000": ((5, 6, 7, None, 8, None), (1, 2, 3, 4, None, None)),
    # model not known yet: the union that contradicts no model on buttons 1-8
    None: ((5, 6, 7, 8, 8, "rezero"), (1, 2, 3, 4, "L", "R")),
}


class SpaceballDecoder(CRFramedDecoder):
    """Byte-oriented Spaceball parser. Attributes after any `feed`:

    model (str | None), family ("2003" | "3003" | "4000" | None), firmware (str | None),
    left_handed (bool | None, 4000 FLX), packets (accepted), bad_packets, bad_bytes,
    flow_bytes (raw XON/XOFF dropped).
    """

    device = "spaceball"

    HEADERS = HEADERS
    IDLE = frozenset((LF, 0x0B))  # LF after text lines; libsball's power-on \v (only between packets)
    MAX_PACKET = MAX_PACKET

    def __init__(self) -> None:
        super().__init__()
        self._rank = 0
        self._seen_dot = False
        self.model: str | None = None
        self.family: str | None = None
        self.firmware: str | None = None
        self.left_handed: bool | None = None

    # -- packets ---------------------------------------------------------------------------
    def _set_model(self, model: str, rank: int) -> None:
        if rank >= self._rank:
            self._rank = rank
            self.model = model
            self.family = MODELS.get(model)

    def _packet(self, raw: bytes, events: list[Event]) -> None:
        header = raw[0]
        body = unescape(raw[1:])
        if body is None:
            self._bad(raw)
            return
        ev: Event | None
        if header == 0x44:  # D
            if len(body) != 14:
                self._bad(raw)
                return
            v = [_be16(body[i], body[i + 1], signed=True) for i in range(2, 14, 2)]
            period = _be16(body[0], body[1], signed=False) / TICKS_PER_SECOND
            ev = Motion((v[0], v[1], v[2]), (v[3], v[4], v[5]), period)
        elif header == 0x4B:  # K
            if len(body) != 2 or not all(c & 0xC0 == 0x40 for c in body):
                self._bad(raw)
                return
            if self._seen_dot or self.family == "4000":  # a 4000 FLX: `.` is authoritative, `K` legacy
                self.packets += 1
                return
            amap, bmap = _K_MAPS[self.family]
            ev = Buttons(frozenset(_bits(body[0], amap) | _bits(body[1], bmap)))
        elif header == 0x2E:  # .
            if len(body) != 2 or not all(c & 0x40 for c in body) or body[0] & 0x80:
                self._bad(raw)
                return
            a, b = body
            pressed = _bits(a, (8, 9, 10, 11, 12)) | _bits(b, (1, 2, 3, 4, 5, 6, None, 7))
            self._seen_dot = True
            self.left_handed = not (a >> 5 & 1)
            self._set_model("Spaceball 4000 FLX", _RANK_DOT)
            ev = Buttons(frozenset(pressed))
        elif header == 0x45:  # E
            if len(body) < 2 or not all(c & 0x40 for c in body[:2]):
                self._bad(raw)
                return
            a, b = body[0] & 0x3F, body[1] & 0x3F
            msgs = tuple(m for idx, bit, m in ERROR_BITS if (a, b)[idx] >> bit & 1)
            ev = DeviceError(msgs, (a << 8) | b, bytes(body))
        elif header == 0x40:  # @
            text = "@" + body.decode("latin-1")
            m = _FIRMWARE_RE.search(body)
            if m:
                self.firmware = m.group(1).decode()
                model = FIRMWARE_MODELS.get(self.firmware)
                if model:
                    self._set_model(model, _RANK_FIRMWARE)
            if body[:1] == b"2":
                ev = Reply("@", bytes(body))
            else:
                self._seen_dot = False  # a reset: button state starts over
                ev = Reset(text)
        else:
            if header == 0x48:  # H: hm / h reply
                if body[:1] == b"v":
                    self._set_model("Spaceball 4000 FLX", _RANK_QUERY)
                    m = _FIRMWARE_RE.search(body)
                    if m:
                        self.firmware = m.group(1).decode()
                elif body[:1] == b"m" and len(body) > 1:
                    name = "Spaceball " + body[1:].decode("latin-1").strip()
                    self._set_model(name, _RANK_QUERY)
                    if self.family is None:
                        self.family = "3003" if "3003" in name else "2003"
            elif header == 0x22:  # " descriptor lines
                if body.startswith(b"1") and b"4000" in body:
                    self._set_model("Spaceball 4000 FLX", _RANK_QUERY)
                elif body.startswith(b"2"):
                    m = re.search(rb"B:\s*\d+\s+([LR])\b", body)
                    if m:
                        self.left_handed = m.group(1) == b"L"
            ev = Reply(chr(header), bytes(body))
        self.packets += 1
        events.append(ev)
