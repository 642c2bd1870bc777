"""Options several commands share, declared once."""

from __future__ import annotations


def option_group(*options):
    """One decorator that applies ``options`` (click.option decorators) in the order given."""
    def apply(command):
        for option in reversed(options):
            command = option(command)
        return command
    return apply
