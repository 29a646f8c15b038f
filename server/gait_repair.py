"""Gait repair: move the critical-point angles, within a bound, to keep the ZMP inside.

The thesis's robot marched in place but fell whenever it walked (section 9.3). Our model
shows why: the ZMP leaves the support polygon in the late single supports. This module
searches for the smallest change to Table 4-1 that maximises the walk's minimum ZMP
margin, keeping what makes it the same gait:

* the phases, the critical times and the support schedule are untouched, so the feet
  touch down and lift off exactly when they did;
* the first and last critical points (standing on both feet) are untouched;
* every other leg angle moves at most `bound_deg`, every interior trunk knot (θT1', the
  lateral trunk swing) at most `trunk_bound_deg`, and neither past its joint's limits.

The minimum over samples is not smooth, so it is solved in its epigraph form with scipy's
SLSQP: maximise s subject to margin_i(Δ) ≥ s at every sample i, plus a small penalty on
|Δ|² that leaves unneeded angles alone. The constraint Jacobian comes from forward
differences of the walk solver itself (`solve_gait`, the function the API calls), one
solve per angle. Every solve is the real walk; the best one seen is the answer, so a
cancelled run still returns an improvement.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from robot_description import RobotParameters
from robot_description.denavit_hartenberg import CHAIN_JOINTS
from server.errors import GaitError
from server.gait_spec import ANGLE_ROWS, GaitSpec, gait_from_dict
from server.solver import GaitSolution, solve_gait

# The search samples the walk at this rate: the margin varies over tenths of a second,
# and a coarse solve costs less than half of one at the scene's 100 Hz.
SEARCH_RATE_HZ = 25.0
ANGLE_DECIMALS = 1  # Table 4-1's precision (0.1°), and the panel's slider step
_DIFFERENCE_STEP_DEG = 0.05
_SEARCH_UNIT_DEG = 10.0
_FAILED_MARGIN_MM = -1000.0  # an unrealisable gait: far worse than any walk
# A change of 10° on every angle costs this much margin, in [mm]: enough to
# leave angles that do not help at their values, small beside the margins at stake.
_CHANGE_PENALTY_MM = 0.5
MAX_ITERATIONS = 60
_FIRST_RADIUS_DEG = 2.5
_STAGE_ITERATIONS = 4
_STAGE_GAIN_MM = 0.5  # a stage that gains less shrinks the trust region
_LAST_RADIUS_DEG = 0.2  # below the table's resolution, a stage can change nothing


class RepairCancelledError(Exception):
    """Raised inside the search when its caller asks it to stop."""


@dataclass(frozen=True)
class RepairSettings:
    """How far the repair may move the gait, and how long it may search."""

    bound_deg: float = 10.0
    trunk_bound_deg: float = 15.0
    max_iterations: int = 25

    def __post_init__(self) -> None:
        for name in ("bound_deg", "trunk_bound_deg"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 <= value <= 45.0):
                raise GaitError(f"{name} must be between 0 and 45 degrees, got {value}")
        if not 1 <= self.max_iterations <= MAX_ITERATIONS:
            raise GaitError(
                f"max_iterations must be between 1 and {MAX_ITERATIONS}, got {self.max_iterations}"
            )


@dataclass(frozen=True)
class AngleChange:
    """One critical-point angle the repair moved, in the thesis's degrees."""

    label: str
    row: str
    before_deg: float
    after_deg: float


@dataclass(frozen=True)
class RepairResult:
    """The repaired gait and the walk before and after (both solved at the caller's rate)."""

    gait: GaitSpec
    before: GaitSolution
    after: GaitSolution
    changes: tuple[AngleChange, ...]
    iterations: int
    evaluations: int
    seconds: float
    cancelled: bool
    improved: bool
    message: str

    def to_json_dict(self) -> dict[str, Any]:
        """The response of `POST /api/gait/repair`."""

        def balance(solution: GaitSolution) -> dict[str, Any]:
            keys = ("min_margin_m", "min_margin_t_s", "min_margin_phase", "zmp_inside_fraction")
            return {key: solution.summary[key] for key in keys}

        return {
            "gait": self.gait.to_dict(),
            "before": balance(self.before),
            "after": balance(self.after),
            "changes": [
                {
                    "critical_point": c.label,
                    "row": c.row,
                    "before_deg": c.before_deg,
                    "after_deg": c.after_deg,
                }
                for c in self.changes
            ],
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "seconds": self.seconds,
            "cancelled": self.cancelled,
            "improved": self.improved,
            "message": self.message,
        }


@dataclass(frozen=True)
class _Variable:
    """One angle the search may move: where it sits in the table, and its range."""

    point: int
    row: int  # 0..5 the leg angles θ1'..θ6', 6 the trunk θT1'
    start_deg: float
    lower_deg: float
    upper_deg: float


def _thesis_limits(params: RobotParameters) -> list[tuple[float, float]]:
    """Each thesis row's joint limits in the thesis's sign, in [deg]."""
    limits = []
    for joint, sign in CHAIN_JOINTS["left"]:
        limit = getattr(params.joints, joint)
        bounds = sorted((sign * limit.lower_deg, sign * limit.upper_deg))
        limits.append((bounds[0], bounds[1]))
    return limits


def _variables(
    params: RobotParameters, spec: GaitSpec, settings: RepairSettings
) -> list[_Variable]:
    limits = _thesis_limits(params)
    variables = []
    for k, point in enumerate(spec.critical_points[1:-1], start=1):
        values = [*point.theta_deg, point.theta_t1_deg]
        for row, value in enumerate(values):
            if value is None:
                continue
            bound = settings.trunk_bound_deg if row == 6 else settings.bound_deg
            low, high = limits[row]
            lower, upper = max(value - bound, low), min(value + bound, high)
            if upper - lower > 1e-9:
                variables.append(_Variable(k, row, value, lower, upper))
    return variables


def _gait_with(spec: GaitSpec, variables: list[_Variable], angles_deg: np.ndarray) -> GaitSpec:
    data = spec.to_dict()
    for variable, value in zip(variables, angles_deg, strict=True):
        point = data["critical_points"][variable.point]
        if variable.row == 6:
            point["theta_t1_deg"] = float(value)
        else:
            point["theta_deg"][variable.row] = float(value)
    return gait_from_dict(data)


class _Search:
    """The walk's margins as a function of the angles: counted, cached, watched for a stop.

    Two walks are kept: the best seen by the coarse search (`best_*`), and the best that
    was checked at the caller's rate with its angles rounded to the table's precision
    (`accepted_*`). Only an accepted gait is ever returned: a coarse walk can miss a sole
    grazing the ground between its samples.
    """

    def __init__(
        self,
        params: RobotParameters,
        spec: GaitSpec,
        variables: list[_Variable],
        before: GaitSolution,
        rate_hz: float,
        progress: Callable[[float, str], None] | None,
        should_stop: Callable[[], bool],
        iterations: int,
    ) -> None:
        self.params, self.spec, self.variables = params, spec, variables
        self.rate_hz = rate_hz
        self.progress, self.should_stop = progress, should_stop
        self.max_iterations = iterations
        self.start = np.array([v.start_deg for v in variables])
        self.lower = np.array([v.lower_deg for v in variables])
        self.upper = np.array([v.upper_deg for v in variables])
        self.evaluations = 0
        self.iterations = 0
        self._cache: dict[bytes, np.ndarray | None] = {}
        start_margins = self.margins_mm(np.zeros(len(variables)))
        if start_margins is None:
            raise GaitError("the gait to repair does not solve; fix it first")
        # The schedule is fixed, so every walk has the same samples.
        self.samples = len(start_margins)
        self.best_deg, self.best_margin_mm = self.start, float(start_margins.min())
        self.accepted_deg = self.start
        self.accepted: GaitSolution = before

    @property
    def accepted_margin_mm(self) -> float:
        return 1000.0 * self.accepted.summary["min_margin_m"]

    def angles(self, u: np.ndarray) -> np.ndarray:
        """Angles in [deg] from the change u in search units."""
        return np.clip(self.start + u * _SEARCH_UNIT_DEG, self.lower, self.upper)

    def margins_mm(self, u: np.ndarray) -> np.ndarray | None:
        """Every sample's ZMP margin in [mm] at the change u; None if the walk is refused."""
        key = np.asarray(u, dtype=float).tobytes()
        if key not in self._cache:
            if self.should_stop():
                raise RepairCancelledError
            angles = self.angles(u)
            margins = None
            with contextlib.suppress(GaitError):
                gait = _gait_with(self.spec, self.variables, angles)
                margins = 1000.0 * solve_gait(self.params, gait, SEARCH_RATE_HZ).margin
            self.evaluations += 1
            if margins is not None and self._cache and margins.min() > self.best_margin_mm:
                self.best_margin_mm, self.best_deg = float(margins.min()), angles
            if len(self._cache) > 4 * len(self.variables):
                self._cache.clear()
            self._cache[key] = margins
            self._report()
        return self._cache[key]

    def constraint_margins_mm(self, u: np.ndarray) -> np.ndarray:
        """As `margins_mm`, with a refused walk far below any real margin (SLSQP backs off)."""
        margins = self.margins_mm(u)
        return np.full(self.samples, _FAILED_MARGIN_MM) if margins is None else margins

    def jacobian_mm(self, u: np.ndarray) -> np.ndarray:
        """d margin_i / d u_j by one-sided differences: forward, else backward, else 0.

        A column is 0 where the walk is refused on both sides of u: that angle cannot
        move from here, so the step leaves it.
        """
        base = self.margins_mm(u)
        columns = np.zeros((self.samples, len(u)))
        if base is None:
            return columns
        angles = self.angles(u)
        step = _DIFFERENCE_STEP_DEG / _SEARCH_UNIT_DEG
        for j in range(len(u)):
            directions = (1.0, -1.0)
            if angles[j] + _DIFFERENCE_STEP_DEG > self.upper[j]:
                directions = (-1.0, 1.0)
            for direction in directions:
                shifted = u.copy()
                shifted[j] += direction * step
                margins = self.margins_mm(shifted)
                if margins is not None:
                    columns[:, j] = (margins - base) / (direction * step)
                    break
        return columns

    def accept_best(self) -> float:
        """Check the coarse search's best at the caller's rate; keep it if it is better.

        Returns the gain of the accepted minimum margin in [mm] (0 if refused or worse);
        a refused or worse best is forgotten, so the search resumes from the accepted one.
        """
        rounded = np.clip(
            np.round(self.best_deg, ANGLE_DECIMALS),
            self.lower,
            self.upper,
        )
        before = self.accepted_margin_mm
        if not np.array_equal(rounded, self.accepted_deg):
            with contextlib.suppress(GaitError):
                gait = _gait_with(self.spec, self.variables, rounded)
                solution = solve_gait(self.params, gait, self.rate_hz)
                if solution.summary["min_margin_m"] > self.accepted.summary["min_margin_m"]:
                    self.accepted, self.accepted_deg = solution, rounded
        gain = self.accepted_margin_mm - before
        if gain <= 0.0:
            margins = self.margins_mm((self.accepted_deg - self.start) / _SEARCH_UNIT_DEG)
            self.best_deg = self.accepted_deg
            self.best_margin_mm = float(margins.min()) if margins is not None else -np.inf
        return gain

    def _report(self) -> None:
        if self.progress is None or not hasattr(self, "accepted"):
            return
        per_iteration = len(self.variables) + 2
        within = (self.evaluations % per_iteration) / per_iteration
        done = min(self.iterations + within, self.max_iterations) / self.max_iterations
        self.progress(
            done,
            f"iteration {min(self.iterations + 1, self.max_iterations)} of "
            f"{self.max_iterations}: minimum margin {self.accepted_margin_mm:+.1f} mm so far "
            f"({self.evaluations} walks solved)",
        )


def _trust_region_search(search: _Search, max_iterations: int) -> None:
    """SLSQP on the epigraph problem, a few iterations at a time inside a trust region.

    The margins are far from linear over the whole bound: SLSQP left alone jumps to the
    bounds' corners, where the walk is refused, and gives up. So each stage searches a box
    of `radius` about the accepted gait (within the user's bound); the box grows after a
    stage that gains and shrinks after one that does not.
    """
    n = len(search.variables)
    penalty = _CHANGE_PENALTY_MM / n
    lower = (search.lower - search.start) / _SEARCH_UNIT_DEG
    upper = (search.upper - search.start) / _SEARCH_UNIT_DEG

    # z = (u, s): the changes in search units, then the margin s to maximise, in [mm].
    def objective(z):
        return -z[-1] + penalty * float(z[:-1] @ z[:-1])

    def objective_gradient(z):
        return np.concatenate([2.0 * penalty * z[:-1], [-1.0]])

    def constraints(z):
        return search.constraint_margins_mm(z[:-1]) - z[-1]

    def constraints_jacobian(z):
        jac = search.jacobian_mm(z[:-1])
        return np.hstack([jac, -np.ones((jac.shape[0], 1))])

    def count_iteration(_z):
        search.iterations += 1

    radius = _FIRST_RADIUS_DEG / _SEARCH_UNIT_DEG
    widest = float(np.max(upper - lower))
    while search.iterations < max_iterations and radius * _SEARCH_UNIT_DEG >= _LAST_RADIUS_DEG:
        centre = (search.accepted_deg - search.start) / _SEARCH_UNIT_DEG
        box = list(
            zip(np.maximum(lower, centre - radius), np.minimum(upper, centre + radius), strict=True)
        )
        minimize(
            objective,
            np.concatenate([centre, [search.best_margin_mm]]),
            jac=objective_gradient,
            method="SLSQP",
            bounds=[*box, (None, None)],
            constraints={"type": "ineq", "fun": constraints, "jac": constraints_jacobian},
            callback=count_iteration,
            options={
                "maxiter": min(_STAGE_ITERATIONS, max_iterations - search.iterations),
                "ftol": 1e-3,
            },
        )
        gained = search.accept_best()
        radius = min(radius * 2.0 if gained > _STAGE_GAIN_MM else radius / 2.0, widest)


def repair_gait(
    params: RobotParameters,
    spec: GaitSpec,
    settings: RepairSettings = RepairSettings(),  # frozen, so a safe default
    rate_hz: float = 100.0,
    progress: Callable[[float, str], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
) -> RepairResult:
    """Maximise the walk's minimum ZMP margin by bounded changes of the critical points.

    Args:
        params: The robot.
        spec: The gait to repair; it must solve.
        settings: The bounds of the change and the search's length.
        rate_hz: Rate of the walk the before and after figures are measured on, in [Hz].
        progress: Called with (fraction done, what is happening) as the search goes.
        should_stop: Polled before every walk solve; True ends the search early with the
            best gait found so far.

    Raises:
        GaitError: the gait to repair does not solve, or the settings are out of range.
    """
    started = time.perf_counter()
    before = solve_gait(params, spec, rate_hz)
    variables = _variables(params, spec, settings)
    search = _Search(
        params, spec, variables, before, rate_hz, progress, should_stop, settings.max_iterations
    )
    cancelled = False
    if variables:
        try:
            _trust_region_search(search, settings.max_iterations)
        except RepairCancelledError:
            cancelled = True
    after = search.accepted
    improved = after.summary["min_margin_m"] > before.summary["min_margin_m"]
    gait = after.spec if improved else spec
    changes = tuple(
        AngleChange(
            label=spec.critical_points[v.point].label,
            row=ANGLE_ROWS[v.row],
            before_deg=v.start_deg,
            after_deg=float(value),
        )
        for v, value in zip(variables, search.accepted_deg, strict=True)
        if improved and abs(value - v.start_deg) > 1e-9
    )
    b, a = before.summary["min_margin_m"], after.summary["min_margin_m"]
    stopped = "cancelled; best so far" if cancelled else "done"
    message = (
        f"{stopped}: minimum ZMP margin {1000 * b:+.1f} mm → {1000 * a:+.1f} mm, "
        f"{len(changes)} angles changed, {search.evaluations} walks solved"
        if improved
        else f"{stopped}: no change within the bounds raises the minimum ZMP margin "
        f"({1000 * b:+.1f} mm); the gait is unchanged"
    )
    return RepairResult(
        gait=gait,
        before=before,
        after=after if improved else before,
        changes=changes,
        iterations=search.iterations,
        evaluations=search.evaluations,
        seconds=time.perf_counter() - started,
        cancelled=cancelled,
        improved=improved,
        message=message,
    )
