#!/usr/bin/env bash
# One task of a Slurm job array running a railflow sweep: task I of N runs shard I/N
# (railflow reads SLURM_ARRAY_TASK_ID, SLURM_ARRAY_TASK_MIN and SLURM_ARRAY_TASK_COUNT) and
# writes OUT_DIR/parts/part-IIII-of-NNNN.csv. OUT_DIR must be on a file system every node
# sees. Submit it with submit.sh, or by hand:
#
#   sbatch --array=0-7 scripts/slurm/sweep_array.sh studies/metro_headway_sweep.json results/metro_headway_sweep
#
# Set RAILFLOW to the railflow binary if it is not on PATH. A task that is preempted or
# requeued resumes: scenarios already in its part file are skipped.
#SBATCH --job-name=railflow-sweep
#SBATCH --cpus-per-task=2
#SBATCH --requeue
set -euo pipefail
if [ $# -ne 2 ]; then
    echo "usage: sbatch --array=0-(N-1) $0 SWEEP_FILE OUT_DIR" >&2
    exit 2
fi
exec "${RAILFLOW:-railflow}" sweep "$1" --out "$2" --threads "${SLURM_CPUS_PER_TASK:-1}"
