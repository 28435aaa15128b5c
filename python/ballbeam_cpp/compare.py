"""Rate controllers against the optimum: :func:`compare` and its :class:`ComparisonReport`.

Each controller is run in a closed-loop simulation of the nonlinear model (C++ core,
CVODES, the problem's cost as a quadrature) from ``x0`` over ``[0, T]``, saturated at the
problem's ``umax`` if set, and its cost ``J_c`` is set against the optimum ``J*``.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final, Union

import numpy as np
import numpy.typing as npt

from . import _core
from .controllers import Controller, simulation_options
from .problem import LIMITS, Problem
from .solution import Solution, json_list
from .solve import default_method, solve

__all__ = ["CSV_COLUMNS", "ComparisonReport", "ControllerLike", "ControllerRun", "compare"]

Array = npt.NDArray[np.float64]

#: What :func:`compare` accepts as a controller.
ControllerLike = Union[Controller, _core.Controller, Callable[[float, Array], float]]

#: Columns of the summary CSV, one row per controller.
CSV_COLUMNS: Final[tuple[str, ...]] = (
    "name",
    "status",
    "cost",
    "ratio",
    "terminal_error",
    "peak_u",
    "peak_theta",
    "peak_r",
    "violations",
    "diverged",
    "diverged_at",
)

# A limit counts as broken when the peak exceeds it by more than this relative margin:
# saturation clamps u to umax exactly, so only rounding may put a peak at umax (1 + eps).
_LIMIT_RTOL: Final[float] = 1e-12


def _json_float(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class ControllerRun:
    """One controller's closed-loop run, rated against ``J*``.

    ``cost`` is ``J_c`` over ``[0, t_end]`` (``t_end = T`` unless the run ended early);
    ``ratio`` is ``J_c / J*``, infinite when the run ended early (the controller did not
    complete the task). ``terminal_error`` is ``max_i |x_i(t_end) - xf_i|``; the peaks are
    over the recorded trajectory (the output grid); ``violations`` names the limits of the
    problem (``umax``, ``theta_max``, ``r_max``) that the peaks exceed. ``diverged`` is true
    when the run ended before ``T`` for any reason (``status`` says which), and
    ``diverged_at`` is then the time it ended (``None`` when it reached ``T``). ``x`` has
    shape (4, n), as :attr:`Solution.x`.
    """

    name: str
    status: str
    message: str
    cost: float
    ratio: float
    terminal_error: float
    peak_u: float
    peak_theta: float
    peak_r: float
    violations: tuple[str, ...]
    diverged: bool
    diverged_at: float | None
    t: Array = field(repr=False)
    x: Array = field(repr=False)
    u: Array = field(repr=False)

    def to_dict(self, trajectory: bool = False) -> dict[str, Any]:
        """JSON-ready summary; with ``trajectory``, also ``t``, ``x`` (4 lists) and ``u``."""
        document: dict[str, Any] = {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            "cost": _json_float(self.cost),
            "ratio": _json_float(self.ratio),
            "terminal_error": _json_float(self.terminal_error),
            "peak_u": _json_float(self.peak_u),
            "peak_theta": _json_float(self.peak_theta),
            "peak_r": _json_float(self.peak_r),
            "violations": list(self.violations),
            "diverged": self.diverged,
            "diverged_at": self.diverged_at,
        }
        if trajectory:
            document.update(t=json_list(self.t), x=json_list(self.x), u=json_list(self.u))
        return document


@dataclass(frozen=True)
class ComparisonReport:
    """The result of :func:`compare`: the optimum and one :class:`ControllerRun` each."""

    problem: Problem
    optimum: Solution = field(repr=False)
    runs: tuple[ControllerRun, ...]

    @property
    def optimal_cost(self) -> float:
        """``J*``, the cost of :attr:`optimum`."""
        return self.optimum.cost

    def __getitem__(self, name: str) -> ControllerRun:
        for run in self.runs:
            if run.name == name:
                return run
        raise KeyError(name)

    def to_dict(self, trajectory: bool = False) -> dict[str, Any]:
        """JSON-ready document: ``problem``, ``optimal_cost``, ``method`` (of the optimum)
        and ``controllers`` (a list of :meth:`ControllerRun.to_dict`)."""
        return {
            "problem": self.problem.as_dict(),
            "optimal_cost": _json_float(self.optimal_cost),
            "method": self.optimum.method,
            "controllers": [run.to_dict(trajectory) for run in self.runs],
        }

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the summary, one row per controller, columns :data:`CSV_COLUMNS`
        (``violations`` joined by ``;``, empty for none; missing numbers empty)."""
        with open(path, "w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(CSV_COLUMNS)
            for run in self.runs:
                row = run.to_dict()
                row["violations"] = ";".join(run.violations)
                writer.writerow(
                    [
                        ""
                        if row[c] is None
                        else (repr(row[c]) if isinstance(row[c], float) else row[c])
                        for c in CSV_COLUMNS
                    ]
                )


def _name_of(controller: object, index: int) -> str:
    if isinstance(controller, Controller):
        return controller.name
    name = getattr(controller, "__name__", None)
    return name if isinstance(name, str) and name != "<lambda>" else f"controller{index}"


def _named(
    controllers: Mapping[str, ControllerLike] | Sequence[ControllerLike],
) -> list[tuple[str, Any]]:
    if isinstance(controllers, Mapping):
        return [(str(name), controller) for name, controller in controllers.items()]
    named: list[tuple[str, Any]] = []
    seen: dict[str, int] = {}
    for index, controller in enumerate(controllers):
        name = _name_of(controller, index)
        seen[name] = seen.get(name, 0) + 1
        named.append((name if seen[name] == 1 else f"{name}#{seen[name]}", controller))
    return named


def _simulate(problem: Problem, controller: object, options: _core.SimulationOptions) -> Any:
    if isinstance(controller, Controller):
        return controller.run(problem, options)
    if isinstance(controller, _core.Controller) or callable(controller):
        return _core.simulate(problem.to_core(), controller, options)
    raise TypeError(
        "a controller must be a ballbeam_cpp.controllers.Controller, a _core.Controller or a "
        f"callable u = f(t, x), got {type(controller).__name__}"
    )


def _rate(name: str, problem: Problem, result: Any, optimal_cost: float) -> ControllerRun:
    peaks = {"umax": result.peak_u, "theta_max": result.peak_theta, "r_max": result.peak_r}
    violations = tuple(
        limit
        for limit in LIMITS
        if (value := getattr(problem, limit)) is not None
        and peaks[limit] > value * (1.0 + _LIMIT_RTOL)
    )
    cost = float(result.cost)
    return ControllerRun(
        name=name,
        status=result.status.name,
        message=str(result.message),
        cost=cost,
        ratio=cost / optimal_cost if result.completed else math.inf,
        terminal_error=float(result.terminal_error),
        peak_u=float(result.peak_u),
        peak_theta=float(result.peak_theta),
        peak_r=float(result.peak_r),
        violations=violations,
        diverged=not result.completed,
        diverged_at=None if result.completed else float(result.diverged_at),
        t=np.array(result.t),
        x=np.ascontiguousarray(np.asarray(result.x).T),
        u=np.array(result.u),
    )


def compare(
    problem: Problem | None,
    controllers: Mapping[str, ControllerLike] | Sequence[ControllerLike],
    optimum: Solution | None = None,
) -> ComparisonReport:
    """Run each controller in closed loop on ``problem`` and rate it against the optimum.

    Parameters
    ----------
    problem : Problem or None
        The problem (``None``: the paper's). Every controller is saturated at its ``umax``.
    controllers : mapping of name to controller, or sequence of controllers
        Each a :class:`ballbeam_cpp.controllers.Controller` (``lqr``, ``tvlqr``,
        ``linear``, ``optimal_open_loop``, ``optimal_feedback``), a built-in
        ``_core.Controller``, or a Python callable ``u = f(t, x)``. Unnamed controllers
        take their ``name`` or ``__name__``.
    optimum : Solution, optional
        ``J*``; default ``solve(problem)`` (shooting, or collocation when the problem has
        limits).

    Returns
    -------
    ComparisonReport
        One :class:`ControllerRun` per controller, in order. A controller that diverges is
        a result (``diverged`` true, ``diverged_at`` its time), not an error.

    Raises
    ------
    RuntimeError
        If the optimum did not converge.
    Exception
        Whatever a Python controller raises, unchanged.
    """
    if problem is None:
        problem = Problem()
    if optimum is None:
        optimum = solve(problem, method=default_method(problem))
    if not optimum.converged:
        raise RuntimeError(f"the optimum did not converge: {optimum.message}")
    options = simulation_options(problem)
    runs = tuple(
        _rate(name, problem, _simulate(problem, controller, options), optimum.cost)
        for name, controller in _named(controllers)
    )
    return ComparisonReport(problem=problem, optimum=optimum, runs=runs)
