"""Writing a :class:`~ballbeam_cpp.Solution` to a file: JSON, CSV or NumPy ``.npz``."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from .solution import Solution, json_list

__all__ = [
    "CSV_HEADER",
    "OUTPUT_SUFFIXES",
    "check_file_name",
    "output_format",
    "solution_document",
    "write_output",
]

#: File suffixes :func:`write_output` understands.
OUTPUT_SUFFIXES: Final[tuple[str, ...]] = (".json", ".csv", ".npz")

#: Columns of the CSV file, one row per point of the output grid.
CSV_HEADER: Final[str] = "t,x1,x2,x3,x4,lambda1,lambda2,lambda3,lambda4,u"


def check_file_name(
    name: str, path: str | os.PathLike[str], suffixes: Sequence[str], *, folder: bool = True
) -> str:
    """Refuse a file name whose suffix is not one of ``suffixes`` (or, with ``folder``, whose
    folder does not exist), before any work is done.

    Parameters
    ----------
    name : str
        What the file is, for the message (``"output"``, ``"plot"``).
    path : str or path-like
        The file name.
    suffixes : sequence of str
        The suffixes allowed, lower-case with their dot.
    folder : bool, default True
        Also require the folder to exist.

    Returns
    -------
    str
        The suffix, lower-cased.

    Raises
    ------
    ValueError
        ``"<name> must be a file name ending in <suffixes>, got <path>"``, or ``"<name> folder
        <folder> does not exist"``.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in suffixes:
        allowed = " or ".join(suffixes) if len(suffixes) == 2 else ", ".join(suffixes)
        raise ValueError(f"{name} must be a file name ending in {allowed}, got {str(path)!r}")
    parent = Path(path).parent
    if folder and not parent.is_dir():
        raise ValueError(f"{name} folder {str(parent)!r} does not exist")
    return suffix


def output_format(path: str | os.PathLike[str]) -> str:
    """Return the format that :func:`write_output` would use for ``path``.

    Parameters
    ----------
    path : str or path-like
        Output file name.

    Returns
    -------
    str
        ``".json"``, ``".csv"`` or ``".npz"`` (the suffix, lower-cased).

    Raises
    ------
    ValueError
        If the suffix is none of these; the message names ``output``.
    """
    return check_file_name("output", path, OUTPUT_SUFFIXES, folder=False)


def solution_document(solution: Solution) -> dict[str, Any]:
    """Return :meth:`Solution.to_dict` with the trajectory added.

    Parameters
    ----------
    solution : Solution
        The solution to describe.

    Returns
    -------
    dict
        The summary plus ``t`` (n numbers), ``x`` and ``costate`` (4 lists of n numbers)
        and ``u`` (n numbers); non-finite numbers are ``None``.
    """
    document = solution.to_dict()
    document["t"] = json_list(solution.t)
    document["x"] = json_list(solution.x)
    document["costate"] = json_list(solution.costate)
    document["u"] = json_list(solution.u)
    return document


def _write_json(solution: Solution, path: Path) -> None:
    text = json.dumps(solution_document(solution), indent=2, allow_nan=False)
    path.write_text(text + "\n", encoding="utf-8")


def _write_csv(solution: Solution, path: Path) -> None:
    columns = np.vstack((solution.t, solution.x, solution.costate, solution.u)).T
    # repr of a float is the shortest string that reads back to the same double.
    lines = [CSV_HEADER, *(",".join(repr(v) for v in row) for row in columns.tolist())]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_npz(solution: Solution, path: Path) -> None:
    problem = solution.problem
    arrays: dict[str, Any] = {
        "t": solution.t,
        "x": solution.x,
        "costate": solution.costate,
        "u": solution.u,
        "z0": solution.z0,
        "cost": np.float64(solution.cost),
        # Scalar metadata as 0-d arrays: loadable without allow_pickle.
        "method": np.str_(solution.method),
        "converged": np.bool_(solution.converged),
        "status": np.str_(solution.status.value),
        "message": np.str_(solution.message),
        "hamiltonian_spread": np.float64(solution.hamiltonian_spread),
        "iterations": np.int64(solution.iterations),
        "solve_time_s": np.float64(solution.solve_time_s),
        "tol": np.float64(solution.tol),
        "alpha": np.float64(problem.alpha),
        "beta": np.float64(problem.beta),
        "T": np.float64(problem.T),
        "x0": problem.x0,
        "xf": problem.xf,
        "Q": problem.Q,
        "R": np.float64(problem.R),
    }
    if solution.segments is not None:  # shooting diagnostics (shooting and hybrid)
        arrays["node_times"] = solution.node_times
        arrays["boundary_residual"] = np.float64(solution.boundary_residual)
        arrays["segments"] = np.int64(solution.segments)
    if solution.intervals is not None:  # collocation diagnostics (collocation and hybrid)
        arrays["intervals"] = np.int64(solution.intervals)
        arrays["max_defect"] = np.float64(solution.max_defect)
        arrays["ipopt_iterations"] = np.int64(solution.ipopt_iterations or 0)  # set with intervals
        arrays["ipopt_status"] = np.str_(solution.ipopt_status)
    for key, value in solution.limits.items():
        arrays[key] = np.float64(value)
    for key, value in solution.stats.items():
        arrays[f"stats_{key}"] = np.asarray(value)
    with path.open("wb") as handle:  # a file object, so numpy does not append ".npz"
        np.savez(handle, **arrays)


def write_output(solution: Solution, path: str | os.PathLike[str]) -> None:
    """Write a solution to a file whose format is chosen by the suffix.

    Parameters
    ----------
    solution : Solution
        The solution to write.
    path : str or path-like
        Destination; its suffix selects the format:

        ``.json``
            :meth:`Solution.to_dict` plus the trajectory arrays ``t``, ``x``,
            ``costate`` and ``u`` (see :func:`solution_document`).
        ``.csv``
            Header ``t,x1,x2,x3,x4,lambda1,lambda2,lambda3,lambda4,u``, then one row per
            grid point, numbers written with full precision.
        ``.npz``
            Arrays ``t``, ``x``, ``costate``, ``u``, ``z0``, ``cost``; the scalar
            diagnostics and the problem's fields (limits only when set; the shooting
            diagnostics ``node_times``, ``boundary_residual``, ``segments`` only for
            shooting and hybrid, the collocation ones ``intervals``, ``max_defect``,
            ``ipopt_iterations``, ``ipopt_status`` only for collocation and hybrid);
            ``stats_<name>`` counters.

    Raises
    ------
    ValueError
        If the suffix is not one of ``.json``, ``.csv``, ``.npz``.
    OSError
        If the file cannot be written.
    """
    suffix = output_format(path)
    target = Path(path)
    if suffix == ".json":
        _write_json(solution, target)
    elif suffix == ".csv":
        _write_csv(solution, target)
    else:
        _write_npz(solution, target)
