"""Drive a running app from a script: start `cinegen serve`, drag a gizmo, read where the link went.

`cinegen_app.testing.ServerProcess` runs `cinegen serve robots/panda.raff` in the background on
127.0.0.1 (a free port) and waits until it serves a robot; `cinegen_app.client.Client` then
speaks viser's websocket protocol as a browser would (docs/client.md): it reads the flange's
pose, drags the flange gizmo 50 mm along +y, waits for the solver to move the link there, and
the server is stopped with Ctrl-C (SIGINT). No browser is needed; while it runs you could open
the printed URL to watch.

Run from the repository root:

    .venv/bin/python examples/02_drive_a_running_app.py
"""

from __future__ import annotations

import numpy as np

from cinegen_app.client import Client
from cinegen_app.rotations import matrix_to_rotvec
from cinegen_app.testing import ServerProcess

OFFSET_M = np.array([0.0, 0.05, 0.0])  # the drag: 50 mm along the world's +y


def mm(v) -> str:
    return "[" + ", ".join(f"{x * 1000.0:.3f}" for x in v) + "] mm"


def main() -> None:
    with ServerProcess(["robots/panda.raff"]) as server:
        print(f"cinegen serve running at {server.url}")
        with Client.connect(server.url) as client:
            client.wait_for_scene()
            robot = client.robots()[0]
            gizmo_id = client.gizmos(robot)[0]
            gizmo = f"/robots/{robot}/gizmos/{gizmo_id}"
            link = f"/robots/{robot}/links/{gizmo_id}"  # the link the gizmo drives
            print(f"robot {robot}: links {client.links(robot)}, gizmos {client.gizmos(robot)}")

            start_pose = client.pose(link)
            start = start_pose[:3, 3].copy()
            # Scene poses are in the world frame: the robot's base frame moved by its placement
            # (robots lifted onto the grid, side by side; docs/scene.md).
            placement = client.pose(f"/robots/{robot}")
            in_base = (np.linalg.inv(placement) @ start_pose)[:3, 3]
            print(f"link {gizmo_id} at {mm(start)} in the world, {mm(in_base)} in the robot's base frame "
                  f"(placement {mm(placement[:3, 3])})")

            # 25 gizmo updates 10 ms apart, as a browser sends them during a mouse drag
            # (3-vectors: the gizmo keeps its orientation, so the flange's is held).
            from_ = client.pose(gizmo)[:3, 3].copy()
            path = [from_ + OFFSET_M * (k / 25) for k in range(1, 26)]
            client.drag(gizmo, path, interval=0.01)
            # The engine solves at 500 Hz and publishes the link poses; wait until they show it.
            goal = path[-1]
            client.wait_for(lambda: np.linalg.norm(client.pose(link)[:3, 3] - goal) < 1e-5, timeout=30)

            end_pose = client.pose(link)
            end = end_pose[:3, 3]
            turned = np.degrees(np.linalg.norm(matrix_to_rotvec(start_pose[:3, :3].T @ end_pose[:3, :3])))
            print(f"dragged the gizmo by {mm(OFFSET_M)}")
            print(f"link {gizmo_id} now at {mm(end)}: moved by {mm(end - start)}, turned by {turned:.4f} deg")
        status = server.stop()  # Ctrl-C (SIGINT), as in a terminal; leaving the block does it too
    print(f"server stopped, exit status {status}")


if __name__ == "__main__":
    main()
