#!/usr/bin/env bash
# docker/test.sh: runs docker/compose.yaml for real and flies it from the host.
#
# Engine: Docker (`docker compose`) when a Docker engine answers, else Podman with
# podman-compose (installed with apt-get when missing; root). No registry is needed: the image is
# the Dockerfile's `runtime` stage, with this checkout's release binaries standing in for the
# builder stage (--build-context builder=...) and, when debian:bookworm-slim cannot be pulled, a
# Debian bookworm base made with debootstrap (minbase) and imported. The compose file is the one
# users run, with the test's image tag (`up --no-build`), project name and host port.
#
# Asserts with pymavlink from the host (docker/gcs_check.py): HEARTBEAT through the published
# port, roll following MAV_CMD_USER_1 bank setpoints, both health checks, a PARAM_SET that
# survives `restart cfbs` (read back over MAVLink and from the volume's file), link-lost status
# with `sim` stopped, then a clean `down`. Everything it started is removed on exit, also on failure.
set -euo pipefail
cd "$(dirname "$0")/.."
. docker/lib.sh
started=$(date +%s)

log() { printf 'docker/test.sh: %s\n' "$*"; }

work=$(mktemp -d /tmp/cfbs-docker-test.XXXXXX)
project="cfbs-test-$$"
export CFBS_IMAGE="localhost/cfbs-test:$$"
export CFBS_GCS_BIND=127.0.0.1
base=docker.io/library/debian:bookworm-slim
made_base=
engine=
compose=(true)

cleanup() {
  local rc=$?
  set +e
  if [ -z "$engine" ]; then
    rm -rf "$work"
    exit "$rc"
  fi
  if [ "$rc" != 0 ]; then
    log "FAILED (exit $rc); container logs:"
    for s in cfbs sim; do
      c=$(container "$s" 2> /dev/null)
      [ -n "$c" ] && { echo "--- $s"; $engine logs --tail 40 "$c" 2>&1; }
    done
  fi
  "${compose[@]}" down -v > "$work/down.log" 2>&1
  # podman-compose 1.0 leaves the network and, with `down -v` after a failed `up`, maybe the volume.
  $engine ps -aq --filter "label=com.docker.compose.project=$project" | xargs -r $engine rm -f > /dev/null 2>&1
  $engine network rm "${project}_flight" > /dev/null 2>&1
  $engine volume rm "${project}_cfbs-params" > /dev/null 2>&1
  $engine rmi -f "$CFBS_IMAGE" > /dev/null 2>&1
  [ -n "$made_base" ] && $engine rmi -f "$made_base" > /dev/null 2>&1
  rm -rf "$work"
  exit "$rc"
}
on_exit cleanup

# --- engine -------------------------------------------------------------------------------
if command -v docker > /dev/null && docker info > /dev/null 2>&1 && docker compose version > /dev/null 2>&1; then
  engine=docker
  compose=(docker compose -p "$project" -f docker/compose.yaml)
else
  engine=podman
  # netavark + aardvark-dns: the network backend whose DNS resolves compose service names
  # (Debian's podman 4.3 falls back on CNI without them, and CNI has no DNS here). netavark 1.4
  # sets up the bridge with iptables and fails "No such file or directory" without it: a
  # --no-install-recommends install on a machine without iptables (seen on CI) lacks it.
  install_missing docker/test.sh podman runc podman-compose netavark aardvark-dns iptables
  if [ -z "${CONTAINERS_CONF:-}" ]; then
    # crun refuses hybrid cgroups here; without the ulimits setrlimit fails (NOTES.md).
    cat > "$work/containers.conf" << 'EOF'
[containers]
default_ulimits = ["nofile=1024:1024", "nproc=1024:1024"]
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
[network]
network_backend = "netavark"
EOF
    export CONTAINERS_CONF="$work/containers.conf"
  fi
  compose=(podman-compose -p "$project" -f docker/compose.yaml)
fi
log "engine: $engine"


container() { $engine ps -aq --filter "label=com.docker.compose.project=$project" --filter "label=com.docker.compose.service=$1"; }

# --- Python with pymavlink ------------------------------------------------------------------
if [ -x .venv/bin/python ] && .venv/bin/python -c 'import pymavlink' 2> /dev/null; then
  py=.venv/bin/python
else
  python3 -m venv "$work/venv"
  "$work/venv/bin/pip" install --quiet --disable-pip-version-check "$(grep -i '^pymavlink' scripts/requirements.txt)"
  py="$work/venv/bin/python"
fi

# --- the image: the runtime stage, from local parts ------------------------------------------
cargo build --release --locked --workspace --bins --quiet
mkdir -p "$work/binaries/out/usr/local/bin"
cp target/release/cfbs target/release/sim-bridge "$work/binaries/out/usr/local/bin/"
t0=$(date +%s.%N)
if ! $engine image inspect "$base" > /dev/null 2>&1 && ! timeout 300 $engine pull -q "$base" > /dev/null 2>&1; then
  install_missing docker/test.sh debootstrap
  mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
  log "no $base to pull: a Debian bookworm base with debootstrap from $mirror"
  debootstrap --variant=minbase bookworm "$work/debian" "$mirror" > "$work/debootstrap.log" 2>&1 \
    || { tail -n 20 "$work/debootstrap.log"; exit 1; }
  rm -rf "$work"/debian/var/cache/apt/* "$work"/debian/var/lib/apt/lists/* "$work"/debian/usr/share/{doc,man,locale}/*
  made_base="localhost/cfbs-test-debian:$$"
  tar -C "$work/debian" -c . | $engine import -q - "$made_base" > /dev/null
  base=$made_base
fi
t1=$(date +%s.%N)
$engine build -q -f docker/Dockerfile --target runtime --build-arg RUNTIME_BASE="$base" \
  --build-context builder="$work/binaries" -t "$CFBS_IMAGE" . > "$work/build.log" 2>&1 || { cat "$work/build.log"; exit 1; }
t2=$(date +%s.%N)
size=$($engine image inspect -f '{{.Size}}' "$CFBS_IMAGE")
base_size=$($engine image inspect -f '{{.Size}}' "$base")
log "image $CFBS_IMAGE (runtime stage on $base): $((size / 1000000)) MB, of which the base $((base_size / 1000000)) MB;" \
  "base $(seconds_between "$t0" "$t1") s, build $(seconds_between "$t1" "$t2") s"

# a free UDP port on the host for the published ground-station port
CFBS_GCS_PORT=$($py -c 'import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export CFBS_GCS_PORT

# --- up, fly, tune, restart, lose the link, down ----------------------------------------------
CFBS_UP_EPOCH=$(date +%s.%N)
export CFBS_UP_EPOCH
"${compose[@]}" up -d --no-build cfbs sim > "$work/up.log" 2>&1 || { cat "$work/up.log"; exit 1; }
log "up: cfbs and sim; ground stations at udp 127.0.0.1:$CFBS_GCS_PORT"

$py docker/gcs_check.py "$CFBS_GCS_PORT" flight

# health checks: Docker runs them on its own; Podman without systemd only when asked
health() {
  local c
  c=$(container "$1")
  if [ "$engine" = podman ]; then
    podman healthcheck run "$c" > /dev/null && echo healthy || echo unhealthy
  else
    for _ in $(seq 60); do
      s=$(docker inspect -f '{{.State.Health.Status}}' "$c")
      [ "$s" != starting ] && break
      sleep 1
    done
    echo "$s"
  fi
}
for s in cfbs sim; do
  h=$(health "$s")
  [ "$h" = healthy ] || { log "health check of $s: $h"; exit 1; }
  log "health check of $s: healthy"
done

param=CFBS_K1_A
value=11.5
$py docker/gcs_check.py "$CFBS_GCS_PORT" param-set "$param" "$value"
"${compose[@]}" restart cfbs > "$work/restart.log" 2>&1 || { cat "$work/restart.log"; exit 1; }
log "restarted cfbs"
$py docker/gcs_check.py "$CFBS_GCS_PORT" param-get "$param" "$value"
volume_dir=$($engine volume inspect -f '{{.Mountpoint}}' "${project}_cfbs-params")
grep -Eq "^$param *= *$value\b" "$volume_dir/params.toml" || { log "$param = $value is not in the volume's params.toml"; exit 1; }
log "the volume's params.toml has $param = $value"

"${compose[@]}" stop sim > "$work/stop.log" 2>&1 || { cat "$work/stop.log"; exit 1; }
log "stopped sim"
$py docker/gcs_check.py "$CFBS_GCS_PORT" link-lost

"${compose[@]}" down -v > "$work/down.log" 2>&1 || { cat "$work/down.log"; exit 1; }
left=$($engine ps -aq --filter "label=com.docker.compose.project=$project")
[ -z "$left" ] || { log "containers left after down: $left"; exit 1; }
log "down: no container left"
log "passed in $(($(date +%s) - started)) s"
