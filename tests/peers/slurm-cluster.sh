#!/usr/bin/env bash
# A real single-node Slurm cluster (Debian 12's slurm-wlm 22.05 and munge),
# started by hand without systemd, for the duration of one command: run as
# root inside a network namespace of its own with only a loopback interface
# (the suite's, or ../shared/tools/isolated-net); it makes none itself.
#
# - Everything lives under STATE_DIR: munge's key, socket, pid, seed and
#   log; slurm.conf (and an empty plugstack.conf, so /etc/slurm is never
#   read); slurmctld's state, slurmd's spool, their pid files and logs;
#   and jobs' default output (SBATCH_OUTPUT=STATE_DIR/jobs/%j.out).
# - One node, `localhost` at 127.0.0.1 (slurmd -N localhost: the netns
#   shares the UTS namespace, so `hostname` is the machine's, not a node's),
#   with the CPUs and topology `slurmd -C` reports, 1 core per job
#   (cons_tres, CR_Core), no cgroups, no accounting: use squeue and
#   `scontrol show job`, not sacct.
# - Waiting on jobs: `sbatch --wait` polls every 2 s (MinJobAge=0 keeps its
#   back-off from growing to 32 s, and keeps finished jobs' records), and
#   exits with the highest exit code of the job's (array's) tasks.
#   kill_invalid_depend: a job whose afterok dependency failed is cancelled
#   (not left pending with DependencyNeverSatisfied), so its `sbatch --wait`
#   returns, nonzero.
#
# usage: slurm-cluster.sh STATE_DIR -- CMD...
# Runs CMD with SLURM_CONF and SBATCH_OUTPUT exported once the node is
# idle, prints `SLURM_READY <seconds>` to stderr when it is, and exits with
# CMD's status; on any failure of its own, prints the daemons' log tails.
set -euo pipefail
[[ $# -ge 3 && $2 == -- ]] || { echo "usage: slurm-cluster.sh STATE_DIR -- CMD..." >&2; exit 2; }
S=$(realpath -m "$1")
shift 2
if [[ $(ip -o link | grep -vc ': lo:') != 0 ]]; then
  echo "slurm-cluster.sh: refusing to run: the namespace has a non-loopback interface" >&2
  exit 1
fi
((EUID == 0)) || { echo "slurm-cluster.sh: must run as root (SlurmUser=root)" >&2; exit 1; }
t0=$EPOCHREALTIME
mkdir -p "$S"/{munge,ctld,spool,log,jobs}
chmod 700 "$S/munge"

pids=()   # started daemons, in start order
logs() {   # each daemon's log, or its stderr if it died before opening one
  local d f
  for d in munged slurmctld slurmd; do
    f=$S/log/$d.log
    [[ -s $f ]] || f=$S/log/$d.stderr
    [[ -s $f ]] && { echo "--- $f" >&2; tail -n 30 "$f" >&2; }
  done
}
stop() {
  local i
  for ((i = ${#pids[@]} - 1; i >= 0; i--)); do
    kill -TERM "${pids[i]}" 2>/dev/null || true
    wait "${pids[i]}" 2>/dev/null || true
  done
  pids=()
}
fail() { echo "slurm-cluster.sh: $*" >&2; exit 1; }
trap 'rc=$?; ((rc == 0)) || logs; stop' EXIT

# munge: a fresh key; --force, since root owns the key and the socket dir.
dd if=/dev/urandom of="$S/munge/munge.key" bs=1024 count=1 status=none
chmod 400 "$S/munge/munge.key"
munged -F --force --key-file="$S/munge/munge.key" --socket="$S/munge/munge.sock" \
  --pid-file="$S/munge/munged.pid" --seed-file="$S/munge/munged.seed" \
  2>"$S/log/munged.log" &   # -F: it logs to stderr, not to --log-file
pids+=($!)

# The node's hardware line, less its name and memory: CPUs=... ThreadsPerCore=...
hw=$(slurmd -C | head -n 1 | sed -E 's/^NodeName=[^ ]+ //; s/ RealMemory=[0-9]+//')
cat >"$S/slurm.conf" <<CONF
ClusterName=flexcrank-test
SlurmctldHost=localhost(127.0.0.1)
SlurmctldPort=${SLURM_CTLD_PORT:-6817}
SlurmdPort=${SLURMD_PORT:-6818}
SlurmUser=root
SlurmdUser=root
CommunicationParameters=EnableIPv4,EnableIPv6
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
SlurmctldDebug=info
SlurmdDebug=info
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SwitchType=switch/none
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerParameters=kill_invalid_depend,batch_sched_delay=0,sched_min_interval=0
MinJobAge=5
MailProg=/bin/true
MaxArraySize=1001
ReturnToService=2
NodeName=localhost NodeAddr=127.0.0.1 $hw RealMemory=1000 State=UNKNOWN
PartitionName=test Nodes=localhost Default=YES MaxTime=INFINITE State=UP
CONF
: >"$S/plugstack.conf"
export SLURM_CONF=$S/slurm.conf SBATCH_OUTPUT=$S/jobs/%j.out

for ((i = 0; i < 100; i++)); do [[ -S $S/munge/munge.sock ]] && break; sleep 0.05; done
[[ -S $S/munge/munge.sock ]] || fail "munged did not create its socket"
slurmctld -D -f "$SLURM_CONF" 2>>"$S/log/slurmctld.stderr" &
pids+=($!)
slurmd -D -N localhost -f "$SLURM_CONF" 2>>"$S/log/slurmd.stderr" &
pids+=($!)

# Ready: the node registered and is idle (60 x 0.5 s at most).
state=
for ((i = 0; i < 60; i++)); do
  state=$(sinfo -h -N -n localhost -o %T 2>/dev/null || true)
  [[ $state == idle ]] && break
  for p in "${pids[@]}"; do kill -0 "$p" 2>/dev/null || fail "daemon $p exited"; done
  sleep 0.5
done
[[ $state == idle ]] || fail "node not idle after 30 s (state: '${state:-none}')"
echo "SLURM_READY $(awk -v a="$t0" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.2f", b - a }')" >&2

status=0
"$@" || status=$?
stop
trap - EXIT
exit "$status"
