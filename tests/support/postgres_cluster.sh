#!/usr/bin/env bash
# A throwaway PostgreSQL server for the test suite (ctest fixture "postgres"): Debian's
# postgresql-15 binaries, a cluster in a temporary folder, reachable only through a Unix socket
# in that folder (no TCP port to collide with), run as an unprivileged user (`nobody` when the
# suite runs as root, since postgres refuses root).
#   postgres_cluster.sh start STATE_FILE   starts it; STATE_FILE gets the folder and the URL
#   postgres_cluster.sh stop STATE_FILE    stops it and removes the folder
set -euo pipefail
action=${1:?start or stop}
state=${2:?state file}

bin=
for candidate in /usr/lib/postgresql/*/bin; do bin=$candidate; done  # the newest, in glob order
[ -x "${bin:-/nonexistent}/pg_ctl" ] || { echo "postgres_cluster: no PostgreSQL server (deploy/test-packages.txt)" >&2; exit 1; }
as_owner=()
[ "$(id -u)" = 0 ] && as_owner=(setpriv --reuid=nobody --regid=nogroup --clear-groups --)

case $action in
  start)
    if [ -f "$state" ]; then "$0" stop "$state"; fi
    dir=$(mktemp -d /tmp/p3d-postgres.XXXXXX)
    chmod 755 "$dir"
    [ "$(id -u)" = 0 ] && chown nobody:nogroup "$dir"
    "${as_owner[@]}" "$bin/initdb" -D "$dir/data" -U p3d --auth=trust -E UTF8 --no-sync \
      >"$dir/initdb.log" 2>&1 || { cat "$dir/initdb.log" >&2; exit 1; }
    # fsync off: the cluster dies with the test run anyway. max_connections: a few dozen
    # processes of the tests each hold a small pool.
    "${as_owner[@]}" "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 \
      -o "-c listen_addresses='' -c unix_socket_directories='$dir' -c fsync=off -c max_connections=300 -c shared_buffers=64MB" \
      start >/dev/null || { cat "$dir/server.log" >&2; exit 1; }
    printf '%s\n%s\n' "$dir" "postgresql:///postgres?host=$dir&user=p3d" >"$state"
    echo "postgres_cluster: $("$bin/postgres" --version) at $dir"
    ;;
  stop)
    [ -f "$state" ] || exit 0
    dir=$(head -n 1 "$state")
    if [ -d "$dir/data" ]; then
      "${as_owner[@]}" "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null 2>&1 || true
    fi
    rm -rf "$dir" "$state"
    echo "postgres_cluster: stopped"
    ;;
  *) echo "usage: $0 start|stop STATE_FILE" >&2; exit 2 ;;
esac
