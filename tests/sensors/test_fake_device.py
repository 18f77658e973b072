"""`cinegen fake-device` and `cinegen sensor`. Truths: docs/serial-devices-protocol.md (the fake
device's answers and packets must decode with the decoders, which are checked against its §7
fixed vectors elsewhere, with zero bad bytes), and the script's own symmetry (each bump is
undone by its opposite)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from cinegen_app.commands import sensor as sensor_command
from cinegen_app.sensors.events import Buttons, DeviceError, Motion, Reply, Reset
from cinegen_app.sensors.fake_device import CYCLE, MagellanEmulator, SpaceballEmulator
from cinegen_app.sensors.magellan import MagellanDecoder
from cinegen_app.sensors.serial_port import SerialDeviceSensor, Timing
from cinegen_app.sensors.spaceball import SpaceballDecoder


def run_cycle(emu, dec, t0=0.0, step=0.01):
    events = []
    t = t0
    while t < t0 + CYCLE:
        events += dec.feed(emu.stream(t, t))
        t += step
    return events


def test_spaceball_emulator_answers_and_streams():
    """Answers as §2.2/2.4 say (greeting on `@`, `Hv` on `hm`, 4 descriptor lines on `"`,
    data only after `M`, echo of `%ping`); its stream decodes cleanly, comes to rest with
    an all-zero packet, presses and releases button 5, and returns to its start."""
    emu, dec = SpaceballEmulator(), SpaceballDecoder()
    assert dec.feed(emu.stream(0.5, 0.5)) == []  # ball data off after reset
    ev = dec.feed(emu.receive(b"\r@\r", 0.0))
    assert isinstance(ev[0], Reset) and ev[1].header == "@"
    ev = dec.feed(emu.receive(b"hm\r\"\r", 0.0))
    assert dec.model == "Spaceball 4000 FLX" and [e.header for e in ev] == ["H", '"', '"', '"', '"']
    ev = dec.feed(emu.receive(b"YS\rM\r%ping\r", 0.0))
    assert [e for e in ev if isinstance(e, Reply)] == [Reply("Y", b"S"), Reply("M"), Reply("%", b"ping")]
    assert Motion((0, 0, 0), (0, 0, 0), 0.0) in ev  # the zero packet after the first M
    events = run_cycle(emu, dec)
    assert dec.bad_bytes == 0 and dec.bad_packets == 0
    motions = [e for e in events if isinstance(e, Motion)]
    assert len(motions) > 100 and max(abs(v) for m in motions for v in m.translation) > 1000
    assert motions[-1] == Motion((0, 0, 0), (0, 0, 0), motions[-1].period)
    states = [e.pressed for e in events if isinstance(e, Buttons)]  # legacy K, then `.`
    assert [x for i, x in enumerate(states) if i == 0 or x != states[i - 1]] == [frozenset({5}), frozenset()]
    net = np.sum([np.array(m.translation + m.rotation) * m.period for m in motions[1:]], axis=0)
    peak = np.max([np.abs(m.translation + m.rotation) for m in motions]) * 0.6
    assert np.all(np.abs(net) < 0.02 * peak)


def test_magellan_emulator_answers_and_streams():
    """Answers as §3.2/3.3 say (version, echoes, `e` for an illegal command); standard data
    after `c3B`, compressed after `c33`, all decoding cleanly."""
    emu, dec = MagellanEmulator(), MagellanDecoder()
    assert dec.feed(emu.stream(0.5, 0.5)) == []  # passive until a valid command
    ev = dec.feed(emu.receive(b"\rvQ\rm3\rc3B\rpAA\rq00\rnH\rz\rbH\rmQ\r", 0.0))
    assert dec.model == "Magellan/SpaceMouse"
    assert [(e.header, e.payload) for e in ev[1:]] == [
        ("m", b"3"), ("c", b"3B"), ("p", b"AA"), ("q", b"00"), ("n", b"H"), ("z", b""),
        ("b", b""), ("m", b"3")]
    ev = dec.feed(emu.receive(b"C\r", 0.0))
    assert isinstance(ev[0], DeviceError) and "'C'" in ev[0].messages[0]
    events = run_cycle(emu, dec)
    assert dec.compressed is False and dec.bad_bytes == 0
    assert sum(isinstance(e, Motion) for e in events) > 100
    dec.feed(emu.receive(b"c33\r", 0.0))
    events = run_cycle(emu, dec, t0=CYCLE)
    assert dec.compressed is True and dec.bad_bytes == 0 and dec.bad_packets == 0
    assert max(abs(v) for e in events if isinstance(e, Motion) for v in e.translation) > 100


def start_fake(device, link, duration):
    p = subprocess.Popen([sys.executable, "-m", "cinegen_app.cli", "fake-device", device,
                          "--link", str(link), "--duration", str(duration)],
                         stdout=subprocess.PIPE, text=True)
    path = p.stdout.readline().strip()
    assert path.startswith("/dev/") and os.path.realpath(link) == path
    return p


@pytest.mark.parametrize("device,model", [("spaceball", "Spaceball 4000 FLX"),
                                          ("magellan", "Magellan/SpaceMouse")])
def test_fake_device_subprocess_drives_the_sensor(tmp_path, device, model):
    """`cinegen fake-device DEV --link L`: the sensor opens L, identifies the model, and
    receives motion; on SIGTERM the process exits 0 and removes its link."""
    link = tmp_path / device
    p = start_fake(device, link, 20.0)
    s = SerialDeviceSensor(1, str(link), device, timing=Timing(retry_initial=0.05, reply_timeout=0.3))
    try:
        s.start()
        deadline = time.monotonic() + 2.5
        moved = np.zeros(6)
        while time.monotonic() < deadline and not np.any(moved):
            r = s.read()
            if r is not None and r.delta is not None:
                moved += r.delta
            time.sleep(0.02)
        assert s.status == "ok" and s.model == model
        assert moved[0] > 0  # the script starts by pushing right: world +x
        assert s.bad_bytes == 0
    finally:
        s.close()
        p.terminate()
        assert p.wait(timeout=5) == 0
    assert not os.path.lexists(link)


def test_monitor_prints_model_events_and_counts(tmp_path, capsys):
    """`cinegen sensor L --device spaceball` against the fake device: status, model, motion
    lines with counts, and the final packet / bad-byte counters; returns 0. The fake device
    ends by itself after --duration."""
    link = tmp_path / "sb"
    p = start_fake("spaceball", link, 1.8)
    try:
        rc = sensor_command.main(SimpleNamespace(port=str(link), device="spaceball", baud=None, duration=1.2))
    finally:
        assert p.wait(timeout=5) == 0
    out = capsys.readouterr().out
    assert rc == 0
    assert "status   ok (model: Spaceball 4000 FLX)" in out
    assert "reset    @1 Spaceball alive" in out and "motion   T" in out
    assert "done" in out and "0 bad bytes" in out.splitlines()[-1]
