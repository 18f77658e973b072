"""What differs between serial 6-dof devices: one protocol object per device.

A `DeviceProtocol` holds a device's line settings, makes its decoder, runs its init script over a
`Link` (the sensor's port), and names its heartbeat, its goodbye and the replies that mean "the
device forgot its settings". `SerialDeviceSensor` (serial_port.py) owns the port and the thread
and asks the protocol for everything device-specific. The commands, replies and line settings are
those of docs/serial-devices-protocol.md.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable, Protocol

from .events import Reply, Reset
from .magellan import MagellanDecoder
from .spaceball import SpaceballDecoder


@dataclass(frozen=True)
class LineSettings:
    """Serial line settings, with pyserial's names."""

    baudrate: int = 9600
    bytesize: int = 8
    parity: str = "N"
    stopbits: int = 1
    xonxoff: bool = False
    rtscts: bool = False

    def pyserial(self) -> dict:
        """The settings as keyword arguments of `serial.Serial`."""
        return dataclasses.asdict(self)

    def describe(self) -> str:
        """E.g. "9600 8N1"."""
        return f"{self.baudrate} {self.bytesize}{self.parity}{self.stopbits}"


@dataclass(frozen=True)
class DeviceOptions:
    """Choices the init script makes: `compressed` (Magellan compressed motion packets) and `beep`
    (the device beeps once initialised)."""

    compressed: bool = False
    beep: bool = True


class Link(Protocol):
    """What an init script may do with the port (`SerialDeviceSensor` implements it)."""

    decoder: object

    def write(self, data: bytes) -> None: ...

    def command(self, cmd: bytes, header: str | None, timeout: float | None = None) -> Reply | None: ...

    def wait(self, match: Callable[[object], bool], timeout: float | None = None) -> object | None: ...


class DeviceProtocol:
    """Base: a device's name, line settings, decoder, init script, heartbeat and goodbye."""

    name: str = ""
    line: LineSettings = LineSettings()
    #: Sent after `heartbeat_interval` s of silence; the reply with header `heartbeat_reply` proves
    #: the cable is alive. Also probed at the end of init: no reply = no silent-cable detection.
    heartbeat: bytes = b""
    heartbeat_reply: str = ""
    #: Sent on shutdown after a successful init (None: nothing), best effort.
    goodbye: bytes | None = None
    #: Without hardware flow control, write one byte per millisecond (the device's input buffer is small).
    paced_without_cts: bool = False

    def new_decoder(self):
        raise NotImplementedError

    def init_script(self, link: Link, after_reset: bool, options: DeviceOptions, timeout: float) -> None:
        """Send the init commands and wait for their replies (`timeout`: for the reset command,
        which the device answers only after its greeting). After a device reset the reset command
        itself is skipped. The heartbeat probe follows (the sensor sends it)."""
        raise NotImplementedError

    def reinit_reason(self, event) -> str | None:
        """Why `event` means the device lost its settings and init must run again (None: it does not)."""
        if isinstance(event, Reset):
            return f"device reset ({event.text})"
        return None


class SpaceballProtocol(DeviceProtocol):
    """Spaceball 2003/3003/4000 FLX: XON/XOFF; RTS/CTS off by default (nothing may drive CTS)."""

    name = "spaceball"
    line = LineSettings(baudrate=9600, bytesize=8, parity="N", stopbits=1, xonxoff=True, rtscts=False)
    heartbeat = b"%ping\r"  # echoed by the device
    heartbeat_reply = "%"
    goodbye = b"-\r"  # ball data off

    def new_decoder(self):
        return SpaceballDecoder()

    def init_script(self, link: Link, after_reset: bool, options: DeviceOptions, timeout: float) -> None:
        link.write(b"\r")
        if not after_reset:
            # reset; the @2 line closes the greeting (ball data is off after it)
            link.command(b"@\r", "@", timeout)
        link.command(b"hm\r", "H")
        if link.decoder.family == "4000":
            link.write(b'"\r')
            link.wait(lambda ev: isinstance(ev, Reply) and ev.header == '"' and ev.payload[:1] == b"4")
            link.command(b"YS\r", "Y")
            link.command(b"M\r", "M")
        else:
            link.command(b"CB\r", "C")
            link.command(b"MSSV\r", "M")
        link.command(b"Z\r", "Z")
        if options.beep:
            link.command(b"BcCcC\r", "B", 0.1)


class MagellanProtocol(DeviceProtocol):
    """Magellan / SpaceMouse: 8N2 with RTS/CTS; one byte per ms when CTS cannot be used."""

    name = "magellan"
    line = LineSettings(baudrate=9600, bytesize=8, parity="N", stopbits=2, xonxoff=False, rtscts=True)
    heartbeat = b"mQ\r"  # answered m<mode>
    heartbeat_reply = "m"
    paced_without_cts = True

    def new_decoder(self):
        return MagellanDecoder()

    def init_script(self, link: Link, after_reset: bool, options: DeviceOptions, timeout: float) -> None:
        link.write(b"\r")
        link.command(b"vQ\r", "v")
        link.command(b"m3\r", "m")
        link.command(b"c33\r" if options.compressed else b"c3B\r", "c")
        link.command(b"pAA\r", "p")
        link.command(b"q00\r", "q")
        link.command(b"nH\r", "n")
        link.command(b"z\r", "z")
        if options.beep:
            link.command(b"bH\r", "b", 0.1)

    def reinit_reason(self, event) -> str | None:
        if isinstance(event, Reply) and event.header == "m" and event.payload != b"3":
            return f"device mode changed to {event.payload!r}"  # init sets mode 3
        return super().reinit_reason(event)


#: The serial devices, by the name RAFF files and the CLI use.
PROTOCOLS: dict[str, DeviceProtocol] = {p.name: p for p in (SpaceballProtocol(), MagellanProtocol())}
