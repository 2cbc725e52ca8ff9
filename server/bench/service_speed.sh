#!/usr/bin/env bash
# Benchmark (not a test): does a job take as long through the service as through `portrait3d
# stylize`? One server (embedded store) stays up; ROUNDS rounds alternate a `stylize` run and an
# API job of the same pair, preset and seed, so that the machine's drift hits both alike. Prints
# each run's texture-stage and whole-job seconds (stage_seconds of result.json, which both
# write), their medians and the ratio service / stylize.
# Usage: server/bench/service_speed.sh [ROUNDS] [PRESET] [CONTENT STYLE]
#   (default 3 rounds of the default preset on Obama x Picasso of the research data)
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
exe=${PORTRAIT3D_BUILD_DIR:-$root/build}/portrait3d
rounds=${1:-3}
preset=${2:-default}
images=$root/../shared/data/images
content=${3:-$images/content/obama_official_portrait.jpg}
style=${4:-$images/style/picasso_self_portrait_1907.jpg}
[ -x "$exe" ] || { echo "bench: $exe not built" >&2; exit 1; }
[ -f "$content" ] && [ -f "$style" ] || { echo "bench: no $content or $style" >&2; exit 1; }
source "$root/server/bench/start_server.sh"

work=$(mktemp -d)
server_pid=
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
start_server "$work/server.log" --data-dir "$work/data"
until curl -sf "$base/readyz" >/dev/null; do sleep 0.2; done

# seconds FILE: "texture_s job_s" of a result.json (job = the sum of its stages).
seconds() {
  node -e 'const s = require(process.argv[1]).stage_seconds;
           const sum = Object.values(s).reduce((a, b) => a + b, 0);
           console.log(s.texture.toFixed(2), sum.toFixed(2));' "$1"
}
params="{\"preset\": \"$preset\", \"seed\": 0}"
for round in $(seq 1 "$rounds"); do
  "$exe" --log-level warn stylize --content "$content" --style "$style" --preset "$preset" \
    --seed 0 --out "$work/cli-$round" >/dev/null 2>&1
  echo "stylize $(seconds "$work/cli-$round/result.json")" >>"$work/runs.txt"
  id=$(curl -sf -F "content=@$content" -F "style=@$style" \
         -F "params=$params;type=application/json" "$base/v1/jobs" |
       node -e 'let s = ""; process.stdin.on("data", (d) => (s += d)).on("end", () => console.log(JSON.parse(s).id))')
  until curl -sf "$base/v1/jobs/$id" | grep -q '"state":"\(succeeded\|failed\|canceled\)"'; do
    sleep 1
  done
  curl -sf -o "$work/api-$round.json" "$base/v1/jobs/$id/artifacts/result.json"
  echo "service $(seconds "$work/api-$round.json")" >>"$work/runs.txt"
  echo "round $round/$rounds: $(tail -n 2 "$work/runs.txt" | tr '\n' ' ')" >&2
done
node - "$work/runs.txt" <<'EOF'
const rows = require('fs').readFileSync(process.argv[2], 'utf8').trim().split('\n').map((l) => l.split(' '));
const median = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[(s.length - 1) >> 1]; };
const of = (who, i) => rows.filter((r) => r[0] === who).map((r) => Number(r[i]));
console.log('runs'.padEnd(10) + 'texture_s'.padEnd(28) + 'job_s');
for (const who of ['stylize', 'service']) {
  console.log(who.padEnd(10) + of(who, 1).join(' ').padEnd(28) + of(who, 2).join(' '));
}
const ratio = (i) => (median(of('service', i)) / median(of('stylize', i))).toFixed(3);
console.log(`median ratio service / stylize: texture ${ratio(1)}, job ${ratio(2)}`);
EOF
