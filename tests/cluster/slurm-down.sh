#!/usr/bin/env bash
# Stop the SLURM test cluster started by tests/cluster/slurm-up.sh (by pid file only).
#
#   sudo tests/cluster/slurm-down.sh            # stop slurmd, slurmctld, munged (if we started it)
#   sudo tests/cluster/slurm-down.sh --purge    # also delete state/logs and our /etc/slurm/slurm.conf
#
# Safe to run repeatedly: daemons that are not running are reported and skipped.
# Exit codes: 0 ok; 2 not root; 5 a daemon did not stop.
set -euo pipefail
PROG=slurm-down
MARKER="# written by obsstudy tests/cluster/slurm-up.sh"
WORK=${OBSSTUDY_SLURM_DIR:-/var/tmp/obsstudy-slurm}
PURGE=0
case ${1:-} in
    --purge) PURGE=1 ;;
    "") ;;
    *) echo "usage: $0 [--purge]" >&2; exit 2 ;;
esac
say() { printf '[%s] %s\n' "$PROG" "$*"; }
die() { local rc=$1; shift; printf '[%s] ERROR: %s\n' "$PROG" "$*" >&2; exit "$rc"; }
[[ $(id -u) -eq 0 ]] || die 2 "must run as root (the daemons run as root/munge); try: sudo $0"

rc=0
stop() {  # name pidfile [expected-comm]
    local name=$1 pidfile=$2 pid comm
    if [[ ! -s $pidfile ]]; then say "$name: no pid file ($pidfile), nothing to stop"; return; fi
    pid=$(cat "$pidfile")
    if ! kill -0 "$pid" 2>/dev/null; then
        say "$name: pid $pid not running (stale pid file removed)"; rm -f "$pidfile"; return
    fi
    comm=$(cat "/proc/$pid/comm" 2>/dev/null || true)
    if [[ $comm != "$name"* ]]; then   # pid reused by something else: never kill that
        say "$name: pid $pid is '$comm', not $name; stale pid file removed"; rm -f "$pidfile"; return
    fi
    kill -TERM "$pid" 2>/dev/null || true
    for _ in $(seq 150); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then
        say "$name: pid $pid ignored SIGTERM for 15 s, sending SIGKILL"
        kill -KILL "$pid" 2>/dev/null || true; sleep 0.5
    fi
    if kill -0 "$pid" 2>/dev/null; then say "$name: pid $pid still alive"; rc=5; return; fi
    rm -f "$pidfile"
    say "stopped $name (pid $pid)"
}

# cancel leftover jobs so that slurmstepd children do not outlive slurmd
if [[ -s $WORK/run/slurmctld.pid ]] && kill -0 "$(cat "$WORK/run/slurmctld.pid")" 2>/dev/null \
   && command -v scancel >/dev/null; then
    ids=$(squeue -h -t pending,running,suspended -o %i 2>/dev/null | tr '\n' ' ' || true)
    if [[ -n ${ids// /} ]]; then
        # shellcheck disable=SC2086
        scancel $ids 2>/dev/null || true
        say "cancelled job(s) still on the test cluster: $ids"; sleep 2
    fi
fi
stop slurmd    "$WORK/run/slurmd.pid"
stop slurmctld "$WORK/run/slurmctld.pid"
# accounting mode (slurm-up.sh --accounting)
[[ -e $WORK/run/slurmdbd.pid ]] && stop slurmdbd "$WORK/run/slurmdbd.pid"
[[ -e $WORK/run/mariadbd.pid ]] && stop mariadbd "$WORK/run/mariadbd.pid"
# munged: only if slurm-up.sh started it (it copies munged's pid file into $WORK/run)
if [[ -s $WORK/run/munged.pid ]]; then
    stop munged "$WORK/run/munged.pid"
    rm -f /run/munge/munged.pid
else
    say "munged: not started by slurm-up.sh, left alone"
fi

if (( PURGE )); then
    rm -rf -- "$WORK"
    for f in /etc/slurm/slurm.conf /etc/slurm/slurmdbd.conf; do
        if [[ -f $f ]] && grep -qF "$MARKER" "$f"; then rm -f "$f"; say "removed $f (ours)"; fi
    done
    say "purged $WORK"
fi
exit $rc
