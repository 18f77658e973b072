"""The `urdf "file"` statement: the hook the parser calls, and its errors.

The URDF reading itself is `cinegen_app.urdf.include.merge_urdf_tree(robot, path, line)`;
here it is replaced by a stand-in that fills a known tree, so these tests check only the
parser's side of the contract: path resolution, when the hook runs, and error wrapping.
"""

import sys
import types

import pytest

from cinegen_app import Link, RaffError, load_raff, parse_raff, write_raff

TEXT = """RAFF t
sensor 1 { }
robot delta {
  urdf "tree.urdf"
  constraint { link "tip" link "platform" kind spherical }
  constraint { link "platform" sensor ( 0 1 ) }
  allow_collision "upper" 0
}
"""


@pytest.fixture
def hook(monkeypatch):
    """Install a stand-in merge_urdf_tree; returns the list of calls it received."""
    class Calls(list):
        behaviour = {"raise": None}

    calls = Calls()
    behaviour = calls.behaviour

    def merge_urdf_tree(robot, path, line):
        calls.append((robot.name, path, line, dict(robot.links)))
        if behaviour["raise"] is not None:
            raise behaviour["raise"]
        robot.base.name = "world"
        robot.links[1] = Link(id=1, pred=0, name="j1", node_name="upper")
        robot.links[2] = Link(id=2, pred=1, name="j2", node_name="tip")
        robot.links[3] = Link(id=3, pred=0, name="j3", node_name="platform")

    module = types.ModuleType("cinegen_app.urdf.include")
    module.merge_urdf_tree = merge_urdf_tree
    package = sys.modules.get("cinegen_app.urdf") or types.ModuleType("cinegen_app.urdf")
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf", package)
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf.include", module)
    return calls


def write(tmp_path, text=TEXT):
    (tmp_path / "tree.urdf").write_text("<robot name='delta'/>")
    f = tmp_path / "delta.raff"
    f.write_text(text)
    return f


def test_hook_runs_once_with_the_resolved_path_and_line_before_names(tmp_path, hook):
    doc = load_raff(write(tmp_path))
    r = doc.robots["delta"]
    assert len(hook) == 1
    name, path, line, links_before = hook[0]
    assert (name, path, line, links_before) == ("delta", tmp_path / "tree.urdf", 4, {})
    assert r.urdf == tmp_path / "tree.urdf"
    # the names the hook filled are what the constraints resolved against
    assert [(lp.a, lp.b, lp.kind) for lp in r.loops] == [(2, 3, "spherical")]
    assert [(c.node, c.sensors) for c in r.sensor_constraints] == [(3, (0, 1))]
    assert r.allowed_collisions == [(1, 0)]


def test_written_back_as_the_urdf_line_and_round_trips(tmp_path, hook):
    doc = load_raff(write(tmp_path))
    text = write_raff(doc)
    assert f'urdf "{tmp_path / "tree.urdf"}"' in text and "link 1 {" not in text
    assert parse_raff(text) == doc


def test_error_in_the_urdf_is_reported_at_the_urdf_line(tmp_path, hook):
    hook.behaviour["raise"] = RaffError("joint 'j2' has no parent link", str(tmp_path / "tree.urdf"), 7, 3)
    f = write(tmp_path)
    with pytest.raises(RaffError) as e:
        load_raff(f)
    assert (e.value.source, e.value.line, e.value.column) == (str(f), 4, 3)
    assert e.value.message == (f"in urdf {tmp_path / 'tree.urdf'}: {tmp_path / 'tree.urdf'}:7:3: "
                               f"joint 'j2' has no parent link")


def test_any_other_failure_of_the_hook_is_a_raff_error(tmp_path, hook):
    hook.behaviour["raise"] = ValueError("bad float 'x'")
    with pytest.raises(RaffError) as e:
        load_raff(write(tmp_path))
    assert e.value.line == 4 and e.value.message.endswith("ValueError: bad float 'x'")


def test_unknown_name_after_the_merge_suggests_a_urdf_name(tmp_path, hook):
    with pytest.raises(RaffError) as e:
        load_raff(write(tmp_path, TEXT.replace('link "tip"', 'link "tips"')))
    assert e.value.line == 5 and "did you mean 'tip'?" in e.value.message


def test_missing_urdf_file_names_the_resolved_path(tmp_path):
    f = tmp_path / "delta.raff"
    f.write_text(TEXT)
    with pytest.raises(RaffError) as e:
        load_raff(f)
    assert (e.value.line, e.value.column) == (4, 3)
    assert e.value.message == f"urdf file not found: {tmp_path / 'tree.urdf'}"


def test_missing_urdf_support_is_a_clean_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf.include", None)  # import fails
    with pytest.raises(RaffError) as e:
        load_raff(write(tmp_path))
    assert e.value.line == 4
    assert "robot delta cannot take its tree from" in e.value.message
    assert "URDF support is not available" in e.value.message


def test_an_inconsistent_tree_from_the_hook_is_a_raff_error(tmp_path, monkeypatch):
    """A hook that leaves a link hanging on a missing node: an error at the urdf line, not a KeyError."""
    module = types.ModuleType("cinegen_app.urdf.include")
    module.merge_urdf_tree = lambda robot, path, line: robot.links.update({1: Link(id=1, pred=9)})
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf", sys.modules.get("cinegen_app.urdf")
                        or types.ModuleType("cinegen_app.urdf"))
    monkeypatch.setitem(sys.modules, "cinegen_app.urdf.include", module)
    with pytest.raises(RaffError) as e:
        load_raff(write(tmp_path, 'RAFF t robot a { urdf "tree.urdf" }'))
    assert e.value.line == 1
    assert e.value.message.endswith("is inconsistent: node 1 hangs on node 9, which does not exist")
