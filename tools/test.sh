#!/usr/bin/env bash
# The project's whole test run (README): Release build + ctest, the installed Python and C++
# packages (tools/package-test.sh), the Slurm recipe on a private Slurm (tools/slurm-test.sh,
# as root), valgrind memcheck of the Release binaries (tools/memcheck.sh), then ASan/UBSan
# build + ctest, then a time-boxed libFuzzer run of every fuzz target (tools/fuzz.sh). Exits
# non-zero on any failure.
#   tools/test.sh            everything (LEVER_FUZZ_SECONDS=N sets the total fuzz time, 0 skips it)
#   tools/test.sh --quick    only the Release build and its ctest
set -euo pipefail

quick=false
for arg in "$@"; do
  case "$arg" in
    --quick) quick=true ;;
    -h | --help)
      sed -n '2,8p' "$0"
      exit 0
      ;;
    *)
      echo "test.sh: unknown argument '$arg' (expected --quick)" >&2
      exit 2
      ;;
  esac
done

fuzz_seconds="${LEVER_FUZZ_SECONDS:-180}"
if ! [[ "$fuzz_seconds" =~ ^[0-9]+$ ]]; then
  echo "test.sh: LEVER_FUZZ_SECONDS must be a whole number of seconds (got '$fuzz_seconds')" >&2
  exit 2
fi

cd "$(dirname "${BASH_SOURCE[0]}")/.."

# Each step says when it starts (seconds since the run began), so a CI log shows where the time
# goes; CI allows 50 minutes for the whole run.
step() { printf '\n=== %s (at %d s) ===\n' "$*" "$SECONDS"; }
trap 'printf "\ntest.sh: %d s in all\n" "$SECONDS"' EXIT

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

step "packages: the leverfit wheel in a fresh venv + pytest, cmake --install + examples/cpp (tools/package-test.sh)"
bash tools/package-test.sh build

step "Slurm: the job-array recipe on a private single-node Slurm (tools/slurm-test.sh)"
bash tools/slurm-test.sh build

step "valgrind memcheck of the Release binaries"
bash tools/memcheck.sh build

step "ASan + UBSan build (build-asan/)"
# -O1 -g1 (line tables: what the sanitizers' reports print) instead of RelWithDebInfo's -O2 -g:
# the build takes 854 s instead of 1,644 s on a 2-core machine, the ctest 118 s either way.
cmake -S . -B build-asan -G Ninja -DLEVER_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DLEVER_BUILD_BENCHMARKS=OFF
cmake --build build-asan
rm -rf build-asan/test-scratch
# tools/lsan.supp: PLplot's driver handles (libltdl) live until exit; nothing of ours is suppressed.
# print_suppressions=0: LSan's table of the suppressions used would follow a tool's own last
# line of standard error, which the tests read.
ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  LSAN_OPTIONS="suppressions=$PWD/tools/lsan.supp:print_suppressions=0" \
  ctest --test-dir build-asan --output-on-failure -j2

if ((fuzz_seconds == 0)); then
  echo "test.sh: LEVER_FUZZ_SECONDS=0, fuzzing skipped"
  exit 0
fi

step "libFuzzer: every target of tests/fuzz/, ${fuzz_seconds} s in all (build-fuzz/)"
bash tools/fuzz.sh "$fuzz_seconds"
