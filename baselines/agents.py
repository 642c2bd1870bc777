"""The zoo's agent names and what each one sees (the leaderboard shows the same names); torch-free,
so the CLI and zoo files can check a name cheaply (the encoders are in :mod:`.frame_encoder`).

- ``scratch``: AtariNet on the RGB frames, trained from scratch.
- ``blind``: as scratch, but the frame is all zeros (side information, the map or target, kept).
- ``random_projection``: a randomly initialised, frozen encoder of the bank's architecture
  (its seed: :data:`RANDOM_PROJECTION_SEED` + the run's seed, recorded in the run's config).
- ``pixels``: the frame downsampled to 16 x 16, 8 channels (RGB twice and grey twice, in [-1, 1]),
  so the feature readout sees the same shape as one feature.
- ``random_actions``: uniform over the actions; nothing is trained.
- ``feature:<name>``: one frozen feature of the bank.
- ``max_coverage:k<k>``: the max-coverage set of k features (on the bank's transfer matrix when
  it is shipped, Taskonomy's affinities otherwise; the run's config records which).
- ``random_set:k<k>:s<seed>``: k features drawn at random with that seed.
- ``random_set:k<k>``: k features drawn at random with the run's seed (seed s trains the set of
  ``random_set:k<k>:s<s>``): across seeds, a sample of random sets, the control a max-coverage
  set of size k is compared with.
- ``encoder:<path>``: your own frozen encoder, an encoder file
  (:mod:`midbench.features.encoder_file`); its runs are named ``encoder:<its NAME>``.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from midbench.features import FEATURES, check_feature
from midbench.names import CONTROL_AGENTS

FIXED = CONTROL_AGENTS  # the agents without features (midbench.names: no other name may look like them)
RANDOM_PROJECTION_SEED = 10_000
ALLOWED = ("scratch, blind, random_projection, pixels, random_actions, feature:<name>, max_coverage:k<k>, "
           "random_set:k<k>, random_set:k<k>:s<seed>, encoder:<path to an encoder file>")


@dataclass(frozen=True)
class AgentSpec:
    name: str
    kind: str  # "scratch", "blind", "random_projection", "pixels", "random_actions", "features" or "encoder"
    features: tuple[str, ...] = ()
    encoder: str | None = None  # the encoder file of an ``encoder:<path>`` agent

    @property
    def trains(self) -> bool:
        return self.kind != "random_actions"

    @property
    def encodes(self) -> bool:
        """Whether frames go through a frozen encoder before the policy (the feature readout)."""
        return self.kind in ("features", "random_projection", "pixels", "encoder")


def parse_agent(name: str, affinity: str = "auto", seed: int | None = None) -> AgentSpec:
    """The spec of a zoo agent name for a run of ``seed`` (only ``random_set:k<k>`` depends on it);
    ValueError naming what is allowed."""
    if name in FIXED:
        return AgentSpec(name, name)
    if name.startswith("feature:"):
        try:
            return AgentSpec(name, "features", (check_feature(name.split(":", 1)[1]),))
        except ValueError as error:
            raise ValueError(f"agent {name!r}: {error}") from None
    if match := re.fullmatch(r"max_coverage:k([1-9][0-9]*)", name):
        return AgentSpec(name, "features", max_coverage_set(int(match.group(1)), affinity))
    if match := re.fullmatch(r"random_set:k([1-9][0-9]*)(?::s([0-9]+))?", name):
        k = int(match.group(1))
        if k > len(FEATURES):
            raise ValueError(f"agent {name!r}: k = {k} is more than the bank's {len(FEATURES)} features")
        if match.group(2) is None and seed is None:
            raise ValueError(f"agent {name!r} draws its set with the run's seed: give the seed, or name the set "
                             f"with its own seed (random_set:k{k}:s<seed>)")
        return AgentSpec(name, "features", random_set(k, int(match.group(2) or seed)))
    if name.startswith("encoder:"):
        path = Path(name.split(":", 1)[1])
        if path.suffix != ".py" or not path.is_file():
            raise ValueError(f"agent {name!r}: encoder:<path> names an existing encoder file (.py); {path} is not one")
        return AgentSpec(name, "encoder", encoder=str(path))
    raise ValueError(f"agent {name!r} is not a zoo agent; allowed: {ALLOWED}")


def directory_name(agent: str) -> str:
    """The run directory of an agent name: ``feature:normal`` -> ``feature-normal``; an encoder file's
    runs by the file's stem (``encoder:path/to/my_cnn.py`` -> ``encoder-my_cnn``)."""
    if agent.startswith("encoder:"):
        return "encoder-" + Path(agent.split(":", 1)[1]).stem
    return agent.replace(":", "-")


def random_set(k: int, seed: int) -> tuple[str, ...]:
    """k of the bank's features, drawn without replacement with ``seed``, in the bank's order."""
    chosen = np.random.default_rng(seed).choice(len(FEATURES), size=k, replace=False)
    return tuple(FEATURES[i] for i in sorted(chosen))


def max_coverage_set(k: int, affinity: str = "auto") -> tuple[str, ...]:
    from midbench.features import affinity as affinities

    if affinity == "auto":
        affinity = "midbench" if affinities.midbench_available() else "taskonomy"
    table = affinities.load(affinity)
    return _selected(tuple(table.transfers()), tuple(table.sources), tuple(table.targets), k)


@functools.lru_cache(maxsize=None)
def _selected(transfers: tuple, sources: tuple, targets: tuple, k: int) -> tuple[str, ...]:
    """Each ILP takes a tenth of a second, and a zoo file names each set once a seed (study.yaml:
    27 times): solved once a process for each table's numbers and k."""
    from midbench.features.selection import select

    return tuple(select(list(transfers), list(sources), list(targets), k).features)
