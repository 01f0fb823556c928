#!/usr/bin/env bash
# The project's whole test run (README): Release build + ctest, the Slurm recipe on a private
# Slurm (tools/slurm-test.sh, as root), then ASan/UBSan build + ctest, then a time-boxed
# libFuzzer run of the CSV loader. Exits non-zero on any failure.
#   tools/test.sh            everything (LEVER_FUZZ_SECONDS=N sets the fuzz time, 0 skips it)
#   tools/test.sh --quick    only the Release build and its ctest
set -euo pipefail

quick=false
for arg in "$@"; do
  case "$arg" in
    --quick) quick=true ;;
    -h | --help)
      sed -n '2,5p' "$0"
      exit 0
      ;;
    *)
      echo "test.sh: unknown argument '$arg' (expected --quick)" >&2
      exit 2
      ;;
  esac
done

fuzz_seconds="${LEVER_FUZZ_SECONDS:-60}"
if ! [[ "$fuzz_seconds" =~ ^[0-9]+$ ]]; then
  echo "test.sh: LEVER_FUZZ_SECONDS must be a whole number of seconds (got '$fuzz_seconds')" >&2
  exit 2
fi

cd "$(dirname "${BASH_SOURCE[0]}")/.."

step() { printf '\n=== %s ===\n' "$*"; }

step "dependencies"
bash tools/setup-deps.sh

step "Release build (build/)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DLEVER_WERROR=ON
cmake --build build
rm -rf build/test-scratch  # per-process folders of earlier runs
ctest --test-dir build --output-on-failure -j2

if $quick; then
  exit 0
fi

step "Slurm: the job-array recipe on a private single-node Slurm (tools/slurm-test.sh)"
bash tools/slurm-test.sh build

step "ASan + UBSan build (build-asan/)"
cmake -S . -B build-asan -G Ninja -DLEVER_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DLEVER_BUILD_BENCHMARKS=OFF
cmake --build build-asan
rm -rf build-asan/test-scratch
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure -j2

if ((fuzz_seconds == 0)); then
  echo "test.sh: LEVER_FUZZ_SECONDS=0, fuzzing skipped"
  exit 0
fi

step "libFuzzer: fuzz_lever_csv for ${fuzz_seconds} s (build-fuzz/)"
cmake -S . -B build-fuzz -G Ninja -DLEVER_FUZZ=ON -DCMAKE_CXX_COMPILER=clang++ \
  -DLEVER_BUILD_TESTS=OFF -DLEVER_BUILD_BENCHMARKS=OFF
cmake --build build-fuzz --target fuzz_lever_csv
# Fuzz a copy: libFuzzer adds what it finds to the corpus directory, and the seed corpus
# in the repository should stay small and reviewed.
corpus=build-fuzz/corpus
artifacts=build-fuzz/artifacts
rm -rf "$corpus"
mkdir -p "$corpus" "$artifacts"
cp tests/fuzz/corpus/* "$corpus"/
UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  build-fuzz/fuzz_lever_csv -max_total_time="$fuzz_seconds" -timeout=10 \
  -artifact_prefix="$artifacts/" -print_final_stats=1 "$corpus"
echo "test.sh: fuzzing found nothing in ${fuzz_seconds} s"
