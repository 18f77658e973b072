"""Incremental decoder for the SpaceOrb 360 / SpaceBall Avenger (docs/serial-devices-protocol.md §4).

Framing (KSO): a byte with bit 7 clear starts a packet, every later byte of the packet has
bit 7 set and carries 7 bits; the XOR of all 7-bit bytes, header included, is 0. Fixed
lengths: `D` 12, `K` 5, `E` 4, `N` 3; the `R` greeting (~51 bytes) ends at the next header.
`D`: buttons byte (A B C D E F reset), 9 bytes XORed with "SpaceWare" holding six 10-bit
two's-complement values X Y Z RX RY RZ, MSB first (the contiguous layout of ORB1/ORB2, not
KSO's), then the check byte.

Only the decoder: the serial sensor does not drive a SpaceOrb (it needs no init and has no
command to answer a heartbeat).
"""

from __future__ import annotations

from .events import Buttons, DeviceError, Event, Motion, Reply, Reset

__all__ = ["SpaceOrbDecoder", "Motion", "Buttons", "Reset", "DeviceError", "Reply"]

KEY = b"SpaceWare"
BUTTONS = ("A", "B", "C", "D", "E", "F", "reset")
LENGTHS = {0x44: 12, 0x4B: 5, 0x45: 4, 0x4E: 3}  # D K E N
GREETING = 0x52  # R, variable length
MAX_PACKET = 80
ERROR_BITS = ("EEPROM store failed", "RX queue overflow", "TX queue timeout", "bad packet",
              "brown-out", "EEPROM checksum", "hardware fault")  # KSO's names (UNCERTAIN)


def _s10(v: int) -> int:
    return v - 1024 if v & 0x200 else v


class SpaceOrbDecoder:
    """Byte-oriented SpaceOrb parser; attributes model, packets, bad_packets, bad_bytes."""

    device = "spaceorb"

    def __init__(self) -> None:
        self._buf = bytearray()  # header, then 7-bit values
        self.model: str | None = None
        self.packets = 0
        self.bad_packets = 0
        self.bad_bytes = 0
        self.flow_bytes = 0
        self._pressed: frozenset | None = None

    def reset(self) -> None:
        self._buf.clear()

    def feed(self, data: bytes) -> list[Event]:
        events: list[Event] = []
        buf = self._buf
        for b in data:
            if b in (0x11, 0x13):
                self.flow_bytes += 1
                continue
            if not b & 0x80:  # a header
                if buf:
                    if buf[0] == GREETING:
                        self._finish(events)
                    else:  # cut short by the next header
                        self.bad_packets += 1
                        self.bad_bytes += len(buf)
                        buf.clear()
                if b in LENGTHS or b == GREETING:
                    buf.append(b)
                else:
                    self.bad_bytes += 1
                continue
            if not buf:
                self.bad_bytes += 1
                continue
            buf.append(b & 0x7F)
            if LENGTHS.get(buf[0]) == len(buf) or len(buf) > MAX_PACKET:
                self._finish(events)
        return events

    def _finish(self, events: list[Event]) -> None:
        pkt = bytes(self._buf)
        self._buf.clear()
        x = 0
        for c in pkt:
            x ^= c
        if x != 0 or len(pkt) > MAX_PACKET:
            self.bad_packets += 1
            self.bad_bytes += len(pkt)
            return
        h = pkt[0]
        ev: Event
        if h == 0x44:
            raw = bytes(c ^ (k & 0x7F) for c, k in zip(pkt[2:11], KEY))
            bits = 0
            for c in raw:
                bits = bits << 7 | c
            bits >>= 3  # 63 bits: six 10-bit values, 3 spare
            v = [_s10((bits >> (50 - 10 * i)) & 0x3FF) for i in range(6)]
            events.append(Motion((v[0], v[1], v[2]), (v[3], v[4], v[5]), None))
            pressed = frozenset(n for i, n in enumerate(BUTTONS) if pkt[1] >> i & 1)
            self.packets += 1
            if pressed == self._pressed:  # `D` repeats the key state: report changes only
                return
            self._pressed = pressed
            events.append(Buttons(pressed))
            return
        elif h == 0x4B:
            self._pressed = frozenset(n for i, n in enumerate(BUTTONS) if pkt[2] >> i & 1)
            ev = Buttons(self._pressed)
        elif h == 0x45:
            ev = DeviceError(tuple(m for i, m in enumerate(ERROR_BITS) if pkt[1] >> i & 1), pkt[1], pkt[1:-1])
        elif h == GREETING:
            text = "R" + pkt[1:-1].decode("latin-1")
            if "Spaceball" in text or "SpaceBall" in text:
                self.model = "SpaceOrb 360"
            self._pressed = None
            ev = Reset(text)
        else:
            ev = Reply(chr(h), pkt[1:-1])
        self.packets += 1
        events.append(ev)
