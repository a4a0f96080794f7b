#!/bin/bash
# Merges a flexcrank study's shards once all have run:
#
#   sbatch --dependency=afterok:ARRAY_JOB deploy/slurm/merge.sbatch DIR COMMAND
#
# runs `flexcrank COMMAND merge DIR --out DIR/merged` (a directory of
# shard-* directories stands for them). The merge checks every header and
# every rows file first, and names the array indices to rerun if any
# shard is missing or torn; nothing in DIR/merged is replaced then.
#SBATCH --job-name=flexcrank-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=flexcrank-merge-%j.out
set -euo pipefail
if (($# != 2)); then
  echo "usage: sbatch merge.sbatch DIR COMMAND" >&2
  exit 2
fi
exec "${FLEXCRANK:-flexcrank}" "$2" merge "$1" --out "$1/merged"
