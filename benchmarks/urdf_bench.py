"""URDF load time: example-robot-data's Panda and UR5 with their meshes — parsing, display meshes
cold (files read, decimated) and warm (cached), drawing them on a viser server, and `cinegen serve
NAME-urdf` from start to a client's first complete scene; and a generated 50-link chain with one
20,480-triangle STL per link. Then every example-robot-data URDF that loads: parse and display meshes
cold (read, welded, decimated to the budget and checked whole) with the triangles drawn against the
robot's budget. Prints tables, asserts nothing.

    .venv/bin/python benchmarks/urdf_bench.py [--quick] [--library-only]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

ROBOTS = ("panda", "ur5")


def _median(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _nodes(robot):
    return [robot.node(0)] + [robot.node(i) for i in sorted(list(robot.links) + list(robot.frames))]


def _meshes(robot) -> tuple[int, int, int]:
    """(mesh files, display parts, display triangles) of a robot, reading every Visual."""
    from cinegen_app.scene.drawing.robot_view import display_budget
    from cinegen_app.geometry.visuals import node_parts

    files = sum(v.kind == "mesh" for node in _nodes(robot) for v in node.visuals)
    parts = tris = 0
    for node in _nodes(robot):
        ps = node_parts(node, display_budget(files))
        parts += len(ps)
        tris += sum(len(p.mesh.faces) for p in ps)
    return files, parts, tris


def _cold() -> None:
    from cinegen_app.geometry import visuals

    visuals._read_parts.cache_clear()
    visuals._display_parts.cache_clear()


def _draw(robot) -> float:
    """Seconds to build the robot's RobotView (meshes warm) on a fresh viser server."""
    import viser

    from cinegen_app import Kinematics
    from cinegen_app.scene.drawing.robot_view import RobotView

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        kin = Kinematics(robot)
        poses = kin.forward(kin.home())
        t0 = time.perf_counter()
        RobotView(server, robot, "/robots/bench", 0.02).build(poses)
        return time.perf_counter() - t0
    finally:
        server.stop()


def _serve(name: str) -> float:
    """Seconds from starting `cinegen serve NAME-urdf` until a client has its whole scene."""
    from cinegen_app.testing import ServerProcess

    t0 = time.perf_counter()
    srv = ServerProcess([f"{name}-urdf"], startup=300)
    took = time.perf_counter() - t0
    srv.stop()
    return took


def chain50(folder: Path, links: int = 50) -> Path:
    """A URDF chain of `links` revolute joints, each link with its own STL (an icosphere, 20,480 triangles)."""
    import trimesh

    (folder / "meshes").mkdir(parents=True, exist_ok=True)
    parts = ['<robot name="chain50">', '<link name="l0"/>']
    for i in range(1, links + 1):
        mesh = folder / "meshes" / f"l{i}.stl"
        trimesh.creation.icosphere(subdivisions=5, radius=0.02 + 0.0001 * i).export(mesh)
        parts.append(f'<link name="l{i}"><visual><geometry><mesh filename="meshes/l{i}.stl"/></geometry></visual></link>')
        parts.append(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/><child link="l{i}"/>'
                     f'<origin xyz="0 0 0.05" rpy="0 {0.3 * (i % 2)} 0"/><axis xyz="0 {i % 2} {1 - i % 2}"/>'
                     '<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>')
    parts.append("</robot>")
    path = folder / "chain50.urdf"
    path.write_text("\n".join(parts))
    return path


def _chain_row() -> str:
    import tempfile

    from cinegen_app import load_robot

    with tempfile.TemporaryDirectory() as d:
        path = chain50(Path(d))
        t0 = time.perf_counter()
        doc = load_robot(path)
        parse = time.perf_counter() - t0
        robot = next(iter(doc.robots.values()))
        _cold()
        t0 = time.perf_counter()
        files, parts, tris = _meshes(robot)
        cold = time.perf_counter() - t0
        warm = _median(lambda: _meshes(robot), 3)
        draw = _draw(robot)
    return (f"{'chain50':<7} {files:>5} {parts:>5} {tris:>9} {parse * 1e3:>7.1f}ms {cold:>10.2f}s "
            f"{warm * 1e3:>7.1f}ms {draw:>7.2f}s {'-':>8}")


def library_rows() -> list[str]:
    """One row per example-robot-data URDF: load time, mesh files, display triangles and budget, cold
    display meshes (every file read and decimated in this process: the caches cleared before each
    robot), or why it does not load."""
    from cinegen_app import load_robot
    from cinegen_app.scene.drawing.robot_view import display_budget
    from cinegen_app.urdf.library import robots_dir

    root = robots_dir()
    rows = [f"{'URDF':<52} {'parse':>8} {'files':>5} {'triangles':>9} {'budget':>8} {'meshes cold':>11}"]
    total = 0.0
    for path in sorted(root.rglob("*.urdf")):
        rel = str(path.relative_to(root))
        t0 = time.perf_counter()
        try:
            doc = load_robot(path)
        except Exception as exc:
            rows.append(f"{rel:<52} refused: {str(exc).splitlines()[0].split(': ', 1)[-1][:70]}")
            continue
        parse = time.perf_counter() - t0
        _cold()
        t0 = time.perf_counter()
        files = tris = 0
        for robot in doc.robots.values():
            f, _, t = _meshes(robot)
            files, tris = files + f, tris + t
        cold = time.perf_counter() - t0
        total += parse + cold
        budget = display_budget(files) * files if files else 0
        rows.append(f"{rel:<52} {parse * 1e3:>6.0f}ms {files:>5} {tris:>9} {budget:>8} {cold:>10.2f}s")
    rows.append(f"total load (parse + meshes cold) of the robots that load: {total:.1f} s; budget: the per-file "
                "budget times the mesh files (the robot's share of 300,000, at most 20,000 per file)")
    return rows


def run(quick: bool = False) -> str:
    from cinegen_app.urdf.library import INSTALL_HINT, installed, load_library_robot

    have = installed()
    missing = [n for n in ROBOTS if n not in have]
    if missing:
        return f"skipped: {', '.join(missing)} not installed ({INSTALL_HINT})"
    n = 3 if quick else 10
    rows = [f"{'robot':<7} {'files':>5} {'parts':>5} {'triangles':>9} {'parse':>9} {'meshes cold':>11} "
            f"{'warm':>9} {'draw':>8} {'serve':>8}"]
    for name in ROBOTS:
        parse = _median(lambda: load_library_robot(name), n)
        robot = next(iter(load_library_robot(name).robots.values()))

        def cold() -> None:
            _cold()
            _meshes(robot)
        t_cold = _median(cold, 2 if quick else 3)
        files, parts, tris = _meshes(robot)
        t_warm = _median(lambda: _meshes(robot), n)
        t_draw = _draw(robot)
        t_serve = _serve(name)
        rows.append(f"{name:<7} {files:>5} {parts:>5} {tris:>9} {parse * 1e3:>7.1f}ms {t_cold:>10.2f}s "
                    f"{t_warm * 1e3:>7.1f}ms {t_draw:>7.2f}s {t_serve:>7.1f}s")
    rows.append(_chain_row())
    rows += [""] + library_rows()
    rows.append("parse: URDF to Document; meshes: display parts of every Visual (cold: files read and "
                "decimated to the triangle budget: 20,000 per file, 300,000 per robot); draw: RobotView.build on a viser server; serve: "
                "`cinegen serve NAME-urdf` started until a client has the scene (includes Python start-up "
                "and the numba kernel cache)")
    return "\n".join(rows)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--library-only", action="store_true", help="only the example-robot-data table")
    a = ap.parse_args()
    print("\n".join(library_rows()) if a.library_only else run(quick=a.quick))
