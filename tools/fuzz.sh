#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, LEVER_FUZZ=ON, build-fuzz/) and fuzzes EACH target of
# tests/fuzz/fuzz_*.cpp for its share of a total time box, starting from its seed corpus
# tests/fuzz/corpus/<target>/ (which holds the regression inputs of earlier findings, so
# they are replayed first). Exits non-zero on the first finding.
#   tools/fuzz.sh [TOTAL_SECONDS]   (default 180; the numeric targets get twice a parser's share)
set -euo pipefail

cd "$(dirname "${BASH_SOURCE[0]}")/.."
total="${1:-180}"
if ! [[ "$total" =~ ^[0-9]+$ ]]; then
  echo "fuzz.sh: the time box must be a whole number of seconds (got '$total')" >&2
  exit 2
fi

# Targets with findings whose fix is pending in another module (their inputs kept in
# tests/fuzz/corpus/<target>/): they are fuzzed and a finding is printed, but it does not fail
# the run. Empty now: fuzz_fit_numbers left it in session 5 after its fixes ran clean (150 s,
# with its corpus of the earlier findings replayed first).
pending=()
is_pending() { printf '%s\n' "${pending[@]}" | grep -qx "$1"; }

targets=()
for src in tests/fuzz/fuzz_*.cpp; do targets+=("$(basename "$src" .cpp)"); done
# Parsers are cheap per input and saturate quickly; the numeric targets run whole fits.
weight() { [[ "$1" == *_numbers ]] && echo 2 || echo 1; }
shares=0
for t in "${targets[@]}"; do shares=$((shares + $(weight "$t"))); done

cmake -S . -B build-fuzz -G Ninja -DLEVER_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ \
  -DLEVER_BUILD_TESTS=OFF -DLEVER_BUILD_BENCHMARKS=OFF
cmake --build build-fuzz --target "${targets[@]}"

for t in "${targets[@]}"; do
  seconds=$((total * $(weight "$t") / shares))
  ((seconds >= 1)) || seconds=1
  # Fuzz a copy: libFuzzer adds what it finds to the corpus directory, and the seed corpus
  # in the repository should stay small and reviewed.
  corpus="build-fuzz/corpus/$t"
  artifacts="build-fuzz/artifacts/$t"
  rm -rf "$corpus"
  mkdir -p "$corpus" "$artifacts"
  if [[ -d "tests/fuzz/corpus/$t" ]]; then cp -r "tests/fuzz/corpus/$t/." "$corpus"/; fi
  echo "fuzz.sh: $t for $seconds s"
  start=$SECONDS
  UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 ASAN_OPTIONS=detect_leaks=1 \
    "build-fuzz/$t" -max_total_time="$seconds" -timeout=30 -rss_limit_mb=4096 \
    -artifact_prefix="$artifacts/" -print_final_stats=1 "$corpus" 2>"build-fuzz/$t.log" || {
    tail -n 60 "build-fuzz/$t.log" >&2
    if is_pending "$t"; then
      echo "fuzz.sh: $t: KNOWN finding (fix pending, see 'pending' in tools/fuzz.sh); not a failure of this run" >&2
      continue
    fi
    echo "fuzz.sh: $t found a problem; the input is in $artifacts/ (add it to tests/fuzz/corpus/$t/ once fixed)" >&2
    exit 1
  }
  grep -E '^stat::number_of_executed_units|^Done' "build-fuzz/$t.log" || true
  echo "fuzz.sh: $t found nothing in $((SECONDS - start)) s"
done
