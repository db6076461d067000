#!/bin/bash
# Submits a gdamp batch as a Slurm job array of N shards plus a merge job
# that starts when every shard has ended.
#
#   N=16 DATA=/scratch/me/recordings OUT=/scratch/me/results ./submit.sh
#
# DATA and OUT must be on a file system every node sees. Put OUT outside
# DATA: `power --batch` treats every subfolder of DATA as a recording.
set -euo pipefail
cd "$(dirname "$0")"

: "${N:?set N, the number of shards}"
: "${DATA:?set DATA, the batch folder}"
: "${OUT:?set OUT, the shared output folder}"
export N DATA OUT
mkdir -p "$OUT"
array=$(sbatch --parsable --array=0-$((N - 1)) --export=ALL shard.sbatch)
# afterany, not afterok: a shard whose batch had failed recordings exits 1 but
# has written its table; merge checks for shards that are really missing.
merge=$(sbatch --parsable --dependency=afterany:"${array%%;*}" --export=ALL merge.sbatch)
echo "shards: job array $array (tasks 0-$((N - 1))); merge: job $merge -> $OUT/${TABLE:-map.csv}"
