"""Stream a joint move to the simulated robot through the robot link and read back its state.

What `cinegen serve --driver sim` does under the GUI, from a script (docs/robot-link.md):
`make_link` builds a `RobotLink` with the in-process simulated robot (50 ms one-way latency
each way, a gravity load for its effort), `enable()` is the "Enable motion" checkbox and
`set_target(q)` the commanded robot. The link's shaper streams commands at 100 Hz within the
joints' velocity and acceleration limits; the simulated robot acknowledges each command it
applies, which gives the round trip. Ends with Stop and a close at standstill.

Run from the repository root:

    .venv/bin/python examples/04_stream_to_the_simulated_robot.py
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

from cinegen_app import Kinematics, load_robot
from cinegen_app.robot import joint_limits, make_link
from cinegen_app.robot.sim_model import gravity_load

MOVE_DEG = np.array([20.0, -10.0, 0.0, 15.0, 0.0, 10.0, -20.0])  # per joint, from home


def wait(predicate, timeout: float, what: str):
    """Poll until predicate() holds; the timeout only bounds a machine that is very slow."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {what}")
        time.sleep(0.01)


def main() -> None:
    robot = load_robot("robots/panda.raff").robots["panda"]
    kin = Kinematics(robot)
    limits = joint_limits(robot, kin)  # names, position, velocity and acceleration limits (SI)
    home = kin.home()
    states = []  # every measured state the link receives
    options = SimpleNamespace(driver="sim", latency=0.05, command_rate=100.0)  # the serve flags
    link = make_link(options, robot.name, limits, initial=home, gravity=gravity_load(kin),
                     on_measured=states.append)
    link.start()
    try:
        wait(lambda: link.link == "ok", 10, "the simulated robot's first state")
        print(f"link {link.link}: measured at home {np.round(limits.to_gui(link.status().measured), 3).tolist()} deg")
        target = home + np.radians(MOVE_DEG)
        link.set_target(target)
        if not link.enable():
            raise SystemExit("the link refused Enable motion")
        print(f"enabled; commanded move (deg): {MOVE_DEG.tolist()}")
        # at the target and at rest (three states in a row: the effort is then the gravity load)
        wait(lambda: len(states) > 3 and np.abs(states[-1].position - target).max() < 1e-4
             and all(np.abs(s.velocity).max() < 1e-9 for s in states[-3:]), 30, "the robot at rest at the target")
        last, st = states[-1], link.status()
        print(f"measured joints (deg): {np.round(limits.to_gui(last.position), 4).tolist()}")
        print(f"target joints (deg):   {np.round(limits.to_gui(target), 4).tolist()}")
        print(f"worst |measured - target|: {np.degrees(np.abs(last.position - target).max()):.2e} deg")
        peak = max(np.max(np.abs(s.velocity) / limits.vmax) for s in states)
        print(f"peak measured speed: {peak:.3f} of the velocity limit")
        print(f"effort at rest (N·m): {np.round(last.effort, 2).tolist()}")
        print(f"commands sent {st.commands_sent}, last ack {last.ack}, "
              f"round trip median {st.latency['median'] * 1000:.1f} ms, p95 {st.latency['p95'] * 1000:.1f} ms")
    finally:
        link.stop_and_close()
    print("events: " + ", ".join(e.kind for e in link.events))


if __name__ == "__main__":
    main()
