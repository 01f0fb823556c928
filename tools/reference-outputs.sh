#!/usr/bin/env bash
# Reference outputs for refactors that must not change bytes: `lever-fit --json` on the GEM 8
# record, `lever-fit diagnose --json` on four simulated records (a sensor bias, a dynamic
# imbalance, a spin drift, a clean one) and a 1,000-flight batch. Run it on the commit before
# and after the change and compare the two directories with `diff -r`.
#   tools/reference-outputs.sh BUILD_DIR OUT_DIR
set -euo pipefail

build="${1:?build directory}"
out="${2:?output directory}"
[[ -x "$build/lever-fit" && -x "$build/lever-sim" && -x "$build/bench_batch" ]] || {
  echo "reference-outputs.sh: build $build first (lever-fit, lever-sim, bench_batch)" >&2
  exit 2
}
here="$(cd "$(dirname "$0")/.." && pwd)"
build="$(cd "$build" && pwd)"
mkdir -p "$out/records"
cd "$out"  # relative paths: the outputs name their inputs, and must compare across directories
mkdir -p gem8 && cp "$here/datasets/gem8/lever.csv" gem8/lever.csv && cp "$here/datasets/gem8.toml" gem8.toml
"$build/lever-fit" --json gem8/lever.csv >gem8-fit.json

common=(--rocket gem8 --model nonlinear --pitch-rate0-mrad-s 200 --yaw-rate0-mrad-s -120 --alpha-y-mrad 2
        --alpha-z-mrad -1 --t-end-ms 250 --dt-ms 1.5 --noise-mrad 0.05)
"$build/lever-sim" "${common[@]}" --seed 11 --sensor-bias-mrad 0.4,-0.3 -o "records/bias.csv"
"$build/lever-sim" "${common[@]}" --seed 12 --imbalance-rad 0.008 --imbalance-phase-rad 0.7 -o "records/imbalance.csv"
"$build/lever-sim" "${common[@]}" --seed 13 --spin-accel-rad-s2 120 -o "records/spin-drift.csv"
"$build/lever-sim" "${common[@]}" --seed 14 -o "records/clean.csv"
for r in bias imbalance spin-drift clean; do
  status=0
  "$build/lever-fit" diagnose --json "records/$r.csv" --rocket gem8 >"diagnose-$r.json" || status=$?
  echo "$status" >"diagnose-$r.status"
done

archive=archive
if [[ ! -d "$archive" ]]; then "$build/bench_batch" --make-archive "$archive" 1000 50 >/dev/null; fi
rm -rf batch
"$build/lever-fit" batch "$archive" -o batch --jobs 2 --progress none >/dev/null 2>&1 || true
