"""Manipulability ellipsoid of a link (translation or rotation part) from the SVD of its Jacobian.

The image of the unit ball of joint velocities, {J qdot : |qdot| <= 1}, is an ellipsoid whose
axes are the left singular vectors U of J and whose radii are the singular values (Yoshikawa,
"Manipulability of robotic mechanisms", IJRR 4(2), 1985). For a 6-row Jacobian
[linear; angular] the translation part uses rows 0-2 (m per rad), the rotation part rows 3-5
(rad per rad). The Jacobian is taken as given (base frame, loop-constrained for closed-loop
robots: e.g. `kinematics.analysis.task_jacobian` rows).

For display the radii are scaled so the longest axis is `length` metres and no axis is drawn
thinner than `floor` x `length` (a flat ellipsoid stays visible as a disc): shapes are compared
at a glance, the true radii stay in `radii`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Ellipsoid", "manipulability_ellipsoid", "PARTS"]

PARTS = ("translation", "rotation")


@dataclass
class Ellipsoid:
    """axes: (3, 3) unit axes as columns (a rotation, det +1), longest first; radii: the singular
    values (0 for missing ranks); display_radii: scaled for drawing (m); part: PARTS entry."""

    axes: np.ndarray
    radii: np.ndarray
    display_radii: np.ndarray
    part: str

    @property
    def volume_measure(self) -> float:
        """Product of the radii (Yoshikawa's manipulability of this part)."""
        return float(np.prod(self.radii))


def manipulability_ellipsoid(J, part: str = "translation", length: float = 0.1,
                             floor: float = 0.05) -> Ellipsoid:
    """The ellipsoid of `part` of J ((6, n) [linear; angular], or (3, n) of that part)."""
    J = np.asarray(J, dtype=float)
    if part not in PARTS:
        raise ValueError(f"ellipsoid part must be one of {PARTS}, not {part!r}")
    if J.ndim != 2 or J.shape[0] not in (3, 6) or not np.isfinite(J).all():
        raise ValueError(f"need a finite (6, n) or (3, n) Jacobian, got shape {J.shape}")
    if J.shape[0] == 6:
        J = J[:3] if part == "translation" else J[3:]
    elif part == "rotation":
        raise ValueError("a (3, n) Jacobian has no rotation part: pass the (6, n) one")
    if J.shape[1] == 0:
        U, s = np.eye(3), np.zeros(3)
    else:
        U, s, _ = np.linalg.svd(J, full_matrices=True)
        s = np.concatenate([s, np.zeros(3 - s.size)])
    if np.linalg.det(U) < 0:
        U = U.copy()
        U[:, 2] *= -1.0
    top = float(s[0])
    disp = np.full(3, floor * length) if top <= 0 else np.maximum(s / top * length, floor * length)
    return Ellipsoid(U, s, disp, part)
