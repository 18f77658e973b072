"""Roles: token parsing, the per-client gate, control hand-over and the idle rule, rate limits,
and a guard that the viser private API the gate needs still works (an in-process server)."""

from __future__ import annotations

import io
import time
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest

from cinegen_app.scene.access import roles as R


class Clock:
    """A settable clock: the idle rule and the token buckets without sleeping."""

    def __init__(self, t: float = 1000.0):
        self.t = t

    def __call__(self) -> float:
        return self.t


TOKEN = "s3cret-Token_42"


def make(token=TOKEN, **kw):
    clock = Clock()
    return R.Roles(token, clock=clock, **kw), clock


# ------------------------------------------------------------------ tokens and URLs
def test_token_parsing_and_checks():
    assert R.query_of("/?token=abc&name=Ann") == {"token": "abc", "name": "Ann"}
    assert R.query_of("/") == {}
    assert R.query_of("") == {}
    r, _ = make()
    assert r.role_for(f"/?token={TOKEN}") == R.OPERATOR
    assert r.role_for(f"/?name=x&token={TOKEN}") == R.OPERATOR
    assert r.role_for("/?token=" + TOKEN[:-1]) == R.VIEWER
    assert r.role_for("/?token=" + TOKEN + "x") == R.VIEWER
    assert r.role_for("/") == R.VIEWER
    assert r.role_for(None) == R.VIEWER
    assert R.Roles(None).role_for("/") == R.OPERATOR  # open session
    for bad in ("short", "has space in it", "amp&ersand-xx", "x" * 300, ""):
        with pytest.raises(ValueError, match="--token"):
            R.check_token(bad)
    t = R.new_token()
    assert R.check_token(t) == t and len(t) >= 32 and t != R.new_token()
    assert R.redact(t) == t[:4] + "…" and t[4:] not in R.redact(t)


def test_resolve_token_rules():
    assert R.resolve_token("127.0.0.1", None) is None
    assert R.resolve_token("127.0.0.1", TOKEN) == TOKEN
    generated = R.resolve_token("0.0.0.0", None)
    assert generated is not None and R.check_token(generated)
    assert R.resolve_token("0.0.0.0", None, share=True) is not None  # a generated token counts
    with pytest.raises(ValueError, match="--share"):
        R.resolve_token("127.0.0.1", None, share=True)
    with pytest.raises(ValueError):
        R.resolve_token("::1", "bad token")


def test_operator_url_carries_the_token_in_the_websocket_query():
    url = R.operator_url("http://10.0.0.5:8080/", TOKEN)
    page = urlsplit(url)
    ws = parse_qs(page.query)["websocket"][0]  # what viser's page connects to
    assert ws == f"ws://10.0.0.5:8080/?token={TOKEN}"
    assert R.query_of(urlsplit(ws).path + "?" + urlsplit(ws).query)["token"] == TOKEN
    from cinegen_app.client.wire import ws_url as _ws_url  # the headless client follows the URL as the page does
    assert _ws_url(url) == ws == _ws_url("http://10.0.0.5:8080", token=TOKEN)
    assert R.operator_url("https://site.example/", "abcdefgh").endswith("websocket=wss://site.example/?token=abcdefgh")
    out = io.StringIO()
    R.print_urls("http://10.0.0.5:8080/", TOKEN, out=out)
    text = out.getvalue()
    assert url in text and "viewer URL: http://10.0.0.5:8080/" in text


# ------------------------------------------------------------------ the gate
def test_viewer_is_refused_everything_but_its_camera():
    r, _ = make()
    r.join(1, "/")
    for action in ("gizmo_start", "gizmo", "gizmo_end", "slider", "button", "dropdown", "reload", "click",
                   "upload", "control", "share", "other"):
        assert not r.allowed(1, action), action
    assert r.allowed(1, "camera") and r.allowed(1, "reply")
    c = r.counts()[1]
    assert c["role"] == R.VIEWER and c["ignored"]["gizmo"] == 1 and sum(c["ignored"].values()) == 12
    assert r.holder is None  # a viewer never takes control


def test_open_session_everybody_acts_without_control():
    r, _ = make(token=None)
    r.join(1, "/")
    r.join(2, "/?token=whatever")
    assert r.allowed(1, "gizmo") and r.allowed(2, "gizmo") and r.allowed(1, "slider")
    assert r.holder is None
    assert not r.allowed(1, "share")  # the share relay only with --share


def test_first_operator_to_act_takes_control_and_the_other_is_ignored():
    r, clock = make()
    r.join(1, f"/?token={TOKEN}&name=Ann")
    r.join(2, f"/?token={TOKEN}&name=Bob")
    assert r.allowed(1, "gizmo_start")
    assert r.holder == R.Holder(1, "Ann", R.PALETTE[1])
    for action in ("gizmo", "slider", "button", "click"):
        assert not r.allowed(2, action)
    assert r.counts()[2]["ignored"] == {"gizmo": 1, "slider": 1, "button": 1, "click": 1}
    assert r.allowed(2, "control")  # the control buttons stay usable for operators
    assert r.allowed(1, "gizmo") and r.allowed(1, "gizmo_end")


def test_take_control_needs_the_holder_idle_for_n_seconds():
    r, clock = make(idle_takeover_s=10.0)
    r.join(1, f"/?token={TOKEN}")
    r.join(2, f"/?token={TOKEN}")
    ok, _ = r.take_control(1)
    assert ok and r.holder.client_id == 1
    assert r.allowed(1, "slider")  # last action at t
    clock.t += 9.9
    ok, text = r.take_control(2)
    assert not ok and "10 s" in text and r.holder.client_id == 1
    clock.t += 0.2  # 10.1 s idle
    ok, _ = r.take_control(2)
    assert ok and r.holder.client_id == 2


def test_a_drag_in_progress_is_not_idle():
    r, clock = make(idle_takeover_s=5.0)
    r.join(1, f"/?token={TOKEN}")
    r.join(2, f"/?token={TOKEN}")
    assert r.allowed(1, "gizmo_start")
    clock.t += 60.0  # mouse held still for a minute
    assert not r.take_control(2)[0]
    assert r.allowed(1, "gizmo_end")
    clock.t += 5.1
    assert r.take_control(2)[0]


def test_release_and_leave_give_control_back():
    r, clock = make()
    r.join(1, f"/?token={TOKEN}")
    r.join(2, f"/?token={TOKEN}")
    r.take_control(1)
    assert not r.release_control(2) and r.holder.client_id == 1
    assert r.release_control(1) and r.holder is None
    r.take_control(2)
    r.leave(2)  # closed the page
    assert r.holder is None and 2 not in r.members
    assert r.allowed(1, "gizmo") and r.holder.client_id == 1


def test_controller_change_stops_the_robot_first_while_commands_are_enabled():
    r, clock = make(idle_takeover_s=1.0)
    seen = []
    enabled = [True]
    r.set_robot_stop(lambda: seen.append(("stop", r.holder.client_id if r.holder else None)),
                     lambda: enabled[0])
    r.on_controller_change(lambda old, new: seen.append(("change", old and old.client_id, new and new.client_id)))
    r.join(1, f"/?token={TOKEN}")
    r.join(2, f"/?token={TOKEN}")
    r.take_control(1)
    clock.t += 2.0
    r.take_control(2)
    # the stop ran while the old holder still held control, before the change callbacks saw it
    assert seen == [("stop", None), ("change", None, 1), ("stop", 1), ("change", 1, 2)]
    enabled[0] = False
    seen.clear()
    r.leave(2)
    assert seen == [("change", 2, None)]


# ------------------------------------------------------------------ flood protection
def test_rate_limit_drops_what_is_over_the_bucket():
    r, clock = make()
    r.join(1, "/")
    rate, burst = R.RATES["gizmo"]
    verdicts = [r.verdict(1, "gizmo") for _ in range(int(burst) + 50)]
    assert verdicts[: int(burst)] == ["ignored"] * int(burst)  # within the rate: only the role refuses
    assert set(verdicts[int(burst):]) == {"limited"}
    clock.t += 1.0  # refills `rate` tokens
    assert [r.verdict(1, "gizmo") for _ in range(int(rate) + 1)] == ["ignored"] * int(rate) + ["limited"]
    # 10,000 messages a second for 2 s: about `rate` a second pass, the rest is dropped, and a
    # rate alone never disconnects (the gate slows the socket down instead)
    out = []
    for k in range(20000):
        clock.t += 1e-4
        out.append(r.verdict(1, "gizmo"))
    assert set(out) == {"ignored", "limited"}
    assert abs(out.count("ignored") - 2 * rate) <= 2
    assert r.verdict(1, "camera") == "ok"


def test_a_browser_rate_is_never_limited():
    r, clock = make(token=None)
    r.join(1, "/")
    for _ in range(600):  # 60 camera and 20 gizmo updates a second for 30 s
        for _ in range(3):
            clock.t += 1 / 60
            assert r.verdict(1, "camera") == "ok"
        assert r.verdict(1, "gizmo") == "ok"
    assert r.counts()[1]["dropped"] == {}


def test_malformed_messages_end_in_a_disconnect():
    r, _ = make()
    r.join(1, f"/?token={TOKEN}")
    v = [r.malformed(1, "huge value") for _ in range(30)]
    assert v[0] == "limited" and v[-1] == "disconnect"
    assert r.counts()[1]["malformed"] == 30


def test_small_value():
    from cinegen_app.scene.access.roles_gui import small_value
    assert small_value(1.5) and small_value(True) and small_value("gizmo") and small_value([1.0, 2.0])
    assert small_value(float("nan"))  # the scene clamps it
    assert not small_value("x" * 5000)
    assert not small_value(list(range(100)))
    assert not small_value({"a": 1})
    assert not small_value([[1, 2]])
    assert not small_value(1 << 70)


# ------------------------------------------------------------------ viser private API (in process)
def test_reconnect_back_off_doubles_per_violation_and_is_forgotten():
    """The penalty rule as documented in viser_private.Penalties: 0.5 s after a violation,
    doubling with each one within a minute, at most 16 s; a minute without one forgets it; other
    hosts are not affected."""
    from cinegen_app.scene.viser_private import Penalties

    clock = Clock()
    p = Penalties(clock)
    assert p.delay("10.0.0.1") == 0.0
    p.violation("10.0.0.1")
    assert p.delay("10.0.0.1") == 0.5
    delays = []
    for _ in range(8):
        clock.t += 5.0
        p.violation("10.0.0.1")
        delays.append(p.delay("10.0.0.1"))
    assert delays == [1.0, 2.0, 4.0, 8.0, 16.0, 16.0, 16.0, 16.0]
    assert p.delay("10.0.0.2") == 0.0
    clock.t += 59.0
    assert p.delay("10.0.0.1") == 16.0
    clock.t += 1.0
    assert p.delay("10.0.0.1") == 0.0
    p.violation("10.0.0.1")  # a fresh start
    assert p.delay("10.0.0.1") == 0.5


def test_private_api_still_works():
    """The gate reads each websocket's request path, sits in front of viser's handlers, sends
    to one client and disconnects one: if a viser upgrade moves any of it, this fails."""
    import viser

    from cinegen_app.client import Client, ClientError
    from cinegen_app.scene.access import roles_gui

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        session = roles_gui.install(server, TOKEN)
        slider = server.gui.add_slider("s", min=0.0, max=10.0, step=0.1, initial_value=1.0)
        gizmo = server.scene.add_transform_controls("/g")
        url = f"http://127.0.0.1:{server.get_port()}"
        with Client.connect(url) as viewer, Client.connect(url, token=TOKEN) as op:
            viewer.wait_for_scene()
            op.wait_for_scene()
            roles = {m.role for m in session.roles.members.values()}
            assert roles == {R.OPERATOR, R.VIEWER}
            viewer.set_value("s", 7.0)
            viewer.drag("/g", [np.array([0.3, 0.0, 0.0])])
            op.set_value("s", 3.0)  # a later operator message: the viewer's were handled before it
            op.wait_for(lambda: slider.value == 3.0, 5)
            assert np.allclose(gizmo.position, 0.0)
            viewer.wait_for(lambda: viewer.gui("s").value == 3.0, 5)
            # the viewer's inputs were disabled for it alone; the operator's are not
            viewer.wait_for(lambda: viewer.gui("s").props.get("disabled") is True, 5)
            assert op.gui("s").props.get("disabled") is not True
            assert any("View only" in t for t in viewer.gui_texts())
            # the gizmo the viewer moved in its page was put back for it
            viewer.wait_for(lambda: np.allclose(viewer.pose("/g")[:3, 3], 0.0), 5)
            # a flood is slowed down (its socket is not read for a while): sending takes time,
            # nothing of it lands, the operator is still served
            t0 = time.monotonic()
            for _ in range(10000):
                viewer.send({"type": "TransformControlsUpdateMessage", "name": "/g",
                             "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.0, 0.0, 0.0], "owner": ""})
            sent_in = time.monotonic() - t0
            op.set_value("s", 4.0)  # served at once, while the flood is still being read
            op.wait_for(lambda: slider.value == 4.0, 2)
            vid = next(c for c, v in session.roles.counts().items() if v["role"] == R.VIEWER)
            viewer.wait_for(lambda: session.roles.counts()[vid]["dropped"].get("gizmo", 0) > 1000, 20)
            assert np.allclose(gizmo.position, 0.0)
            assert viewer.connected and op.connected
            print(f"10,000 flood messages sent in {sent_in:.1f} s")
        # malformed messages (a GUI update of another property) end in a disconnect
        with Client.connect(url) as bad:
            with pytest.raises(ClientError):
                for _ in range(100):
                    bad.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"label": "pwned"}})
                bad.wait_for(lambda: False, 5)
            assert bad.close_code == 1008
        with Client.connect(url, token=TOKEN) as op2:
            with pytest.raises(ClientError):
                op2.send({"type": "GuiUpdateMessage", "uuid": "x", "updates": {"value": "x" * 70_000}})
                op2.wait_for(lambda: False, 5)
            assert op2.close_code == 1009  # over the 64 KiB message size limit, even for an operator
        # two violations from this host: its next connection waits the back-off (1 s) before
        # it is served, then works as any other
        gate = session.gate
        deadline = time.monotonic() + 5.0  # (the server sees the close after the client)
        while gate.penalties.delay("127.0.0.1") < 1.0 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert gate.penalties.delay("127.0.0.1") == pytest.approx(1.0)
        t0 = time.monotonic()
        with Client.connect(url, token=TOKEN) as op3:
            op3.wait_for_scene()
            waited = time.monotonic() - t0
            op3.set_value("s", 6.0)
            op3.wait_for(lambda: slider.value == 6.0, 5)
        assert waited >= 0.9
        session.close()
    finally:
        server.stop()
