#!/usr/bin/env bash
# Slurm pilots for real, on this one machine: configure a one-node Slurm cluster (Debian's
# slurmctld, slurmd and munge), start `demcal serve --no-local-workers` on a fresh PostgreSQL
# database, submit a small campaign, submit `demcal slurm-script` pilots with sbatch, watch them
# drain it (squeue, scontrol), then run the same campaign on a local SQLite server and check that
# every design run's result is identical.
#
# Usage: scripts/slurm_pilots.sh [PILOTS]   (default 2; needs root, curl, jq, psql, and
# target/release/demcal — `cargo build --release`). Environment: DEMCAL_PG_ADMIN (default
# postgres://postgres@127.0.0.1:5432/test), SLURM_PILOT_IDLE_S (default 10), KEEP_SLURM=1 to leave
# the Slurm daemons running at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
PILOTS=${1:-2}
ADMIN=${DEMCAL_PG_ADMIN:-postgres://postgres@127.0.0.1:5432/test}
IDLE=${SLURM_PILOT_IDLE_S:-10}
DEMCAL=$PWD/target/release/demcal
[ -x "$DEMCAL" ] || { echo "build first: cargo build --release" >&2; exit 2; }
for tool in slurmctld slurmd munged sbatch squeue scontrol curl jq psql; do
    command -v "$tool" >/dev/null || { echo "missing $tool (apt-get install slurm-wlm munge curl jq postgresql-client)" >&2; exit 2; }
done
WORK=$(mktemp -d /tmp/demcal-slurm.XXXXXX)
echo "work directory: $WORK"
say() { printf '[%s] %s\n' "$(date -u +%H:%M:%S)" "$*"; }

# --- a one-node cluster -------------------------------------------------------------------------
NODE=$(hostname -s)
CPUS=$(nproc)
MEM=$(awk '/MemTotal/ {printf "%d", $2 / 1024 * 0.8}' /proc/meminfo)
mkdir -p /etc/slurm /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
if [ ! -s /etc/munge/munge.key ]; then mungekey --create --force; fi
chown -R munge:munge /etc/munge /run/munge /var/lib/munge /var/log/munge 2>/dev/null || true
chmod 0700 /etc/munge; chmod 0400 /etc/munge/munge.key
if ! pgrep -x munged >/dev/null; then runuser -u munge -- /usr/sbin/munged; fi
cat > /etc/slurm/slurm.conf <<CONF
# Written by demcal scripts/slurm_pilots.sh: one node, no accounting, no cgroups.
ClusterName=demcal
SlurmctldHost=$NODE
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/filetxt
JobCompLoc=/var/log/slurm/jobcomp.log
ReturnToService=2
MinJobAge=600
NodeName=$NODE CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=demcal Nodes=$NODE Default=YES MaxTime=INFINITE State=UP
CONF
# Daemons an earlier run of this script started (by their pid files) are restarted on this config.
for pidfile in /run/slurmctld.pid /run/slurmd.pid; do
    if [ -s "$pidfile" ]; then kill "$(cat "$pidfile")" 2>/dev/null || true; fi
done
sleep 1
/usr/sbin/slurmctld -c
/usr/sbin/slurmd -c
for _ in $(seq 60); do
    if sinfo -h -o '%T' 2>/dev/null | grep -qE 'idle|mixed|alloc'; then break; fi
    sleep 1
done
say "cluster up: $(sinfo -h -o '%P %D nodes %C cpus(A/I/O/T) %T')"

# --- the shared database and the API server ----------------------------------------------------
DBNAME=demcal_slurm_$(date +%s)
psql "$ADMIN" -qc "CREATE DATABASE $DBNAME"
DB=${ADMIN%/*}/$DBNAME
cat > "$WORK/fleet.toml" <<CONF
[server]
campaign_poll_ms = 200
[queue]
heartbeat_ms = 200
lease_ms = 10000
poll_ms = 500
CONF
PORT=18181
"$DEMCAL" serve --no-local-workers --bind 127.0.0.1:$PORT --db "$DB" --config "$WORK/fleet.toml" \
    2> "$WORK/serve.log" &
SERVE=$!
LOCAL_SERVE=
cleanup() {
    kill "$SERVE" 2>/dev/null || true
    [ -n "$LOCAL_SERVE" ] && kill "$LOCAL_SERVE" 2>/dev/null || true
    psql "$ADMIN" -qc "DROP DATABASE IF EXISTS $DBNAME WITH (FORCE)" || true
    if [ -z "${KEEP_SLURM:-}" ]; then
        for pidfile in /run/slurmctld.pid /run/slurmd.pid; do
            if [ -s "$pidfile" ]; then kill "$(cat "$pidfile")" 2>/dev/null || true; fi
        done
    fi
}
trap cleanup EXIT
until curl -sf http://127.0.0.1:$PORT/health >/dev/null; do sleep 0.2; done

PLAN=$(jq -n '{
  name: "slurm-pilots",
  template: {experiment: "scene", seed: 3, duration_s: 0.4, gravity_m_s2: [0, 0, -9.81], time_step_fraction: 0.2,
    materials: {soil: {density_kg_m3: 2600, shear_modulus_pa: 1e7, poisson: 0.3}},
    interactions: [{pair: ["soil", "soil"], restitution: 0.4, static_friction: 0.5, rolling_friction: 0.1}],
    generators: [{material: "soil", count: 30,
      region: {shape: "cylinder", center_m: [0, 0, 0.02], radius_m: 0.01, height_m: 0.02},
      radius: {distribution: "uniform", min_m: 0.0015, max_m: 0.002}}],
    walls: [{shape: "plane", material: "soil", point_m: [0, 0, 0], normal: [0, 0, 1]},
            {shape: "cylinder", material: "soil", center_m: [0, 0, 0], axis: [0, 0, 1], radius_m: 0.012, height_m: 0.05}]},
  factors: [{name: "restitution", path: "/interactions/0/restitution"},
            {name: "static_friction", path: "/interactions/0/static_friction"},
            {name: "rolling_friction", path: "/interactions/0/rolling_friction"}],
  responses: [{name: "kinetic_energy_j", target: 1e-6}],
  steepest: {start: [0.3, 0.3, 0.05], step: [0.1, 0.1, 0.02], points: 4},
  box_behnken: {centre_points: 3},
  verification: {replicates: 2},
  seed: 5}')
CREATED=$(curl -sf -X POST http://127.0.0.1:$PORT/api/v1/campaigns -H 'Content-Type: application/json' -d "$PLAN")
CID=$(jq -r .id <<<"$CREATED")
say "campaign $CID submitted ($(jq .runs_planned <<<"$CREATED") runs planned); nothing runs until pilots start"

# --- the pilots ---------------------------------------------------------------------------------
"$DEMCAL" slurm-script --db "$DB" --pilots "$PILOTS" --threads 1 --exit-when-idle "$IDLE" \
    --time 00:30:00 --output "$WORK/pilot-%A_%a.out" --config "$WORK/fleet.toml" -o "$WORK/pilots.sbatch"
echo "----- $WORK/pilots.sbatch"; cat "$WORK/pilots.sbatch"; echo "-----"
T0=$(date +%s)
JOBID=$(sbatch --parsable "$WORK/pilots.sbatch")
say "sbatch: array job $JOBID"
while :; do
    C=$(curl -sf http://127.0.0.1:$PORT/api/v1/campaigns/$CID || echo '{}')
    Q=$(squeue -h -j "$JOBID" -o '%i:%T' 2>/dev/null | tr '\n' ' ')
    say "campaign $(jq -r '.status + " " + .stage' <<<"$C"); jobs $(curl -sf "http://127.0.0.1:$PORT/api/v1/jobs?campaign_id=$CID&limit=500" | jq -r '[.items[].status] | group_by(.) | map("\(.[0]) \(length)") | join(", ")'); squeue: ${Q:-empty}"
    if [ -z "$Q" ] && [ "$(jq -r .status <<<"$C")" != running ]; then break; fi
    [ $(( $(date +%s) - T0 )) -lt 900 ] || { echo "timed out" >&2; exit 1; }
    sleep 3
done
say "pilots drained the campaign in $(( $(date +%s) - T0 )) s (idle exit after ${IDLE} s included)"
for t in $(seq 0 $((PILOTS - 1))); do
    echo "scontrol: $(scontrol show job -o "${JOBID}_$t" 2>/dev/null |
        grep -oE ' (ArrayJobId|ArrayTaskId|JobState|ExitCode|RunTime|NodeList)=[^ ]+' | tr -d '\n')"
done
FINAL=$(curl -sf http://127.0.0.1:$PORT/api/v1/campaigns/$CID)
[ "$(jq -r .status <<<"$FINAL")" = succeeded ] || { echo "campaign did not succeed: $(jq .error <<<"$FINAL")" >&2; exit 1; }
OWNERS=$(psql "$DB" -Atc "SELECT split_part(lease_owner, '-', 1), count(*), max(attempt) FROM jobs GROUP BY 1 ORDER BY 1")
say "runs per pilot (worker instance, jobs, max attempt): $(echo $OWNERS)"

# --- the same campaign on a local SQLite server -------------------------------------------------
LPORT=18182
"$DEMCAL" serve --workers 2 --bind 127.0.0.1:$LPORT --db "$WORK/local.db" --config "$WORK/fleet.toml" 2> "$WORK/local.log" &
LOCAL_SERVE=$!
until curl -sf http://127.0.0.1:$LPORT/health >/dev/null; do sleep 0.2; done
LID=$(curl -sf -X POST http://127.0.0.1:$LPORT/api/v1/campaigns -H 'Content-Type: application/json' -d "$PLAN" | jq -r .id)
until curl -sf http://127.0.0.1:$LPORT/api/v1/campaigns/$LID | jq -e '.status != "running"' >/dev/null; do sleep 1; done
results() {  # port campaign -> "stage order result" lines
    curl -sf "http://127.0.0.1:$1/api/v1/campaigns/$2" | jq -r '.runs[] | "\(.stage) \(.run_order) \(.job_id)"' |
    while read -r stage order job; do
        echo "$stage $order $(curl -sf "http://127.0.0.1:$1/api/v1/jobs/$job/result" | jq -cS 'del(.wall_time_s)')"
    done | sort
}
results $PORT "$CID" > "$WORK/slurm_results.txt"
results $LPORT "$LID" > "$WORK/local_results.txt"
N=$(wc -l < "$WORK/slurm_results.txt")
if cmp -s "$WORK/slurm_results.txt" "$WORK/local_results.txt"; then
    say "RESULT: all $N design runs identical between the Slurm pilots (PostgreSQL) and the local SQLite server"
else
    diff "$WORK/slurm_results.txt" "$WORK/local_results.txt" | head -20
    say "RESULT: results differ"; exit 1
fi
jq -c '{status, stage, fits: (.fits | map_values(.r2? // .))}' <<<"$FINAL" | cut -c1-300
