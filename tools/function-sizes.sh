#!/usr/bin/env bash
# The largest functions and files of the C++ sources (for a closing note).
# Usage: tools/function-sizes.sh [N] [DIR...]   (default 5, src tools)
# Lines counted from a function's first to its last line (Universal Ctags' end field).
set -euo pipefail
n=${1:-5}
shift || true
dirs=("${@:-src tools}")
# shellcheck disable=SC2086
files=$(find ${dirs[*]} -name '*.cpp' -o -name '*.hpp' | sort)
echo "largest functions (lines):"
# shellcheck disable=SC2086
ctags --fields=+ne --c++-kinds=f -o - $files 2>/dev/null |
  awk -F'\t' '{ line=""; end=""; for (i=4;i<=NF;i++) { if ($i ~ /^line:/) line=substr($i,6); if ($i ~ /^end:/) end=substr($i,5) }
               if (line != "" && end != "") printf "%6d  %s:%s  %s\n", end-line+1, $2, line, $1 }' |
  sort -rn | head -n "$n" || true
echo "largest files (lines):"
# shellcheck disable=SC2086
wc -l $files | grep -v " total$" | sort -rn | head -n "$n" || true
