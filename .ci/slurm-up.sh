#!/usr/bin/env bash
# Starts a single-node Slurm cluster for flow's Slurm tests: munged, slurmctld and slurmd
# run as root, without systemd, with every file (config, key, state, spool, logs) under one
# temporary directory. Prints the SLURM_CONF to use on stdout (all else goes to stderr) and
# returns once `sinfo` shows the node idle:
#
#     export SLURM_CONF=$(.ci/slurm-up.sh)
#
# Run again, it reuses the cluster it started before if that one still answers. Installs
# Debian's packages first if the daemons are missing (needs root and apt).
# FLOW_SLURM_PORT (default 6817; slurmd uses the next port) moves the daemons' ports.
set -euo pipefail

log() { echo "slurm-up: $*" >&2; }

current=/tmp/flow-slurm.current
if [[ -r $current ]]; then
    conf=$(cat "$current")
    if [[ -r $conf ]] && SLURM_CONF=$conf timeout 5 sinfo -h -N -o '%t' 2>/dev/null | grep -qx 'idle\|mix\|alloc'; then
        log "reusing the cluster of $conf"
        echo "$conf"
        exit 0
    fi
fi

if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null || ! command -v sbatch >/dev/null; then
    log "installing munge and slurm"
    export DEBIAN_FRONTEND=noninteractive
    apt-get install -y --no-install-recommends munge slurm-wlm slurmctld slurmd slurm-client >&2 ||
        { apt-get update >&2 && apt-get install -y --no-install-recommends munge slurm-wlm slurmctld slurmd slurm-client >&2; }
fi

dir=$(mktemp -d /tmp/flow-slurm.XXXXXX)
chmod 0755 "$dir"
mkdir -p "$dir/munge/run" "$dir/munge/etc" "$dir/state" "$dir/spool" "$dir/log"
chmod 0700 "$dir/munge/etc"
chmod 0755 "$dir/munge/run"

# munge: its own key (0400), a socket directory of mode 0755.
dd if=/dev/urandom of="$dir/munge/etc/munge.key" bs=1024 count=1 status=none
chmod 0400 "$dir/munge/etc/munge.key"
socket=$dir/munge/run/munge.socket.2
munged --force --key-file="$dir/munge/etc/munge.key" --socket="$socket" \
    --pid-file="$dir/munge/run/munged.pid" --log-file="$dir/log/munged.log" \
    --seed-file="$dir/munge/etc/munged.seed" >&2

cpus=$(nproc)
# RealMemory a little below what slurmd detects, or the node is drained as misconfigured.
detected=$(slurmd -C | sed -n 's/.*RealMemory=\([0-9]*\).*/\1/p' | head -1)
memory=$((detected * 9 / 10))
port=${FLOW_SLURM_PORT:-6817}

conf=$dir/slurm.conf
cat >"$conf" <<EOF
ClusterName=flowci
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=$port
SlurmdPort=$((port + 1))
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$dir/state
SlurmdSpoolDir=$dir/spool/slurmd-%n
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/log/jobcomp.txt
MpiDefault=none
ReturnToService=2
SchedulerType=sched/backfill
SchedulerParameters=sched_interval=2
MinJobAge=600
MaxArraySize=10001
KillWait=2
InactiveLimit=0
SlurmctldTimeout=30
SlurmdTimeout=30
NodeName=localhost NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$memory State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF

export SLURM_CONF=$conf
slurmctld -f "$conf" >&2
slurmd -f "$conf" -N localhost >&2

for _ in $(seq 1 100); do
    if sinfo -h -N -o '%t' 2>/dev/null | grep -qx idle; then
        echo "$conf" >"$current"
        log "node idle ($cpus CPUs, ${memory} MB); state in $dir"
        echo "$conf"
        exit 0
    fi
    sleep 0.2
done
log "the node did not become idle; sinfo says:"
sinfo -N >&2 || true
tail -20 "$dir/log/slurmctld.log" "$dir/log/slurmd.log" >&2 || true
exit 1
