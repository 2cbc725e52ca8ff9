#!/usr/bin/env bash
# Load test of the service: GET /v1/jobs/{id} with wrk with no job running and while a real job
# runs, one keep-alive connection on /healthz (a per-request stall shows there), plus the resident
# memory of the idle server (models loaded) and its peak while the job runs. For each wrk run it
# also counts the API process's context switches per request (voluntary/involuntary): threads
# that wait on each other's locks show there.
# Usage: server/bench/bench_server.sh [DURATION_S] [CONNECTIONS]
#   env PORTRAIT3D_BUILD_DIR (default ./build), PRESET (default fast),
#   MODE=single (default: one `serve` with the embedded store) or MODE=replica (a throwaway
#   PostgreSQL server, an API replica `serve --workers 0` and one `worker` process, all on this
#   machine; the API replica is measured)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
exe=${PORTRAIT3D_BUILD_DIR:-$root/build}/portrait3d
duration=${1:-10}
connections=${2:-16}
preset=${PRESET:-fast}
photos=$root/.deps/test-photos
[ -x "$exe" ] || { echo "bench: $exe not built" >&2; exit 1; }
[ -f "$photos/grace_hopper.jpg" ] || "$root/deploy/install_test_data.sh"
command -v wrk >/dev/null || { echo "bench: wrk missing (deploy/test-packages.txt)" >&2; exit 1; }

mode=${MODE:-single}

work=$(mktemp -d)
server_pid=
worker_pid=
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
  [ -n "$worker_pid" ] && kill "$worker_pid" 2>/dev/null && wait "$worker_pid" 2>/dev/null
  [ -f "$work/postgres.state" ] && "$root/tests/support/postgres_cluster.sh" stop "$work/postgres.state" >/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

source "$root/server/bench/start_server.sh"
rss_kib() { awk -v f="$2" '$1 == f":" {print $2}' "/proc/$1/status"; }
case $mode in
  single)
    start_server "$work/serve.log" --data-dir "$work/data"
    compute_pid=$server_pid
    ;;
  replica)
    "$root/tests/support/postgres_cluster.sh" start "$work/postgres.state" >/dev/null
    store=$(tail -n 1 "$work/postgres.state")
    start_server "$work/serve.log" --data-dir "$work/api" --workers 0 --store "$store"
    "$exe" worker --store "$store" --data-dir "$work/worker" --health-port 0 >"$work/worker.log" 2>&1 &
    worker_pid=$!
    for _ in $(seq 1 600); do
      grep -q 'listening on' "$work/worker.log" && break
      kill -0 "$worker_pid" 2>/dev/null || { cat "$work/worker.log" >&2; exit 1; }
      sleep 0.1
    done
    compute_pid=$worker_pid
    ;;
  *) echo "bench: MODE is single or replica" >&2; exit 2 ;;
esac
idle_rss=$(rss_kib "$compute_pid" VmRSS)

# switches PID: "VOLUNTARY INVOLUNTARY" context switches of all the process's threads so far.
switches() {
  cat /proc/"$1"/task/*/status | awk '/^voluntary_ctxt/ {v += $2} /^nonvoluntary_ctxt/ {n += $2}
    END {print v, n}'
}
# measure OUT URL: wrk (2 threads, $connections connections) on URL into OUT, and the API
# process's context switches per request into OUT.switches.
measure() {
  local v0 n0 v1 n1 requests
  read -r v0 n0 < <(switches "$server_pid")
  wrk -t2 -c"$connections" -d"${duration}s" --latency "$2" >"$1"
  read -r v1 n1 < <(switches "$server_pid")
  requests=$(awk '/requests in/ {print $1}' "$1")
  awk -v v=$((v1 - v0)) -v n=$((n1 - n0)) -v r="$requests" \
    'BEGIN {printf "%.2f/%.2f", v / r, n / r}' >"$1.switches"
}
# wrk_figures FILE: "requests/s: R   p50: A   p99: B   errors: E" of a wrk --latency report,
# then the switches per request when measure() counted them.
wrk_figures() {
  local errors switches=
  errors=$(grep -E 'Non-2xx|Socket errors' "$1" | tr -s ' ' | paste -sd';' - || true)
  [ -f "$1.switches" ] && switches="   switches/request (vol/invol): $(cat "$1.switches")"
  echo "requests/s: $(awk '/Requests\/sec/ {print $2}' "$1")   p50: $(awk '$1 == "50%" {print $2}' "$1")" \
    "  p99: $(awk '$1 == "99%" {print $2}' "$1")   errors: ${errors:-none}$switches"
}
wrk -t1 -c1 -d"${duration}s" --latency "$base/healthz" >"$work/healthz.txt"

id=$(curl -fsS -F "content=@$photos/grace_hopper.jpg" -F "style=@$photos/astronaut.png" \
       -F "params={\"preset\": \"$preset\"};type=application/json" "$base/v1/jobs" |
     grep -o '"id":"[0-9a-f]*"' | cut -d'"' -f4)
job_state() { curl -fsS "$base/v1/jobs/$id" | grep -o '"state":"[a-z]*"' | cut -d'"' -f4; }
for _ in $(seq 1 600); do
  [ "$(job_state)" = running ] && break
  sleep 0.1
done
measure "$work/wrk.txt" "$base/v1/jobs/$id"
state=$(job_state)
peak_rss=$(rss_kib "$compute_pid" VmHWM)

# The same request with nothing computing: cancel the job, wait until it has stopped.
curl -fsS -X DELETE "$base/v1/jobs/$id" >/dev/null || true
for _ in $(seq 1 600); do
  case $(job_state) in succeeded | failed | canceled) break ;; esac
  sleep 0.1
done
measure "$work/wrk-idle.txt" "$base/v1/jobs/$id"

echo "mode $mode; GET /v1/jobs/{id} ($connections connections, ${duration}s each):"
echo "  while a $preset job runs (job $state at the end): $(wrk_figures "$work/wrk.txt")"
echo "  with no job running:                  $(wrk_figures "$work/wrk-idle.txt")"
echo "GET /healthz on one keep-alive connection: $(wrk_figures "$work/healthz.txt")"
echo "process running the job ($mode): idle RSS with models loaded $((idle_rss / 1024)) MiB; peak RSS with one busy worker $((peak_rss / 1024)) MiB"
