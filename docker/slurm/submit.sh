#!/usr/bin/env bash
# Submits a cfbs campaign to Slurm as <shards> array tasks plus an afterok merge job.
#   docker/slurm/submit.sh <campaign.toml> <out-dir> [shards, default 4] [sbatch options...]
# Prints "<array job id> <merge job id>". Extra options (e.g. --partition=...) go to both jobs.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
campaign=${1:?usage: submit.sh <campaign.toml> <out-dir> [shards] [sbatch options...]}
out=${2:?output folder}
shards=${3:-4}
shift $(($# < 3 ? $# : 3))
mkdir -p "$out"
run=$(sbatch --parsable --array="0-$((shards - 1))" --output="$out/slurm-%A_%a.out" "$@" \
  "$here/campaign.sbatch" run "$campaign" "$out")
run=${run%%;*}
merge=$(sbatch --parsable --dependency="afterok:$run" --kill-on-invalid-dep=yes --output="$out/slurm-%j-merge.out" "$@" \
  "$here/campaign.sbatch" merge "$out")
echo "$run ${merge%%;*}"
