"""SpaceOrb 360 decoder. Truths: docs/serial-devices-protocol.md, its §7 vectors and §4 framing (bit-7 framing, XOR
check, "SpaceWare" key, contiguous 10-bit layout) via the test encoder."""

import random

from hypothesis import given, settings
from hypothesis import strategies as st

import encoders as enc  # tests/sensors/encoders.py (on sys.path: pyproject.toml pythonpath)
from cinegen_app.sensors.spaceorb import Buttons, Motion, Reset, SpaceOrbDecoder

NAMES = ["A", "B", "C", "D", "E", "F", "reset"]


def test_vectors():
    """§7: D axes (100,-100,511,-512,0,1) buttons {A, reset}; K {B,F}."""
    d = SpaceOrbDecoder()
    ev = d.feed(bytes.fromhex("44 c1 df be d9 9c 95 d7 e1 f2 ed 9d"))
    assert ev == [Motion((100, -100, 511), (-512, 0, 1), None), Buttons(frozenset({"A", "reset"}))]
    assert d.feed(bytes.fromhex("4b 80 a2 80 e9")) == [Buttons(frozenset({"B", "F"}))]
    assert d.bad_bytes == 0 and d.bad_packets == 0


def test_greeting_is_a_reset():
    """§4 `R` greeting (ends at the next header)."""
    d = SpaceOrbDecoder()
    text = b" Spaceball (R) V4.26 SpaceOrb 360"
    ev = d.feed(enc.orb_packet(0x52, list(text)) + enc.orb_k([]))
    assert ev == [Reset("R" + text.decode()), Buttons(frozenset())] and d.model == "SpaceOrb 360"


axes = st.lists(st.integers(-512, 511), min_size=6, max_size=6)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(axes, st.sets(st.sampled_from(NAMES))), min_size=1, max_size=15),
       st.integers(0, 2**32), st.integers(0, 2**32))
def test_round_trip_hostile(packets, seed, chunk_seed):
    """Random packets, garbage bursts before some, cut packets, random read sizes: every
    packet not directly preceded by damage decodes exactly, in order."""
    rnd = random.Random(seed)
    stream, expected = bytearray(), []
    for ax, pressed in packets:
        pkt = enc.orb_d(ax, pressed)
        damage = rnd.choice(["none", "none", "none", "garbage", "cut"])
        if damage == "garbage":
            stream += bytes(rnd.randrange(256) for _ in range(rnd.randint(1, 20)))
        elif damage == "cut":
            stream += pkt[:rnd.randint(1, len(pkt) - 1)]
        else:
            expected.append(Motion(tuple(ax[:3]), tuple(ax[3:]), None))
        stream += pkt
    d, events, crnd, i = SpaceOrbDecoder(), [], random.Random(chunk_seed), 0
    while i < len(stream):
        k = crnd.randint(1, 64)
        events += d.feed(bytes(stream[i:i + k]))
        i += k
    it = iter([e for e in events if isinstance(e, Motion)])
    assert all(any(x == e for e in it) for x in expected)


@settings(max_examples=60, deadline=None)
@given(axes, st.data())
def test_single_bit_errors_rejected(ax, data):
    """§7: a single-bit error anywhere in a `D` gives no motion; the next packet decodes."""
    pkt = bytearray(enc.orb_d(ax, []))
    i = data.draw(st.integers(0, len(pkt) - 1))
    pkt[i] ^= 1 << data.draw(st.integers(0, 7))
    d = SpaceOrbDecoder()
    ev = d.feed(bytes(pkt) + enc.orb_d([1, 2, 3, 4, 5, 6], []))
    assert [e for e in ev if isinstance(e, Motion)] == [Motion((1, 2, 3), (4, 5, 6), None)]
