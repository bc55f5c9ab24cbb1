#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, from Debian's packages, for tests and trials:
#   apt-get install -y --no-install-recommends slurmctld slurmd slurm-client munge
#
#   scripts/slurm/local-cluster.sh start   # prints the SLURM_CONF to export
#   scripts/slurm/local-cluster.sh stop
#
# `start` starts munged directly (not through systemd; /run/munge owned by munge) unless one
# already answers, writes a minimal slurm.conf for one node named `localhost` with 2 CPUs
# (proctrack/linuxproc, task/none, no accounting, ReturnToService=2) with its state, spool,
# logs and pid files under $MANYLIGHTS_SLURM_DIR (default /tmp/manylights-slurm), starts
# slurmctld and slurmd, and waits (at most 60 s) until `sinfo` shows the node idle. Clients
# find the cluster through SLURM_CONF=$MANYLIGHTS_SLURM_DIR/slurm.conf. `stop` ends each
# daemon it started by the PID in its pid file. Needs root (slurmd starts jobs as their user).
set -euo pipefail
dir=${MANYLIGHTS_SLURM_DIR:-/tmp/manylights-slurm}
conf=$dir/slurm.conf
export SLURM_CONF=$conf

die() { echo "local-cluster: $*" >&2; exit 1; }

# End the process whose PID is in file $1 (if it runs), waiting at most 10 s.
stop_pid_file() {
  local f=$1 pid
  [ -f "$f" ] || return 0
  pid=$(cat "$f")
  if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
    kill "$pid"
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
    kill -0 "$pid" 2>/dev/null && kill -9 "$pid"
  fi
  rm -f "$f"
}

start() {
  for cmd in munged slurmctld slurmd sinfo sbatch; do
    command -v "$cmd" >/dev/null || die "needs $cmd: apt-get install -y --no-install-recommends slurmctld slurmd slurm-client munge"
  done
  [ "$(id -u)" -eq 0 ] || die "needs root"
  # Another cluster on this machine would answer in our place.
  if command -v ss >/dev/null && ss -ltn | grep -qE ':(6817|6818)\b'; then
    die "port 6817 or 6818 is taken: another slurmctld/slurmd runs here (stop it first)"
  fi
  mkdir -p "$dir/state" "$dir/spool" "$dir/log"
  chmod 755 "$dir"
  # munge: the key comes with the package; the daemon runs as munge.
  if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    [ -f /etc/munge/munge.key ] || die "no /etc/munge/munge.key (reinstall munge)"
    install -d -o munge -g munge -m 0755 /run/munge
    chown munge:munge /etc/munge/munge.key && chmod 0400 /etc/munge/munge.key
    install -d -o munge -g munge -m 0700 "$dir/munge"
    runuser -u munge -- /usr/sbin/munged --pid-file="$dir/munge/munged.pid" \
      --log-file="$dir/munge/munged.log" --seed-file="$dir/munge/munged.seed"
    cp "$dir/munge/munged.pid" "$dir/munged.pid"
    for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.2; done
    munge -n | unmunge >/dev/null || die "munged does not answer (see $dir/munge/munged.log)"
  fi
  cat >"$conf" <<CONF
# Written by scripts/slurm/local-cluster.sh: one node, no accounting.
ClusterName=manylights
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
MinJobAge=600
KillWait=5
NodeName=localhost CPUs=2 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
  slurmctld -c -f "$conf"
  slurmd -c -N localhost -f "$conf"
  local state=
  for _ in $(seq 120); do
    state=$(sinfo -h -N -o %T 2>/dev/null | head -n 1 || true)
    [ "$state" = idle ] && break
    sleep 0.5
  done
  [ "$state" = idle ] || die "the node is '${state:-not there}' after 60 s (see $dir/log)"
  echo "local-cluster: node localhost idle; export SLURM_CONF=$conf"
}

stop() {
  stop_pid_file "$dir/slurmd.pid"
  stop_pid_file "$dir/slurmctld.pid"
  stop_pid_file "$dir/munged.pid"
  echo "local-cluster: stopped"
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  *) die "usage: $0 start|stop" ;;
esac
