#!/usr/bin/env bash
# Start a single-node SLURM test cluster on this host (Debian/Ubuntu, as root, no systemd).
#
#   sudo tests/cluster/slurm-up.sh            # install if needed, configure, start, smoke-test
#   sudo tests/cluster/slurm-down.sh          # stop what this script started (pid files)
#
# What it does (each step is skipped when already done, so it is safe to run repeatedly):
#   1. installs Debian's  slurmctld slurmd slurm-client munge  with apt-get (only if missing)
#   2. creates /etc/munge/munge.key if missing
#   3. writes /etc/slurm/slurm.conf for this host: one node (CPUs from nproc, RealMemory from
#      /proc/meminfo minus a margin), partition "debug" (Default=YES), no accounting database,
#      proctrack/linuxproc + task/none (no cgroups needed), select/cons_tres CR_Core_Memory,
#      DefMemPerCPU, MinJobAge so that squeue-based status checks see finished jobs.
#      State, spool, logs and pid files live under $OBSSTUDY_SLURM_DIR (default /var/tmp/obsstudy-slurm).
#   4. starts munged, slurmctld and slurmd as daemons with pid files (no systemd)
#   5. waits (bounded) until sinfo shows the node idle, then runs `srun hostname` and
#      `sbatch --wait --wrap` as a smoke test.
#
# Environment knobs:
#   OBSSTUDY_SLURM_DIR      work dir for state/spool/logs/pids   (default /var/tmp/obsstudy-slurm)
#   SLURM_UP_TIMEOUT        seconds to wait for the node to become idle (default 60)
#   SLURM_MIN_JOB_AGE       MinJobAge in seconds (default 900; must be >= 600)
#   SLURM_MEM_MARGIN_MB     memory kept back from RealMemory (default: max(512, 10% of MemTotal))
#   SLURM_UP_FORCE_CONF=1   overwrite an /etc/slurm/slurm.conf this script did not write
#   SLURM_UP_NO_INSTALL=1   never call apt-get (fail if the packages are missing)
#
# Exit codes: 0 ok; 2 not root; 3 cannot install (no apt-get / install failed);
#             4 foreign slurm.conf present; 5 a daemon failed to start; 6 node not idle in time;
#             7 smoke-test job failed.
set -euo pipefail

PROG=slurm-up
MARKER="# written by obsstudy tests/cluster/slurm-up.sh"
WORK=${OBSSTUDY_SLURM_DIR:-/var/tmp/obsstudy-slurm}
TIMEOUT=${SLURM_UP_TIMEOUT:-60}
MIN_JOB_AGE=${SLURM_MIN_JOB_AGE:-900}
CONF_DIR=/etc/slurm
CONF=$CONF_DIR/slurm.conf
T0=$(date +%s.%N)

say()  { printf '[%s] %s\n' "$PROG" "$*"; }
die()  { local rc=$1; shift; printf '[%s] ERROR: %s\n' "$PROG" "$*" >&2; exit "$rc"; }
elapsed() { awk -v a="$T0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}'; }
alive() { [[ -s $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

# ---------------------------------------------------------------- preconditions
[[ $(id -u) -eq 0 ]] || die 2 "must run as root (it installs packages and starts slurmctld/slurmd/munged); try: sudo $0"
[[ $MIN_JOB_AGE -ge 600 ]] || die 2 "SLURM_MIN_JOB_AGE=$MIN_JOB_AGE < 600: squeue-based status checks would lose finished jobs"

# ---------------------------------------------------------------- 1. packages
PKGS=(slurmctld slurmd slurm-client munge)
missing=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    [[ ${SLURM_UP_NO_INSTALL:-0} == 1 ]] && die 3 "packages missing (${missing[*]}) and SLURM_UP_NO_INSTALL=1"
    command -v apt-get >/dev/null || die 3 "packages missing (${missing[*]}) and no apt-get: this script needs Debian/Ubuntu"
    say "installing ${missing[*]} (apt-get) ..."
    export DEBIAN_FRONTEND=noninteractive
    # the service start attempts of the postinst scripts fail harmlessly without systemd
    if ! apt-get install -y --no-install-recommends "${PKGS[@]}" >"/tmp/$PROG-apt.log" 2>&1; then
        say "apt-get install failed; refreshing package lists and retrying"
        apt-get update >>"/tmp/$PROG-apt.log" 2>&1 || true
        apt-get install -y --no-install-recommends "${PKGS[@]}" >>"/tmp/$PROG-apt.log" 2>&1 \
            || die 3 "apt-get install ${PKGS[*]} failed; see /tmp/$PROG-apt.log"
    fi
    say "installed ${missing[*]} ($(elapsed) s)"
else
    say "packages present: ${PKGS[*]} ($(dpkg-query -W -f='${Version}' slurmctld))"
fi
for b in munged munge unmunge slurmctld slurmd sinfo srun sbatch squeue scontrol; do
    command -v "$b" >/dev/null || die 3 "$b not found after installation"
done

# ---------------------------------------------------------------- 2. munge key
id munge >/dev/null 2>&1 || die 3 "user 'munge' missing (broken munge package?)"
install -d -o munge -g munge -m 0700 /etc/munge /var/log/munge
install -d -o munge -g munge -m 0711 /var/lib/munge
install -d -o munge -g munge -m 0755 /run/munge
if [[ ! -s /etc/munge/munge.key ]]; then
    if command -v mungekey >/dev/null; then
        mungekey --create --keyfile=/etc/munge/munge.key --force
    else
        dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
    fi
    say "created /etc/munge/munge.key"
fi
chown munge:munge /etc/munge/munge.key
chmod 0400 /etc/munge/munge.key

# ---------------------------------------------------------------- 3. slurm.conf
NODE=$(hostname -s)
# the node name must resolve for slurmd/slurmctld; fall back to localhost consistently
getent hosts "$NODE" >/dev/null 2>&1 || NODE=localhost
CPUS=$(nproc)
MEM_TOTAL_MB=$(awk '/^MemTotal:/{print int($2/1024)}' /proc/meminfo)
MARGIN=${SLURM_MEM_MARGIN_MB:-$(( MEM_TOTAL_MB / 10 > 512 ? MEM_TOTAL_MB / 10 : 512 ))}
REAL_MEM=$(( MEM_TOTAL_MB - MARGIN ))
(( REAL_MEM >= 512 )) || die 3 "only ${MEM_TOTAL_MB} MB memory; need at least $((512 + MARGIN)) MB"
DEF_MEM_PER_CPU=$(( REAL_MEM / CPUS ))
(( DEF_MEM_PER_CPU > 2048 )) && DEF_MEM_PER_CPU=2048
SLURM_USER=root   # slurmd must be root anyway; a root slurmctld avoids ownership problems in $WORK

install -d -m 0755 "$CONF_DIR" "$WORK" "$WORK/state" "$WORK/spool" "$WORK/spool/slurmd" "$WORK/log" "$WORK/run"

NEW_CONF=$(cat <<EOF
$MARKER -- test cluster, do not use in production
ClusterName=obsstudy
SlurmctldHost=$NODE
SlurmUser=$SLURM_USER
AuthType=auth/munge
CredType=cred/munge
MpiDefault=none
MailProg=/bin/true
SwitchType=switch/none
# no cgroups: works in containers/sandboxes without a delegated cgroup hierarchy
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
# no accounting database: sacct does not work, use squeue-based status (MinJobAge keeps records)
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MinJobAge=$MIN_JOB_AGE
ReturnToService=2
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
DefMemPerCPU=$DEF_MEM_PER_CPU
SlurmctldPort=6817
SlurmdPort=6818
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool/slurmd
SlurmctldPidFile=$WORK/run/slurmctld.pid
SlurmdPidFile=$WORK/run/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
SlurmctldDebug=info
SlurmdDebug=info
SlurmctldTimeout=30
SlurmdTimeout=60
InactiveLimit=0
KillWait=10
Waittime=0
NodeName=$NODE NodeAddr=127.0.0.1 CPUs=$CPUS RealMemory=$REAL_MEM State=UNKNOWN
PartitionName=debug Nodes=$NODE Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO
EOF
)

CONF_CHANGED=0
if [[ -e $CONF ]] && ! grep -qF "$MARKER" "$CONF"; then
    if [[ ${SLURM_UP_FORCE_CONF:-0} == 1 ]]; then
        cp -p "$CONF" "$CONF.obsstudy-backup.$(date +%s)"
        say "backed up foreign $CONF (SLURM_UP_FORCE_CONF=1)"
    else
        die 4 "$CONF exists and was not written by this script; refusing to overwrite (set SLURM_UP_FORCE_CONF=1 to back it up and replace it)"
    fi
fi
if [[ ! -e $CONF ]] || [[ "$(cat "$CONF")" != "$NEW_CONF" ]]; then
    printf '%s\n' "$NEW_CONF" >"$CONF"
    chmod 0644 "$CONF"
    CONF_CHANGED=1
    say "wrote $CONF: node $NODE, CPUs=$CPUS, RealMemory=${REAL_MEM} MB (MemTotal ${MEM_TOTAL_MB} - margin ${MARGIN}), DefMemPerCPU=$DEF_MEM_PER_CPU, MinJobAge=$MIN_JOB_AGE, partition debug"
else
    say "$CONF up to date (node $NODE, CPUs=$CPUS, RealMemory=${REAL_MEM} MB)"
fi
# keep a copy next to the state so that slurm-down.sh knows which config it was
cp "$CONF" "$WORK/slurm.conf"

# ---------------------------------------------------------------- 4. daemons
munge_ok() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

# munged: reuse a working munged (e.g. one started by systemd) and do not claim it as ours
if munge_ok; then
    say "munged already answering (pid file $( [[ -s $WORK/run/munged.pid ]] && echo ours || echo 'not ours' ))"
else
    rm -f /run/munge/munge.socket.2 /run/munge/munge.socket.2.lock "$WORK/run/munged.pid"
    runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid \
        || die 5 "munged failed to start; see /var/log/munge/munged.log"
    for _ in $(seq 50); do munge_ok && break; sleep 0.1; done
    munge_ok || die 5 "munged started but munge -n | unmunge fails; see /var/log/munge/munged.log"
    cp /run/munge/munged.pid "$WORK/run/munged.pid"
    say "started munged (pid $(cat "$WORK/run/munged.pid"))"
fi

# a changed config means restart the slurm daemons we own
if (( CONF_CHANGED )); then
    for d in slurmd slurmctld; do
        if alive "$WORK/run/$d.pid"; then
            pid=$(cat "$WORK/run/$d.pid")
            say "config changed: restarting $d (pid $pid)"
            kill "$pid" || true
            # the daemons unlink their pid file early, so wait for the process, not the file
            for _ in $(seq 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
            kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
            rm -f "$WORK/run/$d.pid"
        fi
    done
fi

start_daemon() {  # name, command...
    local name=$1; shift
    if alive "$WORK/run/$name.pid"; then
        say "$name already running (pid $(cat "$WORK/run/$name.pid"))"
        return
    fi
    # a daemon that is just shutting down (pid file already gone) gets a few seconds
    for _ in $(seq 50); do pgrep -x "$name" >/dev/null 2>&1 || break; sleep 0.1; done
    if pgrep -x "$name" >/dev/null 2>&1; then
        die 5 "a $name not started by this script is running (pid $(pgrep -x "$name" | tr '\n' ' ')); stop it first"
    fi
    rm -f "$WORK/run/$name.pid"
    "$@" || die 5 "$name failed to start; see $WORK/log/$name.log"
    for _ in $(seq 100); do alive "$WORK/run/$name.pid" && break; sleep 0.1; done
    alive "$WORK/run/$name.pid" || { tail -20 "$WORK/log/$name.log" >&2 || true; die 5 "$name did not stay up; see $WORK/log/$name.log"; }
    say "started $name (pid $(cat "$WORK/run/$name.pid"))"
}
# both daemonise themselves and write the pid files named in slurm.conf
start_daemon slurmctld /usr/sbin/slurmctld -f "$CONF"
start_daemon slurmd    /usr/sbin/slurmd -f "$CONF" -N "$NODE"

# ---------------------------------------------------------------- 5. wait for idle + smoke test
say "waiting up to ${TIMEOUT}s for node $NODE to be idle ..."
deadline=$(( $(date +%s) + TIMEOUT ))
state=""
while (( $(date +%s) < deadline )); do
    state=$(sinfo -h -n "$NODE" -o '%T' 2>/dev/null | head -1 || true)
    case $state in
        idle|mixed|allocated) break ;;
        down*|drain*|fail*)   # e.g. after a config change; resume it once
            scontrol update NodeName="$NODE" State=RESUME >/dev/null 2>&1 || true ;;
    esac
    sleep 1
done
case $state in
    idle|mixed|allocated) say "node $NODE is $state ($(elapsed) s since start)" ;;
    *) sinfo -N -l >&2 || true; scontrol show node "$NODE" 2>&1 | grep -i reason >&2 || true
       tail -20 "$WORK/log/slurmctld.log" "$WORK/log/slurmd.log" >&2 || true
       die 6 "node $NODE not idle after ${TIMEOUT}s (state '${state:-unknown}')" ;;
esac

out=$(timeout 60 srun -N1 -n1 --mem=100 -t 1 hostname 2>&1) \
    || die 7 "smoke test 'srun hostname' failed: $out (see $WORK/log/slurmd.log)"
say "srun hostname -> $out"
smoke=$WORK/smoke.out
rm -f "$smoke"
jid=$(timeout 60 sbatch --parsable --wait -o "$smoke" --mem=100 -t 1 --wrap 'echo ok-from-$SLURM_JOB_ID' 2>&1) \
    || die 7 "smoke test 'sbatch --wait --wrap' failed: $jid (see $WORK/log/slurmd.log)"
grep -q "ok-from-$jid" "$smoke" || die 7 "sbatch job $jid ran but wrote '$(cat "$smoke" 2>/dev/null)'"
say "sbatch --wrap job $jid completed; squeue still lists it: $(squeue -h -j "$jid" -t all -o '%i %T' 2>/dev/null || echo '?')"

sinfo
say "SLURM test cluster up in $(elapsed) s; config $CONF, state/logs in $WORK; stop with tests/cluster/slurm-down.sh"
