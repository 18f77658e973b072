"""Hostile streams (docs/serial-devices-protocol.md, last paragraph of §7 and §5): random packets
that need quoting, random read boundaries 1..64, XON/XOFF anywhere, stray LF, garbage
bursts, truncated packets (with and without CR), device resets mid-packet, single-bit
errors. Truth: the test encoder (tests/sensors/encoders.py, written from that page) and its
rule that every packet not directly preceded by damage comes out exactly, in order.
"""

from __future__ import annotations

import random

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import encoders as enc  # tests/sensors/encoders.py (on sys.path: pyproject.toml pythonpath)

from cinegen_app.sensors.magellan import MagellanDecoder
from cinegen_app.sensors.spaceball import (Buttons, DeviceError, Motion, Reply, Reset,
                                           SpaceballDecoder)

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

special_byte = st.sampled_from([0x0D, 0x11, 0x13, 0x5E, 0x0A, 0x00, 0xFF, 0x40])
any_byte = st.one_of(special_byte, st.integers(0, 255))
s16 = st.builds(lambda hi, lo: int.from_bytes(bytes([hi, lo]), "big", signed=True), any_byte, any_byte)
u16 = st.builds(lambda hi, lo: hi << 8 | lo, any_byte, any_byte)


@st.composite
def sb_packet(draw):
    kind = draw(st.sampled_from(["D", "D", "D", ".", "E"]))
    if kind == "D":
        t = tuple(draw(s16) for _ in range(3))
        r = tuple(draw(s16) for _ in range(3))
        p = draw(u16)
        return enc.sb_d(t, r, p), Motion(t, r, p / 16000)
    if kind == ".":
        pressed = frozenset(draw(st.sets(st.integers(1, 12))))
        return enc.sb_dot(pressed, right_handed=draw(st.booleans())), Buttons(pressed)
    a, b = draw(st.integers(0, 7)), draw(st.integers(0, 63))
    return enc.sb_e(a, b), DeviceError


def mg_values(draw, lo, hi):
    return [draw(st.one_of(st.integers(lo, hi), st.sampled_from([lo, hi, 0, -1, 1]))) for _ in range(6)]


@st.composite
def mg_packet(draw):
    kind = draw(st.sampled_from(["d", "d", "dc", "dc", "k"]))
    if kind == "d":
        v = mg_values(draw, -32768, 32767)
        return enc.mg_d(v), Motion(tuple(v[:3]), tuple(v[3:]), None)
    if kind == "dc":
        v = mg_values(draw, -2048, 2047)
        return enc.mg_dc(v), Motion(tuple(v[:3]), tuple(v[3:]), None)
    pressed = frozenset(draw(st.sets(st.sampled_from([1, 2, 3, 4, 5, 6, 7, 8, "*", "+", "-", "Q"]))))
    return enc.mg_k(pressed), Buttons(pressed)


def same(expected, event) -> bool:
    if isinstance(expected, type):
        return isinstance(event, expected)
    return expected == event


def is_subsequence(expected, events) -> bool:
    it = iter(events)
    return all(any(same(x, e) for e in it) for x in expected)


@st.composite
def hostile_stream(draw, packet, device):
    """(bytes, expected clean events in order, all generated packet events)."""
    n = draw(st.integers(1, 25))
    out = bytearray()
    expected, generated = [], []
    framed_garbage = False  # a garbage burst holding a CR may frame any packet at all
    for _ in range(n):
        damage = draw(st.sampled_from(["none"] * 6 + ["garbage", "trunc", "trunc_cr", "reset"]))
        data, ev = draw(packet())
        if damage == "garbage":
            junk = draw(st.binary(min_size=1, max_size=40))
            framed_garbage |= b"\r" in junk
            out += junk
        elif damage in ("trunc", "trunc_cr"):
            other, _ = draw(packet())
            cut = draw(st.integers(1, len(other) - 2))
            out += other[:cut] + (b"\r" if damage == "trunc_cr" else b"")
        elif damage == "reset":
            other, _ = draw(packet())
            cut = draw(st.integers(1, len(other) - 2))
            out += other[:cut]
            if device == "spaceball":
                out += enc.sb_reset()
                expected += [Reset, Reply("@", b"2 Firmware version 2.43 created on 24-Oct-1997.")]
            else:  # Magellan has no greeting: a power dip shows as a cut packet + silence
                out += b"\r"
        if damage in ("none", "reset") or (damage == "trunc_cr"):
            expected.append(ev)
        generated.append(ev)
        out += data
        if device == "spaceball" and draw(st.booleans()):
            out += b"\n" * draw(st.integers(1, 2))  # stray LF between packets
    # XON / XOFF anywhere, inside packets too (and LF anywhere for the Magellan)
    rnd = random.Random(draw(st.integers(0, 2**32)))
    noise = [0x11, 0x13] + ([0x0A] if device == "magellan" else [])
    for _ in range(draw(st.integers(0, 30))):
        out.insert(rnd.randint(0, len(out)), rnd.choice(noise))
    return bytes(out), expected, generated, framed_garbage


def chunked(data: bytes, rnd: random.Random):
    i = 0
    while i < len(data):
        k = rnd.randint(1, 64)
        yield data[i:i + k]
        i += k


def run(decoder, data, seed):
    events = []
    for chunk in chunked(data, random.Random(seed)):
        events += decoder.feed(chunk)
    return events


@SETTINGS
@given(hostile_stream(sb_packet, "spaceball"), st.integers(0, 2**32))
def test_spaceball_hostile_stream(stream, seed):
    """Every clean packet (not directly preceded by damage) decodes exactly and in order;
    both reset lines are reported; nothing raises."""
    data, expected, _, _ = stream
    events = run(SpaceballDecoder(), data, seed)
    assert is_subsequence(expected, events), (expected, events)


@SETTINGS
@given(hostile_stream(mg_packet, "magellan"), st.integers(0, 2**32))
def test_magellan_hostile_stream(stream, seed):
    """As for the Spaceball, and (per-byte codes, §3.1) no motion that was never sent unless
    a garbage burst itself contained a CR-framed packet."""
    data, expected, generated, framed_garbage = stream
    events = run(MagellanDecoder(), data, seed)
    assert is_subsequence(expected, events), (expected, events)
    if not framed_garbage:  # cut packets and CR-less garbage never make up a motion
        sent = {e for e in generated if isinstance(e, Motion)}
        assert all(e in sent for e in events if isinstance(e, Motion))


@SETTINGS
@given(st.lists(sb_packet(), min_size=1, max_size=20), st.integers(0, 2**32))
def test_spaceball_clean_round_trip(packets, seed):
    """Without damage the output is exactly the input events and nothing is counted bad."""
    d = SpaceballDecoder()
    events = run(d, b"".join(p for p, _ in packets), seed)
    assert len(events) == len(packets) and all(same(x, e) for (_, x), e in zip(packets, events))
    assert d.bad_bytes == 0 and d.bad_packets == 0


@SETTINGS
@given(st.lists(mg_packet(), min_size=1, max_size=20), st.integers(0, 2**32))
def test_magellan_clean_round_trip(packets, seed):
    """Without damage the output is exactly the input events and nothing is counted bad."""
    d = MagellanDecoder()
    events = run(d, b"".join(p for p, _ in packets), seed)
    assert events == [x for _, x in packets] and d.bad_bytes == 0 and d.bad_packets == 0


@settings(max_examples=40, deadline=None)
@given(st.lists(st.sampled_from([1, 2, 3, 4, 5, 6, 7, 8, "pick"]), unique=True))
def test_spaceball_2003_k_round_trip(pressed):
    """§2.3 2003 `K` layout, through the test encoder."""
    d = SpaceballDecoder()
    d.feed(b"Hm2003\r")
    assert d.feed(enc.sb_k_2003(pressed)) == [Buttons(frozenset(pressed))]


@settings(max_examples=40, deadline=None)
@given(st.data())
def test_magellan_single_bit_errors_rejected(data):
    """§3.1: every single-bit error in a `d` packet (standard or compressed, header, body or
    CR) is rejected: the damaged packet yields no motion and is counted."""
    v = mg_values(data.draw, -2048, 2047)
    pkt = data.draw(st.sampled_from([enc.mg_d(v), enc.mg_dc(v)]))
    tail = enc.mg_d([7, 7, 7, 7, 7, 7])  # a clean packet after it
    i = data.draw(st.integers(0, len(pkt) - 1))
    bit = data.draw(st.integers(0, 7))
    bad = bytearray(pkt)
    bad[i] ^= 1 << bit
    d = MagellanDecoder()
    events = d.feed(bytes(bad) + b"\r" + tail)
    motions = [e for e in events if isinstance(e, Motion)]
    assert motions == [Motion((7, 7, 7), (7, 7, 7), None)]
    assert d.bad_packets + d.bad_bytes + d.flow_bytes > 0


def test_buffer_cap_and_resync():
    """§5 line noise (cap the buffer, resynchronise on CR): a long CR-less garbage burst is dropped and the next
    packet after the next CR decodes."""
    d = SpaceballDecoder()
    good = enc.sb_d((1, 2, 3), (4, 5, 6), 800)
    events = d.feed(b"D" + bytes(range(0x20, 0x7F)) * 5 + b"\r" + good)
    assert events == [Motion((1, 2, 3), (4, 5, 6), 0.05)] and d.bad_packets == 1
    m = MagellanDecoder()
    events = m.feed(b"v" + b"x" * 1000 + b"\r" + enc.mg_d([1, 2, 3, 4, 5, 6]))
    assert events == [Motion((1, 2, 3), (4, 5, 6), None)] and m.bad_packets == 1


def test_invalid_escapes_and_caret_before_cr():
    """§2.1: an undefined escape or a caret just before CR makes a bad packet; the next is fine."""
    d = SpaceballDecoder()
    good = enc.sb_d((1, 2, 3), (4, 5, 6), 800)
    events = d.feed(b"D^X" + b"\x00" * 13 + b"\r" + b"K@^\r" + good)
    assert events == [Motion((1, 2, 3), (4, 5, 6), 0.05)] and d.bad_packets == 2


def test_problems_name_their_byte_offset():
    """Truth: the project's rule ("every bad input gets a clear error that names ... the byte offset") and
    offsets counted by hand on the stream below: a stray byte at 15, a Spaceball `D` packet with a
    body one byte short starting at 17, a good packet after it."""
    from cinegen_app.sensors.spaceball import SpaceballDecoder

    good = bytes.fromhex("44 03 20 00 00 00 00 00 00 00 00 00 00 00 00 0d")  # 16 bytes: 0..15
    stray = b"\x07"  # offset 16
    short = bytes.fromhex("44 03 20 00 00 00 00 00 00 00 00 00 00 00 0d")  # offsets 17..31
    d = SpaceballDecoder()
    stream = good + stray + short + good
    for k in range(0, len(stream), 5):  # arbitrary read boundaries must not change offsets
        d.feed(stream[k:k + 5])
    assert d.offset == len(stream)
    assert list(d.problems) == [(16, "stray byte 0x07 between packets"), (17, "bad 'D' packet (14 bytes)")]
    assert d.last_problem == "bad 'D' packet (14 bytes) at byte offset 17"
    assert d.packets == 2


def test_magellan_problem_offset():
    """Truth: offsets counted by hand: a Magellan `k` packet whose nibble byte is damaged (0x31 is
    not the code of 1: that is 0x41 'A') starts at offset 0; the good packet after it is decoded."""
    from cinegen_app.sensors.magellan import MagellanDecoder

    bad = bytes.fromhex("6b 31 30 30 0d")
    good = bytes.fromhex("6b 30 42 30 0d")
    d = MagellanDecoder()
    d.feed(bad + good)
    assert d.last_problem == "bad 'k' packet (4 bytes) at byte offset 0"
    assert d.packets == 1
