#!/usr/bin/env bash
# Static checks, as .ci/run runs them: ruff (lint and format), mypy --strict on the package,
# clang-format on every C++ file, and the generated _core stubs and docs/options.md up to date
# with the module.
# The tools are pinned in the [dev] extra that tools/setup.sh installs into .venv.
#
# Usage: bash tools/lint.sh [--fix]   (--fix rewrites what ruff and clang-format can fix)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bin=.venv/bin
log() { echo "lint.sh: $*" >&2; }

mapfile -t cpp_files < <(git ls-files '*.cpp' '*.hpp')
if [[ "${1:-}" == "--fix" ]]; then
  "$bin/ruff" check --fix python tests tools docs/conf.py docs/_ext docs/examples
  "$bin/ruff" format python tests tools docs/conf.py docs/_ext docs/examples
  "$bin/clang-format" -i "${cpp_files[@]}"
  bash tools/stubs.sh
  "$bin/python" tools/options_doc.py
  exit 0
fi

status=0
run() {
  if "$@"; then log "ok: $*"; else log "FAILED: $*"; status=1; fi
}
run "$bin/ruff" check python tests tools docs/conf.py docs/_ext docs/examples
run "$bin/ruff" format --check python tests tools docs/conf.py docs/_ext docs/examples
run "$bin/mypy"
run "$bin/clang-format" --dry-run --Werror "${cpp_files[@]}"
run bash tools/stubs.sh --check
run "$bin/python" tools/options_doc.py --check
if ((status != 0)); then
  log "some checks failed (bash tools/lint.sh --fix repairs formatting and the stubs)"
fi
exit "$status"
