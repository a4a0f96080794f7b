#!/bin/bash
# One shard of a flexcrank study, as one task of a Slurm job array.
#
#   sbatch --array=0-$((N-1)) deploy/slurm/shard.sbatch DIR N COMMAND ARGS...
#
# runs `flexcrank COMMAND ARGS... --shards N --out DIR/shard-K`, with K
# Slurm's SLURM_ARRAY_TASK_ID (flexcrank reads it). COMMAND is
# `tolerance` or `sweep`; ARGS are its options but --shard(s) and --out.
# N is given, never taken from the array's task count: a rerun of a few
# failed indices (`--array=3,17`) has another count but the same N.
# FLEXCRANK names the binary (default: flexcrank on PATH); sbatch passes
# the submitting shell's environment on (--export=ALL, its default).
#SBATCH --job-name=flexcrank-shard
#SBATCH --cpus-per-task=1
#SBATCH --output=flexcrank-shard-%A_%a.out
set -euo pipefail
if (($# < 3)); then
  echo "usage: sbatch --array=0-(N-1) shard.sbatch DIR N COMMAND ARGS..." >&2
  exit 2
fi
dir=$1 shards=$2 command=$3
shift 3
: "${SLURM_ARRAY_TASK_ID:?shard.sbatch runs as a task of a job array (sbatch --array=...)}"
exec "${FLEXCRANK:-flexcrank}" "$command" "$@" --shards "$shards" --out "$dir/shard-$SLURM_ARRAY_TASK_ID"
