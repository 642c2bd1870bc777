"""midbench.allocator: importing midbench keeps freed memory for reuse (glibc), so the buffers a
PPO update frees are not page-faulted in again by the next one; MIDBENCH_KEEP_FREED_MEMORY=0 opts out."""

import os
import platform
import subprocess
import sys

import pytest
import torch

# Allocates (C's malloc, as torch's CPU allocator does), writes and frees a 64 MiB block 20 times;
# prints the page faults of the last 19.
PROBE = """
import ctypes, ctypes.util, resource, midbench
libc = ctypes.CDLL(ctypes.util.find_library("c"))
libc.malloc.restype, libc.free.argtypes = ctypes.c_void_p, [ctypes.c_void_p]
def cycle():
    block = libc.malloc(64 << 20)
    ctypes.memset(block, 1, 64 << 20)
    libc.free(block)
cycle()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(19):
    cycle()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


def _faults(switch: str) -> int:
    environment = {**os.environ, "MIDBENCH_KEEP_FREED_MEMORY": switch}
    out = subprocess.run([sys.executable, "-c", PROBE], env=environment, capture_output=True, text=True, check=True)
    return int(out.stdout.split()[-1])


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's mallopt only")
def test_freed_buffers_are_reused_without_page_faults_after_importing_midbench():
    pages = 19 * (64 << 20) // 4096  # what faulting each buffer in again costs
    assert _faults("0") > 0.9 * pages  # glibc's default: every buffer is a fresh mapping
    assert _faults("1") < 0.01 * pages


def test_keep_freed_memory_says_whether_it_applied(monkeypatch):
    from midbench.allocator import keep_freed_memory

    monkeypatch.setenv("MIDBENCH_KEEP_FREED_MEMORY", "0")
    assert keep_freed_memory() is False
    monkeypatch.setenv("MIDBENCH_KEEP_FREED_MEMORY", "1")
    assert keep_freed_memory() is (platform.libc_ver()[0] == "glibc")


@pytest.mark.slow
def test_a_run_trains_the_same_weights_with_either_allocator_setting(tmp_path):
    """Keeping freed memory changes where buffers live, never what is computed: one bf16 scratch run
    trained with and without it gives the same weights and the same scored episodes."""
    from stable_baselines3 import PPO

    from midbench.results import load

    weights, episodes = [], []
    for switch in ("0", "1"):
        out = tmp_path / f"keep{switch}"
        subprocess.run([sys.executable, "-m", "midbench.cli", "train", "--task", "MidPlan", "--agent", "scratch",
                        "--seed", "3", "--frames", "512", "--eval-every", "512", "--eval-episodes", "1",
                        "--final-split", "val", "--final-episodes", "1", "--n-envs", "2", "--n-steps", "128",
                        "--batch-size", "64", "--epochs", "2", "--precision", "bf16", "--out", str(out)],
                       env={**os.environ, "MIDBENCH_KEEP_FREED_MEMORY": switch}, check=True, capture_output=True)
        run_dir = out / "MidPlan" / "scratch" / "seed3"
        weights.append(PPO.load(run_dir / "model.zip", device="cpu").policy.state_dict())
        episodes.append(load(run_dir / "results_val.json", allow_partial=True).episodes)
    assert all(torch.equal(weights[0][name], weights[1][name]) for name in weights[0])
    assert episodes[0] == episodes[1]
