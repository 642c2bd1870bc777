"""The bank's one training recipe: every hyperparameter of ``midbench features train`` in one place
(no torch here, so the command line reads the defaults without importing it)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class Recipe:
    steps: int = 6000  # benchmark 2.0 (at 2,000, 17 of 20 features were still improving: benchmarks/feature_bank_2.0/)
    batch: int = 64
    learning_rate: float = 1e-3  # peak; cosine decay to 0 over the steps
    weight_decay: float = 1e-3
    eval_every: int = 250
    learn_frames: int = 40_000
    select_frames: int = 1000
    val_frames: int = 2000
    seed: int = 0
    controls: int = 3  # random-projection seeds each feature is compared with
    checkpoint_every: int = 500
    precision: str = "auto"  # autocast of encoder and head (midbench.precision); weights stay float32
