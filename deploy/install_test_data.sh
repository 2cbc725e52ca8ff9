#!/usr/bin/env bash
# Installs what only the tests need: the Node.js reference tools (tests/node) and the browser
# tests' packages (tests/browser), each pinned by its package-lock.json, and real photos
# unpacked from Debian packages (deploy/test_data.tsv).
set -euo pipefail
source "$(dirname "$0")/common.sh"

npm_ci_locked "$P3D_ROOT/tests/node"
npm_ci_locked "$P3D_ROOT/tests/browser"  # playwright-core and axe-core for the browser tests

photos="$P3D_CACHE_DIR/test-photos"
mkdir -p "$photos"
while IFS=$'\t' read -r name pkg member sha; do
  sha256_ok "$photos/$name" "$sha" && continue
  work=$(mktemp -d)
  log "test photos: $name from $pkg"
  (cd "$work" && apt-get download -q "$pkg" >/dev/null)
  dpkg-deb --fsys-tarfile "$work"/*.deb | tar -x -O "$member" > "$photos/$name.tmp"
  rm -rf "$work"
  sha256_ok "$photos/$name.tmp" "$sha" || die "test photo $name: checksum mismatch"
  mv "$photos/$name.tmp" "$photos/$name"
done < <(table_rows "$P3D_ROOT/deploy/test_data.tsv")
log "test photos: ready in $photos"
