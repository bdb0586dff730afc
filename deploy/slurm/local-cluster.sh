#!/usr/bin/env bash
# A single-node Slurm cluster on this machine, for trying `rewsac experiment --slurm` and for
# the test suite: slurmctld and slurmd as root, without systemd or munge.
#   deploy/slurm/local-cluster.sh start     installs Slurm if missing, starts both daemons,
#                                           waits until the node is idle (idempotent)
#   deploy/slurm/local-cluster.sh stop      cancels its jobs, stops the daemons it started
#   deploy/slurm/local-cluster.sh status    says whether it runs, and the SLURM_CONF to use
# Every file (config, state, spool, logs, pids) is under $REWSAC_SLURM_DIR
# (default /tmp/rewsac-slurm). Point Slurm's commands at it with
#   export SLURM_CONF=$REWSAC_SLURM_DIR/slurm.conf
# auth/none and cred/none are for a single root-only machine, never for a shared cluster.
set -euo pipefail
dir=${REWSAC_SLURM_DIR:-/tmp/rewsac-slurm}
conf=$dir/slurm.conf

say() { echo "local-cluster: $*" >&2; }
fail() { say "$*"; exit 1; }

# Whether the process whose id is in file $1 is alive.
alive() { [[ -s $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

install_slurm() {
    command -v slurmctld >/dev/null && command -v slurmd >/dev/null && command -v sbatch >/dev/null \
        && return
    [[ $(id -u) -eq 0 ]] || fail "Slurm is not installed and installing it needs root: run \
'apt-get install slurmctld slurmd slurm-client' as root, or this script as root"
    command -v apt-get >/dev/null \
        || fail "Slurm is not installed and there is no apt-get: install slurmctld, slurmd and \
the Slurm client (sbatch, squeue, scontrol) with this system's package manager"
    say "installing Debian's slurmctld, slurmd and slurm-client"
    apt-get update -qq >/dev/null
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        slurmctld slurmd slurm-client >/dev/null \
        || fail "apt-get could not install slurmctld slurmd slurm-client (see its output above)"
}

write_config() {
    local host node
    host=$(hostname -s)
    getent hosts "$host" >/dev/null \
        || fail "this machine's name '$host' does not resolve; add '127.0.0.1 $host' to /etc/hosts"
    # The node as slurmd sees it (CPUs, sockets, cores, RealMemory): a larger RealMemory than
    # the machine has would drain the node.
    node=$(slurmd -C | head -1)
    [[ $node == NodeName=* ]] || fail "slurmd -C did not describe this node: $node"
    cat > "$conf" <<EOF
ClusterName=rewsac-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/none
CredType=cred/none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
MailProg=/bin/true
ReturnToService=2
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/slurmctld.log
SlurmdLogFile=$dir/slurmd.log
$node
PartitionName=local Nodes=ALL Default=YES MaxTime=INFINITE State=UP
EOF
}

node_state() { SLURM_CONF=$conf sinfo -h -o %T 2>/dev/null | head -1; }

start() {
    if alive "$dir/ctld.pid" && alive "$dir/slurmd.pid.ours"; then
        say "already running; export SLURM_CONF=$conf"
        return
    fi
    install_slurm
    for port in 6817 6818; do
        if (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; then
            fail "port $port is in use (another Slurm on this machine?): stop it first"
        fi
    done
    # A fresh state directory: no jobs recovered from an earlier start.
    rm -rf "$dir"
    mkdir -p "$dir/state" "$dir/spool"
    write_config
    slurmctld -D -i -f "$conf" >>"$dir/slurmctld.out" 2>&1 &
    echo $! > "$dir/ctld.pid"
    slurmd -D -f "$conf" >>"$dir/slurmd.out" 2>&1 &
    echo $! > "$dir/slurmd.pid.ours"
    local waited=0
    until [[ $(node_state) == idle ]]; do
        if ! alive "$dir/ctld.pid" || ! alive "$dir/slurmd.pid.ours" || (( waited >= 300 )); then
            say "the cluster did not come up (node state: '$(node_state)'); the daemons' logs:"
            tail -n 20 "$dir/slurmctld.log" "$dir/slurmd.log" "$dir"/*.out >&2 2>/dev/null || true
            stop
            exit 1
        fi
        sleep 0.1
        waited=$((waited + 1))
    done
    say "running: node $(hostname -s) idle; export SLURM_CONF=$conf"
}

# Sends TERM to the process in pid file $1, then KILL if it is still there after 10 s.
stop_daemon() {
    alive "$1" || return 0
    local pid
    pid=$(cat "$1")
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 100); do
        kill -0 "$pid" 2>/dev/null || return 0
        sleep 0.1
    done
    kill -KILL "$pid" 2>/dev/null || true
}

stop() {
    if ! alive "$dir/ctld.pid" && ! alive "$dir/slurmd.pid.ours"; then
        say "not running"
        return
    fi
    if alive "$dir/ctld.pid"; then
        SLURM_CONF=$conf scancel --quiet --full --user root 2>/dev/null || true
        # A job step can outlive slurmd briefly: let the queue empty first.
        for _ in $(seq 100); do
            [[ -z $(SLURM_CONF=$conf squeue -h -o %i 2>/dev/null) ]] && break
            sleep 0.1
        done
    fi
    stop_daemon "$dir/slurmd.pid.ours"
    stop_daemon "$dir/ctld.pid"
    rm -f "$dir/ctld.pid" "$dir/slurmd.pid.ours"
    say "stopped"
}

status() {
    if alive "$dir/ctld.pid" && alive "$dir/slurmd.pid.ours"; then
        say "running: node state $(node_state); export SLURM_CONF=$conf"
    else
        say "not running"
        return 1
    fi
}

case ${1:-} in
    start) start ;;
    stop) stop ;;
    status) status ;;
    *) fail "usage: $0 start|stop|status" ;;
esac
