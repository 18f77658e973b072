"""The Plots panel: live uPlot charts seen by a real websocket client.

Truths: the engine's own q read independently (the joint chart must end on it), the RAFF file's
joint limits (the dashed limit lines), a reference ring kept as a Python list, the closed-form
speed of a linear motion, viser's folder message (the Diagnostics folder is collapsed)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import viser

import polling
from cinegen_app import Kinematics, load_raff
from cinegen_app.client import Client
from cinegen_app.engine import Engine
from cinegen_app.scene.charts.plots import CHART_TITLES, EngineSource, Plots, Ring

REPO = Path(__file__).resolve().parents[2]
PANDA = REPO / "robots" / "panda.raff"
MINIDELTA = REPO / "robots" / "minidelta.raff"


def uplots(cl: Client) -> dict:
    return {g.props.get("title"): g for g in cl.gui_components() if g.kind == "uplot"}


@pytest.fixture(scope="module")
def panda_plots():
    robot = load_raff(PANDA).robots["panda"]
    kin = Kinematics(robot)
    eng = Engine(kin, rate=500)
    eng.warmup()
    eng.start()
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    plots = Plots(server, {robot.name: EngineSource(eng, robot)}, charts=("joints", "velocities", "errors", "engine"))
    plots.start()
    try:
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as cl:
            cl.wait_for_scene()
            yield SimpleNamespace(robot=robot, kin=kin, eng=eng, plots=plots, server=server, cl=cl)
    finally:
        plots.close()
        eng.stop()
        server.stop()


def test_joint_chart_changes_while_moving_and_ends_on_the_engine_q(panda_plots):
    """Truth: the engine's q (read by the test, converted to degrees): after the motion stops,
    every joint series' last point equals it; while the joint moves, the data the client holds
    changes from one update to the next."""
    s = panda_plots
    cl, eng = s.cl, s.eng
    title = CHART_TITLES["joints"]
    polling.wait_until(lambda: title in uplots(cl) and len(uplots(cl)[title].props["data"][0]) > 3, 10,
                       "joint chart with samples")
    j0 = eng.joints[0]
    seen = []
    for k in range(8):
        eng.set_joint(j0, 0.1 * k)
        time.sleep(0.3)
        seen.append(np.asarray(uplots(cl)[title].props["data"][1], dtype=float).copy())
    changes = sum(1 for a, b in zip(seen, seen[1:]) if a.shape != b.shape or not np.array_equal(a, b))
    assert changes >= 5, f"the joint chart changed {changes} times in 8 updates"
    q_deg = np.degrees(eng.q)  # independent read: the engine itself

    def ends_on_q():
        data = uplots(cl)[title].props["data"]
        last = np.array([float(np.asarray(data[1 + i])[-1]) for i in range(len(q_deg))])
        return np.allclose(last, q_deg, atol=1e-6)
    polling.wait_until(ends_on_q, 5, "joint chart ending on the engine's q")
    assert abs(q_deg[0] - math.degrees(eng.home[0])) > 20.0  # the joint really moved


def test_limit_lines_are_the_file_limits(panda_plots):
    """Truth: robots/panda.raff's limits (parsed model, degrees): one constant dashed series per
    finite bound, in joint order after the value series."""
    s = panda_plots
    title = CHART_TITLES["joints"]
    comp = polling.wait_until(lambda: uplots(s.cl).get(title), 5, "joint chart")
    n = len(s.eng.joints)
    series = comp.props["series"]
    data = comp.props["data"]
    want = []
    for jid in s.eng.joints:
        lim = s.robot.links[jid].limits
        want += [math.degrees(lim[0]), math.degrees(lim[1])]
    limit_idx = [k for k, ser in enumerate(series) if str(ser.get("label", "")).endswith(" limit")]
    assert len(limit_idx) == len(want)
    assert limit_idx[0] == 1 + n
    for k, w in zip(limit_idx, want):
        col = np.asarray(data[k], dtype=float)
        assert np.allclose(col, w, atol=1e-9)
        assert series[k].get("dash")


def test_checkbox_hides_a_chart_and_stops_its_updates(panda_plots):
    """Truth: the client's own view: after "Plot errors" is unchecked the chart is invisible and
    its data stays as it was while the others keep changing; checked again it updates."""
    s = panda_plots
    cl = s.cl
    t_err, t_joint = CHART_TITLES["errors"], CHART_TITLES["joints"]
    polling.wait_until(lambda: t_err in uplots(cl), 5, "errors chart")
    cl.set_value("Plot errors", False)
    polling.wait_until(lambda: uplots(cl)[t_err].props.get("visible") is False, 5, "errors chart hidden")
    time.sleep(0.4)
    frozen = np.asarray(uplots(cl)[t_err].props["data"][0]).copy()
    joint_before = np.asarray(uplots(cl)[t_joint].props["data"][0]).copy()
    j1 = s.eng.joints[1]
    for k in range(5):  # keep the robot moving: the joint chart updates, the hidden one does not
        s.eng.set_joint(j1, 0.05 * k)
        time.sleep(0.2)
    assert np.array_equal(np.asarray(uplots(cl)[t_err].props["data"][0]), frozen)
    assert not np.array_equal(np.asarray(uplots(cl)[t_joint].props["data"][0]), joint_before)
    cl.set_value("Plot errors", True)
    polling.wait_until(lambda: uplots(cl)[t_err].props.get("visible") is True
                       and not np.array_equal(np.asarray(uplots(cl)[t_err].props["data"][0]), frozen),
                       5, "errors chart updating again")


def test_charts_stop_scrolling_while_the_robot_rests(panda_plots):
    """Truth: the client's view and the server's push counter: with the robot at rest (and
    the engine chart, whose rate always varies, off) nothing is sent; a joint move sends again."""
    s = panda_plots
    title = CHART_TITLES["joints"]
    s.plots.set_enabled("engine", False)
    try:
        time.sleep(1.0)  # at rest now
        n0 = s.plots.pushes
        x0 = np.asarray(uplots(s.cl)[title].props["data"][0]).copy()
        time.sleep(1.0)
        assert s.plots.pushes == n0
        assert np.array_equal(np.asarray(uplots(s.cl)[title].props["data"][0]), x0)
        s.eng.set_joint(s.eng.joints[2], s.eng.q[2] + 0.1)
        polling.wait_until(lambda: s.plots.pushes > n0, 5, "a push after the move")
    finally:
        s.plots.set_enabled("engine", True)


def test_engine_chart_shows_the_engine_statistics(panda_plots):
    """Truth: the engine's own stats: the rate series ends near its measured rate (same window)."""
    s = panda_plots
    title = CHART_TITLES["engine"]
    comp = polling.wait_until(lambda: uplots(s.cl).get(title), 5, "engine chart")
    labels = [ser.get("label") for ser in comp.props["series"]]
    assert labels[1:] == ["step (µs)", "rate (Hz)"]
    rate = polling.wait_until(lambda: float(np.asarray(uplots(s.cl)[title].props["data"][2])[-1]) or None, 5,
                              "a rate sample")
    assert abs(rate - s.eng.stats.rate_hz) < 0.2 * s.eng.rate


def test_ring_keeps_the_latest_samples_in_time_order():
    """Truth: a Python list of every sample, cut to the ring's capacity and the time window."""
    ring = Ring(2, 7)
    ref = []
    rng = np.random.default_rng(3)
    for k in range(30):
        v = rng.normal(size=2)
        ring.push(float(k), v)
        ref.append((float(k), v))
        for since in (-1.0, k - 3.0, k + 1.0):
            t, y = ring.ordered(since)
            want = [(tt, vv) for tt, vv in ref[-7:] if tt >= since]
            assert list(t) == [tt for tt, _ in want]
            assert np.array_equal(y.T, np.array([vv for _, vv in want]).reshape(-1, 2))


class _LinearSource:
    """q(t) = a * t for a test clock; limits from the constructor."""

    def __init__(self, a, speed):
        self.a = np.asarray(a, dtype=float)
        self.t = 0.0
        self.joint_names = ["j1", "j2"]
        self.joint_kinds = ["revolute", "prismatic"]
        self.limits = np.array([[-1.0, 1.0], [0.0, 0.5]])
        self.speed_limits = np.asarray(speed, dtype=float)
        self.last_result = SimpleNamespace(target_error_m=0.002, loop_error_m=1e-5, singular_values=np.array([0.4, 0.1]))
        self.stats = SimpleNamespace(solve_median_us=42.0, rate_hz=499.0)

    @property
    def q(self):
        return self.a * self.t

    def measured_q(self):
        return None

    def sigma(self):
        return 0.1, 0.03


def test_speed_chart_is_the_percentage_of_the_limit_and_errors_are_in_mm():
    """Truth: a linear motion q = a t: speed = a, shown as 100 a / limit; errors m -> mm;
    positions rad -> deg and m -> mm."""
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        src = _LinearSource([0.5, 0.1], [2.0, 0.4])
        plots = Plots(server, {"lin": src}, charts=("joints", "velocities", "errors", "sigma", "engine"))
        for k in range(5):
            src.t = 0.1 * k
            plots.sample(now=100.0 + src.t)
        assert np.allclose(plots.last_values("velocities"), [25.0, 25.0])
        assert np.allclose(plots.last_values("joints"), [math.degrees(0.5 * 0.4), 1000.0 * 0.1 * 0.4])
        assert np.allclose(plots.last_values("errors"), [2.0, 0.01])
        assert np.allclose(plots.last_values("sigma"), [0.1, 0.03])
        assert np.allclose(plots.last_values("engine"), [42.0, 499.0])
        with pytest.raises(KeyError, match="no chart 'nope'"):
            plots.set_enabled("nope", True)
        with pytest.raises(ValueError, match="unknown charts"):
            Plots(server, {}, charts=("joints", "bogus"))
    finally:
        server.stop()


def test_app_has_plots_and_a_collapsed_diagnostics_folder():
    """Truth: viser's folder message: the app's status texts sit in a folder labelled
    "Diagnostics" that starts collapsed; a "Plots" folder holds the charts of the MiniDelta's
    15 joints (the file's joint count)."""
    from cinegen_app.scene.app import App, Source

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = App(server, [Source("minidelta.raff", MINIDELTA, load_raff(MINIDELTA))], rate=500, watch=False)
    try:
        with Client.connect(f"http://127.0.0.1:{server.get_port()}") as cl:
            cl.wait_for_scene()
            comps = polling.wait_until(lambda: [g for g in cl.gui_components() if g.kind == "uplot"] and
                                       cl.gui_components(), 10, "charts")
            folders = {g.label: g for g in comps if g.kind == "folder"}
            assert folders["Diagnostics"].props.get("expand_by_default") is False
            assert folders["Plots"].props.get("expand_by_default", True) is True
            diag = folders["Diagnostics"].uuid
            inside = [g for g in comps if g.container_uuid == diag and g.kind == "markdown"]
            assert len(inside) >= 2  # solver status and the rejected-poses line
            joints = next(g for g in comps if g.kind == "uplot" and g.props.get("title") == CHART_TITLES["joints"])
            assert joints.container_uuid == folders["Plots"].uuid
            value_series = [s for s in joints.props["series"][1:] if not str(s.get("label")).endswith(" limit")]
            assert len(value_series) == len(app.robots[0].joints) == 15
    finally:
        app.close()
        server.stop()
