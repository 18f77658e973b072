"""CR framing shared by the Spaceball and Magellan decoders (docs/serial-devices-protocol.md §2, §3, §5).

Both protocols end every packet with a raw CR and never put a raw XON / XOFF inside one, so:

- flow-control bytes (`FLOW`) are dropped and counted (`flow_bytes`) wherever they appear;
- a raw CR ends the packet in the buffer, which goes to `_packet(raw, events)`;
- between packets, `IDLE` bytes are skipped silently and any byte outside `HEADERS` is counted
  as bad (`bad_bytes`);
- the buffer is capped (`MAX_PACKET` raw bytes): an overlong packet is dropped (`bad_packets`,
  `bad_bytes`) and everything up to the next CR is discarded (resynchronisation).

Every problem is also noted with its stream position: `offset` counts the bytes fed so far,
`problems` keeps the latest (byte offset, text) pairs and `last_problem` reads e.g.
"bad 'D' packet (13 bytes) at byte offset 1234", so a driver can say where the stream broke.

Nothing raises. Subclasses set HEADERS (and FLOW / IDLE / MAX_PACKET) and implement `_packet`.
"""

from __future__ import annotations

from collections import deque

from .events import Event

CR, LF, XON, XOFF = 0x0D, 0x0A, 0x11, 0x13


class CRFramedDecoder:
    """Byte-oriented decoder of CR-terminated packets; see the module docstring."""

    HEADERS: frozenset = frozenset()
    FLOW: frozenset = frozenset((XON, XOFF))
    IDLE: frozenset = frozenset()
    MAX_PACKET = 128

    def __init__(self) -> None:
        self._buf = bytearray()
        self._discard = False
        self.packets = 0
        self.bad_packets = 0
        self.bad_bytes = 0
        self.flow_bytes = 0
        self.offset = 0  # bytes fed so far: the stream position of the next byte
        self.problems: deque[tuple[int, str]] = deque(maxlen=32)
        self.problem_count = 0  # problems noted so far (the deque keeps only the latest)
        self._start = 0  # stream position of the packet in the buffer

    @property
    def last_problem(self) -> str | None:
        """The latest problem as text with its byte offset, or None."""
        if not self.problems:
            return None
        off, text = self.problems[-1]
        return f"{text} at byte offset {off}"

    def _note(self, offset: int, text: str) -> None:
        self.problems.append((offset, text))
        self.problem_count += 1

    def feed(self, data: bytes) -> list[Event]:
        events: list[Event] = []
        buf = self._buf
        flow, idle, headers, cap = self.FLOW, self.IDLE, self.HEADERS, self.MAX_PACKET
        base = self.offset
        self.offset += len(data)
        for i, b in enumerate(data):
            if b in flow:
                self.flow_bytes += 1
                continue
            if b == CR:
                if self._discard:
                    self._discard = False
                elif buf:
                    self._packet(bytes(buf), events)
                    buf.clear()
                continue
            if self._discard:
                self.bad_bytes += 1
                continue
            if not buf:
                if b in idle:
                    continue
                if b not in headers:
                    self.bad_bytes += 1
                    self._note(base + i, f"stray byte 0x{b:02x} between packets")
                    continue
                self._start = base + i
            buf.append(b)
            if len(buf) > cap:
                self.bad_packets += 1
                self.bad_bytes += len(buf)
                self._note(self._start, f"packet longer than {cap} bytes (no CR): skipped to the next CR")
                buf.clear()
                self._discard = True
        return events

    def reset(self) -> None:
        """Forget a partial packet (e.g. after reopening the port); keeps what was learnt."""
        self._buf.clear()
        self._discard = False

    def _bad(self, raw: bytes) -> None:
        """Count a rejected packet: its bytes plus its CR (noted at the packet's first byte)."""
        self.bad_packets += 1
        self.bad_bytes += len(raw) + 1
        head = chr(raw[0]) if 0x20 <= raw[0] < 0x7F else f"0x{raw[0]:02x}"
        self._note(self._start, f"bad {head!r} packet ({len(raw)} bytes)")

    def _packet(self, raw: bytes, events: list[Event]) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
