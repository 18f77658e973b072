"""ROS description packages without ROS: `$(find)`, `$(dirname)`, `$(arg)` and `package://` through
`--package-path`, ROS_PACKAGE_PATH, AMENT_PREFIX_PATH and the robot file's workspace.

Truth: the workspace is written here, so where each package and mesh lies is known; the arm's
shoulder sits `reach` above the base (the closed form of the xacro below).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import trimesh

from cinegen_app import load_robot
from cinegen_app.cli import _set_package_path, build_parser
from cinegen_app.cli import main as cli
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.raff.errors import RaffError
from cinegen_app.urdf import packages

from .conftest import poses_by_name

PACKAGE_XML = """<?xml version="1.0"?>
<package format="2"><name>{name}</name><version>0.1.0</version><description>test</description>
  <maintainer email="x@example.com">x</maintainer><license>BSD</license></package>
"""

# pkg_a: the robot; its arm macro and the mesh come from pkg_b, its base from a file beside it
ROBOT_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="two_pkg">
  <xacro:arg name="reach" default="0.4"/>
  <xacro:include filename="$(find pkg_b)/urdf/arm.xacro"/>
  <xacro:include filename="$(dirname)/base.xacro"/>
  <xacro:base/>
  <xacro:arm parent="base_link" reach="$(arg reach)"/>
</robot>
"""
BASE_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="base"><link name="base_link"/></xacro:macro>
</robot>
"""
ARM_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="arm" params="parent reach">
    <joint name="shoulder" type="revolute"><parent link="${parent}"/><child link="upper_arm"/>
      <origin xyz="0 0 ${reach}"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    <link name="upper_arm">
      <visual><geometry><mesh filename="package://pkg_b/meshes/upper_arm.stl"/></geometry></visual>
    </link>
  </xacro:macro>
</robot>
"""
# a robot file outside the workspace, using pkg_a's robot
WRAPPER_XACRO = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="wrapped">
  <xacro:include filename="$(find pkg_a)/urdf/robot.xacro"/>
</robot>
"""


def make_workspace(root, layout: str) -> dict:
    """`root/ws/src/...` with pkg_a and pkg_b; "flat": src/pkg_a, src/pkg_b (folders named as the
    packages), "nested": src/robots/arm_checkout (pkg_a), src/vendor/meshes_checkout (pkg_b)."""
    src = root / "ws" / "src"
    a, b = ((src / "pkg_a", src / "pkg_b") if layout == "flat"
            else (src / "robots" / "arm_checkout", src / "vendor" / "meshes_checkout"))
    for folder, name in ((a, "pkg_a"), (b, "pkg_b")):
        (folder / "urdf").mkdir(parents=True)
        (folder / "package.xml").write_text(PACKAGE_XML.format(name=name))
    (a / "urdf" / "robot.xacro").write_text(ROBOT_XACRO)
    (a / "urdf" / "base.xacro").write_text(BASE_XACRO)
    (b / "urdf" / "arm.xacro").write_text(ARM_XACRO)
    (b / "meshes").mkdir()
    trimesh.creation.box(extents=(0.05, 0.05, 0.3)).export(b / "meshes" / "upper_arm.stl")
    elsewhere = root / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "robot.xacro").write_text(WRAPPER_XACRO)
    return {"src": src, "a": a, "b": b, "robot": a / "urdf" / "robot.xacro",
            "mesh": b / "meshes" / "upper_arm.stl", "elsewhere": elsewhere / "robot.xacro"}


@pytest.fixture
def no_ros(monkeypatch):
    """No ROS environment and no --package-path, before and after each test."""
    for var in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"):
        monkeypatch.delenv(var, raising=False)
    packages.set_package_path([])
    yield monkeypatch
    packages.set_package_path([])


@pytest.fixture(params=["flat", "nested"])
def ws(tmp_path, no_ros, request):
    return make_workspace(tmp_path, request.param)


def assert_two_pkg_robot(doc, mesh, reach=0.4):
    """The arm from pkg_b with pkg_b's mesh, its shoulder `reach` above the base, no warnings."""
    assert doc.warnings == []
    (robot,) = doc.robots.values()
    kin = Kinematics(robot)
    assert [robot.links[j].joint_name for j in kin.joints] == ["shoulder"]
    P = poses_by_name(robot, kin, np.zeros(kin.n))
    np.testing.assert_allclose(P["upper_arm"][:3, 3], [0.0, 0.0, reach], atol=1e-12)
    (visual,) = robot.node(kin.node_id("upper_arm")).visuals
    assert visual.filename == mesh.resolve()


def test_a_package_of_the_workspace_finds_the_others_with_no_flag(ws):
    assert_two_pkg_robot(load_robot(ws["robot"]), ws["mesh"])
    assert_two_pkg_robot(load_robot(ws["robot"], {"reach": "0.25"}), ws["mesh"], reach=0.25)


def test_from_elsewhere_nothing_says_where_the_packages_are(ws):
    with pytest.raises(RaffError) as e:
        load_robot(ws["elsewhere"])
    err = e.value
    # the $(find pkg_a) of the wrapper: line 3, column of "$(find"
    assert (err.source, err.line, err.column) == (str(ws["elsewhere"]), 3, 28)
    assert "package 'pkg_a' not found" in err.message
    assert "--package-path (none)" in err.message and "ROS_PACKAGE_PATH (not set)" in err.message
    assert "AMENT_PREFIX_PATH (not set)" in err.message and str(ws["elsewhere"].parent) in err.message


def test_package_path_from_elsewhere(ws):
    packages.set_package_path([ws["src"]])  # a folder of packages, searched recursively
    assert_two_pkg_robot(load_robot(ws["elsewhere"]), ws["mesh"])
    packages.set_package_path([ws["a"], ws["b"]])  # each entry a package
    assert_two_pkg_robot(load_robot(ws["elsewhere"]), ws["mesh"])


def test_ros_package_path_from_elsewhere(ws, no_ros):
    no_ros.setenv("ROS_PACKAGE_PATH", f"{ws['src'].parent / 'nothing'}:{ws['src']}")  # a missing entry too
    assert_two_pkg_robot(load_robot(ws["elsewhere"]), ws["mesh"])


def test_package_path_comes_before_ros_package_path(ws, no_ros, tmp_path):
    # a second pkg_b whose arm is 1 m long: found first through ROS_PACKAGE_PATH, unless
    # --package-path names the workspace
    other = tmp_path / "overlay" / "pkg_b"
    shutil.copytree(ws["b"], other)
    (other / "urdf" / "arm.xacro").write_text(ARM_XACRO.replace("0 0 ${reach}", "0 0 1.0"))
    no_ros.setenv("ROS_PACKAGE_PATH", f"{tmp_path / 'overlay'}:{ws['src']}")
    robot = next(iter(load_robot(ws["elsewhere"]).robots.values()))
    kin = Kinematics(robot)
    assert poses_by_name(robot, kin, np.zeros(1))["upper_arm"][2, 3] == pytest.approx(1.0, abs=1e-12)
    packages.set_package_path([ws["src"]])
    assert_two_pkg_robot(load_robot(ws["elsewhere"]), ws["mesh"])


def test_ament_prefix_path_share(ws, no_ros, tmp_path):
    prefix = tmp_path / "install"
    for pkg, name in ((ws["a"], "pkg_a"), (ws["b"], "pkg_b")):
        shutil.copytree(pkg, prefix / "share" / name)
    no_ros.setenv("AMENT_PREFIX_PATH", f"{tmp_path / 'not_a_prefix'}:{prefix}")
    assert_two_pkg_robot(load_robot(ws["elsewhere"]), prefix / "share" / "pkg_b" / "meshes" / "upper_arm.stl")


def test_a_package_missing_inside_an_included_file_names_that_file_and_line(ws):
    packages.set_package_path([ws["a"]])  # pkg_a only: its robot.xacro cannot find pkg_b
    with pytest.raises(RaffError) as e:
        load_robot(ws["elsewhere"])
    err = e.value
    assert (err.source, err.line, err.column) == (str(ws["robot"]), 4, 28)
    assert "$(find pkg_b)" in str(err) and "package 'pkg_b' not found" in err.message
    assert f"--package-path {ws['a']}" in err.message


def test_an_undefined_arg_names_its_line(tmp_path, no_ros):
    path = tmp_path / "arg.xacro"
    path.write_text('<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="r">\n'
                    '  <link name="$(arg link_name)"/>\n</robot>\n')
    with pytest.raises(RaffError) as e:
        load_robot(path)
    assert (e.value.source, e.value.line, e.value.column) == (str(path), 2, 15)
    assert "argument 'link_name' is not defined" in e.value.message
    assert load_robot(path, {"link_name": "base"}).robots["r"].base.name == "base"


def test_an_unresolved_package_uri_is_a_warning_naming_package_line_and_places(ws, tmp_path):
    urdf = tmp_path / "elsewhere" / "plain.urdf"
    urdf.write_text('<robot name="p">\n  <link name="base">\n    <visual><geometry>\n'
                    '      <mesh filename="package://pkg_b/meshes/upper_arm.stl"/></geometry></visual>\n'
                    '  </link>\n</robot>\n')
    (w,) = load_robot(urdf).warnings
    assert w.startswith(f"{urdf}:4: warning: link 'base'") and "package 'pkg_b' not found" in w
    assert "ROS_PACKAGE_PATH (not set)" in w and f"up from {urdf.parent}" in w
    packages.set_package_path([ws["src"]])
    doc = load_robot(urdf)
    assert doc.warnings == [] and doc.robots["p"].base.visuals[0].filename == ws["mesh"].resolve()


def test_an_unresolved_package_uri_in_a_xacro_names_the_xacro_line(ws, no_ros, tmp_path):
    # pkg_b found for $(find) through ROS_PACKAGE_PATH, but the mesh names a package nobody has
    (ws["b"] / "urdf" / "arm.xacro").write_text(ARM_XACRO.replace("package://pkg_b/", "package://pkg_gone/"))
    no_ros.setenv("ROS_PACKAGE_PATH", str(ws["src"]))
    (w,) = load_robot(ws["elsewhere"]).warnings
    assert w.startswith(f"{ws['b'] / 'urdf' / 'arm.xacro'}:8:") and "package 'pkg_gone' not found" in w


def test_cli_check_and_import_take_package_path(ws, capsys, tmp_path):
    assert cli(["check", str(ws["elsewhere"])]) == 1
    err = capsys.readouterr().err
    assert f"{ws['elsewhere']}:3:28:" in err and "package 'pkg_a' not found" in err
    assert cli(["check", str(ws["elsewhere"]), "--package-path", str(ws["a"]),
                "--package-path", str(ws["b"])]) == 0
    assert f"{ws['elsewhere']}: ok" in capsys.readouterr().out
    out = tmp_path / "two_pkg.raff"
    assert cli(["import", str(ws["elsewhere"]), "--package-path", str(ws["src"]), "-o", str(out)]) == 0
    assert f'urdf "{ws["elsewhere"]}"' in out.read_text()  # the RAFF takes its tree from the xacro
    assert_two_pkg_robot(load_robot(out), ws["mesh"])  # with the --package-path of the last command
    assert cli(["check", str(ws["elsewhere"]), "--package-path", str(tmp_path / "nowhere")]) == 1
    err = capsys.readouterr().err
    assert f"warning: --package-path {tmp_path / 'nowhere'}: no such folder" in err
    assert f"--package-path {tmp_path / 'nowhere'} (no such folder)" in err


def test_every_command_that_loads_robots_takes_package_path():
    p = build_parser()
    for argv in (["serve", "r.xacro"], ["check", "r.xacro"], ["import", "r.xacro"],
                 ["export", "r.xacro"], ["replay", "take.mcap"]):
        args = p.parse_args(argv + ["--package-path", "/a", "--package-path", "/b"])
        assert args.package_path == ["/a", "/b"], argv


def test_a_recording_replays_its_meshes_through_package_path(ws, tmp_path):
    from cinegen_app.record.reader import open_recording
    from cinegen_app.record.session import SessionRecorder

    packages.set_package_path([ws["src"]])
    robot = next(iter(load_robot(ws["elsewhere"]).robots.values()))
    s = SessionRecorder(tmp_path / "takes")
    s.add_robot(robot.name, robot, path=ws["elsewhere"])  # kept expanded; pkg_b's mesh is not attached
    path = s.start()
    s.on_step(robot.name, np.array([0.2]))
    s.stop()
    rec = open_recording(path)
    assert rec.series(robot.name).names == ["shoulder"]
    packages.set_package_path([])  # `cinegen replay FILE` without the flag: the mesh is a warning
    (w,) = rec.load_document(robot.name).warnings
    assert "package 'pkg_b' not found" in w and "link 'upper_arm'" in w
    args = build_parser().parse_args(["replay", str(path), "--package-path", str(ws["src"])])
    _set_package_path(args.package_path)  # what `cinegen replay FILE --package-path SRC` does first
    assert_two_pkg_robot(rec.load_document(robot.name), ws["mesh"])


def test_serve_loads_the_workspace_robot_with_no_flag_and_the_wrapper_with_one(ws):
    from cinegen_app.commands.serve import file_source

    assert_two_pkg_robot(file_source(str(ws["robot"]), {"reach": "0.3"}).load(), ws["mesh"], reach=0.3)
    with pytest.raises(RaffError, match="package 'pkg_a' not found"):
        file_source(str(ws["elsewhere"]), {})
    args = build_parser().parse_args(["serve", str(ws["elsewhere"]), "--package-path", str(ws["src"])])
    _set_package_path(args.package_path)  # what `cinegen serve` does before it loads the file
    assert_two_pkg_robot(file_source(str(ws["elsewhere"]), {}).load(), ws["mesh"])
