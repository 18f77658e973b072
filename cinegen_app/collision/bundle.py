"""Flat arrays of a robot's collision model (shapes, obstacles, checked pairs) for the kernels.

    arrays = pack(kin, shapes, obstacles, self_pairs)

`CollisionArrays` fields (S shapes, O obstacles, P pairs), all contiguous numpy arrays:
    snode[S]     int64   tree index (`kin.index`) of the node carrying the shape
    sp[S,2,3]    float64 segment ends in the node frame (a sphere: both ends its centre), m
    srad[S]      float64 radius, m
    okind[O]     int64   0 box, 1 sphere, 2 capsule (axis along the obstacle's z)
    opose[O,3,4] float64 placement in the robot's base frame
    osize[O,3]   float64 box half extents; sphere (radius, 0, 0); capsule (half length, radius, 0)
    pa[P]        int64   first shape of the pair (a moving shape)
    pb[P]        int64   second shape (ptype 0) or obstacle index (ptype 1)
    ptype[P]     int64   0 self-collision shape pair, 1 shape-obstacle pair
    pnode[P,2]   int64   node ids of the pair (-1 for an obstacle), for display and reports
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..model import CollisionShape, Obstacle
from .shapes import obstacle_pose, obstacle_size

__all__ = ["CollisionArrays", "pack", "OBSTACLE_CODES", "moving_nodes"]

OBSTACLE_CODES = {"box": 0, "sphere": 1, "capsule": 2}


class CollisionArrays(NamedTuple):
    snode: np.ndarray
    sp: np.ndarray
    srad: np.ndarray
    okind: np.ndarray
    opose: np.ndarray
    osize: np.ndarray
    pa: np.ndarray
    pb: np.ndarray
    ptype: np.ndarray
    pnode: np.ndarray
    obstacle_ids: tuple  # Obstacle.id per obstacle index
    shape_node: tuple  # node id per shape index

    @property
    def n_pairs(self) -> int:
        return int(self.pa.shape[0])


def moving_nodes(kin) -> set[int]:
    """Nodes moved by at least one joint (the others never change their distances)."""
    return {nid for nid in kin.nodes if kin.path(nid)}


def pack(kin, shapes: dict[int, list[CollisionShape]], obstacles: list[Obstacle] = (),
         self_pairs=()) -> CollisionArrays:
    """Flat arrays for `kin`: every shape, every obstacle, the shape pairs of the checked node
    pairs `self_pairs` ((a, b) node ids), and every moving shape against every obstacle."""
    snode, sp, srad, owner = [], [], [], []
    by_node: dict[int, list[int]] = {}
    for nid in sorted(shapes):
        if nid not in kin.index:
            raise ValueError(f"robot {kin.name!r}: collision shapes on unknown node {nid}")
        for s in shapes[nid]:
            by_node.setdefault(nid, []).append(len(snode))
            snode.append(kin.index[nid])
            p2 = s.p2 if s.kind == "capsule" else s.p1
            sp.append([s.p1, p2])
            srad.append(float(s.radius))
            owner.append(nid)
    okind = [OBSTACLE_CODES[o.kind] if o.kind in OBSTACLE_CODES else -1 for o in obstacles]
    opose = [obstacle_pose(o) for o in obstacles]
    osize = [obstacle_size(o) for o in obstacles]  # validates kind and size
    pa, pb, ptype, pnode = [], [], [], []
    for a, b in self_pairs:
        for i in by_node.get(a, []):
            for j in by_node.get(b, []):
                pa.append(i), pb.append(j), ptype.append(0), pnode.append((a, b))
    moving = moving_nodes(kin)
    for o in range(len(obstacles)):
        for nid, idx in by_node.items():
            if nid in moving:
                for i in idx:
                    pa.append(i), pb.append(o), ptype.append(1), pnode.append((nid, -1))
    i64 = np.int64
    return CollisionArrays(
        np.array(snode, dtype=i64), np.array(sp, dtype=float).reshape(-1, 2, 3),
        np.array(srad, dtype=float), np.array(okind, dtype=i64), np.array(opose, dtype=float).reshape(-1, 3, 4),
        np.array(osize, dtype=float).reshape(-1, 3), np.array(pa, dtype=i64), np.array(pb, dtype=i64),
        np.array(ptype, dtype=i64), np.array(pnode, dtype=i64).reshape(-1, 2),
        tuple(o.id for o in obstacles), tuple(owner))
