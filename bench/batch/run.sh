#!/usr/bin/env bash
# Issue #25's batch benchmark: 200 synthetic takes (`mocap synth --preview 200`) solved
#  1. in one batch (`mocap solve TAKES --out-dir`, two at once),
#  2. as 200 separate `mocap solve` runs, two at a time (xargs -P 2),
#  3. as the OpenCue job farm/opencue/solve_outline.py makes: the job specification is
#     serialised by PyOutline itself ($MOCAP_OPENCUE_PYTHON: a Python with
#     `opencue-pyoutline packaging`), then each of its frames' commands is run as RQD runs
#     it, with #IFRAME# set (no Cuebot here),
#  4. through Slurm: a single-node Slurm of Debian's packages (slurmctld, slurmd, munge),
#     started here and stopped at the end, running farm/slurm/solve.sbatch as a 4-task
#     array job,
# and checks that all of them give the same files, byte for byte.
#
# Usage: bench/batch/run.sh [OUTDIR]  (Slurm needs root and `apt-get install slurmd
# slurmctld slurm-client munge`; without them, or without PyOutline, that step is skipped
# with a message)
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
root=$PWD
out=$(realpath -m "${1:-bench/out/batch}")
rm -rf "$out"
mkdir -p "$out/takes"
cargo build --release -q -p mocap-cli --bin mocap
mocap=$root/target/release/mocap
shared=${MOCAP_SHARED:-../shared}
"$mocap" -q synth --motions "$shared/motions" --out "$out/synth" --subjects 20 --preview 200
for f in "$out"/synth/preview/*_raw.c3d; do ln -s "$f" "$out/takes/$(basename "$f")"; done
count=$(ls "$out/takes" | wc -l)

t0=$(date +%s.%N)
"$mocap" solve "$out/takes" --out-dir "$out/batch" --format bvh --jobs 2 --report "$out/batch.json" > "$out/batch.txt" 2> "$out/batch.err"
t1=$(date +%s.%N)
frames=$(python3 -c "import json,sys; print(sum(t['frames'] for t in json.load(open(sys.argv[1]))['takes']))" "$out/batch.json")
echo "$count takes, $frames frames"
mkdir -p "$out/single"
ls "$out"/takes/*.c3d | xargs -P 2 -I{} sh -c '"$0" -q solve "$1" "$2/$(basename "$1" .c3d).bvh"' "$mocap" {} "$out/single"
t2=$(date +%s.%N)
python3 - "$t0" "$t1" "$t2" "$count" "$frames" <<'PYEOF'
import sys
t0, t1, t2, n, frames = map(float, sys.argv[1:])
print(f"batch:    {t1 - t0:7.1f} s  {n / (t1 - t0):6.2f} takes/s  {frames / (t1 - t0):8.0f} frames/s")
print(f"separate: {t2 - t1:7.1f} s  {n / (t2 - t1):6.2f} takes/s  {frames / (t2 - t1):8.0f} frames/s")
PYEOF
diff -rq "$out/batch" "$out/single" && echo "batch and separate runs: the same $count files, byte for byte"

cue_python=${MOCAP_OPENCUE_PYTHON:-python3}
if "$cue_python" -c "import outline" 2> /dev/null; then
    "$cue_python" farm/opencue/solve_outline.py "$out/takes" "$out/opencue" --shards 4 --mocap "$mocap" --print \
        -- --format bvh > "$out/opencue.xml"
    t5=$(date +%s.%N)
    python3 - "$out/opencue.xml" <<'PYEOF'
import subprocess, sys, xml.etree.ElementTree as ET
layer = ET.parse(sys.argv[1]).getroot().find("job/layers/layer")
first, last = map(int, layer.findtext("range").split("-"))
cmd = layer.findtext("cmd")
assert "--shard #IFRAME#/4" in cmd, cmd
log = open(sys.argv[1] + ".log", "w")
procs = [subprocess.Popen(cmd.replace("#IFRAME#", str(f)), shell=True, stdout=log, stderr=log) for f in range(first, last + 1)]
sys.exit(max(p.wait() for p in procs))
PYEOF
    t6=$(date +%s.%N)
    python3 -c "import sys; a, b, n = map(float, sys.argv[1:]); print(f'opencue:  {b - a:7.1f} s  {n / (b - a):6.2f} takes/s (4 frames of one layer, run as RQD would)')" "$t5" "$t6" "$count"
    diff -rq -x 'report-*' "$out/batch" "$out/opencue" && echo "batch and the OpenCue job's frames: the same $count files, byte for byte"
else
    echo "SKIPPED: OpenCue job (set MOCAP_OPENCUE_PYTHON to a Python with opencue-pyoutline and packaging)"
fi

if [ "$(id -u)" != 0 ] || ! command -v slurmctld > /dev/null || ! command -v munged > /dev/null; then
    echo "SKIPPED: Slurm (needs root and Debian's slurmd slurmctld slurm-client munge)"
    exit 0
fi
slurm=$out/slurm-state
mkdir -p "$slurm"/{state,spool,run} "$out/slurm"
[ -f /etc/munge/munge.key ] || mungekey --create --keyfile=/etc/munge/munge.key
mkdir -p /run/munge && chown munge:munge /run/munge 2> /dev/null || true
if ! munge -n > /dev/null 2>&1; then
    (munged --force 2>/dev/null || sudo -u munge munged) && sleep 1
    started_munge=1
fi
host=$(hostname -s)
cat > "$slurm/slurm.conf" <<CONF
ClusterName=bench
SlurmctldHost=$host
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$slurm/state
SlurmdSpoolDir=$slurm/spool
SlurmctldPidFile=$slurm/run/slurmctld.pid
SlurmdPidFile=$slurm/run/slurmd.pid
SlurmctldLogFile=$slurm/slurmctld.log
SlurmdLogFile=$slurm/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
NodeName=$host CPUs=$(nproc) RealMemory=$(($(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024)) State=UNKNOWN
PartitionName=bench Nodes=$host Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF=$slurm/slurm.conf
slurmctld -f "$SLURM_CONF"
slurmd -f "$SLURM_CONF"
stop() {
    scontrol shutdown > /dev/null 2>&1 || true
    for _ in $(seq 20); do pgrep -f "slurm(ctld|d) -f $SLURM_CONF" > /dev/null || break; sleep 0.5; done
    pkill -f "slurm(ctld|d) -f $SLURM_CONF" 2> /dev/null || true
    if [ -n "${started_munge:-}" ]; then pkill munged || true; fi
}
trap stop EXIT
for _ in $(seq 30); do sinfo -h -o %T 2> /dev/null | grep -q idle && break; sleep 1; done
sinfo
t3=$(date +%s.%N)
(cd "$out/slurm" && MOCAP=$mocap sbatch --wait --array=0-3 --cpus-per-task=1 "$root/farm/slurm/solve.sbatch" \
    "$out/takes" "$out/slurm" --format bvh)
t4=$(date +%s.%N)
python3 -c "import sys; t3, t4, n = map(float, sys.argv[1:]); print(f'slurm:    {t4 - t3:7.1f} s  {n / (t4 - t3):6.2f} takes/s (4 array tasks, 1 CPU each)')" "$t3" "$t4" "$count"
sacct -n -X -o JobID,State,ExitCode 2> /dev/null | head -8 || true
diff -rq -x 'report-*' -x '*.log' "$out/batch" "$out/slurm" && echo "batch and Slurm: the same $count files, byte for byte"
