"""Fixed test vectors of docs/serial-devices-protocol.md §7 and the
model-detection / button-map rules of §2.3, §2.5, §3.2 and §3.4 (the independent truth)."""

import pytest

from cinegen_app.sensors.magellan import MagellanDecoder, NIBBLE_CODE, SIXBIT_CODE
from cinegen_app.sensors.spaceball import (Buttons, DeviceError, Motion, Reply, Reset,
                                           SpaceballDecoder)


def hx(s: str) -> bytes:
    return bytes.fromhex(s)


def feed_all(dec, data: bytes):
    out = dec.feed(data)
    assert dec.bad_packets == 0 and dec.bad_bytes == 0
    return out


def test_sb_d_with_escapes():
    """§7 'Spaceball D, values needing escapes': tx=0x0D11 ty=0x135E tz=0 rx=-1 ry=1
    rz=-32768, period 0x0D0D ticks of 1/16 ms."""
    d = SpaceballDecoder()
    ev = feed_all(d, hx("44 5e 4d 5e 4d 5e 4d 5e 51 5e 53 5e 5e 00 00 ff ff 00 01 80 00 0d"))
    assert ev == [Motion((0x0D11, 0x135E, 0), (-1, 1, -32768), 0x0D0D / 16000)]


def test_sb_d_at_rest():
    """§7 'Spaceball D at rest, period 800 (=50 ms)'."""
    ev = feed_all(SpaceballDecoder(), hx("44 03 20 00 00 00 00 00 00 00 00 00 00 00 00 0d"))
    assert ev == [Motion((0, 0, 0), (0, 0, 0), 0.05)]


def test_sb_2003b_k():
    """§7 'Spaceball 2003B K {6,7,8(rezero),pick} (byte 0x5E quoted)'; the model comes from
    the `hm` reply `Hm2003B` (§2.5)."""
    d = SpaceballDecoder()
    assert feed_all(d, b"Hm2003B\r") == [Reply("H", b"m2003B")]
    assert d.model == "Spaceball 2003B" and d.family == "2003"
    assert feed_all(d, hx("4b 5e 5e 40 0d")) == [Buttons(frozenset({6, 7, 8, "pick"}))]


def test_sb_3003c_k():
    """§7 'Spaceball 3003C K {R}' on a ball that answered `Hm3003C`."""
    d = SpaceballDecoder()
    feed_all(d, b"Hm3003C\r")
    assert d.model == "Spaceball 3003C"
    assert feed_all(d, hx("4b 50 60 0d")) == [Buttons(frozenset({"R"}))]


def test_sb_4000_dot_right_handed():
    """§7 'Spaceball 4000 . {1,7,12} right-handed'; a `.` packet identifies a 4000 (§2.5.4)."""
    d = SpaceballDecoder()
    assert feed_all(d, hx("2e 70 c1 0d")) == [Buttons(frozenset({1, 7, 12}))]
    assert d.model == "Spaceball 4000 FLX" and d.left_handed is False


def test_sb_4000_k_then_dot_left_handed():
    """§7 'Spaceball 4000 K + . {1,9} left-handed': the legacy K carries button 1, the `.`
    the full state {1, 9}; once a `.` was seen the legacy K is ignored (libsball, §2.3)."""
    d = SpaceballDecoder()
    ev = feed_all(d, hx("4b 40 41 0d 2e 42 41 0d"))
    assert ev == [Buttons(frozenset({1})), Buttons(frozenset({1, 9}))]
    assert d.left_handed is True and d.model == "Spaceball 4000 FLX"
    assert feed_all(d, hx("4b 40 41 0d")) == []


def test_sb_4000_error():
    """§7 'Spaceball 4000 E {command unrecognised, receive error}'."""
    ev = feed_all(SpaceballDecoder(), hx("45 44 60 0d"))
    assert len(ev) == 1 and isinstance(ev[0], DeviceError)
    assert set(ev[0].messages) == {"command unrecognised", "receive error"}


@pytest.mark.parametrize("line,model", [
    (b"@2 Firmware version 2.13 created on 1-Jan-1993.", "Spaceball 2003"),
    (b"@2 Firmware version 2.63 created on 1-Jan-1995.", "Spaceball 3003C"),
    (b"@2 Firmware version 2.43 created on 24-Oct-1997.", "Spaceball 4000 FLX"),
    (b"@2 Firmware version 2.42 created on 24-Oct-1997.", None),  # 2003C and 4000 share it
])
def test_sb_model_from_firmware(line, model):
    """§2.5.1 firmware table (2.42 is ambiguous)."""
    d = SpaceballDecoder()
    ev = feed_all(d, line + b"\r\n")
    assert ev == [Reply("@", line[1:])] and d.model == model


def test_sb_reset_greeting_and_descriptor():
    """§2.2 `@1` line is a reset; §2.5 `Hv...` and `"1 Spaceball 4000 FLX` mean a 4000 and
    `"2 B:12 L` a left-handed one."""
    d = SpaceballDecoder()
    ev = feed_all(d, b"\x11\r@1 Spaceball alive and well after a poweron reset.\r\n")
    assert ev == [Reset("@1 Spaceball alive and well after a poweron reset.")]
    feed_all(d, b"HvFirmware version 2.42 created on 24-Oct-1997\r")
    assert d.model == "Spaceball 4000 FLX" and d.firmware == "2.42"
    feed_all(d, b'"1 Spaceball 4000 FLX\r"2 B:12 L PnP:0 Az:1 Sns:S 0FA0 0005\r')
    assert d.left_handed is True


def test_mg_d_doc_example():
    """§7 Magellan d (DOC example) -> 533,-117,0,22,-490,98."""
    ev = feed_all(MagellanDecoder(), hx(
        "64 48 42 41 35 47 3f 48 4b 48 30 30 30 48 30 41 36 47 4e 41 36 48 30 36 42 0d"))
    assert ev == [Motion((533, -117, 0), (22, -490, 98), None)]


def test_mg_d_extremes():
    """§7 Magellan d -> 1,-1,32767,-32768,400,-400."""
    ev = feed_all(MagellanDecoder(), hx(
        "64 48 30 30 41 47 3f 3f 3f 3f 3f 3f 3f 30 30 30 30 48 41 39 30 47 4e 47 30 0d"))
    assert ev == [Motion((1, -1, 32767), (-32768, 400, -400), None)]


def test_mg_compressed_doc_example():
    """§7 Magellan compressed d (DOC example) -> 118,-271,0,-86,-70,-379."""
    d = MagellanDecoder()
    ev = feed_all(d, hx("64 a1 b6 9b 71 e0 80 9e 6a 9e ba 5a 85 dc 42 0d"))
    assert ev == [Motion((118, -271, 0), (-86, -70, -379), None)] and d.compressed is True


def test_mg_compressed_zero():
    """§7 compressed zero packet (FORUM capture)."""
    ev = feed_all(MagellanDecoder(), hx("64 e0 80 e0 80 e0 80 e0 80 e0 80 e0 80 a1 80 0d"))
    assert ev == [Motion((0, 0, 0), (0, 0, 0), None)]


def test_mg_keys_and_error():
    """§7 Magellan k key 6, k {1,8,*,+} extkey, e illegal 'C'."""
    d = MagellanDecoder()
    assert feed_all(d, hx("6b 30 42 30 0d")) == [Buttons(frozenset({6}))]
    assert feed_all(d, hx("6b 41 48 33 0d")) == [Buttons(frozenset({1, 8, "*", "+"}))]
    ev = feed_all(d, hx("65 41 44 33 0d"))
    assert len(ev) == 1 and isinstance(ev[0], DeviceError) and "'C'" in ev[0].messages[0]


@pytest.mark.parametrize("text,model", [
    (b"v MAGELLAN Version 5.49 by LOGITECH INC. 10/22/96", "Magellan/SpaceMouse"),
    (b"v SPACEBALL Version 8.20 created on Dec 01 1998", "Spaceball 5000"),
    (b"v CadMan Version 1.00", "CadMan"),
])
def test_mg_model_from_version(text, model):
    """§3.4 SND's rule: MAGELLAN -> SpaceMouse, SPACEBALL -> Spaceball 5000, CadMan."""
    d = MagellanDecoder()
    ev = feed_all(d, text + b"\r")
    assert ev == [Reply("v", text[1:])] and d.model == model


def test_mg_code_tables():
    """§3.1: the nibble table as printed, and the 6-bit code's DOC exceptions."""
    assert NIBBLE_CODE == bytes([0x30, 0x41, 0x42, 0x33, 0x44, 0x35, 0x36, 0x47,
                                 0x48, 0x39, 0x3A, 0x4B, 0x3C, 0x4D, 0x4E, 0x3F])
    assert SIXBIT_CODE[28] == 0xDC and SIXBIT_CODE[32] == 0xE0 and SIXBIT_CODE[62] == 0x3E
    assert SIXBIT_CODE[0] == 0x80 and SIXBIT_CODE[33] == 0xA1 and SIXBIT_CODE[54] == 0x36 | 0x80
    assert len(set(SIXBIT_CODE)) == 64 and not {0x0A, 0x0D, 0x11, 0x13} & set(SIXBIT_CODE)


def test_mg_echoes():
    """§3.2/§3.3: every valid command is echoed; echoes become Reply events."""
    d = MagellanDecoder()
    ev = feed_all(d, b"z\rm3\rc30\rnH\rb\r")
    assert [(e.header, e.payload) for e in ev] == [("z", b""), ("m", b"3"), ("c", b"30"),
                                                   ("n", b"H"), ("b", b"")]


@pytest.mark.parametrize("query", [b"HvFirmware version 2.42 created on 24-Oct-1997\r",
                                   b'"1 Spaceball 4000 FLX\r',
                                   b"@2 Firmware version 2.43 created on 24-Oct-1997.\r"])
def test_sb_4000_known_model_ignores_legacy_k(query):
    """§2.3/§2.6: on a 4000 FLX `K` carries buttons 1-8 "for backward compatibility" and `.` is
    authoritative. Once the model is known to be a 4000 (from `Hv...`, `"1 ... 4000` or
    firmware 2.43, §2.5), a `K` arriving before the first `.` must not report a button state:
    with button 9 held, the K for pressing 1 would say {1} (a spurious release of 9) before the
    `.` says {1, 9}."""
    d = SpaceballDecoder()
    feed_all(d, query)
    assert d.family == "4000"
    ev = feed_all(d, hx("4b 40 41 0d 2e 42 41 0d"))
    assert ev == [Buttons(frozenset({1, 9}))]
    assert d.packets == 3  # the K was accepted (valid) but produced no event


def test_mg_error_framing_and_other_codes():
    """§3.2 `e`: n1 = 2 is a framing error; an `e` whose bytes are not nibble codes (single-bit
    error on 'A' 0x41 -> 0x43) is a bad packet, not an event."""
    d = MagellanDecoder()
    ev = feed_all(d, b"eB00\r")  # 'B' = nibble 2
    assert len(ev) == 1 and isinstance(ev[0], DeviceError) and ev[0].messages == ("framing error",)
    assert d.feed(b"eCD3\r") == [] and d.bad_packets == 1
