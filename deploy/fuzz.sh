#!/usr/bin/env bash
# Fuzzes the parsers of client bytes (tests/fuzz): each target runs SECONDS (default 60) under
# libFuzzer with ASan + UBSan, from its committed corpus plus what earlier runs found, then
# prints executions and coverage per target. Findings go to build-sanitize/fuzz-findings/ and
# fail the run. Usage: deploy/fuzz.sh [SECONDS] [TARGET...]   (targets: image job_params
# http_request routes; default all)
set -euo pipefail
source "$(dirname "$0")/common.sh"
seconds=${1:-60}
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(image job_params http_request routes)
[[ "$seconds" =~ ^[0-9]+$ ]] || die "SECONDS must be a whole number (got $seconds)"

"$P3D_ROOT/deploy/install_packages.sh" "$P3D_ROOT/deploy/packages.txt" \
  "$P3D_ROOT/deploy/test-packages.txt"
build_sanitized
findings="$P3D_SANITIZE_BUILD_DIR/fuzz-findings"
mkdir -p "$findings"
summary=$(mktemp)
trap 'rm -f "$summary"' EXIT
failed=0
for target in "${targets[@]}"; do
  exe="$P3D_SANITIZE_BUILD_DIR/fuzz/fuzz_$target"
  seeds="$P3D_ROOT/tests/fuzz/corpus/$target"
  [ -x "$exe" ] && [ -d "$seeds" ] || die "unknown fuzz target $target"
  corpus="$P3D_SANITIZE_BUILD_DIR/fuzz-corpus/$target"  # grows across runs; seeds stay as committed
  mkdir -p "$corpus"
  out="$findings/$target.log"
  log "fuzzing $target for ${seconds}s"
  status=0
  "$exe" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=4096 -max_len=65536 \
    -print_final_stats=1 -artifact_prefix="$findings/$target-" "$corpus" "$seeds" \
    >"$out" 2>&1 || status=$?
  done_line=$(grep -E '^#[0-9]+.*(DONE|pulse|NEW|REDUCE|INITED)' "$out" | tail -n 1 || true)
  execs=$(awk '/stat::number_of_executed_units/ {print $NF}' "$out")
  rate=$(awk '/stat::average_exec_per_sec/ {print $NF}' "$out")
  cov=$(grep -o 'cov: [0-9]*' <<<"$done_line" | cut -d' ' -f2)
  ft=$(grep -o 'ft: [0-9]*' <<<"$done_line" | cut -d' ' -f2)
  units=$(find "$corpus" -type f | wc -l)
  crashes=$(find "$findings" -name "$target-*" -type f | wc -l)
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
