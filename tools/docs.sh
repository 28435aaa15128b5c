#!/usr/bin/env bash
# Build the documentation site and run the documentation's examples:
#   1. the `docs` extra of pyproject.toml installed into .venv (only when it is missing or
#      the extra changed; the package itself is not rebuilt: tools/setup.sh installs it);
#   2. Sphinx writes docs/_build/html with every warning an error (-W --keep-going, so one
#      run lists them all); the gallery's examples (docs/examples) run and draw their figures;
#   3. the examples of the package's docstrings and of the guides' pages (docs/guide/*.md,
#      docs/theory.md) run as doctests, against the installed package.
# Run after `bash tools/setup.sh`. The site documents the package installed in .venv.
#
# Usage: bash tools/docs.sh [--no-doctest]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

doctest=1
for arg in "$@"; do
  case "$arg" in
    --no-doctest) doctest=0 ;;
    *) echo "docs.sh: unknown argument: $arg" >&2; exit 2 ;;
  esac
done

log() { echo "docs.sh: $*" >&2; }

python="$root/.venv/bin/python"
if [[ ! -x "$python" ]] || ! "$python" -c "import ballbeam_cpp" >/dev/null 2>&1; then
  log "no .venv with ballbeam_cpp installed: run bash tools/setup.sh first"
  exit 1
fi

# -- 1. the docs extra ----------------------------------------------------------------------
# The requirements as pyproject.toml lists them; a stamp of that list skips pip when nothing
# changed and the extensions import.
mapfile -t requirements < <(
  "$python" -c 'import tomllib, sys
with open("pyproject.toml", "rb") as f:
    print("\n".join(tomllib.load(f)["project"]["optional-dependencies"]["docs"]))'
)
stamp_file="$root/.venv/.ballbeam-docs-requirements.sha256"
stamp="$(printf '%s\n' "${requirements[@]}" | sha256sum | cut -d' ' -f1)"
if [[ -f "$stamp_file" && "$(cat "$stamp_file")" == "$stamp" ]] \
  && "$python" -c "import sphinx, numpydoc, myst_parser, sphinx_gallery, sphinxarg, furo" \
    >/dev/null 2>&1; then
  log "the docs requirements are installed"
else
  log "installing the docs requirements into .venv: ${requirements[*]}"
  rm -f "$stamp_file"
  "$python" -m pip install --quiet "${requirements[@]}"
  echo "$stamp" >"$stamp_file"
fi

# -- 2. the site ----------------------------------------------------------------------------
started=$SECONDS
log "building docs/_build/html"
# MPLBACKEND: the gallery draws without a display.
MPLBACKEND=Agg "$python" -m sphinx -W --keep-going -q -b html docs docs/_build/html
log "site built in $((SECONDS - started)) s: docs/_build/html/index.html"

# -- 3. doctests ----------------------------------------------------------------------------
if ((doctest)); then
  started=$SECONDS
  log "doctests: the package's docstrings and the guides"
  "$python" -m pytest -q -p no:cacheprovider --doctest-modules --pyargs ballbeam_cpp
  "$python" -m pytest -q -p no:cacheprovider --doctest-glob="*.md" docs/index.md docs/theory.md docs/guide
  log "doctests passed in $((SECONDS - started)) s"
fi
