#!/usr/bin/env bash
# Valgrind memcheck over a fixed set of runs of the Release binaries: the
# GEM 8 fit, --method both, every degenerate record of tests/fuzz/degenerate/, one diagnose
# and a 5-flight batch. A memcheck error in any run fails (exit 1); the tools' own exit
# statuses 0, 3 and 4 (fitted, refused input, refused fit) are outcomes, not failures.
#   tools/memcheck.sh [BUILD_DIR]     (default build/, must hold lever-fit and lever-sim)
# ASan and UBSan cannot see reads of uninitialised memory; memcheck can, which is why this
# step exists next to the sanitizer build.
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
build="${1:-build}"
for tool in lever-fit lever-sim; do
  [[ -x "$build/$tool" ]] || { echo "memcheck: $build/$tool not built" >&2; exit 2; }
done
command -v valgrind >/dev/null || { echo "memcheck: valgrind not installed (tools/setup-deps.sh)" >&2; exit 2; }

# Degenerate records whose memcheck errors are known and owned by an open fix; they are run
# and reported but do not fail the step. Empty this list as the fixes land.
known_failures=()

scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
failed=0
known=0
runs=0

# memcheck NAME ARGS...: one run under valgrind; its log is kept in $scratch/NAME.log.
memcheck() {
  local name="$1"
  shift
  local log="$scratch/$name.log" status=0 start=$SECONDS
  runs=$((runs + 1))
  # No --track-origins: it doubles the time; rerun a failing case with it to find the origin.
  valgrind --tool=memcheck --error-exitcode=99 --leak-check=no \
    --log-file="$log" "$@" >"$scratch/$name.out" 2>"$scratch/$name.err" || status=$?
  local verdict="ok (exit $status)"
  if ((status == 99)) || ! [[ "$status" =~ ^(0|3|4|5)$ ]]; then
    if printf '%s\n' "${known_failures[@]}" | grep -qx "$name"; then
      verdict="KNOWN FAILURE (exit $status), see tools/memcheck.sh known_failures"
      known=$((known + 1))
    else
      verdict="FAILED (exit $status)"
      failed=$((failed + 1))
      sed -n '1,80p' "$log" >&2
      cat "$scratch/$name.err" >&2
    fi
  fi
  printf 'memcheck: %-40s %3d s  %s\n' "$name" $((SECONDS - start)) "$verdict"
}

memcheck gem8-fit "$build/lever-fit" datasets/gem8/lever.csv
memcheck gem8-both-json "$build/lever-fit" datasets/gem8/lever.csv --method both --json
for f in tests/fuzz/degenerate/*.csv; do
  memcheck "$(basename "$f")" "$build/lever-fit" "$f"
done
memcheck gem8-diagnose "$build/lever-fit" diagnose datasets/gem8/lever.csv --json
# The page (docs/html.md): the report's views, the figure drawn to SVG and inlined.
memcheck gem8-fit-html "$build/lever-fit" datasets/gem8/lever.csv --html "$scratch/gem8.html"

flights="$scratch/flights"
mkdir -p "$flights"
for seed in 1 2 3 4 5; do
  "$build/lever-sim" --rocket gem8 --pitch0-mrad 1 --yaw-rate0-mrad-s "$((10 * seed))" --alpha-y-mrad 0.4 \
    --t-end-ms 200 --dt-ms 4 --noise-mrad 0.05 --seed "$seed" --flight "memcheck-$seed" -o "$flights/flight-$seed.csv"
done
memcheck batch-5-flights "$build/lever-fit" batch "$flights" -o "$scratch/batch-out" --jobs 2 --progress none

echo "memcheck: $runs runs, $failed failed, $known known failures"
((failed == 0))
