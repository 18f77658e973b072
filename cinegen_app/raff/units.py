"""RAFF numbers: file units (mm, degrees) to SI, and the bounds a value must respect."""

from __future__ import annotations

import math
from fractions import Fraction

#: Deepest brace nesting accepted (a valid file needs 4: robot > link > collision > capsule).
MAX_DEPTH = 16
#: Largest length accepted, in mm (1 km).
MAX_LENGTH_MM = 1e6
#: Largest angle accepted, in degrees.
MAX_ANGLE_DEG = 1e5
#: Longest number token accepted (characters).
MAX_NUMBER_CHARS = 64
#: Largest id, sensor number, or baud rate.
MAX_INT = 2**31 - 1
#: Numbers longer than this are converted exactly (rational arithmetic) instead
#: of through a float; the writer relies on it to round-trip every float.
EXACT_ABOVE_CHARS = 24

DEG = math.pi / 180.0
_DEG_EXACT = Fraction(DEG)


def to_si(text: str, unit: str) -> float:
    """Convert a number as written in a RAFF file to SI. unit: 'mm' or 'deg'.

    Short numbers go through float (`float(s) / 1000`, `float(s) * DEG`); long ones
    (more than EXACT_ABOVE_CHARS characters) are converted exactly, then rounded once.
    """
    if len(text) > EXACT_ABOVE_CHARS:
        q = Fraction(text)
        return float(q / 1000 if unit == "mm" else q * _DEG_EXACT)
    v = float(text)
    return v / 1000.0 if unit == "mm" else v * DEG
