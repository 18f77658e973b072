"""Collision avoidance: shapes, compiled distances, allowed-collision matrix, inequality rows, step projection.

    from cinegen_app.collision import node_shapes, allowed_collision_matrix, pack, evaluate, project_step
"""

from .acm import CollisionMatrix, allowed_collision_matrix, format_matrix
from .bundle import CollisionArrays, pack
from .projection import project_step
from .rows import RowsResult, collision_rows, evaluate
from .shapes import fit_points, node_shapes

__all__ = ["node_shapes", "fit_points", "CollisionMatrix", "allowed_collision_matrix", "format_matrix",
           "CollisionArrays", "pack", "collision_rows", "evaluate", "RowsResult", "project_step"]
