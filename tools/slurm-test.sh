#!/usr/bin/env bash
# The cluster recipe (tools/slurm-refit.sh, quoted verbatim in docs/batch.md and README.md) run
# on a real single-node Slurm that this script starts privately and stops again:
#   bash tools/slurm-test.sh BUILD_DIR      (BUILD_DIR holds lever-fit and lever-sim; run as root)
# It submits the job array and the dependent merge against a generated archive, stops one task
# mid-run with SIGTERM the way a time limit does, checks that the merge refuses, reruns that
# task, and checks that the re-merge equals a single-machine `lever-fit batch` byte for byte.
# Installs slurm-wlm and munge when missing. Prints "N passed, N failed"; exits 1 on any failure.
# LEVER_SLURM_KEEP=1 keeps the temporary folder (configuration, logs, archive) for inspection.
set -uo pipefail
export PATH="$PATH:/usr/sbin:/sbin"  # the daemons live there; a non-login root shell may lack it
export LC_ALL=C                      # a '.' in $EPOCHREALTIME

if (($# != 1)) || [[ "$1" == -h || "$1" == --help ]]; then
  sed -n '2,9p' "$0"
  exit 2
fi
build="$(cd "$1" 2>/dev/null && pwd)" || { echo "slurm-test: no build folder '$1'" >&2; exit 2; }
for tool in lever-fit lever-sim; do
  [[ -x "$build/$tool" ]] || { echo "slurm-test: $build/$tool is missing (build it first)" >&2; exit 2; }
done
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
recipe="$repo/tools/slurm-refit.sh"
# The merge as documented; the test submits this very string.
merge_cmd='lever-fit merge refit/shard-* -o refit/all'
shards=4        # array tasks = shards; small, so that each shard holds several flights
stopped_task=2  # the task stopped by SIGTERM (shard 2/4 holds 14 of the first 40 files)
copies=2        # the 40 files in the month folders and again in copy-2/: 24 flights in shard 2
# The stopped task is held mid-run by lever-fit's test hook (docs/batch.md, "Test hook"): after
# hold_after flights are in its journal it fits nothing more and creates refit/shard-2/hold.held,
# which the test waits for; so the SIGTERM always finds it mid-run, on a machine of any speed.
# The other shards' release file (refit/shard-K/hold) exists before they start: they never wait.
hold_after=9
wait_limit_s=150

passed=0
failed=0
debug=/dev/null tmp=""
check() {  # check NAME COMMAND...: one counted claim
  local name="$1"
  shift
  if "$@" >>"$debug" 2>&1; then
    passed=$((passed + 1))
    echo "ok   $name"
  else
    failed=$((failed + 1))
    echo "FAIL $name"
  fi
}

install_if_missing() {
  command -v munged >/dev/null && command -v slurmctld >/dev/null && command -v slurmd >/dev/null &&
    command -v sbatch >/dev/null && return 0
  ((EUID == 0)) || { echo "slurm-test: slurm-wlm and munge are missing; install them as root" >&2; exit 2; }
  apt-cache show slurm-wlm munge >/dev/null 2>&1 || apt-get update
  # The packages' maintainer scripts would start system-wide munge and Slurm services; a
  # policy-rc.d that says "no" (only if none exists) keeps them from doing so.
  local policy=/usr/sbin/policy-rc.d made_policy=false status=0
  if [[ ! -e "$policy" ]]; then
    printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod 755 "$policy" && made_policy=true
  fi
  DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends slurm-wlm munge || status=$?
  if $made_policy; then rm -f "$policy"; fi
  ((status == 0)) || { echo "slurm-test: could not install slurm-wlm and munge" >&2; exit 2; }
}

# --- daemons, each started here and stopped by its PID on every exit path -----------------
munged_pid="" slurmctld_pid="" slurmd_pid="" reference_pid=""
stop_pid() {  # TERM, up to 5 s of grace, then KILL
  local pid="$1"
  [[ -n "$pid" ]] && kill -0 "$pid" 2>/dev/null || return 0
  kill -TERM "$pid" 2>/dev/null
  for _ in $(seq 50); do
    kill -0 "$pid" 2>/dev/null || break
    sleep 0.1
  done
  kill -KILL "$pid" 2>/dev/null
  wait "$pid" 2>/dev/null
  return 0
}

# Slurm's commands retry for a long time when slurmctld is gone; every call is bounded.
bounded() { timeout 10 "$@"; }
steps_left() { [[ -d "$tmp/spool" && -n "$(find "$tmp/spool" -maxdepth 1 -type s)" ]]; }
stop_jobs() {  # before slurmd goes: a slurmstepd that loses its slurmd lingers for ever
  [[ -n "$slurmctld_pid" ]] && kill -0 "$slurmctld_pid" 2>/dev/null || return 0
  bounded scancel --user="$(id -un)" >/dev/null 2>&1
  # Each running step has a socket in the spool folder until its slurmstepd has reported.
  local deadline=$((SECONDS + 15))
  while ((SECONDS < deadline)); do
    [[ -z "$(bounded squeue -h 2>/dev/null)" ]] && ! steps_left && return 0
    sleep 0.1
  done
  # Still there after 15 s: this slurmd's steps are the slurmstepd processes working in our
  # folder; they block SIGTERM.
  local proc
  for proc in /proc/[0-9]*; do
    [[ "$(tr '\0' ' ' <"$proc/cmdline" 2>/dev/null)" == slurmstepd:* &&
      "$(readlink "$proc/cwd" 2>/dev/null)" == "$tmp"/* ]] && kill -KILL "${proc#/proc/}" 2>/dev/null
  done
  return 0
}

cleanup() {
  local status=$?
  trap - EXIT INT TERM
  stop_jobs
  stop_pid "$reference_pid"
  stop_pid "$slurmd_pid"
  stop_pid "$slurmctld_pid"
  stop_pid "$munged_pid"
  if ((failed > 0 || status != 0)) && [[ -d "${tmp:-}" ]]; then
    for f in "$debug" "$tmp"/log/* "$tmp"/work/*.log "$tmp"/work/*.out; do
      # a daemon's .out (its stderr) matters only when it died before opening its .log
      [[ -s "$f" && ! ( "$f" == *.out && -s "${f%.out}.log" ) ]] || continue
      printf '\n--- %s (last 40 lines) ---\n' "$f"
      tail -n 40 "$f"
    done
  fi
  if [[ "${LEVER_SLURM_KEEP:-0}" == 1 ]]; then
    echo "slurm-test: kept $tmp"
  elif [[ -n "${tmp:-}" ]]; then
    rm -rf "$tmp"
  fi
  exit "$status"
}

start_munge() {
  mkdir -m 700 "$tmp/munge"
  mkdir -m 755 "$tmp/socket"  # munged wants the socket's folders open to all for lookup
  dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
  chmod 600 "$tmp/munge/munge.key"
  setsid munged --foreground --socket="$socket" --key-file="$tmp/munge/munge.key" \
    --pid-file="$tmp/munge/munged.pid" --seed-file="$tmp/munge/munged.seed" \
    --log-file="$tmp/log/munged.log" >"$tmp/log/munged.out" 2>&1 &
  munged_pid=$!
  for _ in $(seq 100); do
    [[ -S "$socket" ]] && return 0
    sleep 0.05
  done
  return 1
}

port_is_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }

write_slurm_conf() {
  local host port
  host="$(hostname -s)"
  for _ in $(seq 50); do
    port=$((20000 + RANDOM % 30000))
    port_is_free "$port" && port_is_free $((port + 1)) && break
  done
  mkdir -m 700 "$tmp/state" "$tmp/spool" "$tmp/run"
  : >"$tmp/plugstack.conf"  # no SPANK plugins from /etc/slurm
  # The node line is slurmd's own view of this host (CPUs, sockets, memory), so that the node
  # registers as configured instead of being drained for a mismatch.
  cat >"$SLURM_CONF" <<EOF
ClusterName=levertest
SlurmctldHost=$host(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=$(id -un)
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/run/slurmctld.pid
SlurmdPidFile=$tmp/run/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
PlugStackConfig=$tmp/plugstack.conf
MailProg=/bin/true
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
# Finished jobs stay readable with scontrol show job for the whole test.
MinJobAge=3600
$(slurmd -C | head -n 1) NodeAddr=127.0.0.1
PartitionName=test Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start_slurm() {
  write_slurm_conf
  setsid slurmctld -D -i -f "$SLURM_CONF" >"$tmp/log/slurmctld.out" 2>&1 &
  slurmctld_pid=$!
  setsid slurmd -D -N "$(hostname -s)" -f "$SLURM_CONF" >"$tmp/log/slurmd.out" 2>&1 &
  slurmd_pid=$!
  for _ in $(seq 300); do
    [[ "$(bounded sinfo -h -o %T 2>/dev/null)" == idle ]] && return 0
    sleep 0.1
  done
  return 1
}

# --- the archive ----------------------------------------------------------------------------
make_archive() {  # 36 GEM 8 flights in two folders and 4 broken files
  local a="$1" i dir
  mkdir -p "$a/2026-11" "$a/2026-12"
  for i in $(seq 1 36); do
    dir="$a/2026-11"
    ((i > 18)) && dir="$a/2026-12"
    "$build/lever-sim" --rocket gem8 --pitch0-mrad 0.8 --yaw0-mrad -0.4 \
      --pitch-rate0-mrad-s $((2 * i)) --yaw-rate0-mrad-s $((30 - i)) --alpha-y-mrad 0.3 \
      --alpha-z-mrad -0.2 --t-end-ms 200 --dt-ms 4 --noise-mrad 0.05 --seed "$i" \
      --flight "sim-$i" -o "$(printf '%s/flight-%02d.csv' "$dir" "$i")" || return 1
  done
  printf '# rocket: gem8\ntime,pitch,yaw\n0,1,2\n4,1,2\n' >"$a/2026-12/bad-header.csv"
  sed '8s/^\([^,]*\),[^,]*,/\1,nan,/' "$a/2026-11/flight-01.csv" >"$a/2026-11/nan-value.csv"
  sed 's/^# rocket: gem8$/# rocket: no-such-rocket.toml/' "$a/2026-11/flight-02.csv" >"$a/2026-11/no-rocket.csv"
  printf '# rocket: gem8\ntime_ms,pitch_mrad,yaw_mrad\n' >"$a/2026-12/no-samples.csv"
}

copy_archive() {  # copy_archive FOLDER K: copies 2..K of the two month folders
  local j
  (($2 >= 1)) || return 1
  for ((j = 2; j <= $2; j++)); do
    mkdir "$1/copy-$j" && cp -r "$1/2026-11" "$1/2026-12" "$1/copy-$j/" || return 1
  done
}

# --- jobs -------------------------------------------------------------------------------------
job_field() {  # job_field JOB KEY: the value of KEY= in scontrol show job
  bounded scontrol -o show job "$1" 2>/dev/null | tr ' ' '\n' | sed -n "s/^$2=//p" | head -n 1
}
is_over() {
  case "$(job_field "$1" JobState)" in
    COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | PREEMPTED | BOOT_FAIL | DEADLINE) return 0 ;;
    *) return 1 ;;
  esac
}
wait_over() {  # wait_over JOB...: bounded wait until every job has ended
  local deadline=$((SECONDS + wait_limit_s)) j
  for j in "$@"; do
    until is_over "$j"; do
      ((SECONDS < deadline)) || { echo "job $j did not end in $wait_limit_s s" >>"$debug"; return 1; }
      sleep 0.2
    done
  done
}
exit_code_is() {  # exit_code_is JOB CODE: ended by exit(CODE), not by a signal
  local code
  code="$(job_field "$1" ExitCode)"
  echo "job $1: state $(job_field "$1" JobState), ExitCode $code (want $2:0)"
  [[ "$code" == "$2:0" ]]
}
wait_until_held() {  # wait_until_held SHARD_DIR TASK: the hook's marker, then hold_after lines
  local deadline=$((SECONDS + wait_limit_s))
  until [[ -e "$1/hold.held" ]]; do
    is_over "$2" && { echo "task $2 ended before it held" >>"$debug"; return 1; }
    ((SECONDS < deadline)) || { echo "task $2 did not hold in $wait_limit_s s" >>"$debug"; return 1; }
    sleep 0.05
  done
  echo "journal lines while held: $(grep -c '^{' "$1/journal.jsonl")" >>"$debug"
  [[ "$(grep -c '^{' "$1/journal.jsonl")" == "$hold_after" ]] && ! is_over "$2"
}
release_others() {  # the release file of every shard but the stopped one, before any task starts
  local k
  for k in $(seq 1 "$shards"); do
    ((k == stopped_task)) && continue
    mkdir -p "refit/shard-$k" && : >"refit/shard-$k/hold" || return 1
  done
}
stop_held() {  # stop_held TASK SHARD_DIR: SIGTERM to the batch shell, until the stop shows
  # A held lever-fit that gets SIGTERM writes results.jsonl at once (no flight is running).
  # Under load slurmctld may answer "try again later" although the signal went out, and scancel
  # would send it again 5 s later (a second TERM stops lever-fit at once): each scancel is
  # bounded, and it is sent again only when no stop has shown in 20 s.
  local attempt deadline
  for attempt in 1 2 3; do
    timeout 3 scancel --batch --signal=TERM "$1" >>"$debug" 2>&1
    deadline=$((SECONDS + 20))
    while ((SECONDS < deadline)); do
      [[ -e "$2/results.jsonl" ]] || is_over "$1" && return 0
      sleep 0.05
    done
    echo "no stop of $1 after SIGTERM $attempt" >>"$debug"
  done
  return 1
}

# --- claims -----------------------------------------------------------------------------------
doc_quotes_recipe() {  # the file's text appears in the document as one fenced block
  want="$(cat "$recipe")" awk '
    /^```/ { if (inside) { if (block == ENVIRON["want"] "\n") found = 1; inside = 0 } else { inside = 1; block = "" }; next }
    inside { block = block $0 "\n" }
    END { exit found ? 0 : 1 }' "$1"
}
docs_give_merge() {
  local f
  for f in "$@"; do grep -qF -e "--wrap '$merge_cmd'" "$f" || return 1; done
}
plain_signal_misses() {  # without --batch the signal goes to job steps, and there are none
  timeout 3 scancel --signal=TERM "$1"
  # A claim that something does not happen needs a window: a held lever-fit that got this
  # SIGTERM would write results.jsonl within milliseconds. One arriving later still shows: the
  # --batch TERM would then be a second one, exit 0:15, not the 143 checked below.
  local deadline=$((SECONDS + 2))
  while ((SECONDS < deadline)); do
    [[ -e "$2/results.jsonl" ]] && return 1
    sleep 0.05
  done
  [[ "$(job_field "$1" JobState)" == RUNNING && ! -e "$2/results.jsonl" && ! -e "$2/done.json" ]]
}
one_line_naming() { cat "$1"; [[ "$(wc -l <"$1")" == 1 ]] && grep -qF "$2" "$1"; }
is_job_id() { [[ "$1" =~ ^[0-9]+$ && "$2" =~ ^[0-9]+$ ]]; }
lines_of() { if [[ -f "$1" ]]; then wc -l <"$1"; else echo 0; fi; }
resumed_counts() {  # the rerun was shard I/N again and fitted only what was missing
  grep -F "flights (shard $stopped_task/$shards): " "$1" | grep -F "; $2 fitted, $3 reused;"
}
missing_listed() {  # merge --allow-partial printed one line per flight the stopped shard lacked
  cat "$1"
  [[ "$(grep -c '^lever-fit merge: missing ' "$1")" == "$2" ]]
}
all_finished() {
  local k
  for k in $(seq 1 "$shards"); do
    [[ -f "refit/shard-$k/done.json" ]] || { echo "refit/shard-$k has no done.json"; return 1; }
  done
}
others_complete() {  # every task but the stopped one ended by itself: exit 0, or 5 (bad flights)
  local k code
  for k in $(seq 1 "$shards"); do
    ((k == stopped_task)) && continue
    code="$(job_field "${array_job}_$k" ExitCode)"
    echo "task $k: ExitCode $code"
    [[ "$code" == 0:0 || "$code" == 5:0 ]] && [[ -f "refit/shard-$k/done.json" ]] || return 1
  done
}

main() {
  install_if_missing
  # In /tmp, not $TMPDIR: munged wants every folder above its socket searchable by all.
  tmp="$(mktemp -d /tmp/lever-slurm-test.XXXXXX)" || exit 2
  chmod 755 "$tmp"
  mkdir -m 700 "$tmp/log"
  debug="$tmp/log/test.log"
  socket="$tmp/socket/munge.socket.2"
  export SLURM_CONF="$tmp/slurm.conf"
  export PATH="$build:$PATH" LEVER_SHARDS="$shards" LEVER_ARCHIVE="$tmp/archive"
  mkdir "$tmp/work"
  cd "$tmp/work" || exit 2

  check "docs/batch.md quotes tools/slurm-refit.sh verbatim" doc_quotes_recipe "$repo/docs/batch.md"
  check "README.md quotes tools/slurm-refit.sh verbatim" doc_quotes_recipe "$repo/README.md"
  check "docs/batch.md and README.md give the merge as tested" \
    docs_give_merge "$repo/docs/batch.md" "$repo/README.md"
  local before=$failed
  check "munged started" start_munge
  check "slurmctld and slurmd started, node idle" start_slurm
  if ((failed > before)); then
    echo "$passed passed, $failed failed"
    exit 1
  fi
  check "36 flights and 4 broken files generated" make_archive "$LEVER_ARCHIVE"
  check "archive: those 40 files $copies times (copy-2/ ...)" copy_archive "$LEVER_ARCHIVE" "$copies"
  local files=$((40 * copies))

  # The single-machine reference, in the background while Slurm works.
  lever-fit batch "$LEVER_ARCHIVE" -o single --jobs 1 --diagnose --progress none >"$tmp/log/single.log" 2>&1 &
  reference_pid=$!

  # sbatch passes its environment to every task; the hook's relative path is in each task's
  # OUTDIR, and only the stopped shard has no release file.
  release_others >>"$debug" 2>&1
  array_job="$(LEVER_TEST_HOLD="$hold_after:hold" bounded sbatch --parsable --array=1-"$shards" \
    --cpus-per-task=1 "$recipe" --diagnose)"
  merge_job="$(bounded sbatch --parsable --dependency=afterany:"$array_job" --wrap "$merge_cmd")"
  echo "array job $array_job, merge job $merge_job" >>"$debug"
  check "array and dependent merge submitted" is_job_id "$array_job" "$merge_job"
  if ((failed > 0)); then
    echo "$passed passed, $failed failed"
    exit 1
  fi
  local task="${array_job}_$stopped_task" shard="refit/shard-$stopped_task"
  check "task $stopped_task is held mid-run ($hold_after flights in its journal)" wait_until_held "$shard" "$task"
  check "plain scancel --signal=TERM does not reach the exec'd lever-fit" plain_signal_misses "$task" "$shard"
  stop_held "$task" "$shard"
  check "the whole array and the merge ended" wait_over $(seq -f "${array_job}_%g" 1 "$shards") "$merge_job"
  check "task $stopped_task stopped cleanly by SIGTERM (exit 143)" exit_code_is "$task" 143
  check "shard $stopped_task is marked unfinished (no done.json)" test ! -e "$shard/done.json"
  local kept
  kept="$(lines_of "$shard/results.jsonl")"
  check "shard $stopped_task kept the $hold_after flights done before the stop ($kept)" test "$kept" -eq "$hold_after"
  check "the other tasks finished (exit 0 or 5, done.json)" others_complete
  check "merge after the stop refuses: exit 3" exit_code_is "$merge_job" 3
  check "merge names the unfinished shard in one line" one_line_naming "slurm-$merge_job.out" "$shard"
  check "merge after the stop wrote no results" test ! -e refit/all/results.jsonl
  lever-fit merge --allow-partial refit/shard-* -o partial >partial.log 2>&1
  local partial_status=$?

  local rerun
  rerun="$(bounded sbatch --parsable --array="$stopped_task" --cpus-per-task=1 "$recipe" --diagnose)"
  local remerge
  remerge="$(bounded sbatch --parsable --dependency=afterany:"$rerun" --wrap "$merge_cmd")"
  check "rerun of task $stopped_task and the re-merge ended" wait_over "${rerun}_$stopped_task" "$remerge"
  local owned
  owned="$(lines_of "$shard/results.jsonl")"
  check "rerun resumed shard $stopped_task/$shards: $((owned - kept)) fitted, $kept reused" \
    resumed_counts "refit-${rerun}_$stopped_task.log" $((owned - kept)) "$kept"
  check "shard $stopped_task stopped mid-run ($kept of $owned done)" test "$kept" -lt "$owned"
  check "every shard finished" all_finished
  check "merge --allow-partial after the stop: exit 5" test "$partial_status" -eq 5
  check "merge --allow-partial listed the $((owned - kept)) missing flights" \
    missing_listed partial.log $((owned - kept))
  wait "$reference_pid"
  local reference_status=$?
  reference_pid=""
  check "single-machine batch: exit 5 (broken files)" test "$reference_status" -eq 5
  check "re-merge: exit 5 like the single-machine batch" exit_code_is "$remerge" 5
  check "merged results.jsonl equals the single-machine one" cmp refit/all/results.jsonl single/results.jsonl
  check "merged summary.csv equals the single-machine one" cmp refit/all/summary.csv single/summary.csv
  check "merged results hold all $files files" test "$(lines_of refit/all/results.jsonl)" -eq "$files"
  check "merged folder is marked complete (done.json)" test -f refit/all/done.json

  echo "$passed passed, $failed failed"
  ((failed == 0))
}

trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM
main
