#!/usr/bin/env bash
# A real single-node SLURM for tests, without systemd: munge, a private MariaDB, slurmdbd
# (accounting, so `sacct` -- which submitit polls for job states -- answers), slurmctld, slurmd.
# Usage: scripts/slurm-up.sh DIR   (needs root and Debian's slurm-wlm slurmdbd munge mariadb-server)
# Prints `export SLURM_CONF=DIR/slurm.conf`; scripts/slurm-down.sh DIR stops everything.
set -euo pipefail
B=$(realpath -m "${1:?usage: slurm-up.sh DIR}")
H=$(hostname -s)
mkdir -p "$B"/{state,spool,log,mysql,run}
for bin in munged slurmctld slurmd slurmdbd mariadbd mariadb-install-db sacctmgr; do
  command -v "$bin" >/dev/null || [ -x "/usr/sbin/$bin" ] || { echo "slurm-up: $bin missing (apt-get install slurm-wlm slurmdbd munge mariadb-server)" >&2; exit 2; }
done
export PATH="$PATH:/usr/sbin"

# munge
mkdir -p /run/munge /var/log/munge /var/lib/munge /etc/munge
chown munge:munge /run/munge /var/log/munge /var/lib/munge
chmod 0755 /run/munge
[ -f /etc/munge/munge.key ] || { mungekey --create --force 2>/dev/null || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none; }
chown munge:munge /etc/munge/munge.key; chmod 400 /etc/munge/munge.key
if ! munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  runuser -u munge -- munged
  for _ in $(seq 50); do munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break; sleep 0.1; done
fi

# MariaDB on a private socket and port, data under DIR
DBPORT=${GRAFTBENCH_SLURM_DBPORT:-3307}
[ -d "$B/mysql/mysql" ] || mariadb-install-db --datadir="$B/mysql" --user=root --auth-root-authentication-method=normal >"$B/log/mysql-install.log" 2>&1
mariadbd --datadir="$B/mysql" --socket="$B/run/mysql.sock" --port="$DBPORT" --bind-address=127.0.0.1 \
         --pid-file="$B/run/mysql.pid" --user=root --log-error="$B/log/mysql.log" &
for _ in $(seq 300); do [ -S "$B/run/mysql.sock" ] && break; sleep 0.1; done
mariadb --socket="$B/run/mysql.sock" -uroot -e \
  "CREATE DATABASE IF NOT EXISTS slurm_acct_db; CREATE USER IF NOT EXISTS 'slurm'@'localhost' IDENTIFIED BY 'slurm';
   CREATE USER IF NOT EXISTS 'slurm'@'127.0.0.1' IDENTIFIED BY 'slurm';
   GRANT ALL ON slurm_acct_db.* TO 'slurm'@'localhost'; GRANT ALL ON slurm_acct_db.* TO 'slurm'@'127.0.0.1';"

cat > "$B/slurmdbd.conf" <<CONF
AuthType=auth/munge
DbdHost=localhost
DbdPort=6819
SlurmUser=root
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=$DBPORT
StorageUser=slurm
StoragePass=slurm
StorageLoc=slurm_acct_db
PidFile=$B/run/slurmdbd.pid
LogFile=$B/log/slurmdbd.log
CONF
chmod 600 "$B/slurmdbd.conf"

cat > "$B/slurm.conf" <<CONF
ClusterName=graftbench
SlurmctldHost=$H(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$B/state
SlurmdSpoolDir=$B/spool/slurmd-%n
SlurmctldPidFile=$B/run/slurmctld.pid
SlurmdPidFile=$B/run/slurmd-%n.pid
SlurmctldLogFile=$B/log/slurmctld.log
SlurmdLogFile=$B/log/slurmd.log
SlurmctldPort=6817
SlurmdPort=6818
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
AccountingStoragePort=6819
JobCompType=jobcomp/none
MpiDefault=none
SwitchType=switch/none
SchedulerType=sched/backfill
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
SlurmdTimeout=30
InactiveLimit=0
KillWait=5
MinJobAge=300
NodeName=$H NodeAddr=127.0.0.1 CPUs=$(nproc) RealMemory=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 512 )) State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
printf 'CgroupPlugin=autodetect\nConstrainCores=no\nConstrainRAMSpace=no\n' > "$B/cgroup.conf"
export SLURM_CONF="$B/slurm.conf"

slurmdbd  # reads slurmdbd.conf beside $SLURM_CONF
for _ in $(seq 100); do sacctmgr -n list cluster >/dev/null 2>&1 && break; sleep 0.2; done
sacctmgr -i add cluster graftbench >/dev/null 2>&1 || true
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
for _ in $(seq 150); do
  st=$(sinfo -h -o %t 2>/dev/null || true)
  [ "$st" = idle ] && break; sleep 0.2
done
[ "$st" = idle ] || { echo "slurm-up: node not idle ($st); see $B/log" >&2; exit 1; }
echo "export SLURM_CONF=$SLURM_CONF"
