# shellcheck shell=bash disable=SC2154,SC2034
# Sourced by the benchmarks of this folder (not run). The caller sets `exe` and reads what it sets.
# start_process LOG ARGS...: starts `$exe ARGS...` in the background with its output in LOG; sets
# server_pid and port (of the log's "listening on" line) once it listens, or exits with the log
# when the process dies first.
start_process() {
  local log=$1
  shift
  "$exe" "$@" >"$log" 2>&1 &
  server_pid=$!
  port=
  for _ in $(seq 1 600); do
    port=$(grep -o 'listening on http://127.0.0.1:[0-9]*' "$log" | grep -o '[0-9]*$' || true)
    [ -n "$port" ] && break
    kill -0 "$server_pid" 2>/dev/null || { cat "$log" >&2; exit 1; }
    sleep 0.1
  done
  [ -n "$port" ] || { echo "$(basename "$0"): $1 did not start" >&2; exit 1; }
}
# start_server LOG SERVE_ARGS...: `serve --port 0 SERVE_ARGS...` as above; also sets base
# (http://127.0.0.1:PORT).
start_server() {
  local log=$1
  shift
  start_process "$log" serve --port 0 "$@"
  base=http://127.0.0.1:$port
}
