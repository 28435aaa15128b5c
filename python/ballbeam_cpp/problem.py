"""The ball-and-beam optimal control problem as an immutable value.

The problem (Palmer & Feng 1999, eqs. (1), (3)-(4), in their weighted form) is::

    x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = u,
    J = int_0^T  sum_i Q_i (x_i - xf_i)^2 + R u^2  dt,   x(0) = x0,  x(T) = xf,

optionally with the limits ``|u| <= umax``, ``|theta| = |x3| <= theta_max`` and
``|r| = |x1| <= r_max`` (only the collocation method models them).

:class:`Problem` validates every field in Python, so that a mistake is reported with the
field's name and its allowed range before anything reaches the C++ core (which validates
again, with the same rules).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Final, Union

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

_FIELDS: Final[tuple[str, ...]] = ("alpha", "beta", "T", "x0", "xf", "Q", "R")

#: The optional limits: ``|u| <= umax``, ``|x3| <= theta_max``, ``|x1| <= r_max``.
LIMITS: Final[tuple[str, ...]] = ("umax", "theta_max", "r_max")


def _invalid(name: str, got: str) -> ValueError:
    return ValueError(f"{name} {FIELD_RULES[name]}, got {got}")


def _has_bool(value: object) -> bool:
    """Whether a (nested) list or tuple holds a bool, which numpy would turn into 0 or 1."""
    if isinstance(value, (list, tuple)):
        return any(_has_bool(item) for item in value)
    return isinstance(value, (bool, np.bool_))


def _real_array(name: str, value: object) -> npt.NDArray[np.float64]:
    """Convert ``value`` to a float array, rejecting strings, booleans and non-numbers."""
    if isinstance(value, (str, bytes)):
        raise _invalid(name, repr(value))
    # A bool among numbers, e.g. x0=[True, 0, 0, 0], is as likely a mistake as a bool alone,
    # but numpy converts the mixed list to numbers; refuse it before it does.
    if isinstance(value, (list, tuple)) and _has_bool(value):
        raise _invalid(name, repr(value))
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):  # ragged nested sequences, objects numpy cannot convert
        raise _invalid(name, repr(value)) from None
    # Only integer and floating dtypes: not bool (a likely mistake), complex, str or object.
    if array.dtype.kind not in "iuf":
        raise _invalid(name, repr(value))
    return array.astype(np.float64)


def _positive_scalar(name: str, value: object, upper: float = math.inf) -> float:
    array = _real_array(name, value)
    if array.ndim != 0:
        raise _invalid(name, f"an array of shape {array.shape}")
    number = float(array)
    if not (math.isfinite(number) and 0.0 < number <= upper):
        raise _invalid(name, repr(number))
    return number


def _limit(name: str, value: object) -> float | None:
    """Validate an optional limit: ``None`` (no limit) or a finite number > 0."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):  # a likely mistake, not a number
        raise _invalid(name, repr(value))
    return _positive_scalar(name, value)


def _frozen(array: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    array = np.array(array, dtype=np.float64, copy=True)
    array.setflags(write=False)
    return array


def _vector(name: str, value: object) -> npt.NDArray[np.float64]:
    array = _real_array(name, value)
    if array.shape != (4,):
        if array.ndim == 1:
            raise _invalid(name, f"{array.size} entries")
        raise _invalid(name, f"an array of shape {array.shape}")
    for index, entry in enumerate(array):
        if not math.isfinite(entry):
            raise _invalid(name, f"{float(entry)!r} at index {index}")
    return _frozen(array)


def _weights(name: str, value: object) -> npt.NDArray[np.float64]:
    array = _real_array(name, value)
    if array.ndim == 0:  # a scalar means four equal weights
        weight = float(array)
        if not (math.isfinite(weight) and weight > 0.0):
            raise _invalid(name, repr(weight))
        return _frozen(np.full(4, weight))
    if array.shape != (4,):
        if array.ndim == 1:
            raise _invalid(name, f"{array.size} entries")
        raise _invalid(name, f"an array of shape {array.shape}")
    for index, entry in enumerate(array):
        if not (math.isfinite(entry) and entry > 0.0):
            raise _invalid(name, f"{float(entry)!r} at index {index}")
    return _frozen(array)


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

    __slots__ = ("_Q", "_R", "_T", "_alpha", "_beta", "_r_max", "_theta_max", "_umax", "_x0", "_xf")

    _alpha: float
    _beta: float
    _T: float
    _x0: npt.NDArray[np.float64]
    _xf: npt.NDArray[np.float64]
    _Q: npt.NDArray[np.float64]
    _R: float
    _umax: float | None
    _theta_max: float | None
    _r_max: float | None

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
        values = {
            "_alpha": _positive_scalar("alpha", alpha),
            "_beta": _positive_scalar("beta", beta),
            "_T": _positive_scalar("T", T, upper=MAX_HORIZON),
            "_x0": _vector("x0", x0),
            "_xf": _vector("xf", xf),
            "_Q": _weights("Q", Q),
            "_R": _positive_scalar("R", R),
            "_umax": _limit("umax", umax),
            "_theta_max": _limit("theta_max", theta_max),
            "_r_max": _limit("r_max", r_max),
        }
        for slot, value in values.items():
            object.__setattr__(self, slot, value)

    # -- fields ---------------------------------------------------------------------------
    @property
    def alpha(self) -> float:
        """Mass and inertia factor of the ball."""
        return self._alpha

    @property
    def beta(self) -> float:
        """Gravitational acceleration."""
        return self._beta

    @property
    def T(self) -> float:
        """Final time."""
        return self._T

    @property
    def x0(self) -> npt.NDArray[np.float64]:
        """Initial state, read-only array of shape (4,)."""
        return self._x0

    @property
    def xf(self) -> npt.NDArray[np.float64]:
        """Target state at ``t = T``, read-only array of shape (4,)."""
        return self._xf

    @property
    def Q(self) -> npt.NDArray[np.float64]:
        """Diagonal state weights, read-only array of shape (4,)."""
        return self._Q

    @property
    def R(self) -> float:
        """Control weight."""
        return self._R

    @property
    def umax(self) -> float | None:
        """Limit ``|u| <= umax`` on the control, or ``None``."""
        return self._umax

    @property
    def theta_max(self) -> float | None:
        """Limit ``|x3| <= theta_max`` on the beam angle, or ``None``."""
        return self._theta_max

    @property
    def r_max(self) -> float | None:
        """Limit ``|x1| <= r_max`` on the ball position, or ``None``."""
        return self._r_max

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
        return {name: getattr(self, name) for name in (*_FIELDS, *LIMITS)}

    def replace(self, **changes: Any) -> Problem:
        """Return a copy with some fields changed.

        Parameters
        ----------
        **changes
            New values of fields, by name (``alpha``, ``beta``, ``T``, ``x0``, ``xf``, ``Q``,
            ``R``, ``umax``, ``theta_max``, ``r_max``); validated as in the constructor.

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
        unknown = sorted(set(changes) - {*_FIELDS, *LIMITS})
        if unknown:
            raise TypeError(f"unknown Problem field(s): {', '.join(unknown)}")
        fields = self._fields()
        fields.update(changes)
        return Problem(**fields)

    def to_core(self) -> _core.Problem:
        """Build the C++ core's problem object.

        Returns
        -------
        ballbeam_cpp._core.Problem
            The same problem, limits included, for the functions of the private ``_core``
            extension.
        """
        return _core.Problem(
            self._alpha,
            self._beta,
            self._T,
            self._x0,
            self._xf,
            self._Q,
            self._R,
            umax=self._umax,
            theta_max=self._theta_max,
            r_max=self._r_max,
        )

    def as_dict(self) -> dict[str, float | list[float]]:
        """Return the fields as plain floats and lists, ready for JSON.

        Returns
        -------
        dict
            ``{"alpha": float, "beta": float, "T": float, "x0": [4 floats], "xf": [...],
            "Q": [...], "R": float}`` plus ``umax``, ``theta_max``, ``r_max`` (floats) for
            the limits that are set; ``Problem(**problem.as_dict()) == problem``.
        """
        document: dict[str, float | list[float]] = {
            "alpha": self._alpha,
            "beta": self._beta,
            "T": self._T,
            "x0": [float(v) for v in self._x0],
            "xf": [float(v) for v in self._xf],
            "Q": [float(v) for v in self._Q],
            "R": self._R,
        }
        document.update(self.limits)
        return document

    # -- value semantics ------------------------------------------------------------------
    def _key(self) -> tuple[float | None, ...]:
        return (
            self._alpha,
            self._beta,
            self._T,
            *map(float, self._x0),
            *map(float, self._xf),
            *map(float, self._Q),
            self._R,
            self._umax,
            self._theta_max,
            self._r_max,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Problem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def __repr__(self) -> str:
        def vector(array: npt.NDArray[np.float64]) -> str:
            return "(" + ", ".join(repr(float(v)) for v in array) + ")"

        limits = "".join(f", {name}={value!r}" for name, value in self.limits.items())
        return (
            f"Problem(alpha={self._alpha!r}, beta={self._beta!r}, T={self._T!r}, "
            f"x0={vector(self._x0)}, xf={vector(self._xf)}, Q={vector(self._Q)}, "
            f"R={self._R!r}{limits})"
        )
