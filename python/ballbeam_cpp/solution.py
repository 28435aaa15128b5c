"""The result of a solve: the optimal trajectory, its cost and the solver's diagnostics."""

from __future__ import annotations

import enum
import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _core
from .problem import Problem

__all__ = ["Solution", "Status"]


class Status(str, enum.Enum):
    """Outcome of a solve; mirrors ``ballbeam_cpp._core.Status``.

    A member is also the string of its name, so ``solution.status == "converged"`` holds
    and the status serialises to JSON as that string.
    """

    converged = "converged"
    max_iterations = "max_iterations"
    integration_failure = "integration_failure"
    singular_jacobian = "singular_jacobian"
    line_search_failure = "line_search_failure"
    continuation_failure = "continuation_failure"
    infeasible = "infeasible"

    def __str__(self) -> str:
        return self.value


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


class Solution:
    """The solution of a ball-and-beam optimal control problem.

    Returned by :func:`ballbeam_cpp.solve`; not meant to be constructed directly.

    Parameters
    ----------
    result : ballbeam_cpp._core.ShootingResult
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

    Notes
    -----
    All arrays are read-only. The trajectory is given on the solver's output grid
    ``t`` (columns of ``x``, ``costate`` and ``u``); calling the solution evaluates the
    solver's dense output anywhere in ``[0, T]``.
    """

    __slots__ = (
        "_costate",
        "_hamiltonian",
        "_method",
        "_node_times",
        "_options",
        "_problem",
        "_result",
        "_stats",
        "_status",
        "_t",
        "_tol",
        "_u",
        "_x",
        "_z0",
    )

    def __init__(
        self,
        result: _core.ShootingResult,
        problem: Problem,
        *,
        method: str,
        tol: float,
        options: Mapping[str, int | bool | None],
    ) -> None:
        self._result = result
        self._problem = problem
        self._method = method
        self._tol = float(tol)
        self._options = dict(options)
        self._status = Status(result.status.name)
        self._z0 = _frozen(result.z0, (8,))
        self._t = _frozen(result.t)
        n = self._t.size
        z = np.asarray(result.z, dtype=np.float64).reshape(n, 8)
        self._x = _frozen(z[:, :4].T)
        self._costate = _frozen(z[:, 4:].T)
        self._u = _frozen(result.u, (n,))
        self._hamiltonian = _frozen(result.hamiltonian, (n,))
        self._node_times = _frozen(result.node_times)
        self._stats = {str(key): _stat(value) for key, value in dict(result.stats).items()}

    # -- what was solved ------------------------------------------------------------------
    @property
    def problem(self) -> Problem:
        """The problem that was solved."""
        return self._problem

    @property
    def method(self) -> str:
        """Name of the method used (``"shooting"``)."""
        return self._method

    @property
    def tol(self) -> float:
        """Tolerance the solve was asked for."""
        return self._tol

    # -- outcome --------------------------------------------------------------------------
    @property
    def converged(self) -> bool:
        """Whether the solver met its tolerance."""
        return bool(self._result.converged)

    @property
    def status(self) -> Status:
        """Outcome of the solve; a :class:`Status`, which is also a ``str``."""
        return self._status

    @property
    def message(self) -> str:
        """The solver's description of the outcome."""
        return str(self._result.message)

    # -- answer ---------------------------------------------------------------------------
    @property
    def z0(self) -> npt.NDArray[np.float64]:
        """State and costate at ``t = 0``, ``[x(0), lambda(0)]``, shape (8,)."""
        return self._z0

    @property
    def costate0(self) -> npt.NDArray[np.float64]:
        """Costate at ``t = 0``, ``z0[4:]``, shape (4,); the gradient of ``J*`` in ``x0``."""
        return self._z0[4:]

    @property
    def cost(self) -> float:
        """Optimal cost ``J*``."""
        return float(self._result.cost)

    # -- trajectory -----------------------------------------------------------------------
    @property
    def t(self) -> npt.NDArray[np.float64]:
        """Output grid, shape (n,), from 0 to ``T``."""
        return self._t

    @property
    def x(self) -> npt.NDArray[np.float64]:
        """State on the grid, shape (4, n)."""
        return self._x

    @property
    def costate(self) -> npt.NDArray[np.float64]:
        """Costate on the grid, shape (4, n)."""
        return self._costate

    @property
    def u(self) -> npt.NDArray[np.float64]:
        """Optimal control on the grid, ``-costate[3] / (2 R)``, shape (n,)."""
        return self._u

    @property
    def hamiltonian(self) -> npt.NDArray[np.float64]:
        """Hamiltonian on the grid, shape (n,); constant along an exact optimal trajectory."""
        return self._hamiltonian

    # -- diagnostics ----------------------------------------------------------------------
    @property
    def boundary_residual(self) -> float:
        """Largest boundary-condition or segment-matching defect."""
        return float(self._result.boundary_residual)

    @property
    def hamiltonian_spread(self) -> float:
        """Largest ``|H(t) - H(0)|`` on the output grid."""
        return float(self._result.hamiltonian_spread)

    @property
    def iterations(self) -> int:
        """Newton iterations taken."""
        return int(self._result.iterations)

    @property
    def continuation_steps(self) -> int:
        """Homotopy steps in ``x0`` taken; 0 when Newton converged from the initial guess."""
        return int(self._result.continuation_steps)

    @property
    def segments(self) -> int:
        """Number of shooting segments used."""
        return int(self._result.segments)

    @property
    def node_times(self) -> npt.NDArray[np.float64]:
        """Times of the shooting nodes, shape (segments + 1,)."""
        return self._node_times

    @property
    def stats(self) -> dict[str, int | float]:
        """Integrator counters (``steps``, ``rhs_evals``, ...); a copy."""
        return dict(self._stats)

    @property
    def solve_time_s(self) -> float:
        """Wall-clock time of the solve in seconds."""
        return float(self._result.solve_time_s)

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
            :func:`scipy.integrate.solve_bvp`).

        Raises
        ------
        ValueError
            If ``t`` is not real, not finite, or outside ``[0, T]``.
        """
        horizon = self._problem.T
        rule = f"must be real, finite and in [0, T] = [0, {horizon!r}]"
        if isinstance(t, (str, bytes)):
            raise ValueError(f"t {rule}, got {t!r}")
        times = np.asarray(t)
        if times.dtype.kind not in "iuf":
            raise ValueError(f"t {rule}, got {t!r}")
        flat = np.ascontiguousarray(times, dtype=np.float64).ravel()
        bad = ~(np.isfinite(flat) & (flat >= 0.0) & (flat <= horizon))
        if bad.any():
            raise ValueError(f"t {rule}, got {float(flat[np.argmax(bad)])!r}")
        if flat.size == 0:
            values = np.empty((0, 8))
        else:
            values = np.asarray(self._result.evaluate(flat), dtype=np.float64)
        return np.ascontiguousarray(values.reshape(flat.size, 8).T).reshape((8, *times.shape))

    # -- export ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Return the solution's summary as a JSON-ready document.

        Returns
        -------
        dict
            Keys ``version``, ``method``, ``converged``, ``status``, ``message``,
            ``problem`` (all parameters), ``tol``, ``options``, ``z0`` (8 numbers),
            ``costate0`` (4), ``cost``, ``boundary_residual``, ``hamiltonian_spread``,
            ``iterations``, ``continuation_steps``, ``segments``, ``node_times``,
            ``solve_time_s``, ``stats``. Plain Python types only; non-finite numbers
            (possible after a failed solve) are ``None``. The trajectory is not included (see
            :func:`ballbeam_cpp.io.write_output`).
        """
        return {
            "version": str(_core.__version__),
            "method": self._method,
            "converged": self.converged,
            "status": self._status.value,
            "message": self.message,
            "problem": self._problem.as_dict(),
            "tol": self._tol,
            "options": dict(self._options),
            "z0": json_list(self._z0),
            "costate0": json_list(self.costate0),
            "cost": _json_float(self.cost),
            "boundary_residual": _json_float(self.boundary_residual),
            "hamiltonian_spread": _json_float(self.hamiltonian_spread),
            "iterations": self.iterations,
            "continuation_steps": self.continuation_steps,
            "segments": self.segments,
            "node_times": json_list(self._node_times),
            "solve_time_s": self.solve_time_s,
            "stats": dict(self._stats),
        }

    def __repr__(self) -> str:
        return (
            f"Solution(method={self._method!r}, status={self._status.value!r}, "
            f"cost={self.cost:.13g}, iterations={self.iterations}, segments={self.segments}, "
            f"boundary_residual={self.boundary_residual:.3g})"
        )
