#!/usr/bin/env bash
# docker/slurm/test.sh: the quick campaign on a real one-node Slurm cluster, and through the
# Kubernetes manifests' command lines.
#
# Starts munged, slurmctld and slurmd (Debian's munge and slurm-wlm, installed with apt-get when
# missing; root) with a generated config in a temporary folder (own ports and munge socket, no
# systemd), submits params/campaigns/quick.toml as 4 array shards plus an afterok merge job
# (docker/slurm/submit.sh), and asserts the merged summary.json is byte-identical to a single
# `cfbs campaign run`. Then the Kubernetes path: the containers' command lines of
# docker/k8s/campaign-job.yaml (the Indexed Job, once per JOB_COMPLETION_INDEX, set as the Job
# controller sets it) and campaign-merge.yaml, run with the image's paths mapped to this
# checkout; the same byte-identical check. Stops every daemon it started (by pid) and removes
# its folder, also on failure.
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$PWD
. docker/lib.sh
started=$(date +%s)
log() { printf 'docker/slurm/test.sh: %s\n' "$*"; }

campaign=params/campaigns/quick.toml
shards=4
cargo build --release --locked --bin cfbs --quiet
cfbs="$root/target/release/cfbs"
if [ "$(id -u)" != 0 ]; then
  log "needs root (slurmd runs jobs as their user; munged and the apt-get install too)"
  exit 1
fi
install_missing docker/slurm/test.sh slurm-wlm munge python3-yaml

work=$(mktemp -d /tmp/cfbs-slurm-test.XXXXXX)
chmod 0755 "$work"
pids=()
cleanup() {
  local rc=$?
  set +e
  if [ "$rc" != 0 ]; then
    log "FAILED (exit $rc)"
    for f in "$work"/slurmctld.log "$work"/slurmd.log "$work"/munged.log "$work"/out/slurm-*.out; do
      [ -f "$f" ] && { echo "--- $f"; tail -n 30 "$f"; }
    done
  fi
  [ -n "${SLURM_CONF:-}" ] && scancel --quiet --user=root > /dev/null 2>&1
  # stop the daemons this script started, newest first, by pid
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    kill "${pids[i]}" 2> /dev/null
  done
  for pid in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2> /dev/null || break; sleep 0.1; done
    kill -9 "$pid" 2> /dev/null
  done
  rm -rf "$work"
  exit "$rc"
}
on_exit cleanup

free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

# --- munge -----------------------------------------------------------------------------------
mkdir -p "$work/munge"
chmod 0700 "$work/munge"
dd if=/dev/urandom of="$work/munge/munge.key" bs=1024 count=1 status=none
chmod 0400 "$work/munge/munge.key"
munged --foreground --force --key-file="$work/munge/munge.key" --socket="$work/munge/munge.sock" \
  --pid-file="$work/munge/munged.pid" --seed-file="$work/munge/munge.seed" --log-file="$work/munged.log" 2> "$work/munged.stderr" &
pids+=($!)
for _ in $(seq 50); do [ -S "$work/munge/munge.sock" ] && break; sleep 0.1; done
munge --socket="$work/munge/munge.sock" -n | unmunge --socket="$work/munge/munge.sock" > /dev/null
log "munged up"

# --- slurm.conf ------------------------------------------------------------------------------
node=$(hostname -s)
mkdir -p "$work/state" "$work/spool" "$work/out"
cat > "$work/slurm.conf" << EOF
ClusterName=cfbstest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket=$work/munge/munge.sock
CredType=cred/munge
StateSaveLocation=$work/state
SlurmdSpoolDir=$work/spool
SlurmctldPidFile=$work/slurmctld.pid
SlurmdPidFile=$work/slurmd.pid
SlurmctldLogFile=$work/slurmctld.log
SlurmdLogFile=$work/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
NodeName=$node NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=1000 State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=60 State=UP
EOF
export SLURM_CONF="$work/slurm.conf"

slurmctld -D -i -f "$SLURM_CONF" > "$work/slurmctld.stdout" 2>&1 &
pids+=($!)
slurmd -D -N "$node" -f "$SLURM_CONF" > "$work/slurmd.stdout" 2>&1 &
pids+=($!)
for _ in $(seq 100); do
  state=$(sinfo -h -N -o '%t' 2> /dev/null | head -n1 || true)
  [ "$state" = idle ] && break
  sleep 0.2
done
[ "$state" = idle ] || { log "the node did not come up (state '${state:-none}')"; exit 1; }
log "slurmctld and slurmd up: node $node idle, $(nproc) CPUs"

# --- the campaign: single process, then 4 shards + merge on Slurm ---------------------------
t0=$(date +%s.%N)
"$cfbs" campaign run "$campaign" --out "$work/single" > "$work/single.log" 2>&1 || { cat "$work/single.log"; exit 1; }
t1=$(date +%s.%N)

out="$work/out"
read -r run_job merge_job < <(CFBS="$cfbs" docker/slurm/submit.sh "$campaign" "$out" "$shards" --chdir="$root")
log "submitted array job $run_job ($shards shards) and merge job $merge_job (afterok)"
for _ in $(seq 1800); do
  [ -z "$(squeue -h -j "$run_job,$merge_job" 2> /dev/null)" ] && break
  sleep 0.2
done
t2=$(date +%s.%N)
[ -z "$(squeue -h -j "$run_job,$merge_job" 2> /dev/null)" ] || { log "jobs still queued after 6 min"; exit 1; }
for s in $(seq 0 $((shards - 1))); do
  [ -s "$out/shard-$s/runs.jsonl" ] || { log "shard $s wrote no runs.jsonl"; exit 1; }
done
[ -f "$out/merged/summary.json" ] || { log "the merge job wrote no summary.json"; exit 1; }
cmp "$work/single/summary.json" "$out/merged/summary.json" \
  || { log "merged summary differs from the single-process run"; diff "$work/single/summary.json" "$out/merged/summary.json" | head -20; exit 1; }
rows_single=$(wc -l < "$work/single/runs.jsonl")
rows_shards=$(cat "$out"/shard-*/runs.jsonl | wc -l)
[ "$rows_single" = "$rows_shards" ] || { log "runs.jsonl rows: $rows_single single, $rows_shards in the shards"; exit 1; }
log "merged summary.json is byte-identical to the single-process run ($rows_single runs.jsonl rows)"
log "wall time: single process (--jobs $(nproc)) $(seconds_between "$t0" "$t1") s;" \
  "Slurm, $shards shards + merge, submit to done $(seconds_between "$t1" "$t2") s"

# --- the Kubernetes manifests' command lines --------------------------------------------------
# Image paths → this checkout: /usr/share/cfbs/ → the repository, /data → a folder, `cfbs` → the
# binary; $(JOB_COMPLETION_INDEX) is expanded from the container's environment as the kubelet does.
k8s_cmd() { # <manifest> <index or ""> : one argument per line (completions first for the Job)
  /usr/bin/python3 - "$@" << 'PY'
import sys, yaml
docs = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d and d.get("kind") == "Job"]
assert len(docs) == 1, "one Job per manifest"
job = docs[0]
spec = job["spec"]
(c,) = spec["template"]["spec"]["containers"]
argv = c["command"] + c["args"]
if spec.get("completionMode") == "Indexed":
    n = spec["completions"]
    assert spec.get("parallelism", 1) <= n
    assert argv[argv.index("--shard-count") + 1] == str(n), "--shard-count must equal completions"
    print(n)
for a in argv:
    print(a.replace("$(JOB_COMPLETION_INDEX)", sys.argv[2]))
PY
}
map_paths() { sed -e "s|^cfbs\$|$cfbs|" -e "s|^/usr/share/cfbs/|$root/|" -e "s|^/data/|$work/k8s/|"; }
mkdir -p "$work/k8s"
# sed reads to the end of the output: `head -n1` would exit first and break python's pipe (EPIPE,
# a failure under pipefail, seen once in CI)
completions=$(k8s_cmd docker/k8s/campaign-job.yaml 0 | sed -n 1p)
t3=$(date +%s.%N)
for ((i = 0; i < completions; i++)); do
  mapfile -t argv < <(k8s_cmd docker/k8s/campaign-job.yaml "$i" | tail -n +2 | map_paths)
  env JOB_COMPLETION_INDEX="$i" "${argv[@]}" > "$work/k8s/shard-$i.log" 2>&1 || { cat "$work/k8s/shard-$i.log"; exit 1; }
done
mapfile -t argv < <(k8s_cmd docker/k8s/campaign-merge.yaml "" | map_paths)
"${argv[@]}" > "$work/k8s/merge.log" 2>&1 || { cat "$work/k8s/merge.log"; exit 1; }
t4=$(date +%s.%N)
cmp "$work/single/summary.json" "$work/k8s/out/merged/summary.json" \
  || { log "the Kubernetes manifests' merged summary differs from the single-process run"; exit 1; }
log "Kubernetes Indexed Job command lines ($completions indices, JOB_COMPLETION_INDEX) + merge:" \
  "summary.json byte-identical ($(seconds_between "$t3" "$t4") s, one index after another)"
log "passed in $(($(date +%s) - started)) s"
