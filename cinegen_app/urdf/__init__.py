"""URDF and xacro: read, convert to CINEGEN robots, export, include in RAFF, find library robots."""

from .converting import document_from_urdf, load_urdf, node_names, robot_from_urdf
from .export import document_to_urdf, robot_to_urdf
from .include import UrdfTree, merge_urdf_tree
from .reading import parse_urdf, read_urdf

__all__ = ["load_urdf", "read_urdf", "parse_urdf", "robot_from_urdf", "document_from_urdf", "node_names",
           "robot_to_urdf", "document_to_urdf", "merge_urdf_tree", "UrdfTree"]
