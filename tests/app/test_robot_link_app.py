"""The robot link inside the app, in process with the `sim` driver: the ghost and its gap colour,
the Enable motion checkbox against the link's state, the deadman key, resync on connect.

Truths: the readable numpy forward kinematics (`Kinematics.forward_reference`, not the compiled
kernels the app uses) for the commanded-measured gap, the link's own state for the checkbox."""

from __future__ import annotations

import types
from pathlib import Path

import numpy as np
import pytest

import polling
from scene_sessions import linked_session
from cinegen_app.robot.link import LINK_OK
from cinegen_app.scene.drawing import ghost as G

PANDA = Path(__file__).resolve().parents[2] / "robots" / "panda.raff"
START = np.radians([20.0, -30.0, 10.0, -120.0, 5.0, 100.0, 40.0])


@pytest.fixture(scope="module")
def session():
    yield from linked_session(PANDA, "panda", START, deadman_button=5)


def color_of_ghost(r):
    return [tuple(h.color) for parts in r.ghost.view.geom_nodes.values() for h in parts if hasattr(h, "color")]


def reference_gap(kin, q_cmd, q_meas) -> float:
    a, b = kin.forward_reference(q_cmd), kin.forward_reference(q_meas)
    return max(float(np.linalg.norm(a[n][:3, 3] - b[n][:3, 3])) for n in a)


def test_commanded_robot_starts_at_the_measured_joints(session):
    app, r, link, _ = session
    polling.wait_until(lambda: link.link == "ok", 10, "link ok")
    polling.wait_until(lambda: np.abs(r.engine.q - START).max() < np.radians(0.5), 10, "engine resynced")
    assert r.ghost is not None and r.ghost.root == "/robots/panda/measured"


def test_ghost_turns_amber_with_a_gap_and_back_when_the_robot_arrives(session):
    """Motion off, joint 1 moved by 10 deg: the gap equals the reference-FK gap (within 0.5 mm) and
    the ghost is amber; motion on: the robot arrives, the ghost is blue-grey again."""
    app, r, link, _ = session
    kin = r.kin
    link.enable(False)
    q = r.engine.q
    q[0] += np.radians(10.0)
    r.engine.set_joint(r.joints[0], q[0])
    polling.wait_until(lambda: r.ghost.lagging, 5, "ghost amber")
    st = link.status()
    truth = reference_gap(kin, r.engine.q, st.measured)
    assert truth > G.GAP_WARN
    polling.wait_until(lambda: abs(r.ghost.gap - reference_gap(kin, r.engine.q, link.status().measured)) < 5e-4,
                       5, "gap measured")
    assert set(color_of_ghost(r)) == {G.GAP_COLOR}
    assert link.enable(True)
    polling.wait_until(lambda: not r.ghost.lagging, 10, "ghost back to blue-grey")
    assert reference_gap(kin, r.engine.q, link.status().measured) < G.GAP_OK
    assert set(color_of_ghost(r)) == {G.GHOST_COLOR}


def test_checkbox_follows_stop_and_the_client(session):
    """The client ticks Enable motion: the link is enabled; Stop from code (another operator):
    the checkbox goes off by itself and the link is latched."""
    app, r, link, c = session
    link.disable()
    polling.wait_until(lambda: c.gui_value("Enable motion") is False, 5, "checkbox off")
    c.set_value("Enable motion", True)
    polling.wait_until(lambda: link.enabled, 5, "link enabled by the checkbox")
    app.stop_all_robots()
    polling.wait_until(lambda: c.gui_value("Enable motion") is False, 5, "checkbox off after Stop")
    assert link.stopped and not link.enabled
    c.press("Stop")
    polling.wait_until(lambda: "stopped (latched)" in "\n".join(c.gui_texts()), 5, "panel shows the latch")


def test_deadman_key_enables_while_held(session):
    """Key 5 held on the robot's 6-dof device: motion on; released: off."""
    app, r, link, _ = session
    link.disable()
    # enabling is refused unless the link is ok: on a busy machine the simulated robot's state can
    # be late for a moment
    polling.wait_until(lambda: link.link == LINK_OK, 10, "the link ok")
    panel = app.panels.robot
    row = panel.rows[0]
    device = types.SimpleNamespace(mapping=types.SimpleNamespace(_pressed=frozenset({5})))

    def look() -> None:  # what the deadman thread does 50 times a second
        panel._deadman_row(types.SimpleNamespace(robot=types.SimpleNamespace(name=r.name, sensors={1: device}),
                                                 link=link, enable=row.enable), 5)

    def press() -> bool:  # a press the link refused (its state late for a moment) is released and pressed again
        device.mapping._pressed = frozenset({5})
        look()
        if not link.enabled:
            device.mapping._pressed = frozenset()
            look()
        return link.enabled

    polling.wait_until(press, 10, "motion enabled while the key is held")
    assert link.enabled and row.enable.value is True
    device.mapping._pressed = frozenset({2})
    look()
    assert not link.enabled and row.enable.value is False


def test_measured_states_are_recorded(session, tmp_path):
    """While recording, every new measured state of the link lands on `/<robot>/joints/measured`
    with the link's joint names; the samples equal what the sim driver reported (its own state)."""
    from cinegen_app.record.reader import open_recording

    app, r, link, _ = session
    app.recording.directory = str(tmp_path)
    app.recording.start()
    seen = []
    polling.wait_until(lambda: (seen.append(link.driver.measured()) or len({id(s) for s in seen}) > 20), 10,
                       "measured states")
    path = app.recording.stop()
    rec = open_recording(path)
    series = rec.series("panda", "measured")
    assert list(series.names) == list(link.limits.names)
    assert len(series.t) >= 10 and np.all(np.diff(series.t) >= 0)
    # the states the test saw the driver report while recording are in the file, value for value
    by_stamp = {round(float(t), 6): p for t, p in zip(series.t, series.position)}
    matched = [st for st in {id(x): x for x in seen if x is not None}.values()
               if round(float(st.stamp), 6) in by_stamp]
    assert len(matched) >= 10
    for st in matched:
        np.testing.assert_allclose(by_stamp[round(float(st.stamp), 6)], st.position, atol=1e-12)
