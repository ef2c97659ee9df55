#!/usr/bin/env bash
# A real SLURM on this one machine: installs Debian's slurm-wlm and munge if needed,
# starts munged, slurmctld and slurmd (private config, state, sockets and ports under
# a temporary directory), submits examples/plans/tiny.toml as a 4-task job array
# through examples/slurm/ensemble.sbatch, waits, merges, and checks that the merged
# files are byte-identical to an unsharded local run. Stops the daemons it started,
# by their PIDs. Needs root (apt-get, daemons). When SLURM cannot be had it prints
# "skipped: <why>" and exits 0, unless TANGLEKIT_REQUIRE_SLURM=1 (CI), which makes a
# skip a failure.
set -euo pipefail
cd "$(dirname "$0")/../.."
REPO=$(pwd)

skip() {
  if [ "${TANGLEKIT_REQUIRE_SLURM:-0}" = 1 ]; then
    echo "tests/slurm/run.sh: FAILED: $1 (TANGLEKIT_REQUIRE_SLURM=1 forbids skipping)" >&2
    exit 1
  fi
  echo "skipped: $1"
  exit 0
}

[ "$(id -u)" = 0 ] || skip "needs root to install packages and start slurmctld, slurmd and munged"
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null \
   || ! command -v sbatch >/dev/null || ! command -v munged >/dev/null; then
  command -v apt-get >/dev/null || skip "slurm-wlm and munge are not installed and there is no apt-get"
  export DEBIAN_FRONTEND=noninteractive
  if ! { apt-get install -y slurm-wlm munge >/tmp/tanglekit-slurm-apt.log 2>&1 \
         || { apt-get update >>/tmp/tanglekit-slurm-apt.log 2>&1 \
              && apt-get install -y slurm-wlm munge >>/tmp/tanglekit-slurm-apt.log 2>&1; }; }; then
    skip "apt-get install slurm-wlm munge failed (see /tmp/tanglekit-slurm-apt.log)"
  fi
fi
id munge >/dev/null 2>&1 || skip "the munge package created no munge user"

cargo build --release --locked --quiet
BIN=$REPO/target/release/tanglekit
PLAN=$REPO/examples/plans/tiny.toml
HOST=$(hostname -s)
WORK=$(mktemp -d /tmp/tanglekit-slurm.XXXXXX)
chmod 755 "$WORK"
PIDS=()
cleanup() {
  local rc=$?
  # Stop in reverse order of starting: slurmd, slurmctld, munged.
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
    kill "${PIDS[$i]}" 2>/dev/null || true
    wait "${PIDS[$i]}" 2>/dev/null || true
  done
  if [ $rc -ne 0 ]; then
    for f in "$WORK"/*.out "$WORK"/run/*.out; do
      [ -f "$f" ] && { echo "--- $f" >&2; tail -n 30 "$f" >&2; }
    done
  fi
  rm -rf "$WORK"
  exit $rc
}
trap cleanup EXIT

# munge: key owned by munge, mode 400; munged as the munge user on a private socket.
mkdir -p "$WORK/munge"
dd if=/dev/urandom of="$WORK/munge/munge.key" bs=1024 count=1 status=none
chown -R munge:munge "$WORK/munge"
chmod 755 "$WORK/munge"  # munged wants its socket directory searchable by all
chmod 400 "$WORK/munge/munge.key"
SOCKET=$WORK/munge/munge.socket
setpriv --reuid=munge --regid=munge --init-groups /usr/sbin/munged --foreground \
  --socket="$SOCKET" --key-file="$WORK/munge/munge.key" --pid-file="$WORK/munge/munged.pid" \
  --log-file="$WORK/munge/munged.log" --seed-file="$WORK/munge/munged.seed" \
  >"$WORK/munged.out" 2>&1 &
PIDS+=($!)
for _ in $(seq 50); do [ -S "$SOCKET" ] && break; sleep 0.1; done
[ -S "$SOCKET" ] || { echo "munged did not start" >&2; exit 1; }

# Ports away from a system SLURM's 6817/6818.
mkdir -p "$WORK/state" "$WORK/spool" "$WORK/run"
export SLURM_CONF=$WORK/slurm.conf
cat > "$SLURM_CONF" <<CONF
ClusterName=tanglekit-test
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
SlurmctldPort=16817
SlurmdPort=16818
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$SOCKET
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$HOST CPUs=2 State=UNKNOWN
PartitionName=test Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
echo "CgroupPlugin=cgroup/v1" > "$WORK/cgroup.conf"

/usr/sbin/slurmctld -D -i -f "$SLURM_CONF" >"$WORK/slurmctld.out" 2>&1 &
PIDS+=($!)
/usr/sbin/slurmd -D -f "$SLURM_CONF" >"$WORK/slurmd.out" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do
  state=$(sinfo -h -n "$HOST" -o %T 2>/dev/null || true)
  [ "$state" = idle ] && break
  sleep 0.2
done
[ "$state" = idle ] || { echo "the node did not come up (state '$state')" >&2; exit 1; }

# The job array, as a cluster user would submit it.
cd "$WORK/run"
JOB=$(TANGLEKIT=$BIN sbatch --parsable --array=0-3 "$REPO/examples/slurm/ensemble.sbatch" \
      "$PLAN" "$WORK/slurm-out")
JOB=${JOB%%;*}
echo "submitted job array $JOB (4 tasks)"
for _ in $(seq 600); do
  [ -z "$(squeue -h -j "$JOB" 2>/dev/null)" ] && break
  sleep 0.5
done
[ -z "$(squeue -h -j "$JOB" 2>/dev/null)" ] || { echo "job $JOB still queued or running after 300 s" >&2; exit 1; }
for k in 0 1 2 3; do
  out=tanglekit-ensemble-${JOB}_$k.out
  grep -q "^shard $k/4:" "$out" || { echo "task $k did not report its shard:" >&2; cat "$out" >&2; exit 1; }
done
cd "$REPO"
"$BIN" ensemble merge "$WORK/slurm-out"

"$BIN" ensemble run "$PLAN" --out "$WORK/local" --jobs 2 >/dev/null 2>&1
for f in ensemble.csv ensemble.json ensemble_tc.png ensemble_phase.png; do
  cmp "$WORK/local/$f" "$WORK/slurm-out/$f" || { echo "$f: the SLURM array and the local run differ" >&2; exit 1; }
done
rows=$(($(wc -l < "$WORK/slurm-out/ensemble.csv") - 1))
[ "$rows" = 6 ] || { echo "ensemble.csv has $rows members, expected 6" >&2; exit 1; }
echo "tests/slurm/run.sh: ok: 4-task SLURM array on $HOST, $rows members, merged files identical to the local run"
