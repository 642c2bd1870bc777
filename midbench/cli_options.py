"""Options several commands share, declared once."""

from __future__ import annotations

import click

from midbench.envs.tasks import TASKS

from .results import EVALUATED_SPLITS

TASK_CHOICE = click.Choice(list(TASKS))
SPLIT_CHOICE = click.Choice(list(EVALUATED_SPLITS))  # the splits with frozen episodes
SEED = click.IntRange(0)  # numpy's and gymnasium's generators take no negative seed


def option_group(*options):
    """One decorator that applies ``options`` (click.option decorators) in the order given."""
    def apply(command):
        for option in reversed(options):
            command = option(command)
        return command
    return apply
