"""The bank's transfer matrix, measured Taskonomy-style (``midbench features transfer``).

For every source feature s and target feature t: freeze s's encoder, train a linear readout from
its 8 x 16 x 16 map to t's target on train-split frames, and score it on val-building frames with
t's error (:func:`~.networks.error_fn`). The same readout on a random-projection encoder gives
each target's reference error, and the matrix holds ``quality(s, t) = error_random(t) /
error(s, t)``: normalised per target, higher is better, above 1 where s beats random projection.
``midbench select-features --affinity midbench`` covers with it.

A linear readout (a 1 x 1 convolution upsampled to 32 x 32 for maps; one linear layer for vectors
and classes) keeps the 400 transfers to minutes on a CPU and measures what the frozen features
make linearly available, which is what a policy on top of them starts from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from . import FEATURES
from .frames import Frames
from .labels import LABELS, inputs_and_targets
from .networks import FEATURE_SHAPE, class_weights, error_fn, loss_fn

READOUT_STEPS = 300
READOUT_BATCH = 128
READOUT_LR = 3e-3


def linear_readout(kind: str, channels: int) -> nn.Module:
    c, h, w = FEATURE_SHAPE
    if kind in ("dense", "dense_classes"):
        return nn.Sequential(nn.Conv2d(c, channels, 1), nn.Upsample(scale_factor=2, mode="bilinear"))
    return nn.Sequential(nn.Flatten(), nn.Linear(c * h * w, channels))


@torch.no_grad()
def _encode(encoder, rgb: np.ndarray) -> torch.Tensor:
    x = torch.from_numpy(np.ascontiguousarray(rgb.transpose(0, 3, 1, 2)))
    return torch.cat([encoder(x[i:i + 512]) for i in range(0, len(x), 512)])


def _readout_error(kind, channels, train_x, train_y, val_x, val_y, seed, steps) -> float:
    torch.manual_seed(seed)
    head = linear_readout(kind, channels)
    optimizer = torch.optim.Adam(head.parameters(), lr=READOUT_LR)
    loss = loss_fn(kind, class_weights(kind, train_y, channels))
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        index = torch.from_numpy(rng.integers(len(train_x), size=READOUT_BATCH))
        value = loss(head(train_x[index]), train_y[index])
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
    with torch.no_grad():
        return float(error_fn(kind)(head(val_x), val_y))


def _inputs_and_targets(frames: Frames, seed: int):
    """Per target: (input frames, target tensor); corrupting targets get their own inputs."""
    out = {}
    for k, name in enumerate(FEATURES):
        inputs, targets = inputs_and_targets(name, frames, np.random.default_rng([seed, k]))
        out[name] = (inputs, torch.from_numpy(np.ascontiguousarray(targets)))
    return out


def transfer_matrix(encoders: dict, random_encoder, train: Frames, val: Frames, seed: int = 0,
                    steps: int = READOUT_STEPS, progress: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(error[s, t] for the sources in ``encoders``, random-projection error[t]) over all FEATURES."""
    train_data, val_data = _inputs_and_targets(train, seed), _inputs_and_targets(val, seed + 1)
    sources = list(encoders) + ["random"]
    errors = np.zeros((len(sources), len(FEATURES)))
    bar = tqdm(total=len(sources) * len(FEATURES), desc="transfers", disable=not progress, unit="readout")
    for i, source in enumerate(sources):
        encoder = random_encoder if source == "random" else encoders[source]
        cache = {}  # identical input frames are encoded once
        for j, target in enumerate(FEATURES):
            label = LABELS[target]
            (tx, ty), (vx, vy) = train_data[target], val_data[target]
            key = target if label.corrupt is not None else "clean"
            if key not in cache:
                cache[key] = (_encode(encoder, tx), _encode(encoder, vx))
            train_x, val_x = cache[key]
            errors[i, j] = _readout_error(label.kind, label.channels, train_x, ty, val_x, vy,
                                          seed * 10_000 + i * 100 + j, steps)
            bar.update()
    bar.close()
    return errors[:-1], errors[-1]


def write_matrix(path: Path, names: list[str], errors: np.ndarray, random_errors: np.ndarray, command: str) -> None:
    """The quality matrix as a square TSV (sources x targets), readable by ``affinity.from_file``."""
    quality = random_errors[None, :] / np.maximum(errors, 1e-12)
    columns = [FEATURES.index(n) for n in names]
    lines = [f"# MidBench transfer matrix: quality(s, t) = error_random(t) / error(s, t); made by: {command}",
             "source\\target\t" + "\t".join(names)]
    for i, name in enumerate(names):
        lines.append(name + "\t" + "\t".join(f"{quality[i, j]:.6f}" for j in columns))
    path.write_text("\n".join(lines) + "\n")
