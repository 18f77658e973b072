"""`cinegen serve [FILE ...] [--host H] [--port P] [--rate HZ]`: the teleoperation app.

- Binds 127.0.0.1 unless --host says otherwise (a warning for a non-loopback address:
  anyone who can reach the port can move the robot).
- A busy port is an error ("port N is busy"); viser would silently take the next one.
  --port 0 picks a free port. The URL is printed on stdout.
- A RAFF file with errors: the error (file:line:column) on stderr, exit status 2.
- No file: the library in robots/ is offered in the "Robot" dropdown.
- Ctrl-C (SIGINT) or SIGTERM: threads joined, sensors closed, exit status 0.
- `--driver sim|zenoh` (robot/factory.py flags): a robot link per robot of the first file,
  started before the app (a Zenoh session that cannot open: the error, exit status 1);
  Ctrl-C is the Stop behaviour: each link decelerates to standstill, then closes.
"""

from __future__ import annotations

import ipaddress
import logging
import signal
import socket
import sys
import time
from pathlib import Path

log = logging.getLogger("cinegen.serve")

EXIT_BAD_FILE = 2
EXIT_BUSY_PORT = 3
EXIT_LINK = 1


class PortBusy(OSError):
    pass


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def reserve_port(host: str, port: int) -> int:
    """Check that (host, port) can be bound (port 0: find a free one); return the port.

    Uses SO_REUSEADDR like the asyncio server viser starts, so a port in TIME_WAIT is not
    reported busy, while one that somebody is listening on is."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    s = socket.socket(family, socket.SOCK_STREAM)
    try:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if port == 0:
                raise
            raise PortBusy(f"port {port} is busy on {host} ({exc.strerror or exc})") from None
        return s.getsockname()[1]
    finally:
        s.close()


def url_of(host: str, port: int) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else ("[::1]" if host == "::" else host)
    if ":" in shown and not shown.startswith("["):
        shown = f"[{shown}]"
    return f"http://{shown}:{port}/"


def main(args) -> int:
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    from .. import RaffError, load_raff
    from ..library import robots_dir
    from ..kinematics.tree import KinematicsError
    from .app import App, Source

    def assemble(doc) -> None:
        """Compile and assemble every robot (KinematicsError: e.g. a loop that cannot close)."""
        from .. import Kinematics
        for robot in doc.robots.values():
            Kinematics(robot).home()

    host = args.host
    port = int(args.port)
    rate = float(getattr(args, "rate", 500.0))
    if not (rate > 0 and rate < 1e5):
        print(f"cinegen serve: --rate must be a positive number of Hz, got {rate}", file=sys.stderr)
        return EXIT_BAD_FILE
    if not (0 <= port <= 65535):
        print(f"cinegen serve: --port must be 0..65535, got {port}", file=sys.stderr)
        return EXIT_BAD_FILE

    # 1. robots: explicit files must all parse; the library skips bad files with a warning
    sources: list[Source] = []
    if args.files:
        for f in args.files:
            path = Path(f)
            try:
                doc = load_raff(path)
                assemble(doc)
            except (RaffError, KinematicsError) as exc:
                print(f"{path}: {exc}" if isinstance(exc, KinematicsError) else str(exc), file=sys.stderr)
                return EXIT_BAD_FILE
            except OSError as exc:
                print(f"{f}: {exc.strerror or exc}", file=sys.stderr)
                return EXIT_BAD_FILE
            sources.append(Source(label=path.name, path=path, doc=doc, mtime=path.stat().st_mtime))
    else:
        lib = robots_dir()
        for path in sorted(lib.glob("*.raff")):
            try:
                doc = load_raff(path)
                assemble(doc)
            except KinematicsError as exc:
                print(f"warning: skipping {path}: {exc}", file=sys.stderr)
                continue
            except (RaffError, OSError) as exc:
                print(f"warning: skipping {exc}", file=sys.stderr)
                continue
            sources.append(Source(label=path.name, path=path, doc=doc, mtime=path.stat().st_mtime))
        if not sources:
            print(f"cinegen serve: no RAFF file given and none readable in {lib}", file=sys.stderr)
            return EXIT_BAD_FILE
    # first robot shown: the MiniDelta when the library has it
    for i, s in enumerate(sources):
        if not args.files and s.label == "minidelta.raff":
            sources.insert(0, sources.pop(i))
            break

    # 2. robot links (none without --driver)
    links: dict = {}
    if getattr(args, "driver", None):
        from ..robot.drivers.zenoh_driver import ZenohLinkError
        try:
            links = make_links(args, sources[0].doc)
        except (ZenohLinkError, ValueError) as exc:
            print(f"cinegen serve: robot link: {exc}", file=sys.stderr)
            return EXIT_LINK

    # 3. the port
    if not is_loopback(host):
        print(f"warning: binding {host}: anyone who can reach this port can move the robot",
              file=sys.stderr)
    try:
        port = reserve_port(host, port)
    except PortBusy as exc:
        close_links(links)
        print(f"cinegen serve: {exc}", file=sys.stderr)
        return EXIT_BUSY_PORT
    except OSError as exc:
        close_links(links)
        print(f"cinegen serve: cannot bind {host}:{port}: {exc}", file=sys.stderr)
        return EXIT_BUSY_PORT

    import viser
    server = viser.ViserServer(host=host, port=port, verbose=False)
    if server.get_port() != port:  # somebody took it between our check and viser's bind
        server.stop()
        close_links(links)
        print(f"cinegen serve: port {port} is busy", file=sys.stderr)
        return EXIT_BUSY_PORT

    # A plain flag, polled: a signal handler must not touch threading locks (Event.set() in a
    # handler deadlocks when the signal lands while the main thread holds the Event's lock).
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    # Installed for the rest of the process: a second Ctrl-C (or a supervisor's SIGTERM) during
    # the shutdown below must not kill it half-way (threads unjoined, ports open, status -15).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    app = None
    try:
        app = App(server, sources, rate=rate, links=links,
                  deadman_button=deadman_key(getattr(args, "deadman_button", None)))
        print(f"CINEGEN serving {', '.join(s.label for s in sources)} at {url_of(host, port)}", flush=True)
        while not stop:
            time.sleep(0.1)
        print("cinegen serve: stopping", file=sys.stderr, flush=True)
    finally:
        for link in links.values():  # Stop: decelerate within the limits before anything closes
            try:
                link.stop_and_close()
            except Exception:
                log.exception("robot link shutdown")
        if app is not None:
            app.close()
        server.stop()
        # stopped: the process is about to exit, and interpreter shutdown would put the default
        # handlers back (a late signal would then end it with -SIGTERM instead of status 0)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    return 0


def make_links(args, doc) -> dict:
    """A started RobotLink per robot of `doc` ({RAFF name: link}); raises ZenohLinkError."""
    from .. import Kinematics
    from ..robot import joint_limits, make_link
    links: dict = {}
    try:
        for robot in doc.robots.values():
            kin = Kinematics(robot)
            joints = kin.actuated if robot.loops else None  # a parallel robot: its motors
            limits = joint_limits(robot, kin, joints=joints)
            home = kin.home()
            initial = home if limits.index is None else home[limits.index]
            link = make_link(args, robot.name, limits, initial=initial)
            link.start()
            links[robot.name] = link
            print(f"robot link {robot.name}: driver {args.driver}, {limits.n} joints "
                  f"({', '.join(limits.names)}), {link.command_rate:g} Hz", flush=True)
    except BaseException:
        close_links(links)
        raise
    return links


def close_links(links: dict) -> None:
    for link in links.values():
        try:
            link.close()
        except Exception:
            log.exception("robot link close")


def deadman_key(value):
    """A device key from the command line: 1..12 as numbers, names ("pick", "*") as they are."""
    if value is None:
        return None
    return int(value) if str(value).strip().isdigit() else str(value)
