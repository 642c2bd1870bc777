"""The agent protocol: what a Python file must define for `midbench evaluate AGENT.py`.

An agent file defines, at module level:

- ``make_agent(seed: int)`` returning an agent (one trained policy per seed), or ``agent``, one
  agent object used as seed 0. One of the two is required.
- ``SEEDS`` (optional): the seeds (checkpoints) ``make_agent`` has; ``--seeds`` picks among them.
  Default ``[0]``.
- ``NAME`` (optional): the name on results and the leaderboard. Default: the file's stem.
- ``FEATURES`` (optional): bank feature names; the harness then encodes every frame with the
  frozen bank (batched, once per frame), so observations carry ``features`` (8 channels per
  feature, 16 x 16) instead of ``rgb``.
- ``RESOLUTION`` (optional): the size (16 to 512) the frames are rendered at. Default 64, the
  benchmark's observation; at any other size the results carry ``@<RESOLUTION>px`` in their agent
  name, since the agent saw more (or fewer) pixels than the benchmark's.

An agent object has:

- ``act(observation) -> action``: one step of one episode (required unless ``act_batch`` is given).
- ``reset()`` (optional): called before each episode of ``act``.
- ``act_batch(observations, episode_starts) -> actions`` (optional): one step of several episodes
  at once. ``observations`` is a dict of arrays with a leading batch axis (as a gymnasium vector
  env gives), ``episode_starts[i]`` is True where slot i has just begun a new episode (reset that
  slot's memory). The harness then runs several episodes in lockstep, so a neural agent encodes
  them in one batch. Slot i is the same episode stream for a whole batch of episodes: a slot with
  no episode left keeps its last observation and its action is ignored. The batch size changes
  only on a call where every ``episode_starts`` is True. An ``act_batch`` with a third parameter
  named ``running`` is also given a bool array, False where the slot has no episode left, so it
  may skip computing those slots (the zoo's agents do).

Examples: ``examples/random_agent.py``, ``examples/scripted_agent.py``, ``examples/sb3_agent.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Protocol

from midbench.envs.tasks import DEFAULT_RESOLUTION, check_resolution

from .features import check_feature
from .results import MAX_AGENT_NAME, valid_agent_name
from .user_code import import_file, noting_ctrl_c, where


class AgentError(RuntimeError):
    """A broken agent file or agent, with the file, the line where known, and the episode."""


class AgentSource(Protocol):
    """What the harness runs (``evaluate.ChunkRunner``): an agent file (:class:`AgentFile`) or an
    agent already in memory (the zoo's ``RunAgentSource``, for training's test curves)."""

    path: Path
    name: str
    seeds: list[int]
    features: list[str]  # bank features the harness encodes frames with; empty: the agent sees rgb
    resolution: int  # the frames' size (64: the benchmark's)

    def make(self, seed: int):
        """The agent (an object with ``act`` or ``act_batch``) of ``seed``."""

    def call(self, function, what: str):
        """``function()``, with what it raises turned into an AgentError that names ``what``."""


@dataclass
class AgentFile:
    path: Path
    module: ModuleType
    name: str
    seeds: list[int]
    features: list[str]
    resolution: int = DEFAULT_RESOLUTION

    def make(self, seed: int):
        """The agent of ``seed``, checked to have an act method."""
        if seed not in self.seeds:
            raise AgentError(f"{self.path}: seed {seed} is not one of the file's SEEDS {self.seeds}")
        if hasattr(self.module, "make_agent"):
            agent = self.call(lambda: self.module.make_agent(seed), f"make_agent({seed})")
        else:
            agent = self.module.agent
        if not callable(getattr(agent, "act", None)) and not callable(getattr(agent, "act_batch", None)):
            raise AgentError(f"{self.path}: the agent ({type(agent).__name__}) has neither act(observation) "
                             "nor act_batch(observations, episode_starts)")
        return agent

    def call(self, function, what: str):
        """Run ``function``; an exception becomes an AgentError naming the agent file's line. So do
        sys.exit() and a KeyboardInterrupt the agent raises itself; Ctrl-C still interrupts."""
        with noting_ctrl_c() as pressed:
            try:
                return function()
            except SystemExit as error:  # sys.exit() in agent code ends the evaluation with a reason, not silently
                raise AgentError(f"{self.where(error)}: {what} called sys.exit({error.code!r}); an agent may not "
                                 "exit the evaluation") from error
            except KeyboardInterrupt as error:
                if pressed:
                    raise
                raise AgentError(f"{self.where(error)}: {what} raised KeyboardInterrupt (not a Ctrl-C); an agent "
                                 "may not stop the evaluation") from error
            except Exception as error:
                raise AgentError(f"{self.where(error)}: {what} raised {type(error).__name__}: {error}") from error

    def where(self, error: BaseException) -> str:
        """``path:line`` of the deepest frame of ``error`` inside the agent file, or just the path."""
        return where(self.path, error)


def load_agent_file(path: str | Path) -> AgentFile:
    """Import an agent file and read its protocol attributes; AgentError on anything wrong."""
    path, module = import_file(path, AgentError, "agent file")
    return AgentFile(path, module, *_protocol_attributes(path, module))


def results_name(name: str, resolution: int) -> str:
    """The agent name results carry: ``name``, with ``@<resolution>px`` when the frames were not the
    benchmark's 64 x 64."""
    return name if resolution == DEFAULT_RESOLUTION else f"{name}@{resolution}px"


def _protocol_attributes(path: Path, module: ModuleType) -> tuple[str, list[int], list[str], int]:
    if not hasattr(module, "make_agent") and not hasattr(module, "agent"):
        raise AgentError(f"{path} defines no agent: it needs make_agent(seed) or a module-level `agent`")
    if hasattr(module, "make_agent") and not callable(module.make_agent):
        raise AgentError(f"{path}: make_agent must be a function of the seed")
    name = getattr(module, "NAME", path.stem)
    if not valid_agent_name(name):
        raise AgentError(f"{path}: NAME must be 1 to {MAX_AGENT_NAME} printable characters, letters of one script, "
                         f"and no look-alike of a control's name (scratch, blind, ...), not {name!r}")
    seeds = getattr(module, "SEEDS", [0])
    if (not isinstance(seeds, (list, tuple)) or not seeds or len(set(seeds)) != len(seeds)
            or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)):
        raise AgentError(f"{path}: SEEDS must be a non-empty list of distinct integers, not {seeds!r}")
    if not hasattr(module, "make_agent") and list(seeds) != [0]:
        raise AgentError(f"{path}: a module-level `agent` is seed 0; define make_agent(seed) for SEEDS {seeds}")
    features = getattr(module, "FEATURES", [])
    if not isinstance(features, (list, tuple)) or not all(isinstance(f, str) for f in features):
        raise AgentError(f"{path}: FEATURES must be a list of feature names, not {features!r}")
    try:
        features = [check_feature(f) for f in features]
    except ValueError as error:
        raise AgentError(f"{path}: FEATURES: {error}") from None
    try:
        resolution = check_resolution(getattr(module, "RESOLUTION", DEFAULT_RESOLUTION))
    except ValueError as error:
        raise AgentError(f"{path}: RESOLUTION: {error}") from None
    if features and resolution != DEFAULT_RESOLUTION:
        raise AgentError(f"{path}: the bank's FEATURES read 64 x 64 frames; leave RESOLUTION out (or 64)")
    if not valid_agent_name(results_name(name, resolution)):
        raise AgentError(f"{path}: NAME with @{resolution}px must fit in {MAX_AGENT_NAME} characters")
    return name, list(seeds), features, resolution
