#!/usr/bin/env bash
# Benchmark (not a test): this tree's `portrait3d bench` against an older commit's, measured
# side by side in one run. The older commit is built in a git worktree under .deps/bench/
# (once; the portrait3d target only), then the two binaries run alternately, ROUNDS rounds each,
# on the same pairs and preset. Prints every job's seconds, the median per pair and binary, and
# the ratio old / new. Absolute seconds drift with the machine's other work; alternating keeps
# the ratio fair. Needs a build of this tree (deploy/build.sh) and the research data's dev pairs
# (or --pair flags passed through after --).
#
# usage: deploy/bench_speed.sh BASE_COMMIT [ROUNDS] [PRESET] [-- EXTRA BENCH FLAGS]
#        (default: 3 rounds of the default preset on bench's three dev pairs)
set -euo pipefail
source "$(dirname "$0")/common.sh"

base=${1:?usage: deploy/bench_speed.sh BASE_COMMIT [ROUNDS] [PRESET] [-- BENCH FLAGS]}
shift
rounds=3 preset=default
if [ $# -gt 0 ] && [ "$1" != "--" ]; then rounds=$1; shift; fi
if [ $# -gt 0 ] && [ "$1" != "--" ]; then preset=$1; shift; fi
[ "${1:-}" = "--" ] && shift
extra=("$@")

new_exe="$P3D_BUILD_DIR/portrait3d"
[ -x "$new_exe" ] || die "no $new_exe; run deploy/build.sh first"
sha=$(git -C "$P3D_ROOT" rev-parse --verify "$base^{commit}") || die "unknown commit $base"
old_tree="$P3D_CACHE_DIR/bench/${sha:0:12}"
old_exe="$old_tree/build/portrait3d"
if [ ! -x "$old_exe" ]; then
  log "building $base (${sha:0:12}) in $old_tree"
  [ -d "$old_tree" ] || git -C "$P3D_ROOT" worktree add --detach "$old_tree" "$sha" >/dev/null
  cmake -S "$old_tree" -B "$old_tree/build" -DCMAKE_BUILD_TYPE=Release -DP3D_BUILD_TESTS=OFF \
    >/dev/null
  cmake --build "$old_tree/build" -j "${PORTRAIT3D_BUILD_JOBS:-2}" --target portrait3d
fi

out=${PORTRAIT3D_BENCH_OUT:-bench-speed}
mkdir -p "$out"
for round in $(seq 1 "$rounds"); do
  for side in old new; do
    exe=$old_exe
    [ "$side" = new ] && exe=$new_exe
    log "round $round/$rounds: $side"
    # The old tree has no assets of its own: both read this tree's (a superset).
    PORTRAIT3D_ASSETS_DIR="$P3D_ASSETS_DIR" "$exe" --log-level warn bench --presets "$preset" \
      --out "$out/$side-$round" "${extra[@]}" >"$out/$side-$round.txt"
  done
done

# Wall seconds of every job, then medians and the ratio.
node - "$out" "$rounds" "$sha" <<'EOF'
const fs = require('fs');
const [dir, rounds, sha] = process.argv.slice(2);
const median = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[(s.length - 1) >> 1]; };
const seconds = { old: {}, new: {} };
for (const side of ['old', 'new']) {
  for (let r = 1; r <= Number(rounds); ++r) {
    for (const run of JSON.parse(fs.readFileSync(`${dir}/${side}-${r}/bench.json`)).runs) {
      if (run.exit_status !== 0) { console.error(`${side} round ${r}: ${run.pair} failed`); process.exit(1); }
      (seconds[side][run.pair] ??= []).push(run.wall_seconds);
    }
  }
}
console.log(`old = ${sha.slice(0, 12)}, new = this tree; wall seconds of each job, ${rounds} rounds alternating`);
console.log('pair'.padEnd(54) + 'old runs'.padEnd(24) + 'new runs'.padEnd(24) + 'old_med new_med  ratio');
const ratios = [];
for (const pair of Object.keys(seconds.new)) {
  const o = seconds.old[pair], n = seconds.new[pair];
  const ratio = median(o) / median(n);
  ratios.push(ratio);
  const runs = (xs) => xs.map((x) => x.toFixed(1)).join(' ');
  console.log(pair.padEnd(54) + runs(o).padEnd(24) + runs(n).padEnd(24) +
              `${median(o).toFixed(1).padStart(7)} ${median(n).toFixed(1).padStart(7)} ${ratio.toFixed(2).padStart(6)}`);
}
console.log(`smallest ratio ${Math.min(...ratios).toFixed(2)}, largest new median ${Math.max(...Object.values(seconds.new).map(median)).toFixed(1)} s`);
EOF
