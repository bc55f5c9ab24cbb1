#!/usr/bin/env bash
# The Slurm integration test (tests/slurm.rs runs it): on a one-node cluster started by
# local-cluster.sh, render the Cornell box as a 4-task job array plus a dependent merge, and
# check the merged frame equals a single-process render byte for byte; then SIGKILL one running
# task, check that the merge did not run and the task left no part, requeue the task, and check
# the frame is again the single-process render. Every wait is bounded. Needs root and Slurm.
#   MANYLIGHTS=target/release/manylights scripts/slurm/cluster-test.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
bin=$(realpath "${MANYLIGHTS:?set MANYLIGHTS to the manylights binary}")
export MANYLIGHTS=$bin
scene=$(realpath "$here/../../scenes/cornell-box/cornell-box.toml")
# Brute force, so that a task runs for seconds (8000 VPLs: 4.5 s a task on one thread here) and
# run 2 finds it running: sampling-recovery's tasks took 0.45 s and one finished before its
# process was found (every method's tiles merge byte for byte in tests/tiles.rs).
flags=(--tile-size 128 --vpls 8000 --method brute)
tmp=$(mktemp -d /tmp/manylights-slurm-test-XXXXXX)
chmod 755 "$tmp" # munged runs as munge and keeps its files under it
export MANYLIGHTS_SLURM_DIR=$tmp/cluster
export SLURM_CONF=$MANYLIGHTS_SLURM_DIR/slurm.conf
passed=
cleanup() {
  "$here/local-cluster.sh" stop >/dev/null || true
  if [ -n "$passed" ]; then rm -rf "$tmp"; else echo "cluster-test: logs kept in $tmp" >&2; fi
}
trap cleanup EXIT
trap 'echo "cluster-test: FAILED at line $LINENO: $BASH_COMMAND" >&2' ERR
fail() { echo "cluster-test: FAILED: $*" >&2; exit 1; }
log() { echo "cluster-test: $*"; }

# The state of job $1 (JobState of scontrol show job), empty when unknown.
state() { scontrol show job "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | head -n 1 | cut -d= -f2; }

# Wait until job $1 is in one of the states $2 (|-separated), at most $3 seconds.
wait_for() {
  local job=$1 want=$2 deadline=$((SECONDS + $3)) s
  while :; do
    s=$(state "$job")
    [[ "|$want|" == *"|$s|"* ]] && return 0
    [ $SECONDS -lt $deadline ] || fail "job $job is '$s' after $3 s, wanted $want"
    sleep 0.5
  done
}

"$here/local-cluster.sh" start
log "single-process render"
"$bin" render "$scene" --quiet --threads 2 "${flags[@]}" --out "$tmp/single.exr"

log "run 1: 4-task array and merge"
ids=$("$here/submit.sh" "$scene" "$tmp/run1" 4 "${flags[@]}")
echo "$ids"
array=$(awk '$1 == "array" {print $2}' <<<"$ids")
merge=$(awk '$1 == "merge" {print $2}' <<<"$ids")
wait_for "$merge" COMPLETED 180
cmp "$tmp/single.exr" "$tmp/run1/frame.exr" || fail "run 1: the merged frame differs from the single-process render"
log "run 1: merged frame == single-process render, byte for byte"

log "run 2: kill a running task, requeue it"
ids=$("$here/submit.sh" "$scene" "$tmp/run2" 4 "${flags[@]}")
echo "$ids"
array=$(awk '$1 == "array" {print $2}' <<<"$ids")
merge=$(awk '$1 == "merge" {print $2}' <<<"$ids")
wait_for "${array}_0" RUNNING 120
task=$(scontrol show job "${array}_0" | grep -oE '(^|[[:space:]])JobId=[0-9]+' | head -n 1 | cut -d= -f2)
# The task's process: the child of its batch step's slurmstepd.
pid=
deadline=$((SECONDS + 60))
while [ -z "$pid" ]; do
  step=$(pgrep -f "^slurmstepd: \[$task\.batch\]" | head -n 1 || true)
  [ -n "$step" ] && pid=$(pgrep -P "$step" -f 'manylights render' | head -n 1 || true)
  [ -n "$pid" ] || { [ $SECONDS -lt $deadline ] || fail "no process for task $task"; sleep 0.1; }
done
kill -KILL "$pid"
log "killed task ${array}_0 (job $task, pid $pid)"
wait_for "$task" "FAILED|NODE_FAIL|CANCELLED" 60
[ ! -e "$tmp/run2/part-0.json" ] || fail "the killed task left a stats JSON"
[ ! -e "$tmp/run2/part-0.exr" ] || fail "the killed task left a part EXR"
# afterok can no longer hold: the merge is cancelled (--kill-on-invalid-dep=yes), never run.
wait_for "$merge" CANCELLED 60
[ ! -e "$tmp/run2/frame.exr" ] || fail "a frame was merged without the killed task's part"
log "merge job $merge cancelled, nothing merged"
scontrol requeue "$task"
# A requeued job waits out its begin time unless told otherwise; it is PENDING only once the
# requeue is through, so say it again until it runs.
deadline=$((SECONDS + 60))
while [[ $(state "$task") != @(RUNNING|COMPLETING|COMPLETED) ]]; do
  [ $SECONDS -lt $deadline ] || fail "the requeued task $task is '$(state "$task")' after 60 s"
  scontrol update jobid="$task" StartTime=now 2>/dev/null || true
  sleep 1
done
wait_for "$task" COMPLETED 180
for i in 1 2 3; do wait_for "${array}_$i" COMPLETED 180; done
# The array's record keeps the killed task's exit code, so a new merge waits on each task.
deps=${array}_0:${array}_1:${array}_2:${array}_3
merge=$(sbatch --parsable --dependency="afterok:$deps" --kill-on-invalid-dep=yes \
  --output="$tmp/run2/slurm-%j-merge.out" "$here/merge.sbatch" "$tmp/run2" 4)
wait_for "${merge%%;*}" "COMPLETED|FAILED|CANCELLED" 120
[ "$(state "${merge%%;*}")" = COMPLETED ] || {
  scontrol show job "${merge%%;*}" >&2
  fail "the merge after the requeue did not complete"
}
cmp "$tmp/single.exr" "$tmp/run2/frame.exr" || fail "run 2: the merged frame differs from the single-process render"
log "run 2: requeued task, merged frame == single-process render, byte for byte"
passed=yes
log "passed"
