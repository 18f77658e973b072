"""Every URDF file of example-robot-data: loaded and every link's world pose compared with pinocchio.

Truth: pinocchio's own URDF parser and forward kinematics (`pin.buildModelFromUrdf`,
`pin.framesForwardKinematics`), a second, independent reading of the same file. Each file is
one test (its name is the file), at a few random configurations within the limits, to 1e-9 m
in position and 1e-9 in every rotation-matrix entry. The files CINEGEN refuses are exactly
REFUSED (each with its reason, listed in docs/urdf.md); pinocchio refuses them too.
"""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from cinegen_app import RaffError, load_robot
from cinegen_app.kinematics.tree import Kinematics
from cinegen_app.urdf.converting import node_names
from cinegen_app.urdf.library import robots_dir
from missing import skip_or_fail

from .conftest import joint_values, need_robots, random_q

#: file (relative to example-robot-data's robots/) -> the reason it is refused
REFUSED = {"ur_description/urdf/ur3.urdf": "the robot has no <link>"}  # an empty <robot> element

CONFIGURATIONS = 3
MISSING = "(example-robot-data not installed)"


def _files() -> list[str]:
    root = robots_dir()
    if root is None:
        return [MISSING]  # one test that fails under CI=true, else skips loudly
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.urdf"))


def _pinocchio():
    try:
        import pinocchio as pin
    except ImportError:
        skip_or_fail("pinocchio is not installed (pip install 'cinegen_app[reference]'): the library "
                     "URDFs NOT compared")
    return pin


def pinocchio_q(pin, model, values: dict[str, float]) -> np.ndarray:
    """pinocchio's configuration vector for CINEGEN's joint values by URDF joint name: a
    continuous joint is (cos q, sin q), a free-flyer root (a URDF floating joint, which CINEGEN
    takes as a fixed base at its origin) stays at its neutral placement."""
    q = pin.neutral(model)
    for i in range(1, model.njoints):
        jm = model.joints[i]
        name = model.names[i]
        if jm.nq == 1:
            q[jm.idx_q] = values[name]
        elif jm.nq == 2 and jm.nv == 1:  # unbounded revolute
            q[jm.idx_q:jm.idx_q + 2] = (np.cos(values[name]), np.sin(values[name]))
        else:
            assert jm.shortname() == "JointModelFreeFlyer" and name not in values, (name, jm.shortname())
    return q


@pytest.mark.parametrize("rel", _files())
def test_every_link_matches_pinocchio(rel):
    root = need_robots()
    pin = _pinocchio()
    path = Path(root) / rel
    if rel in REFUSED:
        with pytest.raises(RaffError) as info:
            load_robot(path)
        assert REFUSED[rel] in info.value.message and info.value.source == str(path)
        with pytest.raises(Exception):  # pinocchio cannot build it either
            pin.buildModelFromUrdf(str(path))
        return
    doc = load_robot(path)
    for w in doc.warnings:  # what ROS tools load but CINEGEN took otherwise names the file and line
        assert w.startswith(f"{path}:") and ": warning: " in w, w
    robot = next(iter(doc.robots.values()))
    kin = Kinematics(robot)
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    bodies = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    names = node_names(robot)
    assert set(names) == bodies, f"{rel}: every URDF link is a named node (and no other name)"
    rng = np.random.default_rng(zlib.crc32(rel.encode()))  # one seed per file, every run
    for _ in range(CONFIGURATIONS):
        q = random_q(robot, kin, rng)
        pin.framesForwardKinematics(model, data, pinocchio_q(pin, model, joint_values(robot, kin, q)))
        P = kin.forward(q)
        for name, nid in names.items():
            ref = data.oMf[model.getFrameId(name, pin.FrameType.BODY)]
            dp = np.abs(P[nid][:3, 3] - ref.translation).max()
            dR = np.abs(P[nid][:3, :3] - ref.rotation).max()
            assert dp <= 1e-9 and dR <= 1e-9, f"{rel}: link {name}: position {dp:.1e} m, rotation {dR:.1e}"
