#!/bin/bash
# Joins the shards' tables into the one table an unsharded run writes.
# Runs after the array (submit.sh: --dependency=afterany:ARRAY_JOB); `gdamp
# merge` itself refuses, with exit 2 and the list of missing shard files,
# when a task died before writing its share.
#SBATCH --job-name=gdamp-merge
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=00:10:00
#SBATCH --output=gdamp-merge-%j.log
set -euo pipefail

: "${OUT:?set OUT, the shared output folder}"
TABLE=${TABLE:-map.csv}   # folders.csv for track, scan.csv for a scan
GDAMP=${GDAMP:-gdamp}
"$GDAMP" merge "$OUT/$TABLE"
