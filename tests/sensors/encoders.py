"""Device-side encoders used ONLY by the tests (the truth they follow is
docs/serial-devices-protocol.md; they share no code with the decoders or the fake device).
"""

from __future__ import annotations

import struct

CR = b"\r"


# -- Spaceball (§2) ---------------------------------------------------------------------------
def sb_quote(body: bytes) -> bytes:
    """The device's caret quoting of CR, XON, XOFF and ^ (§2.1)."""
    out = bytearray()
    for c in body:
        if c == 0x5E:
            out += b"^^"
        elif c in (0x0D, 0x11, 0x13):
            out += b"^" + bytes([c + 0x40])
        else:
            out.append(c)
    return bytes(out)


def sb_packet(header: bytes, body: bytes) -> bytes:
    return header + sb_quote(body) + CR


def sb_d(translation, rotation, period_ticks: int) -> bytes:
    """`D`: unsigned BE period in 1/16 ms, six signed BE 16-bit values (§2.2)."""
    return sb_packet(b"D", struct.pack(">H6h", period_ticks, *translation, *rotation))


def sb_dot(pressed, right_handed: bool = True) -> bytes:
    """4000 FLX `.` (§2.3): A bits 0-4 = buttons 8-12, A.5 set = right-handed, A.6 = 1;
    B bits 0-5 = buttons 1-6, B.6 = 1, B.7 = button 7."""
    a, b = 0x40, 0x40
    for k in pressed:
        if 8 <= k <= 12:
            a |= 1 << (k - 8)
        elif 1 <= k <= 6:
            b |= 1 << (k - 1)
        elif k == 7:
            b |= 0x80
        else:
            raise ValueError(k)
    if right_handed:
        a |= 0x20
    return sb_packet(b".", bytes([a, b]))


def sb_k_2003(pressed) -> bytes:
    """2003 `K` (§2.3): B.0-3 buttons 1-4, A.0-2 buttons 5-7, A.3 the rezero key "8",
    A.4 the pick key."""
    a, b = 0x40, 0x40
    for k in pressed:
        if k == "pick":
            a |= 0x10
        elif 1 <= k <= 4:
            b |= 1 << (k - 1)
        elif 5 <= k <= 8:
            a |= 1 << (k - 5)
        else:
            raise ValueError(k)
    return sb_packet(b"K", bytes([a, b]))


def sb_e(a_bits: int, b_bits: int) -> bytes:
    return sb_packet(b"E", bytes([0x40 | a_bits, 0x40 | b_bits]))


def sb_reset(kind: str = "software", firmware: str = "2.43") -> bytes:
    """What a reset looks like on the wire (§2.2 `@`, §5): XON, CR, the two lines, CR LF each."""
    return (b"\x11\r@1 Spaceball alive and well after a " + kind.encode() + b" reset.\r\n"
            b"@2 Firmware version " + firmware.encode() + b" created on 24-Oct-1997.\r\n")


# -- Magellan (§3) ------------------------------------------------------------------------------
def mg_nibble(v: int) -> int:
    """Nibble code by its rule (§3.1): high nibble 3 for an even number of set bits, else 4."""
    assert 0 <= v < 16
    return (0x30 if bin(v).count("1") % 2 == 0 else 0x40) | v


def mg_sixbit(v: int) -> int:
    """6-bit code by its rule (§3.1): 01 prefix for odd parity, 10 for even; 28, 32, 62 special."""
    assert 0 <= v < 64
    special = {28: 0xDC, 32: 0xE0, 62: 0x3E}
    if v in special:
        return special[v]
    return (0x40 if bin(v).count("1") % 2 else 0x80) | v


def mg_d(values) -> bytes:
    """Standard `d`: 6 x 4 nibbles, MS first, value + 32768 (§3.2)."""
    out = bytearray(b"d")
    for x in values:
        u = x + 32768
        assert 0 <= u < 65536
        out += bytes(mg_nibble((u >> s) & 0xF) for s in (12, 8, 4, 0))
    return bytes(out) + CR


def mg_dc(values) -> bytes:
    """Compressed `d`: 6 x 2 six-bit chars (value + 2048), checksum = sum of those 12 bytes."""
    out = bytearray()
    for x in values:
        u = x + 2048
        assert 0 <= u < 4096
        out += bytes([mg_sixbit(u >> 6), mg_sixbit(u & 63)])
    cs = sum(out)
    assert cs < 4096
    return b"d" + bytes(out) + bytes([mg_sixbit(cs >> 6), mg_sixbit(cs & 63)]) + CR


def mg_k(pressed) -> bytes:
    """`k` (§3.2): n1 = keys 4..1, n2 = keys 8..5, n3 = * + - Q (bits 0..3)."""
    n = [0, 0, 0]
    names = {"*": 0, "+": 1, "-": 2, "Q": 3}
    for k in pressed:
        if k in names:
            n[2] |= 1 << names[k]
        elif 1 <= k <= 4:
            n[0] |= 1 << (k - 1)
        elif 5 <= k <= 8:
            n[1] |= 1 << (k - 5)
        else:
            raise ValueError(k)
    return b"k" + bytes(mg_nibble(x) for x in n) + CR


# -- SpaceOrb 360 (§4) ---------------------------------------------------------------------------
def orb_packet(header: int, values7) -> bytes:
    """Header (bit 7 clear), 7-bit values with bit 7 set, then the XOR check byte."""
    x = header
    for v in values7:
        x ^= v
    return bytes([header]) + bytes(0x80 | v for v in values7) + bytes([0x80 | x])


def orb_d(axes, pressed) -> bytes:
    """`D`: buttons A..F, reset (bits 0-6); six 10-bit two's-complement values packed MSB
    first into 63 bits (3 spare, zero), split into 9 x 7 bits, XORed with "SpaceWare"."""
    names = ["A", "B", "C", "D", "E", "F", "reset"]
    buttons = sum(1 << names.index(k) for k in pressed)
    bits = 0
    for v in axes:
        assert -512 <= v <= 511
        bits = bits << 10 | (v & 0x3FF)
    bits <<= 3
    chunks = [(bits >> (56 - 7 * i)) & 0x7F for i in range(9)]
    return orb_packet(0x44, [buttons] + [c ^ k for c, k in zip(chunks, b"SpaceWare")])


def orb_k(pressed) -> bytes:
    names = ["A", "B", "C", "D", "E", "F", "reset"]
    return orb_packet(0x4B, [0, sum(1 << names.index(k) for k in pressed), 0])
