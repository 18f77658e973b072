"""The viser scene and GUI: with the commands that serve it, the only part of CINEGEN that imports viser."""
