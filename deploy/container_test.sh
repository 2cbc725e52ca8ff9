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
# runs. Runs as root (podman is configured here for root, see below). Ports 8080-8082, 5432,
# 15432 and 18580 on 127.0.0.1 must be free.
# Usage: deploy/container_test.sh [--no-compose] [--no-build] | --quick
#   --no-compose  everything but the Compose part
#   --no-build    the checks on the portrait3d:latest already built (to iterate on them)
#   --quick       what CI runs (minutes, not the ~45 of the whole): the base image, the
#                 postgres:15 stand-in and its contract, and the containers podman-compose makes
#                 of the Compose files (dry run); the project's image is not built
set -euo pipefail
source "$(dirname "$0")/common.sh"
log() { printf '[container] %s\n' "$*" >&2; }
die() { printf '[container] error: %s\n' "$*" >&2; exit 1; }

with_compose=1 quick=0 no_build=0
for arg in "$@"; do
  case "$arg" in
    --no-compose) with_compose=0 ;;
    --no-build) no_build=1 ;;
    --quick) quick=1 ;;
    *) die "unknown argument $arg (usage: deploy/container_test.sh [--no-compose] [--no-build] | --quick)" ;;
  esac
done
# As root (podman's storage and networking are set up for root), through sudo if need be.
[ "$(id -u)" -eq 0 ] || exec sudo "$0" "$@"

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
    local made
    made=$(podman image inspect --format '{{index .Labels "org.portrait3d.made-seconds"}}' debian:12)
    case $made in
      '' | '<no value>') log "base image debian:12: present" ;;
      *) log "base image debian:12: present (made in $made s by debootstrap and import)" ;;
    esac
    return
  fi
  local mirror security rootfs start=$SECONDS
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
  # The label keeps the time it took, for runs that find the image made.
  tar -C "$rootfs" -c . | podman import --change 'CMD ["bash"]' \
    --change "LABEL org.portrait3d.made-seconds=$((SECONDS - start))" - debian:12 >/dev/null
  rm -rf "$rootfs"
}
timed base_s make_base_image
log "base image: ${base_s} s, $(podman image inspect --format '{{.Size}}' debian:12) bytes"

image=portrait3d:latest
photos=$P3D_CACHE_DIR/test-photos
work=$(mktemp -d /tmp/p3d-container-test.XXXXXX)
pg_password=$(od -An -tx1 -N12 /dev/urandom | tr -d ' \n')
failures=0
results=()
pass() { results+=("PASS  $*"); log "PASS: $*"; }
fail() { results+=("FAIL  $*"); log "FAIL: $*"; failures=$((failures + 1)); }
# check TEXT CMD...: PASS or FAIL by CMD's status.
check() { local text=$1; shift; if "$@"; then pass "$text"; else fail "$text"; fi; }

containers=(p3d-ct-serve p3d-ct-pg p3d-ct-api p3d-ct-worker)
compose() {
  podman-compose --podman-path "$work/podman-host-net" -p portrait3d \
    -f "$P3D_ROOT/deploy/compose.yaml" -f "$P3D_ROOT/deploy/compose.host-network.yaml" "$@"
}
cleanup() {
  set +e
  podman rm -f -t 0 -v "${containers[@]}" >/dev/null 2>&1
  podman volume rm -f p3d-ct-data >/dev/null 2>&1
  if [ $with_compose -eq 1 ] && [ -x "$work/podman-host-net" ]; then
    compose down -v -t 0 >"$work/compose-down.log" 2>&1
    podman network rm -f portrait3d_default >/dev/null 2>&1
  fi
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 143' INT TERM

for port in 8080 8081 8082 5432 15432 18580; do
  (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && die "port $port on 127.0.0.1 is in use"
done

# --- The postgres:15 stand-in and its contract ----------------------------------------------
log "postgres:15 stand-in from debian:12 + Debian's postgresql-15 (deploy/postgres-standin): the official image cannot be pulled here"
build_pg() {
  podman build --pull=never --network host -t postgres:15 "$P3D_ROOT/deploy/postgres-standin" \
    >"$work/build-pg.log" 2>&1 || { tail -n 40 "$work/build-pg.log" >&2; die "postgres stand-in build failed"; }
}
timed pg_build_s build_pg
log "postgres:15 stand-in: ${pg_build_s} s, $(podman image inspect --format '{{.Size}}' postgres:15) bytes"
pg_ready() {
  local end=$((SECONDS + 120))
  while [ $SECONDS -lt $end ]; do
    podman exec "$1" pg_isready -q -U portrait3d -d portrait3d 2>/dev/null && return 0
    sleep 1
  done
  return 1
}
psql_ok() {  # as the official image's clients: over TCP to 127.0.0.1:15432 with the password
  local got
  got=$(podman exec -e PGPASSWORD="$pg_password" p3d-ct-pg psql -h 127.0.0.1 -p 15432 -U portrait3d \
    -d portrait3d -tAc "SELECT current_user, current_database(), current_setting('data_directory')" 2>&1)
  log "postgres:15 stand-in: $got"
  [ "$got" = "portrait3d|portrait3d|/var/lib/postgresql/data" ]
}
wrong_password_refused() {
  local out
  out=$(podman exec -e PGPASSWORD=wrong p3d-ct-pg psql -h 127.0.0.1 -p 15432 -U portrait3d \
    -d portrait3d -c 'SELECT 1' 2>&1 || true)
  [[ $out == *"password authentication failed"* ]]
}
podman run -d --name p3d-ct-pg --network host -e PGPORT=15432 -e POSTGRES_USER=portrait3d \
  -e POSTGRES_PASSWORD="$pg_password" -e POSTGRES_DB=portrait3d postgres:15 >/dev/null
check "postgres:15 stand-in: ready on 127.0.0.1:15432 (PGPORT, pg_isready)" pg_ready p3d-ct-pg
check "postgres:15 stand-in: POSTGRES_USER, POSTGRES_DB, POSTGRES_PASSWORD over TCP; cluster in /var/lib/postgresql/data" psql_ok
check "postgres:15 stand-in: a wrong password is refused" wrong_password_refused
podman rm -f -t 0 -v p3d-ct-pg >/dev/null

# --- Compose: the containers podman-compose makes of the files -----------------------------
# podman-compose 1.0.3 gives every container `--net <project>_default --network-alias
# <service>`, network_mode: host or not, and podman refuses that next to --network host
# ("cannot set multiple networks without bridge network mode"). This podman in front of the
# real one drops those two options from host-network containers, and answers that the default
# network exists so that no bridge network is made; everything else goes through unchanged.
cat >"$work/podman-host-net" <<'WRAP'
#!/bin/bash
if [ "${1:-}" = network ] && [ "${2:-}" = exists ] && [[ "${3:-}" == *_default ]]; then exit 0; fi
host=0 prev=
for a in "$@"; do [ "$prev" = --network ] && [ "$a" = host ] && host=1; prev=$a; done
[ $host -eq 1 ] || exec podman "$@"
args=() skip=0
for a in "$@"; do
  if [ $skip -eq 1 ]; then skip=0; continue; fi
  case $a in --net | --network-alias) skip=1 ;; *) args+=("$a") ;; esac
done
exec podman "${args[@]}"
WRAP
chmod +x "$work/podman-host-net"
export PORTRAIT3D_DB_PASSWORD=$pg_password
if [ $with_compose -eq 1 ]; then
  compose --dry-run up -d >"$work/compose-dry.log" 2>&1 || { cat "$work/compose-dry.log" >&2; die "podman-compose --dry-run up failed"; }
  dry_run_ok() {  # every service on the host network, its own health port, the store on loopback
    python3 - "$work/compose-dry.log" "$work/podman-host-net" <<'PY'
import os, sys
wrapper = os.path.realpath(sys.argv[2])
lines = [l.split() for l in open(sys.argv[1]) if l.startswith(wrapper + " run ")]
runs = {next(a[7:] for a in l if a.startswith("--name=")): " ".join(l) for l in lines}
want = {"portrait3d_postgres_1": None, "portrait3d_api_1": None,
        "portrait3d_worker_1": "8081", "portrait3d_worker-2_1": "8082"}
ok = sorted(runs) == sorted(want)
for name, port in want.items():
    line = runs.get(name, "")
    ok &= " --network host " in line
    if name != "portrait3d_postgres_1":
        ok &= "@127.0.0.1:5432/portrait3d " in line and "--healthcheck-command /bin/sh -c 'bash -c" in line
    if port:
        ok &= f" -e PORTRAIT3D_HEALTH_PORT={port} " in line
    print(f"[container]   {name}: " + ("host network" if " --network host " in line else "NOT on the host network"), file=sys.stderr)
sys.exit(0 if ok else 1)
PY
  }
  check "compose: podman-compose puts postgres, api, worker and worker-2 on the host network, health ports 8081/8082, store on 127.0.0.1" dry_run_ok
fi

if [ $quick -eq 1 ]; then
  log "results (--quick):"
  printf '[container]   %s\n' "${results[@]}" >&2
  [ $failures -eq 0 ] || die "$failures check(s) failed"
  log "all ${#results[@]} checks passed"
  exit 0
fi

# --- The image ----------------------------------------------------------------------------
# The CA certificates added on this machine (Debian's place for them), for the build's HTTPS
# downloads: the project's machines reach npm through a TLS-inspecting proxy (Dockerfile, secret
# extra-ca). Empty where none are added.
cat /usr/local/share/ca-certificates/*.crt >"$work/extra-ca.pem" 2>/dev/null || true
build() {
  # The docker format: OCI image configs have no HEALTHCHECK, and podman drops it from them.
  podman build --pull=never --format docker --network host \
    --secret "id=extra-ca,src=$work/extra-ca.pem" -t "$image" -f "$P3D_ROOT/Dockerfile" "$P3D_ROOT" \
    >"$work/build.log" 2>&1 || { tail -n 40 "$work/build.log" >&2; die "podman build failed"; }
}
if [ $no_build -eq 1 ]; then
  podman image exists "$image" || die "--no-build: no image $image"
  build_s="(not built: --no-build)"
  log "image $image: not built (--no-build), created $(podman image inspect --format '{{.Created}}' "$image")"
else
  log "building $image from the Dockerfile (podman build --pull=never; about 35 min on 2 cores uncached)"
  # vfs keeps every step's layer as a whole copy of the root file system (3.4 GB in the build
  # stage, 1.5 GB in the final one): an uncached build took about 40 GB, and two ran out of room.
  storage_root=$(podman info --format '{{.Store.GraphRoot}}')
  free_gb=$(df -P --block-size=1G "$storage_root" | awk 'NR == 2 { print $4 }')
  (( free_gb >= 45 )) ||
    log "warning: $free_gb GB free under $storage_root; an uncached build needs about 40 GB (old images: podman image prune)"
  timed build_s build
fi
image_bytes=$(podman image inspect --format '{{.Size}}' "$image")
[ $no_build -eq 1 ] ||
  log "image $image: built in ${build_s} s ($(grep -c -- '--> Using cache' "$work/build.log") steps from the cache)"
log "image $image: $image_bytes bytes ($((image_bytes / 1000000)) MB); HEALTHCHECK $(podman image inspect --format '{{if .Config.Healthcheck}}present{{else}}MISSING{{end}}' "$image")"

# --- HTTP helpers (all to 127.0.0.1) ------------------------------------------------------
json() { python3 -c 'import json,sys; v=json.load(sys.stdin)
for k in sys.argv[1].split("."): v=v[k]
print(json.dumps(v) if isinstance(v,(dict,list)) else v)' "$1"; }
http_status() { curl -s -o /dev/null -w '%{http_code}' --max-time 5 "$1" || true; }
wait_status() {  # wait_status URL STATUS SECONDS
  local end=$((SECONDS + $3))
  while [ $SECONDS -lt $end ]; do
    [ "$(http_status "$1")" = "$2" ] && return 0
    sleep 1
  done
  return 1
}
post_job() {  # post_job PORT [CURL ARGS]: a fast job of two real photos (deploy/test_data.tsv)
  local port=$1; shift
  curl -s --max-time 60 -F "content=@$photos/grace_hopper.jpg" -F "style=@$photos/astronaut.png" \
    -F 'params={"preset": "fast", "seed": 1};type=application/json' "$@" \
    "http://127.0.0.1:$port/v1/jobs"
}
submit() {  # submit PORT: posts a job, prints its id (dies when the API does not take it)
  local reply id
  reply=$(post_job "$1" || true)
  id=$(printf '%s' "$reply" | json id 2>/dev/null || true)
  [ -n "$id" ] || die "POST /v1/jobs on port $1 took no job: ${reply:-no answer}"
  printf '%s\n' "$id"
}
job() { curl -s --max-time 10 "http://127.0.0.1:$1/v1/jobs/$2"; }
wait_job() {  # wait_job PORT ID SECONDS CONDITION: polls until the python CONDITION on j holds
  local end=$((SECONDS + $3)) body
  while [ $SECONDS -lt $end ]; do
    body=$(job "$1" "$2" || true)
    if [ -n "$body" ] && printf '%s' "$body" |
      python3 -c "import json,sys; j=json.load(sys.stdin); sys.exit(0 if ($4) else 1)" 2>/dev/null; then
      printf '%s' "$body" >"$work/job-$2.json"
      return 0
    fi
    sleep 1
  done
  printf '%s' "$body" >"$work/job-$2.json"
  return 1
}
ended='j["state"] in ("succeeded", "failed", "canceled")'
job_summary() { python3 -c 'import json,sys; j=json.load(open(sys.argv[1]))
e=j.get("error") or {}
print("state %s, attempts %s, stage_seconds %s%s" % (j["state"], j["attempts"],
  {k: round(v, 1) for k, v in j["stage_seconds"].items()}, (", error " + e["code"]) if e else ""))' "$work/job-$1.json"; }
validate_glb() {  # validate_glb PORT ID: downloads model.glb and runs the Khronos validator on it
  curl -s --max-time 60 -o "$work/$2.glb" "http://127.0.0.1:$1/v1/jobs/$2/artifacts/model.glb" &&
    node "$P3D_ROOT/tests/node/gltf_validate.mjs" "$work/$2.glb" >"$work/$2.validate" 2>&1
  local status=$?
  log "gltf-validator: $(cat "$work/$2.validate" 2>/dev/null | cut -c1-300)"
  return $status
}
healthy() {  # healthy CONTAINER: the container's health check command passes now
  local out
  out=$(podman healthcheck run "$1" 2>&1)
  local status=$?
  log "podman healthcheck run $1: status $status ${out:+($out)}"
  return $status
}

# --- serve: unprivileged, data volume, HEALTHCHECK, a real job, the SIGTERM drain ------------
log "serve: podman run --network host -v p3d-ct-data:/var/lib/portrait3d/data $image"
podman run -d --name p3d-ct-serve --network host -v p3d-ct-data:/var/lib/portrait3d/data \
  "$image" >/dev/null
check "serve is ready on the published port 8080 (GET /readyz 200)" \
  wait_status http://127.0.0.1:8080/readyz 200 300
uid=$(podman exec p3d-ct-serve id -u)
pid1_uids=$(podman exec p3d-ct-serve awk '/^Uid:/ {print $2, $3, $4, $5}' /proc/1/status)
log "serve: id -u in the container: $uid; /proc/1/status Uid (real, effective, saved, fs): $pid1_uids"
check "serve runs as the unprivileged user uid 10001 (exec and PID 1)" \
  test "$uid:$pid1_uids" = "10001:10001 10001 10001 10001"
volume_dir=$(podman volume inspect --format '{{.Mountpoint}}' p3d-ct-data)
check "the data volume is mounted on PORTRAIT3D_DATA_DIR" test "$(podman inspect --format \
  '{{range .Mounts}}{{if eq .Name "p3d-ct-data"}}{{.Destination}}{{end}}{{end}}' p3d-ct-serve)" = \
  /var/lib/portrait3d/data
check "podman healthcheck run (the image's HEALTHCHECK) passes on serve" healthy p3d-ct-serve

id1=$(submit 8080)
log "serve: fast job $id1 submitted"
timed job1_s wait_job 8080 "$id1" 900 "$ended" || true
log "serve: job $id1 after ${job1_s} s: $(job_summary "$id1")"
check "a fast job through port 8080 succeeds" \
  test "$(json state <"$work/job-$id1.json")" = succeeded
check "its model.glb validates (Khronos glTF validator, tests/node)" validate_glb 8080 "$id1"
files=$(find "$volume_dir" -type f | wc -l)
owners=$(find "$volume_dir" -mindepth 1 -printf '%U\n' | sort -u | tr '\n' ' ')
log "serve: data volume $volume_dir: $files files, owned by uid $owners"
check "the jobs and their files are in the data volume, owned by the image's user" \
  test -n "$(find "$volume_dir" -name 'model.glb' -print -quit)" -a "$owners" = "10001 "

# SIGTERM drain (server/README.md): new jobs get 503, running ones PORTRAIT3D_SHUTDOWN_GRACE (8 s
# in the image) and are then requeued without using up an attempt; exit status 0, within podman
# stop's 10 s, so nothing is killed; the requeued job runs at the next start.
id2=$(submit 8080)
wait_job 8080 "$id2" 300 'j["state"] == "running"' || true
log "serve: job $id2 running (stage $(json stage <"$work/job-$id2.json")); podman stop (SIGTERM, 10 s to SIGKILL)"
stop_start=$SECONDS
podman stop p3d-ct-serve >/dev/null 2>&1 &
stop_pid=$!
sleep 2
during=$(post_job 8080 -o /dev/null -w '%{http_code}' || true)
wait $stop_pid || true
stop_s=$((SECONDS - stop_start))
exit_code=$(podman inspect --format '{{.State.ExitCode}}' p3d-ct-serve)
podman logs p3d-ct-serve >"$work/serve.log" 2>&1
log "serve: stopped after ${stop_s} s, exit status $exit_code; a POST while draining got $during"
grep -E 'received|shutting down|grace period|requeued by shutdown|"stopped"' "$work/serve.log" |
  sed 's/^/[container]   log: /' >&2 || true
check "SIGTERM: a POST while draining gets 503" test "$during" = 503
check "SIGTERM: the running job is requeued after the grace period" \
  grep -q 'job requeued by shutdown' "$work/serve.log"
check "SIGTERM: exit status 0 within podman stop's 10 s (not killed)" \
  test "$exit_code" = 0 -a "$stop_s" -lt 10
podman start p3d-ct-serve >/dev/null
wait_status http://127.0.0.1:8080/readyz 200 300 || true
timed job2_s wait_job 8080 "$id2" 900 "$ended" || true
log "serve: after the restart, job $id2 after ${job2_s} s: $(job_summary "$id2")"
check "the requeued job succeeds after the restart, attempts 1 (the cut-short one not counted)" \
  test "$(json state <"$work/job-$id2.json") $(json attempts <"$work/job-$id2.json")" = "succeeded 1"
podman rm -f -t 0 p3d-ct-serve >/dev/null
podman volume rm -f p3d-ct-data >/dev/null

# --- worker: the same image on a PostgreSQL store ------------------------------------------
log "worker: the postgres:15 stand-in on 127.0.0.1:15432, an API replica (serve --workers 0) on 18580, a worker (health 8081)"
podman run -d --name p3d-ct-pg --network host -e PGPORT=15432 -e POSTGRES_USER=portrait3d \
  -e POSTGRES_PASSWORD="$pg_password" -e POSTGRES_DB=portrait3d postgres:15 >/dev/null
pg_ready p3d-ct-pg || fail "worker: the postgres:15 stand-in is not ready"
store="postgresql://portrait3d:$pg_password@127.0.0.1:15432/portrait3d"
podman run -d --name p3d-ct-worker --network host -e PORTRAIT3D_STORE="$store" \
  -e PORTRAIT3D_WORKERS=1 -e PORTRAIT3D_WORKER_THREADS=2 "$image" worker >/dev/null
podman run -d --name p3d-ct-api --network host -e PORTRAIT3D_STORE="$store" -e PORTRAIT3D_PORT=18580 \
  "$image" serve --workers 0 >/dev/null
check "worker is ready (GET :8081/readyz 200)" wait_status http://127.0.0.1:8081/readyz 200 300
check "podman healthcheck run (the image's HEALTHCHECK) passes on worker" healthy p3d-ct-worker
wait_status http://127.0.0.1:18580/readyz 200 120 || true
id3=$(submit 18580)
timed job3_s wait_job 18580 "$id3" 900 "$ended" || true
log "worker: job $id3 after ${job3_s} s: $(job_summary "$id3")"
check "a fast job through the API replica succeeds, run by the worker container" \
  test "$(json state <"$work/job-$id3.json")" = succeeded -a \
  -n "$(podman logs p3d-ct-worker 2>&1 | grep "$id3" | head -n 1)"
check "its model.glb validates" validate_glb 18580 "$id3"
podman stop p3d-ct-worker >/dev/null
check "worker: SIGTERM exits with status 0" \
  test "$(podman inspect --format '{{.State.ExitCode}}' p3d-ct-worker)" = 0
podman rm -f -t 0 -v p3d-ct-api p3d-ct-worker p3d-ct-pg >/dev/null

# --- Compose: deploy/compose.yaml with podman-compose on the host's network ----------------
if [ $with_compose -eq 1 ]; then
  # podman-compose 1.0.3 starts services in dependency order but does not wait for
  # `condition: service_healthy`: PostgreSQL is started and waited for first.
  log "compose: podman-compose -p portrait3d -f deploy/compose.yaml -f deploy/compose.host-network.yaml up -d"
  compose up -d postgres >"$work/compose-up.log" 2>&1 || { cat "$work/compose-up.log" >&2; die "compose up postgres failed"; }
  check "compose: postgres is ready" pg_ready portrait3d_postgres_1
  compose up -d >>"$work/compose-up.log" 2>&1 || { cat "$work/compose-up.log" >&2; die "compose up failed"; }
  podman ps --format '{{.Names}}\t{{.Image}}\t{{.Command}}\t{{.Status}}' --filter label=io.podman.compose.project=portrait3d |
    sed 's/^/[container]   /' >&2
  check "compose: the API is ready on 127.0.0.1:8080" wait_status http://127.0.0.1:8080/readyz 200 300
  check "compose: worker is ready (8081)" wait_status http://127.0.0.1:8081/readyz 200 300
  check "compose: worker-2 is ready (8082)" wait_status http://127.0.0.1:8082/readyz 200 300
  for c in portrait3d_postgres_1 portrait3d_api_1 portrait3d_worker_1 portrait3d_worker-2_1; do
    check "compose: the health check of $c passes" healthy "$c"
  done
  ran_on() {  # ran_on ID: the worker containers whose log names the job
    for c in portrait3d_worker_1 portrait3d_worker-2_1; do
      podman logs "$c" 2>&1 | grep -q "$1" && printf '%s ' "$c"
    done
    return 0
  }
  id4=$(submit 8080)
  timed job4_s wait_job 8080 "$id4" 900 "$ended" || true
  log "compose: job $id4 after ${job4_s} s on $(ran_on "$id4"): $(job_summary "$id4")"
  check "compose: a job through the API completes on a worker" \
    test "$(json state <"$work/job-$id4.json")" = succeeded -a -n "$(ran_on "$id4")"
  check "compose: its model.glb validates" validate_glb 8080 "$id4"

  # A worker killed mid-job: SIGKILL to the container's process from the host, as the kernel's
  # OOM killer or a crash would end it (`podman kill` counts as a stop by the user in podman
  # 4.3, after which no restart policy applies). Its lease lapses (15 s), a process requeues
  # the job with the attempt counted, the restart policy brings the container back, and the
  # job completes on a worker with attempts 2.
  id5=$(submit 8080)
  wait_job 8080 "$id5" 300 'j["state"] == "running" and j["stage"] != ""' || true
  victim=
  for _ in $(seq 30); do
    victim=$(ran_on "$id5" | awk '{print $1}')
    [ -n "$victim" ] && break
    sleep 1
  done
  [ -n "$victim" ] || die "compose: no worker's log names job $id5"
  restarts_before=$(podman inspect --format '{{.RestartCount}}' "$victim")
  log "compose: job $id5 running on $victim (stage $(json stage <"$work/job-$id5.json")); kill -9 of its process"
  kill -9 "$(podman inspect --format '{{.State.Pid}}' "$victim")"
  kill_time=$SECONDS
  timed job5_s wait_job 8080 "$id5" 900 "$ended" || true
  log "compose: job $id5 ended $((SECONDS - kill_time)) s after the kill, on $(ran_on "$id5"): $(job_summary "$id5")"
  restarted() {
    local end=$((SECONDS + 60))
    while [ $SECONDS -lt $end ]; do
      [ "$(podman inspect --format '{{.State.Running}}' "$victim")" = true ] &&
        [ "$(podman inspect --format '{{.RestartCount}}' "$victim")" -gt "$restarts_before" ] && return 0
      sleep 1
    done
    return 1
  }
  check "compose: the killed worker container is restarted (restart: unless-stopped)" restarted
  log "compose: $victim: running $(podman inspect --format '{{.State.Running}}, restarts {{.RestartCount}}, started {{.State.StartedAt}}' "$victim")"
  check "compose: the job of the killed worker completes with attempts 2" \
    test "$(json state <"$work/job-$id5.json") $(json attempts <"$work/job-$id5.json")" = "succeeded 2"
  check "compose: its model.glb validates" validate_glb 8080 "$id5"
  compose down -v >"$work/compose-down.log" 2>&1 || cat "$work/compose-down.log" >&2
fi

log "figures: base image ${base_s} s; image build ${build_s} s; image $image_bytes bytes; postgres:15 stand-in ${pg_build_s} s"
log "results:"
printf '[container]   %s\n' "${results[@]}" >&2
[ $failures -eq 0 ] || die "$failures check(s) failed"
log "all ${#results[@]} checks passed"
