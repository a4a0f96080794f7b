#!/usr/bin/env bash
# Submits a flexcrank study to Slurm as a job array of N shards and a merge
# that runs when every shard has succeeded (--dependency=afterok; a failed
# shard cancels the merge, --kill-on-invalid-dep=yes, instead of leaving
# it pending for ever).
#
#   deploy/slurm/submit.sh [--shards N] [--parallel P] [--wait] DIR COMMAND ARGS...
#
# e.g. deploy/slurm/submit.sh --shards 64 /scratch/$USER/it11 tolerance \
#        --config config/paper-max-stiffness.yaml --samples 100000 --seed 7
#
# - N (default 16): the array's size. Choose shards of a few minutes each
#   (samples × seconds per sample / N); many tiny jobs load the scheduler.
#   It must stay below the site's MaxArraySize (scontrol show config).
# - P: at most P shards at once (--array=0-(N-1)%P), to share a partition.
# - --wait: block until the merge has finished, and exit with its status.
# Extra sbatch options (partition, account, time) go in SBATCH_* variables,
# e.g. SBATCH_PARTITION=short SBATCH_TIMELIMIT=00:30:00, which sbatch reads.
# FLEXCRANK names the binary (default: flexcrank on PATH).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
shards=16 parallel="" wait=()
while (($#)); do
  case $1 in
    --shards) shards=$2; shift 2 ;;
    --parallel) parallel=%$2; shift 2 ;;
    --wait) wait=(--wait); shift ;;
    *) break ;;
  esac
done
if (($# < 2)); then
  echo "usage: submit.sh [--shards N] [--parallel P] [--wait] DIR COMMAND ARGS..." >&2
  exit 2
fi
dir=$1 command=$2
shift 2
[[ $shards =~ ^[0-9]+$ ]] && ((shards >= 1)) || { echo "submit.sh: --shards $shards is not a positive whole number" >&2; exit 2; }
max=$(scontrol show config | awk -F= '/^MaxArraySize/ { gsub(/ /, "", $2); print $2 }')
if [[ -n $max ]] && ((shards > max - 1)); then
  echo "submit.sh: $shards shards exceed this cluster's MaxArraySize ($max: indices up to $((max - 1)))" >&2
  exit 2
fi
mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
# The jobs run in this directory, so that relative paths in ARGS (the
# config) mean what they mean here; their logs go to DIR.
array=$(sbatch --parsable --array="0-$((shards - 1))$parallel" --output="$dir/flexcrank-shard-%A_%a.out" \
  "$here/shard.sbatch" "$dir" "$shards" "$command" "$@")
array=${array%%;*}
echo "submit.sh: array job $array: $shards shards of flexcrank $command into $dir/shard-K"
args=$(printf ' %q' "$@")
echo "submit.sh: if shards fail, rerun just those indices, then the merge:"
echo "  sbatch --array=K1,K2 $here/shard.sbatch $dir $shards $command$args"
echo "  sbatch $here/merge.sbatch $dir $command"
merge=$(sbatch --parsable "${wait[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$dir/flexcrank-merge-%j.out" "$here/merge.sbatch" "$dir" "$command") || {
  status=$?
  echo "submit.sh: the merge failed (status $status); see $dir/flexcrank-merge-*.out" >&2
  exit "$status"
}
merge=${merge%%;*}
echo "submit.sh: merge job $merge writes $dir/merged"
if ((${#wait[@]})); then
  # sbatch --wait returns 0 for a job cancelled because a shard failed
  # (its afterok can never be met), so ask for the merge's own end.
  state=$(squeue -h -t all -j "$merge" -o %T 2>/dev/null | sort -u)
  if [[ $state != COMPLETED ]]; then
    echo "submit.sh: the merge job ended ${state:-unknown (no longer in squeue)}, not COMPLETED: a shard failed." >&2
    failed=$(squeue -h -t all -j "$array" -o '%K %T' 2>/dev/null | awk '$2 != "COMPLETED" { printf "%s%s", s, $1; s = "," }')
    echo "submit.sh: array indices not completed: ${failed:-see $dir/flexcrank-shard-*.out}" >&2
    exit 1
  fi
fi
