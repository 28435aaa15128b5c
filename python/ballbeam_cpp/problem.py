"""The ball-and-beam optimal control problem as an immutable value.

The problem (Palmer & Feng 1999, eqs. (1), (3)-(4), in their weighted form) is::

    x1' = x2,  x2' = alpha (x1 x4^2 - beta sin x3),  x3' = x4,  x4' = u,
    J = int_0^T  sum_i Q_i (x_i - xf_i)^2 + R u^2  dt,   x(0) = x0,  x(T) = xf,

optionally with the limits ``|u| <= umax``, ``|theta| = |x3| <= theta_max`` and
``|r| = |x1| <= r_max`` (only the collocation method models them), and with the paper's
general cost, eq. (3): ``J = phi(x(T), T) + int_0^T L dt``, where some components of x(T) may
be free with the terminal penalty ``phi = sum_i S_i (x_i(T) - xf_i)^2`` and T may be free,
priced by ``time_weight * T``.

:class:`Problem` is the C++ core's problem with keyword arguments: the core checks every
field, naming it and its allowed range.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, Final, Union

import numpy as np
import numpy.typing as npt

from . import _core

__all__ = ["FIELD_RULES", "LIMITS", "MAX_HORIZON", "Problem", "RealLike"]

#: Largest final time accepted (the C++ core's ``kMaxHorizon``): beyond it the growth of the
#: Hamiltonian system over the horizon makes any answer meaningless in double precision.
MAX_HORIZON: Final[float] = float(_core.MAX_HORIZON)

#: What each field must be, as the error messages say ("<field> <rule>, got <value>"), in the
#: order the fields are checked; from the core.
FIELD_RULES: Final[Mapping[str, str]] = MappingProxyType(dict(_core.PROBLEM_FIELD_RULES))

#: A real scalar: a Python float or int, or a NumPy floating or integer scalar.
RealLike = Union[float, np.floating[Any], np.integer[Any]]

#: The optional limits: ``|u| <= umax``, ``|x3| <= theta_max``, ``|x1| <= r_max``.
LIMITS: Final[tuple[str, ...]] = ("umax", "theta_max", "r_max")


def _restore(fields: dict[str, Any]) -> Problem:
    """Rebuild a pickled :class:`Problem` (its constructor is keyword-only)."""
    return Problem(**fields)


class Problem(_core.Problem):
    """An immutable ball-and-beam optimal control problem.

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
    free_final : sequence of int, default ()
        The components of x(T), numbered 1 to 4, that are free instead of fixed at ``xf``;
        each is penalised by ``S_i (x_i(T) - xf_i)^2`` instead.
    S : float or array_like, shape (4,), default 0
        Terminal weights, each finite and >= 0 (0: fully free), zero where x(T) is fixed; a
        scalar is the weight of every free component.
    free_T : bool, default False
        Whether the final time is free: the solve minimises ``J + time_weight * T`` over T too,
        from ``T`` as the initial guess, and reports the optimal T.
    time_weight : float, optional
        The price w > 0 of time when ``free_T`` (required then); ``None`` otherwise.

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
    >>> Problem(free_final=(3, 4), S=(0, 0, 1, 1)).S
    array([0., 0., 1., 1.])
    """

    __slots__ = ()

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
        free_final: Sequence[int] = (),
        S: npt.ArrayLike = 0.0,
        free_T: bool = False,
        time_weight: RealLike | None = None,
    ) -> None:
        super().__init__(
            alpha,
            beta,
            T,
            x0,
            xf,
            Q,
            R,
            umax=umax,
            theta_max=theta_max,
            r_max=r_max,
            free_final=free_final,
            S=S,
            free_T=free_T,
            time_weight=time_weight,
        )

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"Problem is immutable; use Problem.replace({name}=...) instead")

    def __delattr__(self, name: str) -> None:
        raise AttributeError("Problem is immutable")

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        return (_restore, (self.as_dict(),))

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
        unknown = sorted(set(changes) - set(FIELD_RULES))
        if unknown:
            raise TypeError(f"unknown Problem field(s): {', '.join(unknown)}")
        return Problem(**{**self.as_dict(), **changes})
