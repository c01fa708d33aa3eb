#!/usr/bin/env bash
# A real single-node Slurm cluster on this machine, for the sweep's Slurm test.
#
#   runs/slurm/local-cluster.sh start   install (apt) if needed, start munged, slurmctld, slurmd;
#                                       wait until the node is idle
#   runs/slurm/local-cluster.sh stop    stop the daemons this script started, by their pid
#   runs/slurm/local-cluster.sh status  sinfo
#
# Needs root (it writes /etc/slurm/slurm.conf and spool folders). The pids of
# the daemons it started go to $HD_SLURM_STATE (default /tmp/hypodagger-slurm);
# daemons that were already running are left alone and not recorded.
set -euo pipefail
state=${HD_SLURM_STATE:-/tmp/hypodagger-slurm}
mkdir -p "$state"

log() { echo "[local-cluster] $*" >&2; }

install() {
  if command -v slurmctld >/dev/null && command -v munged >/dev/null; then return; fi
  log "installing slurm-wlm and munge"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >/dev/null
  apt-get install -y -qq slurm-wlm munge >/dev/null
}

running() { [ -f "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

start_munge() {
  mkdir -p /run/munge /var/log/munge /var/lib/munge
  chown munge:munge /run/munge /var/log/munge /var/lib/munge
  chmod 0755 /run/munge
  if [ ! -f /etc/munge/munge.key ]; then
    (umask 077; dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 2>/dev/null)
    chown munge:munge /etc/munge/munge.key
  fi
  if running /run/munge/munged.pid; then return; fi
  runuser -u munge -- /usr/sbin/munged
  for _ in $(seq 50); do running /run/munge/munged.pid && break; sleep 0.1; done
  cp /run/munge/munged.pid "$state/munged.pid"
  log "munged started (pid $(cat "$state/munged.pid"))"
}

write_conf() {
  local host node
  host=$(hostname -s)
  node=$(slurmd -C | head -n 1)
  mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm
  cat > /etc/slurm/slurm.conf <<CONF
# Written by runs/slurm/local-cluster.sh: one node, one partition.
ClusterName=hypodagger
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/pgid
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
$node
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
}

start() {
  install
  start_munge
  if ! running /run/slurmctld.pid || ! running /run/slurmd.pid; then write_conf; fi
  if ! running /run/slurmctld.pid; then
    slurmctld
    for _ in $(seq 100); do running /run/slurmctld.pid && break; sleep 0.1; done
    cp /run/slurmctld.pid "$state/slurmctld.pid"
    log "slurmctld started (pid $(cat "$state/slurmctld.pid"))"
  fi
  if ! running /run/slurmd.pid; then
    slurmd
    for _ in $(seq 100); do running /run/slurmd.pid && break; sleep 0.1; done
    cp /run/slurmd.pid "$state/slurmd.pid"
    log "slurmd started (pid $(cat "$state/slurmd.pid"))"
  fi
  for _ in $(seq 120); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qx idle; then
      log "node idle: $(sinfo -h -o '%N %c CPUs %m MB')"
      return 0
    fi
    scontrol update nodename="$(hostname -s)" state=resume >/dev/null 2>&1 || true
    sleep 0.5
  done
  log "the node did not become idle; sinfo says: $(sinfo -h 2>&1 || true)"
  tail -n 20 /var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log >&2 || true
  return 1
}

stop() {
  for d in slurmd slurmctld munged; do
    local f="$state/$d.pid"
    if [ -f "$f" ]; then
      local pid
      pid=$(cat "$f")
      if kill -0 "$pid" 2>/dev/null; then
        kill "$pid"
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        log "$d stopped (pid $pid)"
      fi
      rm -f "$f"
    fi
  done
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) sinfo ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
