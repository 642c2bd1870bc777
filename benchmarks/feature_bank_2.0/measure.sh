#!/usr/bin/env bash
# Everything the benchmark 2.0 bank is judged by, measured on a trained bank directory:
#   bash benchmarks/feature_bank_2.0/measure.sh BANK_DIR        (default bank-run)
# It writes here: the cards table, the transfer matrix (also the package's), the test-building
# readouts, the selector's sets on the new matrix and the encoder's speed. One torch thread.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
bank="${1:-bank-run}"
export OMP_NUM_THREADS=1
midbench features cards --bank "$bank" > "$here/cards.md"
cp "$bank"/*.json "$here/"
midbench features transfer --bank "$bank" --frames "$bank/frames" --out "$here/transfer.tsv" | tee "$here/transfer.txt"
midbench features readouts --bank "$bank" --frames "$bank/frames" --split test --json "$here/readouts_test.json" \
  | tee "$here/readouts_test.md"
for k in 1 2 3 4; do
  midbench select-features --k "$k" --affinity "$here/transfer.tsv"
done > "$here/selector.txt"
midbench features bench --batch 512 --repeats 10 > "$here/speed.txt"
