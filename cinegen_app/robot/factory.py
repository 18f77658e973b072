"""Build a driver and a robot link from `cinegen serve` style options."""

from __future__ import annotations

from .drivers.base import Driver
from .limits import JointLimits
from .link import RobotLink

__all__ = ["make_driver", "make_link", "DRIVERS", "add_driver_arguments", "add_shaping_arguments"]

DRIVERS = ("sim", "zenoh")


def add_driver_arguments(parser) -> None:
    """The robot-link flags of `cinegen serve`: --driver, --latency, --zenoh-*, --command-rate."""
    parser.add_argument("--driver", choices=DRIVERS, default=None,
                        help="stream the commanded robot to a robot (default: none)")
    parser.add_argument("--latency", type=float, default=0.1, help="sim driver one-way latency, s (default 0.1)")
    parser.add_argument("--zenoh-connect", nargs="+", default=[], metavar="ENDPOINT",
                        help="zenoh endpoints to connect to, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--zenoh-listen", nargs="+", default=[], metavar="ENDPOINT",
                        help="zenoh endpoints to listen on")
    parser.add_argument("--zenoh-format", choices=("json", "ros2"), default="json",
                        help="payload: JSON (default) or CDR sensor_msgs/msg/JointState")
    parser.add_argument("--zenoh-scouting", action="store_true", help="enable zenoh multicast scouting")
    parser.add_argument("--command-rate", type=float, default=100.0, help="command stream rate, Hz (default 100)")
    add_shaping_arguments(parser, "sim driver ")


def _fraction(text: str) -> float:
    import argparse
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0 <= v < 1:
        raise argparse.ArgumentTypeError(f"{text} is not a fraction in [0, 1)")
    return v


def _seconds(text: str) -> float:
    import argparse
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"{text} must be >= 0 s")
    return v


def add_shaping_arguments(parser, what: str = "") -> None:
    """--jitter, --loss (the simulated link) and --thermal-time (the simulated joints)."""
    parser.add_argument("--jitter", type=_seconds, default=0.0, metavar="S",
                        help=f"{what}latency jitter, s: each message's delay is latency ± S/2 (default 0)")
    parser.add_argument("--loss", type=_fraction, default=0.0, metavar="P",
                        help=f"{what}fraction of messages dropped, both directions (default 0)")
    parser.add_argument("--thermal-time", type=float, default=30.0, metavar="S",
                        help=f"{what}joint heating / cooling time constant, s (default 30)")


def make_driver(args, robot_name: str, limits: JointLimits, initial=None, gravity=None) -> Driver | None:
    """The driver `args.driver` names (None when no driver). `args` needs the attributes of
    `add_driver_arguments`; missing ones take their defaults. `initial`: SI q of the sim robot;
    `gravity`: its static joint load (`sim_model.gravity_load`), None: none."""
    kind = getattr(args, "driver", None)
    rate = float(getattr(args, "command_rate", 100.0))
    if kind is None:
        return None
    if kind == "sim":
        from .drivers.sim import SimDriver
        return SimDriver(limits, latency=float(getattr(args, "latency", 0.1)), rate=rate, initial=initial,
                         jitter=float(getattr(args, "jitter", 0.0)), loss=float(getattr(args, "loss", 0.0)),
                         thermal_time=float(getattr(args, "thermal_time", 30.0)),
                         gravity=gravity)
    if kind == "zenoh":
        import numpy as np

        from .drivers.zenoh_driver import ZenohDriver
        return ZenohDriver(robot_name, limits.names, limits.lower, limits.upper,
                           connect=getattr(args, "zenoh_connect", []) or [],
                           listen=getattr(args, "zenoh_listen", []) or [],
                           format=getattr(args, "zenoh_format", "json"),
                           scouting=bool(getattr(args, "zenoh_scouting", False)),
                           tolerance=np.where(limits.revolute, np.radians(1.0), 0.001))
    raise ValueError(f"unknown driver {kind!r} (choose from {DRIVERS})")


def make_link(args, robot_name: str, limits: JointLimits, initial=None, gravity=None,
              **link_kwargs) -> RobotLink | None:
    """`make_driver` wrapped in a RobotLink at `args.command_rate` (not started), or None."""
    driver = make_driver(args, robot_name, limits, initial, gravity)
    if driver is None:
        return None
    return RobotLink(driver, limits, command_rate=float(getattr(args, "command_rate", 100.0)), **link_kwargs)
