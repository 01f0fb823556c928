#!/bin/bash
#SBATCH --job-name=lever-refit
#SBATCH --array=1-32               # one task per shard: keep equal to LEVER_SHARDS
#SBATCH --cpus-per-task=8
#SBATCH --time=01:00:00
#SBATCH --signal=B:TERM@60         # SIGTERM to lever-fit 60 s before the limit: a clean stop
#SBATCH --output=refit-%A_%a.log
# Task I fits shard I of a FIXED count, never of SLURM_ARRAY_TASK_COUNT, so that a rerun of
# one task (sbatch --array=7 refit.sh) is still shard 7 of 32 and resumes where it stopped.
# Arguments after the script name go to lever-fit batch (e.g. --diagnose, --rocket R).
shards="${LEVER_SHARDS:-32}"
archive="${LEVER_ARCHIVE:-/archive/lever}"
exec lever-fit batch "$archive" -o "refit/shard-${SLURM_ARRAY_TASK_ID}" \
  --shard "${SLURM_ARRAY_TASK_ID}/${shards}" --jobs "${SLURM_CPUS_PER_TASK}" --resume "$@"
