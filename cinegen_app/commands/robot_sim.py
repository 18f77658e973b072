"""`cinegen robot-sim`: a simulated robot on the Zenoh keys, and the template for a real robot side."""

from __future__ import annotations

import signal
import sys
import threading
import time

import numpy as np

from ..robot.drivers.sim import DelayLine, SimulatedRobot
from ..robot.drivers.zenoh_driver import ZenohLinkError, command_key, dynamic_state_key, open_session, state_key
from ..robot.limits import joint_limits
from ..robot.messages import MessageError, decode_json, decode_ros2, encode_dynamic, encode_json, encode_ros2, validate
from ..robot.sim_model import gravity_load


def main(args) -> int:
    from ..kinematics import Kinematics, KinematicsError
    from ..raff.errors import RaffError
    from ..raff.parser import load_raff
    try:
        doc = load_raff(args.file)
    except (OSError, RaffError) as exc:  # RaffError names file:line:column
        print(f"cinegen robot-sim: {exc}", file=sys.stderr)
        return 2
    if not doc.robots:
        print(f"{args.file}: no robot", file=sys.stderr)
        return 2
    name = args.robot or next(iter(doc.robots))
    if name not in doc.robots:
        print(f"{args.file}: no robot {name!r} (robots: {', '.join(doc.robots)})", file=sys.stderr)
        return 2
    try:
        kin = Kinematics(doc.robots[name])
        home = kin.home()
    except KinematicsError as exc:
        print(f"cinegen robot-sim: {args.file}: {exc}", file=sys.stderr)
        return 2
    limits = joint_limits(doc.robots[name], kin)
    if args.initial:
        try:
            values = [float(x) for x in args.initial.split(",")]
        except ValueError:
            print(f"--initial {args.initial!r}: expected comma-separated numbers (deg / mm)", file=sys.stderr)
            return 2
        if len(values) != limits.n:
            print(f"--initial has {len(values)} values, robot {name!r} has {limits.n} joints "
                  f"({', '.join(limits.names)})", file=sys.stderr)
            return 2
        q0 = limits.from_gui(values)
    else:
        q0 = home
    robot = SimulatedRobot(limits, q0, gravity_load(kin, limits.index), args.thermal_time)
    encode, decode = (encode_json, decode_json) if args.zenoh_format == "json" else (encode_ros2, decode_ros2)
    try:
        session = open_session(args.zenoh_connect, args.zenoh_listen, args.zenoh_scouting)
    except ZenohLinkError as exc:
        print(f"cinegen robot-sim: {exc}", file=sys.stderr)
        return 1
    inbox = DelayLine(args.latency, args.jitter, args.loss)
    outbox = DelayLine(args.latency, args.jitter, args.loss)
    bad = {"n": 0, "logged": 0.0}
    tolerance = np.where(limits.revolute, np.radians(1.0), 0.001)  # reject commands this far outside the limits

    def on_command(sample) -> None:  # zenoh's thread: decode, queue behind the latency
        try:
            cmd = validate(decode(sample.payload.to_bytes()), limits.names, limits.lower, limits.upper, tolerance)
            inbox.put(time.time(), cmd)
        except MessageError as exc:
            bad["n"] += 1
            if time.monotonic() - bad["logged"] >= 1.0:
                bad["logged"] = time.monotonic()
                print(f"robot-sim: ignored bad command ({bad['n']} so far): {exc}", file=sys.stderr)

    sub = session.declare_subscriber(command_key(name), on_command)
    pub = session.declare_publisher(state_key(name))
    dyn = session.declare_publisher(dynamic_state_key(name)) if args.zenoh_format == "ros2" else None
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    print(f"robot-sim {name}: {limits.n} joints, latency {args.latency} s (jitter {args.jitter} s, "
          f"loss {args.loss:.0%}), state on {state_key(name)}, "
          f"commands on {command_key(name)}", flush=True)
    period, last = 1.0 / args.rate, time.time()
    t_end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while not done.is_set() and (t_end is None or time.monotonic() < t_end):
            now = time.time()
            for cmd in inbox.take(now):
                robot.command(cmd)
            outbox.put(now, robot.step(now, now - last))
            last = now
            for st in outbox.take(now):
                if dyn is not None:  # ROS 2: temperature and ack on their own DynamicJointState, first
                    dyn.put(encode_dynamic(st))
                pub.put(encode(st))
            done.wait(period)
    except KeyboardInterrupt:
        pass
    finally:
        sub.undeclare()
        pub.undeclare()
        if dyn is not None:
            dyn.undeclare()
        session.close()
    print(f"robot-sim {name}: stopped at {np.round(limits.to_gui(robot.position), 3).tolist()}", flush=True)
    return 0
