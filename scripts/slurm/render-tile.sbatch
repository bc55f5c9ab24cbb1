#!/usr/bin/env bash
# One task of a frame's job array: share $SLURM_ARRAY_TASK_ID of N of the frame's tiles.
#   sbatch --array=0-$((N-1)) render-tile.sbatch SCENE OUT_DIR N [render flags...]
# writes OUT_DIR/part-<I>.exr and its stats JSON (atomically: a killed task leaves neither).
# The binary is $MANYLIGHTS (default: manylights on the PATH); threads: the task's CPUs.
#SBATCH --job-name=manylights-tile
#SBATCH --requeue
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: render-tile.sbatch SCENE OUT_DIR N [render flags...]" >&2; exit 2; }
scene=$1 out=$2 n=$3
shift 3
i=${SLURM_ARRAY_TASK_ID:?run as a job array (sbatch --array=0-$((n - 1)))}
exec "${MANYLIGHTS:-manylights}" render "$scene" --quiet --tile "$i/$n" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" --out "$out/part-$i.exr" "$@"
