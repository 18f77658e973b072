"""Incremental decoder for the serial Magellan / SpaceMouse protocol, standard and compressed `d` packets.

The same protocol is spoken by the serial Spaceball 5000 and the CadMan.

Facts from docs/serial-devices-protocol.md §3 and §5:

- packets end with a raw CR; the standard format carries 4 bits per byte in the *nibble
  code* `0AB3D56GH9:K<MN?` (high nibble 3 or 4 for even parity), the compressed format 6
  bits per byte in the *6-bit code* (bits 7-6 = 01 for odd, 10 for even parity, with the
  exceptions 28 -> 0xDC, 32 -> 0xE0, 62 -> 0x3E) plus a 12-bit checksum;
- every byte of a packet is checked against its code table (there is no checksum in the
  standard format), so a single-bit error rejects the packet; the compressed checksum is
  checked too;
- no valid byte is CR, LF, XON or XOFF: raw 0x11 / 0x13 / 0x0A are dropped anywhere;
- bad bytes and packets are counted (`bad_bytes`, `bad_packets`) and skipped, never raised;
  the buffer is capped and resynchronises on CR.

`MagellanDecoder().feed(data) -> list[event]`.
"""

from __future__ import annotations

from .events import Buttons, DeviceError, Event, Motion, Reply, Reset
from .framing import CRFramedDecoder

__all__ = ["MagellanDecoder", "Motion", "Buttons", "Reset", "DeviceError", "Reply",
           "NIBBLE_CODE", "SIXBIT_CODE", "nibble_value", "sixbit_value"]

CR, LF, XON, XOFF = 0x0D, 0x0A, 0x11, 0x13

#: Nibble code, index = value 0..15 (DOC p5).
NIBBLE_CODE = b"0AB3D56GH9:K<MN?"
_NIBBLE_VALUE = {c: v for v, c in enumerate(NIBBLE_CODE)}


def _sixbit(v: int) -> int:
    special = {28: 0xDC, 32: 0xE0, 62: 0x3E}
    if v in special:
        return special[v]
    return v | (0x40 if bin(v).count("1") % 2 else 0x80)


#: 6-bit code of the compressed format, index = value 0..63 (DOC p17).
SIXBIT_CODE = bytes(_sixbit(v) for v in range(64))
_SIXBIT_VALUE = {c: v for v, c in enumerate(SIXBIT_CODE)}


def nibble_value(c: int) -> int | None:
    return _NIBBLE_VALUE.get(c)


def sixbit_value(c: int) -> int | None:
    return _SIXBIT_VALUE.get(c)


#: Echo / reply packets: header -> allowed lengths (header included, CR excluded).
ECHO_LENGTHS = {
    ord("m"): (2,), ord("c"): (3,), ord("p"): (3,), ord("q"): (3,), ord("n"): (2,),
    ord("z"): (1,), ord("b"): (1, 2), ord("f"): (1, 2), ord("l"): (4,),
}
HEADERS = frozenset(b"dkev") | frozenset(ECHO_LENGTHS)
MAX_PACKET = 128

#: Key names by nibble (n1, n2, n3) and model family.
_KEY_MAPS = {
    "spacemouse": ((1, 2, 3, 4), (5, 6, 7, 8), ("*", "+", "-", "Q")),
    "spaceball5000": ((1, 2, 3, 4), (5, 6, 7, 8), (9, 10, 11, 12)),
    "cadman": ((1, 2, 3, 4), (None, None, None, None), (None, None, None, None)),
}


def model_from_version(text: str) -> tuple[str, str]:
    """(model, key-map family) from a `v` reply (SND's rule, §3.4)."""
    up = text.upper()
    if "SPACEBALL" in up:
        return "Spaceball 5000", "spaceball5000"
    if "CADMAN" in up:
        return "CadMan", "cadman"
    if "MAGELLAN" in up:
        return "Magellan/SpaceMouse", "spacemouse"
    return text.strip() or "Magellan (unknown)", "spacemouse"


class MagellanDecoder(CRFramedDecoder):
    """Byte-oriented Magellan parser. Attributes after any `feed`:

    model (str | None), version (the `v` text), compressed (bool | None, format of the
    last `d`), packets, bad_packets, bad_bytes, flow_bytes.
    """

    device = "magellan"

    HEADERS = HEADERS
    FLOW = frozenset((XON, XOFF, LF))  # no valid byte is LF either: dropped anywhere
    MAX_PACKET = MAX_PACKET

    def __init__(self) -> None:
        super().__init__()
        self.model: str | None = None
        self.family = "spacemouse"
        self.version: str | None = None
        self.compressed: bool | None = None

    # -- packets ---------------------------------------------------------------------------
    @staticmethod
    def _decode(body: bytes, table: dict[int, int]) -> list[int] | None:
        """Values of the bytes of `body` in a code table; None if any byte is not a code."""
        out = []
        for c in body:
            v = table.get(c)
            if v is None:
                return None
            out.append(v)
        return out

    @classmethod
    def _nibbles(cls, body: bytes) -> list[int] | None:
        return cls._decode(body, _NIBBLE_VALUE)

    def _packet(self, raw: bytes, events: list[Event]) -> None:
        header, body = raw[0], raw[1:]
        ev: Event
        if header == 0x64:  # d
            ev = self._data(body)
            if ev is None:
                self._bad(raw)
                return
        elif header == 0x6B:  # k
            n = self._nibbles(body) if len(body) in (3, 4) else None
            if n is None:
                self._bad(raw)
                return
            maps = _KEY_MAPS[self.family]
            pressed = set()
            for nib, names in zip(n[:3], maps):
                pressed |= {name for bit, name in enumerate(names) if name is not None and nib >> bit & 1}
            ev = Buttons(frozenset(pressed))
        elif header == 0x65:  # e
            n = self._nibbles(body) if len(body) == 3 else None
            if n is None:
                self._bad(raw)
                return
            if n[0] == 1:
                bad = (n[1] << 4) | n[2]
                msg = f"illegal command {chr(bad)!r}" if 32 <= bad < 127 else f"illegal command byte 0x{bad:02x}"
            elif n[0] == 2:
                msg = "framing error"
            else:
                msg = f"error {n[0]}"
            ev = DeviceError((msg,), n[0], bytes(body))
        elif header == 0x76:  # v
            text = body.decode("latin-1").strip()
            self.version = text
            self.model, self.family = model_from_version(text)
            ev = Reply("v", bytes(body))
        else:
            if len(raw) not in ECHO_LENGTHS[header] or self._nibbles(body) is None:
                self._bad(raw)
                return
            ev = Reply(chr(header), bytes(body))
        self.packets += 1
        events.append(ev)

    def _data(self, body: bytes) -> Motion | None:
        if len(body) == 24:
            n = self._nibbles(body)
            if n is None:
                return None
            v = [(n[i] << 12 | n[i + 1] << 8 | n[i + 2] << 4 | n[i + 3]) - 32768 for i in range(0, 24, 4)]
            self.compressed = False
        elif len(body) == 14:
            s = self._decode(body, _SIXBIT_VALUE)
            if s is None:
                return None
            if (s[12] << 6 | s[13]) != sum(body[:12]):
                return None
            v = [(s[i] << 6 | s[i + 1]) - 2048 for i in range(0, 12, 2)]
            self.compressed = True
        else:
            return None
        return Motion((v[0], v[1], v[2]), (v[3], v[4], v[5]), None)
