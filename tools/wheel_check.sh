#!/usr/bin/env bash
# Checks of a repaired (self-contained) wheel, as tools/wheel.sh makes it:
#   1. `auditwheel show` reports a manylinux tag, the one the file name carries;
#   2. the extension and every library vendored into ballbeam_cpp.libs/ load only the wheel's
#      own copies and the libraries that tag's policy allows (tools/wheel_libs.py, ldd);
#   3. in a minimal Debian root made by debootstrap (python3 and python3-venv, none of the
#      SUNDIALS, Ipopt, MUMPS, BLAS/LAPACK or Fortran packages, checked), the wheel is
#      installed into a fresh venv with the extras CI tests with, 2. is repeated there, the
#      paper's problem is solved (shooting and hybrid: z(0) within the tests' Z0_ATOL of the
#      paper's) and the Python tests pass.
# The root is kept in build/fresh-root/ (or $BALLBEAM_FRESH_ROOT, e.g. a folder outside a CI
# clone, to keep it across clones) and reused while the package list below is unchanged (first
# run ~3 min for debootstrap); the venv inside it is made anew on each run, from the root's
# own pip cache. Mounts (/proc, /dev/shm, the host's name resolution, pip configuration
# and CA bundle, read-only) are undone on exit.
#
# Usage: bash tools/wheel_check.sh WHEEL [extra pytest arguments]
# Needs root, debootstrap (installed here from Debian when missing) and the tool venv that
# tools/wheel.sh makes (build/wheel/tools, with auditwheel).
# Environment: BALLBEAM_FRESH_ROOT (where the root is kept, default build/fresh-root).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
log() { echo "wheel_check.sh: $*" >&2; }
started=$SECONDS
timings=()
timed() { timings+=("$(printf '%-28s %5d s' "$1" $((SECONDS - $2)))"); }

[[ $# -ge 1 && -f "$1" ]] || { log "usage: bash tools/wheel_check.sh WHEEL [pytest args]"; exit 2; }
wheel="$(realpath "$1")"
shift
tools=build/wheel/tools
[[ -x "$tools/bin/auditwheel" ]] || { log "no $tools/bin/auditwheel: run tools/wheel.sh"; exit 1; }
policy="$("$tools/bin/python" -c \
  "import importlib.resources as r; print(r.files('auditwheel.policy') / 'manylinux-policy.json')")"

# -- 1. auditwheel show -----------------------------------------------------------------------
start=$SECONDS
show="$("$tools/bin/auditwheel" show "$wheel")"
echo "$show"
# The file name's platform tags (compressed: `a.b` for several) and auditwheel's verdict.
name_tags="${wheel##*/}"
name_tags="${name_tags%.whl}"
name_tags="${name_tags##*-}"
# Its verdict, `... is consistent with the following platform tag: "TAG".`, may wrap.
tag="$(tr -s '\n ' '  ' <<<"$show" | sed -nE 's/.* following platform tag: "([^"]+)".*/\1/p')"
[[ "$tag" == manylinux_* ]] || { log "auditwheel show: not a manylinux wheel (${tag:-no tag})"; exit 1; }
[[ ".$name_tags." == *".$tag."* ]] || { log "the file name's tags $name_tags lack $tag"; exit 1; }
log "auditwheel show: $tag (file name: $name_tags)"
timed "auditwheel show" "$start"

# -- 2. libraries, on this machine --------------------------------------------------------------
start=$SECONDS
unpacked=build/wheel/unpacked
rm -rf "$unpacked"
"$tools/bin/python" -m zipfile -e "$wheel" "$unpacked"
"$tools/bin/python" tools/wheel_libs.py "$unpacked" "$policy" "$tag"
timed "ldd (this machine)" "$start"

# -- 3. the fresh root ------------------------------------------------------------------------
fresh="${BALLBEAM_FRESH_ROOT:-build/fresh-root}"
suite=bookworm
include=python3,python3-venv,ca-certificates
stamp="$suite $include"
# Debian packages that would give the wheel's libraries from the system.
forbidden='sundials|ipopt|coinor|mumps|blas|lapack|gfortran|scotch|metis'
mounts=()

mounted_under() { awk -v dir="$(realpath -m "$1")" '$2 == dir || index($2, dir "/") == 1' \
  /proc/self/mounts; }

unmount_all() {
  local i
  for ((i = ${#mounts[@]} - 1; i >= 0; i--)); do
    umount "${mounts[i]}" 2>/dev/null || umount -l "${mounts[i]}" || log "cannot unmount ${mounts[i]}"
  done
  mounts=()
}
trap unmount_all EXIT

make_root() {
  if [[ -f "$fresh/.stamp" && "$(cat "$fresh/.stamp")" == "$stamp" ]]; then
    log "reusing the root in $fresh ($stamp)"
    return
  fi
  # Never delete a folder that has something mounted in it (a bind of the host's files), nor
  # one that this script did not make.
  if [[ -n "$(mounted_under "$fresh")" ]]; then log "$fresh has mounts: unmount them first"; exit 1; fi
  if [[ -d "$fresh" && ! -f "$fresh/.stamp" && -n "$(ls -A "$fresh")" ]]; then
    log "$fresh is not empty and not a root made here (no .stamp): not replacing it"
    exit 1
  fi
  command -v debootstrap >/dev/null || {
    log "installing debootstrap"
    DEBIAN_FRONTEND=noninteractive apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap
  }
  # The same Debian mirror as apt's own sources, so debootstrap reaches what apt reaches.
  local mirror
  mirror="$(awk '/^URIs:/ {print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null ||
    true)"
  mirror="${mirror:-$(awk '$1 == "deb" && $3 == "'"$suite"'" {print $2; exit}' /etc/apt/sources.list)}"
  [[ -n "$mirror" ]] || { log "no Debian mirror in apt's sources"; exit 1; }
  log "debootstrap --variant=minbase --include=$include $suite $fresh"
  rm -rf "$fresh" "$fresh.part"
  debootstrap --variant=minbase --include="$include" "$suite" "$fresh.part" "$mirror" \
    >build/wheel/debootstrap.log 2>&1 || { tail -20 build/wheel/debootstrap.log >&2; exit 1; }
  rm -f "$fresh.part"/var/cache/apt/archives/*.deb
  echo "$stamp" >"$fresh.part/.stamp"
  mv "$fresh.part" "$fresh"
}

# bind_ro FILE_OR_DIR: the host's FILE_OR_DIR at the same place in the root, read-only.
bind_ro() {
  local target="$fresh$1"
  if [[ -d "$1" ]]; then mkdir -p "$target"; else mkdir -p "$(dirname "$target")"; touch "$target"; fi
  mount --bind "$1" "$target"
  mounts+=("$target")
  mount -o remount,bind,ro "$target"
}

mount_root() {
  # Mounts left by a run that was killed before its trap ran: undone, innermost first.
  local dir path
  while read -r _ dir _; do umount -l "$dir"; done < <(mounted_under "$fresh" | tac)
  mount -t proc proc "$fresh/proc"
  mounts+=("$fresh/proc")
  mount -t tmpfs -o mode=1777 tmpfs "$fresh/dev/shm"
  mounts+=("$fresh/dev/shm")
  # What pip needs to reach the package index as it does here: name resolution, the CA
  # bundle, and pip's configuration files (PIP_* variables are passed on by in_root).
  for path in /etc/resolv.conf /etc/hosts /etc/ssl/certs/ca-certificates.crt /etc/pip.conf \
    /etc/xdg/pip /root/.config/pip /opt/wheels; do
    [[ -e "$path" ]] && bind_ro "$path"
  done
}

# in_root COMMAND...: run COMMAND in the root with a clean environment, but for pip's and
# OpenBLAS's settings (and CI), which are this machine's configuration, not its libraries.
in_root() {
  local passed=() var
  while read -r var; do passed+=("$var=${!var}"); done < <(compgen -e |
    grep -E '^(PIP_[A-Z_]+|OPENBLAS_[A-Z0-9_]+|CI|https?_proxy|HTTPS?_PROXY|no_proxy|NO_PROXY)$' || true)
  env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 "${passed[@]}" \
    chroot "$fresh" "$@"
}

check_root_is_bare() {
  local found
  found="$(in_root dpkg-query -W -f '${Package}\n' | grep -E "$forbidden" || true)"
  [[ -z "$found" ]] || { log "the root has Debian packages it must not have: $found"; exit 1; }
  found="$(find "$fresh" -xdev -path "$fresh/work" -prune -o \
    -regextype egrep -regex ".*/lib($forbidden|dmumps|openblas)[^/]*\.so[^/]*" -print)"
  [[ -z "$found" ]] || { log "the root has libraries it must not have: $found"; exit 1; }
  log "the root has no package or library matching: $forbidden"
}

start=$SECONDS
make_root
timed "fresh root (debootstrap)" "$start"
check_root_is_bare
mount_root
log "the root's Python: $(in_root python3 --version)"

# The venv, made anew; the tests, their configuration ([tool.pytest.ini_options]) and the
# tools' scripts some tests run (the benchmark page writers) beside it, as in the sdist.
rm -rf "$fresh/work"
mkdir -p "$fresh/work/src/tests"
cp "$wheel" "$policy" tools/wheel_libs.py "$fresh/work/"
cp pyproject.toml "$fresh/work/src/"
cp -r tests/python "$fresh/work/src/tests/"
cp -r tools "$fresh/work/src/"
start=$SECONDS
log "installing $(basename "$wheel")[test,plot,parquet,dask] into a fresh venv in the root"
in_root python3 -m venv /work/venv
in_root /work/venv/bin/python -m pip install --quiet "/work/${wheel##*/}[test,plot,parquet,dask]" \
  >build/wheel/fresh-install.log 2>&1 || { tail -30 build/wheel/fresh-install.log >&2; exit 1; }
timed "venv and pip install" "$start"

start=$SECONDS
site="$(in_root /work/venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["platlib"])')"
in_root python3 /work/wheel_libs.py "$site" /work/manylinux-policy.json "$tag"
log "solving the paper's problem in the root"
in_root /work/venv/bin/python - <<'PY'
import sys

import numpy as np

sys.path.insert(0, "/work/src/tests/python")
import ballbeam_cpp as bb
from paper import PAPER_Z0, Z0_ATOL

assert bb.__file__.startswith("/work/venv/"), bb.__file__
for method in ("shooting", "hybrid"):
    solution = bb.solve(bb.Problem(), method=method)
    assert solution.converged, (method, solution.status, solution.message)
    error = np.max(np.abs(solution.z0 - PAPER_Z0))
    assert error <= Z0_ATOL, (method, solution.z0)
    print(f"{method:9} z(0) = [{', '.join(f'{value:.13g}' for value in solution.z0)}]")
    print(f"{'':9} max |z(0) - paper| = {error:.1e} <= Z0_ATOL = {Z0_ATOL:g}")
PY
timed "ldd and solve (root)" "$start"

start=$SECONDS
log "pytest tests/python in the root"
status=0
in_root /bin/sh -c 'cd /work/src && exec /work/venv/bin/python -m pytest tests/python -q \
  -p no:cacheprovider "$@"' pytest "$@" || status=$?
timed "pytest (root)" "$start"
echo "wheel_check.sh: timings:" >&2
for line in "${timings[@]}"; do echo "wheel_check.sh:   $line" >&2; done
echo "wheel_check.sh:   total                        $((SECONDS - started)) s" >&2
((status == 0)) || { log "the tests failed in the fresh root (exit $status)"; exit "$status"; }
log "ok: $tag, libraries self-contained, paper's z(0) and the tests pass in a bare root"
