"""Command-line interface: ``ballbeam-cpp solve [options]``.

Exit codes: 0 the solve converged; 1 it did not (the result is still printed, with
``converged`` false), the solver failed internally, or stdout was closed before the result
was written; 2 invalid input or usage (a message on stderr names the field and its allowed
range).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Final

from . import _core
from .io import OUTPUT_SUFFIXES, output_format, write_output
from .problem import FIELD_RULES, LIMITS, Problem
from .solution import Solution
from .solve import METHODS, OPTION_RULES, solve

__all__ = ["main"]

PROG: Final[str] = "ballbeam-cpp"

_EXIT_CONVERGED: Final[int] = 0
_EXIT_NOT_CONVERGED: Final[int] = 1
_EXIT_USAGE: Final[int] = 2

#: Options that take a value; a value that starts with "-" (a negative number) is attached
#: to them before argparse sees it, since argparse would take "-1.5,0.4,0.1,-0.2" for an
#: option.
_VALUE_OPTIONS: Final[frozenset[str]] = frozenset(
    {
        "--alpha",
        "--beta",
        "--T",
        "--x0",
        "--xf",
        "--Q",
        "--R",
        "--method",
        "--tol",
        "--max-iter",
        "--segments",
        "--intervals",
        "--mesh-tol",
        "--output-points",
        "--output",
        "--umax",
        "--theta-max",
        "--r-max",
    }
)
_NEGATIVE_VALUE: Final[re.Pattern[str]] = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)


def _attach_negative_values(argv: Sequence[str]) -> list[str]:
    """Rewrite ``--x0 -1.5,0.4`` as ``--x0=-1.5,0.4`` for every value-taking option."""
    result: list[str] = []
    index = 0
    while index < len(argv):
        item = argv[index]
        if item == "--":
            result.extend(argv[index:])
            break
        following = argv[index + 1] if index + 1 < len(argv) else None
        if item in _VALUE_OPTIONS and following is not None and _NEGATIVE_VALUE.match(following):
            result.append(f"{item}={following}")
            index += 2
        else:
            result.append(item)
            index += 1
    return result


def _scalar(name: str, rule: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {rule}, got {text!r}") from None

    return parse


def _integer(name: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            return int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} {OPTION_RULES[name]}, got {text!r}") from None

    return parse


def _vector(name: str) -> Callable[[str], float | list[float]]:
    """Parse comma-separated numbers; a single number stays a scalar (meaningful for Q)."""

    def parse(text: str) -> float | list[float]:
        try:
            values = [float(item) for item in text.split(",")]
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} {FIELD_RULES[name]} (comma-separated numbers), got {text!r}"
            ) from None
        return values[0] if len(values) == 1 and name == "Q" else values

    return parse


def _build_parser() -> argparse.ArgumentParser:
    default = Problem()
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Reference solver for the ball-and-beam optimal control problem "
        "(Palmer & Feng 1999).",
        allow_abbrev=False,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_core.__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    epilog = (
        "Vectors are 4 comma-separated numbers, e.g. --x0 -1.5,0.4,0.1,-0.2. "
        "Exit status: 0 converged, 1 not converged (the result is still printed), "
        "2 invalid input."
    )
    cmd = commands.add_parser(
        "solve",
        help="solve one problem and print the result",
        description="Solve the optimal control problem; defaults are the paper's problem.",
        epilog=epilog,
        allow_abbrev=False,
    )
    model = cmd.add_argument_group("problem")
    for name, help_text in (
        ("alpha", "mass/inertia factor of the ball, > 0"),
        ("beta", "gravitational acceleration, > 0"),
        ("T", "final time, in (0, 1e4]"),
        ("R", "control weight, > 0"),
    ):
        model.add_argument(
            f"--{name}",
            type=_scalar(name, FIELD_RULES[name]),
            metavar="NUM",
            help=f"{help_text} (default: {getattr(default, name)!r})",
        )

    def shown(name: str) -> str:
        return ",".join(f"{v:g}" for v in getattr(default, name))

    model.add_argument(
        "--x0", type=_vector("x0"), metavar="V", help=f"initial state (default: {shown('x0')})"
    )
    model.add_argument(
        "--xf", type=_vector("xf"), metavar="V", help=f"target state (default: {shown('xf')})"
    )
    model.add_argument(
        "--Q",
        type=_vector("Q"),
        metavar="V",
        help=f"state weights, 4 numbers or one for all, each > 0 (default: {shown('Q')})",
    )
    for name, help_text in (
        ("umax", "limit |u| <= UMAX on the control"),
        ("theta_max", "limit |x3| <= THETA_MAX on the beam angle"),
        ("r_max", "limit |x1| <= R_MAX on the ball position"),
    ):
        model.add_argument(
            f"--{name.replace('_', '-')}",
            dest=name,
            type=_scalar(name, FIELD_RULES[name]),
            metavar="NUM",
            help=f"{help_text}, > 0; collocation only (default: none)",
        )

    solver = cmd.add_argument_group("solver")
    solver.add_argument(
        "--method",
        default="shooting",
        metavar="NAME",
        help=f"one of {', '.join(METHODS)} (default: shooting); only collocation models "
        "the limits --umax, --theta-max, --r-max",
    )
    solver.add_argument(
        "--tol",
        type=_scalar("tol", OPTION_RULES["tol"]),
        default=1e-10,
        metavar="NUM",
        help="tolerance on the boundary residuals (collocation: Ipopt's tol), in (0, 1e-2] "
        "(default: 1e-10)",
    )
    solver.add_argument(
        "--max-iter",
        type=_integer("max_iter"),
        default=100,
        metavar="N",
        help="largest number of Newton iterations of shooting (default: 100)",
    )
    solver.add_argument(
        "--segments",
        type=_integer("segments"),
        metavar="N",
        help="number of shooting segments (default: chosen from T)",
    )
    solver.add_argument(
        "--intervals",
        type=_integer("intervals"),
        metavar="N",
        help="collocation mesh intervals (default: chosen from T)",
    )
    solver.add_argument(
        "--mesh-tol",
        type=_scalar("mesh_tol", OPTION_RULES["mesh_tol"]),
        metavar="TOL",
        help="collocation: refine the mesh until every interval's error estimate is below TOL",
    )
    solver.add_argument(
        "--output-points",
        type=_integer("output_points"),
        metavar="N",
        help="size of the output grid (default: chosen by the solver)",
    )
    solver.add_argument(
        "--no-continuation",
        dest="continuation",
        action="store_false",
        help="do not fall back to a homotopy in x0 when Newton fails",
    )
    solver.add_argument(
        "--verbose",
        action="store_true",
        help="log each mesh, continuation step and Newton iteration to stderr; for "
        "collocation, Ipopt's iteration log (on stdout)",
    )

    output = cmd.add_argument_group("output")
    output.add_argument(
        "--json", action="store_true", help="print the result as a JSON document only"
    )
    output.add_argument(
        "--output",
        metavar="FILE",
        help=f"also write the result with its trajectory to FILE ({', '.join(OUTPUT_SUFFIXES)})",
    )
    cmd.set_defaults(handler=_solve_command)
    return parser


def _summary(solution: Solution, output: str | None) -> str:
    z0 = ", ".join(f"{v:.13g}" for v in solution.z0)
    rows = [
        ("status", str(solution.status)),
        ("message", solution.message),
        ("z(0)", f"[{z0}]"),
        ("J", f"{solution.cost:.13g}"),
        ("boundary residual", f"{solution.boundary_residual:.3g}"),
        ("Hamiltonian spread", f"{solution.hamiltonian_spread:.3g}"),
        ("iterations", str(solution.iterations)),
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
    return "\n".join(f"{label:<20}{value}" for label, value in rows)


def _fail(message: str) -> int:
    print(f"{PROG} solve: error: {message}", file=sys.stderr)
    return _EXIT_USAGE


def _solve_command(args: argparse.Namespace) -> int:
    fields = {
        name: getattr(args, name)
        for name in ("alpha", "beta", "T", "x0", "xf", "Q", "R", *LIMITS)
        if getattr(args, name) is not None
    }
    try:
        problem = Problem(**fields)
        if args.output is not None:
            output_format(args.output)
            folder = Path(args.output).parent
            if not folder.is_dir():
                raise ValueError(f"output folder {str(folder)!r} does not exist")
        solution = solve(
            problem,
            method=args.method,
            tol=args.tol,
            max_iter=args.max_iter,
            segments=args.segments,
            intervals=args.intervals,
            mesh_tol=args.mesh_tol,
            output_points=args.output_points,
            continuation=args.continuation,
            verbose=args.verbose,
        )
    except ValueError as error:
        return _fail(str(error))
    except _core.BallBeamError as error:
        print(f"{PROG} solve: solver error: {error}", file=sys.stderr)
        return _EXIT_NOT_CONVERGED

    if args.output is not None:
        try:
            write_output(solution, args.output)
        except OSError as error:
            return _fail(f"output could not be written: {error}")
    if args.json:
        print(json.dumps(solution.to_dict(), indent=2, allow_nan=False))
    else:
        print(_summary(solution, args.output))
    return _EXIT_CONVERGED if solution.converged else _EXIT_NOT_CONVERGED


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
        usage.
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    parser = _build_parser()
    try:
        args = parser.parse_args(_attach_negative_values(arguments))
    except SystemExit as exit_:  # argparse exits on errors (2), --help and --version (0)
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else _EXIT_USAGE)
    handler: Callable[[argparse.Namespace], int] = args.handler
    try:
        return handler(args)
    except BrokenPipeError:  # stdout closed early, e.g. piped into `head`
        _silence_stdout()
        return _EXIT_NOT_CONVERGED


def _silence_stdout() -> None:
    """Point stdout at the null device so that flushing at exit does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (e.g. captured by a test)
        pass
