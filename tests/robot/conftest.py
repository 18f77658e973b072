"""Puts tests/robot/ on sys.path so the robot tests can `import robot_helpers`."""

from __future__ import annotations

import os
import sys

_HERE = os.path.dirname(os.path.abspath(__file__))
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)
