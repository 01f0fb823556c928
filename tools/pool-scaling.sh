#!/usr/bin/env bash
# Time and peak memory of `lever-fit pool` against the number of flights (docs/pool.md,
# docs/performance.md): simulated GEM 8-sized flights (50 samples, bench_batch's archive, the
# same as tools/batch-throughput.sh) pooled for the joint stiffness, cold start to the last
# rename, under /usr/bin/time -v.
#   tools/pool-scaling.sh [BUILD_DIR] [SIZES] [POOL_FLAGS]
#   e.g. tools/pool-scaling.sh build "100 1000 10000" "--large-motion off"
set -euo pipefail

build="${1:-build}"
sizes="${2:-100 300 1000 3000 10000}"
flags="${3:-}"
work="${TMPDIR:-/tmp}/lever-pool-scaling"
[[ -x "$build/lever-fit" && -x "$build/bench_batch" ]] || {
  echo "pool-scaling.sh: build $build first (lever-fit, bench_batch)" >&2
  exit 2
}
mkdir -p "$work"
printf '%-8s %-9s %-12s %-12s\n' flights seconds us/flight max_rss_MB
for n in $sizes; do
  archive="$work/archive-$n"
  if [[ ! -f "$archive/.done" ]]; then
    rm -rf "$archive"
    "$build/bench_batch" --make-archive "$archive" "$n" 50
    touch "$archive/.done"
  fi
  out="$work/out-$n"
  rm -rf "$out"
  log="$work/time-$n.txt"
  /usr/bin/time -v "$build/lever-fit" pool "$archive" --share joint_stiffness $flags -o "$out" >/dev/null 2>"$log" || {
    tail -3 "$log" >&2
    exit 1
  }
  secs=$(awk -F': ' '/Elapsed \(wall clock\)/ {n = split($2, a, ":"); s = 0; for (i = 1; i <= n; i++) s = s * 60 + a[i]; print s}' "$log")
  rss=$(awk -F': ' '/Maximum resident set size/ {printf "%.1f", $2 / 1024}' "$log")
  printf '%-8s %-9s %-12.0f %-12s\n' "$n" "$secs" "$(awk -v n="$n" -v s="$secs" 'BEGIN {print 1e6 * s / n}')" "$rss"
done
