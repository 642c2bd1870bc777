#!/usr/bin/env bash
# The reference study in the background, resumable on any machine with this repository: put back the
# runs the repository holds, sweep on both cores (one torch thread a run), and commit each finished
# run's small files (benchmarks/study/runs/, that folder alone) within ten minutes of its landing,
# and the finished agents' reference results and policies (baselines/reference/, reference.py).
#   nohup bash benchmarks/study/run.sh [OUT] > study.log 2>&1 &        (OUT: runs/study)
#   WORKERS=1 nohup bash benchmarks/study/run.sh ...                   (one core, while the other is busy)
# Feature runs read the shipped bank: start this only once the 6,000-step bank ships (PROTOCOL.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
out="${1:-runs/study}"
python3 benchmarks/study/collect.py "$out" --restore
OMP_NUM_THREADS=1 midbench sweep benchmarks/study/study.yaml --out "$out" --workers "${WORKERS:-2}" &
sweep=$!
while kill -0 "$sweep" 2>/dev/null; do
  sleep 600
  python3 benchmarks/study/collect.py "$out" --commit || true
  python3 benchmarks/study/reference.py --runs "$out" --commit || true
done
wait "$sweep"
python3 benchmarks/study/collect.py "$out" --commit
python3 benchmarks/study/reference.py --runs "$out" --commit
