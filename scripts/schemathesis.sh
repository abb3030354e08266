#!/usr/bin/env bash
# Property-based API testing from the spec: schemathesis generates requests from api/openapi.yaml
# (valid and invalid ones) against a live `demcal serve` and checks every answer — no 5xx, no
# request slower than --max-response-time (a hang), status codes, content types, headers and
# bodies as the spec says. The server must still answer /health at the end.
#
#   scripts/schemathesis.sh [SECONDS]      # default 120; .ci/run uses 120, docs/testing.md: 1200 for a long run
#
# schemathesis is installed from PyPI into target/schemathesis-venv on first use. The server runs
# from target/release/demcal (built if missing) with a fresh database and small limits, so that
# the jobs schemathesis manages to get accepted cost almost nothing; extra arguments after SECONDS
# go to `schemathesis run` (e.g. --seed 7, --include-path /api/v1/jobs).
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_BUDGET=${1:-120}
shift || true
VENV=${SCHEMATHESIS_VENV:-target/schemathesis-venv}
if [ ! -x "$VENV/bin/schemathesis" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --quiet 'schemathesis>=4.3,<5'
fi
"$VENV/bin/schemathesis" --version
BIN=target/release/demcal
[ -x "$BIN" ] || cargo build --release
DIR=$(mktemp -d)
PORT=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
cat > "$DIR/limits.toml" <<'TOML'
[limits]
max_particles = 2000
max_simulated_s = 2.0
max_campaign_runs = 40
max_body_bytes = 65536
TOML
# An admin token from the start, so that a token schemathesis creates (POST /tokens) does not lock
# the run out of the API; the run sends it with every request.
TOKEN=$("$BIN" token create --role admin --name schemathesis --db "$DIR/st.db")
"$BIN" serve --bind "127.0.0.1:$PORT" --db "$DIR/st.db" --config "$DIR/limits.toml" --workers 1 \
    > "$DIR/server.log" 2>&1 &
PID=$!
cleanup() {
    kill "$PID" 2>/dev/null || true
    wait "$PID" 2>/dev/null || true
    rm -rf "$DIR"
}
trap cleanup EXIT
for _ in $(seq 100); do
    curl -sf "http://127.0.0.1:$PORT/health" >/dev/null && break
    sleep 0.1
done
status=0
timeout $((SECONDS_BUDGET + 120)) "$VENV/bin/schemathesis" --config-file api/schemathesis.toml \
    run api/openapi.yaml -H "Authorization: Bearer $TOKEN" \
    --url "http://127.0.0.1:$PORT" --max-time "$SECONDS_BUDGET" \
    --request-timeout 20 --max-response-time 10 --workers 2 --seed "${SCHEMATHESIS_SEED:-1}" \
    --warnings off --no-color "$@" 2>&1 | tee "$DIR/st.out" || status=$?
if ! kill -0 "$PID" 2>/dev/null; then
    echo "schemathesis: the server process died" >&2
    tail -50 "$DIR/server.log" >&2
    exit 1
fi
if ! curl -sf "http://127.0.0.1:$PORT/health" >/dev/null; then
    echo "schemathesis: the server no longer answers /health" >&2
    exit 1
fi
if grep -q "panicked" "$DIR/server.log"; then
    echo "schemathesis: a handler or worker panicked (caught, but it is a bug):" >&2
    grep -m5 -A3 "panicked" "$DIR/server.log" >&2
    status=1
fi
# One plain closing line over the generated test cases (failures: schemathesis' unique ones).
cases=$(grep -Eo '[0-9]+ generated' "$DIR/st.out" | tail -1 | grep -Eo '[0-9]+' || echo 0)
failed=$(grep -Eo 'found [0-9]+ unique' "$DIR/st.out" | tail -1 | grep -Eo '[0-9]+' || echo 0)
if [ "$status" -ne 0 ] && [ "$failed" -eq 0 ]; then failed=1; fi
echo "schemathesis: $((cases - failed)) passed, $failed failed"
exit "$status"
