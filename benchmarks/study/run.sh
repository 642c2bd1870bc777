#!/usr/bin/env bash
# The reference study in the background, resumable on any machine with this repository: put back the
# runs the repository holds, sweep on both cores (one torch thread a run), and commit each finished
# run's small files (benchmarks/study/runs/, that folder alone) within ten minutes of its landing,
# and the finished agents' reference results and policies (baselines/reference/, reference.py). When
# every run of study.yaml has finished, the top three single features of MidNav and MidExplore get
# seeds 5-9 (top_three.py edits and commits study.yaml) and it sweeps again; at the end, the shipped policies'
# runs trained on another machine (no checkpoint here) are trained again.
#   nohup bash benchmarks/study/run.sh [OUT] > study.log 2>&1 &        (OUT: runs/study)
#   WORKERS=1 nohup bash benchmarks/study/run.sh ...                   (one core, while the other is busy)
#   touch runs/study/DRAIN          (stop cleanly: no run starts, those in flight finish and are committed)
# Feature runs read the shipped bank (the 2.0 bank, 6,000 steps a feature; their configs record its weights).
set -euo pipefail
cd "$(dirname "$0")/../.."
python3 -c "from midbench.precision import hardware as h; print('run.sh: bf16 products in', h()['bf16_kernels'])"
out="${1:-runs/study}"
python3 benchmarks/study/collect.py "$out" --restore
rm -f "$out/DRAIN"
started=$(date -u +%Y-%m-%dT%H:%M:%SZ)
tick() { python3 benchmarks/study/budget.py --clock "$started" --workers "${WORKERS:-2}" || true; }   # runs/sweeps.csv
tick
while true; do
  OMP_NUM_THREADS=1 midbench sweep benchmarks/study/study.yaml --out "$out" --workers "${WORKERS:-2}" &
  sweep=$!
  while kill -0 "$sweep" 2>/dev/null; do
    timeout 600 tail --pid="$sweep" -f /dev/null || true    # ten minutes, or until the sweep ends
    python3 benchmarks/study/collect.py "$out" --commit || true    # (with the clock as of the last tick)
    python3 benchmarks/study/reference.py --runs "$out" --commit || true
    tick
  done
  wait "$sweep"
  python3 benchmarks/study/collect.py "$out" --commit
  python3 benchmarks/study/reference.py --runs "$out" --commit
  tick
  if [ -e "$out/DRAIN" ]; then break; fi
  # every run of the file finished: the top three single features (once a task) get seeds 5-9
  if ! python3 benchmarks/study/top_three.py --runs "$out" --write --commit; then break; fi
done
git add benchmarks/study/runs/sweeps.csv && git commit -q -m "Study: the sweep's clock (run.sh)" -- benchmarks/study/runs/sweeps.csv || true
if [ ! -e "$out/DRAIN" ]; then    # every run finished: train again the shipped policies' runs trained elsewhere
  python3 benchmarks/study/reference.py --runs "$out" --retrain --commit
  python3 benchmarks/study/collect.py "$out" --commit    # their retrained.json (and replaced files)
fi
