#!/usr/bin/env bash
# The job after a railflow sweep array: combines the part files in OUT_DIR into
# scenarios.csv, points.csv, summary.json and the plots (the same files a single-machine
# run writes). It fails, naming the missing scenarios and their shards, if a task did not
# finish. Submitted by submit.sh with --dependency=afterok on the array job.
#SBATCH --job-name=railflow-merge
#SBATCH --cpus-per-task=1
set -euo pipefail
if [ $# -ne 1 ]; then
    echo "usage: sbatch --dependency=afterok:ARRAY_JOB_ID $0 OUT_DIR" >&2
    exit 2
fi
exec "${RAILFLOW:-railflow}" merge "$1" --out "$1"
