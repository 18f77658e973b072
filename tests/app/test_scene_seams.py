"""The seams inside the scene: the panels, the drawing parts, the teleop binding and the
constraint set name the app and the live robot by narrow protocols, and import neither.

Truths: the import graph (grimp, TYPE_CHECKING imports included) for "imports nothing of";
the modules' own source (their syntax tree) for which members of the app and of the live robot
they use; a constructed `App` and its `LiveRobot` for "has every member, of the declared type".
No static type checker runs here: the syntax-tree check stands in for it (a panel reading
`app.x` that the protocol does not list fails it, and so does a member nobody reads)."""

from __future__ import annotations

import ast
import inspect
import threading
import types
import typing
from pathlib import Path

import grimp
import viser

from cinegen_app.engine import Engine
from cinegen_app.kinematics import Kinematics
from cinegen_app.model import Document, Robot
from cinegen_app.record.session import SessionRecorder
from cinegen_app.scene import constraints, teleop
from cinegen_app.scene.app import App
from cinegen_app.scene.drawing import host as drawing_host
from cinegen_app.scene.drawing.camera import Camera
from cinegen_app.scene.drawing.publisher import Publisher
from cinegen_app.scene.drawing.robot_view import RobotView
from cinegen_app.scene.history import History
from cinegen_app.scene.jog import Jogger
from cinegen_app.scene.live import LiveRobot
from cinegen_app.scene.panels import host as panel_host
from cinegen_app.scene.charts.plots import Plots
from cinegen_app.scene.panels.tabs import Tabs
from cinegen_app.scene.reload import Source
from scene_sessions import delta_app  # noqa: F401 (fixture)

SCENE = Path(constraints.__file__).resolve().parent
#: The names the protocols' annotations use (imported by their modules under TYPE_CHECKING only).
TYPE_NAMES = {"viser": viser, "threading": threading, "Engine": Engine, "Kinematics": Kinematics,
              "Robot": Robot, "Document": Document, "Publisher": Publisher, "RobotView": RobotView,
              "SessionRecorder": SessionRecorder, "Camera": Camera, "History": History, "Jogger": Jogger,
              "LiveRobot": LiveRobot, "Source": Source, "Plots": Plots, "Tabs": Tabs,
              **{n: getattr(panel_host, n) for n in ("ControlsView", "SingularityView", "PanelsView")}}


def members(proto: type) -> set[str]:
    """The members a protocol lists, its bases' included."""
    names: set[str] = set()
    for cls in proto.__mro__:
        if cls in (typing.Protocol, typing.Generic, object) or not getattr(cls, "_is_protocol", False):
            continue
        names |= set(cls.__dict__.get("__annotations__", {}))
        names |= {n for n in cls.__dict__ if not n.startswith("_")}
    return names


def conforms(value, hint) -> bool:
    """Whether `value` is of the annotated type `hint` (classes, unions, list / dict / tuple
    items, protocols member by member)."""
    if hint is typing.Any:
        return True
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(conforms(value, h) for h in typing.get_args(hint))
    if origin in (list, dict, tuple):
        if not isinstance(value, origin):
            return False
        args = typing.get_args(hint)
        if origin is list:
            return all(conforms(v, args[0]) for v in value)
        if origin is dict:
            return all(conforms(k, args[0]) and conforms(v, args[1]) for k, v in value.items())
        return all(conforms(v, a) for v, a in zip(value, args))
    if getattr(hint, "_is_protocol", False):
        return not mismatches(value, hint)
    if hint is None or hint is type(None):
        return value is None
    if not isinstance(hint, type):  # a factory such as threading.RLock: the type it makes
        hint = type(hint())
    return isinstance(value, hint)


def mismatches(obj, proto: type) -> list[str]:
    """The members of `proto` that `obj` lacks or has of another type (methods: their parameters)."""
    wrong = []
    hints: dict = {}
    for cls in reversed(proto.__mro__):
        if getattr(cls, "_is_protocol", False) and cls is not typing.Protocol:
            hints.update(typing.get_type_hints(cls, localns=TYPE_NAMES))
    for name in sorted(members(proto)):
        if not hasattr(obj, name):
            wrong.append(f"{name}: missing")
            continue
        value = getattr(obj, name)
        declared = inspect.getattr_static(proto, name, None)
        if isinstance(declared, property):
            hint = typing.get_type_hints(declared.fget, localns=TYPE_NAMES)["return"]
            if not conforms(value, hint):
                wrong.append(f"{name}: {type(value).__name__}, not {hint}")
        elif inspect.isfunction(declared):
            want = list(inspect.signature(declared).parameters)[1:]
            have = list(inspect.signature(value).parameters) if callable(value) else None
            if have != want:
                wrong.append(f"{name}: parameters {have}, not {want}")
        elif not conforms(value, hints[name]):
            wrong.append(f"{name}: {type(value).__name__}, not {hints[name]}")
    return wrong


def used_members(paths, holders: set[str]) -> dict[str, set[str]]:
    """Member name -> the files that read it on one of the expressions `holders` ("app",
    "self.app"...): `holder.name`, and getattr / hasattr / setattr(holder, "name")."""
    used: dict[str, set[str]] = {}
    for path in paths:
        for node in ast.walk(ast.parse(Path(path).read_text())):
            name = None
            if isinstance(node, ast.Attribute) and ast.unparse(node.value) in holders:
                name = node.attr
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                  and node.func.id in ("getattr", "hasattr", "setattr") and len(node.args) >= 2
                  and ast.unparse(node.args[0]) in holders and isinstance(node.args[1], ast.Constant)):
                name = node.args[1].value
            if name is not None:
                used.setdefault(name, set()).add(Path(path).name)
    return used


def test_the_app_and_its_live_robot_have_every_member_of_the_protocols(delta_app):  # noqa: F811
    """A constructed App is a PanelHost, a DrawingHost and a TeleopHost; its LiveRobot a
    DrawnRobot and a GizmoRobot: every member present, of the declared type."""
    r = delta_app.robots[0]
    assert isinstance(r, LiveRobot)
    for obj, proto in ((delta_app, panel_host.PanelHost), (delta_app, drawing_host.DrawingHost),
                       (delta_app, teleop.TeleopHost), (r, drawing_host.DrawnRobot),
                       (r, constraints.GizmoRobot)):
        assert mismatches(obj, proto) == [], proto.__name__
    # the check can fail: an object without the members, one with a member of another type
    assert "panels: missing" in mismatches(types.SimpleNamespace(), panel_host.PanelHost)
    wrong = types.SimpleNamespace(**{n: getattr(r, n) for n in members(drawing_host.DrawnRobot)})
    wrong.extent = "large"
    assert mismatches(wrong, drawing_host.DrawnRobot) == ["extent: str, not <class 'float'>"]


def test_each_protocol_lists_exactly_what_its_users_read():
    """The members the panels read of the app are PanelHost's (with DrawingHost's: the panels
    hand the app to the colour-by maps and the prediction); the drawing parts' reads of the app
    and of the robot are DrawingHost's and DrawnRobot's; Teleop's reads of the app TeleopHost's;
    the constraint set's reads of its robot GizmoRobot's."""
    panels = [p for p in (SCENE / "panels").glob("*.py") if p.name != "host.py"]
    app_holders = {"app", "self.app", "panel.app", "self.panel_app"}
    used = used_members(panels, app_holders)
    assert set(used) | members(drawing_host.DrawingHost) == members(panel_host.PanelHost), used
    drawing = [SCENE / "drawing" / f"{m}.py" for m in ("ghost", "prediction_view", "colour_by", "collision_view")]
    assert set(used_members(drawing, {"app", "self.app"})) == members(drawing_host.DrawingHost)
    assert set(used_members(drawing, {"robot", "self.robot", "self.r"})) == members(drawing_host.DrawnRobot)
    assert set(used_members([SCENE / "teleop.py"], {"self.app"})) == members(teleop.TeleopHost)
    assert set(used_members([SCENE / "constraints.py"], {"self.robot"})) == members(constraints.GizmoRobot)


def test_no_panel_or_drawing_part_imports_the_app():
    """Truth: the import graph. No module of the panels or the drawing package, nor teleop,
    reaches scene.app by any chain of imports; the drawing package reaches neither the live
    robot nor the constraint set, and the constraint set does not reach the live robot."""
    graph = grimp.build_graph("cinegen_app")
    panel_modules = sorted(m for m in graph.modules if m.startswith("cinegen_app.scene.panels."))
    drawing_modules = sorted(m for m in graph.modules if m.startswith("cinegen_app.scene.drawing."))
    assert "cinegen_app.scene.panels.core" in panel_modules and "cinegen_app.scene.drawing.ghost" in drawing_modules
    for module in panel_modules + drawing_modules + ["cinegen_app.scene.teleop"]:
        assert "cinegen_app.scene.app" not in graph.find_modules_directly_imported_by(module), module
        assert not graph.chain_exists(importer=module, imported="cinegen_app.scene.app"), module
    for module in drawing_modules:
        for below in ("cinegen_app.scene.live", "cinegen_app.scene.constraints", "cinegen_app.scene.panels"):
            assert not graph.chain_exists(importer=module, imported=below, as_packages=True), (module, below)
    assert not graph.chain_exists(importer="cinegen_app.scene.constraints", imported="cinegen_app.scene.live")
    # the app itself does import them: the graph sees the imports the check looks for
    assert graph.chain_exists(importer="cinegen_app.scene.app", imported="cinegen_app.scene.panels.core")
