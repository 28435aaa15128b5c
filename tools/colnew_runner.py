"""COLNEW, the paper's solver, as a benchmark peer of ``tools/bench.py`` and ``bench_sweep.py``.

COLNEW (netlib colnew.f through the f2py wrapper scikits.bvp1lg) is built by
``bash ../shared/peers/colnew_build.sh`` into its own venv (``~/.cache/colnew-peer``, or
``$COLNEW_HOME``), because it needs numpy 1.24 and numpy.distutils. It is driven by
``../shared/peers/colnew_peer.py`` (``$COLNEW_PEER`` overrides the path), which times its
solves in its own process and prints one JSON object per line. The benchmarks call it here,
in a subprocess of that venv's python, during the same run as our own solves, and read the
JSON back. It is benchmark-only: the package never imports it, and a benchmark whose peer is
missing says so and skips it.
"""

from __future__ import annotations

import json
import os
import subprocess
from collections.abc import Mapping, Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: A COLNEW run that takes longer than this has hung (the 41 x 21 grid takes about 6 s).
TIMEOUT_S = 1800


def locate() -> tuple[Path, Path] | str:
    """The peer's python and script, or a sentence saying why it cannot run."""
    home = Path(os.environ.get("COLNEW_HOME", Path.home() / ".cache" / "colnew-peer"))
    python = home / "venv" / "bin" / "python"
    default_script = ROOT.parent / "shared" / "peers" / "colnew_peer.py"
    script = Path(os.environ.get("COLNEW_PEER", default_script))
    if not script.is_file():
        return f"COLNEW is skipped: no peer script at {script}"
    if not python.is_file():
        return (
            f"COLNEW is skipped: it is not built ({python} is missing); "
            "build it with bash ../shared/peers/colnew_build.sh"
        )
    return python, script


def _vector(values: Sequence[float]) -> str:
    return ",".join(repr(float(v)) for v in values)


def problem_arguments(problem: Mapping[str, object]) -> list[str]:
    """colnew_peer.py's flags for a problem given as the keyword arguments of ``bb.Problem``."""
    arguments = []
    for name in ("alpha", "beta", "T", "R"):
        if name in problem:
            arguments.append(f"--{name}={float(problem[name])!r}")  # type: ignore[arg-type]
    for name in ("x0", "xf", "Q"):
        if name in problem:
            arguments.append(f"--{name}={_vector(problem[name])}")  # type: ignore[arg-type]
    return arguments


def run(
    command: str,
    problem: Mapping[str, object],
    tols: Sequence[float],
    repeat: int = 21,
    extra: Sequence[str] = (),
) -> list[dict]:
    """Run ``colnew_peer.py COMMAND`` on ``problem`` at each of ``tols``; its JSON records.

    ``command`` is ``case`` (one problem; median of ``repeat`` timed solves after an untimed
    one) or ``grid`` (``extra`` gives ``--grid`` and ``--out``). Raises ``RuntimeError`` when
    the peer is missing or fails.
    """
    located = locate()
    if isinstance(located, str):
        raise RuntimeError(located)
    python, script = located
    argv = [str(python), str(script), command, *problem_arguments(problem)]
    argv += ["--tol", *(repr(float(t)) for t in tols), "--repeat", str(repeat), *extra]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"COLNEW peer failed ({done.returncode}): {done.stderr.strip()[-2000:]}")
    return [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
