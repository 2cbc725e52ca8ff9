# shellcheck shell=bash disable=SC2154,SC2034
# Sourced by the benchmarks of this folder (not run). The caller sets `exe` and reads what it sets.
# start_server LOG SERVE_ARGS...: starts `$exe serve --port 0 SERVE_ARGS...` in the background
# with its output in LOG; sets server_pid, port and base (http://127.0.0.1:PORT) once the log
# names the port, or exits with the log when the server dies first.
start_server() {
  local log=$1
  shift
  "$exe" serve --port 0 "$@" >"$log" 2>&1 &
  server_pid=$!
  port=
  for _ in $(seq 1 600); do
    port=$(grep -o 'listening on http://127.0.0.1:[0-9]*' "$log" | grep -o '[0-9]*$' || true)
    [ -n "$port" ] && break
    kill -0 "$server_pid" 2>/dev/null || { cat "$log" >&2; exit 1; }
    sleep 0.1
  done
  [ -n "$port" ] || { echo "$(basename "$0"): server did not start" >&2; exit 1; }
  base=http://127.0.0.1:$port
}
