#!/usr/bin/env bash
# A one-node Slurm cluster on this machine, for the tests of `scour study --executor slurm`.
#
#   tools/slurm/local-cluster.sh start    install Slurm and munge if missing, start them
#   tools/slurm/local-cluster.sh stop     stop the daemons (the folder stays, for its logs)
#   tools/slurm/local-cluster.sh status   say whether the cluster answers
#   tools/slurm/local-cluster.sh env      print `export SLURM_CONF=...` for a shell to eval
#
# The controller (slurmctld) and the node daemon (slurmd) run on this host with their
# configuration, state and logs under $SCOUR_SLURM_DIR (default $TMPDIR/scour-slurm, or
# /tmp/scour-slurm); one partition, `debug`, holds the node with all its CPUs. Nothing
# is written under /etc except what the distribution's packages install. Starting a
# running cluster is a no-op, so the script is idempotent.
#
# Slurm clients find the cluster through SLURM_CONF; the tests look in the default
# folder when it is unset. Job records: without an accounting database, `sacct` has
# nothing; the cluster logs every finished job (array tasks included) to
# $SCOUR_SLURM_DIR/jobcomp.log (jobcomp/filetxt), and `scontrol show job` keeps them
# for MinJobAge (600 s here).
#
# Needs root to install packages and to run the daemons (as CI and these machines
# do), or sudo without a password; otherwise it says so and exits 1.
set -euo pipefail

dir="${SCOUR_SLURM_DIR:-${TMPDIR:-/tmp}/scour-slurm}"
conf="$dir/slurm.conf"
host="$(hostname -s)"

say() { echo "local-cluster: $*" >&2; }

# Not root: start and stop go through sudo where it needs no password.
if [[ $(id -u) -ne 0 && ( ${1:-} == start || ${1:-} == stop ) ]] && sudo -n true 2>/dev/null; then
    exec sudo -n SCOUR_SLURM_DIR="$dir" "$0" "$@"
fi

need_root() {
    if [[ $(id -u) -ne 0 ]]; then
        say "$1 needs root (run it with sudo)"
        exit 1
    fi
}

install_packages() {
    local missing=()
    command -v slurmctld >/dev/null || missing+=(slurmctld)
    command -v slurmd >/dev/null || missing+=(slurmd)
    command -v sbatch >/dev/null || missing+=(slurm-client)
    command -v munged >/dev/null || missing+=(munge)
    [[ ${#missing[@]} -eq 0 ]] && return
    need_root "installing ${missing[*]}"
    say "installing ${missing[*]} from the distribution's packages"
    export DEBIAN_FRONTEND=noninteractive
    # The packages' own services must not start: this script starts its own daemons.
    apt-get install -y --no-install-recommends "${missing[@]}" >"$dir/apt.log" 2>&1 || {
        apt-get update >>"$dir/apt.log" 2>&1
        apt-get install -y --no-install-recommends "${missing[@]}" >>"$dir/apt.log" 2>&1
    } || {
        say "apt-get failed; see $dir/apt.log"
        exit 1
    }
}

write_config() {
    local cpus memory
    cpus="$(nproc)"
    memory="$(awk '/MemTotal/ { printf "%d", $2 / 1024 * 0.9 }' /proc/meminfo)"
    mkdir -p "$dir/state" "$dir/spool" "$dir/log"
    cat >"$conf" <<EOF
# Written by tools/slurm/local-cluster.sh: a one-node cluster for tests.
ClusterName=scour-local
SlurmctldHost=$host
SlurmctldPort=6917
SlurmdPort=6918
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
# No cgroups in a container: track processes by their parents, bind no tasks.
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/jobcomp.log
MinJobAge=600
MpiDefault=none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
SlurmdTimeout=60
InactiveLimit=0
KillWait=5
NodeName=$host CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP
EOF
}

munge_running() { pgrep -x munged >/dev/null; }
answers() { SLURM_CONF="$conf" timeout 10 sinfo -h -o '%T' 2>/dev/null | grep -q -E 'idle|mix|alloc'; }

start() {
    mkdir -p "$dir"
    install_packages
    if [[ -f "$conf" ]] && answers; then
        say "running (SLURM_CONF=$conf)"
        return
    fi
    need_root "starting the daemons"
    write_config
    if ! munge_running; then
        [[ -f /etc/munge/munge.key ]] || {
            dd if=/dev/urandom bs=1 count=1024 of=/etc/munge/munge.key 2>/dev/null
            chown munge:munge /etc/munge/munge.key
            chmod 400 /etc/munge/munge.key
        }
        mkdir -p /run/munge /var/log/munge /var/lib/munge
        chown munge:munge /run/munge /var/log/munge /var/lib/munge
        runuser -u munge -- /usr/sbin/munged
        touch "$dir/munged.started"
    fi
    export SLURM_CONF="$conf"
    [[ -f "$dir/slurmctld.pid" ]] && kill "$(cat "$dir/slurmctld.pid")" 2>/dev/null || true
    [[ -f "$dir/slurmd.pid" ]] && kill "$(cat "$dir/slurmd.pid")" 2>/dev/null || true
    sleep 1
    /usr/sbin/slurmctld -c -f "$conf"
    /usr/sbin/slurmd -c -f "$conf"
    for _ in $(seq 60); do
        if answers; then
            say "started: node $host, partition debug, $(nproc) CPUs (SLURM_CONF=$conf)"
            return
        fi
        sleep 1
    done
    say "the cluster did not come up in 60 s; logs in $dir/log"
    tail -n 20 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
    exit 1
}

stop() {
    for daemon in slurmd slurmctld; do
        if [[ -f "$dir/$daemon.pid" ]]; then
            kill "$(cat "$dir/$daemon.pid")" 2>/dev/null || true
            rm -f "$dir/$daemon.pid"
        fi
    done
    # munged too, where this script started it.
    if [[ -f "$dir/munged.started" ]]; then
        [[ -f /run/munge/munged.pid ]] && kill "$(cat /run/munge/munged.pid)" 2>/dev/null || true
        rm -f "$dir/munged.started"
    fi
    say "stopped (logs in $dir/log)"
}

status() {
    if [[ -f "$conf" ]] && answers; then
        say "running (SLURM_CONF=$conf)"
        SLURM_CONF="$conf" sinfo
    else
        say "not running"
        exit 1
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
