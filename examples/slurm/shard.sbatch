#!/bin/bash
# One share of a gdamp batch: task I of a Slurm job array of N tasks runs
#   gdamp ... --shard I/N
# and writes OUT/<table>.shard-I-of-N.csv plus its manifest (.json).
# Submit it through submit.sh, which sets N, DATA, OUT and the array range.
#
# gdamp's shard index is 0-based (0 <= I < N), so the array must be
# --array=0-(N-1): SLURM_ARRAY_TASK_ID is then passed through unchanged.
#SBATCH --job-name=gdamp-shard
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=4
#SBATCH --mem=4G
#SBATCH --time=01:00:00
#SBATCH --output=gdamp-shard-%A_%a.log
set -euo pipefail

: "${N:?set N, the number of shards (submit.sh does)}"
: "${DATA:?set DATA, the batch folder}"
: "${OUT:?set OUT, the shared output folder}"
: "${SLURM_ARRAY_TASK_ID:?run as a job array: sbatch --array=0-$((N - 1))}"
GDAMP=${GDAMP:-gdamp}
if (( SLURM_ARRAY_TASK_ID >= N )); then
    echo "array task $SLURM_ARRAY_TASK_ID is outside 0..$((N - 1)): use --array=0-$((N - 1))" >&2
    exit 2
fi
# rayon uses the cores Slurm gave this task, not the whole node's
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
SHARD="$SLURM_ARRAY_TASK_ID/$N"

# Pick the batch command (the same flags in every task, or merge refuses):
#   a folder of recordings:   writes OUT/map.shard-I-of-N.csv
"$GDAMP" power --batch "$DATA" --out "$OUT" --shard "$SHARD"
#   folders of frames:        writes OUT/<folder>/ and OUT/folders.shard-I-of-N.csv
# "$GDAMP" track "$DATA"/*/ --out "$OUT" --shard "$SHARD"
#   a simulated scan:         writes OUT/scan.shard-I-of-N.csv
# "$GDAMP" simulate --preset bannerman2011 --scan-box-length-m 0.04:0.40:0.01 --out "$OUT" --shard "$SHARD"
#
# Exit status 1 means some recordings failed: their rows are in the table
# (status failed, with the reason) and the merge still runs.
