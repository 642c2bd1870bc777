"""Do longer schedules help the bank? Own-target linear readouts on test-building frames (the bar
``midbench features readouts`` measures) for the features two bank directories both hold.

    python3 benchmarks/feature_bank_2.0/compare_steps.py bank-run bank-6k --frames bank-run/frames
"""

from __future__ import annotations

import argparse
from pathlib import Path

from midbench.features import FEATURES
from midbench.features.bank import FeatureBank
from midbench.features.networks import random_projection
from midbench.features.recipe import Recipe
from midbench.features.train import beats_controls, control_seeds, load_or_render
from midbench.features.transfer import own_target_readouts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("banks", type=Path, nargs="+")
    parser.add_argument("--frames", type=Path, required=True, help="the frame cache directory")
    parser.add_argument("--split", default="test")
    args = parser.parse_args()
    shared = [f for f in FEATURES if all((b / f"{f}.pt").is_file() for b in args.banks)]
    train = load_or_render("learn", 3000, 1, args.frames)
    scored = load_or_render(args.split, 2000, 0, args.frames)
    controls = [random_projection(s) for s in control_seeds(Recipe())]
    print(f"own-target linear readouts on 2000 {args.split}-building frames; ratio = controls' mean error / error")
    print("| feature | " + " | ".join(f"{b.name} error | ratio | beats" for b in args.banks) + " |")
    print("|---|" + "---|---|---|" * len(args.banks))
    rows = {}
    for bank_dir in args.banks:
        encoders = dict(zip(shared, FeatureBank(shared, bank_dir).encoders, strict=True))
        rows[bank_dir] = own_target_readouts(encoders, controls, train, scored, progress=False)
    for f in shared:
        cells = []
        for bank_dir in args.banks:
            r = rows[bank_dir][f]
            ratio = sum(r["controls"]) / len(r["controls"]) / r["error"]
            beats = "yes" if beats_controls(r["error"], r["controls"]) else "NO"
            cells.append(f"{r['error']:.4f} | {ratio:.2f} | {beats}")
        print(f"| {f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
