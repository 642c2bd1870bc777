"""A trained zoo run as an agent of the harness's protocol (``act_batch``), for ``midbench
evaluate``, the periodic test evaluations of training, and ``examples/zoo_agent.py``.

The agent does what the training env did, in the same order: blind zeros the frame, encoding
agents encode the frames of all running slots in one batch (a slot whose frame did not change since
it was last encoded keeps its features: :class:`SlotFeatures`), then the last 4 observations are stacked
(:class:`~.vec.FrameStacker`, the same stacking as ``VecFrameStack``) and the policy acts.
Actions are sampled from the policy (``deterministic=False``, as in training) unless asked
otherwise, each episode with a random stream of its own, seeded at its start from the run's seed
and the episode's first frame: the slot an episode runs in does not decide its random numbers, and
two seeds of an agent are two samples (for ``random_actions``, whose policy is the same for every
seed, the seed is all that tells them apart; study-2.0's three seeds of it were one sample, issue 37).

What a batch computes for a slot is the same bits whichever other slots run beside it: a policy
computes a batch of two or more alike (one alone rounds apart, so the last running slot is computed
beside a parked one: :func:`_computed_rows`), and an encoder a batch of 16 or more (:class:`SlotFeatures`).
So an evaluation gives the same episodes in one process or many and at any ``batch`` of 16 or more;
at a smaller one (which encodes every call in torch's other kernel) an encoding agent's features may
be a last bit apart, and, rarely, an action with them.
"""

from __future__ import annotations

import copy
import io
import json
import shutil
import zipfile
import zlib
from pathlib import Path

import numpy as np
import torch

from midbench import precision as numerics
from midbench.envs.base import ACTION_MEANINGS
from midbench.envs.tasks import DEFAULT_RESOLUTION
from midbench.features.observation import encode_observations

from .agents import parse_agent
from .frame_encoder import FrameEncoder
from .vec import FrameStacker

ACTIONS = len(ACTION_MEANINGS)  # every task's Discrete(3)


class ZooAgent:
    """A trained zoo policy as a harness agent (``act_batch``): it sees what it trained on (blind
    zeros, encoded features, the 4-frame stack) and samples each episode's actions from a stream
    seeded by the run's ``seed`` and the episode's first frame (``deterministic``: argmax)."""

    def __init__(self, model, spec, encoder=None, deterministic: bool = False, seed: int = 0):
        self.model, self.spec, self.encoder, self.seed = model, spec, encoder, seed
        self.resolution = getattr(encoder, "resolution", DEFAULT_RESOLUTION)  # the frames it trained on
        self.deterministic = deterministic
        self.stacker = FrameStacker()
        self.encoded = SlotFeatures(encoder) if encoder is not None else None
        self.streams: list[np.random.Generator] = []  # one an episode slot, restarted with its episode
        self._frozen = None  # (the model's weights it was copied from, the acting policy)

    def _uniforms(self, observations: dict, episode_starts: np.ndarray) -> np.ndarray:
        """One uniform number a slot, from the stream of the episode it runs (a new episode: a new stream)."""
        if len(self.streams) != len(episode_starts):
            self.streams = [None] * len(episode_starts)  # the batch changes size only when all episodes start
        for i in np.flatnonzero(episode_starts):
            frame = zlib.crc32(np.ascontiguousarray(observations["rgb"][i]).tobytes())
            self.streams[i] = np.random.default_rng([self.seed, frame])
        return np.array([stream.random() for stream in self.streams])

    def act_batch(self, observations: dict, episode_starts: np.ndarray, running: np.ndarray | None = None):
        """The harness's call; ``running`` (False: a parked slot, its action ignored) lets the policy
        skip those slots (their action is 0)."""
        uniforms = self._uniforms(observations, episode_starts)
        if self.spec.kind == "random_actions":
            return np.minimum((uniforms * ACTIONS).astype(int), ACTIONS - 1)
        probabilities = self.probabilities(observations, episode_starts, running)
        if self.deterministic:
            return np.nan_to_num(probabilities).argmax(1)
        cumulative = probabilities.astype(np.float64).cumsum(1)  # inverse CDF at each slot's uniform
        return np.minimum((cumulative < uniforms[:, None]).sum(1), ACTIONS - 1)

    def probabilities(self, observations: dict, episode_starts: np.ndarray,
                      running: np.ndarray | None = None) -> np.ndarray:
        """The policy's action probabilities for each slot (n x ACTIONS), the frame stack advanced:
        what :meth:`act_batch` samples from (not for random_actions, which has no policy). Slots not
        ``running`` are not computed (NaN), except one kept beside a last running slot (below)."""
        rows = _computed_rows(running, len(episode_starts))
        if self.spec.kind == "blind":
            observations = {**observations, "rgb": np.zeros_like(observations["rgb"])}
        elif self.encoded is not None:
            observations = encode_observations(observations, lambda rgb: self.encoded(rgb, rows))
        stacked = self.stacker(observations, episode_starts)
        probabilities = np.full((len(episode_starts), ACTIONS), np.nan, np.float32)
        probabilities[rows] = self._policy_probabilities({k: v[rows] for k, v in stacked.items()})
        return probabilities

    def _policy_probabilities(self, stacked: dict) -> np.ndarray:
        policy = self.acting_policy()
        with torch.no_grad():
            tensors, _ = policy.obs_to_tensor(stacked)
            return policy.get_distribution(tensors).distribution.probs.cpu().numpy()

    def acting_policy(self):
        """The model's policy, or in bf16 a frozen copy of it: the towers' weights stored in bf16 (what
        autocast computes from the float32 ones, so the same actions) and widened once where the CPU
        computes bf16 in float32 kernels, not at every step. The copy is made again when the model's
        weights change: at each of PPO's updates (its fused Adam leaves the version counters as they
        were), or in place or by new data otherwise."""
        policy = self.model.policy
        if getattr(policy.features_extractor, "precision", "fp32") == "fp32":
            return policy
        weights = (self.model._n_updates, tuple((p._version, p.data_ptr()) for p in policy.parameters()))
        if self._frozen is None or self._frozen[0] != weights:
            # Adam's state stays behind; the last distribution (after an update, part of its graph) is not copied
            kept = {id(policy.optimizer): None, id(policy.action_dist): copy.copy(policy.action_dist)}
            acting = copy.deepcopy(policy, memo=kept)
            numerics.frozen(acting.features_extractor, "bf16")
            self._frozen = (weights, acting)
        return self._frozen[1]


def _computed_rows(running: np.ndarray | None, slots: int) -> np.ndarray | slice:
    """The slots to compute (``slice(None)``: all, no copy): the running ones, but never one alone
    out of a larger batch. A batch of one takes other kernels: on the AVX2 machine (2026-12-24) a
    study policy's probabilities for a slot differed in the last bits alone and agreed bit for bit
    in batches of 2 to 32, so one parked slot is kept beside the last running one and its episode
    gets the numbers of a full batch."""
    if running is None:
        return slice(None)
    rows = np.flatnonzero(running)
    if len(rows) == 1 and slots > 1:
        rows = np.sort(np.append(rows, 0 if rows[0] else 1))
    return slice(None) if len(rows) == slots else rows


ENCODED_AT_ONCE = 16  # frames an encoder call takes at least, where the batch has as many (SlotFeatures)


class SlotFeatures:
    """Each slot's encoded frame, encoded again only when the slot's frame changed: a forward move
    into geometry leaves the pose, so the frame, as it was (in the test episodes of the study's first
    40 runs, 16 % of MidNav's steps, 24 % of MidPlan's, 40 % of MidExplore's), and a frozen
    encoder's features are a function of the frame alone.

    The frames encoded are never fewer than ``min(slots, ENCODED_AT_ONCE)``, the rest of the call
    filled with other slots' frames: with one thread torch runs a 1 x 1 convolution (the bank
    encoders' last layer) in a kernel of its own below a batch of 16 and in oneDNN's from 16 on, and
    the two round apart (in float32 every row; in bf16 a few frames in a hundred). On the CPU a
    row's features are the same bits in any batch of 16 or more, so each slot gets the numbers an
    encoding of the whole batch gives it (tests/test_baselines.py holds both); a batch under 16 is
    encoded whole whenever one of its frames changed."""

    def __init__(self, encode):
        self.encode = encode
        self.frames: np.ndarray | None = None  # (slots, H, W, 3): the frame each slot's features are of
        self.features: np.ndarray | None = None

    def __call__(self, rgb: np.ndarray, rows: np.ndarray | slice) -> np.ndarray:
        """The features of every slot (n, *shape), the slots in ``rows`` up to date; the others hold
        the features of the frame they last had encoded (parked slots: nothing reads them). The
        array is this object's."""
        slots = len(rgb)
        new_batch = self.frames is None or self.frames.shape != rgb.shape
        if new_batch:  # every slot encoded
            todo = np.arange(slots)
        else:
            wanted = np.zeros(slots, bool)
            wanted[rows] = True
            changed = wanted & (rgb != self.frames).reshape(slots, -1).any(1)
            todo = np.flatnonzero(changed)
            if 0 < len(todo) < min(slots, ENCODED_AT_ONCE):  # filled up, the wanted slots first
                others = np.flatnonzero(~changed)
                others = np.concatenate([others[wanted[others]], others[~wanted[others]]])
                todo = np.sort(np.concatenate([todo, others[:min(slots, ENCODED_AT_ONCE) - len(todo)]]))
        if len(todo):
            computed = self.encode(rgb[todo])
            if new_batch:
                self.frames, self.features = rgb.copy(), np.array(computed)  # ours, not the encoder's memory
            else:
                self.features[todo] = computed
                self.frames[todo] = rgb[todo]
        return self.features


class RunAgentSource:
    """An agent already in memory as the harness's :class:`~midbench.agents.AgentSource`."""

    def __init__(self, agent, name: str, path: str = "<zoo policy>", resolution: int = DEFAULT_RESOLUTION):
        self.agent, self.name, self.path, self.features, self.seeds = agent, name, Path(path), [], [0]
        self.resolution = resolution

    def make(self, seed: int):
        return self.agent

    def call(self, function, what: str):
        return function()


def load_run(run_dir: str | Path, deterministic: bool = False, bank_dir=None, device: str = "cpu") -> ZooAgent:
    """The agent of a finished (or checkpointed) run directory of ``midbench train``, in the precision
    it trained in, on ``device``."""
    from .ppo import MidBenchPPO
    from .train import run_precision

    run_dir = Path(run_dir)
    config_path = run_dir / "config.json"
    if not config_path.is_file():
        raise ValueError(f"{run_dir} is not a run directory of `midbench train`: it has no config.json")
    config = json.loads(config_path.read_text())
    card = config.get("encoder") or {}  # an encoder file's run: the file by its absolute path, from any directory
    agent = f"encoder:{card['path']}" if card.get("path") and Path(card["path"]).is_file() else config["agent"]
    spec = parse_agent(agent, config.get("affinity", "auto"), config["seed"])
    if tuple(config.get("features", ())) != spec.features:
        raise ValueError(f"{run_dir}: its config names the features {config.get('features')}, but {spec.name} "
                         f"is now {list(spec.features)}")
    if spec.kind == "random_actions":
        return ZooAgent(None, spec, seed=config["seed"])
    checkpoint = run_dir / "model.zip"
    if not checkpoint.is_file():
        raise ValueError(f"{run_dir} has no trained model (model.zip); finish or resume its training first")
    try:
        model = MidBenchPPO.load(checkpoint, device=device)
    except Exception as error:
        raise ValueError(f"{checkpoint} is not a readable stable-baselines3 PPO model: {error}") from None
    encoder = (FrameEncoder(spec, config["seed"], bank_dir or config.get("bank"), run_precision(config), device)
               if spec.encodes else None)
    trained_with = (config.get("encoder") or {}).get("sha256")
    if encoder is not None and encoder.encoder_file is not None and encoder.encoder_file.sha256 != trained_with:
        raise ValueError(f"{run_dir}: its encoder file {spec.encoder} changed since the run trained (SHA-256 "
                         f"{str(trained_with)[:12]} then, {encoder.encoder_file.sha256[:12]} now)")
    return ZooAgent(model, spec, encoder, deterministic, seed=config["seed"])


SHIPPED_FILES = ("config.json", "curves.csv", "learner.csv", "compute.json")


def export_run(run_dir: str | Path, out_dir: str | Path) -> Path:
    """A run directory to ship: its config, curves and compute, and its ``model.zip`` without the
    optimizer's state (Adam's moments are two thirds of the file and only training reads them); its
    results ship apart (``baselines/reference/``). A run trained in bf16
    keeps its extractor's weights in bf16: that extractor only ever computes with bf16 copies of them
    (autocast; its layers are convolutions and linear maps), so the exported policy acts exactly as
    the run's (the heads run in float32 and stay so; so does every weight of an fp32 run). Weights
    shared between modules stay shared. :func:`load_run` reads the directory. Returns it."""
    run_dir, out_dir = Path(run_dir), Path(out_dir)
    if not (run_dir / "model.zip").is_file():
        raise ValueError(f"{run_dir} has no trained model (model.zip) to export")
    bf16 = json.loads((run_dir / "config.json").read_text())["compute"]["precision"] == "bf16"
    out_dir.mkdir(parents=True, exist_ok=True)
    for path in (run_dir / name for name in SHIPPED_FILES):  # its results ship apart (baselines/reference/)
        if path.is_file():
            shutil.copy2(path, out_dir / path.name)
    with zipfile.ZipFile(run_dir / "model.zip") as source, \
            zipfile.ZipFile(out_dir / "model.zip", "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            data = source.read(item)
            if item.filename == "policy.pth" and bf16:
                data = _saved(_bf16_extractor(torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)))
            elif item.filename == "policy.optimizer.pth":
                state = torch.load(io.BytesIO(data), map_location="cpu", weights_only=True)
                data = _saved({"state": {}, "param_groups": state["param_groups"]})
            target.writestr(item.filename, data)
    return out_dir


def _bf16_extractor(state: dict) -> dict:
    cast: dict[int, torch.Tensor] = {}  # by storage: weights shared between modules stay one tensor
    return {name: cast.setdefault(t.data_ptr(), t.bfloat16())
            if "features_extractor." in name and t.is_floating_point() else t for name, t in state.items()}


def _saved(obj) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()
