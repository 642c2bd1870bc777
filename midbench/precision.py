"""Numeric precision and device of the zoo's networks and of the frozen encoders.

- ``fp32``: everything in float32, default memory layout (the 1.0 learner, bit for bit).
- ``bf16``: the towers (convolutions and linear layers) and the frozen encoders run under bf16
  autocast, with channels_last tensors where that is faster (the AtariNet towers, the encoders),
  the format the CPU's matrix units (AMX, AVX-512 BF16) and CUDA's tensor cores take. Trained
  weights, gradients and Adam's state stay float32 (autocast casts a copy for each call; weights
  that never change are stored in bf16, :func:`frozen`), and the towers hand float32 to the policy
  and value heads, so log-probabilities, entropy and PPO's ratio are computed in float32.
- ``auto``: bf16 on CUDA and on a CPU with bf16 matrix support, fp32 elsewhere.

Devices: ``cpu``, ``cuda``, or ``auto`` (CUDA when torch sees a GPU, else the CPU).

torch is imported inside the functions, so the command line can read the choices without it.
"""

from __future__ import annotations

import contextlib
import platform
import warnings

PRECISIONS = ("auto", "fp32", "bf16")
DEVICES = ("auto", "cpu", "cuda")
DEFAULT_PRECISION = "auto"  # what `midbench train`, zoo files and RunConfig use unless told
DEFAULT_DEVICE = "auto"


def hardware() -> dict:
    """What the run's precision was chosen on (recorded in a run's config.json)."""
    import torch

    cuda = torch.cuda.is_available()
    return {
        "machine": platform.machine(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu_bf16": cpu_has_bf16(),
        "cpu_amx": bool(getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)()),
        "cuda": torch.cuda.get_device_name(0) if cuda else None,
        "torch_threads": torch.get_num_threads(),
    }


def cpu_has_bf16() -> bool:
    """Whether the CPU has bf16 matrix instructions (AVX-512 BF16 or AMX) that oneDNN uses."""
    import torch

    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in checks)


def resolve_device(device: str) -> str:
    if device not in DEVICES:
        raise ValueError(f"device {device!r} is not allowed; allowed: {', '.join(DEVICES)}")
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device 'cuda' was asked for, but this torch build sees no CUDA GPU "
                         f"(torch {torch.__version__}); use --device cpu or install a CUDA build of torch")
    return device


def resolve_precision(precision: str, device: str) -> str:
    """``fp32`` or ``bf16`` for ``precision`` on a resolved ``device``."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} is not allowed; allowed: {', '.join(PRECISIONS)}")
    if precision == "auto":
        return "bf16" if device == "cuda" or cpu_has_bf16() else "fp32"
    return precision


def warn_if_emulated(precision: str, device: str) -> None:
    """Warn where a resolved bf16 runs on a CPU without bf16 units (emulated: slow)."""
    if precision == "bf16" and device == "cpu" and not cpu_has_bf16():
        warnings.warn("bf16 on this CPU is emulated (it has neither AVX-512 BF16 nor AMX): expect it several "
                      "times slower than fp32 (midbench bench-train measures both); precision 'auto' picks fp32 "
                      "here", stacklevel=2)


def autocast(precision: str, device_type: str):
    """The context the towers run in: bf16 autocast, or nothing for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    import torch

    return torch.autocast(device_type=device_type, dtype=torch.bfloat16)


def prepare(module, precision: str):
    """A torch module in the layout of its precision (channels_last for bf16), in place."""
    import torch

    return module.to(memory_format=torch.channels_last) if precision == "bf16" else module


def frozen(module, precision: str):
    """A module whose weights never change, with them stored in its precision (bf16 weights in
    bf16), in place: the same numbers autocast would compute from float32 weights, without casting
    them again at every call."""
    import torch

    return module.to(torch.bfloat16) if precision == "bf16" else module


def layout(x, precision: str):
    """An image batch (n, c, h, w) tensor in the layout of its precision."""
    import torch

    if precision == "bf16" and x.dim() == 4:
        return x.contiguous(memory_format=torch.channels_last)
    return x
