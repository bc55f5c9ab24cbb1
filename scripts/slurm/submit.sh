#!/usr/bin/env bash
# Render a frame on Slurm: a job array of N tile tasks, then a merge job that starts only when
# every task succeeded (afterok; --kill-on-invalid-dep=yes cancels it if one fails for good).
#   scripts/slurm/submit.sh SCENE OUT_DIR N [render flags...]
# Prints `array <job id>` and `merge <job id>`. SCENE and OUT_DIR must be on a folder every
# node sees; MANYLIGHTS names the binary (default: manylights on the nodes' PATH). Extra
# sbatch options (partition, account, time) go in SBATCH_* variables or SUBMIT_SBATCH_ARGS.
set -euo pipefail
[ $# -ge 3 ] || { echo "usage: submit.sh SCENE OUT_DIR N [render flags...]" >&2; exit 2; }
here=$(cd "$(dirname "$0")" && pwd)
scene=$(realpath "$1") n=$3
mkdir -p "$2"
out=$(realpath "$2")
shift 3
[[ $n =~ ^[1-9][0-9]*$ ]] || { echo "submit.sh: N must be a whole number ≥ 1, got '$n'" >&2; exit 2; }
read -r -a extra <<<"${SUBMIT_SBATCH_ARGS:-}"
array=$(sbatch --parsable "${extra[@]}" --array="0-$((n - 1))" --cpus-per-task="${CPUS_PER_TASK:-1}" \
  --output="$out/slurm-%A_%a.out" "$here/render-tile.sbatch" "$scene" "$out" "$n" "$@")
array=${array%%;*}
merge=$(sbatch --parsable "${extra[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$out/slurm-%j-merge.out" "$here/merge.sbatch" "$out" "$n")
merge=${merge%%;*}
echo "array $array"
echo "merge $merge"
