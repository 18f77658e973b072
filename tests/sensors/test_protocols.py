"""The device protocols (sensors/protocols.py). Truths: docs/serial-devices-protocol.md §1 (line
settings), §2.4 and §3.4 (CINEGEN's init scripts, in order), §3.2 (a Magellan answering `mQ` with
another mode than 3 must be initialised again) and §2.2 (a reset greeting means the same)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from cinegen_app.sensors.events import Reply, Reset
from cinegen_app.sensors.protocols import PROTOCOLS, DeviceOptions, LineSettings
from cinegen_app.sensors.serial_port import SerialDeviceSensor


class RecordingLink:
    """A Link that records what an init script sends and answers nothing."""

    def __init__(self, family: str | None = None):
        self.decoder = SimpleNamespace(family=family)
        self.sent: list[bytes] = []
        self.timeouts: dict[bytes, float | None] = {}

    def write(self, data: bytes) -> None:
        self.sent.append(data)

    def command(self, cmd: bytes, header, timeout=None):
        self.sent.append(cmd)
        self.timeouts[cmd] = timeout
        return None

    def wait(self, match, timeout=None):
        return None


def test_line_settings_are_the_documented_ones():
    assert PROTOCOLS["spaceball"].line == LineSettings(9600, 8, "N", 1, xonxoff=True, rtscts=False)
    assert PROTOCOLS["magellan"].line == LineSettings(9600, 8, "N", 2, xonxoff=False, rtscts=True)
    assert PROTOCOLS["magellan"].line.describe() == "9600 8N2"


def test_baud_overrides_only_the_baud_rate_and_line_replaces_all():
    s = SerialDeviceSensor(1, "/nonexistent", "magellan", baud=19200)
    assert s.line == LineSettings(19200, 8, "N", 2, xonxoff=False, rtscts=True)
    own = LineSettings(9600, 8, "N", 1, xonxoff=True, rtscts=True)
    assert SerialDeviceSensor(2, "/nonexistent", "spaceball", line=own).line == own
    with pytest.raises(ValueError, match="device must be one of"):
        SerialDeviceSensor(3, "/nonexistent", "joystick")


@pytest.mark.parametrize("family, middle", [("4000", [b'"\r', b"YS\r", b"M\r"]), ("2003", [b"CB\r", b"MSSV\r"])])
def test_spaceball_init_script(family, middle):
    link = RecordingLink(family)
    PROTOCOLS["spaceball"].init_script(link, after_reset=False, options=DeviceOptions(), timeout=3.0)
    assert link.sent == [b"\r", b"@\r", b"hm\r", *middle, b"Z\r", b"BcCcC\r"]
    assert link.timeouts[b"@\r"] == 3.0  # the greeting may take up to the reset timeout
    after = RecordingLink(family)
    PROTOCOLS["spaceball"].init_script(after, after_reset=True, options=DeviceOptions(beep=False), timeout=3.0)
    assert after.sent == [b"\r", b"hm\r", *middle, b"Z\r"]  # no second reset, no beep


@pytest.mark.parametrize("compressed, c", [(False, b"c3B\r"), (True, b"c33\r")])
def test_magellan_init_script(compressed, c):
    link = RecordingLink()
    PROTOCOLS["magellan"].init_script(link, False, DeviceOptions(compressed=compressed), 3.0)
    assert link.sent == [b"\r", b"vQ\r", b"m3\r", c, b"pAA\r", b"q00\r", b"nH\r", b"z\r", b"bH\r"]


def test_heartbeat_goodbye_and_reinit_reasons():
    sb, mg = PROTOCOLS["spaceball"], PROTOCOLS["magellan"]
    assert (sb.heartbeat, sb.heartbeat_reply, sb.goodbye) == (b"%ping\r", "%", b"-\r")
    assert (mg.heartbeat, mg.heartbeat_reply, mg.goodbye) == (b"mQ\r", "m", None)
    assert mg.paced_without_cts and not sb.paced_without_cts
    reset = Reset("watchdog")
    assert "reset" in sb.reinit_reason(reset) and "reset" in mg.reinit_reason(reset)
    assert mg.reinit_reason(Reply("m", b"3")) is None
    assert "mode" in mg.reinit_reason(Reply("m", b"0"))
    assert sb.reinit_reason(Reply("m", b"0")) is None
