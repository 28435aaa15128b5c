"""10 000 solves in one process do not grow its memory (issue 6, item 2).

valgrind and LeakSanitizer check the C++ tests for leaks (tools/valgrind.sh,
tools/sanitize.sh); this test checks the whole stack as a user runs it: Python objects, the
bindings, CVODES and Ipopt, through converged and failed solves (the only leak found so far,
24 bytes per failed integration, was on the failure path).
"""

from __future__ import annotations

import gc
import os

import pytest

from ballbeam_cpp import Problem, solve

#: Solves measured, after WARM_UP solves that let the allocator and the caches settle.
SOLVES = 10_000
WARM_UP = 1_000

#: Largest growth of the resident set allowed over SOLVES solves. Measured: -12 to +33 kB
#: (glibc's heap grows and shrinks by its 128 kB top pad). 256 kB is two such steps, and it
#: catches any leak of 26 bytes or more per solve; a leaked trajectory (tens of kB a solve)
#: would show as hundreds of MB.
BOUND_BYTES = 256 * 1024

PROBLEMS = [Problem(T=1.0, x0=(0.1 + 0.01 * i, 0.0, 0.0, 0.0)) for i in range(7)]


def _resident_bytes() -> int:
    with open(f"/proc/{os.getpid()}/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _solves(count: int) -> None:
    for i in range(count):
        problem = PROBLEMS[i % len(PROBLEMS)]
        kind = i % 10
        if kind < 7:  # converged shooting
            assert solve(problem).converged
        elif kind < 9:  # failed shooting: one Newton iteration on a mesh of 4, no continuation
            assert not solve(problem, max_iter=1, continuation=False, segments=4).converged
        else:  # collocation on a small mesh
            solve(problem, "collocation", intervals=20)


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs /proc (Linux)")
@pytest.mark.skipif(
    "libasan" in os.environ.get("LD_PRELOAD", ""),
    reason="AddressSanitizer keeps freed memory in quarantine (tools/sanitize.sh checks leaks)",
)
def test_ten_thousand_solves_do_not_grow_memory() -> None:
    _solves(WARM_UP)
    gc.collect()
    before = _resident_bytes()
    _solves(SOLVES)
    gc.collect()
    growth = _resident_bytes() - before
    assert growth < BOUND_BYTES, f"resident set grew by {growth / 1024:.0f} kB"
