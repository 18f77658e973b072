"""The roles in a viser app: every browser message through the gate, the control buttons, the view-only page.

`Session(server, roles)` (see `install`) must be created right after the `ViserServer`,
before any other GUI, so the control panel comes first and no message slips past the gate.
Nothing in the scene modules needs to call it: the gate sits in front of every viser
handler (GUI, gizmo, click, upload, share), so a refused message changes no server-side
handle either (viser itself would otherwise store a viewer's slider value or gizmo pose
and forward it to the other clients before any callback could refuse it).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import TYPE_CHECKING, Any

from .. import viser_private
from .roles import OPERATOR, RELEASE_LABEL, TAKE_LABEL, VIEWER, Roles

if TYPE_CHECKING:
    import viser

log = logging.getLogger("cinegen.roles")

_ACTION_OF_TYPE = {
    "ViewerCameraMessage": "camera",
    "GetRenderResponseMessage": "reply",
    "LocalStorageGetItemResponseMessage": "reply",
    "TransformControlsDragStartMessage": "gizmo_start",
    "TransformControlsUpdateMessage": "gizmo",
    "TransformControlsDragEndMessage": "gizmo_end",
    "SceneNodeClickMessage": "click",
    "SceneNodeDragMessage": "click",
    "ScenePointerMessage": "click",
    "GuiUpdateMessage": "gui",
    "GuiButtonHoldMessage": "gui",
    "GuiFormSubmitMessage": "gui",
    "GuiFormDirtyMessage": "gui",
    "CommandTriggerMessage": "gui",
    "FileTransferStartUpload": "upload",
    "FileTransferPart": "upload",
    "ShareUrlRequest": "share",
    "ShareUrlDisconnect": "share",
}
_GUI_ACTION = {"GuiButtonHandle": "button", "GuiSliderHandle": "slider", "GuiMultiSliderHandle": "slider",
               "GuiDropdownHandle": "dropdown", "GuiCheckboxHandle": "checkbox"}
MAX_TEXT = 4096  # longest string a GUI value may carry
MAX_ITEMS = 64  # longest list a GUI value may carry
VIEW_ONLY_TEXT = ("**View only.** This page follows the session live; its controls are disabled and the "
                  "server ignores them. Open the operator URL to drive.")
NOTIFY_EVERY_S = 3.0


def small_value(v: Any) -> bool:
    """A value a browser's GUI input can send (no megabyte strings, no deep structures)."""
    if v is None or isinstance(v, (bool, int)):
        return not isinstance(v, int) or abs(v) < 1 << 63
    if isinstance(v, float):
        return True  # NaN / inf: the scene clamps and re-shows its own value
    if isinstance(v, str):
        return len(v) <= MAX_TEXT
    if isinstance(v, (list, tuple)):
        return len(v) <= MAX_ITEMS and all(
            isinstance(x, (bool, int, float, type(None))) or (isinstance(x, str) and len(x) <= MAX_TEXT) for x in v)
    return False


class Session:
    """Roles on one viser server: the gate, the control GUI, the view-only notice."""

    def __init__(self, server: viser.ViserServer, roles: Roles):
        self.server = server
        self.roles = roles
        self.control_uuids: set[str] = set()
        self.status = None
        self._synced: dict[int, set[str]] = {}  # viewer -> input uuids sent disabled
        self._resync: dict[int, list[float]] = {}  # viewer -> times of a full resend
        self._notified: dict[int, float] = {}
        self._gizmo_reset: dict[int, float] = {}
        self._stop = threading.Event()
        self._dirty = threading.Event()
        self.gate = viser_private.Gate(server, self._decide, self._opened, self._closed)
        if roles.enabled:
            self._build_control_gui()
        roles.on_change(self._dirty.set)
        server.on_client_connect(self._on_client)
        self._thread = threading.Thread(target=self._loop, name="cinegen-roles", daemon=True)
        self._thread.start()

    # -- the gate -----------------------------------------------------------------------------
    def classify(self, message) -> tuple[str, str | None]:
        """(action, problem) of a decoded client message; problem: why it is malformed."""
        t = type(message).__name__
        action = _ACTION_OF_TYPE.get(t, "other")
        if action != "gui":
            return action, None
        uuid = getattr(message, "uuid", None)
        if t == "GuiUpdateMessage":
            updates = getattr(message, "updates", None)
            if not isinstance(updates, dict) or set(updates) != {"value"}:
                return action, "a GUI update may only carry a value"
            if not small_value(updates["value"]):
                return action, "GUI value too large"
        if uuid in self.control_uuids:
            return "control", None
        h = viser_private.gui_handle(self.server, uuid) if isinstance(uuid, str) else None
        return (_GUI_ACTION.get(type(h).__name__, "gui") if h is not None else "gui"), None

    def _decide(self, client_id: int, message) -> str:
        action, problem = self.classify(message)
        if problem is not None:
            v = self.roles.malformed(client_id, f"{type(message).__name__}: {problem}")
            return "close:malformed messages" if v == "disconnect" else "drop"
        v = self.roles.verdict(client_id, action)
        if v == "ok":
            return "ok"
        if v == "disconnect":
            return "close:malformed messages"
        if v == "limited":
            return "slow"
        if v == "ignored":
            try:
                self._undo_locally(client_id, action, message)
            except Exception:
                log.debug("undo for client %s", client_id, exc_info=True)
        return "drop"

    def _undo_locally(self, client_id: int, action: str, message) -> None:
        """Show the refused client the server's gizmo pose again (its page moved the gizmo: the
        server does not echo a client's own drag)."""
        now = time.monotonic()
        if action in ("gizmo", "gizmo_end"):
            if action == "gizmo" and now - self._gizmo_reset.get(client_id, -1e9) < 0.2:
                return
            self._gizmo_reset[client_id] = now
            h = viser_private.gizmo_handle(self.server, message.name)
            if h is not None:
                for m in viser_private.gizmo_pose_messages(message.name, h.position, h.wxyz):
                    self.gate.send(client_id, m)
        # (no such undo for GUI values: a viewer's inputs are disabled in its page, and a
        # per-client value could arrive after a newer broadcast one and stay stale)
        m = self.roles.member(client_id)
        if m is not None and m.role == OPERATOR and action not in ("share",) and \
                now - self._notified.get(client_id, -1e9) >= NOTIFY_EVERY_S:
            self._notified[client_id] = now
            h = self.roles.holder
            self._notify(client_id, "Not in control",
                         f"{h.name} is in control. Press “{TAKE_LABEL}” to drive." if h else
                         f"Press “{TAKE_LABEL}” to drive.")

    def _notify(self, client_id: int, title: str, body: str) -> None:
        c = self.server.get_clients().get(client_id)
        if c is not None:
            threading.Thread(target=c.add_notification, args=(title, body),
                             kwargs={"auto_close_seconds": 4.0}, daemon=True).start()

    def _opened(self, client_id: int, path: str | None) -> None:
        self.roles.join(client_id, path)
        if self.roles.role(client_id) == VIEWER:
            self._synced[client_id] = set()
            t = time.monotonic()
            self._resync[client_id] = [t + 0.5, t + 2.0, t + 5.0]
            self._dirty.set()

    def _closed(self, client_id: int) -> None:
        self._synced.pop(client_id, None)
        self._resync.pop(client_id, None)
        self._notified.pop(client_id, None)
        self._gizmo_reset.pop(client_id, None)
        self.roles.leave(client_id)

    # -- pages ----------------------------------------------------------------------------------
    def _on_client(self, client) -> None:
        """A browser is up (first camera message): a viewer gets the view-only notice."""
        if self.roles.role(client.client_id) == VIEWER:
            client.gui.add_markdown(VIEW_ONLY_TEXT, order=-1e9)
            self._resync.setdefault(client.client_id, []).append(time.monotonic() + 0.2)
            self._dirty.set()

    def _build_control_gui(self) -> None:
        g = self.server.gui
        self.status = g.add_html(self._status_html())
        take = g.add_button(TAKE_LABEL, hint="drive the session (the operator in control must be idle "
                                            f"for {self.roles.idle_takeover_s:g} s)")
        release = g.add_button(RELEASE_LABEL, hint="let another operator drive")
        self.control_uuids = {viser_private.handle_uuid(take), viser_private.handle_uuid(release)}

        @take.on_click
        def _(event) -> None:
            ok, text = self.roles.take_control(event.client_id)
            if not ok:
                self._notify(event.client_id, "Control not taken", text)

        @release.on_click
        def _(event) -> None:
            self.roles.release_control(event.client_id)

    def _status_html(self) -> str:
        r = self.roles
        h = r.holder
        roles = [m.role for m in list(r.members.values())]
        who = (f'<span style="display:inline-block;width:0.8em;height:0.8em;border-radius:50%;'
               f'background:{h.color};vertical-align:middle"></span> '
               f'<b style="color:{h.color}">{_html(h.name)}</b> (client {h.client_id})') if h else \
            "<b>nobody</b> (the first operator to act takes control)"
        return (f'<div style="font-size:0.85em;padding:0 0.5em">In control: {who}<br>'
                f'{roles.count(OPERATOR)} operator(s), {roles.count(VIEWER)} viewer(s)</div>')

    def _loop(self) -> None:
        """Refresh the control status; keep the viewers' inputs disabled (new GUI appears on a
        robot change; a disable sent before the page replayed the GUI is lost: resent)."""
        while not self._stop.wait(0.5):
            try:
                if self._dirty.is_set():
                    self._dirty.clear()
                    if self.status is not None:
                        text = self._status_html()
                        if self.status.content != text:
                            self.status.content = text
                self._sync_viewers()
            except Exception:
                log.exception("roles GUI")

    def _sync_viewers(self) -> None:
        if not self._synced:
            return
        inputs = viser_private.input_uuids(self.server)
        now = time.monotonic()
        for cid, sent in list(self._synced.items()):
            due = self._resync.get(cid, [])
            if due and due[0] <= now:
                while due and due[0] <= now:
                    due.pop(0)
                sent.clear()
            for uuid in inputs.keys() - sent:
                self.gate.send(cid, viser_private.gui_disable_message(uuid, True))
                sent.add(uuid)
            sent &= inputs.keys()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


def _html(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def install(server: viser.ViserServer, token: str | None, share: bool = False, idle_takeover_s: float | None = None) -> Session:
    """The roles on `server` (call right after creating it): `token=None` an open session.
    viser's share button (a public relay) is hidden unless `share`; share requests are refused
    by the gate anyway. (A later `configure_theme` call must pass `show_share_button` again.)"""
    kw = {} if idle_takeover_s is None else {"idle_takeover_s": idle_takeover_s}
    server.gui.configure_theme(show_share_button=bool(share))
    return Session(server, Roles(token, share=share, **kw))
