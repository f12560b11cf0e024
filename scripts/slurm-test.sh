#!/usr/bin/env bash
# The Slurm backend against a real Slurm (issue 20): a one-node cluster on localhost (munged,
# slurmctld and slurmd from Debian's slurm-wlm, a generated slurm.conf, all state in a temp dir),
# a 2-task `iie sweep --backend slurm` of tiny predator-prey runs, `scontrol requeue` of the long
# task after its first checkpoint, then checks that both runs finished, the requeued one resumed
# its run dir (one dir, t_env continues), `iie sweep status` and `iie report` see both.
#
# Installs slurm-wlm and munge when missing (root only). Skips, saying why, only where the
# daemons cannot run here; IIE_SLURM_TEST=require turns a skip into a failure, =skip skips.
# Idempotent: every daemon it starts is stopped on exit, whatever happens.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
root=$PWD
started_at=$(date +%s)
say() { echo "slurm-test: $*" >&2; }

if [ "${IIE_SLURM_TEST:-}" = skip ]; then
  say "skipped (IIE_SLURM_TEST=skip)"
  exit 0
fi
skip() {
  if [ "${IIE_SLURM_TEST:-}" = require ]; then
    say "FAILED (IIE_SLURM_TEST=require, would skip): $*"
    exit 1
  fi
  say "SKIPPED: $*"
  exit 0
}

tmp=$(mktemp -d "${TMPDIR:-/tmp}/iie-slurm-test.XXXXXX")
# munged wants the path to its socket traversable by everyone, its key dir private.
chmod 755 "$tmp"
mkdir -p "$tmp/munge" "$tmp/run" "$tmp/state" "$tmp/spool" "$tmp/log" "$tmp/work"
chmod 700 "$tmp/munge"
chmod 755 "$tmp/run"
export SLURM_CONF="$tmp/slurm.conf"
failed=1

dump_logs() {
  for f in "$tmp"/log/*.log "$tmp"/munge/munged.log "$tmp"/work/out/slurm/*.out "$tmp"/work/out/slurm/*.err; do
    [ -s "$f" ] || continue
    echo "---- $f (last 15 lines)" >&2
    tail -n 15 "$f" >&2
  done
}

stop_pid_file() {
  local f=$1 pid
  [ -s "$f" ] || return 0
  pid=$(cat "$f")
  kill "$pid" 2>/dev/null || return 0
  for _ in $(seq 50); do
    kill -0 "$pid" 2>/dev/null || return 0
    sleep 0.2
  done
  kill -9 "$pid" 2>/dev/null || true
}

cleanup() {
  set +e
  if [ -s "$tmp/slurmctld.pid" ]; then
    # Only this cluster's jobs: SLURM_CONF points every command at it.
    scancel --full --quiet $(squeue -h -o %A 2>/dev/null | sort -u) 2>/dev/null
    for _ in $(seq 30); do
      [ -z "$(squeue -h -o %A 2>/dev/null)" ] && break
      sleep 0.5
    done
  fi
  stop_pid_file "$tmp/slurmd.pid"
  stop_pid_file "$tmp/slurmctld.pid"
  stop_pid_file "$tmp/munge/munged.pid"
  if [ "$failed" = 0 ]; then
    rm -rf "$tmp"
  else
    say "state, logs and runs kept in $tmp"
  fi
}
trap cleanup EXIT

fail() {
  say "FAILED: $*"
  dump_logs
  exit 1
}

# --- Packages -----------------------------------------------------------------------------------
if ! dpkg -s slurm-wlm munge >/dev/null 2>&1; then
  [ "$(id -u)" = 0 ] || skip "slurm-wlm and munge are not installed, and only root can install them"
  command -v apt-get >/dev/null || skip "slurm-wlm and munge are not installed and there is no apt-get"
  say "installing slurm-wlm and munge"
  export DEBIAN_FRONTEND=noninteractive
  if ! apt-get install -y --no-install-recommends slurm-wlm munge >"$tmp/apt.log" 2>&1; then
    apt-get update >>"$tmp/apt.log" 2>&1 || true
    apt-get install -y --no-install-recommends slurm-wlm munge >>"$tmp/apt.log" 2>&1 ||
      { tail -n 5 "$tmp/apt.log" >&2; skip "apt-get could not install slurm-wlm and munge"; }
  fi
  # On a machine with systemd the packages start their own services (without a slurm.conf the
  # Slurm ones fail); this test uses none of them, so leave none running.
  if command -v systemctl >/dev/null && [ -d /run/systemd/system ]; then
    systemctl stop munge slurmctld slurmd >/dev/null 2>&1 || true
  fi
fi
[ "$(id -u)" = 0 ] || skip "slurmd has to run as root to start jobs"

# --- iie ----------------------------------------------------------------------------------------
say "building iie"
cargo build --quiet --bin iie
target=$(cargo metadata --no-deps --format-version 1 |
  python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
iie="$target/debug/iie"
[ -x "$iie" ] || fail "no $iie after cargo build"

# --- The cluster --------------------------------------------------------------------------------
if command -v mungekey >/dev/null; then
  mungekey --create --keyfile="$tmp/munge/munge.key"
else
  dd if=/dev/urandom of="$tmp/munge/munge.key" bs=1024 count=1 status=none
fi
chmod 600 "$tmp/munge/munge.key"
munged --socket="$tmp/run/munge.sock" --key-file="$tmp/munge/munge.key" \
  --log-file="$tmp/munge/munged.log" --pid-file="$tmp/munge/munged.pid" \
  --seed-file="$tmp/munge/munged.seed" ||
  { dump_logs; skip "munged does not start here"; }

# Ports away from a real Slurm's 6817/6818; the node claims 8 CPUs whatever the machine has, so
# both tasks (2 CPUs each) run at once. MinJobAge keeps finished tasks in squeue (there is no
# accounting database for sacct).
port=$((20000 + RANDOM % 20000))
cat >"$SLURM_CONF" <<EOF
ClusterName=iietest
SlurmctldHost=$(hostname -s)(127.0.0.1)
SlurmUser=root
SlurmdUser=root
SlurmctldPort=$port
SlurmdPort=$((port + 1))
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$tmp/run/munge.sock
StateSaveLocation=$tmp/state
SlurmdSpoolDir=$tmp/spool
SlurmctldPidFile=$tmp/slurmctld.pid
SlurmdPidFile=$tmp/slurmd.pid
SlurmctldLogFile=$tmp/log/slurmctld.log
SlurmdLogFile=$tmp/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SlurmdParameters=config_overrides
ReturnToService=2
MpiDefault=none
KillWait=20
MinJobAge=600
InactiveLimit=0
NodeName=iienode NodeAddr=127.0.0.1 CPUs=8 State=UNKNOWN
PartitionName=iie Nodes=iienode Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -c -f "$SLURM_CONF" || { dump_logs; skip "slurmctld does not start here"; }
slurmd -N iienode -f "$SLURM_CONF" || { dump_logs; skip "slurmd does not start here"; }
for _ in $(seq 60); do
  [ "$(sinfo -h -n iienode -o %T 2>/dev/null)" = idle ] && break
  sleep 0.5
done
[ "$(sinfo -h -n iienode -o %T 2>/dev/null)" = idle ] ||
  { dump_logs; skip "the one-node cluster did not come up (node: $(sinfo -h -o %T 2>&1))"; }
say "cluster up ($(sinfo -V), port $port) after $(($(date +%s) - started_at)) s"

# --- The sweep ----------------------------------------------------------------------------------
cd "$tmp/work"
cat >pp.toml <<'EOF'
[env]
kind = "predator_prey"
grid = 5
predators = 3
prey = 1
episode_limit = 25

[algorithm]
kind = "qmix"

[run]
name = "pp"
t_max = 1000
test_interval = 500
test_episodes = 4
checkpoint_interval = 500
EOF
# Task 0 is short; task 1 runs long enough to be requeued after its first checkpoint.
cat >sweep.toml <<'EOF'
name = "slurm_test"
out = "out"
recipes = ["pp.toml"]
seeds = [0]
[grid]
"run.t_max" = [1000, 8000]
EOF
short="out/pp__run.t_max=1000/seed0"
long="out/pp__run.t_max=8000/seed0"

"$iie" sweep sweep.toml --backend slurm || fail "iie sweep --backend slurm"
job=$(cat out/slurm/job_id) || fail "no out/slurm/job_id after submitting"
say "submitted array job $job"

task_state() { squeue -h -t all -j "${job}_$1" -o %T 2>/dev/null | head -n 1; }
wait_for() { # seconds, what, condition...
  local limit=$1 what=$2
  shift 2
  for _ in $(seq $((limit * 2))); do
    "$@" && return 0
    sleep 0.5
  done
  "$iie" sweep status sweep.toml >&2 || true
  fail "timed out after ${limit}s waiting for $what"
}
checkpointed() { compgen -G "$long/run/*/checkpoints/latest" >/dev/null && [ "$(task_state 1)" = RUNNING ]; }
wait_for 90 "task 1's first checkpoint" checkpointed
run_dir=$(dirname "$(dirname "$(compgen -G "$long/run/*/checkpoints/latest" | head -n 1)")")
before=$(($(sed 's/^0*//' "$run_dir/checkpoints/latest") + 0))
status=$("$iie" sweep status sweep.toml) || fail "iie sweep status"
echo "$status" >&2
grep -q "pp__run.t_max=8000/seed0 *running" <<<"$status" || fail "status does not show task 1 running"

say "requeueing task 1 at its checkpoint t_env $before"
scontrol requeue "${job}_1" || fail "scontrol requeue"
# Pending again, and the interrupted iie has exited (its message is its last word), so the
# restarted task does not find the run dir still locked.
requeued() { [ "$(task_state 1)" = PENDING ] && grep -qs "stopped by a signal" "out/slurm/${job}_1.err"; }
wait_for 40 "task 1 to stop and be requeued" requeued
status=$("$iie" sweep status sweep.toml) || fail "iie sweep status"
echo "$status" >&2
grep -q "pp__run.t_max=8000/seed0 *pending .*resumes its run" <<<"$status" ||
  fail "status does not show task 1 pending to resume"
at=$(($(sed 's/^0*//' "$run_dir/checkpoints/latest") + 0))
[ "$at" -gt "$before" ] || fail "no checkpoint was written on SIGTERM (latest: t_env $at)"
say "task 1 checkpointed at t_env $at on SIGTERM and is pending"
# A requeued job waits two minutes (BeginTime) before it may start again; not here.
scontrol update JobId="${job}_1" StartTime=now || fail "scontrol update StartTime"

ended() { [ "$(task_state 0)" = COMPLETED ] && [ "$(task_state 1)" = COMPLETED ]; }
wait_for 120 "both tasks to complete" ended

# --- Checks -------------------------------------------------------------------------------------
status=$("$iie" sweep status sweep.toml) || fail "iie sweep status"
echo "$status" >&2
[ "$(grep -c ' done ' <<<"$status")" = 2 ] || fail "status does not show both entries done"
grep -q "stopped by a signal" out/slurm/"${job}_1".err ||
  fail "task 1's log does not show it checkpointed on SIGTERM"
grep -q "resuming" out/slurm/"${job}_1".out || fail "task 1 did not resume after the requeue"
scontrol show job "${job}_1" | grep -q "Restarts=1" || fail "task 1 was not restarted once"
for dir in "$short" "$long"; do
  n=$(find "$dir/run" -mindepth 1 -maxdepth 1 -type d | wc -l)
  [ "$n" = 1 ] || fail "$dir holds $n run dirs, not 1 (a requeue must resume, not start over)"
done
# The requeued run's metrics: t_env strictly increasing up to t_max, one row per test phase, so
# it continued from its checkpoint instead of starting at 0 again.
python3 - "$run_dir/metrics.csv" 8000 500 <<'EOF' || fail "the requeued run's metrics do not continue"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
t = [int(float(r["t_env"])) for r in rows]
t_max, interval = int(sys.argv[2]), int(sys.argv[3])
assert all(a < b for a, b in zip(t, t[1:])), f"t_env goes back: {t}"
assert t[-1] >= t_max, f"stopped at {t[-1]} < {t_max}"
assert len(t) == len({x // interval for x in t}), f"a test phase repeats: {t}"
print(f"slurm-test: requeued run's t_env rows: {t}", file=sys.stderr)
EOF
"$iie" report out -o report >&2 || fail "iie report"
rows=$(($(wc -l <report/report.csv) - 1))
[ "$rows" = 2 ] || fail "report.csv has $rows groups, not 2"

failed=0
say "passed in $(($(date +%s) - started_at)) s (requeued at t_env $at, resumed to the end)"
