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

#: The trajectory arrays every format holds, in the CSV's column order.
_TRAJECTORY: Final = ("t", "x", "costate", "u")
#: Fields a ``.npz`` file holds as they are, besides the trajectory.
_NPZ_FIELDS: Final = (
    *("z0", "cost", "method", "converged", "message", "tol", "solve_time_s"),
    *("hamiltonian_spread", "iterations"),
)
#: A method's own diagnostics, in a ``.npz`` file when the method has them (its key is set).
_NPZ_DIAGNOSTICS: Final = {
    "segments": ("node_times", "boundary_residual", "segments"),  # shooting and hybrid
    "minimum": ("minimum", "conjugate_times"),  # the Jacobi test, where it ran
    "intervals": ("intervals", "max_defect", "ipopt_iterations", "ipopt_status"),  # collocation
}


def check_file_name(
    name: str, path: str | os.PathLike[str], suffixes: Sequence[str], *, folder: bool = True
) -> str:
    """Refuse a file name by its suffix (or its folder) before any work is done.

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
        ``"<name> must be a file name ending in ..."`` or ``"<name> folder ... does not exist"``.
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
    """Return the format :func:`write_output` would use for ``path``: its lower-cased suffix,
    one of :data:`OUTPUT_SUFFIXES`; ValueError naming ``output`` for any other."""
    return check_file_name("output", path, OUTPUT_SUFFIXES, folder=False)


def solution_document(solution: Solution) -> dict[str, Any]:
    """Return :meth:`Solution.to_dict` plus the trajectory: ``t``, ``x``, ``costate``, ``u``.

    Parameters
    ----------
    solution : Solution
        The solution to describe.

    Returns
    -------
    dict
        JSON-ready: the arrays as nested lists, non-finite numbers as ``None``.
    """
    return solution.to_dict() | {name: json_list(getattr(solution, name)) for name in _TRAJECTORY}


def _npz_arrays(solution: Solution) -> dict[str, Any]:
    # Scalars become 0-d arrays (strings too): the file loads without allow_pickle.
    arrays: dict[str, Any] = {name: getattr(solution, name) for name in _TRAJECTORY + _NPZ_FIELDS}
    arrays |= {"status": solution.status.value, **solution.problem.as_dict()}
    for key, names in _NPZ_DIAGNOSTICS.items():
        if getattr(solution, key) is not None:
            arrays |= {name: getattr(solution, name) for name in names}
    return arrays | {f"stats_{key}": value for key, value in solution.stats.items()}


def write_output(solution: Solution, path: str | os.PathLike[str]) -> None:
    """Write a solution to a file whose format is chosen by the suffix.

    Parameters
    ----------
    solution : Solution
        The solution to write.
    path : str or path-like
        Destination; its suffix selects the format:

        ``.json`` :func:`solution_document`; ``.csv`` :data:`CSV_HEADER`, then one row per
        grid point at full precision; ``.npz`` the trajectory, ``z0``, ``cost``, the scalar
        diagnostics, the problem's fields (limits when set), the method's own diagnostics
        (those :class:`~ballbeam_cpp.Solution` does not give as ``None``) and ``stats_<name>``.

    Raises
    ------
    ValueError
        If the suffix is not one of :data:`OUTPUT_SUFFIXES`.
    OSError
        If the file cannot be written.
    """
    suffix, target = output_format(path), Path(path)
    if suffix == ".npz":
        with target.open("wb") as handle:  # a file object, so numpy does not append ".npz"
            np.savez(handle, **_npz_arrays(solution))
        return
    if suffix == ".json":
        text = json.dumps(solution_document(solution), indent=2, allow_nan=False)
    else:
        columns = np.vstack([getattr(solution, name) for name in _TRAJECTORY]).T
        # repr of a float is the shortest string that reads back to the same double.
        text = "\n".join([CSV_HEADER, *(",".join(map(repr, row)) for row in columns.tolist())])
    target.write_text(text + "\n", encoding="utf-8")
