#!/usr/bin/env bash
# Lists the tracked C++ files that clang-format-14 (the .clang-format at the root) would change
# and exits 1 if there are any; 0 when all are formatted; 77 (a skip for ctest) without
# clang-format-14 or outside a git checkout. Usage: scripts/check-format.sh [files...]
# Fix: clang-format-14 -i $(git ls-files '*.cc' '*.h')
set -euo pipefail
cd "$(dirname "$0")/.."
format=${CLANG_FORMAT:-clang-format-14}
command -v "$format" >/dev/null || { echo "check-format: $format not installed (scripts/setup.sh)"; exit 77; }
if (($# > 0)); then files=("$@"); else
  git rev-parse --is-inside-work-tree >/dev/null 2>&1 || { echo "check-format: not a git checkout"; exit 77; }
  mapfile -t files < <(git ls-files '*.cc' '*.h')
fi
# One clang-format process for all files (one per file took minutes on a busy machine); each
# unformatted file shows in its diagnostics as "<file>:<line>:<col>: error: code should be ...".
rc=0; out=$("$format" --style=file --dry-run --Werror "${files[@]}" 2>&1) || rc=$?
mapfile -t bad < <(sed -n 's/^\(.*\):[0-9]*:[0-9]*: error: code should be clang-formatted.*/\1/p' \
  <<<"$out" | sort -u)
if ((rc != 0 && ${#bad[@]} == 0)); then echo "check-format: $format failed: $out"; exit 1; fi
if ((${#bad[@]} == 0)); then echo "check-format: ${#files[@]} files formatted"; exit 0; fi
printf 'check-format: %s is not formatted\n' "${bad[@]}"
echo "check-format: ${#bad[@]} of ${#files[@]} files; fix with: $format -i ${bad[*]:0:3}${bad[3]:+ ...}"
exit 1
