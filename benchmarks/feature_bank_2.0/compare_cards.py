"""The cards of two banks side by side (the features both hold): kept step, val error, the
random-projection controls' mean and range, whether the feature beats them, and the change.

    cd benchmarks/feature_bank_2.0 && python3 compare_cards.py steps2000 .
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from midbench.features import FEATURES


def _card(card: dict) -> str:
    low, high = card["random_projection_val_range"]
    return (f"{card.get('kept_step')} | {card['val_error']:.4f} | {card['random_projection_val_error']:.4f} "
            f"({low:.4f}-{high:.4f}) | {'yes' if card['beats_random_projection'] else 'no'}")


def table(before: Path, after: Path) -> str:
    lines = ["| feature | before: kept step | val error | controls' mean (range) | beats | after: kept step | "
             "val error | controls' mean (range) | beats | val error change |", "|---" * 10 + "|"]
    for name in FEATURES:
        if (before / f"{name}.json").is_file() and (after / f"{name}.json").is_file():
            old, new = (json.loads((bank / f"{name}.json").read_text()) for bank in (before, after))
            change = 100 * (new["val_error"] / old["val_error"] - 1)
            lines.append(f"| {name} | {_card(old)} | {_card(new)} | {change:+.0f} % |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    args = parser.parse_args()
    print(table(args.before, args.after))


if __name__ == "__main__":
    main()
