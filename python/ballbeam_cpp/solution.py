"""The result of a solve: :class:`Solution`, a read-only view of the C++ core's ``Result``."""

from __future__ import annotations

import enum
import math
import operator
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np
import numpy.typing as npt

from . import _core, _display
from .problem import Problem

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
    return list(np.where(np.isfinite(array), array, np.array(None)).tolist())


def _json(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return json_list(value)
    if isinstance(value, float):
        return _json_float(value)
    if isinstance(value, dict):
        return {key: _json(item) for key, item in value.items()}
    return value


#: Values of :attr:`Solution.start`: how :func:`ballbeam_cpp.solve_many` started a solve.
_STARTS = (None, "warm", "cold", "fallback")


def _restore(
    result: Any,
    problem: Problem,
    method: str,
    tol: float,
    options: dict[str, int | float | bool | None],
    start: str | None,
) -> Solution:
    """Rebuild a pickled :class:`Solution` (``method`` is the result's own; kept so that
    pickles of earlier versions, which hold a method's own result, still load)."""
    if not isinstance(result, _core.Result):  # a method's own result, from an earlier version
        result = _core.make_result(result, problem.to_core())
    return Solution(result, problem, tol=tol, options=options, start=start)


def _trajectory_columns() -> tuple[str, ...]:
    """``t``, the state, costate and control as the CSV file names them, and ``H``."""
    from .io import CSV_HEADER  # io imports this module

    return (*CSV_HEADER.split(","), "H")


_T = TypeVar("_T")


class _Field(Generic[_T]):
    """A read-only property returning the core result's attribute of the same name, with its
    docstring (or ``source``, a dotted path from the solution, documented by ``doc``)."""

    def __init__(self, doc: str | None = None, source: str | None = None) -> None:
        self.doc = doc
        self.source = source

    def __set_name__(self, owner: type, name: str) -> None:
        doc = self.doc or getattr(_core.Result, name).__doc__
        field = property(operator.attrgetter(self.source or f"_result.{name}"), doc=doc)
        if hasattr(field, "__set_name__"):  # Python >= 3.10: names the property in errors
            field.__set_name__(owner, name)
        setattr(owner, name, field)

    if TYPE_CHECKING:

        def __get__(self, solution: object, owner: object = None) -> _T: ...


_Array = npt.NDArray[np.float64]


class Solution:
    """The solution of a ball-and-beam optimal control problem.

    Returned by :func:`ballbeam_cpp.solve`; not meant to be constructed directly. It is an
    immutable view of the C++ core's result: every array is a read-only view of its memory.

    Parameters
    ----------
    result : ballbeam_cpp._core.Result
        The C++ solver's result.
    problem : Problem
        The problem that was solved.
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
    The trajectory is given on the solver's output grid ``t``: the CVODES output grid for
    ``"shooting"`` and ``"hybrid"``, the mesh for ``"collocation"``, whose ``u`` is the
    transcription's control (it respects ``umax``) and whose ``costate`` is the core's
    multiplier-based estimate (fourth order in the mesh width on smooth problems). Calling
    the solution evaluates the dense output anywhere in ``[0, T]``.

    Each method reports its own diagnostics and ``None`` for the others': ``segments``,
    ``node_times``, ``boundary_residual`` and ``continuation_steps`` are shooting's (also the
    hybrid's), ``intervals``, ``max_defect``, ``ipopt_iterations`` and ``ipopt_status``
    collocation's (for the hybrid, those of its seeding collocation).

    Solutions are picklable (to return them from worker processes, e.g. with Dask): every
    field and the dense output of the copy equal the original's exactly.

    In Jupyter a solution shows its key numbers, status, ``z0`` and, when matplotlib is
    installed, a small figure of ``r``, ``theta`` and ``u``; :meth:`to_pandas` gives the
    trajectory as a DataFrame.
    """

    __slots__ = ("_options", "_problem", "_result", "_start", "_tol")

    _options: dict[str, int | float | bool | None]
    _problem: Problem
    _result: _core.Result
    _start: str | None
    _tol: float

    def __init__(
        self,
        result: _core.Result,
        problem: Problem,
        *,
        tol: float,
        options: Mapping[str, int | float | bool | None],
        start: str | None = None,
    ) -> None:
        if start not in _STARTS:
            raise ValueError(f"start must be one of {_STARTS!r}, got {start!r}")
        values = (dict(options), problem, result, start, float(tol))
        for slot, value in zip(self.__slots__, values):
            object.__setattr__(self, slot, value)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Solution is immutable; {name} cannot be set")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Solution is immutable")

    # -- what was solved ------------------------------------------------------------------
    problem: _Field[Problem] = _Field("The problem that was solved.", "_problem")
    method: _Field[str] = _Field()
    tol: _Field[float] = _Field("Tolerance the solve was asked for.", "_tol")
    start: _Field[str | None] = _Field(
        """How :func:`ballbeam_cpp.solve_many` obtained this solution: ``"warm"`` (shooting
        from the nodes of a neighbouring solution), ``"cold"`` (the ordinary
        :func:`ballbeam_cpp.solve`), ``"fallback"`` (the hybrid method after warm and cold
        shooting failed); ``None`` for a solution of :func:`ballbeam_cpp.solve`.""",
        "_start",
    )
    limits: _Field[dict[str, float]] = _Field(
        "The problem's active limits (``umax``, ``theta_max``, ``r_max``), by name.",
        "_problem.limits",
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
            The same solution (sharing the core result) with :attr:`start` set.
        """
        return Solution(
            self._result, self._problem, tol=self._tol, options=self._options, start=start
        )

    result: _Field[_core.Result] = _Field(
        "The C++ core's result this solution is a view of.", "_result"
    )

    # -- the core result's fields, documented there ---------------------------------------
    converged: _Field[bool] = _Field()
    message: _Field[str] = _Field()

    @property
    def status(self) -> Status:
        """Outcome of the solve; a :class:`Status`, which is also a ``str``."""
        return Status(self._result.status.name)

    z0: _Field[_Array] = _Field()

    @property
    def costate0(self) -> _Array:
        """Costate at ``t = 0``, ``z0[4:]``, shape (4,); the gradient of ``J*`` in ``x0``."""
        return self._result.z0[4:]

    cost: _Field[float] = _Field()
    T_opt: _Field[float] = _Field()
    x_T: _Field[_Array] = _Field()
    costate_T: _Field[_Array] = _Field()
    t: _Field[_Array] = _Field()
    x: _Field[_Array] = _Field()
    costate: _Field[_Array] = _Field()
    u: _Field[_Array] = _Field()
    hamiltonian: _Field[_Array] = _Field()
    hamiltonian_spread: _Field[float] = _Field()
    minimum: _Field[bool | None] = _Field()
    conjugate_times: _Field[_Array | None] = _Field()
    iterations: _Field[int] = _Field()
    solve_time_s: _Field[float] = _Field()
    stats: _Field[dict[str, int | float]] = _Field()
    boundary_residual: _Field[float | None] = _Field()
    continuation_steps: _Field[int | None] = _Field()
    segments: _Field[int | None] = _Field()
    node_times: _Field[_Array | None] = _Field()
    intervals: _Field[int | None] = _Field()
    max_defect: _Field[float | None] = _Field()
    ipopt_iterations: _Field[int | None] = _Field()
    ipopt_status: _Field[str | None] = _Field()

    # -- dense output ---------------------------------------------------------------------
    def __call__(self, t: npt.ArrayLike) -> _Array:
        """Evaluate ``z(t) = [x(t), lambda(t)]`` from the solver's dense output.

        Parameters
        ----------
        t : float or array_like
            Times in ``[0, T]``.

        Returns
        -------
        ndarray
            Shape (8,) for a scalar ``t``, else ``(8,) + t.shape`` (like the ``sol`` of
            :func:`scipy.integrate.solve_bvp`). Shooting integrates from the nearest node;
            collocation gives the cubic Hermite state (slopes ``f(x_k, u_k)``, fourth
            order) and the linear interpolant of the costate (second order).

        Raises
        ------
        ValueError
            If ``t`` is not real, not finite, or outside ``[0, T]``.
        """
        return self._result(t)

    # -- export ---------------------------------------------------------------------------
    #: The keys of :meth:`to_dict` after ``problem``, ``limits``, ``tol`` and ``options``.
    _SUMMARY = (
        *("z0", "costate0", "cost", "T_opt", "x_T", "costate_T", "boundary_residual"),
        *("hamiltonian_spread", "minimum", "conjugate_times", "iterations"),
        *("continuation_steps", "segments", "node_times", "solve_time_s", "stats"),
        *("intervals", "max_defect", "ipopt_iterations", "ipopt_status", "start"),
    )

    def to_dict(self) -> dict[str, Any]:
        """Return the solution's summary as a JSON-ready document.

        Returns
        -------
        dict
            Keys ``version``, ``method``, ``converged``, ``status``, ``message``,
            ``problem`` (all parameters, with the limits that are set), ``limits``, ``tol``,
            ``options``, then the attributes ``z0``, ``costate0``, ``cost``, ``T_opt``,
            ``x_T``, ``costate_T``, ``boundary_residual``, ``hamiltonian_spread``, ``minimum``,
            ``conjugate_times``, ``iterations``,
            ``continuation_steps``, ``segments``, ``node_times``, ``solve_time_s``,
            ``stats``, ``intervals``, ``max_defect``, ``ipopt_iterations``,
            ``ipopt_status`` and ``start``. Plain Python types only; a method's missing
            diagnostics and non-finite numbers (possible after a failed solve) are
            ``None``. The trajectory is not included (see
            :func:`ballbeam_cpp.io.write_output`).
        """
        document: dict[str, Any] = {
            "version": str(_core.__version__),
            "method": self.method,
            "converged": self.converged,
            "status": self.status.value,
            "message": self.message,
            "problem": self._problem.as_dict(),
            "limits": self.limits,
            "tol": self._tol,
            "options": dict(self._options),
        }
        document.update((name, _json(getattr(self, name))) for name in self._SUMMARY)
        return document

    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]:
        state = (self._result, self._problem, self.method, self._tol, self._options, self._start)
        return (_restore, state)

    def to_pandas(self) -> Any:
        """Return the trajectory as a pandas DataFrame, one row per point of the output grid.

        Returns
        -------
        pandas.DataFrame
            Index ``t`` (:attr:`t`) and the columns of the CSV file that
            :func:`ballbeam_cpp.io.write_output` writes (:data:`ballbeam_cpp.io.CSV_HEADER`):
            the state ``x1`` to ``x4`` (``r``, ``r'``, ``theta``, ``theta'``; :attr:`x`), the
            costate ``lambda1`` to ``lambda4`` (:attr:`costate`) and the control ``u``
            (:attr:`u`), then the Hamiltonian ``H`` (:attr:`hamiltonian`). Copies of the
            solution's arrays, equal to them bit for bit; no rows for a solve that failed
            without a trajectory.

        Raises
        ------
        ImportError
            If pandas is not installed (``pip install "ballbeam-cpp[pandas]"``).

        Examples
        --------
        >>> import ballbeam_cpp
        >>> frame = ballbeam_cpp.solve().to_pandas()
        >>> list(frame.columns)
        ['x1', 'x2', 'x3', 'x4', 'lambda1', 'lambda2', 'lambda3', 'lambda4', 'u', 'H']
        >>> frame.index.name, len(frame)
        ('t', 301)
        >>> float(frame["x1"].iloc[0])  # r(0) of the paper's problem
        2.0
        """
        pandas = _display.require("pandas", "pandas", "Solution.to_pandas")
        time, *names = _trajectory_columns()
        values = [*self.x, *self.costate, self.u, self.hamiltonian]
        index = pandas.Index(self.t, name=time, copy=True)
        return pandas.DataFrame(dict(zip(names, values)), index=index, copy=True)

    #: A method's own scalar diagnostics, shown where the method has them.
    _DIAGNOSTICS = (
        *("minimum", "segments", "boundary_residual", "continuation_steps"),
        *("intervals", "max_defect", "ipopt_iterations", "ipopt_status"),
    )

    def _summary(self) -> _display.Summary:
        """The key numbers, the status and ``z0`` (headed as :meth:`to_pandas`'s columns)."""
        number = _display.number
        present = [name for name in self._DIAGNOSTICS if getattr(self, name) is not None]
        rows = [
            ("method", self.method),
            ("message", self.message),
            ("cost J*", number(self.cost, 13)),
            ("iterations", number(self.iterations)),
            ("solve time", f"{number(self.solve_time_s, 3)} s"),
            ("tol", number(self._tol, 3)),
            ("Hamiltonian spread", number(self.hamiltonian_spread, 3)),
            *((name, number(getattr(self, name), 3)) for name in present),
            *((("start", self._start),) if self._start else ()),
            ("problem", repr(self._problem)),
        ]
        z0 = _display.Table((tuple(number(v, 10) for v in self.z0),), _trajectory_columns()[1:9])
        tables = (_display.Table(tuple(rows)), z0)
        return _display.Summary("Solution", self.status.value, self.converged, tables)

    def _repr_html_(self) -> str:
        """Jupyter's view: the key numbers, ``z0`` and, with matplotlib, the trajectory."""
        figure = _display.trajectory_figure([("", self.t, self.x, self.u)], self.limits)
        return self._summary().html(figure)

    def __repr__(self) -> str:
        if self.method == "collocation":
            details = f"intervals={self.intervals}, max_defect={self.max_defect:.3g}"
        else:
            details = f"segments={self.segments}, boundary_residual={self.boundary_residual:.3g}"
        return (
            f"Solution(method={self.method!r}, status={self.status.value!r}, "
            f"cost={self.cost:.13g}, iterations={self.iterations}, {details})"
        )
