#!/usr/bin/env bash
# The merge step after `sweep-array.sh`: combines OUTDIR/sweep-shard-*-of-N.json
# into OUTDIR/merged/sweep.json and prints the table one machine would.
# `host-sim merge` refuses a missing or duplicated shard and shards of other
# scenarios, robot counts, exchange settings or builds, naming them.
#
#   sbatch --dependency=afterok:JOBID host-sim/cluster/merge.sh OUTDIR N
#SBATCH --job-name=host-sim-merge
#SBATCH --output=host-sim-merge-%j.log
set -euo pipefail
if [ $# -ne 2 ]; then
    echo "usage: $0 OUTDIR N" >&2
    exit 2
fi
out=$1 n=$2
shopt -s nullglob
shards=("$out"/sweep-shard-*-of-"$n".json)
if [ ${#shards[@]} -eq 0 ]; then
    echo "error: no $out/sweep-shard-*-of-$n.json" >&2
    exit 2
fi
exec "${HOST_SIM:-host-sim}" merge "${shards[@]}" --out "$out/merged"
