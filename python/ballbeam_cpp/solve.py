"""Entry point of the solvers: :func:`solve`."""

from __future__ import annotations

import numbers
import textwrap
from collections.abc import Callable
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from . import _core
from ._core import CancelToken  # a flag any thread may set to stop solves (solve(cancel=))
from .problem import Problem
from .solution import Solution

__all__ = [
    "DEFAULT_TOL",
    "MAX_TOL",
    "METHODS",
    "OPTION_RULES",
    "CancelToken",
    "check_options",
    "default_method",
    "option_help",
    "option_kind",
    "solve",
]

#: Names accepted by ``solve(method=...)``.
METHODS: Final[tuple[str, ...]] = ("shooting", "collocation", "hybrid")

#: The core's option table (options.hpp), by (scope, name): every default, range and rule
#: below comes from it.
_TABLE: Final[dict[tuple[str, str], dict[str, Any]]] = {
    (row["scope"], row["name"]): row for row in _core.option_table()
}

#: The keyword options of :func:`solve` in the order they are checked, with their defaults.
_KEYWORDS: Final[dict[str, Any]] = {
    **dict.fromkeys(("max_iter", "segments", "output_points")),
    "continuation": True,
    "verbose": False,
    **dict.fromkeys(("intervals", "mesh_tol", "max_time", "cancel", "initial_guess")),
}

#: What ``None`` means for an option the core gives no ``unset`` value (Python's convention).
_NONE_MEANS: Final[dict[str, str]] = {"max_iter": "the method's default"}


def _options_struct(method: str) -> str:
    """The core's options struct (a scope of the table) that a method's solves read."""
    return "collocation" if method == "collocation" else "shooting"


def _spec(name: str) -> dict[str, Any]:
    """The table's row of a keyword of :func:`solve`: the shooting struct's where it has one
    (the ranges of the names both structs have agree)."""
    return _TABLE.get(("shooting", name)) or _TABLE[("collocation", name)]


#: Loosest tolerance accepted (the core's kMaxTol).
MAX_TOL: Final[float] = float(_spec("tol")["highest"])

#: Largest value of each bounded integer option, from the core's table.
_HIGHEST: Final[dict[str, int]] = {
    name: int(_spec(name)["highest"])
    for name in ("max_iter", "segments", "output_points", "intervals")
}

#: What ``max_iter=None`` means for each method: Newton iterations per mesh and continuation
#: step for shooting (and the hybrid's polish), Ipopt's own default for collocation.
_DEFAULT_MAX_ITER: Final[dict[str, int]] = {
    method: int(_TABLE[(_options_struct(method), "max_iter")]["default"]) for method in METHODS
}

#: The default tolerance of every method.
DEFAULT_TOL: Final[float] = float(_spec("tol")["default"])

#: Ipopt's print_level with ``verbose``: one line per iteration plus the summary.
_IPOPT_VERBOSE_PRINT_LEVEL: Final[int] = 5


def _rule(name: str) -> str:
    """The core's rule in Python's words: ``None`` where the core has 0 (or a default)."""
    spec = _spec(name)
    meaning = spec["unset"] or _NONE_MEANS.get(name)
    return "must be " + (f"None ({meaning}) or " if meaning else "") + str(spec["range_text"])


#: What each option must be, as used in the error messages ("<option> <rule>, got <value>").
OPTION_RULES: Final[dict[str, str]] = {
    "method": "must be one of " + ", ".join(repr(m) for m in METHODS),
    "cancel": "must be None or a ballbeam_cpp.CancelToken",
    **{
        name: _rule(name) for name in ("tol", *_KEYWORDS) if name not in ("cancel", "initial_guess")
    },
}


def option_help(name: str) -> str:
    """A one-line description of a :func:`solve` option from the core's table: what it means
    for each method, its range and its default (the CLI's help)."""
    spec = _spec(name)
    other = _TABLE.get(("collocation" if spec["scope"] == "shooting" else "shooting", name))
    only_collocation = other is None and spec["scope"] == "collocation"
    docs = [("collocation: " if only_collocation else "") + str(spec["doc"])]
    if other is not None and other["doc"] != spec["doc"]:
        docs.append(f"{other['scope']}: {other['doc']}")
    if spec["kind"] == "flag":
        return "; ".join(docs)
    if spec["unset"]:
        default = str(spec["unset"])
    elif name == "max_iter":
        default = ", ".join(f"{method} {value}" for method, value in _DEFAULT_MAX_ITER.items())
    else:
        default = f"{spec['default']:g}"
    return "; ".join(docs) + f"; {spec['range_text']} (default: {default})"


def option_kind(name: str) -> str:
    """``"real"``, ``"integer"`` or ``"flag"``: the kind of a :func:`solve` option."""
    return str(_spec(name)["kind"])


def _invalid(name: str, value: object) -> ValueError:
    return ValueError(f"{name} {OPTION_RULES[name]}, got {value!r}")


def _number(name: str, value: object) -> float | int:
    """Validate a numeric option against the core's table; ``None`` becomes the core's 0 where
    the option has an ``unset`` meaning."""
    spec = _spec(name)
    if value is None and spec["unset"]:
        return 0
    number: float | int
    if isinstance(value, bool):
        raise _invalid(name, value)
    if isinstance(value, numbers.Integral) and spec["kind"] == "integer":
        number = int(value)
    elif isinstance(value, numbers.Real) and spec["kind"] == "real":
        number = float(value)
    else:
        raise _invalid(name, value)
    # 0 is the core's "unset", which Python spells None.
    if (number == 0 and spec["unset"]) or not _core.option_allows(spec["scope"], name, number):
        raise _invalid(name, number)
    return number


def _flag(name: str, value: object) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise _invalid(name, value)
    return bool(value)


def _cancel_token(value: object) -> _core.CancelToken | None:
    if value is None or isinstance(value, _core.CancelToken):
        return value
    raise _invalid("cancel", value)


def default_method(problem: Problem) -> str:
    """The method for a problem when none is asked for: shooting, unless the problem has
    limits that only collocation models (the core says which method models what)."""
    if problem.limits and not _core.models_limits("shooting"):
        return "collocation"
    return "shooting"


def _initial_nodes(
    guess: object, problem: Problem, method: str, segments: int
) -> npt.NDArray[np.float64] | None:
    """Shooting's starting nodes from a previous solution or node values (see the core)."""
    if guess is None:
        return None
    if method != "shooting":
        raise ValueError(f"initial_guess applies to method 'shooting' only, got method {method!r}")
    source = guess.result if isinstance(guess, Solution) else guess
    return _core.initial_nodes(problem, source, segments)


def _checked(problem: object, method: object, tol: object, **options: Any) -> dict[str, Any]:
    """Validate a solve's arguments as :func:`solve` does, without solving.

    Returns the options in the core's form (0 meaning automatic; ``max_iter`` the method's
    default where None was asked for), with the core's problem as ``core`` and shooting's
    starting nodes as ``initial_nodes``.
    """
    if not isinstance(problem, Problem):
        raise TypeError(f"problem must be a Problem or None, got {type(problem).__name__}")
    if not isinstance(method, str) or method not in METHODS:
        raise _invalid("method", method)
    for name in options:
        if name not in _KEYWORDS:
            raise TypeError(f"solve() got an unexpected keyword argument {name!r}")
    given = {**_KEYWORDS, **options}
    values: dict[str, Any] = {"tol": float(_number("tol", tol))}
    for name in ("max_iter", "segments", "output_points", "continuation", "verbose"):
        if name == "max_iter" and given[name] is None:
            values[name] = _DEFAULT_MAX_ITER[method]
        else:
            check = _flag if option_kind(name) == "flag" else _number
            values[name] = check(name, given[name])
    for name in ("intervals", "mesh_tol", "max_time"):
        values[name] = _number(name, given[name])
    if values["mesh_tol"] and method != "collocation":
        raise ValueError(f"mesh_tol applies to method 'collocation' only, got method {method!r}")
    values["cancel"] = _cancel_token(given["cancel"])
    values["core"] = problem.to_core()
    _core.require_modelled_limits(values["core"], method)
    guess = given["initial_guess"]
    values["initial_nodes"] = _initial_nodes(guess, problem, method, values["segments"])
    return values


def check_options(problem: Problem | None = None, method: str = "shooting", **options: Any) -> None:
    """Validate the arguments of :func:`solve` without solving (e.g. before a long batch).

    Parameters
    ----------
    problem : Problem, optional
        ``None`` means the paper's problem.
    method : str, default "shooting"
        As in :func:`solve`.
    **options
        Any other arguments of :func:`solve`, by name (``tol`` included).

    Raises
    ------
    TypeError, ValueError
        As :func:`solve` would, for the same arguments.
    """
    tol = options.pop("tol", DEFAULT_TOL)
    _checked(Problem() if problem is None else problem, method, tol, **options)


def solve(
    problem: Problem | None = None,
    method: str = "shooting",
    tol: float = DEFAULT_TOL,
    *,
    max_iter: int | None = None,
    segments: int | None = None,
    output_points: int | None = None,
    continuation: bool = True,
    intervals: int | None = None,
    mesh_tol: float | None = None,
    verbose: bool = False,
    max_time: float | None = None,
    cancel: CancelToken | None = None,
    initial_guess: Solution | npt.ArrayLike | None = None,
) -> Solution:
    """Solve the ball-and-beam optimal control problem.

    Parameters
    ----------
    problem : Problem, optional
        The problem; ``None`` means the paper's problem, ``Problem()``.
    method : {"shooting", "collocation", "hybrid"}
        ``"shooting"``: multiple shooting on the state/costate system (paper eq. (11)),
        integrated by CVODES with forward sensitivities, solved by damped Newton.
        ``"collocation"``: Hermite-Simpson collocation solved by Ipopt (the direct method;
        the only one that models the problem's limits ``umax``, ``theta_max``, ``r_max``).
        ``"hybrid"``: coarse collocation whose states and costates seed multiple shooting.
    {options}
    cancel : CancelToken, optional
        Stops the solve soon after ``cancel.set()`` is called from any thread (it then
        reports ``Status.interrupted``): for solves in worker threads, which Ctrl-C cannot
        reach.
    initial_guess : Solution or array_like, optional
        Shooting only: start Newton from a converged solution with the same ``T`` (its
        dense output at its shooting nodes, or at ``segments`` uniform ones), or from node
        values ``z(t_k)``, shape ``(segments, 8)``, at ``t_k = k T / segments``; the first
        node's state becomes ``x0``. ``None``: the linear-quadratic guess.

    Returns
    -------
    Solution
        Check ``Solution.converged``: a solve that fails, or is stopped by ``max_time`` or
        ``cancel``, returns a solution that is not converged (with NaN numbers and no
        trajectory) rather than raising.

    Raises
    ------
    TypeError
        If ``problem`` is neither a :class:`Problem` nor ``None``.
    ValueError
        If an option is invalid (the message names it and its allowed values), or the
        problem has limits that ``method`` does not model.
    ballbeam_cpp._core.BallBeamError
        On an internal failure of the C++ core.
    KeyboardInterrupt
        On Ctrl-C while solving on the main thread: the solve stops within tens of
        milliseconds (collocation: at its next Ipopt iteration).

    Notes
    -----
    The options above come from the core's option table (see docs/options.md), where 0
    means what ``None`` means here. Shooting checks ``max_time`` and ``cancel`` about every
    0.1 ms of work, collocation once per Ipopt iteration, the first one after MUMPS's
    analysis (0.15-0.5 s on meshes of 600-1600 intervals). With ``verbose``, collocation
    logs Ipopt's iterations.

    Examples
    --------
    >>> solution = solve()
    >>> solution.converged
    True
    """
    options = dict(locals())  # the keyword options, by name, as passed
    del options["problem"], options["method"], options["tol"]
    problem = Problem() if problem is None else problem
    return _run(problem, method, _checked(problem, method, tol, **options))


def _parameter(name: str) -> str:
    """The numpydoc entry of a table option of :func:`solve`."""
    kind = {"real": "float", "integer": "int", "flag": "bool"}[option_kind(name)]
    spec = _spec(name)
    if kind == "bool":
        default = f"default {bool(spec['default'])}"
    else:
        default = f"default {DEFAULT_TOL:g}" if name == "tol" else "optional"
    help_text = option_help(name)
    sentence = help_text[:1].upper() + help_text[1:] + "."
    text = textwrap.fill(sentence, 84, initial_indent="    ", subsequent_indent="    ")
    return f"{name} : {kind}, {default}\n{text}"


#: The table's options in the order of solve()'s signature, documented from the table.
_DOCUMENTED: Final = ("tol", "max_iter", "segments", "output_points", "continuation")
_OPTIONS_DOC = "\n".join(
    _parameter(name) for name in (*_DOCUMENTED, "intervals", "mesh_tol", "verbose", "max_time")
)
solve.__doc__ = (solve.__doc__ or "").replace(
    "{options}", textwrap.indent(_OPTIONS_DOC, "    ").lstrip()
)


#: The options each options struct of the core takes from :func:`solve`'s.
_STRUCT_FIELDS: Final = {
    "shooting": (
        *("tol", "max_iter", "max_time", "cancel", "segments", "output_points"),
        *("continuation", "verbose", "initial_nodes"),
    ),
    "collocation": ("tol", "max_iter", "max_time", "cancel", "intervals", "mesh_tol"),
    "hybrid": ("intervals",),  # its coarse collocation's mesh; the rest are shooting's
}

#: The options a solution records (in :meth:`Solution.to_dict`), by method.
_RECORDED: Final = {
    "shooting": ("max_iter", "segments", "output_points", "continuation", "max_time"),
    "collocation": ("max_iter", "intervals", "mesh_tol", "max_time"),
    "hybrid": ("max_iter", "segments", "output_points", "continuation", "intervals", "max_time"),
}


def _struct(struct: Callable[[], Any], values: dict[str, Any], names: tuple[str, ...]) -> Any:
    """A core options struct with the ``values`` of ``names`` set (None: the default)."""
    options = struct()
    for name in names:
        if values[name] is not None:
            setattr(options, name, values[name])
    return options


def _run(problem: Problem, method: str, values: dict[str, Any]) -> Solution:
    """The solve itself, from validated options."""
    shooting = _struct(_core.ShootingOptions, values, _STRUCT_FIELDS["shooting"])
    coarse = "collocation" if method == "collocation" else "hybrid"
    collocation = _struct(_core.CollocationOptions, values, _STRUCT_FIELDS[coarse])
    collocation.print_level = _IPOPT_VERBOSE_PRINT_LEVEL if values["verbose"] else 0
    if values["initial_nodes"] is not None:  # the segments are the nodes'
        values = {**values, "segments": values["initial_nodes"].shape[0]}
    recorded = {
        name: values[name] if name in ("max_iter", "continuation") else values[name] or None
        for name in _RECORDED[method]
    }
    result = _core.solve(values["core"], method, shooting, collocation)
    return Solution(result, problem, tol=values["tol"], options=recorded)
