"""Options several commands share, declared once."""

from __future__ import annotations

import click

from midbench.envs.tasks import TASKS

from .results import EVALUATED_SPLITS

TASK_CHOICE = click.Choice(list(TASKS))
SPLIT_CHOICE = click.Choice(list(EVALUATED_SPLITS))  # the splits with frozen episodes
SEED = click.IntRange(0)  # numpy's and gymnasium's generators take no negative seed
# One torch thread a process by default: on a 2-core machine with anything else running, torch's
# default of a thread a core is 5-6x slower (issue 39); sweeps run one thread a worker as well.
THREADS = click.option("--threads", type=click.IntRange(1), default=1, show_default=True,
                       help="torch threads of this process (recorded in compute.json where it trains).")


def comma_list(text: str) -> list[str]:
    """The items of a comma-separated option, stripped, empty ones left out."""
    return [item.strip() for item in text.split(",") if item.strip()]


def optional_comma_list(context, param, text: str | None) -> list[str] | None:
    """Callback of an optional comma-separated option: its items, or None where it is not given;
    one that names nothing is refused."""
    if text is None:
        return None
    if not comma_list(text):
        raise click.BadParameter("names nothing; give one or more, separated by commas", param=param)
    return comma_list(text)


def option_group(*options):
    """One decorator that applies ``options`` (click.option decorators) in the order given."""
    def apply(command):
        for option in reversed(options):
            command = option(command)
        return command
    return apply
