#!/usr/bin/env bash
# Smoke test of the demcal container image, run the way the README and the Dockerfile say:
# a token created into the volume, the server started on it, health/metrics/auth checked, a small
# repose job submitted, polled to `succeeded` and its result fetched, the process uid, the SQLite
# files on the volume, the image's HEALTHCHECK, a restart (the job must still be stored, with the
# same result) and a graceful stop (SIGTERM).
#
#   scripts/docker_smoke.sh [IMAGE] [ENGINE]        # defaults: demcal docker
#   ENGINE=podman PORT=18080 scripts/docker_smoke.sh demcal
#
# Needs: a container engine (docker or podman), curl, jq. Uses its own volume and container
# (demcal-smoke-<pid>) and removes both at the end unless KEEP=1. Exit status 0 only if every
# check passed; each check prints `ok` or `FAIL` with what it saw.
set -u

IMAGE=${1:-${IMAGE:-demcal}}
ENGINE=${2:-${ENGINE:-docker}}
PORT=${PORT:-18080}
NAME=${NAME:-demcal-smoke-$$}
VOLUME=${VOLUME:-$NAME}
JOB_TIMEOUT_S=${JOB_TIMEOUT_S:-600}
BASE="http://127.0.0.1:${PORT}"

for tool in "$ENGINE" curl jq; do
    command -v "$tool" >/dev/null || { echo "missing tool: $tool" >&2; exit 2; }
done

failures=0
ok() { echo "ok    $*"; }
fail() { echo "FAIL  $*"; failures=$((failures + 1)); }
check() { # check DESCRIPTION COMMAND...: ok if the command succeeds
    local what=$1; shift
    if "$@"; then ok "$what"; else fail "$what"; fi
}
cleanup() {
    if [ "${KEEP:-0}" != 1 ]; then
        "$ENGINE" rm -f "$NAME" "$NAME-notoken" >/dev/null 2>&1
        "$ENGINE" volume rm -f "$VOLUME" "$VOLUME-notoken" >/dev/null 2>&1
    fi
}
trap cleanup EXIT

wait_health() { # wait up to $1 s for GET /health = 200
    local deadline=$(( $(date +%s) + $1 ))
    while [ "$(date +%s)" -lt "$deadline" ]; do
        curl -fsS "$BASE/health" >/dev/null 2>&1 && return 0
        sleep 0.5
    done
    return 1
}

echo "image $IMAGE, engine $ENGINE ($("$ENGINE" --version 2>/dev/null | head -1)), port $PORT"
size=$("$ENGINE" image inspect --format '{{.Size}}' "$IMAGE" 2>/dev/null) \
    || { echo "no image $IMAGE" >&2; exit 2; }
echo "image size: $size bytes ($(( size / 1000000 )) MB)"
user=$("$ENGINE" image inspect --format '{{.Config.User}}' "$IMAGE")
check "image USER is demcal:demcal (got '$user')" test "$user" = "demcal:demcal"

# 0. Without a token on its volume the server must refuse to listen on 0.0.0.0.
out=$(timeout 60 "$ENGINE" run --rm --name "$NAME-notoken" -v "$VOLUME-notoken:/var/lib/demcal" "$IMAGE" 2>&1)
rc=$?
check "without a token the server refuses to serve 0.0.0.0 (exit $rc)" \
    bash -c '[ "$1" != 0 ] && [ "$1" != 124 ] && grep -q "refusing to serve" <<<"$2"' _ "$rc" "$out"

check "configs and api/openapi.yaml shipped under /opt/demcal" "$ENGINE" run --rm --entrypoint ls "$IMAGE" \
    /opt/demcal/configs/campaign_demo.toml /opt/demcal/configs/repose_tiny.toml /opt/demcal/api/openapi.yaml

# 1. A token, created into the volume's database (the container binds 0.0.0.0, which needs one).
TOKEN=$("$ENGINE" run --rm -v "$VOLUME:/var/lib/demcal" "$IMAGE" token create --role admin --name smoke)
check "token create printed a dmc_ token" grep -Eq '^dmc_[0-9A-Za-z_-]+$' <<<"$TOKEN"
AUTH="Authorization: Bearer $TOKEN"

# 2. The server, as the README runs it.
t0=$(date +%s.%N)
"$ENGINE" run -d --name "$NAME" -p "127.0.0.1:${PORT}:8080" -v "$VOLUME:/var/lib/demcal" "$IMAGE" >/dev/null \
    || { echo "could not start the container" >&2; exit 1; }
if wait_health 60; then
    ok "GET /health 200 after $(printf '%.1f' "$(echo "$(date +%s.%N) - $t0" | bc)") s"
else
    fail "GET /health within 60 s"; "$ENGINE" logs "$NAME" | tail -20; exit 1
fi
health=$(curl -fsS "$BASE/health")
echo "      /health: $health"
check "/health status is ok" test "$(jq -r .status <<<"$health")" = ok
metrics=$(curl -fsS -H "Authorization: Bearer $TOKEN" "$BASE/metrics")   # a read token once tokens are on
check "/metrics has demcal_workers and demcal_queue_depth" \
    bash -c 'grep -q "^demcal_workers " <<<"$1" && grep -q "^demcal_queue_depth " <<<"$1"' _ "$metrics"
code=$(curl -s -o /dev/null -w '%{http_code}' "$BASE/api/v1/jobs")
check "GET /api/v1/jobs without a token is 401 (got $code)" test "$code" = 401
code=$(curl -s -o /dev/null -w '%{http_code}' -H 'Authorization: Bearer dmc_wrong' "$BASE/api/v1/jobs")
check "GET /api/v1/jobs with an unknown token is 401 (got $code)" test "$code" = 401

# 3. A small repose job (the README's example: ~290 grains, lifted cylinder, a few s of CPU).
spec='{"kind": "repose", "spec": {"method": "cylinder", "sample_mass_g": 50, "scaling_factor": 1,
       "seed": 7, "soil": {"radius_m": 0.0025}, "cylinder": {"diameter_mm": 50}}}'
sub=$(curl -sS -X POST "$BASE/api/v1/jobs" -H "$AUTH" -H 'Content-Type: application/json' -d "$spec")
JOB=$(jq -r '.id // empty' <<<"$sub")
check "POST /api/v1/jobs returned a job id ($JOB)" test -n "$JOB"
t0=$(date +%s)
status=queued
while [ $(( $(date +%s) - t0 )) -lt "$JOB_TIMEOUT_S" ]; do
    status=$(curl -fsS -H "$AUTH" "$BASE/api/v1/jobs/$JOB" | jq -r .status)
    case $status in succeeded|failed|cancelled) break ;; esac
    sleep 1
done
check "job $JOB succeeded (status $status after $(( $(date +%s) - t0 )) s)" test "$status" = succeeded
result=$(curl -fsS -H "$AUTH" "$BASE/api/v1/jobs/$JOB/result")
angle=$(jq -r '.angle_deg // empty' <<<"$result")
echo "      result: angle_deg $angle, seed $(jq -r '.provenance.seed // .seed // empty' <<<"$result")"
check "result angle_deg is a number in (0, 90) (got '$angle')" \
    jq -e '(.angle_deg | type == "number") and .angle_deg > 0 and .angle_deg < 90' <<<"$result" >/dev/null
result_sum=$(jq -S . <<<"$result" | sha256sum | cut -c1-16)
code=$(curl -s -o /dev/null -w '%{http_code}' -H "$AUTH" "$BASE/api/v1/jobs/$JOB/plot.svg")
check "GET plot.svg 200 (got $code)" test "$code" = 200

# 4. Non-root, and the database on the volume.
ids=$("$ENGINE" exec "$NAME" id)
echo "      id: $ids"
check "server runs as uid 10001, gid 10001" grep -q '^uid=10001(demcal) gid=10001(demcal)' <<<"$ids"
pid1=$("$ENGINE" exec "$NAME" sh -c 'tr "\0" " " < /proc/1/cmdline')
check "PID 1 is demcal serve (got '$pid1')" grep -q '^demcal serve' <<<"$pid1"
files=$("$ENGINE" exec "$NAME" sh -c 'ls -ln /var/lib/demcal')
echo "$files" | sed 's/^/      /'
check "demcal.db on the volume, owned by 10001" \
    bash -c 'grep -Eq "^-.* 10001 +10001 .* demcal\.db$" <<<"$1"' _ "$files"
check "WAL files demcal.db-wal and demcal.db-shm present" \
    bash -c 'grep -q "demcal\.db-wal$" <<<"$1" && grep -q "demcal\.db-shm$" <<<"$1"' _ "$files"
mounts=$("$ENGINE" inspect --format '{{range .Mounts}}{{.Name}}:{{.Destination}} {{end}}' "$NAME")
check "volume $VOLUME is mounted at /var/lib/demcal (got '$mounts')" grep -q "$VOLUME:/var/lib/demcal" <<<"$mounts"

# 5. The image's HEALTHCHECK (its command run in the container, then the engine's own verdict).
hc=$("$ENGINE" image inspect --format '{{json .Config.Healthcheck}}' "$IMAGE")
echo "      healthcheck: $hc"
check "HEALTHCHECK command succeeds inside the container" \
    "$ENGINE" exec "$NAME" sh -c 'curl -fsS http://127.0.0.1:8080/health >/dev/null'
if [ "$ENGINE" = podman ]; then
    check "podman healthcheck run: healthy" "$ENGINE" healthcheck run "$NAME"
else
    hs=starting; deadline=$(( $(date +%s) + 90 ))
    while [ "$(date +%s)" -lt "$deadline" ]; do
        hs=$("$ENGINE" inspect --format '{{.State.Health.Status}}' "$NAME")
        [ "$hs" = starting ] || break; sleep 2
    done
    check "engine health status is healthy (got $hs)" test "$hs" = healthy
fi

# 6. Restart: the job and its result survive on the volume.
"$ENGINE" restart "$NAME" >/dev/null
if wait_health 60; then ok "healthy again after restart"; else fail "GET /health after restart"; fi
after=$(curl -fsS -H "$AUTH" "$BASE/api/v1/jobs/$JOB")
check "after restart job $JOB is still succeeded (got $(jq -r .status <<<"$after"))" \
    test "$(jq -r .status <<<"$after")" = succeeded
result2_sum=$(curl -fsS -H "$AUTH" "$BASE/api/v1/jobs/$JOB/result" | jq -S . | sha256sum | cut -c1-16)
check "after restart the stored result is byte-identical (sha256 $result_sum)" test "$result_sum" = "$result2_sum"
check "the token from the volume still authenticates after restart" \
    test "$(curl -s -o /dev/null -w '%{http_code}' -H "$AUTH" "$BASE/api/v1/jobs")" = 200

# 7. Graceful stop: SIGTERM to PID 1, exit 0 well before the engine's 10 s kill.
t0=$(date +%s.%N)
"$ENGINE" stop -t 10 "$NAME" >/dev/null
dt=$(echo "$(date +%s.%N) - $t0" | bc)
rc=$("$ENGINE" inspect --format '{{.State.ExitCode}}' "$NAME")
check "stop: exit code 0 after $(printf '%.1f' "$dt") s (got $rc)" \
    bash -c '[ "$1" = 0 ] && [ "$(echo "$2 < 9" | bc)" = 1 ]' _ "$rc" "$dt"

echo
if [ "$failures" = 0 ]; then echo "all checks passed"; else echo "$failures check(s) FAILED"; fi
[ "$failures" = 0 ]
