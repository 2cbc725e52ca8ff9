#!/usr/bin/env bash
# Sets up a fresh Debian 12 machine for portrait3d: Debian packages, model assets, the web
# app's npm packages, build.
# Idempotent. Usage: deploy/setup.sh [--with-tests]
set -euo pipefail
source "$(dirname "$0")/common.sh"

with_tests=0
for arg in "$@"; do
  case "$arg" in
    --with-tests) with_tests=1 ;;
    *) die "unknown argument $arg (usage: deploy/setup.sh [--with-tests])" ;;
  esac
done

lists=("$P3D_ROOT/deploy/packages.txt")
[ $with_tests -eq 1 ] && lists+=("$P3D_ROOT/deploy/test-packages.txt")
"$P3D_ROOT/deploy/install_packages.sh" "${lists[@]}"
"$P3D_ROOT/deploy/install_assets.sh"
"$P3D_ROOT/deploy/install_web.sh"
if [ $with_tests -eq 1 ]; then
  "$P3D_ROOT/deploy/install_test_data.sh"
  "$P3D_ROOT/deploy/build.sh" -DP3D_BUILD_TESTS=ON
else
  "$P3D_ROOT/deploy/build.sh" -DP3D_BUILD_TESTS=OFF
fi
log "ready: $P3D_BUILD_DIR/portrait3d"
