"""`cinegen` command line: serve | check | import | export | replay | publish | robot-sim | sensor | fake-device | task.

Each subcommand lives in the module that owns its job; this file only parses
arguments and dispatches, importing lazily so `cinegen check` never loads viser.
"""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cinegen", description="CINEGEN kinematic generator and teleoperation app")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("serve", help="open the teleoperation app in the browser")
    s.add_argument("files", nargs="*", help="robot files (.raff, .urdf, .xacro) or library names like panda-urdf "
                   "(default: offer the library in robots/ and the installed URDF robots)")
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free port)")
    s.add_argument("--rate", type=float, default=500.0, help="solver rate in Hz (default 500)")
    from .engine.types import ENGINE_KINDS
    s.add_argument("--engine", choices=sorted(ENGINE_KINDS), default="process",
                   help="where each robot's solver thread runs: a process of its own (default; its "
                        "deadlines do not wait for the web server) or a thread of the app")
    s.add_argument("--record", default=None, metavar="DIR",
                   help="record the session from start to exit into DIR (one MCAP file)")
    s.add_argument("--record-format", choices=["json", "ros2"], default="json",
                   help="recording format: json (MCAP with JSON channels, default) or ros2 (rosbag2, CDR)")
    from .robot.factory import add_driver_arguments
    add_driver_arguments(s)  # --driver, --latency, --zenoh-*, --command-rate
    s.add_argument("--deadman-button", default=None, metavar="KEY",
                   help="with --driver: motion is enabled only while this key of the 6-dof device is held")
    _xacro_option(s)
    _package_option(s)
    # roles (docs/sharing.md): operator token; --share shows viser's share button
    s.add_argument("--token", default=None, help="operator token (a non-loopback --host generates one)")
    s.add_argument("--share", action="store_true", help="show viser's share button (needs a token)")
    s.add_argument("--task", default=None, metavar="TASK",
                   help="open the app with this task file (*.task.json) loaded in the Task folder")

    c = sub.add_parser("check", help="validate RAFF, URDF or xacro files and print their structure")
    c.add_argument("files", nargs="+")
    _xacro_option(c)
    _package_option(c)

    i = sub.add_parser("import", help="write a URDF or xacro robot as RAFF (meshes referenced)")
    i.add_argument("file", help="ROBOT.urdf or ROBOT.xacro")
    i.add_argument("-o", "--output", default=None, help="RAFF file to write (default: standard output)")
    _xacro_option(i)
    _package_option(i)

    x = sub.add_parser("export", help="write a robot's tree as URDF (loops and sensors are dropped), "
                                      "or a recording (.mcap) as CSV")
    x.add_argument("file", help="ROBOT.raff (or .urdf / .xacro), or FILE.mcap")
    x.add_argument("-o", "--output", default=None, help="URDF file to write (default: standard output)")
    x.add_argument("--csv", default=None, help="FILE.mcap: write the commanded joints to this CSV file")
    x.add_argument("--robot", default=None, help="which robot of the file (default: its only one)")
    _xacro_option(x)
    _package_option(x)

    m = sub.add_parser("sensor", help="live monitor of a serial 6-dof device")
    m.add_argument("port")
    m.add_argument("--device", choices=["spaceball", "magellan"], default="spaceball")
    m.add_argument("--baud", type=int, default=None)

    f = sub.add_parser("fake-device", help="emulate a serial 6-dof device on a pseudo-terminal")
    f.add_argument("device", choices=["spaceball", "magellan"])
    f.add_argument("--link", default=None, help="also make this path a symlink to the pty")
    f.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")

    rs = sub.add_parser("robot-sim", help="simulated robot on the Zenoh robot-link keys")
    rs.add_argument("file", help="RAFF file")
    rs.add_argument("--robot", default=None, help="robot name in the file (default: the first)")
    rs.add_argument("--latency", type=float, default=0.1, help="one-way latency added both ways, s (default 0.1)")
    rs.add_argument("--initial", default=None, help="start pose: comma-separated joint values in deg / mm "
                   "(default: the RAFF home)")
    rs.add_argument("--zenoh-connect", nargs="+", default=[], metavar="ENDPOINT", help="e.g. tcp/127.0.0.1:7447")
    rs.add_argument("--zenoh-listen", nargs="+", default=[], metavar="ENDPOINT", help="e.g. tcp/127.0.0.1:7447")
    rs.add_argument("--zenoh-format", choices=["json", "ros2"], default="json")
    rs.add_argument("--zenoh-scouting", action="store_true", help="enable multicast scouting")
    rs.add_argument("--rate", type=float, default=100.0, help="state rate in Hz (default 100)")
    rs.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    from .robot.factory import add_shaping_arguments
    add_shaping_arguments(rs)  # --jitter, --loss, --thermal-time

    r = sub.add_parser("replay", help="replay a recorded session (.mcap) in the browser")
    r.add_argument("file")
    r.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    r.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free port)")
    from .robot.factory import add_driver_arguments
    add_driver_arguments(r)  # replay onto a robot: --driver sim|zenoh, --latency, --zenoh-*, --command-rate
    _package_option(r)  # the recorded URDF's package:// meshes

    from .commands.task import add_arguments as add_task_arguments
    add_task_arguments(sub)  # task check | run | export

    pub = sub.add_parser("publish", help="write a recorded session as a static web page")
    pub.add_argument("file")
    pub.add_argument("--out", required=True, help="folder to write (index.html, viewer, .viser)")
    return p


def _xacro_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--xacro-arg", action="append", default=[], metavar="NAME:=VALUE",
                   help="argument for xacro files (repeatable)")


def _package_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--package-path", action="append", default=[], metavar="DIR",
                   help="folder of ROS packages, or a package, for $(find PKG) and package://PKG "
                        "(repeatable; searched before ROS_PACKAGE_PATH and AMENT_PREFIX_PATH)")


def _set_package_path(dirs: list[str]) -> None:
    """The `--package-path` folders for every robot file this command loads (a folder that does
    not exist is a warning, as ROS ignores it)."""
    from pathlib import Path

    from .urdf.packages import set_package_path

    for d in dirs:
        if not Path(d).expanduser().is_dir():
            print(f"warning: --package-path {d}: no such folder", file=sys.stderr)
    set_package_path(dirs)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if hasattr(args, "package_path"):  # the commands that load robot files
        _set_package_path(args.package_path)
    if args.command == "check":
        from .commands.check import check_main as run
    elif args.command == "import":
        from .commands.convert import import_main as run
    elif args.command == "export" and args.file.lower().endswith(".mcap"):
        from .commands.convert import export_csv_main as run
    elif args.command == "export":
        from .commands.convert import export_main as run
    elif args.command == "serve":
        from .commands.serve import main as run
    elif args.command == "sensor":
        from .commands.sensor import main as run
    elif args.command == "fake-device":
        from .commands.fake_device import main as run
    elif args.command == "robot-sim":
        from .commands.robot_sim import main as run
    elif args.command == "replay":
        from .commands.replay import main as run
    elif args.command == "publish":
        from .commands.publish import main as run
    elif args.command == "task":
        from .commands.task import main as run
    else:  # pragma: no cover - argparse refuses unknown commands
        return 2
    return int(run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
