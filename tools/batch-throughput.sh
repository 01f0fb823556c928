#!/usr/bin/env bash
# End-to-end throughput and peak memory of `lever-fit batch` (docs/batch.md, Performance):
# simulated GEM 8-sized flights (50 samples) written to disk, then the real command run under
# /usr/bin/time -v, cold start to last rename, for each archive size and --jobs.
#   tools/batch-throughput.sh [BUILD_DIR] [SIZES] [JOBS]
#   e.g. tools/batch-throughput.sh build "1000 10000" "1 2"
set -euo pipefail

build="${1:-build}"
sizes="${2:-1000 10000}"
jobs_list="${3:-1 2}"
work="${TMPDIR:-/tmp}/lever-batch-throughput"
[[ -x "$build/lever-fit" && -x "$build/bench_batch" ]] || {
  echo "batch-throughput.sh: build $build first (lever-fit, bench_batch)" >&2
  exit 2
}
mkdir -p "$work"
printf '%-8s %-5s %-9s %-12s %-12s\n' flights jobs seconds flights/s max_rss_MB
for n in $sizes; do
  archive="$work/archive-$n"
  if [[ ! -f "$archive/.done" ]]; then
    rm -rf "$archive"
    "$build/bench_batch" --make-archive "$archive" "$n" 50
    touch "$archive/.done"
  fi
  for j in $jobs_list; do
    out="$work/out-$n-$j"
    rm -rf "$out"
    log="$work/time-$n-$j.txt"
    /usr/bin/time -v "$build/lever-fit" batch "$archive" -o "$out" --jobs "$j" --progress none 2>"$log" || true
    secs=$(awk -F': ' '/Elapsed \(wall clock\)/ {n = split($2, a, ":"); s = 0; for (i = 1; i <= n; i++) s = s * 60 + a[i]; print s}' "$log")
    rss=$(awk -F': ' '/Maximum resident set size/ {printf "%.1f", $2 / 1024}' "$log")
    lines=$(wc -l <"$out/results.jsonl")
    [[ "$lines" -eq "$n" ]] || echo "batch-throughput.sh: $out has $lines results, expected $n" >&2
    printf '%-8s %-5s %-9s %-12.0f %-12s\n' "$n" "$j" "$secs" "$(awk -v n="$n" -v s="$secs" 'BEGIN {print n / s}')" "$rss"
  done
done
