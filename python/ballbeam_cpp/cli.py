"""Command-line interface: ``ballbeam-cpp solve [options]`` and ``ballbeam-cpp compare``.

Exit codes: 0 the solve converged; 1 it did not (the result is still printed, with
``converged`` false; also when ``--max-time`` ran out), the solver failed internally, or
stdout was closed before the result was written; 2 invalid input or usage (a message on
stderr names the field and its allowed range); 130 interrupted by Ctrl-C (``interrupted``
on stderr, nothing on stdout). ``compare``: 0 every controller ran (a diverged controller is
a result), 1 the optimum failed or a user controller raised (its traceback on stderr), 2
usage errors.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import json
import math
import os
import re
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, Final, TypeVar

import numpy as np

from . import _core
from .compare import ComparisonReport, compare
from .io import OUTPUT_SUFFIXES, check_file_name, write_output
from .plot import MAX_FPS
from .problem import FIELD_RULES, Problem
from .solution import Solution
from .solve import (
    DEFAULT_TOL,
    METHODS,
    OPTION_RULES,
    default_method,
    option_help,
    option_kind,
    solve,
)

__all__ = ["main"]

PROG: Final[str] = "ballbeam-cpp"

_EXIT_CONVERGED: Final[int] = 0
_EXIT_NOT_CONVERGED: Final[int] = 1
_EXIT_USAGE: Final[int] = 2
#: Exit status of a command stopped by Ctrl-C (the shell's 128 + SIGINT).
_EXIT_INTERRUPTED: Final[int] = 130

_NEGATIVE_VALUE: Final[re.Pattern[str]] = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)

_T = TypeVar("_T")


class _UsageError(Exception):
    """A mistake in the command line found after parsing (exit 2)."""


class _Exit(Exception):
    """Ends a command: :func:`main` prints the message after the command's name and returns
    the code."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(message)
        self.code = code


@contextlib.contextmanager
def _exits(*usage: type[Exception]) -> Iterator[None]:
    """Invalid input (ValueError, _UsageError or one of ``usage``) exits 2, a solver error 1."""
    invalid: tuple[type[Exception], ...] = (ValueError, _UsageError, *usage)
    try:
        yield
    except invalid as error:
        raise _Exit(_EXIT_USAGE, f"error: {error}") from None
    except _core.BallBeamError as error:
        raise _Exit(_EXIT_NOT_CONVERGED, f"solver error: {error}") from None


@contextlib.contextmanager
def _controller_errors(*usage: type[Exception]) -> Iterator[None]:
    """A controller that raises (a user's, say) exits 1 with its traceback; ``usage`` 2."""
    try:
        yield
    except usage as error:
        raise _Exit(_EXIT_USAGE, f"error: {error}") from None
    except Exception:
        trace = traceback.format_exc().rstrip("\n")
        raise _Exit(_EXIT_NOT_CONVERGED, f"a controller raised an exception:\n{trace}") from None


@contextlib.contextmanager
def _writing() -> Iterator[None]:
    """An output file that cannot be written is a usage error (exit 2)."""
    try:
        yield
    except OSError as error:
        raise _Exit(_EXIT_USAGE, f"error: output could not be written: {error}") from None


# -- parsing ------------------------------------------------------------------------------


def _value_options(parser: argparse.ArgumentParser) -> set[str]:
    """The flags that take a value, in ``parser`` and its subcommands."""
    flags: set[str] = set()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                flags |= _value_options(sub)
        elif action.option_strings and action.nargs != 0:
            flags.update(action.option_strings)
    return flags


def _attach_negative_values(argv: Sequence[str], value_options: set[str]) -> list[str]:
    """Rewrite ``--x0 -1.5,0.4`` as ``--x0=-1.5,0.4`` for every value-taking option, since
    argparse would take "-1.5,0.4,0.1,-0.2" for an option."""
    result: list[str] = []
    for index, item in enumerate(argv):
        if item == "--":
            return result + list(argv[index:])
        if result and result[-1] in value_options and _NEGATIVE_VALUE.match(item):
            result[-1] += f"={item}"
        else:
            result.append(item)
    return result


def _typed(convert: Callable[[str], _T], name: str, rule: str) -> Callable[[str], _T]:
    """An argparse type: ``convert``, its ValueError reported as "NAME RULE, got 'TEXT'"."""

    def parse(text: str) -> _T:
        try:
            return convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {rule}, got {text!r}") from None

    return parse


def _integer(name: str, rule: str | None = None) -> Callable[[str], int]:
    """An integer flag; its rule is the option's of :func:`solve` unless given."""
    return _typed(int, name, rule or OPTION_RULES[name])


def _vector(name: str) -> Callable[[str], float | list[float]]:
    """Parse comma-separated numbers; a single number stays a scalar (meaningful for Q)."""

    def numbers(text: str) -> float | list[float]:
        values = [float(item) for item in text.split(",")]
        return values[0] if len(values) == 1 and name == "Q" else values

    return _typed(numbers, name, f"{FIELD_RULES[name]} (comma-separated numbers)")


def _add_flags(group: Any, flags: dict[str, str], **extras: dict[str, Any]) -> None:
    """Add flags given as ``{"--name METAVAR": help}``, a switch where no metavar is given;
    ``extras`` holds other options of ``add_argument`` by the flag's name (``name``)."""
    for spec, help_text in flags.items():
        flag, _, metavar = spec.partition(" ")
        kind = {"metavar": metavar} if metavar else {"action": "store_true"}
        extra = extras.get(flag[2:].replace("-", "_"), {})
        group.add_argument(flag, help=help_text, **{**kind, **extra})


#: The problem flags shared by the commands, in their order in --help: field and help.
_PROBLEM_FLAGS: Final = (
    ("alpha", "mass/inertia factor of the ball, > 0"),
    ("beta", "gravitational acceleration, > 0"),
    ("T", "final time, in (0, 1e4]"),
    ("R", "control weight, > 0"),
    ("x0", "initial state"),
    ("xf", "target state"),
    ("Q", "state weights, 4 numbers or one for all, each > 0"),
    ("umax", "limit |u| <= UMAX on the control, > 0; collocation only"),
    ("theta_max", "limit |x3| <= THETA_MAX on the beam angle, > 0; collocation only"),
    ("r_max", "limit |x1| <= R_MAX on the ball position, > 0; collocation only"),
)


def _add_problem_arguments(cmd: argparse.ArgumentParser) -> None:
    """The problem flags shared by ``solve`` and ``compare``; defaults are the paper's."""
    paper = Problem()
    model = cmd.add_argument_group("problem")
    for name, help_text in _PROBLEM_FLAGS:
        default, vector = getattr(paper, name), name in ("x0", "xf", "Q")
        shown = ",".join(f"{v:g}" for v in default) if vector else repr(default)
        model.add_argument(
            f"--{name.replace('_', '-')}",
            dest=name,
            type=_vector(name) if vector else _typed(float, name, FIELD_RULES[name]),
            metavar="V" if vector else "NUM",
            help=f"{help_text} (default: {'none' if default is None else shown})",
        )


#: The solver flags: the options of :func:`solve` (help, ranges and defaults from the core's
#: option table); integer ones take the metavar N, the others the one given here.
_SOLVER_FLAGS: Final = ("tol", "max_iter", "max_time", "segments", "intervals", "mesh_tol")
_METAVARS: Final[dict[str, str]] = {"tol": "NUM", "max_time": "S", "mesh_tol": "TOL"}


def _add_solver_arguments(cmd: argparse.ArgumentParser, *, output_points: bool) -> None:
    """The solver flags shared by ``solve`` and ``sweep``."""
    solver = cmd.add_argument_group("solver")
    solver.add_argument(
        "--method",
        default="shooting",
        metavar="NAME",
        help=f"one of {', '.join(METHODS)} (default: shooting); only collocation models "
        "the limits --umax, --theta-max, --r-max",
    )
    for name in (*_SOLVER_FLAGS, "output_points") if output_points else _SOLVER_FLAGS:
        integer = option_kind(name) == "integer"
        solver.add_argument(
            f"--{name.replace('_', '-')}",
            type=_integer(name) if integer else _typed(float, name, OPTION_RULES[name]),
            default=DEFAULT_TOL if name == "tol" else None,
            metavar="N" if integer else _METAVARS[name],
            help=option_help(name),
        )
    _add_flags(
        solver,
        {
            "--no-continuation": f"do not {option_help('continuation')}",
            "--verbose": option_help("verbose")
            + "; for collocation, Ipopt's iteration log (also on stderr)",
        },
        no_continuation={"dest": "continuation", "action": "store_false"},
    )


def _problem(args: argparse.Namespace) -> Problem:
    """The problem the shared problem flags describe (unset flags keep the paper's values).

    Raises
    ------
    ValueError
        If a value is invalid (the message names the field).
    """
    fields = {
        name: getattr(args, name) for name, _ in _PROBLEM_FLAGS if getattr(args, name) is not None
    }
    return Problem(**fields)


def _solver_options(args: argparse.Namespace) -> dict[str, Any]:
    """The options of :func:`solve` the solver flags set, by name (not the method)."""
    names = (*_SOLVER_FLAGS, "output_points", "continuation", "verbose")
    return {name: getattr(args, name) for name in names if name in vars(args)}


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Reference solver for the ball-and-beam optimal control problem "
        "(Palmer & Feng 1999).",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_core.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_add_solve_parser, _add_compare_parser, _add_animate_parser, _add_sweep_parser):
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
        Exit status: 0 converged, 1 not converged or solver failure, 2 invalid input or
        usage, 130 interrupted (Ctrl-C).
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    parser = _build_parser()
    try:
        args = parser.parse_args(_attach_negative_values(arguments, _value_options(parser)))
    except SystemExit as exit_:  # argparse exits on errors (2), --help and --version (0)
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else _EXIT_USAGE)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except _Exit as stop:
        print(f"{PROG} {args.command}: {stop}", file=sys.stderr)
        return stop.code
    except BrokenPipeError:  # stdout closed early, e.g. piped into `head`
        _silence_stdout()
        return _EXIT_NOT_CONVERGED
    except KeyboardInterrupt:  # Ctrl-C: the solvers stop within milliseconds (sweep: its own)
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return _EXIT_INTERRUPTED


def _silence_stdout() -> None:
    """Point stdout at the null device so that flushing at exit does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (e.g. captured by a test)
        pass


def _check_plot_path(
    path: str | None, suffixes: tuple[str, ...] = (".png",), name: str = "plot"
) -> None:
    """Refuse a figure path before any work is done (a usage error, exit 2)."""
    if path is None:
        return
    check_file_name(name, path, suffixes)
    try:
        import matplotlib  # noqa: F401
        import PIL  # noqa: F401
    except ImportError:
        raise ValueError(
            'figures need matplotlib and Pillow: pip install "ballbeam-cpp[plot]"'
        ) from None


def _rows(rows: Sequence[tuple[str, str]], width: int) -> str:
    """Labelled lines, the values aligned at column ``width``."""
    return "\n".join(f"{label:<{width}}{value}" for label, value in rows)


# -- solve --------------------------------------------------------------------------------


def _add_solve_parser(commands: Any) -> None:
    cmd = commands.add_parser(
        "solve",
        help="solve one problem and print the result",
        description="Solve the optimal control problem; defaults are the paper's problem.",
        epilog="Vectors are 4 comma-separated numbers, e.g. --x0 -1.5,0.4,0.1,-0.2. "
        "Exit status: 0 converged, 1 not converged (the result is still printed; also "
        "when --max-time ran out), 2 invalid input, 130 interrupted (Ctrl-C).",
        allow_abbrev=False,
    )
    _add_problem_arguments(cmd)
    _add_solver_arguments(cmd, output_points=True)
    _add_flags(
        cmd.add_argument_group("output"),
        {
            "--json": "print the result as a JSON document only",
            "--output FILE": "also write the result with its trajectory to FILE "
            f"({', '.join(OUTPUT_SUFFIXES)})",
            "--plot FILE.png": "also draw the paper's Figure 2 (r, r', theta, u against t) to "
            "FILE.png (needs the [plot] extra)",
        },
    )
    cmd.set_defaults(handler=_solve_command)


def _summary(solution: Solution, output: str | None, plot: str | None) -> str:
    z0 = ", ".join(f"{v:.13g}" for v in solution.z0)
    rows = [
        ("status", str(solution.status)),
        ("message", solution.message),
        ("z(0)", f"[{z0}]"),
        ("J", f"{solution.cost:.13g}"),
        ("Hamiltonian spread", f"{solution.hamiltonian_spread:.3g}"),
        ("iterations", str(solution.iterations)),
    ]
    if solution.segments is not None:
        rows += [
            ("boundary residual", f"{solution.boundary_residual:.3g}"),
            ("segments", str(solution.segments)),
        ]
    if solution.intervals is not None:
        rows += [
            ("intervals", str(solution.intervals)),
            ("max defect", f"{solution.max_defect:.3g}"),
            ("Ipopt iterations", str(solution.ipopt_iterations)),
            ("Ipopt status", str(solution.ipopt_status)),
        ]
    rows += [(name, f"{value:g}") for name, value in solution.limits.items()]
    rows.append(("solve time", f"{solution.solve_time_s:.3g} s"))
    if output is not None:
        rows.append(("output", output))
    if plot is not None:
        rows.append(("plot", plot if solution.converged else "not drawn (no solution)"))
    return _rows(rows, 20)


def _solve_command(args: argparse.Namespace) -> int:
    with _exits():
        problem = _problem(args)
        _check_plot_path(args.plot)
        if args.output is not None:
            check_file_name("output", args.output, OUTPUT_SUFFIXES)
        solution = solve(problem, method=args.method, **_solver_options(args))
    if args.output is not None:
        with _writing():
            write_output(solution, args.output)
    if args.plot is not None and solution.converged:
        from .plot import plot_solution

        plot_solution(solution, args.plot)
    if args.json:
        print(json.dumps(solution.to_dict(), indent=2, allow_nan=False))
    else:
        print(_summary(solution, args.output, args.plot))
    return _EXIT_CONVERGED if solution.converged else _EXIT_NOT_CONVERGED


# -- compare ------------------------------------------------------------------------------

#: Built-in controllers of ``compare --controller``.
CONTROLLERS: Final = ("lqr", "tvlqr", "linear", "optimal-open-loop", "optimal-feedback")

#: The ``--period`` flag of ``compare`` and ``animate``.
_PERIOD_HELP: Final = "sampling period of optimal-feedback in seconds (default: 0.5)"
_PERIOD: Final = {"type": _typed(float, "period", "must be a finite number > 0"), "default": 0.5}


def _add_compare_parser(commands: Any) -> None:
    cmd = commands.add_parser(
        "compare",
        help="rate controllers against the optimum",
        description="Simulate each controller in closed loop on the nonlinear model and "
        "compare its cost with the optimum J* (shooting, collocation when limits are set). "
        "Every controller is saturated at --umax if given.",
        epilog="Exit status: 0 every controller ran (a diverged one is a result), 1 the "
        "optimum failed or a user controller raised (its traceback on stderr), 2 invalid "
        "input.",
        allow_abbrev=False,
    )
    _add_problem_arguments(cmd)
    _add_flags(
        cmd.add_argument_group("controllers"),
        {
            "--controller NAME": f"one of {', '.join(CONTROLLERS)}, or MODULE:FUNCTION (a "
            "Python callable u = f(t, x); MODULE may be a .py file); repeat for several",
            "--gain K": "gain k1,k2,k3,k4 of --controller linear (u = -K (x - xf))",
            "--period S": _PERIOD_HELP,
        },
        controller={"action": "append", "required": True},
        period=_PERIOD,
    )
    _add_flags(
        cmd.add_argument_group("output"),
        {
            "--json": "print the report as JSON only",
            "--output FILE": "also write the report to FILE (.csv summary or .json)",
            "--plot FILE.png": "also draw each controller's trajectory over the optimum to "
            "FILE.png",
        },
    )
    cmd.set_defaults(handler=_compare_command)


def _gain(text: str | None) -> list[float]:
    rule = "--gain must be 4 comma-separated finite numbers k1,k2,k3,k4"
    if text is None:
        raise _UsageError(f"--controller linear needs {rule}")
    try:
        values = [float(item) for item in text.split(",")]
    except ValueError:
        raise _UsageError(f"{rule}, got {text!r}") from None
    if len(values) != 4 or not all(math.isfinite(v) for v in values):
        raise _UsageError(f"{rule}, got {text!r}")
    return values


def _period(period: float) -> float:
    if not (math.isfinite(period) and period > 0.0):
        raise _UsageError(f"--period must be a finite number > 0, got {period!r}")
    return period


def _user_controller(spec: str) -> Callable[[float, Any], float]:
    module_name, _, function_name = spec.rpartition(":")
    if not module_name or not function_name:
        raise _UsageError(
            f"unknown controller {spec!r}: use one of {', '.join(CONTROLLERS)} or MODULE:FUNCTION"
        )
    try:
        if module_name.endswith(".py"):
            location = importlib.util.spec_from_file_location(Path(module_name).stem, module_name)
            if location is None or location.loader is None or not Path(module_name).is_file():
                raise ImportError(f"no such file: {module_name}")
            module = importlib.util.module_from_spec(location)
            location.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except Exception as error:  # any failure to import is a usage error here
        raise _UsageError(f"controller {spec!r}: cannot import {module_name!r}: {error}") from None
    function = getattr(module, function_name, None)
    if not callable(function):
        raise _UsageError(f"controller {spec!r}: {module_name!r} has no callable {function_name!r}")
    return function  # type: ignore[no-any-return]


def _controllers(args: argparse.Namespace, problem: Problem) -> dict[str, Any]:
    """The controllers by name; ``optimal-open-loop`` is None until the optimum is known."""
    from . import controllers

    built_in: dict[str, Callable[[], Any]] = {
        "lqr": lambda: controllers.lqr(problem),
        "tvlqr": lambda: controllers.tvlqr(problem),
        "linear": lambda: controllers.linear(_gain(args.gain)),
        "optimal-open-loop": lambda: None,
        "optimal-feedback": lambda: controllers.optimal_feedback(_period(args.period)),
    }
    chosen: dict[str, Any] = {}
    for name in args.controller:
        if name in chosen:
            raise _UsageError(f"controller {name!r} given twice")
        chosen[name] = built_in[name]() if name in built_in else _user_controller(name)
    if args.gain is not None and "linear" not in chosen:
        raise _UsageError("--gain applies to --controller linear only")
    return chosen


def _optimum(problem: Problem) -> Solution:
    """The optimum the controllers are rated against (exit 1 if it failed)."""
    optimum = solve(problem, method=default_method(problem))
    if not optimum.converged:
        raise _Exit(_EXIT_NOT_CONVERGED, f"the optimum did not converge: {optimum.message}")
    return optimum


def _with_open_loop(chosen: dict[str, Any], optimum: Solution) -> dict[str, Any]:
    """``chosen`` with ``optimal-open-loop``, if chosen, made from the optimum."""
    if "optimal-open-loop" in chosen:
        from .controllers import optimal_open_loop

        chosen["optimal-open-loop"] = optimal_open_loop(optimum)
    return chosen


def _number(value: float | None, spec: str = ".6g") -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


_COLUMNS: Final = ("controller", "J", "J/J*", "|x(T)-xf|", "max|u|", "max|theta|", "max|r|")


def _table(report: ComparisonReport) -> str:
    rows = [(*_COLUMNS, "limits broken", "diverged")]
    for run in report.runs:
        rows.append(
            (
                run.name,
                _number(run.cost, ".10g"),
                "inf" if math.isinf(run.ratio) else _number(run.ratio, ".10f"),
                _number(run.terminal_error, ".3g"),
                _number(run.peak_u, ".4g"),
                _number(run.peak_theta, ".4g"),
                _number(run.peak_r, ".4g"),
                ",".join(run.violations) or "none",
                "no" if not run.diverged else f"at t={_number(run.diverged_at, '.4g')}",
            )
        )
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = [f"J* = {report.optimal_cost:.13g} ({report.optimum.method})"]
    lines += ["  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in rows]
    return "\n".join(lines)


def _compare_command(args: argparse.Namespace) -> int:
    with _exits():
        problem = _problem(args)
        if args.output is not None:
            check_file_name("output", args.output, (".csv", ".json"))
        _check_plot_path(args.plot)
        # The controllers' names, gains and modules are checked before the (slower) optimum.
        chosen = _controllers(args, problem)
        optimum = _optimum(problem)
    chosen = _with_open_loop(chosen, optimum)
    with _controller_errors():
        report = compare(problem, chosen, optimum=optimum)
    if args.output is not None:
        with _writing():
            if args.output.lower().endswith(".csv"):
                report.write_csv(args.output)
            else:
                document = json.dumps(report.to_dict(trajectory=True), allow_nan=False)
                Path(args.output).write_text(document, encoding="utf-8")
    if args.plot is not None:
        from .plot import plot_comparison

        plot_comparison(optimum, report.runs, args.plot)
    if args.json:
        print(json.dumps(report.to_dict(), indent=2, allow_nan=False))
    else:
        print(_table(report))
    return _EXIT_CONVERGED


# -- animate ------------------------------------------------------------------------------


def _add_animate_parser(commands: Any) -> None:
    cmd = commands.add_parser(
        "animate",
        help="draw the beam tilting and the ball rolling along a trajectory",
        description="Animate the optimal trajectory (or one controller's closed-loop run with "
        "--controller) as a GIF, or an MP4 when ffmpeg is installed.",
        allow_abbrev=False,
    )
    _add_problem_arguments(cmd)
    _add_flags(
        cmd,
        {
            "--controller NAME": "animate this controller's closed-loop run instead of the "
            "optimum (as in compare)",
            "--gain K": "gain of --controller linear",
            "--period S": _PERIOD_HELP,
            "--output FILE": "the animation, FILE.gif or FILE.mp4",
            "--fps N": "frames per second (30)",
        },
        controller={"action": "append"},
        period=_PERIOD,
        output={"required": True},
        fps={"type": _integer("fps", f"must be an integer in [1, {MAX_FPS}]"), "default": 30},
    )
    cmd.set_defaults(handler=_animate_command)


def _animate_command(args: argparse.Namespace) -> int:
    with _exits():
        problem = _problem(args)
        _check_plot_path(args.output, (".gif", ".mp4"), name="output")
        if args.fps < 1 or args.fps > MAX_FPS:
            raise ValueError(f"fps must be an integer in [1, {MAX_FPS}], got {args.fps}")
        if args.controller is not None and len(args.controller) != 1:
            raise ValueError("animate takes at most one --controller")
        chosen = _controllers(args, problem) if args.controller else {}
        optimum = _optimum(problem)
    from .plot import animate

    options = {"beam_half_length": problem.r_max, "fps": args.fps}
    with _controller_errors(ValueError):
        if chosen:
            run = compare(problem, _with_open_loop(chosen, optimum), optimum=optimum).runs[0]
            animate(run.t, run.x, args.output, **options)
        else:
            animate(optimum, path=args.output, **options)
    print(args.output)
    return _EXIT_CONVERGED


# -- sweep --------------------------------------------------------------------------------


def _add_sweep_parser(commands: Any) -> None:
    from .sweep import PARAMETERS, SUFFIXES

    cmd = commands.add_parser(
        "sweep",
        help="solve over a grid of parameters and write one row per point",
        description="Solve the problem over the Cartesian grid of the --vary parameters "
        "(the others from the problem flags, defaults the paper's), with warm starts, in "
        "parallel threads or on a Dask cluster. Rows are written as they finish; an "
        "interrupted sweep continues with --resume.",
        epilog="Exit status: 0 every point converged, 1 some points failed (each is a row "
        "with its status and message), 2 invalid input, 130 interrupted (the rows done so "
        "far are saved).",
        allow_abbrev=False,
    )
    _add_flags(
        cmd.add_argument_group("grid"),
        {
            "--vary NAME=SPEC": "a varied parameter: NAME=START:STOP:COUNT (COUNT values, ends "
            f"included) or NAME=V1,V2,...; NAME one of {', '.join(PARAMETERS)} (x0_1 is r(0), "
            "Q all four weights); repeat for a grid",
        },
        vary={"action": "append", "required": True},
    )
    _add_problem_arguments(cmd)
    _add_solver_arguments(cmd, output_points=False)
    _add_flags(
        cmd.add_argument_group("execution"),
        {
            "--workers N": "threads (default: the number of CPUs)",
            "--chunk-size N": "points per chunk, solved in a row with warm starts; the results "
            "depend on it (default: 16)",
            "--cold": "no warm starts: every point solved from scratch",
            "--dask ADDRESS": "run the chunks on the Dask scheduler at ADDRESS (e.g. "
            "tcp://10.0.0.5:8786); needs the [dask] extra and ballbeam-cpp on every worker",
            "--no-progress": "no progress bar",
        },
        workers={"type": _integer("workers", "must be an integer >= 1")},
        chunk_size={"type": _integer("chunk_size", "must be an integer >= 1"), "default": 16},
    )
    _add_flags(
        cmd.add_argument_group("output"),
        {
            "--output FILE": f"the table, one row per point ({', '.join(SUFFIXES)}; .parquet "
            "needs the [parquet] extra)",
            "--resume": "continue the table in --output, solving only the points it lacks",
            "--plot FILE.png": "also draw J* over the grid: a line over one varied parameter, a "
            "heat map over two",
        },
        output={"required": True},
    )
    cmd.set_defaults(handler=_sweep_command)


def _dask_client(address: str) -> Any:
    try:
        from dask.distributed import Client
    except ImportError:
        raise _UsageError('--dask needs Dask: pip install "ballbeam-cpp[dask]"') from None
    try:
        return Client(address, timeout="10s")  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as error:
        raise _UsageError(f"--dask: cannot connect to {address!r}: {error}") from None


def _grid(args: argparse.Namespace) -> dict[str, tuple[float, ...]]:
    """The values of each ``--vary`` parameter, checked against ``--plot``."""
    from .sweep import parse_vary

    vary: dict[str, tuple[float, ...]] = {}
    for text in args.vary:
        name, values = parse_vary(text)
        if name in vary:
            raise _UsageError(f"--vary {name} given twice")
        vary[name] = values
    if args.plot is not None:
        _check_plot_path(args.plot)
        varied = [name for name, values in vary.items() if len(values) > 1]
        if not 1 <= len(varied) <= 2:
            raise _UsageError(
                "--plot draws J* over one or two varied parameters with more than one "
                f"value, got {len(varied)}"
            )
    return vary


def _sweep_command(args: argparse.Namespace) -> int:
    from .sweep import run_sweep

    client = None
    try:
        with _exits(TypeError):
            base = _problem(args)
            vary = _grid(args)
            if args.dask is not None:
                client = _dask_client(args.dask)
            started = time.perf_counter()
            result = run_sweep(
                base,
                vary,
                args.output,
                args.method,
                workers=args.workers,
                warm_start=not args.cold,
                chunk_size=args.chunk_size,
                client=client,
                resume=args.resume,
                progress=not args.no_progress,
                **_solver_options(args),
            )
            elapsed = time.perf_counter() - started
    except KeyboardInterrupt:
        raise _Exit(
            _EXIT_INTERRUPTED,
            f"interrupted; the points done are saved in {args.output} (continue with --resume)",
        ) from None
    finally:
        if client is not None:
            client.close()
    if args.plot is not None:
        from .plot import plot_sweep

        plot_sweep(result, args.plot)
    starts = result["start"]
    counts = (f"{np.count_nonzero(starts == kind)} {kind}" for kind in ("warm", "cold", "fallback"))
    rows = [
        ("points", f"{len(result)} ({' x '.join(map(str, result.shape))})"),
        ("converged", str(len(result) - result.failed)),
        ("failed", str(result.failed)),
        ("starts", ", ".join(counts)),
        ("time", f"{elapsed:.3g} s"),
        ("output", args.output),
    ]
    print(_rows(rows + ([("plot", args.plot)] if args.plot is not None else []), 12))
    return _EXIT_CONVERGED if result.failed == 0 else _EXIT_NOT_CONVERGED
