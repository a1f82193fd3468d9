#!/usr/bin/env bash
# A real single-node Slurm cluster runs a railflow sweep as a job array (3 shards) with a
# dependent merge job, through scripts/slurm/submit.sh; the merged results must equal a
# single-machine run byte for byte (issue 6).
#
# Needs root on Debian (or Ubuntu) with cargo: installs slurmctld, slurmd, slurm-client
# and munge with apt-get, starts a private munged, slurmctld and slurmd on loopback (own
# key, socket, ports 16817/16818, state in a temporary folder; no system service is
# touched), and stops them again on exit, whatever happens.
set -euo pipefail
cd "$(dirname "$0")/../.."
repo=$(pwd)

if [ "$(id -u)" -ne 0 ] || ! command -v apt-get > /dev/null; then
    echo "tests/slurm/run.sh: needs root and apt-get (Debian) to install and start Slurm" >&2
    exit 1
fi

log() { echo "slurm test: $*"; }

need=()
for cmd in slurmctld slurmd sbatch munged; do
    command -v "$cmd" > /dev/null || need+=("$cmd")
done
if [ ${#need[@]} -gt 0 ]; then
    log "installing slurmctld slurmd slurm-client munge"
    # Keep the packages' init scripts from starting system services.
    made_policy=
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        printf '#!/bin/sh\nexit 101\n' > /usr/sbin/policy-rc.d
        chmod +x /usr/sbin/policy-rc.d
        made_policy=1
    fi
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends slurmctld slurmd slurm-client munge > /dev/null
    if [ -n "$made_policy" ]; then rm -f /usr/sbin/policy-rc.d; fi
fi

log "building railflow"
cargo build --release --quiet --bin railflow
export RAILFLOW="$repo/target/release/railflow"

tmp=$(mktemp -d /tmp/railflow-slurm.XXXXXX)
chmod 755 "$tmp"
pids=()
cleanup() {
    status=$?
    for pid in "${pids[@]}"; do
        kill "$pid" 2> /dev/null || true
    done
    for pid in "${pids[@]}"; do
        for _ in $(seq 50); do
            kill -0 "$pid" 2> /dev/null || break
            sleep 0.1
        done
        kill -9 "$pid" 2> /dev/null || true
    done
    if [ "$status" -ne 0 ]; then
        for f in "$tmp"/*.log "$tmp"/out/slurm/*.out; do
            [ -f "$f" ] && { echo "--- $f"; tail -n 40 "$f"; }
        done
    fi
    rm -rf "$tmp"
    exit "$status"
}
trap cleanup EXIT

# munge: a private daemon with its own key and socket.
mkdir -p "$tmp/munge"
chmod 755 "$tmp/munge"
dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$tmp/munge/munge.key"
socket="$tmp/munge/munge.socket"
munged --force --foreground --key-file="$tmp/munge/munge.key" --socket="$socket" \
    --pid-file="$tmp/munge/munged.pid" --log-file="$tmp/munged.log" \
    --seed-file="$tmp/munge/munged.seed" > "$tmp/munged.out" 2>&1 &
pids+=($!)
for _ in $(seq 100); do [ -S "$socket" ] && break; sleep 0.1; done
[ -S "$socket" ] || { log "munged did not start"; exit 1; }

host=$(hostname -s)
export SLURM_CONF="$tmp/slurm.conf"
cat > "$SLURM_CONF" << CONF
ClusterName=railflow-test
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$socket
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/slurmctld.log
SlurmdLogFile=$tmp/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
MpiDefault=none
ReturnToService=2
MinJobAge=600
SlurmdTimeout=60
NodeName=railflow-node NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=test Nodes=railflow-node Default=YES MaxTime=INFINITE State=UP
CONF
mkdir -p "$tmp/state" "$tmp/spool"

log "starting slurmctld and slurmd on 127.0.0.1"
slurmctld -D -i -f "$SLURM_CONF" > "$tmp/slurmctld.out" 2>&1 &
pids+=($!)
slurmd -D -N railflow-node -f "$SLURM_CONF" > "$tmp/slurmd.out" 2>&1 &
pids+=($!)
state=
for _ in $(seq 120); do
    state=$(sinfo -h -N -o %t 2> /dev/null || true)
    [ "$state" = idle ] && break
    sleep 0.5
done
[ "$state" = idle ] || { log "node not idle: '$state'"; exit 1; }

# A small sweep: 2 headways x 3 repetitions with random disturbances.
cat > "$tmp/sweep.json" << JSON
{"name": "slurm test", "study": "$repo/studies/metro_day.json",
 "start": "07:00", "end": "07:20", "seed": 11, "repetitions": 3,
 "headway": {"values_s": [150, 300]},
 "disturbances": [{"label": "jitter",
   "departure_jitter_s": {"exponential": {"mean_s": 30}},
   "dwell": [{"stations": ["CTH", "UNI"], "extra_dwell_s": {"normal": {"mean_s": 5, "std_s": 5}}}],
   "primary_delays": {"probability": 0.3, "delay_s": {"lognormal": {"mean_s": 60, "std_s": 30}}}}]}
JSON

log "submitting a 3-task job array and its merge job"
SBATCH_OPTS="--cpus-per-task=1" scripts/slurm/submit.sh "$tmp/sweep.json" "$tmp/out" 3
read -r array merge < "$tmp/out/slurm/jobs"
job_state() { scontrol show job "$1" 2> /dev/null | sed -n 's/.*JobState=\([A-Z_]*\).*/\1/p' | head -n 1; }
final=
for _ in $(seq 600); do
    final=$(job_state "$merge")
    case "$final" in
        COMPLETED | FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY) break ;;
    esac
    sleep 1
done
log "array job $array: $(scontrol show job "$array" 2> /dev/null | grep -o 'JobState=[A-Z]*' | sort | uniq -c | tr -s ' ' | tr '\n' ' ')"
log "merge job $merge: $final"
[ "$final" = COMPLETED ] || exit 1

log "single-machine run of the same sweep"
"$RAILFLOW" sweep "$tmp/sweep.json" --out "$tmp/single" > "$tmp/single.log"
for f in scenarios.csv points.csv summary.json; do
    cmp "$tmp/single/$f" "$tmp/out/$f"
done
ls "$tmp/out/parts" | grep -c '^part-000[0-2]-of-0003.csv$' | grep -qx 3
log "ok: the merged cluster results equal the single-machine results"
echo "1 passed, 0 failed"
