"""The ball-and-beam optimal control problem as an immutable value.

The problem (Palmer & Feng 1999, eqs. (1), (3)-(4), in their weighted form) is::

    x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = u,
    J = int_0^T  sum_i Q_i (x_i - xf_i)^2 + R u^2  dt,   x(0) = x0,  x(T) = xf,

optionally with the limits ``|u| <= umax``, ``|theta| = |x3| <= theta_max`` and
``|r| = |x1| <= r_max`` (only the collocation method models them).

:class:`Problem` checks every field, naming it and its allowed range, before anything reaches
the C++ core (which checks again, with the same rules).
"""

from __future__ import annotations

import functools
import math
import operator
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, Final, Generic, TypeVar, Union

import numpy as np
import numpy.typing as npt

from . import _core

__all__ = ["FIELD_RULES", "LIMITS", "MAX_HORIZON", "Problem", "RealLike"]

#: Largest final time accepted (the C++ core's ``kMaxHorizon``): beyond it the growth of the
#: Hamiltonian system over the horizon makes any answer meaningless in double precision.
MAX_HORIZON: Final[float] = float(_core.MAX_HORIZON)

#: What each field must be, as used in the error messages ("<field> <rule>, got <value>").
FIELD_RULES: Final[Mapping[str, str]] = {
    "alpha": "must be a finite number > 0",
    "beta": "must be a finite number > 0",
    "T": f"must be a finite number in (0, {MAX_HORIZON:g}]",
    "x0": "must have 4 finite entries",
    "xf": "must have 4 finite entries",
    "Q": "must be a finite number > 0 or have 4 finite entries > 0",
    "R": "must be a finite number > 0",
    "umax": "must be None (no limit) or a finite number > 0",
    "theta_max": "must be None (no limit) or a finite number > 0",
    "r_max": "must be None (no limit) or a finite number > 0",
}

#: A real scalar: a Python float or int, or a NumPy floating or integer scalar.
RealLike = Union[float, np.floating[Any], np.integer[Any]]

#: The optional limits: ``|u| <= umax``, ``|x3| <= theta_max``, ``|x1| <= r_max``.
LIMITS: Final[tuple[str, ...]] = ("umax", "theta_max", "r_max")

_T = TypeVar("_T")
_Array = npt.NDArray[np.float64]


def _invalid(name: str, got: str) -> ValueError:
    return ValueError(f"{name} {FIELD_RULES[name]}, got {got}")


def _has_bool(value: object) -> bool:
    """Whether a (nested) list or tuple holds a bool, which numpy would turn into 0 or 1."""
    if isinstance(value, (list, tuple)):
        return any(_has_bool(item) for item in value)
    return isinstance(value, (bool, np.bool_))


def _real_array(name: str, value: object) -> _Array:
    """A new float array of ``value``, refusing strings, booleans and non-numbers."""
    # A bool among numbers, e.g. x0=[True, 0, 0, 0], is as likely a mistake as a bool alone,
    # but numpy converts the mixed list to numbers; refuse it before it does.
    if isinstance(value, (str, bytes)) or _has_bool(value):
        raise _invalid(name, repr(value))
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # ragged nested sequences, objects numpy cannot convert
        raise _invalid(name, repr(value)) from None
    # Only integer and floating dtypes: not bool (a likely mistake), complex, str or object.
    if array.dtype.kind not in "iuf":
        raise _invalid(name, repr(value))
    return array.astype(np.float64)


def _scalar(name: str, value: object, upper: float = math.inf) -> float:
    """A finite number in (0, ``upper``]."""
    array = _real_array(name, value)
    if array.ndim != 0:
        raise _invalid(name, f"an array of shape {array.shape}")
    number = float(array)
    if not (math.isfinite(number) and 0.0 < number <= upper):
        raise _invalid(name, repr(number))
    return number


def _limit(name: str, value: object) -> float | None:
    return None if value is None else _scalar(name, value)


def _vector(name: str, value: object, positive: bool = False) -> _Array:
    """A read-only array of 4 finite entries (> 0 if ``positive``, which allows a scalar)."""
    array = _real_array(name, value)
    if positive and array.ndim == 0:  # a scalar weight means four equal weights
        array = np.full(4, _scalar(name, array))
    if array.shape != (4,):
        got = f"{array.size} entries" if array.ndim == 1 else f"an array of shape {array.shape}"
        raise _invalid(name, got)
    for index, entry in enumerate(array):
        if not (math.isfinite(entry) and (entry > 0.0 or not positive)):
            raise _invalid(name, f"{float(entry)!r} at index {index}")
    array.setflags(write=False)
    return array


#: Each field's check, in the order the fields are checked (and listed, and shown).
_CHECKS: Final[Mapping[str, Callable[[str, object], Any]]] = {
    "alpha": _scalar,
    "beta": _scalar,
    "T": functools.partial(_scalar, upper=MAX_HORIZON),
    "x0": _vector,
    "xf": _vector,
    "Q": functools.partial(_vector, positive=True),
    "R": _scalar,
    **dict.fromkeys(LIMITS, _limit),
}


class _Field(Generic[_T]):
    """A read-only property of :class:`Problem` returning its slot ``_<name>``."""

    def __init__(self, doc: str) -> None:
        self.doc = doc

    def __set_name__(self, owner: type, name: str) -> None:
        setattr(owner, name, property(operator.attrgetter(f"_{name}"), doc=self.doc))

    if TYPE_CHECKING:

        def __get__(self, problem: object, owner: object = None) -> _T: ...


def _restore(fields: dict[str, Any]) -> Problem:
    """Rebuild a pickled :class:`Problem` (its constructor is keyword-only)."""
    return Problem(**fields)


class Problem:
    """An immutable fixed-final-time ball-and-beam optimal control problem.

    The defaults are the paper's problem (Palmer & Feng 1999, Sections 2 and 4).

    Parameters
    ----------
    alpha : float, default 0.7143
        Mass and inertia factor of the ball, paper eq. (2); finite, > 0.
    beta : float, default 9.81
        Gravitational acceleration; finite, > 0.
    T : float, default 6.0
        Final time; finite, in (0, 1e4].
    x0 : array_like, shape (4,), default (2, 0, 0, 0)
        Initial state ``[r, r', theta, theta']``; finite.
    xf : array_like, shape (4,), default (0, 0, 0, 0)
        Target state at ``t = T``; finite.
    Q : float or array_like, shape (4,), default (1, 1, 1, 1)
        Diagonal state weights, each finite and > 0; a scalar means four equal weights.
    R : float, default 1.0
        Control weight; finite, > 0.
    umax : float, optional
        Limit ``|u| <= umax`` on the control; ``None`` (default) for none; finite, > 0.
    theta_max : float, optional
        Limit ``|x3| <= theta_max`` on the beam angle; ``None`` for none; finite, > 0.
    r_max : float, optional
        Limit ``|x1| <= r_max`` on the ball position; ``None`` for none; finite, > 0.

    Raises
    ------
    ValueError
        If a field is malformed, non-finite or out of range; the message names the field
        and its allowed range.

    Notes
    -----
    Vectors are stored as read-only ``float64`` arrays of shape (4,). Two problems are equal
    when all their fields (limits included) are equal; problems are hashable. Use
    :meth:`replace` to derive a changed copy. The limits are modelled by the collocation
    method only; :func:`ballbeam_cpp.solve` refuses them for the others.

    Examples
    --------
    >>> Problem(T=4.0).T
    4.0
    >>> Problem(Q=2.0).Q
    array([2., 2., 2., 2.])
    """

    __slots__ = tuple(f"_{name}" for name in _CHECKS)

    def __init__(
        self,
        *,
        alpha: RealLike = 0.7143,
        beta: RealLike = 9.81,
        T: RealLike = 6.0,
        x0: npt.ArrayLike = (2.0, 0.0, 0.0, 0.0),
        xf: npt.ArrayLike = (0.0, 0.0, 0.0, 0.0),
        Q: npt.ArrayLike = (1.0, 1.0, 1.0, 1.0),
        R: RealLike = 1.0,
        umax: RealLike | None = None,
        theta_max: RealLike | None = None,
        r_max: RealLike | None = None,
    ) -> None:
        given = locals()  # the arguments, by name
        for name, check in _CHECKS.items():
            object.__setattr__(self, f"_{name}", check(name, given[name]))

    alpha: _Field[float] = _Field("Mass and inertia factor of the ball.")
    beta: _Field[float] = _Field("Gravitational acceleration.")
    T: _Field[float] = _Field("Final time.")
    x0: _Field[_Array] = _Field("Initial state, read-only array of shape (4,).")
    xf: _Field[_Array] = _Field("Target state at ``t = T``, read-only array of shape (4,).")
    Q: _Field[_Array] = _Field("Diagonal state weights, read-only array of shape (4,).")
    R: _Field[float] = _Field("Control weight.")
    umax: _Field[float | None] = _Field("Limit ``|u| <= umax`` on the control, or ``None``.")
    theta_max: _Field[float | None] = _Field("Limit ``|x3| <= theta_max`` on the angle, or None.")
    r_max: _Field[float | None] = _Field("Limit ``|x1| <= r_max`` on the position, or None.")

    @property
    def limits(self) -> dict[str, float]:
        """The limits that are set, by name (``umax``, ``theta_max``, ``r_max``); a copy."""
        return {name: value for name in LIMITS if (value := getattr(self, name)) is not None}

    # -- immutability ---------------------------------------------------------------------
    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Problem is immutable; use Problem.replace({name}=...) instead")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Problem is immutable")

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        return (_restore, (self._fields(),))

    # -- derived values -------------------------------------------------------------------
    def _fields(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in _CHECKS}

    def _plain(self) -> dict[str, Any]:
        """The fields that are set, as floats and tuples of floats."""
        return {
            name: tuple(value.tolist()) if isinstance(value, np.ndarray) else value
            for name, value in self._fields().items()
            if value is not None
        }

    def replace(self, **changes: Any) -> Problem:
        """Return a copy with some fields changed.

        Parameters
        ----------
        **changes
            New values of fields, by name; validated as in the constructor.

        Returns
        -------
        Problem
            The changed copy.

        Raises
        ------
        TypeError
            If a name is not a field.
        ValueError
            If a new value is invalid.
        """
        unknown = sorted(set(changes) - set(_CHECKS))
        if unknown:
            raise TypeError(f"unknown Problem field(s): {', '.join(unknown)}")
        return Problem(**{**self._fields(), **changes})

    def to_core(self) -> _core.Problem:
        """Build the C++ core's problem object.

        Returns
        -------
        ballbeam_cpp._core.Problem
            The same problem, limits included, for the functions of the private ``_core``
            extension.
        """
        return _core.Problem(**self._fields())

    def as_dict(self) -> dict[str, float | list[float]]:
        """Return the fields as plain floats and lists, ready for JSON.

        Returns
        -------
        dict
            ``{"alpha": float, "beta": float, "T": float, "x0": [4 floats], "xf": [...],
            "Q": [...], "R": float}`` plus ``umax``, ``theta_max``, ``r_max`` (floats) for
            the limits that are set; ``Problem(**problem.as_dict()) == problem``.
        """
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self._plain().items()}

    # -- value semantics ------------------------------------------------------------------
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Problem):
            return NotImplemented
        return self._plain() == other._plain()

    def __hash__(self) -> int:
        return hash(tuple(self._plain().items()))

    def __repr__(self) -> str:
        shown = ", ".join(f"{name}={value!r}" for name, value in self._plain().items())
        return f"Problem({shown})"
