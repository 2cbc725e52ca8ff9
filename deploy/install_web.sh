#!/usr/bin/env bash
# Installs the npm packages of the web app (web/package-lock.json: pinned versions, checked
# against the lock file's integrity hashes). The build copies what the page serves into
# build/web and checks each file's sha256 (web/vendor.tsv). Idempotent; nothing is fetched at
# run time.
set -euo pipefail
source "$(dirname "$0")/common.sh"
npm_ci_locked "$P3D_ROOT/web"
log "web app packages: ready in $P3D_ROOT/web/node_modules"
