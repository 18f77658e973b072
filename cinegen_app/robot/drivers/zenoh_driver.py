"""Zenoh driver: commands out on `cinegen/<robot>/command`, measured states in on `cinegen/<robot>/state`."""

from __future__ import annotations

import json
import socket
import threading
import time
import uuid

import numpy as np

from ..messages import (JointState, MessageError, decode_dynamic, decode_json, decode_ros2, encode_json, encode_ros2,
                        validate)
from .base import Driver

__all__ = ["ZenohDriver", "ZenohLinkError", "zenoh_config", "command_key", "state_key", "commanders_key",
           "dynamic_state_key", "check_endpoint", "FORMATS"]

FORMATS = ("json", "ros2")


class ZenohLinkError(RuntimeError):
    """The Zenoh session cannot be opened (bad endpoint, port busy...)."""


def command_key(robot: str) -> str:
    return f"cinegen/{robot}/command"


def state_key(robot: str) -> str:
    return f"cinegen/{robot}/state"


def dynamic_state_key(robot: str) -> str:
    """`--zenoh-format ros2`: control_msgs/msg/DynamicJointState (temperature, named fields, ack)."""
    return f"cinegen/{robot}/dynamic_state"


#: s a DynamicJointState stays merged into the states that follow it
DYNAMIC_KEPT = 1.0


def commanders_key(robot: str) -> str:
    return f"cinegen/{robot}/commanders"


def check_endpoint(endpoint: str) -> None:
    """Reject an endpoint zenoh would silently keep retrying: `proto/host:port` with a resolvable
    host and a port in 1..65535 (tcp, udp, tls, quic, ws). Written by hand: zenoh only reports
    these for `listen`, a `connect` to them retries forever without an error."""
    proto, sep, addr = endpoint.partition("/")
    if not sep or not proto:
        raise ZenohLinkError(f"endpoint {endpoint!r}: expected PROTOCOL/HOST:PORT, e.g. tcp/127.0.0.1:7447")
    if proto not in ("tcp", "udp", "tls", "quic", "ws"):
        return  # other locators (unixsock-stream/..., serial/...) are left to zenoh
    addr = addr.split("#")[0].split("?")[0]
    host, sep, port = addr.rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise ZenohLinkError(f"endpoint {endpoint!r}: port must be a number in 1..65535")
    host = host.strip("[]")
    try:
        socket.getaddrinfo(host, int(port))
    except (socket.gaierror, UnicodeError) as exc:
        raise ZenohLinkError(f"endpoint {endpoint!r}: cannot resolve host {host!r} ({exc})") from None


def zenoh_config(connect=(), listen=(), scouting: bool = False):
    """A `zenoh.Config`: peer mode, the given endpoints, multicast scouting off unless asked."""
    import zenoh
    conf = zenoh.Config()
    for ep in list(connect) + list(listen):
        check_endpoint(ep)
    try:
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("scouting/multicast/enabled", "true" if scouting else "false")
        if connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
            # retry a lost or not-yet-listening peer quickly (defaults 1 s growing to 4 s)
            conf.insert_json5("connect/retry", '{"period_init_ms": 250, "period_max_ms": 1000, '
                                               '"period_increase_factor": 2}')
        if listen:
            conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    except Exception as exc:
        raise ZenohLinkError(f"bad zenoh configuration (connect {list(connect)}, listen {list(listen)}): {exc}") from None
    return conf


def open_session(connect=(), listen=(), scouting: bool = False):
    """Open a zenoh session or raise ZenohLinkError with the endpoints and zenoh's reason."""
    import zenoh
    conf = zenoh_config(connect, listen, scouting)
    try:
        return zenoh.open(conf)
    except Exception as exc:
        raise ZenohLinkError(f"cannot open the zenoh session (connect {list(connect)}, listen {list(listen)}): "
                             f"{str(exc).split(' at /')[0]}") from None


class ZenohDriver(Driver):
    """Robot link over Eclipse Zenoh (peer-to-peer or through routers)."""

    name = "zenoh"

    def __init__(self, robot: str, names, lower, upper, connect=(), listen=(), format: str = "json",
                 scouting: bool = False, tolerance=None):
        super().__init__()
        if format not in FORMATS:
            raise ValueError(f"format must be one of {FORMATS}, not {format!r}")
        self.robot = robot
        self.names = list(names)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        #: how far outside its limits a measured joint may be before the message is rejected (SI,
        #: scalar or per joint; `make_driver` passes 1 deg for revolute, 1 mm for prismatic joints)
        self.tolerance = np.radians(1.0) if tolerance is None else np.asarray(tolerance, dtype=float)
        self.connect, self.listen = list(connect), list(listen)
        self.format = format
        self.scouting = scouting
        self.id = uuid.uuid4().hex
        self._session = None
        self._pub = self._sub = self._token = self._live = self._dyn = None
        self._dynamic: tuple[float, list, dict, int | None] | None = None  # (arrival, names, series, ack)
        self._seq = 0
        self._others: set[str] = set()
        self._state_lock = threading.Lock()
        self._encode = encode_json if format == "json" else encode_ros2
        self._decode = decode_json if format == "json" else decode_ros2

    def start(self) -> None:
        if self._session is not None:
            return
        self._session = open_session(self.connect, self.listen, self.scouting)
        s = self._session
        self._pub = s.declare_publisher(command_key(self.robot))
        self._sub = s.declare_subscriber(state_key(self.robot), self._on_state)
        if self.format == "ros2":
            self._dyn = s.declare_subscriber(dynamic_state_key(self.robot), self._on_dynamic)
        mine = f"{commanders_key(self.robot)}/{self.id}"
        self._token = s.liveliness().declare_token(mine)
        self._live = s.liveliness().declare_subscriber(f"{commanders_key(self.robot)}/*", self._on_commander,
                                                       history=True)

    def _on_commander(self, sample) -> None:
        key = str(sample.key_expr)
        other = key.rsplit("/", 1)[-1]
        if other == self.id:
            return
        import zenoh
        with self._state_lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._others.add(other)
                kind, detail = "commander", f"another app commands {command_key(self.robot)} (id {other[:8]})"
            else:
                self._others.discard(other)
                kind, detail = "commander gone", f"the other app (id {other[:8]}) left"
        self._event(kind, detail)

    def _on_dynamic(self, sample) -> None:
        try:
            names, series, ack = decode_dynamic(sample.payload.to_bytes())
        except MessageError as exc:
            self._bad(f"{dynamic_state_key(self.robot)}: {exc}")
            return
        except Exception as exc:
            self._bad(f"{dynamic_state_key(self.robot)}: {type(exc).__name__}: {exc}")
            return
        with self._state_lock:
            self._dynamic = (time.time(), names, series, ack)

    def _merge_dynamic(self, st: JointState) -> JointState:
        """The latest DynamicJointState's series into a ROS 2 state (validated with it)."""
        with self._state_lock:
            dyn = self._dynamic
        if dyn is None or time.time() - dyn[0] > DYNAMIC_KEPT:
            return st
        _, names, series, ack = dyn
        if set(names) != set(st.name):
            raise MessageError(f"{dynamic_state_key(self.robot)} joint_names {names} are not the state's {st.name}")
        order = [names.index(x) for x in st.name]
        for k, v in series.items():
            if k == "temperature":
                st.temperature = v[order]
            elif k == "effort":
                if st.effort is None:
                    st.effort = v[order]
            elif k not in ("position", "velocity"):
                st.fields[k] = v[order]
        st.ack = ack
        return st

    def _on_state(self, sample) -> None:
        try:
            st = self._decode(sample.payload.to_bytes())
            if self.format == "ros2":
                st = self._merge_dynamic(st)
            st = validate(st, self.names, self.lower, self.upper, self.tolerance)
        except MessageError as exc:
            self._bad(f"{state_key(self.robot)}: {exc}")
            return
        except Exception as exc:  # never let a message kill zenoh's callback thread
            self._bad(f"{state_key(self.robot)}: {type(exc).__name__}: {exc}")
            return
        st.received = time.time()
        self._set_measured(st)

    def send(self, stamp, names, position, velocity) -> None:
        if self._pub is None:
            raise RuntimeError("ZenohDriver.send before start()")
        self._seq += 1
        self._sent(self._seq, time.time(), position)
        self._pub.put(self._encode(JointState(stamp, list(names), np.asarray(position), np.asarray(velocity),
                                              self._seq)))

    @property
    def other_commanders(self) -> int:
        with self._state_lock:
            return len(self._others)

    def close(self) -> None:
        s, self._session = self._session, None
        if s is None:
            return
        for ent in (self._live, self._token, self._dyn, self._sub, self._pub):
            try:
                ent.undeclare()
            except Exception:
                pass
        self._live = self._token = self._sub = self._pub = self._dyn = None
        s.close()

    def info(self) -> dict:
        return {"keys": [command_key(self.robot), state_key(self.robot)], "format": self.format,
                "other_commanders": self.other_commanders, "connect": self.connect, "listen": self.listen}
