"""Who may act in a shared session: tokens, operator/viewer roles, the one operator in control, the gate.

Pure policy, no viser: `Roles.verdict(client_id, action)` decides for every message a browser
sends; `roles_gui` wires it to a viser server (see docs/sharing.md).

- Roles: a client whose websocket URL carried `?token=<operator token>` is an **operator**,
  any other a **viewer** (sees everything, changes nothing). Without a token configured
  (loopback, as before) every client is an operator and no control is needed.
- Control (token configured): one operator at a time holds control; only the holder acts.
  An operator who acts while nobody holds control takes it. Taking control from another
  operator needs that operator idle (no accepted action, no drag in progress) for
  `idle_takeover_s` seconds. A holder who disconnects releases control. Every change of
  holder first calls the `on_controller_change` callbacks (the robot's Stop goes there).
- Flood protection (always on, every role): a token bucket per client per message kind;
  a message over its bucket is dropped (verdict "limited": the caller also stops reading
  that socket for a moment, so the sender is slowed by TCP, at no cost to the others); a
  client sending malformed messages (unknown fields, huge values) spends strikes and is
  disconnected when they run out (verdict "disconnect").
"""

from __future__ import annotations

import hmac
import logging
import re
import secrets
import threading
import time
from dataclasses import dataclass, field
from typing import Callable
from urllib.parse import parse_qs, urlsplit

log = logging.getLogger("cinegen.roles")

OPERATOR = "operator"
VIEWER = "viewer"

#: Labels of the control buttons (contract).
TAKE_LABEL = "Take control"
RELEASE_LABEL = "Release control"

#: Seconds the holder must have been idle before another operator may take control.
IDLE_TAKEOVER_S = 10.0

#: Message kinds and their token buckets (messages per second, burst). A browser sends at most
#: ~60 camera and 20 gizmo messages a second; a headless client driving a drag may send more.
RATES: dict[str, tuple[float, float]] = {
    "camera": (120.0, 240.0),
    "reply": (50.0, 100.0),  # answers to server requests (render, local storage)
    "gizmo": (1000.0, 2000.0),
    "click": (50.0, 100.0),
    "gui": (200.0, 400.0),
    "upload": (400.0, 800.0),
    "share": (1.0, 3.0),
    "other": (50.0, 100.0),
}
#: Actions (finer than the kinds) and the kind whose bucket they use.
ACTION_KIND = {
    "camera": "camera", "reply": "reply",
    "gizmo": "gizmo", "gizmo_start": "gizmo", "gizmo_end": "gizmo",
    "click": "click",
    "slider": "gui", "button": "gui", "dropdown": "gui", "checkbox": "gui", "gui": "gui",
    "reload": "gui", "control": "gui",
    "upload": "upload", "share": "share", "other": "other",
}
#: Actions anybody may do (their own view, answers to the server).
FREE_ACTIONS = {"camera", "reply"}
#: Abuse budget: each malformed message spends MALFORMED_COST strikes; strikes refill at
#: STRIKE_RATE per second up to STRIKE_BURST; a client with none left is disconnected.
STRIKE_RATE = 10.0
STRIKE_BURST = 2000.0
MALFORMED_COST = 100.0  # 20 malformed messages in a row: disconnected

_TOKEN_RE = re.compile(r"^[A-Za-z0-9._~-]{8,256}$")
_NAME_RE = re.compile(r"[^\w .@-]+")
PALETTE = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#9a6324")


def new_token() -> str:
    """A random operator token (URL-safe, 32 characters)."""
    return secrets.token_urlsafe(24)


def check_token(token: str, where: str = "--token") -> str:
    """The token itself, or ValueError naming `where` and what is wrong (it goes into URLs)."""
    if not isinstance(token, str) or not _TOKEN_RE.match(token):
        raise ValueError(f"{where}: a token is 8 to 256 characters from A-Z a-z 0-9 . _ ~ -")
    return token


def redact(token: str | None) -> str:
    """What logs may show of a token: its first 4 characters."""
    return "(none)" if not token else f"{token[:4]}…"


def query_of(path: str) -> dict[str, str]:
    """The query parameters (first value each) of a websocket request path like '/?token=T'."""
    try:
        q = parse_qs(urlsplit(path or "/").query, keep_blank_values=True)
    except ValueError:
        return {}
    return {k: v[0] for k, v in q.items() if v}


def display_name(raw: str | None, client_id: int) -> str:
    """A short printable name from the URL's `name=` (or "client <id>")."""
    s = _NAME_RE.sub("", raw or "").strip()[:32]
    return s or f"client {client_id}"


def is_loopback(host: str) -> bool:
    import ipaddress
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def resolve_token(host: str, token: str | None, share: bool = False) -> str | None:
    """The operator token in force: the given one (checked), a new one for a non-loopback
    host, else None (an open loopback session). `share` without a token: ValueError."""
    if token is not None:
        return check_token(token)
    if not is_loopback(host):
        return new_token()
    if share:
        raise ValueError("--share publishes the session through a public relay: it needs --token "
                         "(or a non-loopback --host, which generates one)")
    return None


def operator_url(page_url: str, token: str) -> str:
    """The page URL whose websocket carries the token (viser's page connects its websocket to
    the `websocket` query parameter when there is one, else to the page's own address
    without the query)."""
    base = page_url.rstrip("/")
    ws = "wss" + base[5:] if base.startswith("https") else "ws" + base[4:]
    return f"{base}/?websocket={ws}/?token={token}"


def print_urls(page_url: str, token: str | None, out=None) -> None:
    """Print the operator URL (with the token) and the viewer URL; logs get only a prefix."""
    import sys
    out = out or sys.stdout
    if token is None:
        return
    print(f"operator URL (keep it secret): {operator_url(page_url, token)}", file=out, flush=True)
    print(f"viewer URL: {page_url}", file=out, flush=True)
    log.info("roles on: operator token %s", redact(token))


class TokenBucket:
    """`rate` tokens a second up to `burst`; `take()` spends one (False when empty)."""

    __slots__ = ("rate", "burst", "tokens", "last")

    def __init__(self, rate: float, burst: float, now: float):
        self.rate, self.burst, self.tokens, self.last = float(rate), float(burst), float(burst), now

    def take(self, now: float, cost: float = 1.0) -> bool:
        self.tokens = min(self.burst, self.tokens + (now - self.last) * self.rate)
        self.last = now
        if self.tokens >= cost:
            self.tokens -= cost
            return True
        return False


@dataclass
class Member:
    """One connected client as the roles see it."""

    client_id: int
    role: str
    name: str
    color: str
    buckets: dict = field(default_factory=dict)
    strikes: TokenBucket | None = None
    ignored: dict = field(default_factory=dict)  # action -> count (not allowed by role/control)
    dropped: dict = field(default_factory=dict)  # kind -> count (over the rate)
    malformed: int = 0
    last_action: float = -1e18
    dragging: int = 0
    doomed: bool = False  # to be disconnected


@dataclass(frozen=True)
class Holder:
    client_id: int
    name: str
    color: str


class Roles:
    """Roles of the connected clients, the one operator in control, and the per-message gate.

    `token=None`: open session (every client an operator, no control needed), only the flood
    protection applies. Thread-safe (the gate runs in viser's event loop, buttons in threads)."""

    def __init__(self, token: str | None = None, idle_takeover_s: float = IDLE_TAKEOVER_S,
                 clock: Callable[[], float] = time.monotonic, share: bool = False):
        self.token = check_token(token) if token is not None else None
        self.idle_takeover_s = float(idle_takeover_s)
        self.clock = clock
        self.share = bool(share)
        self.members: dict[int, Member] = {}
        self.holder: Holder | None = None
        self._callbacks: list[Callable[[Holder | None, Holder | None], None]] = []
        self._listeners: list[Callable[[], None]] = []
        self._lock = threading.RLock()
        self._log_times: dict[tuple[int, str], float] = {}

    @property
    def enabled(self) -> bool:
        """Roles and control apply (a token is configured)."""
        return self.token is not None

    # -- membership ---------------------------------------------------------------------------
    def role_for(self, path: str | None) -> str:
        """The role a websocket request path ('/?token=...') gives."""
        if self.token is None:
            return OPERATOR
        given = query_of(path or "/").get("token", "")
        ok = hmac.compare_digest(given.encode("utf-8", "replace"), self.token.encode())
        return OPERATOR if ok else VIEWER

    def join(self, client_id: int, path: str | None = None) -> Member:
        """Register a client from its websocket request path (idempotent)."""
        with self._lock:
            m = self.members.get(client_id)
            if m is not None:
                return m
            role = self.role_for(path)
            now = self.clock()
            m = Member(client_id, role, display_name(query_of(path or "/").get("name"), client_id),
                       PALETTE[client_id % len(PALETTE)], strikes=TokenBucket(STRIKE_RATE, STRIKE_BURST, now))
            self.members[client_id] = m
        log.info("client %s joined as %s (%s)", client_id, role, m.name)
        self._changed()
        return m

    def leave(self, client_id: int) -> None:
        """A client disconnected: forget it; a holder releases control."""
        with self._lock:
            m = self.members.pop(client_id, None)
            holding = self.holder is not None and self.holder.client_id == client_id
        if holding:
            self._set_holder(None, why=f"client {client_id} left")
        if m is not None:
            n = sum(m.ignored.values())
            if n or m.dropped or m.malformed:
                log.info("client %s left: %d ignored, %d dropped (rate), %d malformed", client_id, n,
                         sum(m.dropped.values()), m.malformed)
            self._changed()

    def role(self, client_id: int) -> str | None:
        m = self.members.get(client_id)
        return None if m is None else m.role

    def member(self, client_id: int) -> Member | None:
        return self.members.get(client_id)

    # -- control ------------------------------------------------------------------------------
    def on_controller_change(self, fn: Callable[[Holder | None, Holder | None], None]) -> None:
        """Call `fn(old, new)` before every change of holder (the old holder still holds
        control while it runs: the robot integration stops the robot here)."""
        self._callbacks.append(fn)

    def set_robot_stop(self, stop: Callable[[], None], commands_enabled: Callable[[], bool]) -> None:
        """While `commands_enabled()`, a change of controller first calls `stop()`."""
        def _(old, new) -> None:
            if commands_enabled():
                log.info("controller change: stopping the robot first")
                stop()
        self.on_controller_change(_)

    def on_change(self, fn: Callable[[], None]) -> None:
        """Call `fn()` after membership or control changed (GUI refresh)."""
        self._listeners.append(fn)

    def idle_for(self, client_id: int) -> float:
        """Seconds since the client's last accepted action (0 while it drags)."""
        m = self.members.get(client_id)
        if m is None:
            return float("inf")
        if m.dragging > 0:
            return 0.0
        return max(0.0, self.clock() - m.last_action)

    def take_control(self, client_id: int) -> tuple[bool, str]:
        """An operator asks for control: (granted, message for that operator)."""
        with self._lock:
            m = self.members.get(client_id)
            if not self.enabled:
                return True, "no control needed in this session"
            if m is None or m.role != OPERATOR:
                self._ignore(client_id, "control")
                return False, "view only: open the operator URL to take control"
            h = self.holder
            if h is not None and h.client_id == client_id:
                return True, "you are in control"
            if h is not None:
                idle = self.idle_for(h.client_id)
                if idle < self.idle_takeover_s:
                    return False, (f"{h.name} is in control (active {idle:.0f} s ago); control can be "
                                   f"taken after {self.idle_takeover_s:g} s without action")
            new = Holder(client_id, m.name, m.color)
        self._set_holder(new, why=f"{m.name} took control")
        return True, "you are in control"

    def release_control(self, client_id: int) -> bool:
        """The holder gives control back (others: nothing happens, False)."""
        with self._lock:
            if self.holder is None or self.holder.client_id != client_id:
                return False
        self._set_holder(None, why=f"client {client_id} released control")
        return True

    def _set_holder(self, new: Holder | None, why: str) -> None:
        with self._lock:
            old = self.holder
            if old == new:
                return
            for fn in list(self._callbacks):  # before the change: the old holder still holds it
                try:
                    fn(old, new)
                except Exception:
                    log.exception("controller-change callback")
            self.holder = new
        log.info("control: %s (now %s)", why, "nobody" if new is None else f"{new.name}, client {new.client_id}")
        self._changed()

    def _changed(self) -> None:
        for fn in list(self._listeners):
            try:
                fn()
            except Exception:
                log.exception("roles listener")

    # -- the gate -----------------------------------------------------------------------------
    def allowed(self, client_id: int, action: str) -> bool:
        """May this client do this action now? (Spends rate tokens, counts and logs refusals.)"""
        return self.verdict(client_id, action) == "ok"

    def verdict(self, client_id: int, action: str) -> str:
        """"ok", "ignored" (role or control), "limited" (over the rate: dropped) or
        "disconnect" (sustained abuse: the caller closes the connection)."""
        kind = ACTION_KIND.get(action, "other")
        now = self.clock()
        with self._lock:
            m = self.members.get(client_id)
            if m is None:  # not registered (a message before the connect hook): as a viewer
                m = self.join(client_id, None) if self.token is None else self._stranger(client_id)
            if m.doomed:
                return "disconnect"
            b = m.buckets.get(kind)
            if b is None:
                rate, burst = RATES[kind]
                b = m.buckets[kind] = TokenBucket(rate, burst, now)
            if not b.take(now):
                # over the rate: dropped, and the caller slows the client's socket down (reading
                # paused: TCP makes the sender wait); a rate alone never disconnects (a test
                # client's burst of drag updates is legitimate)
                m.dropped[kind] = m.dropped.get(kind, 0) + 1
                self._log_limited(m, f"dropped {kind} messages over the rate ({m.dropped[kind]} so far)")
                return "limited"
            if action in FREE_ACTIONS:
                return "ok"
            if action == "share":
                if self.share and m.role == OPERATOR:
                    return "ok"
                return self._ignore(client_id, action)
            if m.role != OPERATOR:
                return self._ignore(client_id, action)
            if action == "control" or not self.enabled:
                self._touch(m, action, now)
                return "ok"
            h = self.holder
            if h is None:
                pass  # nobody in control: this operator takes it (below, outside the lock)
            elif h.client_id != client_id:
                return self._ignore(client_id, action)
            else:
                self._touch(m, action, now)
                return "ok"
        self._set_holder(Holder(client_id, m.name, m.color), why=f"{m.name} acted while nobody was in control")
        with self._lock:
            if self.holder is None or self.holder.client_id != client_id:
                return self._ignore(client_id, action)
            self._touch(m, action, now)
        return "ok"

    def malformed(self, client_id: int, what: str) -> str:
        """A message that cannot be right (unknown field, huge value): dropped and counted;
        returns "limited" or "disconnect"."""
        with self._lock:
            m = self.members.get(client_id) or self._stranger(client_id)
            m.malformed += 1
            if m.doomed or not m.strikes.take(self.clock(), MALFORMED_COST):
                return self._doom(m, f"malformed messages ({what})")
            self._log_limited(m, f"malformed message dropped: {what}")
            return "limited"

    def _stranger(self, client_id: int) -> Member:
        return self.join(client_id, None)

    def _touch(self, m: Member, action: str, now: float) -> None:
        m.last_action = now
        if action == "gizmo_start":
            m.dragging += 1
        elif action == "gizmo_end":
            m.dragging = max(0, m.dragging - 1)

    def _ignore(self, client_id: int, action: str) -> str:
        m = self.members.get(client_id)
        if m is not None:
            m.ignored[action] = m.ignored.get(action, 0) + 1
            n = m.ignored[action]
            why = "view only" if m.role != OPERATOR else (
                "share is off" if action == "share" else
                f"{self.holder.name} is in control" if self.holder else "not in control")
            self._log_limited(m, f"ignored {action} ({why}; {n} so far)", level=logging.INFO)
        return "ignored"

    def _doom(self, m: Member, why: str) -> str:
        if not m.doomed:
            m.doomed = True
            log.warning("client %s (%s) disconnected: %s", m.client_id, m.role, why)
        return "disconnect"

    def _log_limited(self, m: Member, text: str, level: int = logging.WARNING) -> None:
        """Log at most once a second per client and message (a flood must not flood the log)."""
        key = (m.client_id, text.split(" (")[0].split(";")[0])
        now = self.clock()
        if now - self._log_times.get(key, -1e18) >= 1.0:
            self._log_times[key] = now
            log.log(level, "client %s (%s): %s", m.client_id, m.role, text)

    # -- figures ------------------------------------------------------------------------------
    def counts(self) -> dict[int, dict]:
        """Per client: role, ignored (by action), dropped (by kind), malformed."""
        with self._lock:
            return {cid: {"role": m.role, "ignored": dict(m.ignored), "dropped": dict(m.dropped),
                          "malformed": m.malformed} for cid, m in self.members.items()}
