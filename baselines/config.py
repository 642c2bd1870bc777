"""A zoo run's configuration: :class:`PPOConfig` (every PPO hyperparameter, the paper's values where
it gives them) and :class:`RunConfig` (task, agent, seed, budget, evaluation, precision). Torch-free,
so the CLI takes its defaults from here and zoo files are checked before anything heavy loads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from midbench import precision as numerics
from midbench.envs.tasks import TASKS

from .agents import directory_name, parse_agent

# What a run's final evaluation scores: one split, or both (test first; a study scores every seed on
# both, val to choose among agents and test to report them).
FINAL_SPLITS = {"test": ("test",), "val": ("val",), "both": ("test", "val")}
# The reference study's (precision, device) on every machine (benchmarks/study/study.yaml's `run:`,
# held equal by a test): a run that resolves to another is not the learner of the reference board.
REFERENCE_COMPUTE = ("bf16", "cpu")


@dataclass
class PPOConfig:
    learning_rate: float = 1e-4  # paper
    clip_range: float = 0.1  # paper
    gamma: float = 0.99  # paper
    gae_lambda: float = 0.95  # paper
    ent_coef: float = 1e-4  # paper
    n_epochs: int = 8  # paper
    n_envs: int = 8
    n_steps: int = 128  # per env: 1,024 frames a rollout
    batch_size: int = 256
    vf_coef: float = 0.5  # stable-baselines3's; the paper's released configs use 1e-3 (benchmarks/study/search_2.1.yaml)
    max_grad_norm: float = 0.5
    # PPO learns from the env's rewards times this (curves and results keep the env's). With returns
    # of SD about 10, the value loss on the shared tower crowds out the policy's steps (PROTOCOL.md,
    # "Behaviour clones of the seeker"); advantages are normalised per minibatch, so only the value
    # loss sees the scale.
    reward_scale: float = 1.0


@dataclass
class RunConfig:
    task: str
    agent: str
    seed: int = 0
    frames: int = 100_000
    eval_every: int = 10_240
    eval_episodes: int = 8
    checkpoint_every: int = 10_240
    final_split: str = "test"  # a key of FINAL_SPLITS
    final_episodes: int | None = None  # per building; None: every frozen episode
    bank: str | None = None  # feature bank directory; None: the shipped bank
    affinity: str = "auto"  # for max_coverage agents
    precision: str = numerics.DEFAULT_PRECISION  # auto, fp32 or bf16 (midbench.precision)
    device: str = numerics.DEFAULT_DEVICE  # auto, cpu or cuda
    protocol: str = ""  # the study protocol the run belongs to (benchmarks/study/PROTOCOL.md), recorded
    variant: str = ""  # a hyperparameter-search point: its runs live under <out>/<variant>/
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def compute(self) -> tuple[str, str]:
        """The (precision, device) this run resolves to on this machine."""
        device = numerics.resolve_device(self.device)
        return numerics.resolve_precision(self.precision, device), device

    def learner_warning(self) -> str | None:
        """What to say where this run's learner is not the reference study's, else None."""
        resolved = self.compute()
        if resolved == REFERENCE_COMPUTE:
            return None
        return (f"this run resolves to {'/'.join(resolved)}, the reference study's learner is "
                f"{'/'.join(REFERENCE_COMPUTE)} (--precision bf16 --device cpu, on any CPU): compare it with agents "
                "trained the same way, not with the reference board")

    def check(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task {self.task!r} is not allowed; allowed: {', '.join(TASKS)}")
        if self.frames < 1:
            raise ValueError(f"frames must be at least 1, not {self.frames}")
        if self.seed < 0:
            raise ValueError(f"seed must be 0 or more, not {self.seed}")
        if self.final_split not in FINAL_SPLITS:
            raise ValueError(f"final split {self.final_split!r} is not allowed; allowed: {', '.join(FINAL_SPLITS)}")
        parse_agent(self.agent, self.affinity, self.seed)
        self.compute()


    @property
    def final_splits(self) -> tuple[str, ...]:
        """The splits the final evaluation scores, in the order it scores them."""
        return FINAL_SPLITS[self.final_split]


def run_directory(out: str | Path, task: str, agent: str, seed: int, variant: str = "") -> Path:
    return Path(out) / variant / task / directory_name(agent) / f"seed{seed}"
