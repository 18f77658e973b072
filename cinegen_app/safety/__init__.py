"""Singularities ahead: manipulability ellipsoid, time-to-singularity look-ahead, velocity scaling.

    from cinegen_app.safety import manipulability_ellipsoid, predict_singularity, scale_increment

Every function takes a plain Jacobian (or a function of q returning one): a serial arm's task
Jacobian, or a closed-loop robot's task Jacobian on its loop-constrained motions.
"""

from .ellipsoid import Ellipsoid, manipulability_ellipsoid
from .guard import DragVelocity, SingularityGuard
from .lookahead import Prediction, predict_singularity
from .scaling import MODES, scale_factor, scale_increment

__all__ = ["DragVelocity", "SingularityGuard", "Ellipsoid", "manipulability_ellipsoid", "Prediction", "predict_singularity", "MODES",
           "scale_factor", "scale_increment"]
