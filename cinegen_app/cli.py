"""`cinegen` command line: serve | check | sensor | fake-device (and more).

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
    s.add_argument("files", nargs="*", help="RAFF files (default: offer the library in robots/)")
    s.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free port)")
    s.add_argument("--rate", type=float, default=500.0, help="solver rate in Hz (default 500)")
    # roles (docs/sharing.md): operator token; --share shows viser's share button
    s.add_argument("--token", default=None, help="operator token (a non-loopback --host generates one)")
    s.add_argument("--share", action="store_true", help="show viser's share button (needs a token)")

    c = sub.add_parser("check", help="validate RAFF files and print their structure")
    c.add_argument("files", nargs="+")

    m = sub.add_parser("sensor", help="live monitor of a serial 6-dof device")
    m.add_argument("port")
    m.add_argument("--device", choices=["spaceball", "magellan"], default="spaceball")
    m.add_argument("--baud", type=int, default=None)

    f = sub.add_parser("fake-device", help="emulate a serial 6-dof device on a pseudo-terminal")
    f.add_argument("device", choices=["spaceball", "magellan"])
    f.add_argument("--link", default=None, help="also make this path a symlink to the pty")
    f.add_argument("--duration", type=float, default=None, help="seconds to run (default: until Ctrl-C)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "check":
        from .raff.check import main as run
    elif args.command == "serve":
        from .scene.serve import main as run
    elif args.command == "sensor":
        from .sensors.monitor import main as run
    elif args.command == "fake-device":
        from .sensors.fake_device import main as run
    else:  # pragma: no cover - argparse refuses unknown commands
        return 2
    return int(run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
