"""The solver's options (`SolverOptions`: every threshold with its unit, a limit's options read and set through it) and its result (`SolveResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from .constraints import TARGET_CLIP_M
from .kernels import layout
from .limits import option_names

__all__ = ["SolverOptions", "SolveResult"]


@dataclass
class SolverOptions:
    """Every threshold of the solver, with its unit. Defaults are documented here once."""

    max_step_rad: float = 0.1  # rad: largest revolute motion per `step` (real-time tick)
    max_step_m: float = 0.02  # m: largest prismatic motion per `step`
    solve_max_step_rad: float = 0.5  # rad: the same bound inside `solve`
    solve_max_step_m: float = 0.1  # m
    tolerance_m: float = 1e-6  # m: target position error counted as converged
    tolerance_rad: float = 1e-6  # rad: target rotation error counted as converged
    loop_tolerance: float = 1e-9  # m and rad: loop closure error counted as closed
    translation_error_clamp_m: float = 0.1  # m: a farther target is approached this much per step
    rotation_error_clamp_rad: float = 0.5  # rad
    solve_translation_error_clamp_m: float = 1.0  # m: the same inside `solve` (fewer iterations)
    solve_rotation_error_clamp_rad: float = 3.2  # rad (above pi: no rotation clamp)
    rank_tolerance: float = 1e-10  # singular values below are exact zeros (redundant rows)
    singular_threshold: float = 0.02  # damping starts below this singular value (m or rad per rad|m)
    max_damping: float = 0.05  # lambda at a singular value of zero (targets), in `step`
    solve_max_damping: float = 0.001  # the same inside `solve` (smaller: fast convergence)
    error_damping: float = 0.0  # lambda^2 = this * |e|^2 (clamped target error) on every target singular value, in `step`
    solve_error_damping: float = 0.1  # the same inside `solve` (Levenberg-Marquardt: 0.1 = Chan's k 0.2)
    loop_max_damping: float = 0.005  # lambda at a singular value of zero (loop closures)
    nullspace_gain: float = 0.05  # fraction of (home - q) taken per step in the null space
    solve_nullspace_gain: float = 0.0  # the same inside `solve`
    limit_gain: float = 0.2  # fraction of the intrusion into the limit margin undone per step
    limit_margin: float = 0.05  # fraction of a joint's range pushed away from by the secondary task
    stall_ratio: float = 0.5  # solve stalls if the error norm is above this ratio of itself...
    stall_window: int = 10  # ...over this many iterations
    max_halvings: int = 10  # step halvings before a step is rejected
    max_corrections: int = 5  # Newton loop-closure corrections per step
    max_iterations: int = 200  # solve: iteration limit
    secondary: bool = True  # `step` uses the null-space objective (redundant robots)
    solve_secondary: bool = False  # `solve` too (off: minimum-norm steps, nearest solution)
    solve_normal_equations: bool = True  # `solve` with one priority level, no loops, no secondary:
    # the damped least squares by Cholesky of the normal equations, lambda^2 = solve_max_damping^2
    # + solve_error_damping |e|^2 on every direction (kernels/lean.py); False: the SVD step
    # (the options of the solver's limits are read and set here by name too: `_route`)

    def __setattr__(self, name, value):
        d = self.__dict__
        owner = None if name in _OWN else d.get("_routes", _NO_ROUTES).get(name)
        if owner is not None:
            setattr(owner, name, value)
        else:
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_version", d.get("_version", 0) + 1)

    def __getattr__(self, name):
        """A limit's option (`Solver.add_limit` routes its options' names here)."""
        owner = self.__dict__.get("_routes", _NO_ROUTES).get(name)
        if owner is None:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        return getattr(owner, name)

    def _route(self, options) -> None:
        """Read and set the fields of a limit's options object through these options by name."""
        routes = dict(self.__dict__.get("_routes", _NO_ROUTES))
        for name in option_names(options):
            if name in _OWN or name in routes:
                raise ValueError(f"limit option {name!r} is already a solver option or another limit's")
            routes[name] = options
        object.__setattr__(self, "_routes", routes)

    def vector(self, for_solve: bool = False) -> np.ndarray:
        o = np.zeros(layout.N_OPTS)
        o[layout.O_MAX_STEP_RAD] = self.solve_max_step_rad if for_solve else self.max_step_rad
        o[layout.O_MAX_STEP_M] = self.solve_max_step_m if for_solve else self.max_step_m
        o[layout.O_TOL_M] = self.tolerance_m
        o[layout.O_TOL_RAD] = self.tolerance_rad
        o[layout.O_LOOP_TOL] = self.loop_tolerance
        o[layout.O_CLAMP_M] = self.solve_translation_error_clamp_m if for_solve else self.translation_error_clamp_m
        o[layout.O_CLAMP_RAD] = self.solve_rotation_error_clamp_rad if for_solve else self.rotation_error_clamp_rad
        o[layout.O_ERR_DAMP] = self.solve_error_damping if for_solve else self.error_damping
        o[layout.O_RANK_TOL] = self.rank_tolerance
        o[layout.O_DAMP_EPS] = self.singular_threshold
        o[layout.O_DAMP_MAX] = self.solve_max_damping if for_solve else self.max_damping
        o[layout.O_LOOP_DAMP_MAX] = self.loop_max_damping
        o[layout.O_NULL_GAIN] = self.solve_nullspace_gain if for_solve else self.nullspace_gain
        o[layout.O_LIMIT_GAIN] = self.limit_gain
        o[layout.O_LIMIT_MARGIN] = self.limit_margin
        o[layout.O_STALL_RATIO] = self.stall_ratio
        o[layout.O_MAX_HALVINGS] = self.max_halvings
        o[layout.O_MAX_CORRECTIONS] = self.max_corrections
        o[layout.O_MAX_ITERATIONS] = self.max_iterations
        o[layout.O_STALL_WINDOW] = self.stall_window
        o[layout.O_TARGET_CLIP_M] = TARGET_CLIP_M
        o[layout.O_LEAN_SOLVE] = 1.0 if (for_solve and self.solve_normal_equations) else 0.0
        return o


_OWN = frozenset(f.name for f in fields(SolverOptions))  # the solver's own option names
_NO_ROUTES: dict = {}


@dataclass(slots=True)
class SolveResult:
    """What `Solver.step` / `Solver.solve` return.

    q: joint vector (order of kin.joints), always within limits and finite.
    status: "converged" | "stalled" | "limited" | "diverged" | "max_iterations".
      For `step`: "max_iterations" means the step made progress but is not there yet;
      "limited" that a joint limit clamped the motion; "stalled" that no step could reduce
      the error; "diverged" that the loops could not be kept closed.
    loop_error: worst loop error (max of m and rad), target_error: worst target error (max of m
    and rad), with the split in *_m / *_rad.
    singular_values: of the target Jacobian (declared dof, locked joints removed) projected on
    the loop constraints' null space, largest first.
    limited_joints: ids of joints clamped at a limit (during the step / any step of the solve).
    reports: {name: report} of every limit of the solver (`limits.Limit`), None for a limit not
    applied to the step; a report is also read as an attribute by its limit's name
    (`res.collision`).
    """

    q: np.ndarray
    status: str
    loop_error: float
    target_error: float
    singular_values: np.ndarray
    iterations: int
    target_error_m: float = 0.0
    target_error_rad: float = 0.0
    loop_error_m: float = 0.0
    loop_error_rad: float = 0.0
    limited_joints: list[int] = field(default_factory=list)
    worst_loop: object = None  # the LoopConstraint furthest from closing (None without loops)
    restarts: int = 0
    reports: dict = field(default_factory=dict)  # {limit name: its report, or None}

    def __getattr__(self, name):
        """A limit's report by the limit's name (only names of the solver's limits)."""
        if not name.startswith("_"):
            try:
                reports = object.__getattribute__(self, "reports")
            except AttributeError:  # not set yet (unpickling)
                reports = None
            if reports and name in reports:
                return reports[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def manipulability(self) -> float:
        """Product of the singular values (Yoshikawa's measure for the targeted dof)."""
        return float(np.prod(self.singular_values)) if self.singular_values.size else 0.0

    @property
    def condition_number(self) -> float:
        """Largest / smallest singular value (inf at a singularity)."""
        s = self.singular_values
        if not s.size or s[-1] <= 0.0:
            return float("inf")
        return float(s[0] / s[-1])
