#!/usr/bin/env bash
# Builds the Dockerfile's image with podman on this machine and runs it for real: serve as the
# unprivileged user with the data volume, its HEALTHCHECK, a real fast job through the published
# port (model.glb checked by the Khronos glTF validator), the SIGTERM drain, worker mode; then
# deploy/compose.yaml with podman-compose (PostgreSQL, an API replica, two workers), a job on a
# worker, and a worker killed mid-job whose job is requeued and completes on its second attempt.
#
# No image registry is reachable from the project's machines, so the base image debian:12 is made
# here with debootstrap from the apt mirror this machine uses, and postgres:15 is a stand-in
# built from it (deploy/postgres-standin). All test traffic stays on loopback: containers run
# with host networking (bridge networks use private-range addresses).
#
# Idempotent: installs what it needs, keeps the base images and podman's layer cache between
# runs. Runs as root (podman is configured here for root, see below). Ports 18080-18083 and
# 15432 on 127.0.0.1, and 8080 and 8081-8082 for Compose, must be free.
# Usage: deploy/container_test.sh [--no-compose]
set -euo pipefail
source "$(dirname "$0")/common.sh"
log() { printf '[container] %s\n' "$*" >&2; }
die() { printf '[container] error: %s\n' "$*" >&2; exit 1; }

with_compose=1
for arg in "$@"; do
  case "$arg" in
    --no-compose) with_compose=0 ;;
    --base-only) ;;
    *) die "unknown argument $arg (usage: deploy/container_test.sh [--no-compose])" ;;
  esac
done
[ "$(id -u)" -eq 0 ] || die "run as root (podman's storage and networking are set up for root)"

"$P3D_ROOT/deploy/install_packages.sh" "$P3D_ROOT/deploy/container-packages.txt"
"$P3D_ROOT/deploy/install_test_data.sh"  # the test photos and the glTF validator (tests/node)

# podman's settings for this machine kind, in files of our own rather than /etc/containers:
# runc, as crun is refused by these machines' cgroups; cgroupfs, as no systemd manages them; vfs
# storage, as overlay mounts are refused; no default ulimits, since raising them is refused;
# events to a file (no journald).
conf_dir=$P3D_CACHE_DIR/containers
mkdir -p "$conf_dir"
cat >"$conf_dir/containers.conf" <<'CONF'
[containers]
default_ulimits = []

[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"
CONF
cat >"$conf_dir/storage.conf" <<CONF
[storage]
driver = "vfs"
runroot = "/run/containers/storage"
graphroot = "${PORTRAIT3D_CONTAINER_STORAGE:-/var/lib/containers/storage}"
CONF
export CONTAINERS_CONF=$conf_dir/containers.conf CONTAINERS_STORAGE_CONF=$conf_dir/storage.conf

# The Debian mirror apt uses here: the first bookworm source of sources.list or of a deb822
# .sources file. The image's apt gets the same mirror, with its -updates and -security suites.
debian_mirror() {
  local uri
  uri=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null |
    awk '/^URIs:/ {u=$2} /^Suites:/ && / bookworm( |$)/ && u !~ /security/ {print u; exit}')
  [ -n "$uri" ] || uri=$(grep -hE '^deb +(\[[^]]*\] +)?[a-z]+://[^ ]+ +bookworm ' \
    /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
    sed -E 's/^deb +(\[[^]]*\] +)?//' | awk '{print $1; exit}')
  echo "${uri:-http://deb.debian.org/debian}"
}
security_mirror() {
  local uri
  uri=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null |
    awk '/^URIs:/ {u=$2} /^Suites:/ && /bookworm-security/ {print u; exit}')
  [ -n "$uri" ] || uri=$(grep -hoE '[a-z]+://[^ ]+ +bookworm-security' \
    /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null | awk '{print $1; exit}')
  echo "${uri:-http://deb.debian.org/debian-security}"
}

timed() {  # timed VAR CMD...: runs CMD, puts its seconds in VAR
  local var=$1 start=$SECONDS; shift
  "$@"
  printf -v "$var" '%s' $((SECONDS - start))
}

make_base_image() {
  if podman image exists debian:12; then
    log "base image debian:12: present"
    return
  fi
  local mirror security rootfs
  mirror=$(debian_mirror)
  security=$(security_mirror)
  rootfs=$(mktemp -d /tmp/p3d-rootfs.XXXXXX)
  chmod 755 "$rootfs"  # the image's / (mktemp makes it 0700: no user but root could run anything)
  log "base image debian:12: debootstrap --variant=minbase bookworm from $mirror"
  debootstrap --variant=minbase bookworm "$rootfs" "$mirror" >"$rootfs.log" 2>&1 ||
    { tail -n 20 "$rootfs.log" >&2; die "debootstrap failed"; }
  rm -f "$rootfs/etc/apt/sources.list"
  cat >"$rootfs/etc/apt/sources.list.d/debian.sources" <<SRC
Types: deb
URIs: $mirror
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: $security
Suites: bookworm-security
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
  # What the official image also leaves out: package caches and lists.
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/* "$rootfs.log"
  tar -C "$rootfs" -c . | podman import --change 'CMD ["bash"]' - debian:12 >/dev/null
  rm -rf "$rootfs"
}
timed base_s make_base_image
log "base image: ${base_s} s, $(podman image inspect --format '{{.Size}}' debian:12) bytes"

if [ "${1:-}" = --base-only ]; then exit 0; fi
