# Shared helpers for the deploy scripts (sourced, not run).
P3D_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
P3D_ASSETS_DIR=${PORTRAIT3D_ASSETS_DIR:-$P3D_ROOT/assets}
P3D_BUILD_DIR=${PORTRAIT3D_BUILD_DIR:-$P3D_ROOT/build}
P3D_CACHE_DIR=$P3D_ROOT/.deps

log() { printf '[setup] %s\n' "$*" >&2; }
die() { printf '[setup] error: %s\n' "$*" >&2; exit 1; }

# as_root CMD...: runs CMD as root (directly when we are root, else through sudo).
as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

# npm_ci_locked DIR: installs DIR's npm packages exactly as its package-lock.json pins them
# (npm checks each tarball against the lock file's integrity hash), unless that lock file is
# the one already installed.
npm_ci_locked() {
  local dir=$1
  if [ ! -f "$dir/node_modules/.package-lock.json" ] ||
     ! cmp -s "$dir/package-lock.json" "$dir/node_modules/.p3d-lock"; then
    log "npm: installing the packages of ${dir#"$P3D_ROOT"/}"
    (cd "$dir" && npm ci --silent --no-audit --no-fund)
    cp "$dir/package-lock.json" "$dir/node_modules/.p3d-lock"
  fi
}

# table_rows FILE: prints the non-comment, non-empty lines of a TSV table.
table_rows() { grep -v -e '^#' -e '^[[:space:]]*$' "$1"; }

# sha256_ok FILE SHA: true when FILE exists and has checksum SHA.
sha256_ok() { [ -f "$1" ] && [ "$(sha256sum "$1" | cut -d' ' -f1)" = "$2" ]; }

# The hardening build (clang, ASan + UBSan, libFuzzer instrumentation) of deploy/test.sh
# --sanitize and deploy/fuzz.sh: only the model-free tests and the fuzz targets are built.
P3D_SANITIZE_BUILD_DIR=${PORTRAIT3D_SANITIZE_BUILD_DIR:-$P3D_ROOT/build-sanitize}
build_sanitized() {
  CC=clang-14 CXX=clang++-14 cmake -S "$P3D_ROOT" -B "$P3D_SANITIZE_BUILD_DIR" \
    -DCMAKE_BUILD_TYPE=RelWithDebInfo -DP3D_SANITIZE=ON -DP3D_FUZZ=ON >/dev/null
  log "building the sanitizer + fuzzer targets in $P3D_SANITIZE_BUILD_DIR"
  cmake --build "$P3D_SANITIZE_BUILD_DIR" -j "${PORTRAIT3D_BUILD_JOBS:-2}" --target sanitize_tests
}
