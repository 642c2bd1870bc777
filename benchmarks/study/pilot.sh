#!/usr/bin/env bash
# study-2.0's pilot (issue 12; withdrawn, its runs removed: study-2.1's is pilot_2.1.yaml), resumable:
# run it again (or twice at once, one per core) until done.
#   bash benchmarks/study/pilot.sh [OUT [TASK ...]]     (default runs/pilot, MidNav MidExplore MidPlan)
#   python3 benchmarks/study/report.py benchmarks/study/pilot_<task>.yaml runs/pilot   # each task's table and curves
set -euo pipefail
out="${1:-runs/pilot}"
shift || true
tasks="${*:-MidNav MidExplore MidPlan}"
export OMP_NUM_THREADS=1
for task in $tasks; do
  midbench sweep "benchmarks/study/pilot_$task.yaml" --out "$out"
done
