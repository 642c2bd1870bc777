"""Linear readouts from frozen encoders: the bank's transfer matrix (``midbench features transfer``)
and its own-target readouts on unseen buildings (``midbench features readouts``).

For a source encoder s and a target feature t: freeze s, train a linear readout from its
8 x 16 x 16 map to t's target on frames of the vision split, and score it on frames of other
buildings with t's error (:func:`~.networks.error_fn`). The same readout on random-projection
encoders (the bank's control seeds) gives each target's reference error, and the matrix holds
``quality(s, t) = error_random(t) / error(s, t)`` with ``error_random`` the controls' mean:
normalised per target, higher is better, above 1 where s beats random projection. ``midbench
select-features --affinity midbench`` covers with it.

A linear readout (a 1 x 1 convolution upsampled to 32 x 32 for maps; one linear layer for vectors
and classes) keeps the 460 readouts to minutes on a CPU and measures what the frozen features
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


def _readout_error(kind, channels, train_x, train_y, score_x, score_y, seed, steps) -> float:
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
        return float(error_fn(kind)(head(score_x), score_y))


def _inputs_and_targets(frames: Frames, seed: int, targets: list[str]):
    """Per target: (input frames, target tensor); corrupting targets get their own inputs."""
    out = {}
    for name in targets:
        inputs, values = inputs_and_targets(name, frames, np.random.default_rng([seed, FEATURES.index(name)]))
        out[name] = (inputs, torch.from_numpy(np.ascontiguousarray(values)))
    return out


def readout_errors(encoders: dict, pairs: list[tuple[str, str]], train: Frames, score: Frames, seed: int = 0,
                   steps: int = READOUT_STEPS, progress: bool = True) -> dict[tuple[str, str], float]:
    """The error of a linear readout from frozen ``encoders[source]`` to ``target``, trained on
    ``train`` and scored on ``score``, for each (source, target) of ``pairs``."""
    targets = sorted({t for _, t in pairs}, key=FEATURES.index)
    train_data, score_data = _inputs_and_targets(train, seed, targets), _inputs_and_targets(score, seed + 1, targets)
    sources = list(dict.fromkeys(s for s, _ in pairs))
    errors = {}
    bar = tqdm(total=len(pairs), desc="readouts", disable=not progress, unit="readout")
    for i, source in enumerate(sources):
        cache = {}  # identical input frames are encoded once
        for target in [t for s, t in pairs if s == source]:
            label = LABELS[target]
            (tx, ty), (sx, sy) = train_data[target], score_data[target]
            key = target if label.corrupt is not None else "clean"
            if key not in cache:
                cache[key] = (_encode(encoders[source], tx), _encode(encoders[source], sx))
            train_x, score_x = cache[key]
            errors[source, target] = _readout_error(label.kind, label.channels, train_x, ty, score_x, sy,
                                                    seed * 10_000 + i * 100 + FEATURES.index(target), steps)
            bar.update()
    bar.close()
    return errors


def control_names(count: int) -> list[str]:
    return [f"random projection {c + 1}" for c in range(count)]


def transfer_matrix(encoders: dict, controls: list, train: Frames, score: Frames, seed: int = 0,
                    steps: int = READOUT_STEPS, progress: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(error[s, t] for the sources in ``encoders``, error[c, t] for each control encoder) over all
    FEATURES as targets."""
    named = {**encoders, **dict(zip(control_names(len(controls)), controls, strict=True))}
    errors = readout_errors(named, [(s, t) for s in named for t in FEATURES], train, score, seed, steps, progress)
    table = np.array([[errors[s, t] for t in FEATURES] for s in named])
    return table[:len(encoders)], table[len(encoders):]


def own_target_readouts(encoders: dict, controls: list, train: Frames, score: Frames, seed: int = 0,
                        steps: int = READOUT_STEPS, progress: bool = True) -> dict[str, dict]:
    """Per feature of ``encoders``: its encoder's readout error on its own target and each
    control's on the same target."""
    names = control_names(len(controls))
    named = {**encoders, **dict(zip(names, controls, strict=True))}
    pairs = [(f, f) for f in encoders] + [(c, f) for c in names for f in encoders]
    errors = readout_errors(named, pairs, train, score, seed, steps, progress)
    return {f: {"error": errors[f, f], "controls": [errors[c, f] for c in names]} for f in encoders}


def write_matrix(path: Path, names: list[str], errors: np.ndarray, random_errors: np.ndarray, command: str) -> None:
    """The quality matrix as a square TSV (sources x targets), readable by ``affinity.from_file``;
    ``random_errors`` per target (the controls' mean)."""
    quality = random_errors[None, :] / np.maximum(errors, 1e-12)
    columns = [FEATURES.index(n) for n in names]
    lines = [f"# MidBench transfer matrix: quality(s, t) = error_random(t) / error(s, t); made by: {command}",
             "source\\target\t" + "\t".join(names)]
    for i, name in enumerate(names):
        lines.append(name + "\t" + "\t".join(f"{quality[i, j]:.6f}" for j in columns))
    path.write_text("\n".join(lines) + "\n")
