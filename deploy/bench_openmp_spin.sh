#!/usr/bin/env bash
# Benchmark (not a test): jobs side by side on a shared machine, under the OpenMP barrier spin
# the executable sets for itself (pipeline/core/openmp_wait_policy.cc) and under libgomp's
# default (GOMP_SPINCOUNT=300000; a user's setting wins over the executable's). For each: one
# `stylize` alone, then two at once; prints their wall seconds. Two processes of libgomp's default
# spin on a 2-core machine each hold a core while the other's thread waits for it.
# usage: deploy/bench_openmp_spin.sh [PRESET] [CONTENT STYLE]
#        (default: the fast preset on Obama x Picasso of the research data)
set -euo pipefail
source "$(dirname "$0")/common.sh"
exe="$P3D_BUILD_DIR/portrait3d"
[ -x "$exe" ] || die "no $exe; run deploy/build.sh first"
preset=${1:-fast}
images=$P3D_ROOT/../shared/data/images
content=${2:-$images/content/obama_official_portrait.jpg}
style=${3:-$images/style/picasso_self_portrait_1907.jpg}
[ -f "$content" ] && [ -f "$style" ] || die "no $content or $style"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

# job NAME: one stylize run; writes its wall seconds to $work/NAME.s. The default spin makes two
# jobs crawl: each is cut off after 10 minutes.
job() {
  local start=$SECONDS
  timeout 600 "$exe" --log-level warn stylize --content "$content" --style "$style" \
    --preset "$preset" --seed 0 --out "$work/$1" >/dev/null 2>&1 || echo " (cut off or failed)" >"$work/$1.note"
  echo "$((SECONDS - start))$(cat "$work/$1.note" 2>/dev/null || true)" >"$work/$1.s"
}
for setting in executable libgomp-default; do
  if [ "$setting" = libgomp-default ]; then export GOMP_SPINCOUNT=300000; fi
  job alone
  job first & job second &
  wait
  printf '%-16s one job alone: %s s; two at once: %s s and %s s\n' "$setting" \
    "$(cat "$work/alone.s")" "$(cat "$work/first.s")" "$(cat "$work/second.s")"
  rm -f "$work"/*.note
done
