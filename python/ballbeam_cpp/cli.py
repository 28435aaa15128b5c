"""Command-line interface: ``ballbeam-cpp solve|compare|animate|sweep [options]``.

Exit codes (each command's ``--help`` ends with its own): 0 success; 1 not converged (the
result is still printed), a solver failure, a user controller that raised (its traceback on
stderr) or stdout closed early; 2 invalid input or usage (stderr names the field and its
allowed range); 130 interrupted by Ctrl-C.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import importlib
import importlib.util
import json
import math
import os
import re
import runpy
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Final, TypeVar

import numpy as np

from . import _core, controllers
from ._table import journal
from .compare import ComparisonReport, compare, require_fixed_time
from .io import OUTPUT_SUFFIXES, check_file_name, write_output
from .plot import MAX_FPS, animate, plot_comparison, plot_rating_map, plot_solution, plot_sweep
from .problem import FIELD_RULES, Problem
from .rating import RatingMap, rate_controllers, read_rating_map
from .solution import Solution
from .solve import METHODS, OPTION_RULES, default_method, option_help, option_kind, solve
from .sweep import PARAMETERS, SUFFIXES, SweepResult, parse_vary, read_sweep, run_sweep

__all__ = ["main"]

PROG: Final[str] = "ballbeam-cpp"

_EXIT_CONVERGED: Final[int] = 0
_EXIT_NOT_CONVERGED: Final[int] = 1
_EXIT_USAGE: Final[int] = 2
#: Exit status of a command stopped by Ctrl-C (the shell's 128 + SIGINT).
_EXIT_INTERRUPTED: Final[int] = 130

#: What argparse must take for a value, not a flag: besides the negative numbers it knows,
#: vectors such as ``--x0 -1.5,0.4,0,0``, ``-inf`` and ``-nan``.
_NEGATIVE_VALUE: Final[re.Pattern[str]] = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)

_T = TypeVar("_T")


class _Exit(Exception):
    """Ends a command: :func:`main` prints the message after the command's name."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


#: Rules of :func:`_exits`: the exception types, the exit code, the message.
_INVALID: Final = (ValueError, _EXIT_USAGE, "error: {error}")
_SOLVER_ERROR: Final = (_core.BallBeamError, _EXIT_NOT_CONVERGED, "solver error: {error}")
_UNWRITABLE: Final = (OSError, _EXIT_USAGE, "error: output could not be written: {error}")
_RAISED: Final = (Exception, _EXIT_NOT_CONVERGED, "a controller raised an exception:\n{trace}")


@contextlib.contextmanager
def _exits(*rules: tuple[Any, int, str]) -> Iterator[None]:
    """Turn an exception into an :class:`_Exit` by the first rule whose types it matches."""
    try:
        yield
    except Exception as error:
        for kinds, code, message in rules:
            if isinstance(error, kinds):
                trace = traceback.format_exc().rstrip("\n")
                raise _Exit(code, message.format(error=error, trace=trace)) from None
        raise


def _typed(convert: Callable[[str], _T], name: str, rule: str) -> Callable[[str], _T]:
    """An argparse type: ``convert``, its ValueError reported as "NAME RULE, got 'TEXT'"."""

    def parse(text: str) -> _T:
        try:
            return convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {rule}, got {text!r}") from None

    return parse


def _numbers(text: str) -> list[float]:
    return [float(item) for item in text.split(",")]


def _weights(text: str) -> float | list[float]:
    """Q's or S's comma-separated numbers; a single number stays a scalar (four equal weights)."""
    values = _numbers(text)
    return values[0] if len(values) == 1 else values


def _components(text: str) -> list[int]:
    """--free-final's comma-separated components, 1 to 4."""
    return [int(item) for item in text.split(",")]


#: What the flags of :func:`_add_command` take besides their metavar, type and help, by name.
_FLAG_OPTIONS: Final[dict[str, dict[str, Any]]] = {
    "controller": {"action": "append"},
    "gain": {"type": _typed(_numbers, "gain", "must be comma-separated numbers k1,k2,k3,k4")},
    "period": {"type": _typed(float, "period", "must be a finite number > 0"), "default": 0.5},
    "fps": {"type": _typed(int, "fps", f"must be an integer in [1, {MAX_FPS}]"), "default": 30},
    "vary": {"action": "append"},
    "workers": {"type": _typed(int, "workers", "must be an integer >= 1")},
    "chunk_size": {"type": _typed(int, "chunk_size", "must be an integer >= 1"), "default": 16},
    "cold": {"action": "store_false", "dest": "warm_start"},
    "no_progress": {"action": "store_false", "dest": "progress"},
    "no_continuation": {"action": "store_false", "dest": "continuation"},
}


def _type(dest: str) -> Callable[[str], Any] | None:
    """The type of a problem field's or a solver option's flag (None: a string)."""
    if dest == "free_final":
        return _typed(_components, dest, f"{FIELD_RULES[dest]} (comma-separated, e.g. 3,4)")
    if dest in _VECTORS:
        rule = f"{FIELD_RULES[dest]} (comma-separated numbers)"
        return _typed(_weights if dest in ("Q", "S") else _numbers, dest, rule)
    if dest in FIELD_RULES:
        return _typed(float, dest, FIELD_RULES[dest])
    if dest in OPTION_RULES and dest != "method":
        return _typed(int if option_kind(dest) == "integer" else float, dest, OPTION_RULES[dest])
    return None


def _add_command(
    commands: Any,
    name: str,
    handler: Callable[[argparse.Namespace, Problem], int],
    groups: dict[str | None, dict[str, str]],
    required: tuple[str, ...] = (),
    **options: str,
) -> None:
    """Add the command ``name``: its flags by group title (None: no group), the ``required``."""
    cmd = commands.add_parser(name, allow_abbrev=False, **options)
    cmd._negative_number_matcher = _NEGATIVE_VALUE
    for title, flags in groups.items():
        group = cmd if title is None else cmd.add_argument_group(title)
        for spec, help_text in flags.items():  # "--name METAVAR" (a switch without METAVAR)
            flag, _, metavar = spec.partition(" ")
            dest = flag[2:].replace("-", "_")
            kind = (
                {"metavar": metavar, "type": _type(dest)} if metavar else {"action": "store_true"}
            )
            extra = {**kind, **_FLAG_OPTIONS.get(dest, {}), "required": dest in required}
            group.add_argument(flag, help=help_text, **extra)
    cmd.set_defaults(handler=handler)


#: The problem flags shared by the commands, in their order in --help: field and help.
_PROBLEM_FLAGS: Final = {
    "alpha": "mass/inertia factor of the ball, > 0",
    "beta": "gravitational acceleration, > 0",
    "T": "final time, in (0, 1e4]",
    "R": "control weight, > 0",
    "x0": "initial state",
    "xf": "target state",
    "Q": "state weights, 4 numbers or one for all, each > 0",
    "umax": "limit |u| <= UMAX on the control, > 0",
    "theta_max": "limit |x3| <= THETA_MAX on the beam angle, > 0",
    "r_max": "limit |x1| <= R_MAX on the ball position, > 0",
    "free_final": "components of x(T), 1 to 4, left free with the terminal penalty "
    "S_i (x_i(T) - xf_i)^2 instead of fixed at xf",
    "S": "terminal weights of the --free-final components, 4 numbers or one for all, each >= 0 "
    "(0: fully free)",
    "free_T": "minimise J + W T over the final time too, from --T as the initial guess "
    "(needs --time-weight)",
    "time_weight": "the price W > 0 of time with --free-T",
}
_VECTORS: Final = ("x0", "xf", "Q", "S")
#: Problem flags that are switches, and the metavars of those that are not numbers.
_SWITCHES: Final = ("free_T",)
_PROBLEM_METAVARS: Final = {"free_final": "I,J", "time_weight": "W"}


def _problem_flags() -> dict[str, str]:
    """The problem flags' help; their defaults are the paper's."""
    paper, flags = Problem(), {}
    for name, help_text in _PROBLEM_FLAGS.items():
        flag = f"--{name.replace('_', '-')}"
        if name in _SWITCHES:
            flags[flag] = help_text
            continue
        default, vector = getattr(paper, name), name in _VECTORS or name == "free_final"
        shown = ",".join(f"{v:g}" for v in default) if vector else repr(default)
        metavar = _PROBLEM_METAVARS.get(name, "V" if vector else "NUM")
        shown = "none" if default is None else shown
        flags[f"{flag} {metavar}"] = f"{help_text} (default: {shown or 'none'})"
    return flags


#: The solver flags: the options of :func:`solve` (help, ranges and defaults from the core's
#: option table); integer ones take the metavar N, the others the one given here.
_SOLVER_FLAGS: Final = ("tol", "max_iter", "max_time", "segments", "intervals", "mesh_tol")
_METAVARS: Final[dict[str, str]] = {"tol": "NUM", "max_time": "S", "mesh_tol": "TOL"}


def _solver_flags(*names: str) -> dict[str, str]:
    """``--method``, the solver flags, those of ``names`` and the solver's switches."""
    flags = {
        "--method NAME": f"one of {', '.join(METHODS)} (default: shooting); only collocation "
        "models the limits --umax, --theta-max, --r-max"
    }
    for name in (*_SOLVER_FLAGS, *names):
        metavar = "N" if option_kind(name) == "integer" else _METAVARS[name]
        flags[f"--{name.replace('_', '-')} {metavar}"] = option_help(name)
    flags["--no-continuation"] = f"do not {option_help('continuation')}"
    flags["--verbose"] = option_help("verbose") + "; collocation: Ipopt's iteration log"
    return flags


def _options(args: argparse.Namespace, *names: str) -> dict[str, Any]:
    """The options of :func:`solve` the flags set, by name, and those of ``names``."""
    chosen = (name for name in vars(args) if name in OPTION_RULES or name in names)
    return {name: value for name in chosen if (value := getattr(args, name)) is not None}


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Reference solver for the ball-and-beam optimal control problem "
        "(Palmer & Feng 1999).",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_core.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_solve_parser, _add_controller_parsers, _add_sweep_parser):
        add(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``None`` means ``sys.argv[1:]``.

    Returns
    -------
    int
        The exit status (see the module's docstring).
    """
    try:
        args = _build_parser().parse_args(argv)  # None: sys.argv[1:]
    except SystemExit as exit_:  # argparse exits on errors (2), --help and --version (0)
        return exit_.code if isinstance(exit_.code, int) else _EXIT_USAGE
    handler: Callable[[argparse.Namespace, Problem], int] = args.handler
    fields = {name: value for name in _PROBLEM_FLAGS if (value := getattr(args, name)) is not None}
    try:
        with _exits(_INVALID, _SOLVER_ERROR):  # the problem flags checked first by every command
            return handler(args, Problem(**fields))
    except _Exit as stop:
        print(f"{PROG} {args.command}: {stop}", file=sys.stderr)
        return stop.code
    except BrokenPipeError:  # stdout closed early, e.g. piped into `head`
        # Point stdout at the null device, so that flushing at exit does not fail again (there
        # is no file descriptor when a test captures it).
        with contextlib.suppress(OSError, ValueError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return _EXIT_NOT_CONVERGED
    except KeyboardInterrupt:  # Ctrl-C: the solvers stop within milliseconds (sweep: its own)
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return _EXIT_INTERRUPTED


def _check_plot_path(
    path: str | None, suffixes: tuple[str, ...] = (".png",), name: str = "plot"
) -> None:
    """Refuse a figure path before any work is done (a usage error, exit 2)."""
    if path is not None:
        check_file_name(name, path, suffixes)
        if not all(importlib.util.find_spec(module) for module in ("matplotlib", "PIL")):
            raise ValueError('figures need matplotlib and Pillow: pip install "ballbeam-cpp[plot]"')


def _rows(rows: Sequence[tuple[str, str | None]], width: int) -> str:
    """Labelled lines, the values aligned at column ``width``; rows valued None left out."""
    return "\n".join(f"{label:<{width}}{value}" for label, value in rows if value is not None)


def _dumps(document: dict[str, Any]) -> str:
    return json.dumps(document, indent=2, allow_nan=False)


def _add_solve_parser(commands: Any) -> None:
    output = {
        "--json": "print the result as a JSON document only",
        "--output FILE": "also write the result with its trajectory to FILE "
        f"({', '.join(OUTPUT_SUFFIXES)})",
        "--plot FILE.png": "also draw the paper's Figure 2 (r, r', theta, u against t) to "
        "FILE.png (needs the [plot] extra)",
    }
    _add_command(
        commands,
        "solve",
        _solve_command,
        {"problem": _problem_flags(), "solver": _solver_flags("output_points"), "output": output},
        help="solve one problem and print the result",
        description="Solve the optimal control problem; defaults are the paper's problem.",
        epilog="Vectors are 4 comma-separated numbers, e.g. --x0 -1.5,0.4,0.1,-0.2. "
        "Exit status: 0 converged, 1 not converged (the result is still printed; also "
        "when --max-time ran out), 2 invalid input, 130 interrupted (Ctrl-C).",
    )


#: The solve summary's rows after "z(0)": label, attribute, format (left out where None).
_SUMMARY: Final = (
    ("J", "cost", ".13g"),
    ("Hamiltonian spread", "hamiltonian_spread", ".3g"),
    ("minimum", "minimum", ""),
    ("iterations", "iterations", ""),
    ("boundary residual", "boundary_residual", ".3g"),
    ("segments", "segments", ""),
    ("intervals", "intervals", ""),
    ("max defect", "max_defect", ".3g"),
    ("Ipopt iterations", "ipopt_iterations", ""),
    ("Ipopt status", "ipopt_status", ""),
)


def _summary(solution: Solution, output: str | None, plot: str | None) -> str:
    z0 = ", ".join(f"{v:.13g}" for v in solution.z0)
    rows: list[tuple[str, str | None]] = [("status", str(solution.status))]
    rows += [("message", solution.message), ("z(0)", f"[{z0}]")]
    for label, name, spec in _SUMMARY:
        value = getattr(solution, name)
        rows.append((label, None if value is None else format(value, spec)))
    rows += [(name, f"{value:g}") for name, value in solution.limits.items()]
    rows += [("solve time", f"{solution.solve_time_s:.3g} s"), ("output", output)]
    if plot is not None and not solution.converged:
        plot = "not drawn (no solution)"
    return _rows([*rows, ("plot", plot)], 20)


def _solve_command(args: argparse.Namespace, problem: Problem) -> int:
    _check_plot_path(args.plot)
    if args.output is not None:
        check_file_name("output", args.output, OUTPUT_SUFFIXES)
    solution = solve(problem, **_options(args))
    if args.output is not None:
        with _exits(_UNWRITABLE):
            write_output(solution, args.output)
    if args.plot is not None and solution.converged:
        plot_solution(solution, args.plot)
    print(_dumps(solution.to_dict()) if args.json else _summary(solution, args.output, args.plot))
    return _EXIT_CONVERGED if solution.converged else _EXIT_NOT_CONVERGED


#: The built-in controllers of ``--controller``, made from the flags and the problem
#: (optimal-open-loop from the optimum, once solved).
_BUILT_IN: Final[dict[str, Callable[[argparse.Namespace, Problem], Any]]] = {
    "lqr": lambda args, problem: controllers.lqr(problem),
    "tvlqr": lambda args, problem: controllers.tvlqr(problem),
    "linear": lambda args, problem: controllers.linear(args.gain),
    "optimal-open-loop": lambda args, problem: None,
    "optimal-feedback": lambda args, problem: controllers.optimal_feedback(args.period),
    "hauser": lambda args, problem: controllers.hauser(problem),
    "cascade-pd": lambda args, problem: controllers.cascade_pd(problem),
}


def _add_controller_parsers(commands: Any) -> None:
    """``compare`` and ``animate``, which share the controller flags."""
    shared = {
        "--gain K": "gain k1,k2,k3,k4 of --controller linear (u = -K (x - xf))",
        "--period S": "sampling period of optimal-feedback in seconds (default: 0.5)",
    }
    choice = {
        "--controller NAME": f"one of {', '.join(_BUILT_IN)}, or MODULE:FUNCTION (a Python "
        "callable u = f(t, x); MODULE may be a .py file); repeat for several",
        **shared,
    }
    output = {
        "--json": "print the report as JSON only",
        "--output FILE": "also write the report to FILE (.csv summary or .json); with --vary "
        f"the table, one row per point and controller ({', '.join(SUFFIXES)})",
        "--resume": "with --vary: continue the table in --output, solving only the points it lacks",
        "--plot FILE.png": "also draw each controller's trajectory over the optimum to "
        "FILE.png; with --vary, each controller's J/J* over the grid (a heat map over two "
        "varied parameters, diverged points marked)",
    }
    _add_command(
        commands,
        "compare",
        _compare_command,
        {
            "problem": _problem_flags(),
            "controllers": choice,
            "rating map": {
                "--vary NAME=SPEC": _VARY_HELP + "; rates the controllers at "
                "every point of the grid (a rating map)"
            },
            "execution (a rating map)": {
                **_EXECUTION,
                "--max-time S": f"{option_help('max_time')}, for the optimum at each point (one "
                "that runs out is a row with status time_limit)",
            },
            "output": output,
        },
        ("controller",),
        help="rate controllers against the optimum, at one problem or over a grid",
        description="Simulate each controller in closed loop on the nonlinear model and "
        "compare its cost with the optimum J* (shooting, collocation when limits are set). "
        "Every controller is saturated at --umax if given. With --vary, do so at every point "
        "of a grid, each controller made for the point's problem: a rating map.",
        epilog="Exit status: 0 every controller ran (a diverged one is a result), 1 the "
        "optimum failed (with --vary: at some points, each still a row) or a user controller "
        "raised (its traceback on stderr), 2 invalid input, 130 interrupted (a rating map's "
        "rows done so far are saved).",
    )
    flags = {
        "--controller NAME": "animate this controller's closed-loop run instead of the "
        "optimum (as in compare)",
        **shared,
        "--output FILE": "the animation, FILE.gif or FILE.mp4",
        "--fps N": "frames per second (30)",
    }
    _add_command(
        commands,
        "animate",
        _animate_command,
        {"problem": _problem_flags(), None: flags},
        ("output",),
        help="draw the beam tilting and the ball rolling along a trajectory",
        description="Animate the optimal trajectory (or one controller's closed-loop run with "
        "--controller) as a GIF, or an MP4 when ffmpeg is installed.",
    )


def _user_controller(spec: str) -> Callable[[float, Any], float]:
    """The callable ``MODULE:FUNCTION`` names; MODULE may be a ``.py`` file."""
    module, _, function_name = spec.rpartition(":")
    if not module or not function_name:
        raise ValueError(
            f"unknown controller {spec!r}: use one of {', '.join(_BUILT_IN)} or MODULE:FUNCTION"
        )
    try:
        file = module.endswith(".py")
        names = runpy.run_path(module) if file else vars(importlib.import_module(module))
    except Exception as error:  # any failure to import is a usage error here
        raise ValueError(f"controller {spec!r}: cannot import {module!r}: {error}") from None
    function = names.get(function_name)
    if not callable(function):
        raise ValueError(f"controller {spec!r}: {module!r} has no callable {function_name!r}")
    return function  # type: ignore[no-any-return]


def _controller_names(args: argparse.Namespace) -> list[str]:
    """The ``--controller`` choices, checked against each other and ``--gain``."""
    names: list[str] = args.controller or []
    if args.gain is None and "linear" in names:
        raise ValueError("--controller linear needs --gain k1,k2,k3,k4")
    if args.gain is not None and names and "linear" not in names:  # animate: none chosen
        raise ValueError("--gain applies to --controller linear only")
    for index, name in enumerate(names):
        if name in names[:index]:
            raise ValueError(f"controller {name!r} given twice")
    return names


def _controllers(args: argparse.Namespace, problem: Problem) -> tuple[dict[str, Any], Solution]:
    """The ``--controller`` choices by name, checked before the (slower) optimum, and that."""
    names = _controller_names(args)
    if names:
        require_fixed_time(problem)
    chosen: dict[str, Any] = {}
    for name in names:
        made = _BUILT_IN.get(name)
        chosen[name] = _user_controller(name) if made is None else made(args, problem)
    optimum = solve(problem, method=default_method(problem))
    if not optimum.converged:
        raise _Exit(_EXIT_NOT_CONVERGED, f"the optimum did not converge: {optimum.message}")
    if "optimal-open-loop" in chosen:
        chosen["optimal-open-loop"] = controllers.optimal_open_loop(optimum)
    return chosen, optimum


def _number(value: float | None, spec: str) -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


_COLUMNS: Final = ("controller", "J", "J/J*", "|x(T)-xf|", "max|u|", "max|theta|", "max|r|")


def _table(report: ComparisonReport) -> str:
    """Compare's report as text: J*, then one row per controller in aligned columns."""
    rows: list[tuple[str, ...]] = [(*_COLUMNS, "limits broken", "diverged")]
    rows += [
        (
            run.name,
            _number(run.cost, ".10g"),
            "inf" if math.isinf(run.ratio) else _number(run.ratio, ".10f"),
            _number(run.terminal_error, ".3g"),
            *(_number(peak, ".4g") for peak in (run.peak_u, run.peak_theta, run.peak_r)),
            ",".join(run.violations) or "none",
            f"at t={_number(run.diverged_at, '.4g')}" if run.diverged else "no",
        )
        for run in report.runs
    ]
    widths = [max(map(len, column)) for column in zip(*rows)]
    lines = [f"J* = {report.optimal_cost:.13g} ({report.optimum.method})"]
    lines += [f"note: {report.note}"] if report.note else []
    lines += ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    return "\n".join(lines)


def _compare_command(args: argparse.Namespace, problem: Problem) -> int:
    if args.vary is not None:
        return _rating_map_command(args, problem)
    for dest, default in _MAP_ONLY.items():
        if getattr(args, dest) != default:
            flag = {"warm_start": "cold", "progress": "no_progress"}.get(dest, dest)
            raise ValueError(f"--{flag.replace('_', '-')} applies to a rating map (--vary) only")
    if args.output is not None:
        check_file_name("output", args.output, (".csv", ".json"))
    _check_plot_path(args.plot)
    chosen, optimum = _controllers(args, problem)
    with _exits(_RAISED):
        report = compare(problem, chosen, optimum=optimum)
    if args.output is not None:
        with _exits(_UNWRITABLE):
            if args.output.lower().endswith(".csv"):
                report.write_csv(args.output)
            else:
                document = json.dumps(report.to_dict(trajectory=True), allow_nan=False)
                Path(args.output).write_text(document, encoding="utf-8")
    if args.plot is not None:
        plot_comparison(optimum, report.runs, args.plot)
    print(_dumps(report.to_dict()) if args.json else _table(report))
    return _EXIT_CONVERGED


#: The flags of a rating map only, and their defaults.
_MAP_ONLY: Final[dict[str, Any]] = {
    "workers": None,
    "max_time": None,
    "chunk_size": _FLAG_OPTIONS["chunk_size"]["default"],
    "warm_start": True,
    "dask": None,
    "resume": False,
    "progress": True,
}


def _built_in(name: str, args: argparse.Namespace, problem: Problem) -> Any:
    """The built-in controller ``name`` for ``problem`` (None: the optimum replayed)."""
    return _BUILT_IN[name](args, problem)


def _fixed(law: Callable[[float, Any], float], problem: Problem) -> Callable[[float, Any], float]:
    """A user's control law, the same at every point."""
    return law


def _rating_map_command(args: argparse.Namespace, problem: Problem) -> int:
    """``compare --vary``: rate the controllers at every point of the grid."""
    vary = _grid(args, "J/J*")
    if args.json:
        raise ValueError("--json prints one comparison; a rating map's table goes to --output")
    if args.output is None:
        raise ValueError(f"compare --vary needs --output FILE, the table ({', '.join(SUFFIXES)})")
    designs = {  # made for each point's problem by the worker that solves it (picklable)
        name: functools.partial(_built_in, name, args)
        if name in _BUILT_IN
        else functools.partial(_fixed, _user_controller(name))
        for name in _controller_names(args)
    }
    options = _options(args, "workers", "warm_start", "chunk_size", "resume", "progress")
    started = time.perf_counter()
    with _keeps_rows(args.output), _dask_client(args.dask) as client:
        with _exits(_INVALID, _SOLVER_ERROR, _RAISED):
            result = rate_controllers(
                problem, designs, vary, args.output, client=client, in_memory=False, **options
            )
    elapsed = time.perf_counter() - started
    if args.plot is not None:  # the whole table, read back
        whole = read_rating_map(args.output).columns
        plot_rating_map(RatingMap(whole, result.axes, result.controllers), args.plot)
    rows = [("time", f"{elapsed:.3g} s"), ("output", args.output), ("plot", args.plot)]
    print(f"{result}\n\n{_rows(rows, 8)}")
    return _EXIT_CONVERGED if result.failed == 0 else _EXIT_NOT_CONVERGED


def _animate_command(args: argparse.Namespace, problem: Problem) -> int:
    _check_plot_path(args.output, (".gif", ".mp4"), name="output")
    if args.fps < 1 or args.fps > MAX_FPS:
        raise ValueError(f"fps must be an integer in [1, {MAX_FPS}], got {args.fps}")
    if args.controller is not None and len(args.controller) != 1:
        raise ValueError("animate takes at most one --controller")
    chosen, optimum = _controllers(args, problem)
    with _exits(_INVALID, _RAISED):
        run = compare(problem, chosen, optimum=optimum).runs[0] if chosen else None
        t, x = (optimum, None) if run is None else (run.t, run.x)
        animate(t, x, args.output, beam_half_length=problem.r_max, fps=args.fps)
    print(args.output)
    return _EXIT_CONVERGED


#: The help of ``--vary``, a sweep's and a rating map's.
_VARY_HELP: Final = (
    "a varied parameter: NAME=START:STOP:COUNT (COUNT values, ends included) or "
    f"NAME=V1,V2,...; NAME one of {', '.join(PARAMETERS)} (x0_1 is r(0), Q all four "
    "weights); repeat for a grid"
)
#: How a sweep or a rating map runs.
_EXECUTION: Final = {
    "--workers N": "threads, or worker processes for collocation and the hybrid (default: the "
    "number of CPUs)",
    "--chunk-size N": "points per chunk, solved in a row with warm starts; the results "
    "depend on it (default: 16)",
    "--cold": "no warm starts: every point solved from scratch",
    "--dask ADDRESS": "run the chunks on the Dask scheduler at ADDRESS (e.g. "
    "tcp://10.0.0.5:8786); needs the [dask] extra and ballbeam-cpp on every worker",
    "--no-progress": "no progress bar",
}


def _add_sweep_parser(commands: Any) -> None:
    grid = {"--vary NAME=SPEC": _VARY_HELP}
    output = {
        "--output FILE": f"the table, one row per point ({', '.join(SUFFIXES)}; .parquet "
        "needs the [parquet] extra)",
        "--resume": "continue the table in --output, solving only the points it lacks",
        "--plot FILE.png": "also draw J* over the grid: a line over one varied parameter, a "
        "heat map over two",
    }
    _add_command(
        commands,
        "sweep",
        _sweep_command,
        {
            "grid": grid,
            "problem": _problem_flags(),
            "solver": _solver_flags(),
            "execution": _EXECUTION,
            "output": output,
        },
        ("vary", "output"),
        help="solve over a grid of parameters and write one row per point",
        description="Solve the problem over the Cartesian grid of the --vary parameters (the "
        "others from the problem flags) and write each row as its point is solved.",
        epilog="Exit status: 0 every point converged, 1 some points failed (each is a row "
        "with its status and message), 2 invalid input, 130 interrupted (the rows done so "
        "far are saved).",
    )


def _dask_client(address: str | None) -> Any:
    """A Dask client (closed at the end of a with block) for ``--dask``; without it, None."""
    if address is None:
        return contextlib.nullcontext()
    try:
        from dask.distributed import Client
    except ImportError:
        raise ValueError('--dask needs Dask: pip install "ballbeam-cpp[dask]"') from None
    try:
        return Client(address, timeout="10s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as error:
        raise ValueError(f"--dask: cannot connect to {address!r}: {error}") from None


def _grid(args: argparse.Namespace, drawn: str = "J*") -> dict[str, tuple[float, ...]]:
    """The values of each ``--vary`` parameter, checked against ``--plot`` (of ``drawn``)."""
    vary: dict[str, tuple[float, ...]] = {}
    for text in args.vary:
        name, values = parse_vary(text)
        if name in vary:
            raise ValueError(f"--vary {name} given twice")
        vary[name] = values
    if args.plot is not None:
        _check_plot_path(args.plot)
        varied = [name for name, values in vary.items() if len(values) > 1]
        if not 1 <= len(varied) <= 2:
            raise ValueError(
                f"--plot draws {drawn} over one or two varied parameters with more than one "
                f"value, got {len(varied)}"
            )
    return vary


@contextlib.contextmanager
def _keeps_rows(output: str) -> Iterator[None]:
    """Ctrl-C in a sweep or a rating map: exit 130, saying where the rows done are."""
    try:
        yield
    except KeyboardInterrupt:
        where = journal(Path(output))
        saved = f"the points done are saved in {where} (continue with --resume on {output})"
        raise _Exit(_EXIT_INTERRUPTED, f"interrupted; {saved}") from None


def _sweep_command(args: argparse.Namespace, problem: Problem) -> int:
    with _keeps_rows(args.output):
        vary = _grid(args)
        options = _options(args, "workers", "warm_start", "chunk_size", "resume", "progress")
        with _dask_client(args.dask) as client:
            started = time.perf_counter()
            result = run_sweep(
                problem, vary, args.output, client=client, in_memory=False, **options
            )
            elapsed = time.perf_counter() - started
    if args.plot is not None:  # the whole table, read back
        plot_sweep(SweepResult(read_sweep(args.output).columns, result.axes), args.plot)
    counts = (f"{np.count_nonzero(result['start'] == s)} {s}" for s in ("warm", "cold", "fallback"))
    rows = [
        ("points", f"{len(result)} ({' x '.join(map(str, result.shape))})"),
        ("converged", str(len(result) - result.failed)),
        ("failed", str(result.failed)),
        ("starts", ", ".join(counts)),
        ("time", f"{elapsed:.3g} s"),
        ("output", args.output),
        ("plot", args.plot),
    ]
    print(_rows(rows, 12))
    return _EXIT_CONVERGED if result.failed == 0 else _EXIT_NOT_CONVERGED
