"""Library robots from URDF packages installed offline: the 68 robots of the `example-robot-data` wheel.

    robots_dir()          # example-robot-data's robots/ folder, or None when not installed
    urdf_path("panda")    # the Panda's URDF (FileNotFoundError saying how to install it)
    load_library_robot("panda")   # its Document, with a gizmo on each end (the tool frame) to drag
    library_name("panda-urdf")    # "panda": a `cinegen serve` argument naming a library robot
    installed()                   # the names whose URDF is installed (["a1", "alex_nub_hands", ...])
    installed_by_group()          # the same in dropdown order: arms, hands, legged, humanoids...
    label("panda")                # "panda (URDF)": its entry in the app's "Robot" dropdown

Every robot of example-robot-data that loads is here, in a group (GROUPS); its gizmos go on the
links `LIBRARY[name].gizmos` names, else on the ends `ends.end_nodes` finds (tool frames, hands,
feet). tests/urdf/test_every_library_urdf.py checks that the table covers every file.

Command line: `python -m cinegen_app.urdf.library panda` prints the URDF path (exit 1 with the
install hint when the package is missing), for `make run ROBOT=panda-urdf`;
`python -m cinegen_app.urdf.library --list` prints every name with its group.
"""

from __future__ import annotations

import os
import sys
from importlib import metadata
from pathlib import Path
from typing import NamedTuple

from ..model import Document, SensorConstraint, SensorSpec

__all__ = ["LIBRARY", "GROUPS", "LibraryRobot", "robots_dir", "urdf_path", "load_library_robot", "library_name",
           "installed", "installed_by_group", "label", "INSTALL_HINT"]


class LibraryRobot(NamedTuple):
    path: str  # the URDF inside example-robot-data's robots/
    group: str  # one of GROUPS
    gizmos: tuple[str, ...] = ()  # the links gizmos drive; () = the ends the tree has (ends.py)


#: The groups of the "Robot" dropdown, in its order.
GROUPS = ("arms", "hands", "legged", "humanoids", "mobile manipulators", "aerial")

# the reduced Talos moves one jaw joint of each gripper: the gizmos go on the grippers' bases
_TALOS_REDUCED = ("gripper_left_base_link", "gripper_right_base_link", "left_sole_link", "right_sole_link")

_ERD = {  # group -> {name: (URDF path, explicit gizmo links)}; explicit where the ends rule picks a jaw
    "arms": {
        "panda": ("panda_description/urdf/panda.urdf", ("panda_hand_tcp",)),
        "panda_collision": ("panda_description/urdf/panda_collision.urdf", ("panda_hand_tcp",)),
        "ur3": ("ur_description/urdf/ur3_robot.urdf", ("tool0",)),
        "ur3_joint_limited": ("ur_description/urdf/ur3_joint_limited_robot.urdf", ("tool0",)),
        "ur3_gripper": ("ur_description/urdf/ur3_gripper.urdf", ("tool0",)),
        "ur5": ("ur_description/urdf/ur5_robot.urdf", ("tool0",)),
        "ur5_joint_limited": ("ur_description/urdf/ur5_joint_limited_robot.urdf", ("tool0",)),
        "ur5_gripper": ("ur_description/urdf/ur5_gripper.urdf", ("tool0",)),
        "ur10": ("ur_description/urdf/ur10_robot.urdf", ("tool0",)),
        "ur10_joint_limited": ("ur_description/urdf/ur10_joint_limited_robot.urdf", ("tool0",)),
        "xarm7": ("xarm_description/urdf/xarm7.urdf", ()),
        "z1": ("z1_description/urdf/z1.urdf", ("gripperStator",)),
        "kinova": ("kinova_description/robots/kinova.urdf", ()),
        "so100": ("so_arm_description/urdf/so100.urdf", ("gripper",)),
        "so101": ("so_arm_description/urdf/so101.urdf", ("gripper_frame_link",)),
        "talos_left_arm": ("talos_data/robots/talos_left_arm.urdf", ("gripper_left_base_link",)),
        "finger_edu": ("finger_edu_description/robots/finger_edu.urdf", ()),
        "double_pendulum": ("double_pendulum_description/urdf/double_pendulum.urdf", ()),
        "double_pendulum_continuous": ("double_pendulum_description/urdf/double_pendulum_continuous.urdf", ()),
        "double_pendulum_simple": ("double_pendulum_description/urdf/double_pendulum_simple.urdf", ()),
        "asr_twodof": ("asr_twodof_description/urdf/TwoDofs.urdf", ()),
    },
    "hands": {
        "allegro_left_hand": ("allegro_hand_description/urdf/allegro_left_hand.urdf", ()),
        "allegro_right_hand": ("allegro_hand_description/urdf/allegro_right_hand.urdf", ()),
    },
    "legged": {
        "a1": ("a1_description/urdf/a1.urdf", ()),
        "anymal_b": ("anymal_b_simple_description/robots/anymal.urdf", ()),
        "anymal_c": ("anymal_c_simple_description/urdf/anymal.urdf", ()),
        "b1": ("b1_description/urdf/b1.urdf", ()),
        "go1": ("go1_description/urdf/go1.urdf", ()),
        "go2": ("go2_description/urdf/go2.urdf", ()),
        "hyq": ("hyq_description/robots/hyq_no_sensors.urdf", ()),
        "laikago": ("laikago_description/urdf/laikago.urdf", ()),
        "solo": ("solo_description/robots/solo.urdf", ()),
        "solo12": ("solo_description/robots/solo12.urdf", ()),
        "quadruped": ("quadruped_description/urdf/quadruped.urdf", ()),
        "bolt": ("bolt_description/robots/bolt.urdf", ()),
        "alexander_lower_body": ("alexander_description/urdf/alexander_v1.lowerBodyOnly.urdf", ()),
    },
    "humanoids": {
        "talos_full": ("talos_data/robots/talos_full_v2.urdf", ()),
        "talos_full_box": ("talos_data/robots/talos_full_v2_box.urdf", ()),
        "talos_reduced": ("talos_data/robots/talos_reduced.urdf", _TALOS_REDUCED),
        "talos_reduced_box": ("talos_data/robots/talos_reduced_box.urdf", _TALOS_REDUCED),
        "talos_reduced_corrected": ("talos_data/robots/talos_reduced_corrected.urdf", _TALOS_REDUCED),
        "g1": ("g1_description/urdf/g1_29dof_rev_1_0.urdf", ()),
        "g1_with_hand": ("g1_description/urdf/g1_29dof_with_hand_rev_1_0.urdf", ()),
        "icub": ("icub_description/robots/icub.urdf", ()),
        "icub_reduced": ("icub_description/robots/icub_reduced.urdf", ()),
        "romeo": ("romeo_description/urdf/romeo.urdf", ()),
        "romeo_small": ("romeo_description/urdf/romeo_small.urdf", ()),
        "romeo_laas_small": ("romeo_description/urdf/romeo_laas_small.urdf", ()),
        "alex_nub_hands": ("alex_description/urdf/alex_nub_hands.urdf", ()),
        "alex_psyonic_hands": ("alex_description/urdf/alex_psyonic_hands.urdf", ()),
        "alex_sake_hands": ("alex_description/urdf/alex_sake_hands.urdf", ()),
        "baxter": ("baxter_description/urdf/baxter.urdf", ()),
        "human": ("human_description/robots/human.urdf", ()),
        "simple_humanoid": ("simple_humanoid_description/urdf/simple_humanoid.urdf", ()),
        "simple_humanoid_classical": ("simple_humanoid_description/urdf/simple_humanoid_classical.urdf", ()),
    },
    "mobile manipulators": {
        "tiago": ("tiago_description/robots/tiago.urdf", ()),
        "tiago_dual": ("tiago_description/robots/tiago_dual.urdf", ()),
        "tiago_no_hand": ("tiago_description/robots/tiago_no_hand.urdf", ()),
        "tiago_pro": ("tiago_pro_description/robots/tiago_pro.urdf", ()),
        "pr2": ("pr2_description/urdf/pr2.urdf", ()),
        "anymal_kinova": ("anymal_b_simple_description/robots/anymal-kinova.urdf", ()),
        "b1_z1": ("b1_description/urdf/b1-z1.urdf", ("FR_foot", "FL_foot", "RR_foot", "RL_foot", "gripperStator")),
        "centauro": ("centauro_description/urdf/centauro.urdf", ()),
    },
    "aerial": {
        "hextilt": ("hextilt_description/urdf/hextilt_flying_arm_5.urdf", ()),
        "borinot": ("borinot_description/urdf/borinot_flying_arm_2.urdf", ()),
        "iris": ("iris_description/robots/iris.urdf", ()),
        "iris_simple": ("iris_description/robots/iris_simple.urdf", ()),
        "quadrotor": ("hector_description/robots/quadrotor_base.urdf", ()),
    },
}

#: name -> LibraryRobot(URDF path inside example-robot-data's robots/, group, gizmo links), in group order
LIBRARY: dict[str, LibraryRobot] = {name: LibraryRobot(rel, group, gizmos)
                                    for group in GROUPS for name, (rel, gizmos) in _ERD[group].items()}

INSTALL_HINT = "pip install 'cinegen_app[robots]' (the example-robot-data wheel, about 130 MB)"


def robots_dir() -> Path | None:
    """The robots/ folder of example-robot-data (env EXAMPLE_ROBOT_DATA_ROBOTS overrides), or None."""
    env = os.environ.get("EXAMPLE_ROBOT_DATA_ROBOTS")
    if env:
        return Path(env) if Path(env).is_dir() else None
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    p = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    return p if p.is_dir() else None


def urdf_path(name: str) -> Path:
    """The URDF of library robot `name` (KeyError for an unknown name, FileNotFoundError if not installed)."""
    name = name.removesuffix("-urdf")
    if name not in LIBRARY:
        raise KeyError(f"no library robot {name!r} (`python -m cinegen_app.urdf.library --list` names "
                       f"the {len(LIBRARY)} known ones)")
    root = robots_dir()
    if root is None:
        raise FileNotFoundError(f"library robot {name!r} needs example-robot-data: {INSTALL_HINT}")
    path = root / LIBRARY[name].path
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing from example-robot-data")
    return path


def library_name(arg: str) -> str | None:
    """The library name an argument like `panda-urdf` (or `panda`) names, else None."""
    name = str(arg).removesuffix("-urdf")
    return name if name in LIBRARY else None


def installed() -> list[str]:
    """The library robots whose URDF is installed, sorted ([] without example-robot-data)."""
    return sorted(installed_by_group())


def installed_by_group() -> list[str]:
    """The installed library robots in dropdown order: by group (GROUPS), then as LIBRARY lists them."""
    root = robots_dir()
    if root is None:
        return []
    return [n for n, entry in LIBRARY.items() if (root / entry.path).is_file()]


def label(name: str) -> str:
    """The dropdown entry of library robot `name`."""
    return f"{name.removesuffix('-urdf')} (URDF)"


def load_library_robot(name: str) -> Document:
    """The library robot as a Document, a gizmo (sensors 1, 2...) on each of its ends to drag it by."""
    from .converting import load_urdf, node_names
    from .ends import end_nodes

    name = name.removesuffix("-urdf")
    doc = load_urdf(urdf_path(name))
    robot = next(iter(doc.robots.values()))
    names = node_names(robot)
    wanted = LIBRARY[name].gizmos
    nodes = [names[n] for n in wanted if n in names] if wanted else end_nodes(robot)
    for k, node in enumerate(nodes, start=1):
        doc.sensors[k] = SensorSpec(id=k, device="gizmo")
        robot.sensor_constraints.append(SensorConstraint(node=node, sensors=(0, k)))
    return doc


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv == ["--list"]:
        have = set(installed())
        for name, entry in LIBRARY.items():
            print(f"{name}-urdf\t{entry.group}" + ("" if name in have else "\t(not installed)"))
        return 0
    if len(argv) != 1:
        print("usage: python -m cinegen_app.urdf.library NAME   (python -m cinegen_app.urdf.library --list: "
              "the names)", file=sys.stderr)
        return 2
    try:
        print(urdf_path(argv[0]))
    except (KeyError, FileNotFoundError) as e:
        print(f"error: {e.args[0]}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
