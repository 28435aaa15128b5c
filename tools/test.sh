#!/usr/bin/env bash
# Run all of ballbeam-cpp's tests: the C++ tests through plain CMake + ctest (build tree
# build/ctest), then the Python tests with the package installed in .venv (set up or
# updated first by tools/setup.sh).
# Both suites run; the script fails if either fails.
#
# Usage: bash tools/test.sh [test paths] [extra pytest arguments]   (default: tests/python)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

log() { echo "test.sh: $*" >&2; }

# Make sure .venv exists and holds the package built from the current sources, so pytest
# never tests a stale install (a no-op taking under a second when nothing changed).
bash tools/setup.sh --no-smoke

# -- C++ ------------------------------------------------------------------------------------
cmake_args=(-S . -B build/ctest -DCMAKE_BUILD_TYPE=Release -DBALLBEAM_BUILD_TESTS=ON)
if pybind11_dir="$(.venv/bin/python -m pybind11 --cmakedir 2>/dev/null)"; then
  cmake_args+=("-Dpybind11_DIR=$pybind11_dir")
fi

cpp_status=0
{
  cmake "${cmake_args[@]}" &&
    cmake --build build/ctest --parallel "$(nproc 2>/dev/null || echo 2)" &&
    ctest --test-dir build/ctest --output-on-failure --no-tests=error
} || cpp_status=$?

# -- Python ---------------------------------------------------------------------------------
# The whole suite, unless the arguments start with a test path (a file, folder or node id).
pytest_args=(tests/python "$@")
if (($# > 0)) && [[ -e "${1%%::*}" ]]; then pytest_args=("$@"); fi
py_status=0
.venv/bin/python -m pytest "${pytest_args[@]}" || py_status=$?

if ((cpp_status != 0)); then
  log "C++ build or ctest failed (exit $cpp_status)"
fi
if ((py_status != 0)); then
  log "pytest failed (exit $py_status)"
fi
if ((cpp_status != 0 || py_status != 0)); then
  exit 1
fi
