"""stable-baselines3's PPO with two changes for bf16 (in fp32 nothing changes: the learner is SB3's
PPO bit for bit), and two for both: minibatches become tensors without a second copy
(:class:`RolloutBuffer`; the values are the same, so fp32 learning is unchanged), and the update's
statistics stay in memory (``last_update``; a logger that writes nowhere, so ``verbose`` and
``tensorboard_log`` are ignored).

1. A rollout runs inside one autocast region, so the towers' bf16 copies of their weights are made
   once per rollout rather than at every step (the policy does not change during a rollout; the
   heads stay float32, see ``MidBenchPolicy``).
2. The rollout's log-probabilities are recomputed with the update's own numerics before the
   first epoch. Why: a rollout step evaluates the policy on ``n_envs`` observations, an update on
   ``batch_size``; in bf16 the two batch shapes take different kernels and the same policy gives
   log-probabilities that differ in their last bits, so PPO's ratio would not be 1 before the
   policy has moved. Recomputing them in chunks of ``batch_size`` (per-sample results do not depend
   on a chunk's other samples) makes the first ratios exactly 1 (tests/test_precision.py), for one
   forward pass over the rollout against the update's ``n_epochs`` forward and backward passes.

The update runs inside ``numerics.matrix_kernels``, so its backward's products take the same
kernels as the forwards (float32 ones where the CPU's oneDNN has no bf16 kernels).
"""

from __future__ import annotations

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import DictRolloutBuffer
from stable_baselines3.common.logger import Logger

from midbench import precision as numerics


class RolloutBuffer(DictRolloutBuffer):
    """SB3's buffer, except that a sampled minibatch (already a fresh array, gathered by index) is
    wrapped as a tensor instead of copied once more (for the scratch agent 256 x 64 x 64 x 12 bytes,
    12.6 MB, a minibatch). Callers that pass views (``_recompute_old_log_probs``) only read them."""

    def to_torch(self, array, copy: bool = True) -> torch.Tensor:
        return torch.as_tensor(array, device=self.device)


# what each update leaves in ``last_update``: our name -> stable-baselines3's logger key (and sign)
UPDATE_STATISTICS = {"entropy": ("train/entropy_loss", -1.0), "value_loss": ("train/value_loss", 1.0),
                     "policy_gradient_loss": ("train/policy_gradient_loss", 1.0),
                     "approx_kl": ("train/approx_kl", 1.0), "clip_fraction": ("train/clip_fraction", 1.0),
                     "explained_variance": ("train/explained_variance", 1.0)}


class MidBenchPPO(PPO):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, rollout_buffer_class=RolloutBuffer, **kwargs)
        self.last_update: tuple[int, dict[str, float]] | None = None  # (frames, statistics) of the latest update
        # SB3's default logger makes an empty folder in /tmp at each learn()
        self.set_logger(Logger(folder=None, output_formats=[]))

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "last_update"]

    @property
    def precision(self) -> str:
        return getattr(self.policy.features_extractor, "precision", "fp32")

    def collect_rollouts(self, *args, **kwargs) -> bool:
        with numerics.autocast(self.precision, self.device.type):
            return super().collect_rollouts(*args, **kwargs)

    def train(self) -> None:
        if self.precision != "fp32":
            self._recompute_old_log_probs()
        with numerics.matrix_kernels(self.precision, self.device.type):  # the backward's products too
            super().train()
        logged = self.logger.name_to_value
        self.last_update = (self.num_timesteps, {name: sign * float(logged[key])
                                                 for name, (key, sign) in UPDATE_STATISTICS.items()})

    @torch.no_grad()
    def _recompute_old_log_probs(self) -> None:
        buffer = self.rollout_buffer
        if buffer.generator_ready:  # already flattened by get(): SB3 recomputes nothing after that
            raise RuntimeError("the rollout buffer was read before the update; cannot recompute its log-probabilities")
        self.policy.set_training_mode(True)
        total = buffer.buffer_size * buffer.n_envs
        observations = {k: v.reshape(total, *v.shape[2:]) for k, v in buffer.observations.items()}
        actions = buffer.actions.reshape(total, -1)
        log_probs = buffer.log_probs.reshape(total)  # a view: written in place
        for start in range(0, total, self.batch_size):
            chunk = slice(start, start + self.batch_size)
            batch = {k: buffer.to_torch(v[chunk]) for k, v in observations.items()}  # read-only views
            _, log_prob, _ = self.policy.evaluate_actions(batch, buffer.to_torch(actions[chunk]).long().flatten())
            log_probs[chunk] = log_prob.cpu().numpy()
