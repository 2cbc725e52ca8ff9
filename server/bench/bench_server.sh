#!/usr/bin/env bash
# Load test of the service: GET /v1/jobs/{id} with wrk while a real job runs, plus the resident
# memory of the idle server (models loaded) and its peak while the job runs.
# Usage: server/bench/bench_server.sh [DURATION_S] [CONNECTIONS]
#   env PORTRAIT3D_BUILD_DIR (default ./build), PRESET (default fast)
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

work=$(mktemp -d)
server_pid=
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

source "$root/server/bench/start_server.sh"
start_server "$work/serve.log" --data-dir "$work/data"
rss_kib() { awk -v f="$2" '$1 == f":" {print $2}' "/proc/$1/status"; }
idle_rss=$(rss_kib "$server_pid" VmRSS)

id=$(curl -fsS -F "content=@$photos/grace_hopper.jpg" -F "style=@$photos/astronaut.png" \
       -F "params={\"preset\": \"$preset\"};type=application/json" "$base/v1/jobs" |
     grep -o '"id":"[0-9a-f]*"' | cut -d'"' -f4)
for _ in $(seq 1 600); do
  curl -fsS "$base/v1/jobs/$id" | grep -q '"state":"running"' && break
  sleep 0.1
done

wrk -t2 -c"$connections" -d"${duration}s" --latency "$base/v1/jobs/$id" >"$work/wrk.txt"
state=$(curl -fsS "$base/v1/jobs/$id" | grep -o '"state":"[a-z]*"' | cut -d'"' -f4)
peak_rss=$(rss_kib "$server_pid" VmHWM)
requests=$(awk '/Requests\/sec/ {print $2}' "$work/wrk.txt")
p50=$(awk '$1 == "50%" {print $2}' "$work/wrk.txt")
p99=$(awk '$1 == "99%" {print $2}' "$work/wrk.txt")
errors=$(grep -E 'Non-2xx|Socket errors' "$work/wrk.txt" || echo "none")
curl -fsS -X DELETE "$base/v1/jobs/$id" >/dev/null || true

echo "GET /v1/jobs/{id} while a $preset job runs ($connections connections, ${duration}s, job $state at the end):"
echo "  requests/s: $requests   p50: $p50   p99: $p99   errors: $errors"
echo "  idle RSS with models loaded: $((idle_rss / 1024)) MiB; peak RSS with one busy worker: $((peak_rss / 1024)) MiB"
