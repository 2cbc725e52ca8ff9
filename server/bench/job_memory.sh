#!/usr/bin/env bash
# Resident memory of one server across N sequential small jobs (fast preset, 64 px views): the
# trend that tells a leak (steady growth) from warm-up (growth that levels off).
# Usage: server/bench/job_memory.sh [N]   (default 40); env PORTRAIT3D_BUILD_DIR (default ./build)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
exe=${PORTRAIT3D_BUILD_DIR:-$root/build}/portrait3d
jobs=${1:-40}
photos=$root/.deps/test-photos
[ -x "$exe" ] || { echo "job_memory: $exe not built" >&2; exit 1; }
[ -f "$photos/grace_hopper.jpg" ] || "$root/deploy/install_test_data.sh"
work=$(mktemp -d)
server_pid=
trap '[ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null; rm -rf "$work"' EXIT
source "$root/server/bench/start_server.sh"
start_server "$work/serve.log" --data-dir "$work/data"
params='{"preset":"fast","iterations":4,"view_size":64,"texture_size":128}'
printf 'job  rss_mib\n'
for i in $(seq 1 "$jobs"); do
  id=$(curl -fsS -F "content=@$photos/grace_hopper.jpg" -F "style=@$photos/astronaut.png" \
         -F "params=$params;type=application/json" "$base/v1/jobs" |
       grep -o '"id":"[0-9a-f]*"' | cut -d'"' -f4)
  until curl -fsS "$base/v1/jobs/$id" | grep -q '"state":"\(succeeded\|failed\)"'; do sleep 0.2; done
  curl -fsS -X DELETE "$base/v1/jobs/$id" >/dev/null
  printf '%-4s %s\n' "$i" "$(awk '$1 == "VmRSS:" {printf "%.1f", $2 / 1024}' "/proc/$server_pid/status")"
done
