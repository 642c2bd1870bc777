#!/usr/bin/env bash
# The precision learning check: the fp32 and the bf16 sweep side by side, one core each, then the
# analysis. Resumable: run it again and finished runs are skipped, stopped ones resume.
#   bash benchmarks/precision/run.sh [RUNS_DIR]      (default runs/precision)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
runs="${1:-runs/precision}"
mkdir -p "$runs"
for precision in fp32 bf16; do
  OMP_NUM_THREADS=1 midbench sweep "$here/$precision.yaml" --out "$runs/$precision" > "$runs/$precision.log" 2>&1 &
done
wait
python3 "$here/analyse.py" "$runs" --out "$here"
