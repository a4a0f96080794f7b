#!/usr/bin/env bash
# A real single-node Slurm cluster (Debian 12: slurmctld, slurmd,
# slurm-client 22.05, munge), started by hand, without systemd, for the
# length of one command. Run it as root inside a network namespace that has
# only a loopback interface (tests/run's, or ../shared/tools/isolated-net);
# it makes none of its own, and refuses to run in one with another interface.
#
# - Everything lives under STATE_DIR: munge's key, socket, pid and seed;
#   slurm.conf and an empty plugstack.conf (so /etc/slurm is never read);
#   slurmctld's state, slurmd's spool, their pid files; log/*.log; and the
#   jobs' output (SBATCH_OUTPUT=STATE_DIR/jobs/%j.out).
# - One node, `localhost` at 127.0.0.1, with the topology `slurmd -C` sees;
#   1 core per job (cons_tres, CR_Core), no cgroups, no accounting (so no
#   sacct: use squeue -t all, scontrol show job). slurmd -N localhost: the
#   namespace shares the machine's hostname, which names no node.
# - EnableIPv6: IPv4-only, slurm's getaddrinfo (AI_ADDRCONFIG) finds nothing
#   where lo is the only interface; AF_UNSPEC does. The daemons listen on
#   the wildcard address: here, lo only.
# - batch_sched_delay=0: a job starts within about 1 s of resources freeing
#   up, not 3 s. MinJobAge=5 (2 to 5): `sbatch --wait` polls every 2 s
#   instead of backing off to 32 s; a finished job's record stays 5 to ~60 s.
# - Waiting on jobs, in CMD: `sbatch --wait` exits with the highest exit code
#   of the job's (array's) tasks. A job whose afterok dependency failed is
#   cancelled (kill_invalid_depend), not left pending forever, and its
#   `sbatch --wait` exits 0; so check it with `slurm_ok JOBID` (exported for
#   bash CMDs): 0 if every task of the job ended COMPLETED.
#
# usage: slurm-cluster.sh STATE_DIR -- CMD...
# Prints `SLURM_READY <seconds>` to stderr once the node is idle and the
# scheduler has made its first pass (about 3 s after the start), runs CMD
# with SLURM_CONF and SBATCH_OUTPUT exported, cancels the jobs it left, stops
# the daemons and exits with CMD's status; on any failure (CMD's too), the
# tail of each daemon's log goes to stderr.
set -euo pipefail
[[ $# -ge 3 && $2 == -- ]] || { echo "usage: slurm-cluster.sh STATE_DIR -- CMD..." >&2; exit 2; }
S=$(realpath -m "$1")
shift 2
ip link set lo up
if [[ $(ip -o link | grep -vc ': lo:') != 0 ]]; then
  echo "slurm-cluster.sh: refusing to run: the namespace has a non-loopback interface" >&2
  exit 1
fi
((EUID == 0)) || { echo "slurm-cluster.sh: must run as root (SlurmUser=root)" >&2; exit 1; }
t0=$EPOCHREALTIME
mkdir -p "$S"/{munge,ctld,spool,log,jobs}
chmod 700 "$S/munge"

pids=()   # the daemons, in start order
logs() {
  local f
  for f in "$S"/log/{munged,slurmctld,slurmd}.log; do
    [[ -s $f ]] && { echo "--- $f" >&2; tail -n 30 "$f" >&2; }
  done
}
alive() { local st; st=$(ps -o stat= -p "$1" || true); [[ -n $st && $st != Z* ]]; }
stop() {   # in reverse order, by PID: TERM, and KILL if alive 10 s later
  local i j p
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    p=${pids[i]}
    kill -TERM "$p" 2>/dev/null || true
    for ((j = 0; j < 100; j++)); do alive "$p" || break; sleep 0.1; done
    ((j < 100)) || kill -KILL "$p" 2>/dev/null || true
    wait "$p" 2>/dev/null || true
  done
  pids=()
}
fail() { echo "slurm-cluster.sh: $*" >&2; exit 1; }
trap 'rc=$?; ((rc == 0)) || logs; stop' EXIT
trap 'exit 130' INT; trap 'exit 143' TERM

# munge, in the foreground (it logs to stderr then), with a fresh key;
# --force, or it refuses a socket in a directory others cannot enter.
dd if=/dev/urandom of="$S/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$S/munge/munge.key"
munged -F --force --key-file="$S/munge/munge.key" --socket="$S/munge/munge.sock" \
  --pid-file="$S/munge/munged.pid" --seed-file="$S/munge/munged.seed" \
  2>"$S/log/munged.log" &
pids+=($!)

# The node's hardware, less its name and memory: CPUs=2 Boards=1 ...
hw=$(slurmd -C | head -n 1 | sed -E 's/^NodeName=[^ ]+ //; s/ RealMemory=[0-9]+//')
cat >"$S/slurm.conf" <<CONF
ClusterName=flexcrank-test
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=${SLURMCTLD_PORT:-6817}
SlurmdPort=${SLURMD_PORT:-6818}
CommunicationParameters=EnableIPv4,EnableIPv6
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$S/munge/munge.sock
PlugStackConfig=$S/plugstack.conf
StateSaveLocation=$S/ctld
SlurmdSpoolDir=$S/spool
SlurmctldPidFile=$S/slurmctld.pid
SlurmdPidFile=$S/slurmd.pid
SlurmctldLogFile=$S/log/slurmctld.log
SlurmdLogFile=$S/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MailProg=/bin/true
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=batch_sched_delay=0,sched_min_interval=0
DependencyParameters=kill_invalid_depend
MinJobAge=5
KillWait=5
MaxArraySize=1001
ReturnToService=2
NodeName=localhost NodeAddr=127.0.0.1 $hw RealMemory=1000 State=UNKNOWN
PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
: >"$S/plugstack.conf"
export SLURM_CONF=$S/slurm.conf SBATCH_OUTPUT=$S/jobs/%j.out
slurm_ok() { [[ $(squeue -h -t all -j "$1" -o %T | sort -u) == COMPLETED ]]; }
export -f slurm_ok

for ((i = 0; i < 100; i++)); do [[ -S $S/munge/munge.sock ]] && break; sleep 0.05; done
[[ -S $S/munge/munge.sock ]] || fail "munged made no socket"
# stderr: only what comes before the log file opens (it is in the log too).
slurmctld -D -c -f "$SLURM_CONF" 2>"$S/log/slurmctld.stderr" &
pids+=($!)
slurmd -D -N localhost -f "$SLURM_CONF" 2>"$S/log/slurmd.stderr" &
pids+=($!)

# Ready: the node is idle, and the scheduler has made its first pass (sdiag),
# which reads SchedulerParameters: until then batch_sched_delay is 3, and no
# job starts sooner than 3 s after slurmctld did. 30 s at most.
state= cycles=
for ((deadline = SECONDS + 30; SECONDS < deadline; )); do
  state=$(timeout 2 sinfo -h -N -n localhost -o %T 2>/dev/null || true)
  cycles=$(timeout 2 sdiag 2>/dev/null | awk '/Total cycles:/ { print $3; exit }' || true)
  [[ $state == idle && ${cycles:-0} -ge 1 ]] && break
  for p in "${pids[@]}"; do
    alive "$p" || { tail -n 5 "$S"/log/*.stderr >&2; fail "daemon $p exited"; }
  done
  sleep 0.5
done
[[ $state == idle && ${cycles:-0} -ge 1 ]] ||
  fail "not ready after 30 s (node: '${state:-none}', scheduler passes: ${cycles:-none})"
echo "SLURM_READY $(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.2f", b - a }')" >&2

status=0
"$@" || status=$?
# Jobs CMD left: cancel them and wait for their steps (which slurmd does
# not stop) to end, 15 s at most.
timeout 5 scancel --partition=test 2>/dev/null || true
for ((i = 0; i < 60; i++)); do
  [[ -z $(timeout 2 squeue -h -o %i 2>/dev/null || true) ]] && break; sleep 0.25
done
exit "$status"
