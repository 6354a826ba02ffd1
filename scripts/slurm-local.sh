#!/usr/bin/env bash
# slurm-local.sh: a throwaway single-node Slurm on localhost, for CI and for trying
# `qsac campaign slurm ... --submit` on one machine.
#
# Usage (as root; Debian/Ubuntu with apt; no systemd needed):
#   bash scripts/slurm-local.sh install   # apt-get slurm-wlm + munge, only if sbatch/slurmctld/slurmd/munged are missing
#   bash scripts/slurm-local.sh start     # write the config, start munged, slurmctld, slurmd; wait until the node is idle
#   bash scripts/slurm-local.sh status    # print sinfo (exit 0) or "not running" (exit 1)
#   bash scripts/slurm-local.sh stop      # stop the daemons this script started (by their recorded pids)
#
# What it owns (and overwrites or creates):
#   /etc/slurm/slurm.conf                  rewritten on every `start` (cluster "ci", node "localhost",
#                                          CPUs = nproc, partition "debug", no accounting)
#   /etc/munge/munge.key                   created only if missing
#   /run/munge, /var/log/munge, /var/lib/munge, /var/spool/slurmctld, /var/spool/slurmd, /var/log/slurm
#   $QSAC_SLURM_STATE (default /run/qsac-slurm): munged.pid, slurmctld.pid, slurmd.pid
# Logs: /var/log/slurm/slurmctld.log, /var/log/slurm/slurmd.log, /var/log/munge/munged.log
# (and the daemons' own stdout/stderr, if any, in $QSAC_SLURM_STATE/*.out).
#
# Environment: QSAC_SLURM_STATE (state dir), QSAC_SLURM_TIMEOUT (seconds `start` waits for
# the node to be idle, default 30).
#
# `start` is idempotent (exits 0 if the three daemons are alive and sinfo answers); `stop` is
# safe when nothing runs. Daemons are only ever signalled by the pids in the state dir. An
# already running munged that this script did not start is used as is and never stopped.
# Jobs still running at `stop` keep running (their slurmstepd processes are not killed).
# `DependencyParameters=kill_invalid_depend` (in 22.05 it is not a SchedulerParameters option:
# there it is silently ignored): a job whose dependency can never be satisfied
# (e.g. afterok on a failed job) is cancelled instead of pending forever.
set -euo pipefail

STATE_DIR=${QSAC_SLURM_STATE:-/run/qsac-slurm}
TIMEOUT=${QSAC_SLURM_TIMEOUT:-30}
CONF=/etc/slurm/slurm.conf
MUNGE_KEY=/etc/munge/munge.key
MUNGE_PIDFILE=/run/munge/munged.pid
LOGS=(/var/log/slurm/slurmctld.log /var/log/slurm/slurmd.log /var/log/munge/munged.log
    "$STATE_DIR/munged.out" "$STATE_DIR/slurmctld.out" "$STATE_DIR/slurmd.out")
DAEMONS=(slurmd slurmctld munged) # stop order; start order is the reverse

say() { echo "slurm-local: $*"; }
die() { echo "slurm-local: error: $*" >&2; exit 1; }
need_root() { [[ $(id -u) -eq 0 ]] || die "must run as root"; }

# process $1 exists and is not a zombie (orphans are reaped by pid 1, which may be slow to).
alive() {
    local s
    s=$(cat "/proc/$1/stat" 2>/dev/null) || return 1
    s=${s##*) }
    [[ ${s%% *} != Z ]]
}

# pid recorded for daemon $1 if that process is alive and is that daemon, else nothing.
live_pid() {
    local f="$STATE_DIR/$1.pid" pid
    [[ -s $f ]] || return 1
    pid=$(<"$f")
    [[ $pid =~ ^[0-9]+$ ]] || return 1
    alive "$pid" || return 1
    [[ $(cat "/proc/$pid/comm" 2>/dev/null) == "$1" ]] || return 1
    echo "$pid"
}

# sinfo answers (bounded; sinfo itself retries for a long time when slurmctld is down).
sinfo_ok() { timeout 10 sinfo -h "$@" 2>/dev/null; }

node_state() { sinfo_ok -n localhost -o %T | head -n1; }

running() {
    local d
    for d in slurmd slurmctld; do live_pid "$d" >/dev/null || return 1; done
    # munged: ours (recorded) or a foreign one that answers
    live_pid munged >/dev/null || munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1 || return 1
    sinfo_ok >/dev/null
}

tail_logs() {
    local l
    for l in "${LOGS[@]}"; do
        [[ -s $l ]] || continue
        echo "----- tail $l" >&2
        tail -n 25 "$l" >&2 || true
    done
}

# waits up to $2 seconds for file $1 to be non-empty
wait_file() {
    local i
    for ((i = 0; i < $2 * 10; i++)); do
        [[ -s $1 ]] && return 0
        sleep 0.1
    done
    return 1
}

cmd_install() {
    local missing=() b
    for b in sbatch slurmctld slurmd munged; do
        command -v "$b" >/dev/null 2>&1 || missing+=("$b")
    done
    if [[ ${#missing[@]} -eq 0 ]]; then
        say "installed already ($(slurmctld -V 2>/dev/null || echo slurm), $(munged -V 2>/dev/null | head -n1 || echo munge))"
        return 0
    fi
    need_root
    say "missing: ${missing[*]}; apt-get install slurm-wlm munge"
    local log
    log=$(mktemp /tmp/slurm-local-apt.XXXXXX)
    if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
        --no-install-recommends -o Dpkg::Use-Pty=0 slurm-wlm munge; } </dev/null >"$log" 2>&1; then
        tail -n 30 "$log" >&2
        die "apt-get failed (full log: $log)"
    fi
    rm -f "$log"
    say "installed $(slurmctld -V)"
}

write_conf() {
    local cpus mem_mib
    cpus=$(nproc)
    # 95% of MemTotal: slurmd drains a node whose configured RealMemory exceeds what it finds.
    mem_mib=$(awk '/^MemTotal:/ { printf "%d", $2 / 1024 * 0.95 }' /proc/meminfo)
    mkdir -p /etc/slurm
    cat >"$CONF" <<EOF
# Written by scripts/slurm-local.sh start; rewritten on every start.
ClusterName=ci
SlurmctldHost=localhost
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
MailProg=/bin/true
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
DependencyParameters=kill_invalid_depend
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=$STATE_DIR/slurmctld.pid
SlurmdPidFile=$STATE_DIR/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
ReturnToService=2
NodeName=localhost CPUs=$cpus RealMemory=$mem_mib State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
}

start_munged() {
    if live_pid munged >/dev/null; then
        return 0
    fi
    if [[ -s $MUNGE_PIDFILE ]] && munge -n </dev/null 2>/dev/null | unmunge >/dev/null 2>&1; then
        say "using the munged already running (pid $(<"$MUNGE_PIDFILE")); it will not be stopped"
        return 0
    fi
    rm -f "$MUNGE_PIDFILE"
    runuser -u munge -- munged </dev/null >>"$STATE_DIR/munged.out" 2>&1 \
        || { tail_logs; die "munged did not start"; }
    wait_file "$MUNGE_PIDFILE" 10 || { tail_logs; die "munged wrote no pid file"; }
    cp "$MUNGE_PIDFILE" "$STATE_DIR/munged.pid"
    munge -n </dev/null | unmunge >/dev/null || { tail_logs; die "munge does not answer"; }
}

# starts slurm daemon $1 (args after it) unless alive; it writes its own pid file in $STATE_DIR.
start_slurm_daemon() {
    local d=$1
    shift
    live_pid "$d" >/dev/null && return 0
    rm -f "$STATE_DIR/$d.pid"
    "$d" "$@" </dev/null >>"$STATE_DIR/$d.out" 2>&1 || { tail_logs; stop_quiet; die "$d did not start"; }
    wait_file "$STATE_DIR/$d.pid" 10 || { tail_logs; stop_quiet; die "$d wrote no pid file"; }
}

cmd_start() {
    need_root
    if running; then
        say "already running"
        sinfo_ok
        return 0
    fi
    local b
    for b in sbatch sinfo slurmctld slurmd munged munge; do
        command -v "$b" >/dev/null 2>&1 || die "$b not found; run: bash $0 install"
    done
    # half-alive leftovers from an earlier run: stop them and start clean
    stop_quiet
    local t0=$SECONDS
    mkdir -p "$STATE_DIR" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm \
        /run/munge /var/log/munge /var/lib/munge
    chown munge: /run/munge /var/log/munge /var/lib/munge
    [[ ! -e /var/log/munge/munged.log ]] || chown munge: /var/log/munge/munged.log
    chmod 0755 /run/munge
    chmod 0700 /var/log/munge
    if [[ ! -s $MUNGE_KEY ]]; then
        mkdir -p /etc/munge
        mungekey -c -k "$MUNGE_KEY"
        say "created $MUNGE_KEY"
    fi
    chown munge: /etc/munge "$MUNGE_KEY"
    chmod 0700 /etc/munge
    chmod 0400 "$MUNGE_KEY"
    write_conf

    start_munged
    start_slurm_daemon slurmctld
    start_slurm_daemon slurmd -N localhost

    local state=""
    while ((SECONDS - t0 < TIMEOUT)); do
        state=$(node_state || true)
        case $state in
        idle | mixed | allocated) break ;;
        esac
        sleep 0.5
    done
    case $state in
    idle | mixed | allocated)
        say "started in $((SECONDS - t0)) s (munged $(live_pid munged || echo foreign), slurmctld $(live_pid slurmctld), slurmd $(live_pid slurmd)); node localhost: $state"
        ;;
    *)
        echo "slurm-local: node not ready after ${TIMEOUT} s (state: '${state:-no answer}')" >&2
        sinfo_ok -N -l >&2 || true
        tail_logs
        stop_quiet
        die "start failed"
        ;;
    esac
}

# stops the recorded daemons; prints what it did unless $1 = quiet.
stop_daemons() {
    local d pid i any=0
    for d in "${DAEMONS[@]}"; do
        if pid=$(live_pid "$d"); then
            any=1
            kill -TERM "$pid" 2>/dev/null || true
            for ((i = 0; i < 150; i++)); do
                alive "$pid" || break
                sleep 0.1
            done
            if alive "$pid"; then
                say "$d (pid $pid) still alive after 15 s; SIGKILL"
                kill -KILL "$pid" 2>/dev/null || true
                sleep 0.2
            fi
            [[ ${1:-} == quiet ]] || say "stopped $d (pid $pid)"
        fi
        rm -f "$STATE_DIR/$d.pid"
    done
    [[ $any -eq 1 || ${1:-} == quiet ]] || say "not running"
}

stop_quiet() { stop_daemons quiet; }

cmd_stop() {
    need_root
    if live_pid slurmctld >/dev/null; then
        local n
        n=$(timeout 10 squeue -h -t running,completing 2>/dev/null | wc -l || true)
        [[ ${n:-0} -eq 0 ]] || say "warning: $n job(s) still running; their processes are left alone"
    fi
    stop_daemons
}

cmd_status() {
    if running; then
        sinfo_ok -o '%P %a %D %T %c %m %N'
        return 0
    fi
    echo "not running"
    return 1
}

case ${1:-} in
install) cmd_install ;;
start) cmd_start ;;
stop) cmd_stop ;;
status) cmd_status ;;
*)
    sed -n '4,9p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
    ;;
esac
