#!/usr/bin/env bash
# Stop what scripts/slurm-up.sh DIR started (slurmd, slurmctld, slurmdbd, MariaDB; munged stays).
B=$(realpath -m "${1:?usage: slurm-down.sh DIR}")
for pidfile in "$B"/run/slurmd-*.pid "$B/run/slurmctld.pid" "$B/run/slurmdbd.pid" "$B/run/mysql.pid"; do
  [ -f "$pidfile" ] && kill "$(cat "$pidfile")" 2>/dev/null
done
for _ in $(seq 50); do pgrep -f "$B/" >/dev/null || break; sleep 0.1; done
pkill -9 -f "$B/" 2>/dev/null || true
exit 0
