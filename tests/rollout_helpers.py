"""One rollout of a zoo model's PPO into its buffer, outside ``learn`` (tests of what the update sees)."""

from stable_baselines3.common.callbacks import BaseCallback


class _Nothing(BaseCallback):
    def _on_step(self):
        return True


def collect_rollout(model) -> None:
    """Fill ``model.rollout_buffer`` with one rollout of its training env, as ``learn`` would."""
    model._setup_learn(model.n_steps * model.n_envs, None)
    callback = _Nothing()
    callback.init_callback(model)
    model.collect_rollouts(model.env, callback, model.rollout_buffer, model.n_steps)
