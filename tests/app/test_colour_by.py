"""Colour by in the app, with the in-process sim driver: a hot joint's link turns to the warm end of
viridis in what the client receives, the others stay cool; thresholds; back to their own colours.

Truths: the simulated temperatures (the first-order model's closed form is tested in
tests/robot/test_sim_telemetry.py) and matplotlib's published viridis end colours."""

from __future__ import annotations

from argparse import Namespace
from pathlib import Path

import numpy as np
import pytest
import viser

import polling
from scene_sessions import linked_session
from cinegen_app import load_raff
from cinegen_app.client import Client
from cinegen_app.kinematics import Kinematics
from cinegen_app.robot import joint_limits, make_link
from cinegen_app.robot.sim_model import gravity_load
from cinegen_app.scene.drawing import colour_by as CB
from cinegen_app.scene.app import App, Source

PANDA = Path(__file__).resolve().parents[2] / "robots" / "panda.raff"
HOME = np.radians([0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0])


@pytest.fixture(scope="module")
def session():
    robot = load_raff(PANDA).robots["panda"]
    yield from linked_session(PANDA, "panda", HOME, link_args={"thermal_time": 0.3},
                              link_kwargs={"gravity": gravity_load(Kinematics(robot))})


def body_colour(client, nid):
    return tuple(client.node(f"/robots/panda/links/{nid}/geom/body").props.get("color") or ())


def test_viridis_table_ends_are_matplotlibs():
    assert CB.colour_at(0.0) == (68, 1, 84) and CB.colour_at(1.0) == (253, 231, 37)
    assert CB.colour_at(0.5) == (33, 145, 140)


def test_temperature_colours_the_hot_link_warm(session):
    app, r, link, c = session
    polling.wait_until(lambda: link.link == "ok", 30, "link ok")
    # the sim's hottest joint: the one holding the largest gravity load (joint 4 at this pose)
    st = polling.wait_until(lambda: (lambda s: s if s is not None and s.temperature.max() > 60 else None)(
        link.driver.measured()), 60, "a joint warm")
    hot = int(np.argmax(st.temperature))
    nid_hot = r.kin.joints[hot]
    polling.wait_until(lambda: "temperature" in c.gui("Colour by").props.get("options", ()), 30, "option offered")
    c.set_value("Colour by", "temperature")
    polling.wait_until(lambda: body_colour(c, nid_hot) not in ((), tuple(r.view.body_meshes[nid_hot][1])),
                       30, "hot link coloured")
    T = link.driver.measured().temperature
    hot_c = np.array(body_colour(c, nid_hot))
    assert T[hot] >= 60.0  # the default warn threshold: amber
    assert tuple(hot_c) == CB.WARN_COLOR or tuple(hot_c) == CB.ALARM_COLOR
    for j, nid in enumerate(r.kin.joints):
        if j != hot and T[j] < 40.0 and nid in r.view.body_meshes:
            col = np.array(polling.wait_until(lambda: body_colour(c, nid) or None, 30, "cool link coloured"))
            assert col[2] > col[1] - 40  # toward the violet / blue end, not yellow
            assert np.linalg.norm(col - np.array(CB.colour_at(0.0))) < np.linalg.norm(col - np.array(CB.colour_at(1.0)))
    # thresholds off: the hot link on the map itself, near the warm end (yellow: red and green high, blue low)
    c.set_value("warn", 0.0)
    c.set_value("alarm", 0.0)
    x = (T[hot] - 20.0) / 60.0

    def on_map():
        col = body_colour(c, nid_hot)
        return col if col not in ((), CB.WARN_COLOR, CB.ALARM_COLOR) else None

    col = np.array(polling.wait_until(on_map, 30, "hot link on the colour map"))
    assert np.abs(col - np.array(CB.colour_at(x))).max() <= 12  # within a level or two (the value moves)
    # in the warm half of the map (the value above 60 °C: past two thirds of 20-80 °C): the map's
    # position nearest to the drawn colour
    xs = np.linspace(0.0, 1.0, 481)
    nearest = xs[int(np.argmin([np.linalg.norm(col - np.array(CB.colour_at(x))) for x in xs]))]
    assert nearest > 0.5, nearest
    legend = " ".join(c.gui_texts()) + " ".join(str(g.props.get("content", "")) for g in c.gui_components())
    assert "temperature [°C]" in legend
    c.set_value("Colour by", "none")
    own = tuple(r.view.body_meshes[nid_hot][1])
    polling.wait_until(lambda: body_colour(c, nid_hot) == own, 30, "own colour back")


def test_options_follow_what_the_robot_sends(session):
    app, r, link, c = session
    opts = polling.wait_until(lambda: c.gui("Colour by").props.get("options") or None, 30, "options")
    assert list(opts)[:3] == ["none", "temperature", "effort"]
    assert {"tracking error", "limit margin", "speed"} <= set(opts)
    assert "latency" in "\n".join(c.gui_texts())


def test_latency_chart_plots_the_round_trip(session):
    """The Plots folder's latency chart carries the link's median round trip: the sim's 2 x 20 ms."""
    app, r, link, c = session
    panel = app.panels.robot
    polling.wait_until(lambda: panel.latency_chart is not None and len(panel.latency_chart.rows) > 3, 30, "samples")

    def median_ms():
        for g in c.gui_components():
            if "latency (round trip" in str(g.props.get("title", "")):
                data = g.props.get("data")
                if data is not None and len(data) >= 2 and len(data[1]) > 1 and np.isfinite(data[1][-1]):
                    return float(data[1][-1])
        return None

    ms = polling.wait_until(median_ms, 30, "a latency sample in the chart")
    # 2 x 20 ms, plus the sim robot taking a command and delivering a state at its 100 Hz ticks (a
    # loaded machine delays its thread further)
    assert 40.0 * 0.8 <= ms <= 40.0 + 30.0


def test_show_prediction_draws_the_predicted_robot_on_the_measured_one_at_rest(session):
    """Show prediction: /robots/panda/predicted/links/<id> appear; the robot at rest, every
    predicted link is on its measured twin within 2 mm (poses as the client received them)."""
    app, r, link, c = session
    link.disable()
    c.set_value("Show prediction", True)
    flange = "/robots/panda/predicted/links/8"
    c.wait_for(lambda: c.has_node(flange), timeout=10, what="predicted robot drawn")

    def settled():
        st = link.driver.measured()
        return st is not None and np.abs(st.velocity).max() == 0.0 and np.abs(link.predicted() - st.position).max() < 1e-9

    polling.wait_until(settled, 15, "robot at rest")

    def on_measured():
        return all(np.linalg.norm(c.pose(f"/robots/panda/predicted/links/{n}")[:3, 3]
                                  - c.pose(f"/robots/panda/measured/links/{n}")[:3, 3]) < 0.002
                   for n in c.links("panda"))

    polling.wait_until(on_measured, 30, "predicted on measured")
    c.set_value("Show prediction", False)
    c.wait_for(lambda: c.node("/robots/panda/predicted").visible is False, timeout=5, what="hidden")


def test_a_recording_of_the_app_keeps_the_measured_telemetry(session, tmp_path):
    """app.recording: each measured state's temperature, effort, ack and the latency on
    /panda/joints/measured, read back as the driver delivered them."""
    from cinegen_app.record.reader import open_recording
    from cinegen_app.record.session import SessionRecorder

    app, r, link, c = session
    rec = SessionRecorder(tmp_path)
    rec.add_robot("panda", r.robot, path=PANDA)
    old = getattr(app, "recording", None)
    app.recording = rec
    seen = []
    orig = link.on_measured

    def spy(state):  # what the link hands the recording, kept as the truth
        seen.append((state.stamp, state.temperature.copy(), state.ack))
        orig(state)

    link.on_measured = spy
    try:
        path = rec.start()
        polling.wait_until(lambda: len(seen) > 30, 30, "measured states")
        rec.stop()
    finally:
        link.on_measured = orig
        app.recording = old
    s = open_recording(path).series("panda", "measured")
    assert s is not None and len(s) >= 20
    truth = {round(t, 6): (T, a) for t, T, a in seen}
    matched = 0
    for k, t in enumerate(s.t):
        if round(float(t), 6) in truth:
            T, a = truth[round(float(t), 6)]
            np.testing.assert_allclose(s.series["temperature"][k], T)
            assert s.ack[k] == a
            matched += 1
    assert matched >= 20
    assert np.nanmedian(s.latency) == pytest.approx(0.04, abs=0.03)
    assert "effort" in s.series


def test_the_tool_path_runs_from_the_measured_tool_to_the_predicted_one(session):
    """During a move the green path starts at the measured robot's last link and ends at the
    predicted robot's (reference FK of the link's own measured and predicted joints)."""
    app, r, link, c = session
    c.set_value("Show prediction", True)
    polling.wait_until(lambda: link.link == "ok", 30, "link ok")
    link.enable(True)
    q = r.engine.q
    q[0] += np.radians(20.0)
    r.engine.set_joint(r.joints[0], q[0])
    tool = max(r.kin.nodes)

    def path():
        if not c.has_node("/robots/panda/predicted/path"):
            return None
        pts = np.asarray(c.node("/robots/panda/predicted/path").props["points"], dtype=float).reshape(-1, 2, 3)
        return (pts,) if np.linalg.norm(pts[-1, 1] - pts[0, 0]) > 0.003 else None  # 30 deg/s x 40 ms: ~8 mm

    pts, = polling.wait_until(path, 30, "a path of some length")
    ends = [r.kin.forward_reference(p)[tool][:3, 3] for p in (link.driver.measured().position, link.predicted())]
    # the path is that of the states around this instant: its ends within the motion of a few ticks
    assert np.linalg.norm(pts[0, 0] - ends[0]) < 0.05 and np.linalg.norm(pts[-1, 1] - ends[1]) < 0.05
    assert np.all(np.isfinite(pts))
    link.stop()
    c.set_value("Show prediction", False)


TABLE = Path(__file__).resolve().parents[2] / "robots" / "panda-table.raff"


def test_clearance_colours_each_link_by_its_distance_to_the_table(tmp_path):
    """panda-table.raff (a table obstacle): "clearance" is offered; each link's value is its
    shapes' smallest distance over the checked pairs. Truth: the compiled collision rows
    (`collision.rows.evaluate` with every pair, `Kinematics.forward_array`), not the numpy
    reference the panel uses; the closest link gets the threshold's colour or the map's bad end."""
    from cinegen_app.collision.limit import collision_model
    from cinegen_app.collision.rows import evaluate
    doc = load_raff(TABLE)
    robot = doc.robots["panda"]
    kin = Kinematics(robot)
    limits = joint_limits(robot, kin)
    link = make_link(Namespace(driver="sim", latency=0.02, command_rate=100.0), "panda", limits, initial=HOME)
    link.start()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("panda-table.raff", TABLE, doc)], rate=500, watch=False, links={"panda": link})
    try:
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as c:
            c.wait_for_scene()
            polling.wait_until(lambda: "clearance" in (c.gui("Colour by").props.get("options") or ()), 30,
                               "clearance offered")
            c.set_value("Colour by", "clearance")
            r = app.robots[0]
            model = collision_model(r.engine.solver)
            q = np.asarray(r.engine.q, dtype=float)
            res = evaluate(r.kin, model.arrays, q, 0.05, 0.01, 0.02, np.inf)
            a = model.arrays
            truth: dict[int, float] = {}
            for k in range(a.n_pairs):
                for s in [a.pa[k]] + ([a.pb[k]] if a.ptype[k] == 0 else []):
                    node = r.kin.nodes[int(a.snode[s])]
                    truth[node] = min(truth.get(node, np.inf), res.dist[k] * 1000.0)
            values = CB.link_clearance(r.kin, model, q)
            assert set(values) == set(truth)
            for node, mm in truth.items():
                assert abs(values[node] * 1000.0 - mm) < 1e-6
            painter = app.panels.robot.colour_by.painters[0]
            drawn = [n for n in painter.nodes if n is not None and n in truth]  # links a joint moves
            closest = min(drawn, key=truth.get)
            spec = CB.SPECS["clearance"]
            v = truth[closest]
            level = round(min(max(1.0 - v / spec.hi, 0.0), 1.0) * (CB.LEVELS - 1))  # near: the bad end
            want = (CB.ALARM_COLOR if v <= spec.alarm else CB.WARN_COLOR if v <= spec.warn
                    else CB.colour_at(level / (CB.LEVELS - 1)))
            polling.wait_until(lambda: body_colour(c, closest) == tuple(want), 30, "the closest link coloured")
    finally:
        link.stop_and_close()
        app.close()
        server.stop()


def test_the_plots_draw_the_reported_effort_and_temperature(session):
    """The Plots folder gets a chart per reported quantity; at rest at home the simulated robot's
    effort is the gravity load. Truth: `sim_model.gravity_load` of the robot at the measured q
    (the model's own function, its closed form tested in tests/robot/test_sim_telemetry.py)."""
    app, r, link, c = session

    def chart(title):
        for g in c.gui_components():
            if str(g.props.get("title", "")) == title:
                data = g.props.get("data")
                if data is not None and len(data) == link.limits.n + 1 and len(data[0]) > 2:
                    return [np.asarray(col, dtype=float) for col in data]
        return None

    polling.wait_until(lambda: chart("panda temperature (°C)"), 30, "the temperature chart")
    data = polling.wait_until(lambda: chart("panda effort (N·m or N)"), 30, "the effort chart")
    state = link.driver.measured()
    assert np.abs(state.velocity).max() < 1e-9  # at rest: the effort is the gravity load alone
    load = gravity_load(r.kin)(np.asarray(state.position, dtype=float))
    last = np.array([col[-1] for col in data[1:]])
    np.testing.assert_allclose(last, load, rtol=1e-3, atol=1e-3)
    assert np.abs(load).max() > 1.0  # a load worth drawing (N·m)
