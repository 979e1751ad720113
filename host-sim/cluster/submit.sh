#!/usr/bin/env bash
# Submits a sweep of SEEDS seeds as an N-task Slurm job array, and the merge
# as a job that runs once every task has succeeded.
#
#   host-sim/cluster/submit.sh scenarios/paper-sim2.toml 1000 20 /shared/sweep
#
# On a workstation, GNU parallel does the same:
#   parallel host-sim sweep S.toml --seeds 1000 --shard {}/20 --quiet --out D ::: $(seq 20) \
#     && host-sim merge D/sweep-shard-*-of-20.json --out D/merged
set -euo pipefail
if [ $# -ne 4 ]; then
    echo "usage: $0 SCENARIO SEEDS N OUTDIR" >&2
    exit 2
fi
scenario=$1 seeds=$2 n=$3 out=$4
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
job=$(sbatch --parsable --array=1-"$n" "$here/sweep-array.sh" "$scenario" "$seeds" "$out")
sbatch --dependency=afterok:"${job%%;*}" "$here/merge.sh" "$out" "$n"
