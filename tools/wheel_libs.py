"""Check where the native code of an installed or unpacked ballbeam_cpp wheel loads from.

Runs ``ldd`` on the extension ``ballbeam_cpp/_core*.so`` and on every library that auditwheel
vendored into ``ballbeam_cpp.libs/``, and fails on any library that resolves anywhere else,
unless the manylinux policy of the wheel's tag allows it (the policy's ``lib_whitelist``, from
the ``manylinux-policy.json`` that auditwheel ships), and on any library that is not found.
It uses the standard library only, so that it runs with the bare ``python3`` of a fresh root.

Usage: python3 tools/wheel_libs.py SITE_DIR POLICY_JSON TAG
  SITE_DIR     the folder holding ``ballbeam_cpp/`` and ``ballbeam_cpp.libs/``
  POLICY_JSON  auditwheel's manylinux-policy.json
  TAG          the wheel's platform tag, e.g. manylinux_2_36_x86_64
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

# `\tname => /path (0x...)`, `\tname => not found`, `\t/path/ld-linux.so (0x...)`, `\tvdso (0x...)`
_LDD_LINE = re.compile(r"^\s*(?P<name>\S+)(?:\s+=>\s+(?P<path>\S+))?")
_ARCH_SUFFIX = re.compile(r"_(x86_64|i686|aarch64|ppc64le|s390x|armv7l|riscv64)$")


def allowed_libraries(policy_file: Path, tag: str) -> frozenset[str]:
    """The libraries a wheel of platform ``tag`` may load from the system.

    Parameters
    ----------
    policy_file : Path
        auditwheel's ``manylinux-policy.json``.
    tag : str
        A platform tag such as ``manylinux_2_36_x86_64`` or its alias ``manylinux2014_x86_64``.

    Returns
    -------
    frozenset of str
        The sonames of the policy's ``lib_whitelist``.

    Raises
    ------
    ValueError
        If no policy of the file has that name or alias.
    """
    name = _ARCH_SUFFIX.sub("", tag)
    for policy in json.loads(policy_file.read_text()):
        if name == policy["name"] or name in policy["aliases"]:
            return frozenset(policy["lib_whitelist"])
    raise ValueError(f"tag must name a manylinux policy of {policy_file}, got {tag!r}")


def resolved_libraries(elf: Path) -> list[tuple[str, str | None]]:
    """The libraries ``ldd`` loads for ``elf``, with the path each resolves to.

    Parameters
    ----------
    elf : Path
        A shared object.

    Returns
    -------
    list of (str, str or None)
        ``(soname, path)`` for each line of ``ldd``'s output; ``path`` is ``None`` for the
        vDSO, ``"not found"`` for a library that does not resolve, and the file itself for
        the program interpreter (``ld-linux``).

    Raises
    ------
    subprocess.CalledProcessError
        If ``ldd`` fails on the file.
    """
    output = subprocess.run(["ldd", str(elf)], capture_output=True, text=True, check=True)
    libraries: list[tuple[str, str | None]] = []
    for line in output.stdout.splitlines():
        match = _LDD_LINE.match(line)
        if match is None or line.strip() == "statically linked":
            continue
        name, path = match.group("name"), match.group("path")
        if path == "not":
            path = "not found"
        elif path is None and name.startswith("/"):
            path = name
        libraries.append((Path(name).name, path))
    return libraries


def check_elf(elf: Path, own: Path, allowed: frozenset[str]) -> list[str]:
    """Print where each library of ``elf`` resolves, and return the ones that break the rule.

    Parameters
    ----------
    elf : Path
        The extension or a vendored library.
    own : Path
        The wheel's own library folder (``ballbeam_cpp.libs``).
    allowed : frozenset of str
        The sonames the system may provide (see :func:`allowed_libraries`).

    Returns
    -------
    list of str
        One message per library that is not found, or that resolves outside ``own`` and is
        neither allowed, the vDSO nor the program interpreter.
    """
    problems = []
    print(f"{elf.name}:")
    for name, path in resolved_libraries(elf):
        if path is None:
            verdict = "vDSO"
        elif path == "not found":
            verdict = "NOT FOUND"
        elif Path(path).resolve().parent == own.resolve():
            verdict, path = "wheel", f"{own.name}/{Path(path).name}"
        elif name in allowed or name.startswith("ld-linux"):
            verdict = "system, allowed"
        else:
            verdict = "SYSTEM, NOT ALLOWED"
        print(f"  {name:36} {verdict:20} {path or ''}")
        if verdict.isupper():
            problems.append(f"{elf.name}: {name} {verdict.lower()} ({path})")
    return problems


def main(argv: list[str] | None = None) -> int:
    """Check the extension and the vendored libraries of one installed or unpacked wheel.

    Parameters
    ----------
    argv : list of str, optional
        ``SITE_DIR POLICY_JSON TAG`` (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 when every library resolves to the wheel's own copies or the allowed set, else 1.
    """
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3:
        print(__doc__.split("\n\n")[-1], file=sys.stderr)
        return 2
    site, policy_file, tag = Path(args[0]), Path(args[1]), args[2]
    own = site / "ballbeam_cpp.libs"
    extensions = sorted((site / "ballbeam_cpp").glob("_core*.so"))
    vendored = sorted(own.glob("*.so*"))
    if len(extensions) != 1:
        print(
            f"wheel_libs.py: want one extension under {site}, found {len(extensions)}",
            file=sys.stderr,
        )
        return 1
    allowed = allowed_libraries(policy_file, tag)
    problems = [p for elf in extensions + vendored for p in check_elf(elf, own, allowed)]
    if not vendored:
        problems.append(f"no library vendored in {own}")
    for problem in problems:
        print(f"wheel_libs.py: {problem}", file=sys.stderr)
    print(
        f"wheel_libs.py: {len(extensions) + len(vendored)} files checked against {tag}: "
        f"{'ok' if not problems else f'{len(problems)} problems'}"
    )
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
