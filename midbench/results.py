"""The results file: what `midbench evaluate` writes and what `compare` and the leaderboard read.

One JSON document per evaluation (schema :data:`SCHEMA`)::

    {"schema": "midbench.results/1", "benchmark_version": "1.0", "package_version": "0.1.0",
     "task": "MidNav", "split": "test", "split_hash": "<sha256 of the frozen split>",
     "agent": "my_agent", "seeds": [0, 1, 2], "created": "<UTC ISO time>",
     "episodes": [{"seed": 0, "building": "...", "episode_id": "...", "return": -3.2,
                   "success": true, "spl": 0.61, "coverage_m2": null, "length": 130,
                   "collisions": 4}, ...],
     "checksum": "sha256:<hex>"}

Seeds are the clusters of the statistics (one seed = one trained policy). ``success`` and ``spl``
are null for MidExplore, ``coverage_m2`` for the goal-reaching tasks. The checksum is the SHA-256
of the canonical JSON of everything else: it catches edits and truncation, not a forger who
recomputes it (the leaderboard's tokens are what vouch for a submitter).

:func:`load` refuses, with the reason, a file of another schema or benchmark version, another
split (hash), a bad checksum, NaN or wrong types, duplicate episodes, and, unless asked to allow
it, an evaluation that does not cover every frozen episode of its split for every seed.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import unicodedata
from collections import Counter
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path

import numpy as np
import orjson

import midbench
from midbench.envs import splits
from midbench.envs.buildings import CHALLENGE, CHALLENGE_LIKE
from midbench.envs.tasks import TASKS, TaskSpec

from .names import CONTROL_AGENTS, skeleton

SCHEMA = "midbench.results/1"
EPISODE_FIELDS = {"seed": int, "building": str, "episode_id": str, "return": float, "success": (bool, type(None)),
                  "spl": (float, type(None)), "coverage_m2": (float, type(None)), "length": int, "collisions": int}
TOP_FIELDS = {"schema": str, "benchmark_version": str, "package_version": str, "task": str, "split": str,
              "split_hash": str, "agent": str, "seeds": list, "created": str, "episodes": list, "checksum": str}
EVALUATED_SPLITS = ("val", "test")  # the splits with frozen episode lists
MAX_AGENT_NAME = 80


EPISODE_ORDER = ("seed", "building", "episode_id", "return", "length", "success", "spl", "coverage_m2", "collisions")
METRICS = EPISODE_ORDER[3:]  # what an episode measured; the first three say which episode it was


class ResultsError(ValueError):
    """A results file that cannot be used, with the reason."""


def episode_record(seed: int, building: str, episode_id: str, metrics: dict) -> dict:
    """One episode's record (the ``episodes`` entries of a results file), fields in the files' order;
    ``metrics`` has exactly :data:`METRICS` (``success``/``spl`` None on MidExplore, ``coverage_m2``
    None on the goal tasks). Every producer of records builds them here."""
    if set(metrics) != set(METRICS):
        raise ValueError(f"an episode's metrics are {list(METRICS)}, not {sorted(metrics)}")
    return {"seed": seed, "building": building, "episode_id": episode_id, **{k: metrics[k] for k in METRICS}}


@dataclass
class Results:
    task: str
    split: str
    agent: str
    episodes: list[dict]
    seeds: list[int] = field(default_factory=list)
    benchmark_version: str = ""
    split_hash: str = ""
    package_version: str = ""
    created: str = ""

    def __post_init__(self):
        if not self.seeds:
            self.seeds = sorted({e["seed"] for e in self.episodes})

    def by_seed(self) -> dict[int, list[dict]]:
        """Per seed, its episode records (in the file's order)."""
        grouped: dict[int, list[dict]] = {s: [] for s in self.seeds}
        for episode in self.episodes:
            if episode["seed"] in grouped:
                grouped[episode["seed"]].append(episode)
        return grouped

    def values(self, metric: str = "return") -> dict[int, np.ndarray]:
        """Per seed, the metric over that seed's episodes (in the frozen order)."""
        return {s: np.array([float(e[metric]) for e in episodes]) for s, episodes in self.by_seed().items()}

    def to_document(self) -> dict:
        document = {
            "schema": SCHEMA, "benchmark_version": self.benchmark_version or splits.benchmark_version(),
            "package_version": self.package_version or midbench.__version__, "task": self.task, "split": self.split,
            "split_hash": self.split_hash or _split_hash(self.task, self.split), "agent": self.agent,
            "seeds": list(self.seeds), "episodes": self.episodes,
            "created": self.created or datetime.now(timezone.utc).isoformat(timespec="seconds"),
        }
        document["checksum"] = checksum(document)
        return document


def merge(parts: list[Results]) -> Results:
    """One results file of every seed of ``parts``: one agent's per-seed results (a sweep's runs'
    ``results_<split>.json``) on one task and split of one version of the frozen episodes, in seed
    order. ResultsError, with the reason, where they are not."""
    if not parts:
        raise ResultsError("nothing to merge: give the per-seed results files of one agent")
    for what in ("task", "split", "agent", "benchmark_version", "split_hash"):
        found = sorted({str(getattr(p, what)) for p in parts})
        if len(found) > 1:
            raise ResultsError(f"the files are of different {what.replace('_', ' ')}s ({', '.join(found)}): "
                               "merge one agent's seeds on one task and split")
    seeds = [s for p in parts for s in p.seeds]
    twice = sorted(s for s, count in Counter(seeds).items() if count > 1)
    if twice:
        raise ResultsError(f"seed(s) {', '.join(map(str, twice))} of {parts[0].agent} are in more than one file: "
                           "give each seed (trained policy) once")
    refuse_identical_seeds(parts[0].agent, {s: e for p in parts for s, e in p.by_seed().items()})
    ordered = sorted(parts, key=lambda p: min(p.seeds))
    first = ordered[0]
    return Results(first.task, first.split, first.agent, [e for p in ordered for e in p.episodes], sorted(seeds),
                   first.benchmark_version, first.split_hash)


def identical_seeds(seeds: dict[int, list[dict]]) -> tuple[int, int] | None:
    """The first two seeds (``{seed: its episode records}``), each of more than one episode, that are
    the same episodes record for record (all but the seed), or None."""
    by_records: dict[tuple, int] = {}
    for seed, episodes in sorted(seeds.items()):
        records = sorted((e["building"], e["episode_id"],
                          orjson.dumps({k: v for k, v in e.items() if k != "seed"}, option=orjson.OPT_SORT_KEYS))
                         for e in episodes)
        if len(records) > 1 and (same := by_records.setdefault(tuple(records), seed)) != seed:
            return same, seed
    return None


def refuse_identical_seeds(agent: str, seeds: dict[int, list[dict]]) -> None:
    """ResultsError where two of ``agent``'s seeds are the same episodes (:func:`identical_seeds`):
    they are one sample, not two, and a statistic over seeds would count it twice (study-2.0's
    random_actions, issue 37)."""
    if pair := identical_seeds(seeds):
        raise ResultsError(f"seeds {pair[0]} and {pair[1]} of {agent} have the same episodes, record for record: "
                           "they are one sample, not two; each seed must be its own run (its own training "
                           "and its own action sampling), and an agent that acts the same whatever its seed "
                           "is one sample: give it one seed (two runs that play alike, e.g. policies collapsed "
                           "onto one action, need looking into before they count)")


def checksum(document: dict) -> str:
    """SHA-256 of the canonical JSON (sorted keys, compact, orjson's number format) of all but the checksum."""
    body = {k: v for k, v in document.items() if k != "checksum"}
    return "sha256:" + hashlib.sha256(orjson.dumps(body, option=orjson.OPT_SORT_KEYS)).hexdigest()


@lru_cache(maxsize=16)
def expected_episodes(task: str, split: str) -> tuple[tuple[str, str], ...]:
    """(building, episode_id) of every frozen episode of ``task``'s ``split``, in order."""
    return tuple((b, e.episode_id) for b in splits.buildings(task, split) for e in splits.load_episodes(task, b))


def frozen_episode_count(task: str, split: str) -> int:
    """The episodes one seed scores on ``split``; a server's challenge split has test's (it follows
    test's recipe, and its episode lists are the server's own)."""
    return len(expected_episodes(task, CHALLENGE_LIKE if split == CHALLENGE else split))


@lru_cache(maxsize=16)
def _split_hash(task: str, split: str) -> str:
    return splits.split_hash(task, split)


def save(results: Results, path: str | Path) -> Path:
    """Write atomically: a temporary file renamed into place, so an interrupted write never leaves
    a file that looks complete."""
    path = Path(path)
    document = results.to_document()
    text = orjson.dumps(document, option=orjson.OPT_INDENT_2) + b"\n"
    parse(text, str(path), allow_partial=True)  # never write a file that would be refused
    temporary = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        temporary.write_bytes(text)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    return path


def parse(text: str | bytes, source: str = "results", allow_partial: bool = False) -> Results:
    """Check a results document and return it; :class:`ResultsError` names what is wrong."""
    try:
        document = orjson.loads(text)  # refuses NaN and infinities: JSON has none
    except orjson.JSONDecodeError as error:
        raise ResultsError(f"{source} is not JSON (results must be finite numbers): {error}") from None
    if not isinstance(document, dict):
        raise ResultsError(f"{source} is not a results object (got {type(document).__name__})")
    _check_fields(document, TOP_FIELDS, source)
    if document["schema"] != SCHEMA:
        raise ResultsError(f"{source} has schema {document['schema']!r}; this MidBench reads {SCHEMA!r}")
    if document["checksum"] != checksum(document):
        raise ResultsError(f"{source} fails its checksum: the file was edited or truncated after it was written")
    _check_benchmark(document, source)
    episodes = document["episodes"]
    for k, episode in enumerate(episodes):
        if not _plain_episode(episode):  # the fast check failed: find and name what is wrong
            if not isinstance(episode, dict):
                raise ResultsError(f"{source}: episode {k} is not an object")
            _check_fields(episode, EPISODE_FIELDS, f"{source}: episode {k}")
    check_contents(document, source)
    _check_coverage(document, source, allow_partial)
    return Results(document["task"], document["split"], document["agent"], episodes, document["seeds"],
                   document["benchmark_version"], document["split_hash"], document["package_version"],
                   document["created"])


def load(path: str | Path, allow_partial: bool = False) -> Results:
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as error:
        raise ResultsError(f"cannot read results file {path}: {error.strerror}") from None
    return parse(text, str(path), allow_partial)


_EPISODE_KEYS = EPISODE_FIELDS.keys()


def _kinds(kinds) -> tuple:
    return kinds if isinstance(kinds, tuple) else (kinds,)


# EPISODE_FIELDS as exact types (bool is not an int here), ints accepted for floats (JSON may write 3.0 as 3)
_EXACT_TYPES = {name: frozenset(_kinds(kinds) + ((int,) if float in _kinds(kinds) else ()))
                for name, kinds in EPISODE_FIELDS.items()}


def _plain_episode(episode) -> bool:
    """True for a well-formed episode record (exact types; JSON floats are finite already)."""
    return (type(episode) is dict and episode.keys() == _EPISODE_KEYS
            and all(type(episode[name]) in allowed for name, allowed in _EXACT_TYPES.items()))


def _check_fields(record: dict, fields: dict, where: str) -> None:
    missing = sorted(set(fields) - set(record))
    if missing:
        raise ResultsError(f"{where} lacks the fields {missing}")
    unknown = sorted(set(record) - set(fields))
    if unknown:
        raise ResultsError(f"{where} has fields this schema does not know: {unknown}")
    for name, kinds in fields.items():
        value = record[name]
        kinds = _kinds(kinds)
        if float in kinds and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(value, bool) and bool not in kinds:
            raise ResultsError(f"{where}: {name} must be {_names(kinds)}, not a boolean")
        if not isinstance(value, kinds):
            raise ResultsError(f"{where}: {name} must be {_names(kinds)}, not {type(value).__name__}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ResultsError(f"{where}: {name} is not finite")


def _names(kinds) -> str:
    return " or ".join("null" if k is type(None) else k.__name__ for k in kinds)


def _check_benchmark(document: dict, source: str) -> None:
    if document["benchmark_version"] != splits.benchmark_version():
        raise ResultsError(f"{source} is for benchmark version {document['benchmark_version']}; "
                           f"this MidBench is version {splits.benchmark_version()}")
    if document["task"] not in splits.TASKS:
        raise ResultsError(f"{source}: task {document['task']!r} is not one of {', '.join(splits.TASKS)}")
    if document["split"] not in EVALUATED_SPLITS:
        raise ResultsError(f"{source}: split {document['split']!r} is not allowed; "
                           f"allowed: {', '.join(EVALUATED_SPLITS)}")
    if document["split_hash"] != _split_hash(document["task"], document["split"]):
        raise ResultsError(f"{source} was made on another {document['task']} {document['split']} split "
                           "(its split hash differs from this MidBench's frozen split)")


def valid_agent_name(name) -> bool:
    """1 to MAX_AGENT_NAME printable characters, NFKC-normal, with letters of one script (no Latin
    word with a Cyrillic or Greek look-alike in it), and not a look-alike of a zoo control's name
    (``ѕсгатсһ`` in Cyrillic, ``Scratch``: :func:`midbench.names.skeleton`) unless it is that name:
    what results files, agent files and the board take."""
    return (isinstance(name, str) and 0 < len(name) <= MAX_AGENT_NAME and name.isprintable()
            and unicodedata.normalize("NFKC", name) == name and len(_letter_scripts(name)) <= 1
            and not _looks_like_a_control(name))


def _looks_like_a_control(name: str) -> bool:
    return name not in CONTROL_AGENTS and skeleton(name) in _control_skeletons()


@functools.lru_cache(maxsize=1)
def _control_skeletons() -> frozenset[str]:
    return frozenset(skeleton(control) for control in CONTROL_AGENTS)


def _letter_scripts(name: str) -> set[str]:
    """The scripts of the letters of ``name`` (from their Unicode names: LATIN, CYRILLIC, GREEK, ...)."""
    return {unicodedata.name(c, "?").split()[0] for c in name if c.isalpha()}


def _check_agent_name(name: str, source: str) -> None:
    if not valid_agent_name(name):
        raise ResultsError(f"{source}: the agent name must be 1 to {MAX_AGENT_NAME} printable characters in NFKC "
                           "form, its letters from one script (no look-alike letters of another script), and "
                           "not a look-alike of a control's name (scratch, blind, ...) unless it is that name")


MAX_SHORT_STRING = 64  # created, package_version, benchmark_version


def _check_short_strings(document: dict, source: str) -> None:
    for name in ("created", "package_version", "benchmark_version"):
        if len(document[name]) > MAX_SHORT_STRING:
            raise ResultsError(f"{source}: {name} is {len(document[name])} characters; at most {MAX_SHORT_STRING}")


def check_contents(document: dict, source: str) -> None:
    """The checks of :func:`parse` that hold on any split, a server's challenge split included:
    the agent's name, the short strings, numbers its task can produce. The verified-entry worker
    applies them to what the harness returns from a sandboxed agent (issue 38)."""
    _check_agent_name(document["agent"], source)
    _check_short_strings(document, source)
    _check_physical(document, source)


def _check_coverage(document: dict, source: str, allow_partial: bool) -> None:
    seeds = document["seeds"]
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        raise ResultsError(f"{source}: seeds must be a non-empty list of integers of at least 0")
    repeated = sorted(seed for seed, count in Counter(seeds).items() if count > 1)
    if repeated:
        raise ResultsError(f"{source}: duplicate seeds {repeated}")
    expected = expected_episodes(document["task"], document["split"])
    known = _known_episodes(document["task"], document["split"])
    seen: dict[int, set] = {seed: set() for seed in seeds}
    for episode in document["episodes"]:
        key = (episode["building"], episode["episode_id"])
        if episode["seed"] not in seen:
            raise ResultsError(f"{source}: an episode has seed {episode['seed']}, not one of the file's seeds {seeds}")
        if key not in known:
            raise ResultsError(f"{source}: episode {key[0]}/{key[1]} is not a frozen {document['split']} episode")
        if key in seen[episode["seed"]]:
            raise ResultsError(f"{source}: episode {key[0]}/{key[1]} appears twice for seed {episode['seed']}")
        seen[episode["seed"]].add(key)
    if not allow_partial:
        for seed in seeds:
            if len(seen[seed]) < len(expected):
                missing = next(e for e in expected if e not in seen[seed])
                raise ResultsError(f"{source}: seed {seed} lacks {len(expected) - len(seen[seed])} of the "
                                   f"{len(expected)} frozen {document['split']} episodes (first missing: "
                                   f"{missing[1]}); to look at partial results anyway, pass --allow-partial "
                                   "to compare, plot bars or merge-results (marked partial; not for claims)")


def _check_physical(document: dict, source: str) -> None:
    """Every episode's numbers are ones the task can produce (:mod:`midbench.envs.tasks`): length,
    collisions, which metrics the task has, SPL in [0, 1], and a return the steps and the success
    bonus allow."""
    spec = TASKS[document["task"]]
    for episode in document["episodes"]:
        problem = _physical_problem(spec, episode)
        if problem:
            raise ResultsError(f"{source}: episode {episode['episode_id']} of seed {episode['seed']}: {problem}")


def _physical_problem(spec: TaskSpec, e: dict) -> str | None:
    length, collisions = e["length"], e["collisions"]
    if not 1 <= length <= spec.max_episode_steps:
        return f"length {length} is outside 1 to {spec.max_episode_steps} ({spec.name}'s step limit)"
    if not 0 <= collisions <= length:
        return f"collisions {collisions} is outside 0 to the episode's length {length}"
    given = {m for m in ("success", "spl", "coverage_m2") if e[m] is not None}
    if given != set(spec.metrics):
        return (f"it gives {sorted(given) or 'no metrics'}; {spec.name} episodes give exactly "
                f"{', '.join(spec.metrics)} (the others null)")
    if spec.goal_reaching and not 0.0 <= e["spl"] <= 1.0:
        return f"spl {e['spl']} is outside [0, 1]"
    if spec.goal_reaching and e["spl"] > 0 and not e["success"]:
        return f"spl {e['spl']} without success (SPL is 0 for a failed episode)"
    if not spec.goal_reaching and e["coverage_m2"] < 0:
        return f"coverage_m2 {e['coverage_m2']} is negative"
    low, high = spec.step_reward_range
    bonus = spec.success_reward if e["success"] else 0.0
    slack = 1e-6 * (1 + length)
    if not low * length + bonus - slack <= e["return"] <= high * length + bonus + slack:
        return (f"return {e['return']} is outside what {length} steps{' and success' if e['success'] else ''} "
                f"allow on {spec.name}: [{low * length + bonus:g}, {high * length + bonus:g}]")
    return None


@lru_cache(maxsize=16)
def _known_episodes(task: str, split: str) -> frozenset:
    return frozenset(expected_episodes(task, split))
