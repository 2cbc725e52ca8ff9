#!/usr/bin/env bash
# Installs the npm packages of the web app (web/package-lock.json: pinned versions, checked
# against the lock file's integrity hashes). The build copies what the page serves into
# build/web and checks each file's sha256 (web/vendor.tsv). Idempotent; nothing is fetched at
# run time.
set -euo pipefail
source "$(dirname "$0")/common.sh"
web="$P3D_ROOT/web"
if [ ! -f "$web/node_modules/.package-lock.json" ] ||
   ! cmp -s "$web/package-lock.json" "$web/node_modules/.p3d-lock"; then
  log "npm: installing the web app's packages in web/"
  (cd "$web" && npm ci --silent --no-audit --no-fund)
  cp "$web/package-lock.json" "$web/node_modules/.p3d-lock"
fi
log "web app packages: ready in $web/node_modules"
