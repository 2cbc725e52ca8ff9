#!/usr/bin/env bash
# Soak test of the real service: `portrait3d serve` on a fresh data folder with a short retention
# and a small queue, driven for MINUTES minutes with steady mixed traffic from background curl
# loops (paced job submissions with a burst into the queue limit each minute, polling, event
# streams cut off mid-way, cancels of queued and running jobs, deletes of finished jobs, artifact
# downloads with If-None-Match / 304, list pages, health and metrics, and bad requests that must
# each get their documented 4xx). Every minute one row: resident memory, open descriptors,
# database and data folder size, job outcomes so far. Then it stops submitting, waits for every
# accepted job to end, waits for retention to delete them, checks that disk and descriptors are
# back to the baseline and that memory stayed flat, and stops the server with SIGTERM.
#
# --distributed runs the same traffic against the distributed mode instead: a PostgreSQL server of
# its own (tests/support/postgres_cluster.sh), two API replicas (`serve --workers 0`) taking the
# requests in turn, two workers (`worker --workers 1`), and webhooks on every good job (start and
# completed) to a receiver that verifies each call with the Standard Webhooks reference library
# (tests/node/webhook_receiver.mjs). Every 5 minutes the second worker gets SIGKILL, mid-job when
# it has one, and is started again; every 10 minutes the second API replica is taken out of the
# rotation, stopped with SIGTERM and started again on its port. The first replica and the first
# worker live through the run, and their memory and descriptors are the ones held to the rules.
# At the end every completed job must have had its webhooks, each job killed mid-run must have
# finished on its second attempt, and the database must hold no job, file or delivery after
# retention.
#
# Usage: server/bench/soak.sh MINUTES [--distributed] [--out DIR]
#   --out DIR (or env OUT)  where soak.tsv, serve.log and the *.log of problems go
#                           (default: a new temp folder, printed)
#   env PORTRAIT3D_BUILD_DIR  folder of the portrait3d executable (default ./build)
#       RETENTION_S           --retention of the server in seconds (default 120)
#       QUEUE_SIZE            --queue-size of the server (default 4)
#       SUBMIT_EVERY          seconds between paced submissions (default 3)
#       JOB_PARAMS            params of the good jobs
#                             (default {"preset":"fast","iterations":4,"view_size":64,"texture_size":128})
#       WARMUP_MIN            the warm-up: memory must be flat after this minute (default a third
#                             of the run, at least 1)
#       RSS_GROWTH_MIB        allowed growth of the resident-memory peak after the warm-up (default 32)
#       FD_SLACK              allowed descriptors over the baseline once idle (default 2)
#       FD_TRAFFIC_SLACK      allowed descriptors of the last minute over minute 1 (default 10)
#       DISK_SLACK_KIB        allowed data folder (without jobs.db*) over the baseline (default 64)
#       DRAIN_S               longest wait for the accepted jobs to end (default 240)
#       DB_SLACK_KIB          --distributed: allowed database size over the baseline once idle
#                             (default 8192)
#       KILL_EVERY_S, RESTART_EVERY_S  --distributed: the worker kill's and the API replica
#                             restart's periods (default 300, 600)
# Exit status 0 only when every check passes (the verdict line says which failed).
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
exe=${PORTRAIT3D_BUILD_DIR:-$root/build}/portrait3d
photos=$root/.deps/test-photos

usage() { sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//' >&2; exit 2; }
minutes=
out=${OUT:-}
distributed=0
while [ $# -gt 0 ]; do
  case $1 in
    --distributed) distributed=1; shift ;;
    --out) [ $# -ge 2 ] || usage; out=$2; shift 2 ;;
    --out=*) out=${1#--out=}; shift ;;
    -h|--help) usage ;;
    *) [ -z "$minutes" ] || usage; minutes=$1; shift ;;
  esac
done
[[ $minutes =~ ^[1-9][0-9]*$ ]] || usage
retention_s=${RETENTION_S:-120}
queue_size=${QUEUE_SIZE:-4}
submit_every=${SUBMIT_EVERY:-3}
job_params=${JOB_PARAMS:-'{"preset":"fast","iterations":4,"view_size":64,"texture_size":128}'}
warmup_min=${WARMUP_MIN:-$(( minutes / 3 > 1 ? minutes / 3 : 1 ))}
rss_growth_mib=${RSS_GROWTH_MIB:-32}
fd_slack=${FD_SLACK:-2}
fd_traffic_slack=${FD_TRAFFIC_SLACK:-10}
disk_slack_kib=${DISK_SLACK_KIB:-64}
drain_s=${DRAIN_S:-240}
db_slack_kib=${DB_SLACK_KIB:-8192}
kill_every_s=${KILL_EVERY_S:-300}
restart_every_s=${RESTART_EVERY_S:-600}
max_upload=1048576  # --max-upload-bytes 1M: the whole request may be 2 * 1M + 1M = 3 MiB
for n in "$retention_s" "$queue_size" "$warmup_min" "$rss_growth_mib" "$fd_slack" "$fd_traffic_slack" \
         "$disk_slack_kib" "$drain_s" "$db_slack_kib" "$kill_every_s" "$restart_every_s"; do
  [[ $n =~ ^[0-9]+$ ]] || { echo "soak: '$n' is not a whole number" >&2; exit 2; }
done
(( retention_s >= 20 && queue_size >= 2 )) || { echo "soak: RETENTION_S >= 20, QUEUE_SIZE >= 2" >&2; exit 2; }

[ -x "$exe" ] || { echo "soak: $exe not built" >&2; exit 1; }
if [ ! -f "$photos/grace_hopper.jpg" ] || [ ! -f "$photos/astronaut.png" ]; then
  "$root/deploy/install_test_data.sh"
fi
command -v curl >/dev/null || { echo "soak: curl missing" >&2; exit 1; }
if (( distributed )); then
  command -v psql >/dev/null || { echo "soak: psql missing (deploy/test-packages.txt)" >&2; exit 1; }
  [ -d "$root/tests/node/node_modules/standardwebhooks" ] || "$root/deploy/install_test_data.sh"
fi

if [ -z "$out" ]; then out=$(mktemp -d "${TMPDIR:-/tmp}/portrait3d-soak.XXXXXX"); fi
mkdir -p "$out"
out=$(cd "$out" && pwd)
rm -f "$out"/{soak.tsv,serve.log,bad_mismatch.log,unexpected.log,conn_err.log,webhooks.log} \
  "$out"/{api,worker}[12]*.log "$out"/receiver.log
work=$(mktemp -d)
data=$work/data       # the server's data folder
st=$work/state        # what the loops know: jobs/<id>.{job,state,cancel,deleted}, req.<loop>
fx=$work/fixtures     # request bodies
tmp=$work/tmp         # per-loop response files
mkdir -p "$st/jobs" "$fx" "$tmp"
stop_file=$st/stop
server_pid=
loop_pids=()
declare -A proc_pid proc_port proc_runs  # --distributed: api1 api2 worker1 worker2
receiver_pid=
cleanup() {
  touch "$stop_file"
  local pid
  for pid in "${loop_pids[@]}"; do kill "$pid" 2>/dev/null || true; done
  for pid in "${loop_pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  for pid in "$server_pid" "${proc_pid[@]}"; do
    if [ -n "$pid" ] && kill -0 "$pid" 2>/dev/null; then
      kill -TERM "$pid" 2>/dev/null || true
      wait "$pid" 2>/dev/null || true
    fi
  done
  [ -z "$receiver_pid" ] || { kill "$receiver_pid" 2>/dev/null; wait "$receiver_pid" 2>/dev/null; } || true
  [ ! -f "$work/postgres.state" ] || "$root/tests/support/postgres_cluster.sh" stop "$work/postgres.state" >/dev/null || true
  rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# --- fixtures: one good pair and the bad bodies --------------------------------------------------
content=$photos/grace_hopper.jpg
style=$photos/astronaut.png
printf 'this is plain text, not an image\n' >"$fx/not_image.txt"
jpeg_bytes=$(stat -c %s "$content")
head -c $((jpeg_bytes / 2)) "$content" >"$fx/truncated.jpg"
# A JPEG whose header (SOI, APPn, SOF...) is whole and whose entropy-coded data is foreign bytes.
{ head -c 3000 "$content"; head -c 220000 "$style" | tail -c 20000; printf '\377\331'; } >"$fx/corrupt.jpg"
head -c $(($(stat -c %s "$style") * 2 / 5)) "$style" >"$fx/truncated.png"
# 16 x 16 RGB PNG: under --min-image-side (32).
printf '%s' 'iVBORw0KGgoAAAANSUhEUgAAABAAAAAQCAIAAACQkWg2AAAAFklEQVR42mNocFAgCTGMahjVMHw1AAB3KeABgCE/BAAAAABJRU5ErkJggg==' |
  base64 -d >"$fx/tiny.png"
# Over --max-upload-bytes (413 from the handler) and over the whole-body limit (413 from httplib).
cat "$style" "$style" >"$fx/over_upload.png"
for _ in 1 2 3 4 5; do cat "$style"; done >"$fx/over_body.png"
(( $(stat -c %s "$fx/over_upload.png") > max_upload && $(stat -c %s "$fx/over_body.png") > 3 * max_upload ))

shopt -s nullglob

# put_file FILE TEXT: FILE holds TEXT and a newline, replaced at once (readers never see half).
put_file() { printf '%s\n' "$2" >"$1.tmp" && mv -f "$1.tmp" "$1"; }

# --- the server ------------------------------------------------------------------------------
janitor_s=$(( retention_s / 4 < 60 ? retention_s / 4 : 60 ))  # JobRunner::janitor_loop's period
source "$root/server/bench/start_server.sh"
wait_ready() {  # wait_ready URL: until its /readyz answers 200 (at most 20 s); fails if it never does
  for _ in $(seq 1 100); do
    [ "$(curl -s -o /dev/null -w '%{http_code}' "$1/readyz")" = 200 ] && return 0
    sleep 0.2
  done
  return 1
}
# --distributed: launch NAME [PORT] starts (again) the cluster's process NAME, its output in
# NAME.RUN.log; the caller's server_pid stays.
launch() {
  local name=$1 want=${2:-0} keep=$server_pid args=()
  proc_runs[$name]=$(( ${proc_runs[$name]:-0} + 1 ))
  case $name in
    api*) args=(serve --workers 0 --port "$want" --queue-size "$queue_size" --max-upload-bytes "$max_upload") ;;
    worker*) args=(worker --workers 1 --health-port "$want") ;;
  esac
  start_process "$out/$name.${proc_runs[$name]}.log" "${args[@]}" --data-dir "$work/$name" "${cluster_args[@]}"
  proc_pid[$name]=$server_pid proc_port[$name]=$port
  server_pid=$keep
}
api_of() { echo "http://127.0.0.1:${proc_port[$1]}"; }
if (( distributed )); then
  "$root/tests/support/postgres_cluster.sh" start "$work/postgres.state" >/dev/null
  pg_url=$(sed -n 2p "$work/postgres.state")
  secret=whsec_$(head -c 32 /dev/urandom | base64 -w 0)
  node "$root/tests/node/webhook_receiver.mjs" "$secret" "$work/receiver.port" >"$out/receiver.log" 2>&1 &
  receiver_pid=$!
  for _ in $(seq 1 100); do [ -s "$work/receiver.port" ] && break; sleep 0.1; done
  [ -s "$work/receiver.port" ] || { cat "$out/receiver.log" >&2; echo "soak: no webhook receiver" >&2; exit 1; }
  receiver=http://127.0.0.1:$(cat "$work/receiver.port")
  job_params="${job_params%\}},\"webhook\":\"$receiver/soak\",\"webhook_events_filter\":[\"start\",\"completed\"]}"
  cluster_args=(--store "$pg_url" --retention "${retention_s}s" --webhook-secret "$secret"
                --webhook-allow-hosts 127.0.0.1)
  for name in api1 api2 worker1 worker2; do launch "$name"; done
  server_pid=${proc_pid[worker1]}  # the process that runs jobs through the whole run
  base=http://soak-api.invalid     # requests name it; req sends each to a replica of the rotation
  put_file "$st/rotation" "$(api_of api1)"$'\n'"$(api_of api2)"
  wait_ready "$(api_of api1)" && wait_ready "$(api_of api2)" ||
    { echo "soak: the API replicas did not get ready" >&2; exit 1; }
else
  start_server "$out/serve.log" --data-dir "$data" --retention "${retention_s}s" \
    --queue-size "$queue_size" --max-upload-bytes "$max_upload"
  wait_ready "$base" || { echo "soak: the server did not get ready" >&2; exit 1; }
fi
api_url() {  # where a request goes: a replica of the rotation, or the one server
  if (( distributed )); then
    local urls
    mapfile -t urls <"$st/rotation"
    echo "${urls[RANDOM % ${#urls[@]}]}"
  else
    echo "$base"
  fi
}

# --- measurements ----------------------------------------------------------------------------
pid_alive() {  # pid_alive PID: not exited, and not a zombie waiting for us
  local key value
  [ -r "/proc/$1/status" ] || return 1
  while read -r key value _; do
    if [ "$key" = State: ]; then [ "$value" != Z ]; return; fi
  done <"/proc/$1/status"
  return 1
}
server_alive() {  # the server, or every process of the cluster
  if (( distributed )); then
    local name
    for name in api1 api2 worker1 worker2; do pid_alive "${proc_pid[$name]}" || return 1; done
  else
    pid_alive "$server_pid"
  fi
}
rss_kib() {  # rss_kib [PID] (default: the server)
  local key value
  while read -r key value _; do
    if [ "$key" = VmRSS: ]; then echo "$value"; return; fi
  done <"/proc/${1:-$server_pid}/status" 2>/dev/null
  echo 0
}
mib() { awk -v k="$1" 'BEGIN { printf "%.1f", k / 1024 }'; }
fd_count() { { find "/proc/${1:-$server_pid}/fd" -mindepth 1 -maxdepth 1 2>/dev/null || true; } | wc -l; }
sql() { psql "$pg_url" -Atqc "$1" 2>/dev/null || true; }  # --distributed: one value or rows
db_top() {  # --distributed: the database's 8 largest relations and their KiB
  sql "SELECT string_agg(relname || ' ' || kib, ', ') FROM (SELECT relname,
       pg_relation_size(oid) / 1024 AS kib FROM pg_class ORDER BY 2 DESC LIMIT 8) AS top"
}
store_rows() {  # --distributed: the rows of jobs, their files and webhook deliveries
  sql "SELECT (SELECT count(*) FROM jobs) + (SELECT count(*) FROM job_files) + (SELECT count(*) FROM webhook_deliveries)"
}
db_kib() {  # the job store: SQLite's files, or the PostgreSQL database
  if (( distributed )); then
    sql "SELECT (pg_database_size(current_database()) + 1023) / 1024"
    return
  fi
  local total=0 f
  for f in "$data"/jobs.db "$data"/jobs.db-wal "$data"/jobs.db-shm; do
    [ -e "$f" ] && total=$((total + $(stat -c %s "$f")))
  done
  echo $(( (total + 1023) / 1024 ))
}
data_dirs() { if (( distributed )); then echo "$work"/{api,worker}[12]; else echo "$data"; fi; }
data_kib() {
  # shellcheck disable=SC2046
  { du -sck --exclude='jobs.db*' $(data_dirs) 2>/dev/null || true; } | awk 'END { print $1 + 0 }'
}
job_dirs() {
  local d
  for d in $(data_dirs); do
    find "$d/jobs" -mindepth 1 -maxdepth 1 2>/dev/null || true
  done | wc -l
}
metric_sum() {  # metric_sum PATTERN [URL]: sum of the /metrics samples whose line matches PATTERN
  { curl -s --max-time 10 "${2:-$(api_url)}/metrics" || true; } |
    awk -v p="$1" '$0 !~ /^#/ && $0 ~ p { s += $NF } END { print s + 0 }'
}
cat_files() { if (( $# )); then cat "$@" 2>/dev/null || true; fi; }  # no files: nothing, not stdin
lines() { cat_files "$@" | wc -l; }
count_status() { cat_files "${@:2}" | awk -v lo="${1%-*}" -v hi="${1#*-}" '$2 >= lo && $2 <= hi' | wc -l; }

# --- requests ----------------------------------------------------------------------------------
is_terminal() { [[ $1 == succeeded || $1 == failed || $1 == canceled ]]; }
note() {  # note LOG MESSAGE: one problem line in $out/LOG.log
  local log=$1; shift
  printf '%(%T)T %s\n' -1 "$*" >>"$out/$log.log"
}
read_body() { body=; [ -s "$1" ] && { IFS= read -r -d '' body <"$1" || true; }; }
# req LOOP NAME EXPECT CURL_ARGS...: one request; $code is the status, $body_file / $hdr_file hold
# the answer. A status outside EXPECT ("200|304") is noted as unexpected; no answer as conn_err.
req() {
  local loop=$1 name=$2 expect=$3; shift 3
  if (( distributed )); then  # to a replica of the rotation
    local arg to args=()
    to=$(api_url)
    for arg in "$@"; do [[ $arg == "$base"* ]] && arg=$to${arg#"$base"}; args+=("$arg"); done
    set -- "${args[@]}"
  fi
  body_file=$tmp/$loop.body hdr_file=$tmp/$loop.hdr
  : >"$body_file"; : >"$hdr_file"
  code=$(curl -s -o "$body_file" -D "$hdr_file" -w '%{http_code}' --max-time 30 "$@" 2>/dev/null)
  curl_rc=$?
  [ -n "$code" ] || code=000
  printf '%s %s\n' "$name" "$code" >>"$st/req.$loop"
  if [ "$code" = 000 ]; then
    note conn_err "$name: no answer (curl exit $curl_rc)"
    return 1
  fi
  if [[ "|$expect|" != *"|$code|"* ]]; then
    read_body "$body_file"
    note unexpected "$name: expected $expect, got $code: ${body:0:300}"
    return 1
  fi
  return 0
}
header() {  # header NAME: the value of a response header of the last req (empty if none)
  local line
  while IFS= read -r line; do
    line=${line%$'\r'}
    if [[ ${line,,} == "${1,,}":* ]]; then line=${line#*:}; echo "${line# }"; return; fi
  done <"$hdr_file"
}
json_id() { [[ $body =~ \"id\":\"([0-9a-f]{32})\" ]] && echo "${BASH_REMATCH[1]}"; }
json_state() { [[ $body =~ \"state\":\"([a-z]+)\" ]] && echo "${BASH_REMATCH[1]}"; }
json_error_code() { [[ $body =~ \"error\":\{\"code\":\"([a-z_]+)\" ]] && echo "${BASH_REMATCH[1]}"; }

# The registry of accepted jobs: jobs/<id>.job "seq kind" (written once by the submitter or, for a
# bad request the server took, by the bad-request loop), <id>.state "state epoch [error]" (the
# poller), <id>.attempts (the poller, once it ended), <id>.cancel "status epoch" and <id>.deleted
# (the delete loop).
register() { put_file "$st/jobs/$1.job" "$2 $3"; }
job_state() {  # job_state ID: sets $state (queued when never polled) and $seen (epoch of it)
  state=queued seen=0 err=
  [ -e "$st/jobs/$1.state" ] && read -r state seen err <"$st/jobs/$1.state"
  return 0
}
within_window() {  # a finished job that retention will not delete under our feet
  (( EPOCHSECONDS - seen < window_s ))
}
window_s=$(( retention_s > 60 ? retention_s - 30 : retention_s / 2 ))

# --- the loops ---------------------------------------------------------------------------------
submit_one() {  # submit_one NAME [IDEMPOTENCY_KEY]: a good job; registers it when accepted
  local name=$1 key=${2:-} args=()
  [ -n "$key" ] && args=(-H "Idempotency-Key: $key")
  if req submit "$name" '202|429' "${args[@]}" -F "content=@$content" -F "style=@$style" \
       -F "params=$job_params;type=application/json" "$base/v1/jobs"; then
    if [ "$code" = 429 ]; then
      [ -n "$(header Retry-After)" ] || note unexpected "$name: 429 without Retry-After"
      return 1
    fi
    read_body "$body_file"
    local id; id=$(json_id)
    [ -n "$id" ] || { note unexpected "$name: 202 without a job id"; return 1; }
    seq=$((seq + 1))
    local kind=keep
    case $((seq % 6)) in 2) kind=cancel_queued ;; 3) kind=delete ;; 5) kind=cancel_running ;; esac
    register "$id" "$seq" "$kind"
    if [ -n "$key" ]; then  # a retried POST with the key answers the same job, marked replayed
      if req submit "${name}_replay" 202 "${args[@]}" -F "content=@$content" -F "style=@$style" \
           -F "params=$job_params;type=application/json" "$base/v1/jobs"; then
        read_body "$body_file"
        if [ "$(json_id)" != "$id" ] || [ "$(header Idempotent-Replayed)" != true ]; then
          note unexpected "${name}_replay: not the job $id marked Idempotent-Replayed"
        fi
      fi
    fi
  fi
}
submit_loop() {
  set +e
  local n=0 next_burst=$((EPOCHSECONDS + 30)) depth i
  seq=0
  while [ ! -e "$stop_file" ]; do
    n=$((n + 1))
    if (( EPOCHSECONDS >= next_burst )); then  # once a minute: more than the queue holds
      next_burst=$((next_burst + 60))
      for ((i = 0; i < queue_size + 2; ++i)); do submit_one burst; done
    else
      # Paced: skip a tick while the queue is nearly full, so it does not stay full.
      depth=$(metric_sum '^portrait3d_queue_depth')
      if (( depth < queue_size - 1 )); then
        if (( n % 5 == 0 )); then submit_one submit_idem "soak-$$-$n"; else submit_one submit; fi
      else
        printf 'skipped\n' >>"$st/skipped"
      fi
    fi
    sleep "$submit_every"
  done
}
poll_once() {  # GET every job not yet ended; echoes how many are still queued or running
  local loop=$1 f id pending=0 now_state
  for f in "$st"/jobs/*.job; do
    id=${f##*/}; id=${id%.job}
    [ -e "$st/jobs/$id.deleted" ] && continue
    job_state "$id"
    is_terminal "$state" && continue
    [ "$state" = lost ] && continue
    if req "$loop" get_job '200|404' "$base/v1/jobs/$id"; then
      if [ "$code" = 404 ]; then
        sleep 0.3  # a delete that answered 204 may not have written its marker yet
        [ -e "$st/jobs/$id.deleted" ] && continue
        note unexpected "get_job: job $id ($state) answered 404 and was never deleted"
        put_file "$st/jobs/$id.state" "lost $EPOCHSECONDS"
        continue
      fi
      read_body "$body_file"
      now_state=$(json_state)
      if [ -z "$now_state" ]; then note unexpected "get_job: no state in ${body:0:200}"; continue; fi
      if [ "$now_state" != "$state" ]; then
        put_file "$st/jobs/$id.state" "$now_state $EPOCHSECONDS $(json_error_code)"
        if is_terminal "$now_state" && [[ $body =~ \"attempts\":([0-9]+) ]]; then
          put_file "$st/jobs/$id.attempts" "${BASH_REMATCH[1]}"
        fi
      fi
      is_terminal "$now_state" || pending=$((pending + 1))
    else
      pending=$((pending + 1))
    fi
  done
  echo "$pending"
}
poll_loop() {
  set +e; shopt -s nullglob
  while [ ! -e "$stop_file" ]; do poll_once poll >/dev/null; sleep 0.7; done
}
delete_loop() {  # cancels (queued and running targets, stray jobs) and deletes of finished jobs
  set +e; shopt -s nullglob
  local f id seq kind
  while [ ! -e "$stop_file" ]; do
    for f in "$st"/jobs/*.job; do
      id=${f##*/}; id=${id%.job}
      [ -e "$st/jobs/$id.deleted" ] && continue
      read -r seq kind <"$f"
      job_state "$id"
      if [ ! -e "$st/jobs/$id.cancel" ] &&
         { [[ $kind == cancel_queued && $state == queued ]] ||
           [[ $kind == cancel_running && $state == running ]] || [[ $kind == stray ]]; }; then
        local expect='200|202|204'
        [ "$kind" = cancel_running ] && expect='202|204'
        local name=cancel_$state
        [ "$kind" = stray ] && name=cancel_stray
        req delete "$name" "$expect" -X DELETE "$base/v1/jobs/$id"
        put_file "$st/jobs/$id.cancel" "$code $EPOCHSECONDS"
        [ "$code" = 204 ] && touch "$st/jobs/$id.deleted"
        if [ "$code" = 200 ] && [ -e "$data/jobs/$id" ]; then
          note unexpected "cancel_queued: job $id canceled (200) but its folder is still there"
        fi
      elif [ "$kind" = delete ] && is_terminal "$state" && within_window; then
        if req delete delete_finished 204 -X DELETE "$base/v1/jobs/$id"; then
          touch "$st/jobs/$id.deleted"
          [ -e "$data/jobs/$id" ] && note unexpected "delete_finished: job $id folder still there"
          req delete get_deleted 404 "$base/v1/jobs/$id"
          req delete delete_again 404 -X DELETE "$base/v1/jobs/$id"
        else
          touch "$st/jobs/$id.deleted"  # not again
        fi
      fi
    done
    sleep 0.5
  done
}
pick_job() {  # pick_job WANT: a random job id (WANT = live, succeeded, canceled) or nothing
  local want=$1 f id seq kind ids=()
  for f in "$st"/jobs/*.job; do
    id=${f##*/}; id=${id%.job}
    [ -e "$st/jobs/$id.deleted" ] && continue
    read -r seq kind <"$f"
    [[ $kind == keep || $kind == cancel_* ]] || continue
    job_state "$id"
    case $want in
      live) is_terminal "$state" || ids+=("$id") ;;
      *) [ "$state" = "$want" ] && within_window && ids+=("$id") ;;
    esac
  done
  (( ${#ids[@]} )) && echo "${ids[RANDOM % ${#ids[@]}]}"
}
events_loop() {  # one stream at a time, cut off after 1-3 s (a live job) or read to its end
  set +e; shopt -s nullglob
  local id
  while [ ! -e "$stop_file" ]; do
    id=$(pick_job live)
    if [ -z "$id" ] || (( RANDOM % 4 == 0 )); then id=$(pick_job succeeded); fi
    if [ -n "$id" ]; then
      if req events events '200|404' -N --max-time $((1 + RANDOM % 3)) "$base/v1/jobs/$id/events"; then
        read_body "$body_file"
        if [ "$code" = 404 ]; then
          [ -e "$st/jobs/$id.deleted" ] || note unexpected "events: job $id answered 404"
        elif [[ $body != "event: state"* ]]; then
          note unexpected "events: job $id stream did not start with its state: ${body:0:120}"
        fi
      fi
    fi
    sleep 3  # cut streams hold a slot until their next write; stay well under --max-event-streams
  done
}
artifact_size() {  # artifact_size NAME: its size in the job JSON in $body
  local re="\"name\":\"${1//./\\.}\",\"size\":([0-9]+)"
  [[ $body =~ $re ]] && echo "${BASH_REMATCH[1]}"
}
download_loop() {
  set +e; shopt -s nullglob
  local id size etag names=(texture.png texture_content.png views.png views/0.png result.json landmarks.json)
  while [ ! -e "$stop_file" ]; do
    id=$(pick_job succeeded)
    if [ -n "$id" ] && req download get_job 200 "$base/v1/jobs/$id"; then
      read_body "$body_file"
      size=$(artifact_size model.glb)
      if req download artifact 200 "$base/v1/jobs/$id/artifacts/model.glb"; then
        etag=$(header ETag)
        [ -n "$etag" ] || note unexpected "artifact: model.glb of $id without ETag"
        [ "$(stat -c %s "$body_file")" = "$size" ] ||
          note unexpected "artifact: model.glb of $id is $(stat -c %s "$body_file") bytes, the job says $size"
        if [ -n "$etag" ] && req download artifact_304 304 -H "If-None-Match: $etag" \
             "$base/v1/jobs/$id/artifacts/model.glb"; then
          [ -s "$body_file" ] && note unexpected "artifact_304: a body came with 304"
        fi
        req download artifact_other_etag 200 -H 'If-None-Match: "0000", W/"1111"' \
          "$base/v1/jobs/$id/artifacts/model.glb"
      fi
      req download artifact 200 "$base/v1/jobs/$id/artifacts/${names[RANDOM % ${#names[@]}]}"
    fi
    sleep 1.5
  done
}
browse_loop() {  # list pages (following next_cursor), a state filter, health, readiness, metrics
  set +e
  local cursor page
  while [ ! -e "$stop_file" ]; do
    cursor=
    for page in 1 2 3; do
      req browse list_page 200 "$base/v1/jobs?limit=5${cursor:+&cursor=$cursor}" || break
      read_body "$body_file"
      [[ $body =~ \"next_cursor\":\"([0-9]+)\" ]] || break
      cursor=${BASH_REMATCH[1]}
      : "$page"
    done
    req browse list_state 200 "$base/v1/jobs?state=succeeded&limit=10"
    req browse healthz 200 "$base/healthz"
    req browse readyz 200 "$base/readyz"
    req browse metrics 200 "$base/metrics"
    sleep 2
  done
}
# bad NAME STATUS CODE CURL_ARGS...: the answer must be STATUS, problem+json whose "status" is
# STATUS and whose "code" is CODE.
bad() {
  local name=$1 want=$2 want_code=$3 problem='' id
  shift 3
  req bad "bad_$name" "$code_any" "$@"
  [ "$code" = 000 ] && return
  read_body "$body_file"
  [ "$code" = "$want" ] || problem="HTTP $code (documented: $want)"
  if [[ $body =~ \"status\":([0-9]+) ]]; then
    [ "${BASH_REMATCH[1]}" = "$code" ] || problem+="${problem:+; }problem body says status ${BASH_REMATCH[1]} under HTTP $code"
  elif [ "$code" != 202 ]; then
    problem+="${problem:+; }no problem body"
  fi
  [[ $(header Content-Type) == application/problem+json* || $code == 202 ]] ||
    problem+="${problem:+; }Content-Type $(header Content-Type)"
  [[ $body == *"\"code\":\"$want_code\""* || $code == 202 ]] ||
    problem+="${problem:+; }code is not $want_code"
  [ -z "$problem" ] && return
  if [ "$code" = 202 ] && id=$(json_id); then  # the server took it as a job: cancel and track it
    register "$id" 0 stray
    problem+=" (job $id; canceled)"
  fi
  note bad_mismatch "$name: $problem: ${body:0:200}"
}
code_any=$(seq -s '|' 100 599)
bad_loop() {
  set +e; shopt -s nullglob
  local i=0 id good_params="params=$job_params;type=application/json"
  local unknown_id=0123456789abcdef0123456789abcdef
  while [ ! -e "$stop_file" ]; do
    case $((i % 26)) in
      0) bad content_not_image 422 invalid_image -F "content=@$fx/not_image.txt" \
           -F "style=@$style" -F "$good_params" "$base/v1/jobs" ;;
      1) bad content_truncated_jpeg 422 invalid_image -F "content=@$fx/truncated.jpg" \
           -F "style=@$style" -F "$good_params" "$base/v1/jobs" ;;
      2) bad style_corrupt_jpeg 422 invalid_image -F "content=@$content" \
           -F "style=@$fx/corrupt.jpg" -F "$good_params" "$base/v1/jobs" ;;
      3) bad content_truncated_png 422 invalid_image -F "content=@$fx/truncated.png" \
           -F "style=@$style" -F "$good_params" "$base/v1/jobs" ;;
      4) bad style_too_small 422 invalid_image -F "content=@$content" -F "style=@$fx/tiny.png" \
           -F "$good_params" "$base/v1/jobs" ;;
      5) bad params_bad_json 422 invalid_argument -F "content=@$content" -F "style=@$style" \
           -F 'params={"preset": "fast",;type=application/json' "$base/v1/jobs" ;;
      6) bad params_out_of_range 422 invalid_argument -F "content=@$content" -F "style=@$style" \
           -F 'params={"preset":"fast","view_size":32};type=application/json' "$base/v1/jobs" ;;
      7) bad params_not_power_of_two 422 invalid_argument -F "content=@$content" \
           -F "style=@$style" -F 'params={"texture_size":200};type=application/json' "$base/v1/jobs" ;;
      8) bad params_unknown_field 422 invalid_argument -F "content=@$content" -F "style=@$style" \
           -F 'params={"colour":"blue"};type=application/json' "$base/v1/jobs" ;;
      9) bad unknown_form_part 422 invalid_argument -F "content=@$content" -F "style=@$style" \
           -F "extra=@$fx/not_image.txt" "$base/v1/jobs" ;;
      10) bad missing_style 422 invalid_argument -F "content=@$content" -F "$good_params" \
            "$base/v1/jobs" ;;
      11) bad not_multipart 415 unsupported_media_type -H 'Content-Type: application/json' \
            --data '{"content":"grace_hopper.jpg"}' "$base/v1/jobs" ;;
      12) bad malformed_multipart 400 bad_request \
            -H 'Content-Type: multipart/form-data; boundary=soak' --data-binary 'no parts here' \
            "$base/v1/jobs" ;;
      13) bad upload_over_limit 413 payload_too_large -F "content=@$fx/over_upload.png" \
            -F "style=@$style" "$base/v1/jobs" ;;
      14) bad body_over_limit 413 payload_too_large -F "content=@$fx/over_body.png" \
            -F "style=@$style" "$base/v1/jobs" ;;
      15) bad bad_idempotency_key 422 invalid_argument -H "Idempotency-Key: $(printf '%0300d' 0)" \
            -F "content=@$content" -F "style=@$style" "$base/v1/jobs" ;;
      16) bad bad_job_id 404 not_found "$base/v1/jobs/not-a-job-id" ;;
      17) bad unknown_job 404 not_found "$base/v1/jobs/$unknown_id" ;;
      18) bad unknown_job_delete 404 not_found -X DELETE "$base/v1/jobs/$unknown_id" ;;
      19) bad unknown_job_events 404 not_found "$base/v1/jobs/$unknown_id/events" ;;
      20) id=$(pick_job succeeded)
          bad unknown_artifact 404 not_found "$base/v1/jobs/${id:-$unknown_id}/artifacts/model.obj" ;;
      21) id=$(pick_job succeeded)
          bad artifact_traversal 404 not_found --path-as-is \
            "$base/v1/jobs/${id:-$unknown_id}/artifacts/../../../jobs.db" ;;
      22) id=$(pick_job canceled)
          bad artifact_of_canceled 404 not_found "$base/v1/jobs/${id:-$unknown_id}/artifacts/model.glb" ;;
      23) bad list_bad_limit 422 invalid_argument "$base/v1/jobs?limit=0" ;;
      24) bad list_bad_cursor 422 invalid_argument "$base/v1/jobs?cursor=abc" ;;
      25) bad list_bad_state 422 invalid_argument "$base/v1/jobs?state=done" ;;
    esac
    i=$((i + 1))
    sleep 1.5
  done
}

# --- counts and rows -----------------------------------------------------------------------------
count_jobs() {  # sets accepted succeeded failed canceled live (strays are not counted)
  local f id seq kind
  accepted=0 succeeded=0 failed=0 canceled=0 live=0
  for f in "$st"/jobs/*.job; do
    id=${f##*/}; id=${id%.job}
    read -r seq kind <"$f"
    [ "$kind" = stray ] && continue
    accepted=$((accepted + 1))
    job_state "$id"
    case $state in
      succeeded) succeeded=$((succeeded + 1)) ;;
      failed) failed=$((failed + 1)) ;;
      canceled) canceled=$((canceled + 1)) ;;
      *) [ -e "$st/jobs/$id.deleted" ] || live=$((live + 1)) ;;
    esac
  done
}
# The memory and descriptor columns are the server's; with --distributed, the first worker's,
# followed by the first API replica's (api_rss, api_fds), the webhook calls received so far and
# the kills and restarts done.
columns=(minute rss_mib rss_min_mib rss_max_mib fds db_kib data_kib job_dirs requests accepted
         succeeded failed canceled live http_429 bad_mismatch unexpected http_5xx conn_err deaths)
heads=(minute rss min max fds db_KiB data_KiB dirs reqs acc ok fail canc live 429 bad unexp 5xx conn dead)
row_format='%-6s %7s %7s %7s %4s %6s %7s %4s %6s %5s %5s %4s %5s %4s %4s %4s %5s %4s %4s %4s'
if (( distributed )); then
  columns+=(api_rss_mib api_fds webhook_calls kills restarts)
  heads+=(api_rss api_fds hooks kill rest)
  row_format+=' %7s %7s %5s %4s %4s'
fi
printf '%s\n' "$(IFS=$'\t'; echo "${columns[*]}")" >"$out/soak.tsv"
# shellcheck disable=SC2059
print_header() { printf "$row_format\n" "${heads[@]}"; }
deaths=0 kills=0 restarts=0
declare -A row_rss_max row_fds row_rss row_api_rss row_api_fds
receiver_calls() { { curl -s --max-time 10 "$receiver/received" || true; } | { grep -o '"verified":' || true; } | wc -l; }
row() {  # row LABEL RSS_MIN_KIB RSS_MAX_KIB: measures now, prints and appends one row
  local label=$1 rss http5=0 r429 values url
  rss=$(rss_kib)
  count_jobs
  # 5xx by the servers' counters (a restarted replica's start from 0) or by the clients' own.
  while read -r url; do
    http5=$(( http5 + $(metric_sum '^portrait3d_http_requests_total.*status="5' "$url") ))
  done < <(if (( distributed )); then cat "$st/rotation"; else echo "$base"; fi)
  local client5; client5=$(count_status 500-599 "$st"/req.*)
  (( client5 > http5 )) && http5=$client5
  r429=$(count_status 429-429 "$st"/req.submit*)
  values=("$label" "$(mib "$rss")" "$(mib "${2:-$rss}")" "$(mib "${3:-$rss}")" "$(fd_count)"
          "$(db_kib)" "$(data_kib)" "$(job_dirs)" "$(lines "$st"/req.*)" "$accepted" "$succeeded"
          "$failed" "$canceled" "$live" "$r429" "$(lines "$out/bad_mismatch.log")"
          "$(lines "$out/unexpected.log")" "$http5" "$(lines "$out/conn_err.log")" "$deaths")
  if (( distributed )); then
    local api_rss api_fds
    api_rss=$(rss_kib "${proc_pid[api1]}") api_fds=$(fd_count "${proc_pid[api1]}")
    values+=("$(mib "$api_rss")" "$api_fds" "$(receiver_calls)" "$kills" "$restarts")
    row_api_rss[$label]=$api_rss row_api_fds[$label]=$api_fds
  fi
  # shellcheck disable=SC2059
  printf "$row_format\n" "${values[@]}"
  printf '%s\n' "$(IFS=$'\t'; echo "${values[*]}")" >>"$out/soak.tsv"
  row_rss[$label]=$rss row_rss_max[$label]=${3:-$rss} row_fds[$label]=${values[4]}
  last_http5=$http5
}

# --distributed: the disruptions, done by the main loop between its measurements.
running_jobs_of() {  # the jobs the worker process PID runs now (its name is host:PID:random)
  sql "SELECT id FROM jobs WHERE state = 'running' AND worker LIKE '%:$1:%'"
}
kill_worker() {  # SIGKILL to the second worker, mid-job if it gets one within 30 s; started again
  local pid=${proc_pid[worker2]} ids= deadline=$((EPOCHSECONDS + 30))
  while ids=$(running_jobs_of "$pid"); [ -z "$ids" ] && (( EPOCHSECONDS < deadline )); do sleep 0.5; done
  kill -KILL "$pid"
  wait "$pid" 2>/dev/null || true
  kills=$((kills + 1))
  echo "$EPOCHSECONDS" >>"$st/disruptions"
  [ -z "$ids" ] || printf '%s\n' $ids >>"$st/killed_jobs"
  printf 'soak:   %(%T)T SIGKILL to worker 2 (pid %s), %s\n' -1 "$pid" "$([ -n "$ids" ] && echo "mid-job $ids" || echo idle)"
  launch worker2
}
restart_api() {  # the second API replica out of the rotation, SIGTERM, started again, back in
  local pid=${proc_pid[api2]} rc=0 t=$EPOCHSECONDS
  put_file "$st/rotation" "$(api_of api1)"
  sleep 2  # what was sent to it before gets its answer (a load balancer's drain)
  kill -TERM "$pid"
  wait "$pid" || rc=$?
  (( rc == 0 )) || failures+=("API replica 2 exited with status $rc on SIGTERM")
  local stopped=$((EPOCHSECONDS - t))
  echo "$EPOCHSECONDS" >>"$st/disruptions"
  launch api2 "${proc_port[api2]}"
  wait_ready "$(api_of api2)" || failures+=("API replica 2 was not ready again within 20 s")
  put_file "$st/rotation" "$(api_of api1)"$'\n'"$(api_of api2)"
  restarts=$((restarts + 1))
  printf 'soak:   %(%T)T API replica 2 restarted: SIGTERM exit %s after %ss, in the rotation again after %ss\n' \
    -1 "$rc" "$stopped" "$((EPOCHSECONDS - t))"
}

if (( distributed )); then
  echo "soak: $minutes min against 2 API replicas ($(tr '\n' ' ' <"$st/rotation")) and 2 workers" \
       "(pids ${proc_pid[worker1]} ${proc_pid[worker2]}) on PostgreSQL, webhooks to $receiver; results in $out"
  echo "soak: SIGKILL to worker 2 every ${kill_every_s}s, API replica 2 restarted every ${restart_every_s}s;" \
       "the rules hold worker 1 (the rss and fds columns) and API replica 1 (api_rss, api_fds)"
else
  echo "soak: $minutes min against $base (pid $server_pid), data in $data, results in $out"
fi
echo "soak: retention ${retention_s}s; the janitor runs every ${janitor_s}s (retention / 4, at most 60 s)," \
     "so a finished job's files go ${retention_s}-$((retention_s + janitor_s))s after it ended"
echo "soak: queue $queue_size, a submission every ${submit_every}s (skipped while the queue holds" \
     ">= $((queue_size - 1))), a burst of $((queue_size + 2)) each minute; params $job_params"
print_header
base_fds=$(fd_count) base_data=$(data_kib) base_db=$(db_kib) base_rss=$(rss_kib)
(( distributed )) && base_api_fds=$(fd_count "${proc_pid[api1]}") base_db_top=$(db_top)
row 0

submit_loop & loop_pids+=($!)
poll_loop & loop_pids+=($!)
delete_loop & loop_pids+=($!)
events_loop & loop_pids+=($!)
download_loop & loop_pids+=($!)
browse_loop & loop_pids+=($!)
bad_loop & loop_pids+=($!)
loop_names=(submit poll delete events download browse bad)

failures=()
t0=$EPOCHSECONDS
next_kill=$((t0 + kill_every_s)) next_restart=$((t0 + restart_every_s))
for ((m = 1; m <= minutes; ++m)); do
  lo=999999999 hi=0
  while (( EPOCHSECONDS < t0 + 60 * m )); do
    if ! server_alive; then deaths=1; break 2; fi
    if (( distributed && EPOCHSECONDS >= next_kill )); then kill_worker; next_kill=$((next_kill + kill_every_s)); fi
    if (( distributed && EPOCHSECONDS >= next_restart )); then
      restart_api
      next_restart=$((next_restart + restart_every_s))
    fi
    r=$(rss_kib); (( r < lo )) && lo=$r; (( r > hi )) && hi=$r
    sleep 1
  done
  row "$m" "$lo" "$hi"
  for i in "${!loop_pids[@]}"; do
    kill -0 "${loop_pids[i]}" 2>/dev/null || failures+=("the ${loop_names[i]} loop died (a bug of this script)")
  done
  (( ${#failures[@]} == 0 )) || break
done

# --- the end: stop traffic, drain, wait for retention ------------------------------------------
touch "$stop_file"
for pid in "${loop_pids[@]}"; do wait "$pid" 2>/dev/null || true; done
loop_pids=()
if (( deaths )); then
  row died
  failures+=("the server died (see $out/serve.log)")
else
  echo "soak: traffic stopped; waiting for every accepted job to end (at most ${drain_s}s)"
  deadline=$((EPOCHSECONDS + drain_s))
  set +e
  while pending=$(poll_once drain); (( pending > 0 )) && (( EPOCHSECONDS < deadline )); do
    server_alive || break
    sleep 1
  done
  set -e
  drained_at=$EPOCHSECONDS
  server_alive || { deaths=1; failures+=("the server died while draining"); }
  row drain
  # Every accepted job: ended (succeeded, failed, canceled) or deleted by us.
  stuck=() lost=() bad_cancel=() failed_jobs=() cancel_late=0
  for f in "$st"/jobs/*.job; do
    id=${f##*/}; id=${id%.job}
    read -r seq kind <"$f"
    job_state "$id"
    cancel_code=
    [ -e "$st/jobs/$id.cancel" ] && read -r cancel_code _ <"$st/jobs/$id.cancel"
    if [ -e "$st/jobs/$id.deleted" ]; then continue; fi
    case $state in
      lost) lost+=("$id") ;;
      succeeded|failed|canceled) ;;
      *) stuck+=("$id:$state") ;;
    esac
    [ "$state" = failed ] && [ "$kind" != stray ] && failed_jobs+=("$id:${err:-?}")
    # A cancel answered 200 ended it at once; 202 asked a running job to stop.
    case $cancel_code in
      200) [ "$state" = canceled ] || bad_cancel+=("$id:200->$state") ;;
      202) case $state in canceled) ;; succeeded) cancel_late=$((cancel_late + 1)) ;;
             *) bad_cancel+=("$id:202->$state") ;; esac ;;
    esac
    if [ "$state" = canceled ] && [ -e "$data/jobs/$id" ]; then
      bad_cancel+=("$id:canceled-with-files")
    fi
  done
  (( ${#stuck[@]} == 0 )) || failures+=("${#stuck[@]} jobs did not end within ${drain_s}s: ${stuck[*]:0:5}")
  (( ${#lost[@]} == 0 )) || failures+=("${#lost[@]} accepted jobs vanished: ${lost[*]:0:5}")
  (( ${#bad_cancel[@]} == 0 )) || failures+=("cancels not honoured: ${bad_cancel[*]:0:5}")
  (( ${#failed_jobs[@]} == 0 )) || failures+=("${#failed_jobs[@]} good jobs failed: ${failed_jobs[*]:0:5}")

  if (( distributed )); then
    # A job its worker died under runs again elsewhere: it succeeds on its second attempt (or
    # the traffic canceled or deleted it), as the poller saw it end.
    killed_n=0 killed_done=0 killed_gone=0 killed_bad=()
    while read -r id; do
      killed_n=$((killed_n + 1))
      job_state "$id"
      kattempts=?
      [ -e "$st/jobs/$id.attempts" ] && read -r kattempts <"$st/jobs/$id.attempts"
      if [[ $state == canceled || ( $state == succeeded && $kattempts == 2 ) ]]; then
        killed_done=$((killed_done + 1))
      elif [ -e "$st/jobs/$id.deleted" ] && ! is_terminal "$state"; then
        killed_gone=$((killed_gone + 1))
      else
        killed_bad+=("$id:$state/attempts=$kattempts")
      fi
    done < <(cat_files "$st/killed_jobs")
    echo "soak: $kills SIGKILLs to worker 2 hit $killed_n running jobs: $killed_done ended (succeeded" \
         "on attempt 2, or canceled), $killed_gone were deleted by the traffic before they ended"
    (( ${#killed_bad[@]} == 0 )) ||
      failures+=("jobs killed mid-run did not succeed on their second attempt: ${killed_bad[*]:0:5}")
    # Webhooks: every job seen ended got its completed call (a succeeded one its start call too),
    # each verified, none twice but around a kill or restart. Retries may still be due.
    for f in "$st"/jobs/*.job; do
      id=${f##*/}; id=${id%.job}
      read -r seq kind <"$f"
      job_state "$id"
      [ "$kind" != stray ] && is_terminal "$state" && echo "$id $state"
    done >"$work/ended_jobs"
    echo "soak: checking the webhook calls (waiting up to 120 s for retries)"
    if node "$root/server/bench/soak_webhooks.mjs" "$receiver" "$work/ended_jobs" "$st/disruptions" 120 \
         >"$out/webhooks.log" 2>&1; then
      echo "soak: webhooks: $(head -n 1 "$out/webhooks.log")"
    else
      sed 's/^/soak:   /' "$out/webhooks.log"
      failures+=("webhooks: $(grep -c '^problem' "$out/webhooks.log") problems ($out/webhooks.log)")
    fi
    for name in api1 worker1; do
      echo "soak: $name's webhook counters: $(metric_sum '^portrait3d_webhook_deliveries_total' \
        "http://127.0.0.1:${proc_port[$name]}") delivered, $(metric_sum '^portrait3d_webhook_retries_total' \
        "http://127.0.0.1:${proc_port[$name]}") retried, $(metric_sum '^portrait3d_webhook_failures_total' \
        "http://127.0.0.1:${proc_port[$name]}") failed"
    done
  fi

  # Retention: every finished job, its row and its folder go within retention + janitor period.
  wait_s=$((retention_s + janitor_s + 30))
  echo "soak: waiting up to ${wait_s}s for retention to delete every job"
  deadline=$((drained_at + wait_s)) listed=-1 next_note=$((EPOCHSECONDS + 30))
  while (( EPOCHSECONDS < deadline )) && server_alive; do
    dirs=$(job_dirs)
    listed=$({ curl -s --max-time 10 "$(api_url)/v1/jobs?limit=100" || true; } | { grep -o '"id":"' || true; } | wc -l)
    rows=
    (( distributed )) && rows=$(store_rows)
    (( dirs == 0 && listed == 0 && ${rows:-0} == 0 )) && break
    if (( EPOCHSECONDS >= next_note )); then
      echo "soak:   $dirs job folders, $listed jobs listed${rows:+, $rows rows in the database}," \
           "$((deadline - EPOCHSECONDS))s left"
      next_note=$((EPOCHSECONDS + 30))
    fi
    sleep 5
  done
  server_alive || { deaths=1; failures+=("the server died while waiting for retention"); }
  sleep 2  # let the last requests' connections close
  row idle
  if (( distributed )); then
    # Autovacuum frees the deleted rows and gives back the empty pages at a table's end; it
    # looks every minute (autovacuum_naptime). Index pages are kept for reuse, never given back:
    # the files' TOAST index stays as large as the most files retention held at once (1.8 MiB
    # after a 3-minute run with 30 s retention; the whole database 4.3 MiB over its start after a
    # 30-minute one with 120 s, 2026-12-22), so the slack is twice that, not a fixed leak.
    (( rows == 0 )) || failures+=("$rows rows (jobs, files, deliveries) left in the database after retention")
    deadline=$((EPOCHSECONDS + 150))
    while idle_db=$(db_kib); (( idle_db > base_db + db_slack_kib && EPOCHSECONDS < deadline )); do sleep 5; done
    peak_db=$(cut -f 6 "$out/soak.tsv" | sort -n | tail -n 1)
    echo "soak: the database once idle: $idle_db KiB; at the start $base_db KiB, at most $peak_db KiB during the run"
    echo "soak: its largest relations (KiB) at the start: $base_db_top"
    echo "soak: and once idle: $(db_top)"
    (( idle_db <= base_db + db_slack_kib )) ||
      failures+=("database ${idle_db} KiB once idle, baseline ${base_db} KiB (+${db_slack_kib} allowed)")
  else
    db_files=
    for f in jobs.db jobs.db-wal jobs.db-shm; do
      [ -e "$data/$f" ] && db_files+="${db_files:+, }$f $(( ($(stat -c %s "$data/$f") + 1023) / 1024 )) KiB"
    done
    echo "soak: the job store once idle: $db_files (SQLite keeps freed pages and the WAL file's size)"
  fi

  last=$minutes
  while (( last > 0 )) && [ -z "${row_fds[$last]:-}" ]; do last=$((last - 1)); done
  idle_fds=${row_fds[idle]} idle_rss=${row_rss[idle]}
  (( listed == 0 )) || failures+=("$listed jobs still listed after retention")
  (( $(job_dirs) == 0 )) || failures+=("$(job_dirs) job folders left after retention")
  idle_data=$(data_kib)
  (( idle_data <= base_data + disk_slack_kib )) ||
    failures+=("data folder (without jobs.db*) ${idle_data} KiB, baseline ${base_data} KiB (+${disk_slack_kib} allowed)")
  (( idle_fds <= base_fds + fd_slack )) ||
    failures+=("idle descriptors $idle_fds, baseline $base_fds (+$fd_slack allowed)")
  if (( last >= 1 )); then
    (( row_fds[$last] <= row_fds[1] + fd_traffic_slack )) ||
      failures+=("descriptors at minute $last ${row_fds[$last]}, at minute 1 ${row_fds[1]} (+$fd_traffic_slack allowed)")
    # The warm-up: the first jobs add about 235 MiB once (torch's caches, the allocator's arenas)
    # to the 252 MiB of the loaded models, and the arenas keep filling their 128 MiB top pad
    # (pipeline/core/process_setup.cc) for minutes: a 30-minute run on 2 cores climbed for about
    # 10 (2026-12-21), a 3-minute one settled in minute 1 (+10 MiB over minutes 2-3,
    # 2026-12-16). After it each minute's peak (a job running) and the idle end stay near the
    # warm-up's last peak. 32 MiB is 3 times the drift of short runs and flags a leak of 1 MiB a
    # job (about 34 jobs after minute 1 of a 3-minute run; longer runs catch smaller leaks).
    warm=$(( warmup_min < last ? warmup_min : last ))
    growth=$(( (row_rss_max[$last] - row_rss_max[$warm]) / 1024 ))
    idle_growth=$(( (idle_rss - row_rss_max[$warm]) / 1024 ))
    (( growth <= rss_growth_mib )) ||
      failures+=("peak resident memory grew ${growth} MiB from minute $warm (the warm-up's end) to minute $last (${rss_growth_mib} allowed)")
    (( idle_growth <= rss_growth_mib )) ||
      failures+=("idle resident memory ${idle_growth} MiB over minute $warm's peak (${rss_growth_mib} allowed)")
    echo "soak: resident memory peak $(mib "${row_rss_max[1]}") MiB at minute 1," \
         "$(mib "${row_rss_max[$warm]}") at minute $warm (the warm-up's end), $(mib "${row_rss_max[$last]}")" \
         "at minute $last, $(mib "$idle_rss") idle"
    if (( distributed )); then  # the surviving API replica: the same rules (its rows' samples)
      api_growth=$(( (row_api_rss[$last] - row_api_rss[$warm]) / 1024 ))
      api_idle_growth=$(( (row_api_rss[idle] - row_api_rss[$warm]) / 1024 ))
      (( api_growth <= rss_growth_mib && api_idle_growth <= rss_growth_mib )) ||
        failures+=("API replica 1's resident memory grew ${api_growth} MiB from minute $warm to minute $last, idle ${api_idle_growth} MiB (${rss_growth_mib} allowed)")
      (( row_api_fds[idle] <= base_api_fds + fd_slack )) ||
        failures+=("API replica 1's idle descriptors ${row_api_fds[idle]}, baseline $base_api_fds (+$fd_slack allowed)")
      echo "soak: API replica 1's resident memory $(mib "${row_api_rss[1]}") MiB at minute 1," \
           "$(mib "${row_api_rss[$warm]}") at minute $warm, $(mib "${row_api_rss[$last]}") at minute $last," \
           "$(mib "${row_api_rss[idle]}") idle; descriptors $base_api_fds at the start, ${row_api_fds[idle]} idle"
    fi
  fi
fi

(( last_http5 == 0 )) || failures+=("$last_http5 answers were 5xx")
logs=("$out/serve.log")
(( distributed )) && logs=("$out"/api[12].*.log "$out"/worker[12].*.log)
log_errors=$({ cat "${logs[@]}" | grep -cE '"level":"(error|critical)"' || true; })
(( log_errors == 0 )) || failures+=("the servers logged $log_errors errors (${logs[*]})")
[ ! -s "$out/bad_mismatch.log" ] || failures+=("$(lines "$out/bad_mismatch.log") bad requests got another answer than documented ($out/bad_mismatch.log)")
[ ! -s "$out/unexpected.log" ] || failures+=("$(lines "$out/unexpected.log") unexpected answers to good requests ($out/unexpected.log)")
[ ! -s "$out/conn_err.log" ] || failures+=("$(lines "$out/conn_err.log") requests got no answer ($out/conn_err.log)")

# --- SIGTERM: the server must stop and exit 0 --------------------------------------------------
if (( distributed )); then
  for name in api1 api2 worker1 worker2; do
    pid=${proc_pid[$name]} stop_started=$EPOCHSECONDS rc=0
    if pid_alive "$pid"; then
      kill -TERM "$pid"
      wait "$pid" || rc=$?
      echo "soak: SIGTERM: $name exited with status $rc after $((EPOCHSECONDS - stop_started))s"
      (( rc == 0 )) || failures+=("$name exited with status $rc on SIGTERM")
    else
      wait "$pid" || rc=$?
      echo "soak: $name had already exited (status $rc)"
    fi
    proc_pid[$name]=
  done
  server_pid=
elif server_alive; then
  kill -TERM "$server_pid"
  stop_started=$EPOCHSECONDS
  rc=0; wait "$server_pid" || rc=$?
  server_pid=
  echo "soak: SIGTERM: the server exited with status $rc after $((EPOCHSECONDS - stop_started))s"
  (( rc == 0 )) || failures+=("the server exited with status $rc on SIGTERM")
else
  rc=0; wait "$server_pid" || rc=$?
  server_pid=
  echo "soak: the server had already exited (status $rc)"
fi

cat_files "$st"/req.* | awk '{ n[$1 " " $2]++ } END { for (k in n) print k, n[k] }' | sort >"$out/requests.txt"
echo "soak: baseline: ${base_rss:+$(mib "$base_rss") MiB resident, }$base_fds descriptors," \
     "data ${base_data} KiB, job store ${base_db} KiB; table: $out/soak.tsv"
echo "soak: requests by name and status ($out/requests.txt):"
awk '{ item = $1 " " $2 "=" $3
       if (length(line) + length(item) > 92) { print "soak:   " line ","; line = "" }
       line = line (line == "" ? "" : ", ") item }
     END { if (line != "") print "soak:   " line }' "$out/requests.txt"
echo "soak: $(lines "$st"/skipped) paced submissions skipped while the queue was nearly full;" \
     "${cancel_late:-0} cancels came as the job finished (it stayed succeeded)"
if (( ${#failures[@]} == 0 )); then
  echo "soak: PASS ($minutes min, ${accepted:-0} jobs accepted: ${succeeded:-0} succeeded," \
       "${canceled:-0} canceled, ${failed:-0} failed; no 5xx; disk and descriptors back to baseline)"
else
  echo "soak: FAIL"
  for f in "${failures[@]}"; do echo "soak:   - $f"; done
  exit 1
fi
