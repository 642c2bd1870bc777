"""Which parameters of a grid the edit loop (``-m "not slow"``) runs: a representative few, the rest
marked slow and left to the full suite."""

import pytest


def representatives(values, keep) -> list:
    """``values`` as parameters, each not in ``keep`` marked slow."""
    return [v if v in keep else pytest.param(v, marks=pytest.mark.slow) for v in values]
