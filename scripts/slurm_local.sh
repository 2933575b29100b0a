#!/usr/bin/env bash
# A real one-node Slurm cluster on this machine, for the sweep's cluster path and its CI test
# (scripts/slurm_test.sh, docs/experiments.md). Needs root; works without systemd, cgroups or an
# accounting database.
#
#   scripts/slurm_local.sh start    # install slurm-wlm + munge if missing, start the daemons,
#                                   # wait until the node is idle; prints the SLURM_CONF line
#   scripts/slurm_local.sh status   # daemons, sinfo and squeue
#   scripts/slurm_local.sh stop     # stop what `start` started (by pid file)
#   eval "$(scripts/slurm_local.sh env)"   # SLURM_CONF for sbatch, squeue, scontrol, maps sweep
#
# Everything Slurm writes (config, state, spool, logs, pid files) goes to $MAPS_SLURM_DIR
# (default /tmp/maps-slurm); /etc is left alone except for munge's key when it is missing.
# The node has MAPS_SLURM_CPUS CPUs (default 2) and the machine's memory; one partition `debug`.
set -euo pipefail

dir=${MAPS_SLURM_DIR:-/tmp/maps-slurm}
cpus=${MAPS_SLURM_CPUS:-2}
conf="$dir/slurm.conf"
host=$(hostname -s)

say() { echo "slurm_local: $*" >&2; }

install_packages() {
  if command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v munged >/dev/null \
    && command -v sbatch >/dev/null; then
    return
  fi
  if [ "$(id -u)" != 0 ]; then
    say "slurm-wlm and munge are not installed and this is not root; install them with"
    say "  apt-get install slurm-wlm munge"
    exit 1
  fi
  say "installing slurm-wlm and munge with apt-get (about 15 s)"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    slurm-wlm munge >/dev/null
}

# Whether the process in pid file $1 is alive.
alive() { [ -s "$1" ] && kill -0 "$(cat "$1")" 2>/dev/null; }

start_munge() {
  if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
    say "munged already running"
    return
  fi
  if [ ! -s /etc/munge/munge.key ]; then
    mkdir -p /etc/munge
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1 count=1024 status=none
  fi
  chown munge:munge /etc/munge /etc/munge/munge.key
  chmod 0700 /etc/munge
  chmod 0400 /etc/munge/munge.key
  mkdir -p /run/munge /var/lib/munge /var/log/munge
  chown munge:munge /run/munge /var/lib/munge /var/log/munge
  chmod 0755 /run/munge
  # munged refuses to run as root; our pid file records that this script started it.
  runuser -u munge -- munged --pid-file=/run/munge/munged.pid
  cp /run/munge/munged.pid "$dir/munged.pid"
  for _ in $(seq 50); do
    munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && return
    sleep 0.1
  done
  say "munged did not start (see /var/log/munge/munged.log)"
  exit 1
}

write_conf() {
  local mem
  # The node's memory in MB, a little under the machine's so that slurmd does not drain the
  # node for having less than configured.
  mem=$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.95 }' /proc/meminfo)
  mkdir -p "$dir/state" "$dir/spool"
  cat >"$conf" <<EOF
# Written by scripts/slurm_local.sh: one node, no cgroups, no accounting.
ClusterName=maps-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
SlurmctldPort=${MAPS_SLURM_PORT:-6817}
SlurmdPort=$(( ${MAPS_SLURM_PORT:-6817} + 1 ))
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
ReturnToService=2
# Keep finished jobs visible to scontrol for 10 minutes (there is no accounting database).
MinJobAge=600
# Scheduling passes often, so that tests do not wait on the scheduler.
SchedulerParameters=sched_interval=2
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
}

wait_idle() {
  for _ in $(seq 100); do
    if sinfo -h -o '%t' 2>/dev/null | grep -qx 'idle'; then
      return
    fi
    sleep 0.3
  done
  say "the node did not become idle:"
  sinfo -N -l >&2 || true
  tail -n 20 "$dir/slurmctld.log" "$dir/slurmd.log" >&2 || true
  exit 1
}

start() {
  install_packages
  mkdir -p "$dir"
  if alive "$dir/slurmctld.pid" && alive "$dir/slurmd.pid"; then
    say "already running (config $conf)"
    echo "export SLURM_CONF=$conf"
    return
  fi
  start_munge
  write_conf
  export SLURM_CONF=$conf
  # -c: a clean cluster, no jobs left from an earlier start.
  slurmctld -c -f "$conf"
  slurmd -f "$conf"
  wait_idle
  say "up: node $host with $cpus CPUs, partition debug; logs in $dir"
  echo "export SLURM_CONF=$conf"
}

stop_pid() {
  local file=$1 name=$2
  if alive "$file"; then
    local pid
    pid=$(cat "$file")
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 50); do
      kill -0 "$pid" 2>/dev/null || break
      sleep 0.1
    done
    kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
    say "stopped $name ($pid)"
  fi
  rm -f "$file"
}

stop() {
  stop_pid "$dir/slurmd.pid" slurmd
  stop_pid "$dir/slurmctld.pid" slurmctld
  # munged only if this script started it.
  stop_pid "$dir/munged.pid" munged
}

status() {
  export SLURM_CONF=$conf
  for d in slurmctld slurmd munged; do
    if alive "$dir/$d.pid"; then echo "$d: running ($(cat "$dir/$d.pid"))"; else echo "$d: not running (by this script)"; fi
  done
  if alive "$dir/slurmctld.pid"; then
    sinfo
    squeue
  fi
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) status ;;
  env) echo "export SLURM_CONF=$conf" ;;
  *)
    echo "usage: $0 start|stop|status|env" >&2
    exit 2
    ;;
esac
