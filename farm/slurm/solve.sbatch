#!/bin/bash
# A studio's archive solved by a Slurm array job: each task takes every N-th take of the
# sorted list (`mocap solve --shard I/N`), so the tasks need no coordination, and a task
# that is re-run (or the whole array, after a failure) skips what is already written.
#
#   sbatch --array=0-15 farm/slurm/solve.sbatch /archive/takes /archive/solved [--format fbx ...]
#
# Each task writes its outputs atomically under OUT_DIR (a folder's takes keep their place
# below it) and a report, OUT_DIR/report-I-of-N.json, with every take's suit, frames,
# residuals, time and error. A task exits 1 when any of its takes failed, so `sacct` shows
# which shards to look at. MOCAP is the `mocap` binary to run (default: the one on PATH).
#SBATCH --job-name=mocap-solve
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --output=mocap-solve-%A_%a.log
set -euo pipefail
takes=${1:?usage: sbatch --array=0-N farm/slurm/solve.sbatch TAKES_DIR OUT_DIR [mocap solve options]}
out=${2:?usage: sbatch --array=0-N farm/slurm/solve.sbatch TAKES_DIR OUT_DIR [mocap solve options]}
shift 2
n=${SLURM_ARRAY_TASK_COUNT:?submit it as an array job: sbatch --array=0-N}
i=$((SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN + 1))
exec "${MOCAP:-mocap}" solve "$takes" --out-dir "$out" --shard "$i/$n" --jobs "${SLURM_CPUS_PER_TASK:-1}" \
    --skip-existing --report "$out/report-$i-of-$n.json" "$@"
