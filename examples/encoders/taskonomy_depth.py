"""The paper's published Taskonomy depth encoder (``depth_euclidean``) as an encoder file.

An adapter for :class:`midbench.features.taskonomy.TaskonomyBank`: the weights are visualpriors'
files (``depth_euclidean_encoder-<sha256>.pth``) in the directory ``MIDBENCH_TASKONOMY_WEIGHTS``
names; nothing is downloaded, and without that directory the file refuses to load, saying why.
The ResNet-50 reads 256 x 256 frames (upsampled from the benchmark's 64 x 64 as the paper's
256 x 256 renders were), in [-1, 1], and returns 8 x 16 x 16: the size of the bank's features.
Expect a few hundred frames per second on a CPU core, not thousands.

    MIDBENCH_TASKONOMY_WEIGHTS=~/visualpriors midbench train --task MidExplore \\
        --agent encoder:examples/encoders/taskonomy_depth.py
"""

import os

import numpy as np
import torch
from torch.nn import functional

from midbench.features.taskonomy import TASKONOMY_INPUT, load_encoder

NAME = "taskonomy_depth"
FEATURE = "depth_euclidean"


def preprocess(frames: np.ndarray) -> torch.Tensor:
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float()
    x = functional.interpolate(x, size=(TASKONOMY_INPUT, TASKONOMY_INPUT), mode="bilinear", align_corners=False)
    return x / 127.5 - 1.0


def make_encoder() -> torch.nn.Module:
    directory = os.environ.get("MIDBENCH_TASKONOMY_WEIGHTS")
    if not directory:
        raise RuntimeError("set MIDBENCH_TASKONOMY_WEIGHTS to the directory of visualpriors' encoder files "
                           f"({FEATURE}_encoder-<sha256>.pth); nothing is downloaded")
    return load_encoder(directory, FEATURE)
