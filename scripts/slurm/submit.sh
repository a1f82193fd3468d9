#!/usr/bin/env bash
# Runs a railflow sweep on a Slurm cluster: a job array of SHARDS tasks, then a merge job
# that starts once every task has succeeded (--dependency=afterok). Prints both job ids.
#
#   scripts/slurm/submit.sh studies/metro_headway_sweep.json results/metro_headway_sweep 8
#
# Extra sbatch options (partition, account, time limit) go in SBATCH_OPTS, e.g.
# SBATCH_OPTS="--partition=short --time=02:00:00". RAILFLOW is passed on to the jobs.
set -euo pipefail
if [ $# -ne 3 ]; then
    echo "usage: $0 SWEEP_FILE OUT_DIR SHARDS" >&2
    exit 2
fi
sweep=$1 out=$2 shards=$3
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out/slurm"
# shellcheck disable=SC2086
array=$(sbatch --parsable ${SBATCH_OPTS:-} --export=ALL \
    --array="0-$((shards - 1))" --output="$out/slurm/sweep-%A_%a.out" \
    "$here/sweep_array.sh" "$sweep" "$out")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTS:-} --export=ALL \
    --dependency="afterok:$array" --kill-on-invalid-dep=yes \
    --output="$out/slurm/merge-%j.out" \
    "$here/merge.sh" "$out")
merge=${merge%%;*}
echo "array job $array ($shards tasks), merge job $merge"
echo "$array $merge" > "$out/slurm/jobs"
