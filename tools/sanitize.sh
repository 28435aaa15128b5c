#!/usr/bin/env bash
# Run ballbeam-cpp's tests under AddressSanitizer + UndefinedBehaviorSanitizer
# (CMake option BALLBEAM_SANITIZE):
#   ctest   the C++ tests, built in build/asan, LeakSanitizer on (detect_leaks=1);
#   pytest  the Python tests against the extension built with the sanitizers (build dir
#           build/asan-wheel) and installed into its own venv .venv-asan, with libasan
#           preloaded into the (uninstrumented) interpreter.
# Any ASan report or undefined behaviour aborts the test that triggered it
# (halt_on_error=1, -fno-sanitize-recover=undefined), so a finding is a failed test.
#
# The build is -O1 -g without NDEBUG: -O1 keeps the stack traces exact, and without NDEBUG
# Eigen's own range and size assertions are on as well.
#
# Usage: bash tools/sanitize.sh [ctest|pytest|all] [test paths] [extra pytest arguments]
#        (default: all, and the whole of tests/python)
# Environment: PYTHON (interpreter for .venv-asan, default python3),
#              JOBS (build parallelism, default 2).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

mode=all
if (($# > 0)); then
  case "$1" in
    ctest | pytest | all) mode="$1"; shift ;;
  esac
fi
jobs="${JOBS:-2}"

log() { echo "sanitize.sh: $*" >&2; }

build_type=RelWithDebInfo
flags="-O1 -g"
# Shared by both runs. halt_on_error: stop at the first report; detect_stack_use_after_return
# and the init-order checks are off by default in GCC 12's ASan.
asan_common="halt_on_error=1:abort_on_error=0:strict_string_checks=1"
asan_common+=":detect_stack_use_after_return=1:check_initialization_order=1:strict_init_order=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"

status=0

# -- C++ (ctest) ----------------------------------------------------------------------------
if [[ "$mode" == ctest || "$mode" == all ]]; then
  log "ctest under ASan + UBSan + LeakSanitizer (build/asan)"
  cpp_status=0
  start=$SECONDS
  {
    cmake -S . -B build/asan -DBALLBEAM_BUILD_TESTS=ON -DBALLBEAM_SANITIZE=ON \
      "-DCMAKE_BUILD_TYPE=$build_type" "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=$flags" &&
      cmake --build build/asan --parallel "$jobs" &&
      log "build/asan built in $((SECONDS - start)) s" &&
      start=$SECONDS &&
      ASAN_OPTIONS="$asan_common:detect_leaks=1" \
        ctest --test-dir build/asan --output-on-failure --no-tests=error --parallel "$jobs"
  } || cpp_status=$?
  log "ctest ran in $((SECONDS - start)) s"
  if ((cpp_status != 0)); then
    log "ctest under the sanitizers failed (exit $cpp_status)"
    status=1
  fi
fi

# -- Python (pytest) ------------------------------------------------------------------------
# The whole suite, unless the arguments start with a test path (a file, folder or node id).
pytest_args=(tests/python "$@")
if (($# > 0)) && [[ -e "${1%%::*}" ]]; then pytest_args=("$@"); fi
if [[ "$mode" == pytest || "$mode" == all ]]; then
  python="${PYTHON:-python3}"
  venv="$root/.venv-asan"
  if [[ ! -x "$venv/bin/python" ]]; then
    log "creating $venv with $("$python" --version 2>&1)"
    "$python" -m venv "$venv"
    "$venv/bin/python" -m pip install --quiet --upgrade pip
  fi
  # No build isolation: the build tools live in the venv, so the CMake tree in
  # build/asan-wheel keeps its paths and rebuilds incrementally on the next run.
  log "building the sanitized extension into .venv-asan (build/asan-wheel)"
  py_status=0
  start=$SECONDS
  {
    "$venv/bin/python" -m pip install --quiet "scikit-build-core>=0.10" "pybind11>=3.1,<3.2" &&
      CMAKE_BUILD_PARALLEL_LEVEL="$jobs" "$venv/bin/python" -m pip install --quiet \
        --no-build-isolation \
        -C build-dir=build/asan-wheel \
        -C cmake.build-type="$build_type" \
        -C cmake.define.BALLBEAM_SANITIZE=ON \
        -C "cmake.define.CMAKE_CXX_FLAGS_RELWITHDEBINFO=$flags" \
        ".[test,plot,parquet,dask]"
  } || py_status=$?
  log "built and installed in $((SECONDS - start)) s"

  if ((py_status == 0)); then
    # The interpreter is not instrumented, so the ASan runtime has to come first: preload it.
    # libstdc++ is preloaded with it because python3 does not link libstdc++: without it
    # ASan finds no __cxa_throw to wrap when it starts, and the first C++ exception (any
    # InvalidArgument) dies in "CHECK failed: ... real___cxa_throw != 0" (GCC PR 84428,
    # google/sanitizers#934).
    preload="$(gcc -print-file-name=libasan.so) $(gcc -print-file-name=libstdc++.so)"
    for lib in $preload; do
      if [[ ! -e "$lib" ]]; then
        log "gcc -print-file-name gave '$lib', which does not exist"
        exit 1
      fi
    done
    # Reports go to files: pytest captures file descriptor 2, and a process that ASan aborts
    # takes the captured report with it; the CLI tests' subprocesses (which inherit these
    # variables) may also be expected to fail, so a report there need not fail a test. Any
    # report file fails the run.
    reports="$root/build/asan-wheel/reports"
    rm -rf "$reports"
    mkdir -p "$reports"
    log "pytest under ASan + UBSan (LD_PRELOAD=$preload)"
    start=$SECONDS
    # detect_leaks=0: CPython does not free everything it allocated at exit (interned
    # strings, static types, module state, numpy's and scipy's caches), so LeakSanitizer
    # would report "leaks" that are not ours; leaks in our code are checked by the ctest run
    # above and by tools/valgrind.sh. PYTHONMALLOC=malloc routes Python's small objects
    # through malloc as well, so ASan sees overflows into them instead of into pymalloc's
    # arenas.
    LD_PRELOAD="$preload" PYTHONMALLOC=malloc \
      ASAN_OPTIONS="$asan_common:detect_leaks=0:log_path=$reports/asan" \
      UBSAN_OPTIONS="$UBSAN_OPTIONS:log_path=$reports/ubsan" \
      "$venv/bin/python" -m pytest "${pytest_args[@]}" || py_status=$?
    log "pytest ran in $((SECONDS - start)) s"
    if compgen -G "$reports/*" >/dev/null; then
      for report in "$reports"/*; do
        log "sanitizer report $report:"
        cat "$report" >&2
      done
      py_status=1
    fi
  fi
  if ((py_status != 0)); then
    log "pytest under the sanitizers failed (exit $py_status)"
    status=1
  fi
fi

exit "$status"
