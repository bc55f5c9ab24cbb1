#!/usr/bin/env bash
# The frame's merge job, run after every task of the array succeeded:
#   sbatch --dependency=afterok:ARRAY_JOB --kill-on-invalid-dep=yes merge.sbatch OUT_DIR N
# reads OUT_DIR/part-0..N-1.exr and writes OUT_DIR/frame.exr, .png, -rays.png and .json.
#SBATCH --job-name=manylights-merge
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: merge.sbatch OUT_DIR N" >&2; exit 2; }
out=$1 n=$2
parts=()
for ((i = 0; i < n; i++)); do parts+=("$out/part-$i.exr"); done
exec "${MANYLIGHTS:-manylights}" merge "${parts[@]}" --out "$out/frame.exr"
