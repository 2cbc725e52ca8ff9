#!/usr/bin/env bash
# Fuzzes the parsers of client bytes (tests/fuzz): each target runs SECONDS (default 60) under
# libFuzzer with ASan + UBSan, from its committed corpus plus what earlier runs found, then
# prints executions and coverage per target. Findings go to build-sanitize/fuzz-findings/ and
# fail the run.
# Usage: deploy/fuzz.sh [SECONDS] [TARGET...]   (targets: image video job_params http_request
#                                                routes; default all)
#        deploy/fuzz.sh --coverage [TARGET...]  line coverage of each target's own source files
#                                                by its corpus (committed + grown), no fuzzing
set -euo pipefail
source "$(dirname "$0")/common.sh"
coverage=0
if [ "${1:-}" = --coverage ]; then
  coverage=1
  seconds=0
else
  seconds=${1:-60}
fi
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(image video job_params http_request routes)
[[ "$seconds" =~ ^[0-9]+$ ]] || die "SECONDS must be a whole number (got $seconds)"

# The code each target is there to exercise (its coverage is reported for these files).
target_sources() {
  case "$1" in
    image) echo pipeline/core/image_io.cc ;;
    video) echo pipeline/core/video_io.cc ;;
    job_params) echo proto/job.cc ;;
    http_request) echo server/http_api.cc server/problem.cc ;;
    routes) echo server/http_api.cc ;;
  esac
}

"$P3D_ROOT/deploy/install_packages.sh" "$P3D_ROOT/deploy/packages.txt" \
  "$P3D_ROOT/deploy/test-packages.txt"

if [ $coverage -eq 1 ]; then
  dir="$P3D_ROOT/build-coverage"
  CC=clang-14 CXX=clang++-14 cmake -S "$P3D_ROOT" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DP3D_COVERAGE=ON >/dev/null
  log "building the coverage build of the fuzz targets in $dir"
  cmake --build "$dir" -j "${PORTRAIT3D_BUILD_JOBS:-2}" --target "${targets[@]/#/fuzz_}"
  printf '%-13s %-26s %8s %12s %12s\n' target file inputs lines regions
  for target in "${targets[@]}"; do
    exe="$dir/fuzz/fuzz_$target"
    rm -rf "$dir/profiles/$target" && mkdir -p "$dir/profiles/$target"
    grown="$P3D_SANITIZE_BUILD_DIR/fuzz-corpus/$target"
    inputs=("$P3D_ROOT/tests/fuzz/corpus/$target")
    [ -d "$grown" ] && inputs+=("$grown")
    count=$(LLVM_PROFILE_FILE="$dir/profiles/$target/%p.profraw" "$exe" "${inputs[@]}" 2>/dev/null |
            awk '/^replayed/ {print $2}')
    llvm-profdata-14 merge -sparse "$dir/profiles/$target"/*.profraw -o "$dir/profiles/$target.profdata"
    for file in $(target_sources "$target"); do
      # TOTAL columns: regions, missed, cover, functions, missed, executed, lines, missed, cover
      llvm-cov-14 report "$exe" -instr-profile="$dir/profiles/$target.profdata" \
        "$P3D_ROOT/$file" | awk -v t="$target" -v f="$file" -v n="$count" \
        '$1 == "TOTAL" {printf "%-13s %-26s %8s %12s %12s\n", t, f, n, $10, $4}'
    done
  done
  exit 0
fi
build_sanitized
findings="$P3D_SANITIZE_BUILD_DIR/fuzz-findings"
mkdir -p "$findings"
summary=$(mktemp)
trap 'rm -f "$summary"' EXIT
failed=0
for target in "${targets[@]}"; do
  exe="$P3D_SANITIZE_BUILD_DIR/fuzz/fuzz_$target"
  seeds="$P3D_ROOT/tests/fuzz/corpus/$target"
  if [ ! -x "$exe" ] || [ ! -d "$seeds" ]; then die "unknown fuzz target $target"; fi
  corpus="$P3D_SANITIZE_BUILD_DIR/fuzz-corpus/$target"  # grows across runs; seeds stay as committed
  mkdir -p "$corpus"
  out="$findings/$target.log"
  log "fuzzing $target for ${seconds}s"
  status=0
  # -timeout: an input that runs longer is a hang. It stays above the longest deadline a target
  # can meet by design (the upload check of a driving video gives up after 10 s), and units
  # slower than libFuzzer's report_slow_units (10 s) are listed but are no findings.
  "$exe" -max_total_time="$seconds" -timeout=25 -rss_limit_mb=4096 -max_len=65536 \
    -print_final_stats=1 -artifact_prefix="$findings/$target-" "$corpus" "$seeds" \
    >"$out" 2>&1 || status=$?
  done_line=$(grep -E '^#[0-9]+.*(DONE|pulse|NEW|REDUCE|INITED)' "$out" | tail -n 1 || true)
  execs=$(awk '/stat::number_of_executed_units/ {print $NF}' "$out")
  rate=$(awk '/stat::average_exec_per_sec/ {print $NF}' "$out")
  cov=$(grep -o 'cov: [0-9]*' <<<"$done_line" | cut -d' ' -f2)
  ft=$(grep -o 'ft: [0-9]*' <<<"$done_line" | cut -d' ' -f2)
  units=$(find "$corpus" -type f | wc -l)
  crashes=$(find "$findings" -name "$target-*" -not -name "$target-slow-unit-*" -type f | wc -l)
  slow=$(find "$findings" -name "$target-slow-unit-*" -type f | wc -l)
  [ "$slow" -eq 0 ] || log "$target: $slow slow unit(s) under the timeout, kept in $findings"
  printf '%-13s %8s %12s %10s %8s %9s %8s %8s\n' "$target" "${seconds}s" "${execs:-?}" \
    "${rate:-?}" "${cov:-?}" "${ft:-?}" "$units" "$crashes" >>"$summary"
  if [ "$status" -ne 0 ] || [ "$crashes" -gt 0 ]; then
    failed=1
    log "$target: FAILED (exit $status); log $out, inputs $findings/$target-*"
    grep -E 'ERROR|SUMMARY|==[0-9]+==' "$out" | head -n 5 >&2 || true
  fi
done
printf '%-13s %8s %12s %10s %8s %9s %8s %8s\n' target time executions exec/s edges features \
  corpus findings
cat "$summary"
[ $failed -eq 0 ] || die "fuzzing found problems (see above)"
log "no findings"
