"""`cinegen serve [FILE ...] [--host H] [--port P] [--rate HZ] [--token T] [--share] [--xacro-arg N:=V] [--package-path DIR]`: the teleoperation app.

- Binds 127.0.0.1 unless --host says otherwise; a non-loopback address needs an operator
  token (--token, or one generated): the operator and viewer URLs are printed
  (docs/sharing.md). viser's share button only with --share (which needs a token).
- A busy port is an error ("port N is busy"); viser would silently take the next one.
  --port 0 picks a free port. The URL is printed on stdout.
- FILE is a `.raff`, `.urdf` or `.xacro` file (`--xacro-arg name:=value` for xacro; the ROS
  packages of `$(find)` and `package://` through `--package-path DIR`, set by cli.py for every
  command that loads robots, then ROS_PACKAGE_PATH, AMENT_PREFIX_PATH: docs/urdf.md), or a URDF
  library robot name (`panda-urdf`, `talos_full-urdf`: example-robot-data's robot with a gizmo
  on each end; `python -m cinegen_app.urdf.library --list` names them).
- A file with errors: the error (file:line:column) on stderr, exit status 2.
- No file: the library in robots/ (and the installed URDF robots by group, "panda (URDF)" ...,
  each read when chosen) is offered in the "Robot" dropdown.
- Ctrl-C (SIGINT) or SIGTERM: threads joined, sensors closed, exit status 0.
- `--record DIR [--record-format json|ros2]`: records the session from start to exit (the
  recording is finished cleanly on Ctrl-C / SIGTERM); a directory that cannot be written is
  an error (exit status 2). Without it the GUI's Record checkbox records into `recordings/`.
- The solver kernels are compiled (or loaded from the user cache) in a background thread from
  the start, shown as "preparing solver…" on stderr and in the page; the engines start, and the
  URL line is printed, once they are ready (preparing.py).
- `--driver sim|zenoh` (robot/factory.py flags): a robot link per robot of the first file,
  started before the app (a Zenoh session that cannot open: the error, exit status 1);
  Ctrl-C is the Stop behaviour: each link decelerates to standstill, then closes.
"""

from __future__ import annotations

import logging
import signal
import socket
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from ..engine.stats import settle_gc
from ..scene.access.roles import is_loopback  # one definition: what counts as a local host

if TYPE_CHECKING:
    from ..scene.reload import Source

log = logging.getLogger("cinegen.serve")

EXIT_BAD_FILE = 2
EXIT_BUSY_PORT = 3
EXIT_LINK = 1


class PortBusy(OSError):
    pass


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


def _assemble(doc) -> None:
    """Compile and assemble every robot (KinematicsError: e.g. a loop that cannot close)."""
    from ..kinematics import Kinematics
    for robot in doc.robots.values():
        Kinematics(robot).home()


def file_source(arg: str, xacro_args: dict[str, str]):
    """The Source of one `cinegen serve` argument: an existing file (`.raff`, `.urdf`, `.xacro`), else
    a URDF library robot name (`panda-urdf`, `ur5-urdf`: loaded with its tool gizmo). Loaded and
    assembled; RaffError / KinematicsError / OSError / KeyError propagate."""
    from ..urdf import library as urdf_library
    from ..scene.reload import Source

    path = Path(arg)
    name = None if path.exists() or not arg.endswith("-urdf") else urdf_library.library_name(arg)
    if name is not None:
        src = Source(label=urdf_library.label(name), path=urdf_library.urdf_path(name), library=name)
    else:
        src = Source(label=path.name, path=path, xacro_args=dict(xacro_args))
    doc = src.parse()
    for w in doc.warnings:
        print(w, file=sys.stderr)
    _assemble(doc)
    return src


def library_sources() -> list:
    """The library: every robot file of robots/ (loaded and assembled now: a file that cannot be
    shown is skipped with a warning on stderr), then the installed URDF robots by group ("panda
    (URDF)"...), listed without loading them: each is read when chosen in the dropdown (the 68
    of example-robot-data take seconds to read; every one is tested to load)."""
    from ..raff.errors import RaffError
    from ..kinematics.tree import KinematicsError
    from ..library import library_files
    from ..urdf import library as urdf_library
    from ..scene.reload import Source

    sources = []
    for src in [Source(label=p.name, path=p) for p in library_files()]:
        try:
            _assemble(src.parse())
        except KinematicsError as exc:
            print(f"warning: skipping {src.path}: {exc}", file=sys.stderr)
            continue
        except (RaffError, OSError) as exc:
            print(f"warning: skipping {exc}", file=sys.stderr)
            continue
        sources.append(src)
    sources += [Source(label=urdf_library.label(n), path=urdf_library.urdf_path(n), library=n)
                for n in urdf_library.installed_by_group()]
    return sources


def _wants_collision(doc) -> bool:
    from ..collision.avoid import declares_shapes
    return any(declares_shapes(r) or r.obstacles for r in doc.robots.values())


def _first_rate(app) -> float | None:
    """The first robot's engine rate (Hz), for the preparation line; None before the app."""
    robots = getattr(app, "robots", None)
    if not robots:
        return None
    try:
        return float(robots[0].engine.stats.rate_hz) or None
    except Exception:
        return None


def _engines_compiled(app) -> bool:
    try:
        return all(r.engine.stats.compiled for r in list(app.robots))
    except Exception:
        return False


def main(args) -> int:
    started = time.perf_counter()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    from ..raff.errors import RaffError
    from ..library import robots_dir
    from ..loading import parse_xacro_args
    from ..kinematics.tree import KinematicsError
    from ..scene.app import App

    host = args.host
    port = int(args.port)
    rate = float(getattr(args, "rate", 500.0))
    if not (rate > 0 and rate < 1e5):
        print(f"cinegen serve: --rate must be a positive number of Hz, got {rate}", file=sys.stderr)
        return EXIT_BAD_FILE
    if not (0 <= port <= 65535):
        print(f"cinegen serve: --port must be 0..65535, got {port}", file=sys.stderr)
        return EXIT_BAD_FILE
    try:
        xacro_args = parse_xacro_args(getattr(args, "xacro_arg", None))
    except ValueError as exc:
        print(f"cinegen serve: {exc}", file=sys.stderr)
        return EXIT_BAD_FILE

    # The kernels compile (or load) in the background while the robots are already drawn and
    # dragged; until then they run as plain Python (kinematics.kernels.plain, docs/engine.md).
    from ..kinematics.kernels import plain
    from ..scene.preparing import Preparation
    app = None
    preparation = Preparation(rate=lambda: _first_rate(app))
    engine_kind = getattr(args, "engine", "process")
    # with the engines in processes of their own, the app itself steps no solver: it loads the
    # solver kernels only when it first solves (a task, a loop to close), ~25 MB less meanwhile
    on_demand = {"collision": lambda: preparation.add("collision")}
    if engine_kind == "process":
        on_demand["solver"] = lambda: (preparation.add("step"), preparation.add("lean"))
    plain.defer(on_demand=on_demand)
    helper = None
    if engine_kind == "process":
        from ..engine.remote import prestart
        # the first robot's engine process imports and prepares meanwhile; a spare for the next
        # robot is kept only where the Robot dropdown offers several (else 120 MB idle)
        prestart(keep=not args.files or len(args.files) > 1)

    # 1. robots: explicit files must all load; the library skips bad files with a warning
    sources: list[Source] = []
    if args.files:
        for f in args.files:
            try:
                sources.append(file_source(f, xacro_args))
            except (RaffError, KinematicsError) as exc:
                print(f"{f}: {exc}" if isinstance(exc, KinematicsError) else str(exc), file=sys.stderr)
                return EXIT_BAD_FILE
            except OSError as exc:
                print(f"{f}: {exc.strerror or exc}", file=sys.stderr)
                return EXIT_BAD_FILE
            except KeyError as exc:
                print(f"{f}: {exc.args[0]}", file=sys.stderr)
                return EXIT_BAD_FILE
    else:
        sources = library_sources()
        if not sources:
            print(f"cinegen serve: no robot file given and none readable in {robots_dir()}", file=sys.stderr)
            return EXIT_BAD_FILE
    # first robot shown: the MiniDelta when the library has it
    for i, s in enumerate(sources):
        if not args.files and s.label == "minidelta.raff":
            sources.insert(0, sources.pop(i))
            break
    # the collision kernels only for robots with collision shapes or obstacles (else on demand)
    from ..engine.prepare import APP_ORDER, PHASES
    first = sources[0].doc  # None for a library URDF robot listed without loading
    wanted = first is not None and _wants_collision(first)
    solver_phases = () if engine_kind == "process" else ("step", "lean")
    gates = {}
    if engine_kind == "process":
        # a helper process compiles the task-priority solve, the analysis, and the one-level
        # solve or the collision kernels when wanted, which the app and the engine process then
        # load (engine.prepare.helper_phases; not started with a warm cache); the app waits for
        # it to take its phases, and compiles none of them itself
        import atexit

        from ..engine.prepare import end_helper, helper_phases, start_helper, wait_held
        helped = helper_phases(wanted)
        helper = start_helper(helped)
        atexit.register(end_helper, helper)
        if helper is not None:
            gates = {p: (lambda: wait_held(helper)) for p in helped}
    preparation.start([p for p in APP_ORDER if (p != "collision" or wanted)
                       and (PHASES[p][1] != "solver" or p in solver_phases)], before=gates)

    # roles (docs/sharing.md): a token makes every client without it a viewer
    from ..scene.access.roles import print_urls, resolve_token
    from ..scene.access.roles_gui import install as install_roles
    try:
        token = resolve_token(host, getattr(args, "token", None), bool(getattr(args, "share", False)))
    except ValueError as exc:
        print(f"cinegen serve: {exc}", file=sys.stderr)
        return EXIT_BAD_FILE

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
    roles = install_roles(server, token, share=bool(getattr(args, "share", False)))

    # A plain flag, polled: a signal handler must not touch threading locks (Event.set() in a
    # handler deadlocks when the signal lands while the main thread holds the Event's lock).
    stop = []

    def on_signal(signum, frame):
        stop.append(signum)

    # Installed for the rest of the process: a second Ctrl-C (or a supervisor's SIGTERM) during
    # the shutdown below must not kill it half-way (threads unjoined, ports open, status -15).
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    record_dir = getattr(args, "record", None)
    try:
        preparation.show_in(server)
        app = App(server, sources, rate=rate, record_dir=record_dir,
                  record_format=getattr(args, "record_format", "json"), record_on_start=bool(record_dir),
                  links=links, deadman_button=deadman_key(getattr(args, "deadman_button", None)),
                  engine=engine_kind)
        if links:  # a change of controller while robot commands are enabled stops the robots first
            roles.roles.set_robot_stop(app.stop_all_robots,
                                       lambda: any(link.enabled for link in links.values()))
        if getattr(args, "task", None):
            from ..tasks.format import TaskError
            try:
                app.panels.task.load(args.task)
            except (TaskError, OSError) as exc:
                print(f"cinegen serve: --task: {exc}", file=sys.stderr)
                return EXIT_BAD_FILE
        if app.record_start_error is not None:
            print(f"cinegen serve: --record: {app.record_start_error}", file=sys.stderr)
            return EXIT_BAD_FILE
        if record_dir:
            print(f"cinegen serve: recording to {app.recording.recorder.status()['path']}", flush=True)
        settle_gc()
        print(f"CINEGEN serving {', '.join(s.label for s in sources)} at {url_of(host, port)}", flush=True)
        print_urls(url_of(host, port), token)
        compiled_said = False
        while not stop:
            time.sleep(0.1)
            if not compiled_said and preparation.ready and _engines_compiled(app):
                compiled_said = True  # the tests' harness waits for this line (testing.py)
                print(f"CINEGEN solver compiled: every engine at full speed "
                      f"({time.perf_counter() - started:.1f} s after start)", flush=True)
        print("cinegen serve: stopping", file=sys.stderr, flush=True)
    finally:
        for link in links.values():  # Stop: decelerate within the limits before anything closes
            try:
                link.stop_and_close()
            except Exception:
                log.exception("robot link shutdown")
        if app is not None:
            app.close()
        if engine_kind == "process":
            from ..engine.remote import close_spares
            close_spares()
        roles.close()
        server.stop()
        # stopped: the process is about to exit, and interpreter shutdown would put the default
        # handlers back (a late signal would then end it with -SIGTERM instead of status 0)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    return 0


def make_links(args, doc) -> dict:
    """A started RobotLink per robot of `doc` ({RAFF name: link}); raises ZenohLinkError."""
    from ..kinematics import Kinematics
    from ..robot import joint_limits, make_link
    links: dict = {}
    try:
        for robot in doc.robots.values():
            kin = Kinematics(robot)
            joints = kin.actuated if robot.loops else None  # a parallel robot: its motors
            limits = joint_limits(robot, kin, joints=joints)
            home = kin.home()
            initial = home if limits.index is None else home[limits.index]
            from ..robot.sim_model import gravity_load
            link = make_link(args, robot.name, limits, initial=initial, gravity=gravity_load(kin, limits.index))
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
