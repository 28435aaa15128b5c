"""The result of a solve: the optimal trajectory, its cost and the solver's diagnostics.

Every method's result is presented through the same :class:`Solution`; a small adaptor per
C++ result type (shooting, collocation, hybrid) turns it into an :class:`_Outcome`, the
method-independent record that :class:`Solution` exposes.
"""

from __future__ import annotations

import copy
import enum
import math
import numbers
import operator
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Generic, NamedTuple, TypeVar, Union

import numpy as np
import numpy.typing as npt

from . import _core
from .problem import Problem, _has_bool

__all__ = ["Solution", "Status"]


if TYPE_CHECKING:

    class _StatusMembers(enum.EnumMeta):
        """For mypy only: the members are made at import time, so any attribute is one."""

        def __getattr__(cls, name: str) -> Status: ...

else:
    _StatusMembers = enum.EnumMeta


class Status(str, enum.Enum, metaclass=_StatusMembers):
    """Outcome of a solve; mirrors ``ballbeam_cpp._core.Status``.

    A member is also the string of its name, so ``solution.status == "converged"`` holds
    and the status serialises to JSON as that string. The members are those of
    ``_core.Status`` in its order: the C++ core lists the names once (status.hpp).
    """

    _value_: str
    _ignore_ = "_name"
    for _name in _core.Status.__members__:
        vars()[_name] = _name

    def __str__(self) -> str:
        return self._value_


def _frozen(value: object, shape: tuple[int, ...] | None = None) -> npt.NDArray[np.float64]:
    array = np.array(value, dtype=np.float64, copy=True)
    if shape is not None:
        array = array.reshape(shape)
    array.setflags(write=False)
    return array


def _json_float(value: float) -> float | None:
    """JSON has no NaN or infinity: a failed solve's non-finite numbers become ``null``."""
    return value if math.isfinite(value) else None


def json_list(array: npt.NDArray[np.float64]) -> list[Any]:
    """Return ``array`` as nested lists of floats, with non-finite entries as ``None``.

    Parameters
    ----------
    array : ndarray
        A float array of any shape.

    Returns
    -------
    list
        ``array.tolist()`` with NaN and infinities replaced by ``None`` (JSON ``null``).
    """
    if array.ndim == 0:
        raise ValueError("json_list needs an array with at least one dimension")
    if array.ndim == 1:
        return [_json_float(v) for v in array.tolist()]
    return [json_list(row) for row in array]


def _stat(value: object) -> int | float:
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    raise TypeError(f"solver statistic of unexpected type {type(value).__name__}")


#: Values of :attr:`Solution.start`: how :func:`ballbeam_cpp.solve_many` started a solve.
_STARTS = (None, "warm", "cold", "fallback")

#: What the C++ core returns from a solve.
CoreResult = Union["_core.ShootingResult", "_core.CollocationResult", "_core.HybridResult"]

_Evaluator = Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]]


class _Outcome(NamedTuple):
    """A solver's result in the method-independent shape :class:`Solution` presents."""

    boundary_residual: float
    continuation_steps: int
    converged: bool
    cost: float
    costate: npt.NDArray[np.float64]
    evaluate: _Evaluator
    hamiltonian: npt.NDArray[np.float64]
    hamiltonian_spread: float
    iterations: int
    message: str
    node_times: npt.NDArray[np.float64]
    segments: int
    solve_time_s: float
    stats: dict[str, int | float]
    status: Status
    t: npt.NDArray[np.float64]
    u: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    z0: npt.NDArray[np.float64]
    # The collocation diagnostics, which shooting has not.
    intervals: int | None = None
    max_defect: float | None = None
    ipopt_iterations: int | None = None
    ipopt_status: str | None = None


def _common_fields(result: _core.ShootingResult | _core.CollocationResult) -> dict[str, Any]:
    """The fields every method's result has under the same name."""
    return {
        "status": Status(result.status.name),
        "message": str(result.message),
        "converged": bool(result.converged),
        "z0": _frozen(result.z0, (8,)),
        "cost": float(result.cost),
        "solve_time_s": float(result.solve_time_s),
    }


def _from_shooting(result: _core.ShootingResult, **extra: Any) -> _Outcome:
    t = _frozen(result.t)
    n = t.size
    z = np.asarray(result.z, dtype=np.float64).reshape(n, 8)
    return _Outcome(
        **_common_fields(result),
        t=t,
        x=_frozen(z[:, :4].T),
        costate=_frozen(z[:, 4:].T),
        u=_frozen(result.u, (n,)),
        hamiltonian=_frozen(result.hamiltonian, (n,)),
        boundary_residual=float(result.boundary_residual),
        hamiltonian_spread=float(result.hamiltonian_spread),
        iterations=int(result.iterations),
        continuation_steps=int(result.continuation_steps),
        segments=int(result.segments),
        node_times=_frozen(result.node_times),
        stats={str(key): _stat(value) for key, value in dict(result.stats).items()},
        evaluate=lambda flat: np.asarray(result.evaluate(flat), dtype=np.float64),
        **extra,
    )


def _collocation_fields(result: _core.CollocationResult) -> dict[str, Any]:
    """The diagnostics a collocation solve adds to a :class:`Solution`."""
    return {
        "intervals": int(result.intervals),
        "max_defect": float(result.max_defect),
        "ipopt_iterations": int(result.ipopt_iterations),
        "ipopt_status": str(result.ipopt_status_name),
    }


def _from_collocation(result: _core.CollocationResult, problem: Problem) -> _Outcome:
    t = _frozen(result.t)
    n = t.size
    states = np.asarray(result.x, dtype=np.float64).reshape(n, 4)
    costates = np.asarray(result.lambda_, dtype=np.float64).reshape(n, 4)
    u = np.asarray(result.u, dtype=np.float64).reshape(n)
    core = problem.to_core()
    # H = L + lambda^T f with the transcription's own control (which may sit on a bound).
    z = np.hstack((states, costates))
    hamiltonian = np.asarray(_core.hamiltonian(core, z, u), dtype=np.float64).reshape(n)
    # The iterate of a failed solve can be huge (e.g. Ipopt's Invalid_Number_Detected on an
    # extreme problem): its H may overflow to inf or NaN, which is the honest answer, and must
    # not raise numpy's RuntimeWarnings in the caller.
    with np.errstate(over="ignore", invalid="ignore"):
        spread = float(np.max(np.abs(hamiltonian - hamiltonian[0]))) if n else math.nan
    return _Outcome(
        **_common_fields(result),
        t=t,
        x=_frozen(states.T),
        costate=_frozen(costates.T),
        u=_frozen(u),
        hamiltonian=_frozen(hamiltonian),
        boundary_residual=float(result.max_defect),
        hamiltonian_spread=spread,
        iterations=int(result.ipopt_iterations),
        continuation_steps=0,
        segments=int(result.intervals),
        node_times=t,
        stats={
            "mesh_iterations": int(result.mesh_iterations),
            "error_estimate": float(result.error_estimate),
        },
        evaluate=lambda flat: np.asarray(result.evaluate(core, flat), dtype=np.float64),
        **_collocation_fields(result),
    )


def _outcome(result: CoreResult, problem: Problem) -> _Outcome:
    if isinstance(result, _core.ShootingResult):
        return _from_shooting(result)
    if isinstance(result, _core.CollocationResult):
        return _from_collocation(result, problem)
    if isinstance(result, _core.HybridResult):
        return _from_shooting(result.solution, **_collocation_fields(result.collocation))
    raise TypeError(f"not a result of the C++ core: {type(result).__name__}")


def _restore(
    result: CoreResult,
    problem: Problem,
    method: str,
    tol: float,
    options: dict[str, int | bool | None],
    start: str | None,
) -> Solution:
    """Rebuild a pickled :class:`Solution` (its constructor's options are keyword-only)."""
    return Solution(result, problem, method=method, tol=tol, options=options, start=start)


_T = TypeVar("_T")


class _Field(Generic[_T]):
    """A read-only property of :class:`Solution` returning its ``source`` attribute (a dotted
    path; by default its outcome's field of the same name): set on the class, it puts a
    ``property`` with docstring ``doc`` in its own place."""

    def __init__(self, doc: str, source: str | None = None) -> None:
        self.doc = doc
        self.source = source

    def __set_name__(self, owner: type, name: str) -> None:
        field = property(operator.attrgetter(self.source or f"_outcome.{name}"), doc=self.doc)
        if hasattr(field, "__set_name__"):  # Python >= 3.10: names the property in errors
            field.__set_name__(owner, name)
        setattr(owner, name, field)

    if TYPE_CHECKING:

        def __get__(self, solution: object, owner: object = None) -> _T: ...


class Solution:
    """The solution of a ball-and-beam optimal control problem.

    Returned by :func:`ballbeam_cpp.solve`; not meant to be constructed directly.

    Parameters
    ----------
    result : ballbeam_cpp._core.ShootingResult, CollocationResult or HybridResult
        The C++ solver's result.
    problem : Problem
        The problem that was solved.
    method : str
        Name of the method that produced ``result``.
    tol : float
        Tolerance the solve was asked for.
    options : Mapping
        The other solver options as requested (``None`` meaning automatic), recorded in
        :meth:`to_dict`.
    start : {"warm", "cold", "fallback"}, optional
        How :func:`ballbeam_cpp.solve_many` started the solve; ``None`` (default) for a
        solve by :func:`ballbeam_cpp.solve`.

    Notes
    -----
    All arrays are read-only. The trajectory is given on the solver's output grid
    ``t`` (columns of ``x``, ``costate`` and ``u``); calling the solution evaluates the
    solver's dense output anywhere in ``[0, T]``.

    The fields are the same for every method. For ``"shooting"`` and ``"hybrid"`` the grid
    is the CVODES output grid and the dense output integrates from the nearest shooting
    node. For ``"collocation"``:

    * ``t``, ``x``, ``u``, ``costate`` are on the mesh points; ``u`` is the transcription's
      control (which respects ``umax``) and ``costate`` the multiplier-based estimate of the
      C++ core (fourth order in the mesh width on smooth problems);
    * the dense output is the cubic Hermite interpolant of the state with slopes
      ``f(x_k, u_k)`` (the scheme's own cubic, fourth order) and the *linear* interpolant of
      the costate (second order);
    * ``boundary_residual`` is ``max_defect``, ``iterations`` Ipopt's iterations,
      ``segments`` the mesh intervals, ``node_times`` the mesh, ``continuation_steps`` 0,
      ``stats`` ``{"mesh_iterations", "error_estimate"}``, and ``hamiltonian`` is
      ``L + lambda^T f`` with the transcription's control.

    ``intervals``, ``max_defect``, ``ipopt_iterations`` and ``ipopt_status`` are the
    collocation diagnostics (of the seeding collocation for ``"hybrid"``), ``None`` for
    ``"shooting"``.

    Solutions are picklable (to return them from worker processes, e.g. with Dask): the
    pickle holds the C++ result, whose every field round-trips bit for bit, and the
    solution is rebuilt from it, so all fields and the dense output of the copy equal the
    original's exactly.
    """

    __slots__ = ("_method", "_options", "_outcome", "_problem", "_result", "_start", "_tol")

    def __init__(
        self,
        result: CoreResult,
        problem: Problem,
        *,
        method: str,
        tol: float,
        options: Mapping[str, int | float | bool | None],
        start: str | None = None,
    ) -> None:
        if start not in _STARTS:
            raise ValueError(f"start must be one of {_STARTS!r}, got {start!r}")
        self._outcome = _outcome(result, problem)
        # Kept for pickling: the outcome's dense output is a closure, the result is not.
        self._result = result
        self._problem = problem
        self._method = method
        self._tol = float(tol)
        self._options = dict(options)
        self._start = start

    # -- what was solved ------------------------------------------------------------------
    problem: _Field[Problem] = _Field("The problem that was solved.", "_problem")
    method: _Field[str] = _Field(
        """Name of the method used (``"shooting"``, ``"collocation"`` or ``"hybrid"``).""",
        "_method",
    )
    tol: _Field[float] = _Field("Tolerance the solve was asked for.", "_tol")
    start: _Field[str | None] = _Field(
        """How :func:`ballbeam_cpp.solve_many` obtained this solution: ``"warm"`` (shooting
        from the nodes of a neighbouring solution), ``"cold"`` (the ordinary
        :func:`ballbeam_cpp.solve`), ``"fallback"`` (the hybrid method after warm and cold
        shooting failed); ``None`` for a solution of :func:`ballbeam_cpp.solve`.""",
        "_start",
    )

    def with_start(self, start: str | None) -> Solution:
        """A copy labelled with how a batch obtained it.

        Parameters
        ----------
        start : {"warm", "cold", "fallback"} or None
            See :attr:`start`.

        Returns
        -------
        Solution
            The same solution (sharing its read-only arrays) with :attr:`start` set.
        """
        if start not in _STARTS:
            raise ValueError(f"start must be one of {_STARTS!r}, got {start!r}")
        twin = copy.copy(self)
        twin._start = start
        return twin

    limits: _Field[dict[str, float]] = _Field(
        "The problem's active limits (``umax``, ``theta_max``, ``r_max``), by name.",
        "_problem.limits",
    )

    # -- outcome --------------------------------------------------------------------------
    converged: _Field[bool] = _Field("Whether the solver met its tolerance.")
    status: _Field[Status] = _Field(
        "Outcome of the solve; a :class:`Status`, which is also a ``str``."
    )
    message: _Field[str] = _Field("The solver's description of the outcome.")

    # -- answer ---------------------------------------------------------------------------
    z0: _Field[npt.NDArray[np.float64]] = _Field(
        "State and costate at ``t = 0``, ``[x(0), lambda(0)]``, shape (8,)."
    )

    @property
    def costate0(self) -> npt.NDArray[np.float64]:
        """Costate at ``t = 0``, ``z0[4:]``, shape (4,); the gradient of ``J*`` in ``x0``."""
        return self._outcome.z0[4:]

    cost: _Field[float] = _Field("Optimal cost ``J*``.")

    # -- trajectory -----------------------------------------------------------------------
    t: _Field[npt.NDArray[np.float64]] = _Field(
        "Output grid, shape (n,), from 0 to ``T`` (the mesh for collocation)."
    )
    x: _Field[npt.NDArray[np.float64]] = _Field("State on the grid, shape (4, n).")
    costate: _Field[npt.NDArray[np.float64]] = _Field("Costate on the grid, shape (4, n).")
    u: _Field[npt.NDArray[np.float64]] = _Field(
        """Optimal control on the grid, shape (n,): ``-costate[3] / (2 R)`` for shooting,
        the transcription's control for collocation.""",
    )
    hamiltonian: _Field[npt.NDArray[np.float64]] = _Field(
        "Hamiltonian on the grid, shape (n,); constant along an exact optimal trajectory.",
    )

    # -- diagnostics ----------------------------------------------------------------------
    boundary_residual: _Field[float] = _Field(
        "Largest boundary-condition or segment-matching (collocation: defect) residual.",
    )
    hamiltonian_spread: _Field[float] = _Field("Largest ``|H(t) - H(0)|`` on the output grid.")
    iterations: _Field[int] = _Field("Newton iterations taken (Ipopt iterations for collocation).")
    continuation_steps: _Field[int] = _Field(
        "Homotopy steps in ``x0`` taken; 0 when Newton converged from the initial guess.",
    )
    segments: _Field[int] = _Field(
        "Number of shooting segments used (mesh intervals for collocation)."
    )
    node_times: _Field[npt.NDArray[np.float64]] = _Field(
        "Times of the shooting nodes (the mesh for collocation), shape (segments + 1,).",
    )

    @property
    def stats(self) -> dict[str, int | float]:
        """Solver counters (integrator: ``steps``, ``rhs_evals``, ...); a copy."""
        return dict(self._outcome.stats)

    solve_time_s: _Field[float] = _Field("Wall-clock time of the solve in seconds.")
    intervals: _Field[int | None] = _Field("Collocation mesh intervals; ``None`` for shooting.")
    max_defect: _Field[float | None] = _Field(
        "Largest collocation defect or boundary residual; ``None`` for shooting."
    )
    ipopt_iterations: _Field[int | None] = _Field(
        "Ipopt iterations of the collocation solve; ``None`` for shooting."
    )
    ipopt_status: _Field[str | None] = _Field(
        """Ipopt's return status name (e.g. ``"Solve_Succeeded"``); ``None`` for shooting.""",
    )

    # -- dense output ---------------------------------------------------------------------
    def __call__(self, t: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Evaluate ``z(t) = [x(t), lambda(t)]`` from the solver's dense output.

        Parameters
        ----------
        t : float or array_like
            Times in ``[0, T]``.

        Returns
        -------
        ndarray
            Shape (8,) for a scalar ``t``, else ``(8,) + t.shape`` (like the ``sol`` of
            :func:`scipy.integrate.solve_bvp`). See the class notes for how each method
            computes it.

        Raises
        ------
        ValueError
            If ``t`` is not real, not finite, or outside ``[0, T]``.
        """
        horizon = self._problem.T
        rule = f"must be real, finite and in [0, T] = [0, {horizon!r}]"
        if isinstance(t, (str, bytes)) or (isinstance(t, (list, tuple)) and _has_bool(t)):
            raise ValueError(f"t {rule}, got {t!r}")
        try:
            times = np.asarray(t)
        except (TypeError, ValueError):  # ragged nested sequences
            raise ValueError(f"t {rule}, got {t!r}") from None
        if times.dtype.kind not in "iuf":
            raise ValueError(f"t {rule}, got {t!r}")
        flat = np.ascontiguousarray(times, dtype=np.float64).ravel()
        bad = ~(np.isfinite(flat) & (flat >= 0.0) & (flat <= horizon))
        if bad.any():
            raise ValueError(f"t {rule}, got {float(flat[np.argmax(bad)])!r}")
        values = self._outcome.evaluate(flat) if flat.size else np.empty((0, 8))
        return np.ascontiguousarray(values.reshape(flat.size, 8).T).reshape((8, *times.shape))

    # -- export ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Return the solution's summary as a JSON-ready document.

        Returns
        -------
        dict
            Keys ``version``, ``method``, ``converged``, ``status``, ``message``,
            ``problem`` (all parameters, with the limits that are set), ``limits``, ``tol``,
            ``options``, ``z0`` (8 numbers), ``costate0`` (4), ``cost``,
            ``boundary_residual``, ``hamiltonian_spread``, ``iterations``,
            ``continuation_steps``, ``segments``, ``node_times``, ``solve_time_s``,
            ``stats``, ``intervals``, ``max_defect``, ``ipopt_iterations``,
            ``ipopt_status`` (these four ``None`` for shooting), ``start`` (see
            :attr:`start`). Plain Python types only;
            non-finite numbers (possible after a failed solve) are ``None``. The trajectory
            is not included (see :func:`ballbeam_cpp.io.write_output`).
        """
        max_defect = self.max_defect
        return {
            "version": str(_core.__version__),
            "method": self._method,
            "converged": self.converged,
            "status": self.status.value,
            "message": self.message,
            "problem": self._problem.as_dict(),
            "limits": self.limits,
            "tol": self._tol,
            "options": dict(self._options),
            "z0": json_list(self.z0),
            "costate0": json_list(self.costate0),
            "cost": _json_float(self.cost),
            "boundary_residual": _json_float(self.boundary_residual),
            "hamiltonian_spread": _json_float(self.hamiltonian_spread),
            "iterations": self.iterations,
            "continuation_steps": self.continuation_steps,
            "segments": self.segments,
            "node_times": json_list(self.node_times),
            "solve_time_s": self.solve_time_s,
            "stats": {
                key: _json_float(value) if isinstance(value, float) else value
                for key, value in self._outcome.stats.items()
            },
            "intervals": self.intervals,
            "max_defect": None if max_defect is None else _json_float(max_defect),
            "ipopt_iterations": self.ipopt_iterations,
            "ipopt_status": self.ipopt_status,
            "start": self._start,
        }

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        return (
            _restore,
            (self._result, self._problem, self._method, self._tol, self._options, self._start),
        )

    def __repr__(self) -> str:
        return (
            f"Solution(method={self._method!r}, status={self.status.value!r}, "
            f"cost={self.cost:.13g}, iterations={self.iterations}, segments={self.segments}, "
            f"boundary_residual={self.boundary_residual:.3g})"
        )
