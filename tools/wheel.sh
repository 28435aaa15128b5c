#!/usr/bin/env bash
# A self-contained binary wheel: builds the wheel (scikit-build-core, through `python -m
# build --wheel`, isolated), then `auditwheel repair` copies the shared libraries it links
# against (SUNDIALS, Ipopt, MUMPS and its orderings, BLAS/LAPACK, the Fortran runtime) into
# ballbeam_cpp.libs/ inside it and points the extension's RPATH there. The repaired wheel
# carries the lowest manylinux tag whose policy its symbols satisfy: on Debian 12 (glibc 2.36)
# at most manylinux_2_36_x86_64. Then tools/wheel_check.sh checks it (--no-check skips that).
#
# The tools (auditwheel, patchelf and build, pinned below) go into a venv of their own,
# build/wheel/tools, made on the first run. Work goes to build/wheel/: dist/ holds the wheel as
# built, wheelhouse/ the repaired one.
#
# Usage: bash tools/wheel.sh [--no-check] [extra pytest arguments for the check]
# Needs the Debian packages of tools/setup.sh (the libraries to vendor), and root for the check.
# Environment: PYTHON (interpreter the wheel is built for, default python3),
#              CMAKE_BUILD_PARALLEL_LEVEL (compile jobs, default 2).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
log() { echo "wheel.sh: $*" >&2; }
check=1
if [[ "${1:-}" == "--no-check" ]]; then
  check=0
  shift
fi
work=build/wheel
tools="$work/tools"
pins=(auditwheel==6.8.2 patchelf==0.19.3.0 build==1.6.1)
mkdir -p "$work"

if [[ ! -x "$tools/bin/python" || "$(cat "$tools/.pins" 2>/dev/null)" != "${pins[*]}" ]]; then
  log "making the tool venv $tools: ${pins[*]}"
  rm -rf "$tools"
  "${PYTHON:-python3}" -m venv "$tools"
  "$tools/bin/python" -m pip install --quiet "${pins[@]}"
  echo "${pins[*]}" >"$tools/.pins"
fi

start=$SECONDS
rm -rf "$work/dist" "$work/wheelhouse"
log "python -m build --wheel (log: $work/build.log)"
# The tool venv's python builds the wheel, so the wheel is for ${PYTHON:-python3}; patchelf
# and auditwheel are found on PATH by auditwheel.
CMAKE_BUILD_PARALLEL_LEVEL="${CMAKE_BUILD_PARALLEL_LEVEL:-2}" \
  "$tools/bin/python" -m build --wheel --outdir "$work/dist" . >"$work/build.log" 2>&1 ||
  { tail -40 "$work/build.log" >&2; exit 1; }
built=("$work"/dist/ballbeam_cpp-*.whl)
[[ -f "${built[0]}" ]] || { log "no wheel in $work/dist"; exit 1; }
log "built $(basename "${built[0]}") in $((SECONDS - start)) s"

start=$SECONDS
PATH="$root/$tools/bin:$PATH" "$tools/bin/auditwheel" repair --wheel-dir "$work/wheelhouse" \
  "${built[0]}" >"$work/repair.log" 2>&1 || { tail -40 "$work/repair.log" >&2; exit 1; }
repaired=("$work"/wheelhouse/ballbeam_cpp-*.whl)
[[ -f "${repaired[0]}" ]] || { log "no repaired wheel in $work/wheelhouse"; exit 1; }
log "repaired in $((SECONDS - start)) s: $(basename "${repaired[0]}")"

# What was vendored, and the sizes (the zip's compressed size of each vendored library).
"$tools/bin/python" - "${built[0]}" "${repaired[0]}" <<'PY'
import sys
import zipfile
from pathlib import Path

built, repaired = (Path(name) for name in sys.argv[1:])
members = zipfile.ZipFile(repaired).infolist()
libs = [m for m in members if m.filename.startswith("ballbeam_cpp.libs/") and not m.is_dir()]
for member in sorted(libs, key=lambda m: -m.file_size):
    print(f"wheel.sh:   vendored {member.filename.split('/')[-1]:44} "
          f"{member.file_size / 2**20:6.2f} MiB ({member.compress_size / 2**20:5.2f} zipped)")
unpacked = sum(m.file_size for m in members)
print(f"wheel.sh: {len(libs)} libraries vendored; wheel {built.stat().st_size / 2**20:.2f} MiB "
      f"as built, {repaired.stat().st_size / 2**20:.2f} MiB repaired "
      f"({unpacked / 2**20:.1f} MiB unpacked)")
PY

if ((check)); then
  bash tools/wheel_check.sh "${repaired[0]}" "$@"
fi
log "ok: ${repaired[0]}"
