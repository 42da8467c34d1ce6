#!/usr/bin/env bash
# A real one-node Slurm on this Debian machine, for the Slurm backend's tests and for trying it.
#   scripts/slurm-local.sh up       start munged (if none runs), slurmctld and slurmd; wait for idle
#   scripts/slurm-local.sh down     cancel its jobs, stop what `up` started
#   scripts/slurm-local.sh status   say whether it is up
# Both are idempotent. Configuration, state, spool, pid and log files live in
# $PANDA_RL_SLURM_DIR (default /tmp/panda-rl-slurm); point Slurm's commands at it with
#   export SLURM_CONF=$PANDA_RL_SLURM_DIR/slurm.conf
# Knobs: PANDA_RL_SLURM_CPUS (default and maximum: nproc), PANDA_RL_SLURM_PORT (default 6817;
# slurmd uses the next port). Needs root (re-runs itself with sudo) and the packages from
# `scripts/setup.sh --slurm`.
set -euo pipefail

dir="${PANDA_RL_SLURM_DIR:-/tmp/panda-rl-slurm}"
conf="$dir/slurm.conf"
port="${PANDA_RL_SLURM_PORT:-6817}"
export SLURM_CONF="$conf"

say() { echo "slurm-local: $*"; }
die() {
  echo "slurm-local: error: $*" >&2
  exit 1
}

usage() {
  sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//' >&2
  exit 2
}

[[ $# -eq 1 ]] || usage
action="$1"
case "$action" in up | down | status) ;; *) usage ;; esac

if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || die "must run as root (no sudo found)"
  exec sudo --preserve-env=PANDA_RL_SLURM_DIR,PANDA_RL_SLURM_CPUS,PANDA_RL_SLURM_PORT "$0" "$@"
fi

# A pid from a pid file, if that process is alive and is the named program.
alive_pid() {
  local file="$1" name="$2" pid
  [[ -s "$file" ]] || return 1
  pid="$(tr -dc '0-9' <"$file")"
  [[ -n "$pid" && -r "/proc/$pid/comm" ]] || return 1
  [[ "$(cat "/proc/$pid/comm")" == "$name"* ]] || return 1
  echo "$pid"
}

# Sends TERM to the process in a pid file and waits for it to exit (KILL after 30 s).
stop_pidfile() {
  local file="$1" name="$2" pid
  if pid="$(alive_pid "$file" "$name")"; then
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 300); do
      [[ -d "/proc/$pid" ]] || break
      sleep 0.1
    done
    if [[ -d "/proc/$pid" ]]; then
      say "$name ($pid) did not stop on TERM; killing it"
      kill -KILL "$pid" 2>/dev/null || true
    fi
    say "stopped $name ($pid)"
  fi
  rm -f "$file"
}

# Polls a command until it succeeds, up to $1 seconds.
wait_for() {
  local seconds="$1"
  shift
  local deadline=$((SECONDS + seconds))
  until "$@" >/dev/null 2>&1; do
    ((SECONDS < deadline)) || return 1
    sleep 0.2
  done
}

node_idle() { [[ "$(sinfo -h -n localhost -o %T 2>/dev/null)" == idle* ]]; }
munge_works() { munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; }

write_conf() {
  local cpus max
  max="$(nproc)"
  cpus="${PANDA_RL_SLURM_CPUS:-$max}"
  [[ "$cpus" =~ ^[1-9][0-9]*$ ]] || die "PANDA_RL_SLURM_CPUS must be a positive integer, got '$cpus'"
  ((cpus <= max)) || die "PANDA_RL_SLURM_CPUS=$cpus is more than this machine's $max CPUs"
  [[ "$port" =~ ^[1-9][0-9]*$ ]] || die "PANDA_RL_SLURM_PORT must be a port number, got '$port'"
  cat >"$conf.tmp" <<EOF
# Written by scripts/slurm-local.sh: a one-node test cluster.
ClusterName=panda-rl-local
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
# The cgroup plugins misbehave without systemd (jobs reported COMPLETED that never ran).
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SwitchType=switch/none
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
KillWait=30
MinJobAge=300
InactiveLimit=0
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=1024 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
  mv "$conf.tmp" "$conf"
}

start_munge() {
  if munge_works; then
    return
  fi
  command -v munged >/dev/null || die "munged not found: run scripts/setup.sh --slurm"
  [[ -s /etc/munge/munge.key ]] || die "/etc/munge/munge.key is missing (the munge package creates it)"
  install -d -o munge -g munge -m 0755 /run/munge
  install -d -o munge -g munge -m 0700 /var/lib/munge /var/log/munge
  runuser -u munge -- /usr/sbin/munged 9>&-
  wait_for 10 munge_works || die "munged started but does not answer (see /var/log/munge/munged.log)"
  # Remember that this script started it, so that `down` stops it (and nothing else).
  cp /run/munge/munged.pid "$dir/munged.pid"
  say "started munged ($(cat "$dir/munged.pid"))"
}

up() {
  for c in slurmctld slurmd sinfo scontrol munge; do
    command -v "$c" >/dev/null || die "$c not found: run scripts/setup.sh --slurm"
  done
  mkdir -p "$dir/state" "$dir/spool" "$dir/log"
  start_munge
  if ! alive_pid "$dir/slurmctld.pid" slurmctld >/dev/null; then
    write_conf
    # -c: start without the state of an earlier cluster; -i: ignore unreadable state files.
    slurmctld -f "$conf" -c -i 9>&- || die "slurmctld did not start (see $dir/log/slurmctld.log)"
    wait_for 20 alive_pid "$dir/slurmctld.pid" slurmctld ||
      die "slurmctld exited (see $dir/log/slurmctld.log)"
    say "started slurmctld ($(cat "$dir/slurmctld.pid"))"
  fi
  if ! alive_pid "$dir/slurmd.pid" slurmd >/dev/null; then
    slurmd -f "$conf" -N localhost 9>&- || die "slurmd did not start (see $dir/log/slurmd.log)"
    wait_for 20 alive_pid "$dir/slurmd.pid" slurmd || die "slurmd exited (see $dir/log/slurmd.log)"
    say "started slurmd ($(cat "$dir/slurmd.pid"))"
  fi
  if ! wait_for 60 node_idle; then
    state="$(sinfo -h -n localhost -o '%T %E' 2>&1 || true)"
    die "node localhost is not idle after 60 s (sinfo: ${state:-no answer}); logs in $dir/log"
  fi
  say "up: partition debug, node localhost ($(sinfo -h -n localhost -o %c) CPUs) idle"
  say "use it with: export SLURM_CONF=$conf"
}

# Jobs still known to the controller (pending, running or completing).
active_jobs() { squeue -h -t PD,R,CG,S,CF,RQ,RS,SO,ST -o %A 2>/dev/null; }
no_active_jobs() { [[ -z "$(active_jobs)" ]]; }

down() {
  if alive_pid "$dir/slurmctld.pid" slurmctld >/dev/null; then
    mapfile -t jobs < <(active_jobs)
    if ((${#jobs[@]})); then
      say "cancelling ${#jobs[@]} job(s)"
      scancel "${jobs[@]}" 2>/dev/null || true
      # slurmd kills the jobs' processes (TERM, then KILL after KillWait); wait for that.
      wait_for 60 no_active_jobs || say "some jobs are still completing after 60 s"
    fi
  fi
  stop_pidfile "$dir/slurmd.pid" slurmd
  stop_pidfile "$dir/slurmctld.pid" slurmctld
  stop_pidfile "$dir/munged.pid" munged
  say "down"
}

status() {
  local ok=1
  for d in slurmctld slurmd; do
    if pid="$(alive_pid "$dir/$d.pid" "$d")"; then say "$d running ($pid)"; else
      say "$d not running"
      ok=0
    fi
  done
  if ((ok)); then
    say "node localhost: $(sinfo -h -n localhost -o %T 2>&1 || true)"
    say "export SLURM_CONF=$conf"
  fi
  ((ok))
}

mkdir -p "$dir"
# One `up` or `down` at a time (tests may call `up` concurrently).
exec 9>"$dir/.lock"
flock 9
"$action"
