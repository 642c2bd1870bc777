"""The encoder file format: bring your own representation to the zoo (``--agent encoder:PATH``).

An encoder file is a Python file that defines, at module level:

- ``make_encoder()`` (required): returns a frozen ``torch.nn.Module`` (no parameter may require a
  gradient: the policy must not train it, and this is checked) that maps a batch from
  ``preprocess`` to a feature map (N, C, h, w) or a vector (N, D), finite.
- ``preprocess(frames)`` (optional): uint8 frames, a numpy array (N, H, W, 3), to the module's input
  tensor. Default: float32 in [0, 1], (N, 3, H, W). Normalisation and resizing go here.
- ``RESOLUTION`` (optional): the frame size the environment renders for this encoder, 16 to 512.
  Default 64, the benchmark's observation; at any other size the agent's results carry
  ``@<RESOLUTION>px`` in their name, because it saw more (or fewer) pixels than everyone else.
- ``NAME`` (optional): the name on runs, results and the leaderboard (``encoder:<NAME>``), 1 to 40
  letters, digits, ``_``, ``-`` or ``.``. Default: the file's stem.

How the zoo uses it (:class:`EncoderFile`): frames are encoded once per step, batched over the
envs, under ``torch.no_grad`` and the run's precision (bf16 autocast where the zoo uses it); a map
is resized to 16 x 16 by area averaging, the bank features' size, and read by the paper's feature
readout tower; a vector is read by an MLP tower (FC 1024, FC 512). The file's SHA-256 and the
module's parameter count go into the run's config.json, and a run directory refuses a changed file.
Examples: ``examples/encoders/``.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from midbench.envs.tasks import DEFAULT_RESOLUTION, check_resolution

from .. import precision as numerics
from ..user_code import import_file, where
from .networks import FEATURE_SHAPE

MAP_SIZE = FEATURE_SHAPE[1:]  # maps reach the policy at the bank's 16 x 16
MAX_NAME = 40
PROBE_FRAMES = 2  # frames of the shape check at load time


class EncoderError(ValueError):
    """A broken encoder file or encoder, with the file and the line where known."""


def default_preprocess(frames: np.ndarray) -> torch.Tensor:
    """uint8 (N, H, W, 3) -> float32 (N, 3, H, W) in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2).float().div_(255)


@dataclass
class EncoderFile:
    path: Path
    name: str
    resolution: int
    sha256: str
    module: nn.Module
    preprocess: object  # frames -> input tensor
    parameters: int
    raw_shape: tuple[int, ...]  # what the module returns per frame, before any resizing

    @property
    def is_map(self) -> bool:
        return len(self.raw_shape) == 3

    @property
    def shape(self) -> tuple[int, ...]:
        """Per frame, what the policy sees: (C, 16, 16) for a map, (D,) for a vector."""
        return (self.raw_shape[0], *MAP_SIZE) if self.is_map else self.raw_shape

    @property
    def agent_name(self) -> str:
        """The name its runs' results carry (the harness adds ``@<resolution>px`` off 64 x 64)."""
        return f"encoder:{self.name}"

    def card(self) -> dict:
        """What describes it on a run's config and a leaderboard entry (``midbench submit --encoder``)."""
        return {"name": self.name, "parameters": self.parameters, "sha256": self.sha256,
                "resolution": self.resolution, "output": list(self.raw_shape)}

    def encode(self, frames: np.ndarray, precision: str = "fp32", device: str = "cpu") -> np.ndarray:
        """uint8 frames (N, H, W, 3) -> float32 features (N, *shape), in one batched call."""
        with torch.no_grad():
            x = self._call(lambda: self.preprocess(frames), "preprocess(frames)")
            x = numerics.layout(torch.as_tensor(x).to(device), precision)
            with numerics.autocast(precision, x.device.type):
                out = self._call(lambda: self.module(x), "the encoder's forward")
            out = torch.as_tensor(out).float()
            if out.dim() == 4 and tuple(out.shape[2:]) != MAP_SIZE:
                out = functional.adaptive_avg_pool2d(out, MAP_SIZE)
        return out.cpu().numpy()

    def _call(self, function, what: str):
        try:
            return function()
        except Exception as error:
            raise EncoderError(f"{where(self.path, error)}: {what} raised {type(error).__name__}: {error}") from error


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_encoder_file(path: str | Path, device: str = "cpu") -> EncoderFile:
    """Import an encoder file, make its encoder and check it (frozen, output shape, finite) on
    a probe batch; EncoderError says what is wrong and what is allowed."""
    path, module = import_file(path, EncoderError, "encoder file")
    name, resolution, preprocess = _protocol_attributes(path, module)
    if not callable(getattr(module, "make_encoder", None)):
        raise EncoderError(f"{path} defines no encoder: it needs make_encoder() returning a frozen torch.nn.Module")
    try:
        encoder = module.make_encoder()
    except Exception as error:
        raise EncoderError(f"{where(path, error)}: make_encoder() raised {type(error).__name__}: {error}") from error
    if not isinstance(encoder, nn.Module):
        raise EncoderError(f"{path}: make_encoder() returned {type(encoder).__name__}, not a torch.nn.Module")
    trainable = [n for n, p in encoder.named_parameters() if p.requires_grad]
    if trainable:
        raise EncoderError(f"{path}: the encoder has {len(trainable)} trainable parameter tensors ({trainable[0]}, "
                           "...): the policy would train them; freeze it (encoder.requires_grad_(False)) in "
                           "make_encoder()")
    encoder = encoder.eval().to(device)
    file = EncoderFile(path, name, resolution, file_sha256(path), encoder, preprocess,
                       sum(p.numel() for p in encoder.parameters()), ())
    file.raw_shape = _probe(file, device)
    return file


def _protocol_attributes(path: Path, module: ModuleType) -> tuple[str, int, object]:
    name = getattr(module, "NAME", path.stem)
    if not isinstance(name, str) or not re.fullmatch(rf"[A-Za-z0-9_.\-]{{1,{MAX_NAME}}}", name):
        raise EncoderError(f"{path}: NAME must be 1 to {MAX_NAME} letters, digits, '_', '-' or '.', not {name!r}")
    try:
        resolution = check_resolution(getattr(module, "RESOLUTION", DEFAULT_RESOLUTION))
    except ValueError as error:
        raise EncoderError(f"{path}: RESOLUTION: {error}") from None
    preprocess = getattr(module, "preprocess", default_preprocess)
    if not callable(preprocess):
        raise EncoderError(f"{path}: preprocess must be a function of the frames (N, H, W, 3) uint8")
    return name, resolution, preprocess


def _probe(file: EncoderFile, device: str) -> tuple[int, ...]:
    """The per-frame output shape, from a batch of random frames; EncoderError if it is not a map
    or a vector of finite numbers for every frame."""
    frames = np.random.default_rng(0).integers(0, 256, (PROBE_FRAMES, file.resolution, file.resolution, 3), np.uint8)
    with torch.no_grad():
        x = file._call(lambda: file.preprocess(frames), "preprocess(frames)")
        out = file._call(lambda: file.module(torch.as_tensor(x).to(device)), "the encoder's forward")
    if not isinstance(out, torch.Tensor):
        raise EncoderError(f"{file.path}: the encoder returned {type(out).__name__}; it must return a tensor, "
                           "(N, C, h, w) or (N, D)")
    if out.dim() not in (2, 4) or out.shape[0] != PROBE_FRAMES or 0 in out.shape:
        raise EncoderError(f"{file.path}: the encoder returned shape {tuple(out.shape)} for {PROBE_FRAMES} frames; "
                           f"allowed: a map ({PROBE_FRAMES}, C, h, w) or a vector ({PROBE_FRAMES}, D)")
    if not torch.isfinite(out.float()).all():
        raise EncoderError(f"{file.path}: the encoder returned non-finite values (NaN or inf) for random frames")
    return tuple(out.shape[1:])
