#!/usr/bin/env bash
# Set up a development environment for ballbeam-cpp at the repository root:
#   1. the Debian packages the C++ core builds against (installed only when missing);
#   2. a virtual environment .venv made with python3 (or $PYTHON);
#   3. the package with its extras (test, plot, parquet, dask, dev, bench) installed into it,
#      skipped when the sources and the extras are unchanged since the last install;
#   4. a smoke run of the installed CLI on the paper's problem.
# Idempotent: a second run with nothing to do takes a few seconds.
#
# Usage: bash tools/setup.sh [--no-smoke]
# Environment: PYTHON (interpreter for the venv, default python3),
#              BALLBEAM_REINSTALL=1 (reinstall the package even if unchanged).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

smoke=1
for arg in "$@"; do
  case "$arg" in
    --no-smoke) smoke=0 ;;
    *) echo "setup.sh: unknown argument: $arg" >&2; exit 2 ;;
  esac
done

log() { echo "setup.sh: $*" >&2; }

# -- 1. Debian packages ---------------------------------------------------------------------
# Eigen, SUNDIALS (CVODES), Boost (Odeint, header-only) and Ipopt are the core's
# dependencies; pkg-config finds Ipopt; g++, make and cmake build the plain-CMake ctest tree
# (the wheel build gets its own cmake from PyPI when the system one is too old); GoogleTest
# for the C++ tests; venv and the headers for a Debian python3.
packages=(
  libeigen3-dev libsundials-dev coinor-libipopt-dev libboost-dev pkg-config
  g++ make cmake libgtest-dev
  python3-venv python3-dev
)

as_root() {
  if [[ "$(id -u)" -eq 0 ]]; then
    "$@"
  elif command -v sudo >/dev/null 2>&1; then
    sudo "$@"
  else
    log "need root or sudo to run: $*"
    return 1
  fi
}

if command -v dpkg-query >/dev/null 2>&1; then
  missing=()
  for pkg in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$pkg")
    fi
  done
  if ((${#missing[@]} > 0)); then
    log "installing Debian packages: ${missing[*]}"
    as_root env DEBIAN_FRONTEND=noninteractive apt-get update -qq
    as_root env DEBIAN_FRONTEND=noninteractive \
      apt-get install -y -qq --no-install-recommends "${missing[@]}"
  fi
else
  log "no dpkg-query: not a Debian system, assuming these are installed: ${packages[*]}"
fi

# -- 2. virtual environment -----------------------------------------------------------------
python="${PYTHON:-python3}"
venv="$root/.venv"
if [[ ! -x "$venv/bin/python" ]]; then
  log "creating $venv with $("$python" --version 2>&1)"
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --upgrade pip
fi

# -- 3. the package -------------------------------------------------------------------------
# A hash of everything the wheel is built from and of the extras asked for; when it matches the
# last install's and the package imports, the (slow) rebuild is skipped. bench brings the
# benchmarks' peers (CasADi), so that tools/bench.py's comparisons run.
extras="test,plot,parquet,dask,dev,bench"
sources=(CMakeLists.txt pyproject.toml cpp python)
[[ -f README.md ]] && sources+=(README.md)
stamp_file="$venv/.ballbeam-cpp-sources.sha256"
stamp="$(
  {
    "$venv/bin/python" --version
    echo "extras: $extras"
    find "${sources[@]}" -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 \
      | LC_ALL=C sort -z | xargs -0 sha256sum
  } | sha256sum | cut -d' ' -f1
)"
if [[ "${BALLBEAM_REINSTALL:-0}" != "1" && -f "$stamp_file" && "$(cat "$stamp_file")" == "$stamp" ]] \
  && "$venv/bin/python" -c "import ballbeam_cpp" >/dev/null 2>&1; then
  log "ballbeam-cpp is up to date in .venv"
else
  log "installing ballbeam-cpp[$extras] into .venv"
  rm -f "$stamp_file"
  # pybind11 also goes into the venv itself so tools/test.sh can hand its CMake config to
  # the plain-CMake build (the wheel build has its own copy in build isolation).
  "$venv/bin/python" -m pip install --quiet ".[$extras]" "pybind11>=3.1,<3.2"
  if ! "$venv/bin/python" -c "import ballbeam_cpp" ; then
    log "the installed package does not import (is the extension ballbeam_cpp._core in the wheel?)"
    exit 1
  fi
  echo "$stamp" >"$stamp_file"
fi

# -- 4. smoke run ---------------------------------------------------------------------------
if ((smoke)); then
  log "smoke run: ballbeam-cpp solve (the paper's problem)"
  "$venv/bin/ballbeam-cpp" solve
fi
