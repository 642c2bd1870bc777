"""Numeric precision and device of the zoo's networks and of the frozen encoders.

- ``fp32``: everything in float32, default memory layout (the 1.0 learner, bit for bit).
- ``bf16``: the towers (convolutions and linear layers) and the frozen encoders run under bf16
  autocast, with channels_last tensors where that is faster (the AtariNet towers, the encoders),
  the format the CPU's matrix units (AMX, AVX-512 BF16) and CUDA's tensor cores take. Trained
  weights, gradients and Adam's state stay float32 (autocast casts a copy for each call; weights
  that never change are stored in bf16, :func:`frozen`), and the towers hand float32 to the policy
  and value heads, so log-probabilities, entropy and PPO's ratio are computed in float32.
- ``auto``: bf16 on CUDA and on a CPU with bf16 matrix support, fp32 elsewhere.

bf16's matrix products (convolutions, their backward, ``mm``/``addmm``/``bmm``) compute on bf16
values with float32 accumulation and round each result to bf16 once: the arithmetic oneDNN
documents for its bf16 primitives, which run where the CPU has bf16 instructions (AVX-512 BF16 or
AMX). Elsewhere :func:`matrix_kernels` runs those products as float32 kernels on the bf16 values,
rounding each result once: the same arithmetic as oneDNN's, up to the order of summation
(tests/test_precision.py holds both to the float64 result). On an AVX2-only CPU torch would fall
back to its own bf16 convolution, which rounds partial sums to bf16 (less exact) and is several
times slower; on an AVX-512 CPU without bf16 instructions torch takes oneDNN's bf16 kernels
(emulated: its check asks only for AVX-512 BW, VL and DQ), which train scratch at about half the
speed of float32 kernels on the same values.

Devices: ``cpu``, ``cuda``, or ``auto`` (CUDA when torch sees a GPU, else the CPU).

torch is imported inside the functions, so the command line can read the choices without it.
"""

from __future__ import annotations

import contextlib
import functools
import platform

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
        "bf16_kernels": "onednn" if bf16_in_onednn() else "float32 on bf16 values",
        "cuda": torch.cuda.get_device_name(0) if cuda else None,
        "torch_threads": torch.get_num_threads(),
    }


def cpu_has_bf16() -> bool:
    """Whether the CPU has bf16 matrix instructions (AVX-512 BF16 or AMX) that oneDNN uses."""
    import torch

    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(torch.cpu, name, lambda: False)()) for name in checks)


def onednn_has_bf16() -> bool:
    """Whether torch runs bf16 convolutions and matrix products on this CPU in oneDNN."""
    import torch

    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):  # a torch build without oneDNN
        return False


def bf16_in_onednn() -> bool:
    """Whether bf16 products run in oneDNN's kernels: where oneDNN has them and the CPU has bf16
    instructions to run them on (elsewhere, float32 kernels on the bf16 values: the module's docstring)."""
    return onednn_has_bf16() and cpu_has_bf16()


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


def autocast(precision: str, device_type: str):
    """The context the towers run in: bf16 autocast (with :func:`matrix_kernels`), or nothing for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    import torch

    stack = contextlib.ExitStack()
    stack.enter_context(torch.autocast(device_type=device_type, dtype=torch.bfloat16))
    stack.enter_context(matrix_kernels(precision, device_type))
    return stack


def matrix_kernels(precision: str, device_type: str, force: bool = False):
    """The context bf16 work (forward and backward) runs in: on a CPU where bf16 products do not run
    in oneDNN (:func:`bf16_in_onednn`; or with ``force``), :class:`Float32MatrixKernels`; else nothing
    (torch's own kernels)."""
    if precision != "bf16" or device_type != "cpu" or (bf16_in_onednn() and not force):
        return contextlib.nullcontext()
    from torch.utils._python_dispatch import _get_current_dispatch_mode_stack

    kernels = _float32_matrix_kernels_class()
    if any(isinstance(mode, kernels) for mode in _get_current_dispatch_mode_stack()):
        return contextlib.nullcontext()  # already on (a forward inside a rollout's region)
    return kernels()


@functools.cache
def _float32_matrix_kernels_class():
    import torch
    from torch.utils._python_dispatch import TorchDispatchMode

    aten = torch.ops.aten
    products = {aten.convolution.default, aten.convolution_backward.default, aten.mm.default,
                aten.addmm.default, aten.bmm.default, aten.baddbmm.default}

    def is_frozen(x) -> bool:  # a weight of a :func:`frozen` module: a parameter that cannot train
        return isinstance(x, torch.nn.Parameter) and not x.requires_grad

    def widened_parameter(parameter):
        """A frozen bf16 parameter's float32 copy, made once and kept on the parameter until it changes
        (an in-place edit moves its version counter; new data moves its address), so frozen encoders
        and evaluations do not copy every weight at every step."""
        key = (parameter._version, parameter.data_ptr())
        cached = getattr(parameter, "_float32_copy", None)
        if cached is None or cached[0] != key:
            cached = parameter._float32_copy = (key, parameter.float())
        return cached[1]

    def widened(x):
        if not isinstance(x, torch.Tensor) or x.dtype != torch.bfloat16:
            return x
        if is_frozen(x):
            return widened_parameter(x)
        if is_frozen(x._base) and _is_transposed(x, x._base):  # linear's weight.t()
            return widened_parameter(x._base).t()
        return x.float()

    def rounded(x):
        return x.to(torch.bfloat16) if isinstance(x, torch.Tensor) else x

    class Float32MatrixKernels(TorchDispatchMode):
        """bf16 matrix products as float32 kernels on the bf16 values, each result rounded to bf16
        once (see the module docstring); every other op runs as it would."""

        def __torch_dispatch__(self, func, types, args=(), kwargs=None):
            kwargs = kwargs or {}
            if func in products and any(isinstance(a, torch.Tensor) and a.dtype == torch.bfloat16 for a in args):
                out = func(*map(widened, args), **{k: widened(v) for k, v in kwargs.items()})
                return tuple(map(rounded, out)) if isinstance(out, tuple) else rounded(out)
            return func(*args, **kwargs)

    return Float32MatrixKernels


def _is_transposed(x, base) -> bool:
    return (base is not None and x.dim() == base.dim() == 2 and x.shape == base.shape[::-1]
            and x.stride() == base.stride()[::-1] and x.storage_offset() == base.storage_offset())


def prepare(module, precision: str):
    """A torch module in the layout of its precision (channels_last for bf16), in place."""
    import torch

    return module.to(memory_format=torch.channels_last) if precision == "bf16" else module


def frozen(module, precision: str):
    """A module whose weights never change, with them stored in its precision (bf16 weights in
    bf16), in place: the same numbers autocast would compute from float32 weights, without casting
    them again at every call. In bf16 its parameters stop requiring gradients: no optimizer moves them."""
    import torch

    return module.to(torch.bfloat16).requires_grad_(False) if precision == "bf16" else module


def layout(x, precision: str):
    """An image batch (n, c, h, w) tensor in the layout of its precision."""
    import torch

    if precision == "bf16" and x.dim() == 4:
        return x.contiguous(memory_format=torch.channels_last)
    return x
