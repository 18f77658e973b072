"""Geometry without viser: meshes, NFF, URDF visuals and their display copies, the plates of closed chains, placement.

Meshes loaded and generated per node (`meshes`), the NFF reader (`nff`), URDF visuals with their
display copies (`visuals`, `decimate`), the RAFF plates of closed chains (`plates`) and where
several robots stand in one scene (`placement`). The scene draws these; the collision shapes are
built from them.
"""
