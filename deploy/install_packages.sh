#!/usr/bin/env bash
# Installs the Debian packages listed in the given files; skips those already installed.
# Node.js and npm too unless --no-node (the set-up runs node scripts; the image's runtime stage
# does not).
# Usage: deploy/install_packages.sh [--no-node] deploy/packages.txt [deploy/test-packages.txt ...]
set -euo pipefail
source "$(dirname "$0")/common.sh"

with_node=1
if [ "${1:-}" = --no-node ]; then with_node=0; shift; fi
wanted=()
for list in "$@"; do
  while read -r pkg; do wanted+=("$pkg"); done < <(table_rows "$list")
done
missing=()
for pkg in "${wanted[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)
  [ "$status" = "install ok installed" ] || missing+=("$pkg")
done
# Node.js may come from a non-Debian build already on the machine; only install it when absent.
[ $with_node -eq 0 ] || { command -v node >/dev/null && command -v npm >/dev/null; } || missing+=(nodejs npm)

if [ ${#missing[@]} -eq 0 ]; then
  log "Debian packages: all ${#wanted[@]} installed"
  exit 0
fi
log "Debian packages: installing ${missing[*]}"
as_root apt-get update -q
as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}"
