"""Rate controllers against the optimum: :func:`compare` and its :class:`ComparisonReport`."""

from __future__ import annotations

import csv
import math
import os
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, Final, Union

import numpy as np
import numpy.typing as npt

from . import _core, _display
from .controllers import Controller, simulation_options
from .problem import Problem
from .solution import Solution, json_list
from .solve import default_method, solve

__all__ = [
    "CSV_COLUMNS",
    "ComparisonReport",
    "ControllerLike",
    "ControllerRun",
    "compare",
    "contradicts",
    "recheck_optimum",
    "require_fixed_time",
]

Array = npt.NDArray[np.float64]

#: What :func:`compare` accepts as a controller.
ControllerLike = Union[Controller, _core.Controller, Callable[[float, Array], float]]

#: The peak each limit bounds.
_PEAKS: Final[dict[str, str]] = {"umax": "peak_u", "theta_max": "peak_theta", "r_max": "peak_r"}

#: Relative margin by which a peak must exceed a limit to break it (docs/design-compare.md).
_LIMIT_RTOL: Final[float] = 1e-12

#: Relative margin by which a run's cost must fall below J* to contradict it (besides what
#: ending away from xf saves): a thousand
#: times the closed-loop cost quadrature's tolerance (SimulationOptions.rtol, 1e-10) and far
#: above J*'s own error at any tol the solve accepts (docs/design-compare.md).
_BELOW_RTOL: Final[float] = 1e-6

#: The finest collocation mesh the core takes (its option table).
_MAX_INTERVALS: Final[int] = int(
    next(row["highest"] for row in _core.option_table() if row["name"] == "intervals")
)


def _json(value: Any) -> Any:
    """``value`` for JSON: non-finite floats as ``None``, tuples as lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    return list(value) if isinstance(value, tuple) else value


@dataclass(frozen=True)
class ControllerRun:
    """One controller's closed-loop run, rated against ``J*``.

    ``cost`` is ``J_c`` over ``[0, t_end]`` (``t_end = T`` unless the run ended early), and
    ``ratio`` is ``J_c / J*``, infinite when the run ended early. ``terminal_error`` is
    ``max_i |x_i(t_end) - xf_i|``; the peaks are over the output grid; ``violations`` names
    the limits (``umax``, ``theta_max``, ``r_max``) the peaks exceed. ``diverged`` is true
    when the run ended before ``T`` for any reason (``status`` says which), at time
    ``diverged_at`` (``None`` when it reached ``T``). ``x`` has shape (4, n).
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
        document = {name: _json(getattr(self, name)) for name in _SUMMARY}
        if trajectory:
            document.update(t=json_list(self.t), x=json_list(self.x), u=json_list(self.u))
        return document

    def _cell(self, name: str) -> str:
        """Field ``name`` as text for a table (the violations joined by commas)."""
        if name == "violations":
            return ", ".join(self.violations) or _display.MISSING
        return _display.number(getattr(self, name))


#: The fields of a run's summary: all but the trajectory (``repr=False``).
_SUMMARY: Final[tuple[str, ...]] = tuple(f.name for f in fields(ControllerRun) if f.repr)
#: Columns of the summary CSV, one row per controller.
CSV_COLUMNS: Final[tuple[str, ...]] = tuple(name for name in _SUMMARY if name != "message")


@dataclass(frozen=True)
class ComparisonReport:
    """The result of :func:`compare`: the optimum and one :class:`ControllerRun` each.

    Printed (``str``), and in IPython, it is a table of the runs; in Jupyter the table comes
    with a small figure of the runs over the optimum when matplotlib is installed.
    :meth:`to_pandas` gives the runs as a DataFrame.
    """

    problem: Problem
    optimum: Solution = field(repr=False)
    runs: tuple[ControllerRun, ...]
    #: What the rating had to say about J* itself: a run that cost less than the first
    #: optimum, and what re-solving from the direct method gave (empty: nothing to say).
    note: str = ""

    @property
    def optimal_cost(self) -> float:
        """``J*``, the cost of :attr:`optimum`."""
        return self.optimum.cost

    def __getitem__(self, name: str) -> ControllerRun:
        return {run.name: run for run in self.runs}[name]

    def to_dict(self, trajectory: bool = False) -> dict[str, Any]:
        """JSON-ready document: ``problem``, ``optimal_cost``, ``method`` (of the optimum),
        ``note`` and ``controllers`` (a list of :meth:`ControllerRun.to_dict`)."""
        return {
            "problem": self.problem.as_dict(),
            "optimal_cost": _json(self.optimal_cost),
            "method": self.optimum.method,
            "note": self.note,
            "controllers": [run.to_dict(trajectory) for run in self.runs],
        }

    def to_pandas(self) -> Any:
        """Return the runs as a pandas DataFrame, one row per controller, in order.

        Returns
        -------
        pandas.DataFrame
            Index ``name``; columns the other fields of :class:`ControllerRun` but the
            trajectory: ``status``, ``message``, ``cost``, ``ratio``, ``terminal_error``,
            ``peak_u``, ``peak_theta``, ``peak_r``, ``violations`` (a tuple of names),
            ``diverged`` and ``diverged_at`` (NaN for a run that reached ``T``). The numbers
            are the runs' own, bit for bit.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install "ballbeam-cpp[pandas]"``).

        Examples
        --------
        >>> import ballbeam_cpp
        >>> from ballbeam_cpp import controllers
        >>> problem = ballbeam_cpp.Problem()
        >>> report = ballbeam_cpp.compare(problem, {"lqr": controllers.lqr(problem)})
        >>> frame = report.to_pandas()
        >>> frame.index.name, list(frame.index)
        ('name', ['lqr'])
        >>> bool(frame.loc["lqr", "ratio"] >= 1.0)  # no controller beats the optimum
        True
        """
        pandas = _display.require("pandas", "pandas", "ComparisonReport.to_pandas")
        columns: dict[str, list[Any]] = {name: [] for name in _SUMMARY if name != "name"}
        for run in self.runs:
            for name, values in columns.items():
                value = getattr(run, name)
                values.append(math.nan if name == "diverged_at" and value is None else value)
        index = pandas.Index([run.name for run in self.runs], name="name", dtype=object)
        return pandas.DataFrame(columns, index=index)

    def _summary(self) -> _display.Summary:
        """J*, the optimum's method and one row of :data:`CSV_COLUMNS` per run."""
        diverged = sum(run.diverged for run in self.runs)
        broke = sum(bool(run.violations) for run in self.runs)
        status = f"{len(self.runs)} controllers, {diverged} diverged, {broke} broke limits"
        optimum = _display.Table(
            (
                ("J*", _display.number(self.optimal_cost, 13)),
                ("method", self.optimum.method),
                *((("note", self.note),) if self.note else ()),
                ("problem", repr(self.problem)),
            )
        )
        rows = tuple(tuple(map(run._cell, CSV_COLUMNS)) for run in self.runs)
        tables = (optimum, _display.Table(rows, CSV_COLUMNS))
        return _display.Summary("ComparisonReport", status, diverged == broke == 0, tables)

    def _repr_html_(self) -> str:
        """Jupyter's view: J*, the runs' table and, with matplotlib, their trajectories."""
        lines = [("optimum", self.optimum.t, self.optimum.x, self.optimum.u)]
        lines += [(run.name, run.t, run.x, run.u) for run in self.runs]
        return self._summary().html(_display.trajectory_figure(lines, self.problem.limits))

    def _repr_pretty_(self, printer: Any, cycle: bool) -> None:
        """IPython's plain-text view: :meth:`__str__`."""
        printer.text(str(self))

    def __str__(self) -> str:
        """The report as text: J*, the optimum's method and a table of the runs."""
        return self._summary().text()

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the summary, one row per controller, columns :data:`CSV_COLUMNS`
        (``violations`` joined by ``;``, empty for none; missing numbers empty)."""
        with open(path, "w", newline="", encoding="utf-8") as stream:
            writer = csv.DictWriter(stream, CSV_COLUMNS, extrasaction="ignore")  # None: empty
            writer.writeheader()
            rows = ({**run.to_dict(), "violations": ";".join(run.violations)} for run in self.runs)
            writer.writerows(rows)


def _named(controllers: Mapping[str, Any] | Sequence[Any]) -> list[tuple[str, Any]]:
    """Each controller's key, name or __name__, else controller<i>; repeats get #2, #3, ..."""
    if isinstance(controllers, Mapping):
        return [(str(name), controller) for name, controller in controllers.items()]
    named: list[tuple[str, Any]] = []
    seen: Counter[str] = Counter()
    for index, controller in enumerate(controllers):
        name = getattr(controller, "__name__", None)
        if isinstance(controller, Controller):
            name = controller.name
        elif not isinstance(name, str) or name == "<lambda>":
            name = f"controller{index}"
        seen[name] += 1
        named.append((name if seen[name] == 1 else f"{name}#{seen[name]}", controller))
    return named


def _ratio(cost: float, optimal_cost: float, zero: float) -> float:
    """``J_c / J*``; where ``J*`` cannot be told from 0 (``<= zero``: x0 at xf), 1 for a run
    that costs nothing either, else infinite (docs/design-compare.md)."""
    if optimal_cost <= zero:
        return 1.0 if cost <= zero else math.inf
    return cost / optimal_cost


def _rate(name: str, problem: Problem, controller: object, optimal_cost: float) -> ControllerRun:
    """Simulate ``controller`` in closed loop on ``problem`` and rate the run."""
    if isinstance(controller, Controller):
        result: Any = controller.run(problem)
    elif callable(controller):  # a _core.Controller or a Python function
        result = _core.simulate(problem.to_core(), controller, simulation_options(problem))
    else:
        raise TypeError(
            "a controller must be a ballbeam_cpp.controllers.Controller, a _core.Controller or "
            f"a callable u = f(t, x), got {type(controller).__name__}"
        )
    violations = tuple(
        limit
        for limit, value in problem.limits.items()
        if getattr(result, _PEAKS[limit]) > value * (1.0 + _LIMIT_RTOL)
    )
    numbers = ("cost", "terminal_error", *_PEAKS.values())
    zero = simulation_options(problem).atol  # the cost quadrature's absolute tolerance
    return ControllerRun(
        name=name,
        status=result.status.name,
        message=str(result.message),
        **{number: float(getattr(result, number)) for number in numbers},
        ratio=_ratio(float(result.cost), optimal_cost, zero) if result.completed else math.inf,
        violations=violations,
        diverged=not result.completed,
        diverged_at=None if result.completed else float(result.diverged_at),
        t=np.array(result.t),
        x=np.ascontiguousarray(np.asarray(result.x).T),
        u=np.array(result.u),
    )


def contradicts(run: ControllerRun, optimum: Solution) -> bool:
    """Whether a run's cost is below ``J*`` by more than the solvers' errors and ending away
    from ``xf`` can explain (twice the first-order saving ``|lambda(T) . (x(T) - xf)|``)."""
    if run.diverged or not optimum.converged:
        return False
    end = run.x[:, -1] - np.asarray(optimum.problem.xf)
    saving = abs(float(np.dot(optimum.costate_T, end)))
    zero = _core.SimulationOptions().atol
    return run.cost < optimum.cost * (1.0 - _BELOW_RTOL) - zero - 2.0 * saving


def recheck_optimum(
    problem: Problem, optimum: Solution, name: str, cost: float
) -> tuple[Solution, str]:
    """The optimum again, from the direct method, after the run ``name`` cost less.

    A run whose cost contradicts ``J*`` (:func:`contradicts`) means that ``J*`` is not the
    minimum. The optimum is solved again by the hybrid (collocation minimises J, its shooting
    polish passes the Jacobi test), or, with limits, by collocation on a mesh twice as fine.

    Returns
    -------
    (Solution, str)
        The optimum to rate against (the new one when it converged below the first, else
        the first) and a note that says what was found.
    """
    tol = optimum.tol
    said = (
        f"{name} cost {cost:.10g} < J* = {optimum.cost:.10g} ({optimum.method}); "
        "re-solved from the direct method: "
    )
    if problem.limits:
        intervals = 2 * (optimum.intervals or _core.automatic_intervals(problem.to_core()))
        again = solve(problem, "collocation", tol, intervals=min(intervals, _MAX_INTERVALS))
    else:
        again = solve(problem, "hybrid", tol)
    if again.converged and again.cost < optimum.cost * (1.0 - _BELOW_RTOL):
        return again, said + f"J* = {again.cost:.10g} ({again.method}), used for the ratios"
    if again.converged:
        return optimum, said + f"J* confirmed ({again.cost:.10g}, {again.method})"
    return optimum, said + f"it did not converge ({again.message}); J* kept"


def require_fixed_time(problem: Problem) -> None:
    """Refuse a free final time: a controller runs over ``[0, T]`` of a fixed ``T``.

    Raises
    ------
    ValueError
        If ``problem.free_T``; the message says how to rate at the optimal T.
    """
    if problem.free_T:
        raise ValueError(
            "controllers are rated on a fixed final time, but free_T is set: solve the "
            "free-T problem, then rate on problem.replace(T=solution.T_opt, free_T=False, "
            "time_weight=None)"
        )


def compare(
    problem: Problem | None,
    controllers: Mapping[str, ControllerLike] | Sequence[ControllerLike],
    optimum: Solution | None = None,
) -> ComparisonReport:
    """Run each controller in closed loop on ``problem`` and rate it against the optimum.

    Each run is a simulation of the nonlinear model (CVODES, the cost as a quadrature) from
    ``x0`` over ``[0, T]``, saturated at the problem's ``umax`` if set.

    Parameters
    ----------
    problem : Problem or None
        The problem (``None``: the paper's).
    controllers : mapping of name to controller, or sequence of controllers
        Each a :class:`~ballbeam_cpp.controllers.Controller`, a ``_core.Controller`` or a
        callable ``u = f(t, x)``; unnamed ones take their ``name`` or ``__name__``.
    optimum : Solution, optional
        ``J*``; default ``solve(problem)`` (collocation if the problem has limits).

    Returns
    -------
    ComparisonReport
        One :class:`ControllerRun` per controller, in order. A controller that diverges is
        a result (``diverged`` true, ``diverged_at`` its time), not an error.

    Raises
    ------
    ValueError
        If the problem's final time is free (``free_T``).
    RuntimeError
        If the optimum did not converge.
    TypeError
        If a controller is none of these.
    Exception
        Whatever a Python controller raises, unchanged.
    """
    problem = Problem() if problem is None else problem
    require_fixed_time(problem)
    if optimum is None:
        optimum = solve(problem, method=default_method(problem))
    if not optimum.converged:
        raise RuntimeError(f"the optimum did not converge: {optimum.message}")
    named = _named(controllers)
    runs = tuple(_rate(name, problem, controller, optimum.cost) for name, controller in named)
    low = [run for run in runs if contradicts(run, optimum)]
    if not low:
        return ComparisonReport(problem=problem, optimum=optimum, runs=runs)
    cheapest = min(low, key=lambda run: run.cost)
    again, note = recheck_optimum(problem, optimum, cheapest.name, cheapest.cost)
    if again is not optimum:
        zero = simulation_options(problem).atol
        runs = tuple(
            replace(run, ratio=_ratio(run.cost, again.cost, zero) if not run.diverged else math.inf)
            for run in runs
        )
    return ComparisonReport(problem=problem, optimum=again, runs=runs, note=note)
