#!/usr/bin/env bash
# Runs a command with a throwaway PostgreSQL + PostGIS cluster: `scripts/with-pg.sh CMD...`.
#
# Installs Debian's postgresql and PostGIS when missing (as root, or through sudo), makes a
# cluster with initdb in a temporary directory as an unprivileged OS user (`cdp-pg`, created
# if needed: initdb refuses root), starts it on a free loopback port with password
# (scram-sha-256) authentication over TCP, creates the database `cdp_test` with the postgis
# extension, and runs CMD with
#   CDP_TEST_PG_URL=postgresql://postgres:PASSWORD@127.0.0.1:PORT/cdp_test
# (the superuser; the tests make their own roles and databases from it). The cluster is
# stopped and its directory removed when CMD ends, however it ends. It runs with
# fsync=off (fast tests) unless CDP_PG_FSYNC=on (benchmarks: commits as durable as a
# file's).
set -euo pipefail
cd "$(dirname "$0")/.."

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# The newest installed server's binaries (Debian puts them in /usr/lib/postgresql/N/bin).
pg_bin() {
  ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -n 1
}

pg_share() {
  local bin
  bin="$(pg_bin)"
  "$bin/pg_config" --sharedir 2>/dev/null || echo "/usr/share/postgresql/$(basename "$(dirname "$bin")")"
}

if [ -z "$(pg_bin)" ] || [ ! -x "$(pg_bin)/initdb" ] || [ ! -f "$(pg_share)/extension/postgis.control" ]; then
  echo "with-pg: installing Debian's postgresql and postgis" >&2
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  as_root apt-get install -y -qq postgresql postgresql-postgis >/dev/null
fi
BIN="$(pg_bin)"

# initdb and postgres refuse to run as root: a system user of their own.
RUN=()
if [ "$(id -u)" -eq 0 ]; then
  if ! id cdp-pg >/dev/null 2>&1; then
    useradd --system --no-create-home --shell /usr/sbin/nologin cdp-pg
  fi
  RUN=(runuser -u cdp-pg --)
fi

DIR="$(mktemp -d "${TMPDIR:-/tmp}/cdp-pg.XXXXXX")"
cleanup() {
  if [ -f "$DIR/data/postmaster.pid" ]; then
    "${RUN[@]}" "$BIN/pg_ctl" -D "$DIR/data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  rm -rf "$DIR"
}
trap cleanup EXIT
chmod 700 "$DIR"
[ "${#RUN[@]}" -eq 0 ] || chown cdp-pg "$DIR"

PASSWORD="$(od -An -N12 -tx1 /dev/urandom | tr -d ' \n')"
printf '%s\n' "$PASSWORD" >"$DIR/pw"
[ "${#RUN[@]}" -eq 0 ] || chown cdp-pg "$DIR/pw"
"${RUN[@]}" "$BIN/initdb" -D "$DIR/data" -U postgres --pwfile="$DIR/pw" \
  --auth-local=trust --auth-host=scram-sha-256 -E UTF8 --locale=C.UTF-8 >"$DIR/initdb.log" 2>&1 \
  || { cat "$DIR/initdb.log" >&2; exit 1; }
rm -f "$DIR/pw"

# A free loopback port (the kernel's choice), then the server on it only.
PORT="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
"${RUN[@]}" "$BIN/pg_ctl" -D "$DIR/data" -l "$DIR/server.log" -w -t 60 \
  -o "-c listen_addresses=127.0.0.1 -p $PORT -k $DIR -c fsync=${CDP_PG_FSYNC:-off} -c max_connections=200" start >/dev/null \
  || { cat "$DIR/server.log" >&2; exit 1; }

psql_admin() {
  "${RUN[@]}" "$BIN/psql" -X -q -v ON_ERROR_STOP=1 -h "$DIR" -p "$PORT" -U postgres "$@"
}
psql_admin -d postgres -c "CREATE DATABASE cdp_test"
psql_admin -d cdp_test -c "CREATE EXTENSION postgis"

export CDP_TEST_PG_URL="postgresql://postgres:$PASSWORD@127.0.0.1:$PORT/cdp_test"
echo "with-pg: PostgreSQL $("$BIN/postgres" --version | awk '{print $3}') with PostGIS on 127.0.0.1:$PORT" >&2
"$@"
