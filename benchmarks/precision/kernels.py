"""How exactly bf16's matrix products compute on this CPU: torch's own kernels against
:func:`midbench.precision.matrix_kernels` (float32 kernels on the bf16 values, one rounding).

For each product the zoo runs (the AtariNet tower's first and last convolutions, the feature
readout's convolution, each forward and both gradients; the first fully connected layer), on bf16
inputs of the zoo's shapes, it prints the share of result elements equal to the float64 result
rounded to bf16 (what float32 accumulation with one rounding gives, up to summation order) and the
relative error against the float64 result (bf16's own rounding alone is about 1.6e-3), and the
seconds each kind of kernels took for all of them (median of 3). oneDNN's bf16 kernels (a CPU with
AVX-512 or AMX) accumulate in float32; the line ``torch kernels`` says what torch runs here.

    python3 benchmarks/precision/kernels.py
"""

from __future__ import annotations

import contextlib
import statistics
import time

import torch

from midbench import precision as numerics

BF16 = torch.bfloat16
# name, (batch, channels, height, width), (out channels, kernel, stride): the zoo's convolutions
CONVOLUTIONS = (("AtariNet conv 8x8/4", (32, 3, 64, 64), (32, 8, 4)),
                ("AtariNet conv 3x3/1", (32, 64, 4, 4), (64, 3, 1)),
                ("feature readout 4x4/2", (32, 8, 16, 16), (32, 4, 2)))
LINEAR = ("FC 1024 -> 512", (256, 1024), 512)


def _convolution_products(shape, out, seed: int) -> dict[str, torch.Tensor]:
    """Forward, input gradient, weight gradient of one convolution: the bf16 result and the float64 one."""
    generator = torch.Generator().manual_seed(seed)
    channels, kernel, stride = out
    x = torch.rand(shape, generator=generator).to(BF16).contiguous(memory_format=torch.channels_last)
    weight = (torch.randn(channels, shape[1], kernel, kernel, generator=generator) * 0.05).to(BF16)
    weight = weight.contiguous(memory_format=torch.channels_last)
    bias = (torch.randn(channels, generator=generator) * 0.1).to(BF16)
    y = torch.nn.functional.conv2d(x, weight, bias, stride=stride)
    grad = (torch.randn(y.shape, generator=generator) * 0.01).to(BF16).contiguous(memory_format=torch.channels_last)
    arguments = ([channels], [stride, stride], [0, 0], [1, 1], False, [0, 0], 1, [True, True, False])
    grad_x, grad_weight, _ = torch.ops.aten.convolution_backward(grad, x, weight, *arguments)
    exact_y = torch.nn.functional.conv2d(x.double(), weight.double(), bias.double(), stride=stride)
    exact_x, exact_weight, _ = torch.ops.aten.convolution_backward(grad.double(), x.double(), weight.double(),
                                                                   *arguments)
    return {"forward": (y, exact_y), "input gradient": (grad_x, exact_x),
            "weight gradient": (grad_weight, exact_weight)}


def _linear_product(shape, out: int, seed: int):
    generator = torch.Generator().manual_seed(seed)
    x = torch.rand(shape, generator=generator).to(BF16)
    weight = (torch.randn(out, shape[1], generator=generator) * 0.03).to(BF16)
    bias = (torch.randn(out, generator=generator) * 0.1).to(BF16)
    return (torch.nn.functional.linear(x, weight, bias),
            torch.nn.functional.linear(x.double(), weight.double(), bias.double()))


def products(seed: int = 0) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Every product's (bf16 result of the kernels in force, float64 result), by name."""
    found = {}
    for name, shape, out in CONVOLUTIONS:
        for part, pair in _convolution_products(shape, out, seed).items():
            found[f"{name} {part}"] = pair
    name, shape, out = LINEAR
    found[name] = _linear_product(shape, out, seed)
    return found


def exactness(result: torch.Tensor, exact: torch.Tensor) -> dict[str, float]:
    """Share of elements equal to ``exact`` rounded to bf16, and the relative error against ``exact``."""
    assert result.dtype == BF16, f"the product returned {result.dtype}, not bf16"
    equal = (result == exact.to(BF16)).double().mean()
    error = (result.double() - exact).norm() / exact.norm()
    return {"rounded_once": float(equal), "relative_error": float(error)}


def main() -> None:
    torch.set_num_threads(1)
    print(f"CPU capability {torch.backends.cpu.get_cpu_capability()}; oneDNN bf16 kernels: "
          f"{numerics.onednn_has_bf16()}")
    rows, seconds = {}, {}
    for kernels, context in (("torch kernels", contextlib.nullcontext),
                             ("float32 kernels", lambda: numerics.matrix_kernels("bf16", "cpu", force=True))):
        times = []
        for _ in range(3):
            with context():
                start = time.perf_counter()
                rows[kernels] = products()
                times.append(time.perf_counter() - start)
        seconds[kernels] = statistics.median(times)
    print(f"{'product':40s} {'kernels':16s} {'rounded once':>12s} {'relative error':>15s}")
    for name in rows["torch kernels"]:
        for kernels, found in rows.items():
            measured = exactness(*found[name])
            print(f"{name:40s} {kernels:16s} {measured['rounded_once']:12.4f} {measured['relative_error']:15.2e}")
    print("seconds for all products (bf16 results and their float64 references, median of 3): "
          + ", ".join(f"{kernels} {value:.2f}" for kernels, value in seconds.items()))


if __name__ == "__main__":
    main()
