"""Training throughput of one zoo agent in bf16 with each kind of kernels for its matrix products,
and in fp32, on this CPU (one torch thread, the same process, one after the other):

- ``oneDNN bf16``: torch's own kernels, oneDNN's bf16 ones (on AVX-512 without bf16 instructions
  oneDNN emulates them; on an AVX2-only CPU oneDNN has none and this row is left out);
- ``float32 kernels``: :func:`midbench.precision.matrix_kernels`'s float32 kernels on the bf16 values;
- ``fp32``: the float32 learner.

What bf16 runs in by default is ``bf16_in_onednn`` (oneDNN only where the CPU has bf16 instructions):
this is the measurement that choice rests on (PROTOCOL.md, study-2.1: 2026-12-23).

    python3 benchmarks/precision/train_kernels.py [--task MidNav] [--agent scratch] [--frames 2048]
"""

from __future__ import annotations

import argparse

import torch

from midbench import precision as numerics
from midbench.baselines.bench import training_throughput


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="MidNav")
    parser.add_argument("--agent", default="scratch")
    parser.add_argument("--frames", type=int, default=2048)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"{torch.backends.cpu.get_cpu_capability()}, bf16 instructions: {numerics.cpu_has_bf16()}, oneDNN bf16 "
          f"kernels: {numerics.onednn_has_bf16()}; {args.agent} on {args.task}, {args.frames} frames, 1 thread")
    chosen = numerics.bf16_in_onednn
    rows = [("float32 kernels", "bf16", lambda: False), ("fp32", "fp32", chosen)]
    if numerics.onednn_has_bf16():
        rows.insert(0, ("oneDNN bf16", "bf16", lambda: True))
    try:
        for name, precision, in_onednn in rows:
            numerics.bf16_in_onednn = in_onednn  # matrix_kernels asks it at every region
            row = training_throughput(args.task, args.agent, args.frames, 1, precision=precision)
            print(f"{name:16s} {row['frames_per_second']:7.1f} frames/s  (updates "
                  f"{row['update_samples_per_second']:.0f} samples/s)", flush=True)
    finally:
        numerics.bf16_in_onednn = chosen


if __name__ == "__main__":
    main()
