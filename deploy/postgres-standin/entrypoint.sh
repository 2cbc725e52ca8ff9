#!/bin/bash
# Entrypoint of the postgres:15 stand-in (Containerfile beside it): on the first start, an empty
# PGDATA gets a cluster whose superuser is POSTGRES_USER (default postgres) with password
# POSTGRES_PASSWORD, and the database POSTGRES_DB (default: the user's name); then the server
# runs in the foreground as user postgres.
set -euo pipefail

if [ "$(id -u)" = 0 ]; then
  # A fresh named volume is root's: hand it to postgres, then run this script again as postgres.
  mkdir -p "$PGDATA"
  chown postgres:postgres "$PGDATA"
  chmod 700 "$PGDATA"
  exec setpriv --reuid=postgres --regid=postgres --init-groups "$0" "$@"
fi

user=${POSTGRES_USER:-postgres}
db=${POSTGRES_DB:-$user}
if [ ! -s "$PGDATA/PG_VERSION" ]; then
  # As the official image: no password is an error, not a cluster open to everyone.
  if [ -z "${POSTGRES_PASSWORD:-}" ]; then
    echo "postgres-entrypoint: POSTGRES_PASSWORD is not set" >&2
    exit 1
  fi
  initdb -D "$PGDATA" -U "$user" --pwfile=<(printf '%s\n' "$POSTGRES_PASSWORD") -E UTF8 \
    --auth-local=trust --auth-host=scram-sha-256 >/dev/null
  echo "host all all all scram-sha-256" >>"$PGDATA/pg_hba.conf"
  if [ "$db" != postgres ]; then
    # While the database is made the server listens on a private socket only, so that neither
    # a client nor pg_isready (the health check) takes the half-made server for the real one.
    init_socket=$(mktemp -d)
    pg_ctl -D "$PGDATA" -o "-c listen_addresses='' -c unix_socket_directories=$init_socket" -w start >/dev/null
    createdb -h "$init_socket" -U "$user" "$db"
    pg_ctl -D "$PGDATA" -m fast -w stop >/dev/null
    rmdir "$init_socket"
  fi
  echo "postgres-entrypoint: made the cluster in $PGDATA (user $user, database $db)"
fi

if [ "${1:-}" = postgres ]; then
  shift
  exec postgres -D "$PGDATA" -c listen_addresses='*' "$@"
fi
exec "$@"
