#!/usr/bin/env bash
# The whole test suite from a fresh machine: set-up (with test tools), build, ctest; then the
# hardening pass: the model-free tests and the fuzz corpora again under ASan + UBSan (clang),
# and a short run of every fuzz target (PORTRAIT3D_FUZZ_SECONDS each, default 10); last the quick
# part of the container test (deploy/container_test.sh --quick: the base image, the postgres:15
# stand-in and its contract, the Compose dry run; about 2 minutes on a fresh machine). Building
# and running the image takes about 35 minutes and 40 GB of disk: run deploy/container_test.sh
# by hand for that.
# Usage: deploy/test.sh [--sanitize] [CTEST ARGS...]
#   --sanitize  only the sanitizer build and its tests (ctest -L sanitize), no fuzzing
set -euo pipefail
source "$(dirname "$0")/common.sh"
sanitize_only=0
ctest_args=()
for arg in "$@"; do
  case "$arg" in
    --sanitize) sanitize_only=1 ;;
    *) ctest_args+=("$arg") ;;
  esac
done
jobs=${PORTRAIT3D_TEST_JOBS:-2}

sanitized_tests() {
  build_sanitized
  log "sanitizer build: ctest -L sanitize"
  (cd "$P3D_SANITIZE_BUILD_DIR" &&
    ctest --output-on-failure --timeout 900 -j "$jobs" -L sanitize "${ctest_args[@]}")
}

if [ $sanitize_only -eq 1 ]; then
  "$P3D_ROOT/deploy/install_packages.sh" "$P3D_ROOT/deploy/packages.txt" \
    "$P3D_ROOT/deploy/test-packages.txt"
  "$P3D_ROOT/deploy/install_assets.sh"
  "$P3D_ROOT/deploy/install_test_data.sh"
  sanitized_tests
  exit 0
fi

"$P3D_ROOT/deploy/setup.sh" --with-tests
(cd "$P3D_BUILD_DIR" && ctest --output-on-failure --timeout 900 -j "$jobs" "${ctest_args[@]}")
sanitized_tests
"$P3D_ROOT/deploy/fuzz.sh" "${PORTRAIT3D_FUZZ_SECONDS:-10}"
"$P3D_ROOT/deploy/container_test.sh" --quick
