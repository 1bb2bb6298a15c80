#!/usr/bin/env bash
# A cfbs campaign on a Slurm cluster: an array job of shards, then an afterok merge job.
#
#   docker/slurm/submit.sh <campaign.toml> <out-dir> [shards]      # submits both, prints the job ids
#
# or by hand (N shards):
#   run=$(sbatch --parsable --array=0-$((N-1)) docker/slurm/campaign.sbatch run <campaign.toml> <out-dir>)
#   sbatch --dependency=afterok:$run docker/slurm/campaign.sbatch merge <out-dir>
#
# Array task I of N flies the runs K with K mod N = I: `cfbs campaign run` reads
# SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_COUNT and SLURM_ARRAY_TASK_MIN itself. Each task writes
# <out-dir>/shard-<I>/ (runs.jsonl, summary.json); `--resume` makes a requeued task skip the runs
# it already wrote. The merge job writes <out-dir>/merged/summary.json, byte-identical to what a
# single `cfbs campaign run` writes. <out-dir> must be on a file system every node sees.
# CFBS (default: cfbs on PATH) is the binary; --cpus-per-task sets each shard's --jobs.
#
#SBATCH --job-name=cfbs-campaign
#SBATCH --cpus-per-task=1
#SBATCH --ntasks=1
#SBATCH --requeue
#SBATCH --output=cfbs-campaign-%A_%a.out
set -euo pipefail

cfbs=${CFBS:-cfbs}
mode=${1:?usage: campaign.sbatch run <campaign.toml> <out-dir> | merge <out-dir>}
case "$mode" in
  run)
    campaign=${2:?campaign file}
    out=${3:?output folder}
    : "${SLURM_ARRAY_TASK_ID:?submit as an array job: sbatch --array=0-<N-1>}"
    exec "$cfbs" campaign run "$campaign" --out "$out/shard-$SLURM_ARRAY_TASK_ID" \
      --jobs "${SLURM_CPUS_PER_TASK:-1}" --resume
    ;;
  merge)
    out=${2:?output folder}
    shopt -s nullglob
    shards=("$out"/shard-*)
    [ ${#shards[@]} -gt 0 ] || { echo "campaign.sbatch: no shard folders in $out" >&2; exit 1; }
    exec "$cfbs" campaign merge "${shards[@]}" --out "$out/merged"
    ;;
  *)
    echo "campaign.sbatch: unknown mode $mode (run or merge)" >&2
    exit 2
    ;;
esac
