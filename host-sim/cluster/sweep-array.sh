#!/usr/bin/env bash
# One shard of a `host-sim sweep`, as one task of a Slurm job array.
#
#   sbatch --array=1-N host-sim/cluster/sweep-array.sh SCENARIO SEEDS OUTDIR
#
# Task K of N runs `host-sim sweep SCENARIO --seeds SEEDS --shard K/N` and
# writes OUTDIR/sweep-shard-K-of-N.json (atomically: a task killed half-way
# leaves no file). `submit.sh` submits the array and the merge that waits for
# it. Outside Slurm, set SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT.
#SBATCH --job-name=host-sim-sweep
#SBATCH --cpus-per-task=4
#SBATCH --output=host-sim-sweep-%A_%a.log
set -euo pipefail
if [ $# -ne 3 ]; then
    echo "usage: sbatch --array=1-N $0 SCENARIO SEEDS OUTDIR" >&2
    exit 2
fi
scenario=$1 seeds=$2 out=$3
k=${SLURM_ARRAY_TASK_ID:?run under sbatch --array=1-N (or set SLURM_ARRAY_TASK_ID)}
n=${SLURM_ARRAY_TASK_COUNT:?run under sbatch --array=1-N (or set SLURM_ARRAY_TASK_COUNT)}
exec "${HOST_SIM:-host-sim}" sweep "$scenario" --seeds "$seeds" --shard "$k/$n" --quiet --out "$out"
