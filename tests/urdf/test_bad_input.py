"""Bad URDF input: each problem is a RaffError naming file, line and element; fuzzed real files give a result or a clean error."""

from __future__ import annotations

import re

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cinegen_app import RaffError, load_robot
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.urdf.reading import parse_urdf

from .conftest import DATA, write

OK_LINKS = '<link name="a"/>\n<link name="b"/>\n'


def joint(body: str, name="j", kind="revolute", parent="a", child="b") -> str:
    return (f'<joint name="{name}" type="{kind}">\n<parent link="{parent}"/>\n<child link="{child}"/>\n'
            f'{body}</joint>\n')


CASES = {  # name: (URDF text, expected line, words the message must contain)
    "malformed": ('<robot name="r">\n<link name="a">\n</robot>\n', 3, ["malformed XML"]),
    "unknown parent": ('<robot name="r">\n' + OK_LINKS + joint("", parent="zz") + "</robot>", 4,
                       ['<joint name="j">', "parent link 'zz' is not defined"]),
    "unknown child": ('<robot name="r">\n' + OK_LINKS + joint("", child="zz") + "</robot>", 4, ["child link 'zz'"]),
    "two roots": ('<robot name="r">\n' + OK_LINKS + '<link name="c"/>\n' + joint("") + "</robot>", 4,
                  ['<link name="c">', "second root"]),
    "cycle": ('<robot name="r">\n<link name="r0"/>\n' + OK_LINKS + joint("", "j1", parent="r0", child="a")
              + joint("", "j2", parent="a", child="b") + joint("", "j3", parent="b", child="a") + "</robot>",
              13, ['<joint name="j3">', "already the child of joint 'j1'"]),
    "pure cycle": ('<robot name="r">\n' + OK_LINKS + joint("", "j1") + joint("", "j2", parent="b", child="a")
                   + "</robot>", 4, ["cycle"]),
    "nan": ('<robot name="r">\n' + OK_LINKS + joint('<origin xyz="0 nan 0"/>\n') + "</robot>", 7,
            ["<origin>", "not a finite number"]),
    "absurd": ('<robot name="r">\n' + OK_LINKS + joint('<origin xyz="0 1e9 0"/>\n') + "</robot>", 7,
               ["<origin>", "absurd"]),
    "not a number": ('<robot name="r">\n' + OK_LINKS + joint('<axis xyz="0 one 0"/>\n') + "</robot>", 7,
                     ["<axis>", "'one' is not a number"]),
    "limits reversed": ('<robot name="r">\n' + OK_LINKS + joint('<limit lower="1" upper="-1"/>\n') + "</robot>",
                        7, ["<limit>", "lower limit 1.0 > upper limit -1.0"]),
    "planar": ('<robot name="r">\n' + OK_LINKS + joint("", kind="planar") + "</robot>", 4,
               ['<joint name="j">', "planar joints are not supported"]),
    "floating inside": ('<robot name="r">\n' + OK_LINKS + '<link name="c"/>\n' + joint("", "j0")
                        + joint("", "j", kind="floating", parent="b", child="c") + "</robot>", 9,
                        ["floating joints are not supported"]),
    "unknown type": ('<robot name="r">\n' + OK_LINKS + joint("", kind="hinge") + "</robot>", 4,
                     ["unknown joint type 'hinge'"]),
    "duplicate link": ('<robot name="r">\n' + OK_LINKS + '<link name="a"/>\n</robot>', 4, ["defined twice"]),
    "no robot": ('<model name="r"/>\n', 1, ["<robot>"]),
    "missing box size": ('<robot name="r">\n<link name="a">\n<visual>\n<geometry>\n<box/>\n</geometry>\n'
                         '</visual>\n</link>\n</robot>', 5, ["<box>", "size"]),
}


@pytest.mark.parametrize("case", CASES)
def test_each_problem_names_file_line_and_element(tmp_path, case):
    text, line, words = CASES[case]
    path = write(tmp_path, text, "bad.urdf")
    with pytest.raises(RaffError) as info:
        load_robot(path)
    err = info.value
    assert err.source == str(path) and err.line == line, str(err)
    for w in words:
        assert w in err.message, err.message
    assert str(err).startswith(f"{path}:{line}:")


WARNED = {  # name: (URDF text, expected line, words the warning must contain); each loads, as urdfdom does
    "zero axis on a moving joint": ('<robot name="r">\n' + OK_LINKS + joint('<axis xyz="0 0 0"/>\n') + "</robot>",
                                    7, ["<axis>", "joint 'j'", "no direction", "taken as a fixed joint"]),
    "limit -1e+16": ('<robot name="r">\n' + OK_LINKS + joint('<limit lower="-1e+16" upper="1e+16" velocity="0"/>\n')
                     + "</robot>", 7, ["<limit>", "lower='-1e+16'", "the joint is unlimited"]),
    "infinite limit": ('<robot name="r">\n' + OK_LINKS + joint('<limit lower="-1" upper="inf"/>\n', kind="prismatic")
                       + "</robot>", 7, ["<limit>", "upper='inf'", "the joint is unlimited"]),
    "absurd velocity": ('<robot name="r">\n' + OK_LINKS + joint('<limit lower="-1" upper="1" velocity="1e9"/>\n')
                        + "</robot>", 7, ["<limit>", "velocity 1e+09", "no velocity limit"]),
    "mimic unknown": ('<robot name="r">\n' + OK_LINKS + joint('<mimic joint="ghost"/>\n') + "</robot>", 7,
                      ['<mimic joint="ghost">', "joint 'j'", "no joint of that name", "the joint is free"]),
    "mimic of a fixed joint": ('<robot name="r">\n' + OK_LINKS + '<link name="c"/>\n' + joint("", "f", kind="fixed")
                               + joint('<mimic joint="f"/>\n', "k", parent="b", child="c") + "</robot>", 12,
                               ['<mimic joint="f">', "master joint is fixed", "the joint is free"]),
    "mimic loop": ('<robot name="r">\n' + OK_LINKS + '<link name="c"/>\n'
                   + joint('<mimic joint="k"/>\n', "j") + joint('<mimic joint="j"/>\n', "k", parent="b", child="c")
                   + "</robot>", 13, ["mimic loop j -> k -> j", "the mimic of joint 'k' is ignored"]),
}


@pytest.mark.parametrize("case", WARNED)
def test_what_ros_tools_load_is_a_warning_naming_file_line_and_element(tmp_path, case):
    text, line, words = WARNED[case]
    path = write(tmp_path, text, "odd.urdf")
    doc = load_robot(path)
    robot = doc.robots["r"]
    Kinematics(robot).home()  # a robot that compiles
    hits = [w for w in doc.warnings if w.startswith(f"{path}:{line}: warning: ")]
    assert len(hits) == 1, doc.warnings
    for w in words:
        assert w in hits[0], hits[0]
    # what each became: the joint's record, as read
    by_name = {lk.joint_name: lk for lk in robot.links.values()}
    if case.startswith("zero axis"):
        assert by_name["j"].joint == "fixed"
    elif "limit" in case:
        assert by_name["j"].movable and by_name["j"].limits is None
    elif case == "absurd velocity":
        assert by_name["j"].limits == (-1.0, 1.0) and by_name["j"].velocity is None
    elif case == "mimic loop":
        assert by_name["k"].mimic is None and by_name["k"].actuated
        assert by_name["j"].mimic is not None and by_name["j"].mimic.master == next(
            nid for nid, lk in robot.links.items() if lk.joint_name == "k")
    else:
        name = "j" if case == "mimic unknown" else "k"
        assert by_name[name].movable and by_name[name].mimic is None and by_name[name].actuated


def test_a_fixed_joint_reads_no_axis_nor_limits(tmp_path):
    """The URDF spec (and urdfdom) ignore `<axis>` and `<limit>` on fixed joints: a zero axis there
    (Talos, Tiago, iCub... write one) loads without a warning, and the child sits at the origin."""
    body = '<origin xyz="0.1 0.2 0.3"/>\n<axis xyz="0 0 0"/>\n<limit lower="-1e+16" upper="1e+16"/>\n'
    doc = load_robot(write(tmp_path, '<robot name="r">\n' + OK_LINKS + joint(body, kind="fixed") + "</robot>"))
    assert doc.warnings == []
    robot = doc.robots["r"]
    kin = Kinematics(robot)
    from cinegen_app.urdf import node_names
    pose = kin.forward(kin.home())[node_names(robot)["b"]]
    assert pose[:3, 3].tolist() == pytest.approx([0.1, 0.2, 0.3], abs=1e-15)


def test_missing_axis_is_the_default_x_not_an_error(tmp_path):
    doc = load_robot(write(tmp_path, '<robot name="r">\n' + OK_LINKS + joint('<limit lower="-1" upper="1"/>')
                           + "</robot>"))
    assert doc.robots["r"].links  # loaded (the x axis itself is checked in test_conversion)


def test_unreadable_file_and_xacro_errors_are_raff_errors(tmp_path):
    with pytest.raises(RaffError, match="cannot read file"):
        load_robot(tmp_path / "none.urdf")
    bad = write(tmp_path, '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="x">'
                          '<link name="${undefined_name}"/></robot>', "bad.xacro")
    with pytest.raises(RaffError, match="xacro"):
        load_robot(bad)


def _sources() -> list[str]:
    from cinegen_app.urdf.library import robots_dir

    texts = [(DATA / "shapes.urdf").read_text(), (DATA / "delta_tree.urdf").read_text()]
    root = robots_dir()
    if root is not None:
        texts.append((root / "panda_description/urdf/panda.urdf").read_text())
    return texts


SOURCES = _sources()
TOKENS = ["nan", "inf", "-1e300", "0", "", "x", "<", ">", "\"", "/>", "</joint>", "<link name=\"a\"/>",
          "1 2", "revolute", "floating", "planar", "mimic", "&amp;", "\x00", "é"]


@st.composite
def mutated(draw):
    text = draw(st.sampled_from(SOURCES))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "insert", "number", "swap"]))
        i = draw(st.integers(0, max(len(text) - 1, 0)))
        if op == "delete":
            text = text[:i] + text[i + draw(st.integers(1, 40)):]
        elif op == "insert":
            text = text[:i] + draw(st.sampled_from(TOKENS)) + text[i:]
        elif op == "number":
            nums = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text))
            if nums:
                m = nums[draw(st.integers(0, len(nums) - 1))]
                text = text[:m.start()] + draw(st.sampled_from(TOKENS + ["1e5", "-3", "0.5"])) + text[m.end():]
        else:
            names = re.findall(r'link="([^"]+)"', text)
            if len(names) > 1:
                a, b = draw(st.sampled_from(names)), draw(st.sampled_from(names))
                text = text.replace(f'link="{a}"', 'link="@@"').replace(f'link="{b}"', f'link="{a}"')
                text = text.replace('link="@@"', f'link="{b}"')
    return text


@settings(max_examples=int(__import__("os").environ.get("FUZZ_EXAMPLES", "150")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_fuzzed_urdf_gives_a_robot_or_a_clean_error(tmp_path_factory, text):
    folder = tmp_path_factory.mktemp("fuzz")
    try:
        model = parse_urdf(text, str(folder / "fuzz.urdf"), folder=folder)
    except RaffError as e:
        assert e.source.endswith("fuzz.urdf") and e.message
        return
    from cinegen_app.urdf.converting import document_from_urdf

    doc = document_from_urdf(model)
    Kinematics(next(iter(doc.robots.values())))  # what loads, compiles
    assert model.root
