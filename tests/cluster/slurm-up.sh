#!/usr/bin/env bash
# Start a single-node SLURM test cluster on this host (Debian/Ubuntu, as root, no systemd).
#
#   sudo tests/cluster/slurm-up.sh                 # no accounting database (squeue-based status)
#   sudo tests/cluster/slurm-up.sh --accounting    # plus slurmdbd + MariaDB (sacct works)
#   sudo tests/cluster/slurm-down.sh               # stop what this script started (pid files)
#
# What it does (each step is skipped when already done, so it is safe to run repeatedly):
#   1. installs Debian's  slurmctld slurmd slurm-client munge  (with --accounting also
#      slurmdbd mariadb-server) with apt-get, only if missing
#   2. creates /etc/munge/munge.key if missing
#   3. writes /etc/slurm/slurm.conf for this host: one node (CPUs from nproc, RealMemory from
#      /proc/meminfo minus a margin), partition "debug" (Default=YES), proctrack/linuxproc +
#      task/none (no cgroups needed), select/cons_tres with CR_Core_Memory, DefMemPerCPU (a job
#      without memory request must not take the whole node), MinJobAge (squeue keeps finished
#      jobs long enough for squeue-based status checks).  State, spool, logs and pid files live
#      under $OBSSTUDY_SLURM_DIR (default /var/tmp/obsstudy-slurm).
#   4. starts munged (as user munge), [mariadbd, slurmdbd,] slurmctld and slurmd as daemons with
#      pid files (no systemd)
#   5. waits (bounded) until sinfo shows the node idle, then runs `srun hostname` and an
#      `sbatch --wrap` job as a smoke test.
#
# Environment knobs:
#   OBSSTUDY_SLURM_DIR      work dir for state/spool/logs/pids   (default /var/tmp/obsstudy-slurm)
#   SLURM_UP_ACCOUNTING=1   same as --accounting
#   SLURM_UP_TIMEOUT        seconds to wait for the node to become idle (default 60)
#   SLURM_MIN_JOB_AGE       MinJobAge in seconds (default 3600, longer than tests/test_slurm.py's
#                           45-minute run timeout, so squeue still lists a run's first job at
#                           its end; must be >= 600)
#   SLURM_MEM_MARGIN_MB     memory kept back from RealMemory (default: max(512, 10% of MemTotal))
#   SLURM_UP_FORCE_CONF=1   overwrite an /etc/slurm/slurm.conf this script did not write
#   SLURM_UP_NO_INSTALL=1   never call apt-get (fail if the packages are missing)
#
# Exit codes: 0 ok; 2 usage / not root; 3 cannot install (no apt-get / install failed);
#             4 foreign slurm.conf present; 5 a daemon failed to start; 6 node not idle in time;
#             7 smoke-test job failed.
set -euo pipefail

PROG=slurm-up
MARKER="# written by obsstudy tests/cluster/slurm-up.sh"
WORK=${OBSSTUDY_SLURM_DIR:-/var/tmp/obsstudy-slurm}
TIMEOUT=${SLURM_UP_TIMEOUT:-60}
MIN_JOB_AGE=${SLURM_MIN_JOB_AGE:-3600}
ACCOUNTING=${SLURM_UP_ACCOUNTING:-0}
CONF_DIR=/etc/slurm
CONF=$CONF_DIR/slurm.conf
DBD_CONF=$CONF_DIR/slurmdbd.conf
CLUSTER=obsstudy
T0=$(date +%s.%N)

say()  { printf '[%s] %s\n' "$PROG" "$*"; }
die()  { local rc=$1; shift; printf '[%s] ERROR: %s\n' "$PROG" "$*" >&2; exit "$rc"; }
elapsed() { awk -v a="$T0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}'; }
alive() { [[ -s $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

for arg in "$@"; do
    case $arg in
        --accounting) ACCOUNTING=1 ;;
        -h|--help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
        *) die 2 "unknown argument '$arg' (usage: $0 [--accounting])" ;;
    esac
done

# ---------------------------------------------------------------- preconditions
[[ $(id -u) -eq 0 ]] || die 2 "must run as root (it installs packages and starts slurmctld/slurmd/munged); try: sudo $0"
[[ $MIN_JOB_AGE =~ ^[0-9]+$ && $MIN_JOB_AGE -ge 600 ]] \
    || die 2 "SLURM_MIN_JOB_AGE=$MIN_JOB_AGE: must be >= 600 (squeue-based status checks would lose finished jobs)"
command -v dpkg-query >/dev/null || die 3 "no dpkg: this script needs Debian or Ubuntu"

# ---------------------------------------------------------------- 1. packages
PKGS=(slurmctld slurmd slurm-client munge)
(( ACCOUNTING )) && PKGS+=(slurmdbd mariadb-server)
missing=()
for p in "${PKGS[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
    [[ ${SLURM_UP_NO_INSTALL:-0} == 1 ]] && die 3 "packages missing (${missing[*]}) and SLURM_UP_NO_INSTALL=1"
    command -v apt-get >/dev/null || die 3 "packages missing (${missing[*]}) and no apt-get: this script needs Debian/Ubuntu"
    say "installing ${missing[*]} (apt-get) ..."
    export DEBIAN_FRONTEND=noninteractive
    # the postinst scripts try to start services; without systemd that fails harmlessly
    if ! apt-get install -y --no-install-recommends "${missing[@]}" >"/tmp/$PROG-apt.log" 2>&1; then
        say "apt-get install failed; refreshing package lists and retrying"
        apt-get update >>"/tmp/$PROG-apt.log" 2>&1 || true
        apt-get install -y --no-install-recommends "${missing[@]}" >>"/tmp/$PROG-apt.log" 2>&1 \
            || die 3 "apt-get install ${missing[*]} failed (no network or no package mirror?); see /tmp/$PROG-apt.log"
    fi
    say "installed ${missing[*]} ($(elapsed) s)"
else
    say "packages present: ${PKGS[*]} (slurm $(dpkg-query -W -f='${Version}' slurmctld))"
fi
for b in munged munge unmunge slurmctld slurmd sinfo srun sbatch squeue scontrol; do
    command -v "$b" >/dev/null || die 3 "$b not found after installation"
done
if (( ACCOUNTING )); then
    for b in slurmdbd sacct sacctmgr mariadbd mariadb-install-db mariadb; do
        command -v "$b" >/dev/null || die 3 "$b not found after installation"
    done
fi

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
# the node name must resolve for slurmd/slurmctld; otherwise use localhost everywhere
getent hosts "$NODE" >/dev/null 2>&1 || NODE=localhost
CPUS=$(nproc)
MEM_TOTAL_MB=$(awk '/^MemTotal:/{print int($2/1024)}' /proc/meminfo)
MARGIN=${SLURM_MEM_MARGIN_MB:-$(( MEM_TOTAL_MB / 10 > 512 ? MEM_TOTAL_MB / 10 : 512 ))}
REAL_MEM=$(( MEM_TOTAL_MB - MARGIN ))
(( REAL_MEM >= 512 )) || die 3 "only ${MEM_TOTAL_MB} MB memory; need at least $((512 + MARGIN)) MB"
DEF_MEM_PER_CPU=$(( REAL_MEM / CPUS ))
if (( DEF_MEM_PER_CPU > 2048 )); then DEF_MEM_PER_CPU=2048; fi
# slurmd must run as root anyway; a root slurmctld/slurmdbd avoids ownership problems in $WORK
SLURM_USER=root

install -d -m 0755 "$CONF_DIR" "$WORK" "$WORK/state" "$WORK/spool" "$WORK/spool/slurmd" "$WORK/log" "$WORK/run"

if (( ACCOUNTING )); then
    ACCT_LINES="# accounting database: slurmdbd + MariaDB (sacct works)
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=$NODE
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=5"
else
    ACCT_LINES="# no accounting database: sacct does not work; use squeue-based status (MinJobAge keeps records)
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none"
fi

NEW_CONF=$(cat <<EOF
$MARKER -- test cluster, do not use in production
ClusterName=$CLUSTER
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
$ACCT_LINES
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

if [[ -e $CONF ]] && ! grep -qF "$MARKER" "$CONF"; then
    if [[ ${SLURM_UP_FORCE_CONF:-0} == 1 ]]; then
        cp -p "$CONF" "$CONF.obsstudy-backup.$(date +%s)"
        say "backed up foreign $CONF (SLURM_UP_FORCE_CONF=1)"
    else
        die 4 "$CONF exists and was not written by this script; refusing to overwrite (set SLURM_UP_FORCE_CONF=1 to back it up and replace it)"
    fi
fi
CONF_CHANGED=0
if [[ ! -e $CONF ]] || [[ "$(cat "$CONF")" != "$NEW_CONF" ]]; then
    printf '%s\n' "$NEW_CONF" >"$CONF"
    chmod 0644 "$CONF"
    CONF_CHANGED=1
    say "wrote $CONF: node $NODE, CPUs=$CPUS, RealMemory=${REAL_MEM} MB (MemTotal ${MEM_TOTAL_MB} - margin ${MARGIN}), DefMemPerCPU=$DEF_MEM_PER_CPU, MinJobAge=$MIN_JOB_AGE, partition debug, accounting $( (( ACCOUNTING )) && echo slurmdbd || echo none )"
else
    say "$CONF up to date (node $NODE, CPUs=$CPUS, RealMemory=${REAL_MEM} MB, accounting $( (( ACCOUNTING )) && echo slurmdbd || echo none ))"
fi

# ---------------------------------------------------------------- 4. daemons
munge_ok() { munge -n 2>/dev/null | unmunge >/dev/null 2>&1; }

# munged: reuse a working munged (e.g. one started by systemd) and do not claim it as ours
if munge_ok; then
    say "munged already answering ($( [[ -s $WORK/run/munged.pid ]] && echo 'started by us' || echo 'not ours, left alone' ))"
else
    rm -f /run/munge/munge.socket.2 /run/munge/munge.socket.2.lock "$WORK/run/munged.pid"
    runuser -u munge -- /usr/sbin/munged --pid-file=/run/munge/munged.pid \
        || die 5 "munged failed to start; see /var/log/munge/munged.log"
    for _ in $(seq 50); do munge_ok && break; sleep 0.1; done
    munge_ok || die 5 "munged started but 'munge -n | unmunge' fails; see /var/log/munge/munged.log"
    cp /run/munge/munged.pid "$WORK/run/munged.pid"
    say "started munged (pid $(cat "$WORK/run/munged.pid"))"
fi

stop_pid() {  # name: stop our daemon, waiting for the process (daemons unlink pid files early)
    local name=$1 pid
    alive "$WORK/run/$name.pid" || { rm -f "$WORK/run/$name.pid"; return 0; }
    pid=$(cat "$WORK/run/$name.pid")
    say "config changed: restarting $name (pid $pid)"
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then kill -9 "$pid" 2>/dev/null || true; sleep 0.3; fi
    rm -f "$WORK/run/$name.pid"
}

start_daemon() {  # name, command...   (the command daemonises and writes $WORK/run/name.pid)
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

if (( CONF_CHANGED )); then
    stop_pid slurmd
    stop_pid slurmctld
fi

if (( ACCOUNTING )); then
    # ---- MariaDB on 127.0.0.1:3306 with its data under $WORK/mysql (no systemd)
    DB_PASS_FILE=$WORK/run/dbpass
    [[ -s $DB_PASS_FILE ]] || { head -c 18 /dev/urandom | base64 | tr -dc 'A-Za-z0-9' >"$DB_PASS_FILE"; chmod 600 "$DB_PASS_FILE"; }
    DB_PASS=$(cat "$DB_PASS_FILE")
    SOCK=$WORK/run/mysqld.sock
    if [[ ! -d $WORK/mysql/mysql ]]; then
        install -d -o mysql -g mysql -m 0750 "$WORK/mysql"
        mariadb-install-db --user=mysql --datadir="$WORK/mysql" --auth-root-authentication-method=socket \
            --skip-test-db >"$WORK/log/mariadb-install.log" 2>&1 \
            || die 5 "mariadb-install-db failed; see $WORK/log/mariadb-install.log"
        say "initialised MariaDB data dir $WORK/mysql"
    fi
    chown mysql:mysql "$WORK/run"  # socket + pid file
    if alive "$WORK/run/mariadbd.pid"; then
        say "mariadbd already running (pid $(cat "$WORK/run/mariadbd.pid"))"
    else
        pgrep -x mariadbd >/dev/null 2>&1 && die 5 "a mariadbd not started by this script is running; stop it first"
        setsid mariadbd --user=mysql --datadir="$WORK/mysql" --socket="$SOCK" --pid-file="$WORK/run/mariadbd.pid" \
            --bind-address=127.0.0.1 --port=3306 --skip-name-resolve --log-error="$WORK/log/mariadbd.log" \
            --innodb-buffer-pool-size=128M --innodb-lock-wait-timeout=900 </dev/null >/dev/null 2>&1 &
        for _ in $(seq 300); do mariadb --socket="$SOCK" -e 'select 1' >/dev/null 2>&1 && break; sleep 0.1; done
        mariadb --socket="$SOCK" -e 'select 1' >/dev/null 2>&1 || die 5 "mariadbd did not come up; see $WORK/log/mariadbd.log"
        say "started mariadbd (pid $(cat "$WORK/run/mariadbd.pid"))"
    fi
    mariadb --socket="$SOCK" <<SQL || die 5 "could not create the slurm database user"
CREATE DATABASE IF NOT EXISTS slurm_acct_db;
CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY '$DB_PASS';
ALTER USER 'slurm'@'127.0.0.1' IDENTIFIED BY '$DB_PASS';
GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';
FLUSH PRIVILEGES;
SQL
    NEW_DBD=$(cat <<EOF
$MARKER -- test cluster, do not use in production
AuthType=auth/munge
DbdHost=$NODE
DbdAddr=127.0.0.1
SlurmUser=$SLURM_USER
PidFile=$WORK/run/slurmdbd.pid
LogFile=$WORK/log/slurmdbd.log
DebugLevel=info
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=3306
StorageUser=slurm
StoragePass=$DB_PASS
StorageLoc=slurm_acct_db
EOF
)
    if [[ ! -e $DBD_CONF ]] || [[ "$(cat "$DBD_CONF")" != "$NEW_DBD" ]]; then
        [[ -e $DBD_CONF ]] && ! grep -qF "$MARKER" "$DBD_CONF" && [[ ${SLURM_UP_FORCE_CONF:-0} != 1 ]] \
            && die 4 "$DBD_CONF exists and was not written by this script (SLURM_UP_FORCE_CONF=1 to replace)"
        printf '%s\n' "$NEW_DBD" >"$DBD_CONF"
        chmod 0600 "$DBD_CONF"
        stop_pid slurmdbd
        say "wrote $DBD_CONF"
    fi
    start_daemon slurmdbd /usr/sbin/slurmdbd
    for _ in $(seq 100); do sacctmgr -n list cluster >/dev/null 2>&1 && break; sleep 0.2; done
    sacctmgr -n list cluster >/dev/null 2>&1 || die 5 "slurmdbd does not answer; see $WORK/log/slurmdbd.log"
    if ! sacctmgr -n -P list cluster format=cluster | grep -qx "$CLUSTER"; then
        sacctmgr -i add cluster "$CLUSTER" >/dev/null
    fi
    # an account for the tests (slurm_account=obsstudy); root is its default user
    sacctmgr -n -P list account format=account | grep -qx obsstudy \
        || sacctmgr -i add account obsstudy Cluster="$CLUSTER" Description="obsstudy tests" Organization=obsstudy >/dev/null
    sacctmgr -n -P list assoc user=root account=obsstudy format=account | grep -qx obsstudy \
        || sacctmgr -i add user root Account=obsstudy Cluster="$CLUSTER" >/dev/null
    say "accounting: cluster $CLUSTER, account obsstudy (user root) registered in slurmdbd"
fi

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
jid=$(sbatch --parsable -o "$smoke" --mem=100 -t 1 --wrap 'echo ok-from-$SLURM_JOB_ID' 2>&1) \
    || die 7 "smoke test 'sbatch --wrap' refused: $jid"
# poll squeue ourselves: sbatch --wait only looks every 10 s
jstate=""
for _ in $(seq 300); do
    jstate=$(squeue -h -j "$jid" -t all -o '%T' 2>/dev/null || true)
    case $jstate in COMPLETED|FAILED|CANCELLED|TIMEOUT|NODE_FAIL|OUT_OF_MEMORY|BOOT_FAIL) break ;; esac
    sleep 0.2
done
[[ $jstate == COMPLETED ]] || die 7 "smoke test sbatch job $jid ended '${jstate:-unknown}' (see $WORK/log/slurmd.log)"
for _ in $(seq 25); do grep -q "ok-from-$jid" "$smoke" 2>/dev/null && break; sleep 0.2; done
grep -q "ok-from-$jid" "$smoke" || die 7 "sbatch job $jid completed but wrote '$(cat "$smoke" 2>/dev/null)'"
say "sbatch --wrap job $jid COMPLETED, output ok; squeue keeps finished jobs for MinJobAge=${MIN_JOB_AGE}s"
if (( ACCOUNTING )); then
    acct=""
    for _ in $(seq 50); do
        acct=$(sacct -n -X -P -j "$jid" -o JobID,State 2>/dev/null | head -1 || true)
        [[ $acct == *COMPLETED* ]] && break; sleep 0.2
    done
    [[ $acct == *COMPLETED* ]] || die 7 "sacct does not know job $jid (got '$acct'); see $WORK/log/slurmdbd.log"
    say "sacct -j $jid -> $acct"
fi

sinfo
say "SLURM test cluster up in $(elapsed) s; config $CONF, state/logs in $WORK; stop with tests/cluster/slurm-down.sh"
