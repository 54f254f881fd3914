#!/usr/bin/env bash
# A one-node SLURM cluster on this machine, for covgrid's sweep tests and for trying
# `covgrid sweep --slurm --submit` without a cluster. Needs root and Debian's slurm-wlm and
# munge packages (`apt-get install slurm-wlm munge`).
#
#   scripts/slurm-local.sh start   # munged, slurmctld, slurmd; waits for the node to be idle
#   scripts/slurm-local.sh stop    # ends the daemons it started
#   scripts/slurm-local.sh env     # prints `export SLURM_CONF=...` for the running cluster
#
# The configuration, state, logs and pid files live in $COVGRID_SLURM_DIR (default
# /tmp/covgrid-slurm); SLURM_CONF must point at its slurm.conf for sbatch and sinfo.
set -euo pipefail

dir="${COVGRID_SLURM_DIR:-/tmp/covgrid-slurm}"
conf="$dir/slurm.conf"
host="$(hostname -s)"
cpus="$(nproc)"

write_conf() {
  mkdir -p "$dir/state" "$dir/spool"
  cat > "$conf" <<EOF
ClusterName=covgrid
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
MpiDefault=none
SchedulerType=sched/backfill
NodeName=$host CPUs=$cpus State=UNKNOWN
PartitionName=local Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

start() {
  write_conf
  export SLURM_CONF="$conf"
  mkdir -p /run/munge
  if ! pgrep -x munged >/dev/null; then
    munged --force
  fi
  # A cluster this script started earlier is ended first, so the configuration is fresh.
  stop_daemons
  slurmctld -f "$conf"
  slurmd -f "$conf"
  for _ in $(seq 1 60); do
    if sinfo -h -N -o '%T' 2>/dev/null | grep -qx idle; then
      echo "slurm-local: node $host idle (SLURM_CONF=$conf)"
      return 0
    fi
    sleep 0.5
  done
  echo "slurm-local: the node did not become idle; logs in $dir" >&2
  sinfo >&2 || true
  return 1
}

stop_daemons() {
  for pidfile in "$dir/slurmd.pid" "$dir/slurmctld.pid"; do
    if [ -s "$pidfile" ]; then
      pid="$(cat "$pidfile")"
      if kill "$pid" 2>/dev/null; then
        for _ in $(seq 1 40); do kill -0 "$pid" 2>/dev/null || break; sleep 0.25; done
      fi
      rm -f "$pidfile"
    fi
  done
}

case "${1:-}" in
  start) start ;;
  stop) stop_daemons ;;
  env) echo "export SLURM_CONF=$conf" ;;
  *) echo "usage: $0 start|stop|env" >&2; exit 2 ;;
esac
