#!/usr/bin/env bash
# A private PostgreSQL for the tests where the machine runs none: `scripts/pg_local.sh start`
# initialises a cluster in target/pg (trust auth, loopback only, port ${DEMCAL_PG_PORT:-55432}),
# starts it and creates the database `test`; `scripts/pg_local.sh stop` stops it. Installs
# Debian's postgresql package first if no initdb is found. Prints the URL for DEMCAL_TEST_PG.
set -euo pipefail
cd "$(dirname "$0")/.."
PORT=${DEMCAL_PG_PORT:-55432}
DIR=$PWD/target/pg
BIN=$(dirname "$(command -v initdb 2>/dev/null || ls /usr/lib/postgresql/*/bin/initdb 2>/dev/null | sort -V | tail -1 || true)")
if [ ! -x "$BIN/initdb" ]; then
    echo "no initdb: installing Debian's postgresql" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y postgresql >&2
    BIN=$(dirname "$(ls /usr/lib/postgresql/*/bin/initdb | sort -V | tail -1)")
fi
PSQL=$(command -v psql 2>/dev/null || echo "$BIN/psql")
as_pg() {  # the server refuses to run as root
    if [ "$(id -u)" = 0 ]; then runuser -u postgres -- "$@"; else "$@"; fi
}
case "${1:-start}" in
start)
    if [ ! -s "$DIR/data/PG_VERSION" ]; then
        mkdir -p "$DIR/data"
        [ "$(id -u)" = 0 ] && chown -R postgres:postgres "$DIR"
        as_pg "$BIN/initdb" -D "$DIR/data" -U postgres --auth=trust -E UTF8 >&2
    fi
    if ! as_pg "$BIN/pg_ctl" -D "$DIR/data" status >/dev/null 2>&1; then
        as_pg "$BIN/pg_ctl" -D "$DIR/data" -l "$DIR/pg.log" -w \
            -o "-p $PORT -k $DIR -c listen_addresses=127.0.0.1" start >&2
    fi
    as_pg "$PSQL" -h 127.0.0.1 -p "$PORT" -U postgres -d postgres -Atqc \
        "SELECT 1 FROM pg_database WHERE datname = 'test'" | grep -q 1 ||
        as_pg "$PSQL" -h 127.0.0.1 -p "$PORT" -U postgres -d postgres -qc "CREATE DATABASE test"
    echo "postgres://postgres@127.0.0.1:$PORT/test"
    ;;
stop)
    as_pg "$BIN/pg_ctl" -D "$DIR/data" -m fast -w stop >&2
    ;;
*)
    echo "usage: $0 start|stop" >&2; exit 2
    ;;
esac
